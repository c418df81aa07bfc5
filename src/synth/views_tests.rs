#![allow(
    clippy::unwrap_used,
    clippy::indexing_slicing,
    clippy::needless_range_loop
)]

use super::*;
use crate::formats::SupportRecord;
use crate::solver::Solver;

const THREE_CAMERAS: &str = include_str!("../../assets/scenes/three-cameras.toml");

fn scene() -> Scene {
    Scene::from_toml_str(THREE_CAMERAS).unwrap()
}

#[test]
fn a_planar_pose_turns_and_moves_within_the_table() {
    let pose = PlanarPose {
        position_m: [1.0, 2.0],
        yaw_deg: 90.0,
    };
    // The view's x axis (its heading) is the World's +y.
    let p = pose.transform().transform_point([1.0, 0.0, 0.3]);
    assert!((p[0] - 1.0).abs() < 1e-12 && (p[1] - 3.0).abs() < 1e-12 && (p[2] - 0.3).abs() < 1e-12);
    let back = pose.view_from_world(p);
    assert!((back[0] - 1.0).abs() < 1e-12 && back[1].abs() < 1e-12);
}

#[test]
fn every_view_gives_the_shared_world_through_its_own_profile() {
    let scene = scene();
    assert_eq!(scene.views.len(), 3);
    for view in &scene.views {
        let synth = scene
            .view_scene(view)
            .generate(&Noise::default(), false)
            .unwrap();
        let calibration = synth.profile.validate().unwrap();
        for t in &synth.truth {
            // The truth is the scene's own World point, wherever the camera stands ...
            let index = scene
                .objects
                .iter()
                .position(|o| o.track_id == t.track_id)
                .unwrap();
            let want = scene.object_position(index, t.frame as usize).unwrap();
            for a in 0..3 {
                assert!(
                    (t.point_in_world_m[a] - want[a]).abs() < 1e-9,
                    "{view:?} {t:?}"
                );
            }
            // ... and the profile's [world_from_camera] takes the camera point there.
            let got = calibration
                .world_from_camera()
                .transform_point(t.point_in_camera_m);
            for a in 0..3 {
                assert!(
                    (got[a] - want[a]).abs() < 1e-9,
                    "{}: {got:?} {want:?}",
                    view.name
                );
            }
        }
        // Solved from the noise-free boxes, the objects on the table come out where they are.
        let mut solver = Solver::new(calibration);
        for (frame, truths) in synth
            .frames
            .iter()
            .zip(synth.truth.chunk_by(|a, b| a.frame == b.frame))
        {
            for (d, t) in frame.detections.iter().zip(truths) {
                if t.support != SupportRecord::Desk {
                    continue;
                }
                let s = solver.solve(&d.to_detection()).unwrap();
                let p = s.position.unwrap().point_in_world_m;
                for a in 0..3 {
                    assert!(
                        (p[a] - t.point_in_world_m[a]).abs() < 1e-6,
                        "{}: frame {} {:?} vs {:?}",
                        view.name,
                        t.frame,
                        p,
                        t.point_in_world_m
                    );
                }
            }
        }
    }
}

#[test]
fn the_hand_hides_the_cup_from_camera_a_only_and_is_never_detected() {
    let scene = scene();
    let hidden = |name: &str| -> Vec<u64> {
        let view = scene.views.iter().find(|v| v.name == name).unwrap();
        let synth = scene
            .view_scene(view)
            .generate(&Noise::default(), false)
            .unwrap();
        assert!(synth.frames.iter().all(|f| {
            f.detections
                .iter()
                .all(|d| d.label.as_deref() != Some("hand"))
        }));
        synth
            .frames
            .iter()
            .filter(|f| !f.detections.iter().any(|d| d.track_id == Some(1)))
            .map(|f| f.frame)
            .collect()
    };
    let a = hidden("a");
    assert!(a.len() >= 10 && a.len() <= 30, "{a:?}");
    // One stretch in the middle of the sequence.
    assert!(a.windows(2).all(|w| w[1] == w[0] + 1) && a[0] > 20, "{a:?}");
    assert!(hidden("b").is_empty() && hidden("c").is_empty());
}

#[test]
fn views_are_written_one_folder_each_and_bad_names_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = write_views(
        &scene(),
        &Noise::default(),
        false,
        false,
        dir.path(),
        |_, _, _| {},
    )
    .unwrap();
    let names: Vec<&str> = out.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["a", "b", "c"]);
    for n in names {
        for file in ["profile.toml", "detections.jsonl", "truth.jsonl"] {
            assert!(dir.path().join(n).join(file).is_file(), "{n}/{file}");
        }
    }
    let refused = |from: &str, to: &str| {
        let text = THREE_CAMERAS.replacen(from, to, 1);
        let scene = Scene::from_toml_str(&text).unwrap();
        write_views(
            &scene,
            &Noise::default(),
            false,
            false,
            dir.path(),
            |_, _, _| {},
        )
        .unwrap_err()
        .to_string()
    };
    let e = refused("name = \"b\"", "name = \"a\"");
    assert!(e.contains("\"a\""), "{e}");
    let e = refused("in_views = [\"a\"]", "in_views = [\"z\"]");
    assert!(e.contains("\"z\""), "{e}");
}

/// `[tag]`: drawn at the World's origin as printed (its black border, one white cell round it,
/// the pattern's top row towards +y), and a tag that cannot be drawn refused with the reason.
#[test]
fn the_scene_tag_is_drawn_as_printed_and_a_bad_one_is_refused() {
    use crate::synth::SceneTag;
    let tag = SceneTag {
        family: "tag36h11".to_owned(),
        id: 0,
        size_m: 0.08,
    };
    let pattern = tag.pattern().unwrap();
    assert_eq!(pattern.len(), 8);
    let cell = 0.01;
    // The black border's first cell (top-left as printed: −x, +y), the margin outside it, the
    // table beyond.
    assert_eq!(tag.shade_at(&pattern, -0.035, 0.035), Some(false));
    assert_eq!(tag.shade_at(&pattern, -0.045, 0.035), Some(true));
    assert_eq!(tag.shade_at(&pattern, -0.055, 0.0), None);
    // Every data cell as the pattern has it, row 0 at +y.
    for (row, line) in pattern.iter().enumerate() {
        for (col, &white) in line.iter().enumerate() {
            let x = -0.04 + (col as f64 + 0.5) * cell;
            let y = 0.04 - (row as f64 + 0.5) * cell;
            assert_eq!(tag.shade_at(&pattern, x, y), Some(white), "{row} {col}");
        }
    }
    for (text, said) in [
        ("family = \"tag99\"\nsize_m = 0.1", "family \"tag99\""),
        ("id = 600\nsize_m = 0.1", "id 600: tag36h11 has ids 0–586"),
        ("size_m = -0.1", "size_m must be a positive length"),
    ] {
        let scene = format!(
            "{}\n[tag]\n{text}\n",
            crate::synth::DEMO_SCENE_TOML
                .split("\n[[object]]")
                .next()
                .unwrap()
        );
        let err = Scene::from_toml_str(&scene).unwrap_err().to_string();
        assert!(err.contains("[tag]") && err.contains(said), "{err}");
    }
}
