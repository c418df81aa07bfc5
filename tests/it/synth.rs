//! The synthetic workspace generator: its truth against the independent camera of tests/common,
//! the rendered pixels against its boxes, the committed demo against a fresh generation.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::float_cmp,
    clippy::needless_range_loop
)]

use crate::common;

use common::{TestCamera, rel};
use deskrange::formats::{self, FrameRecord};
use deskrange::solver::Solver;
use deskrange::synth::{Noise, Scene, TruthRecord};

fn distorted_scene() -> Scene {
    let text = deskrange::synth::DEMO_SCENE_TOML.replace(
        "distortion = [0.0, 0.0, 0.0, 0.0, 0.0]",
        "distortion = [-0.12, 0.013, 0.0002, -0.0008, 0.0]",
    );
    Scene::from_toml_str(&text).unwrap()
}

fn solve_all(synth: &deskrange::synth::Synth) -> Vec<formats::ResultRecord> {
    let mut solver = Solver::new(synth.profile.validate().unwrap());
    let mut input = String::new();
    for f in &synth.frames {
        input.push_str(&serde_json::to_string(f).unwrap());
        input.push('\n');
    }
    let mut out = Vec::new();
    formats::solve_stream(&mut solver, input.as_bytes(), &mut out, |_| {}).unwrap();
    String::from_utf8(out)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn synth_truth_agrees_with_the_independent_camera() {
    let scene = Scene::demo().unwrap();
    let synth = scene.generate(&Noise::default(), false).unwrap();
    let c = &scene.camera;
    let cam = TestCamera::new(
        (c.width_px, c.height_px),
        (c.fx_px, c.fy_px, c.cx_px, c.cy_px),
        [0.0; 5],
        scene.workspace.camera_height_m,
        scene.workspace.camera_tilt_deg,
        scene.workspace.camera_offset_m,
    );
    for t in &synth.truth {
        let p = t.point_in_world_m;
        assert!(rel(cam.depth(p), t.depth_m) < 1e-12);
        // The box bottom centre is the projection of the contact point.
        let px = cam.project(p);
        let b = t.bbox_xyxy_px;
        assert!(
            (0.5 * (b[0] + b[2]) - px[0]).abs() < 1e-9 && (b[3] - px[1]).abs() < 1e-9,
            "{t:?} vs {px:?}"
        );
    }
    // The marker clicks are the projections of the marker's bottom-edge ends.
    let m = synth.profile.marker.unwrap();
    let (l, r) = cam.marker_clicks(
        scene.marker.distance_m,
        scene.marker.lateral_m,
        scene.marker.width_m,
    );
    for (a, b) in [(m.left_px.unwrap(), l), (m.right_px.unwrap(), r)] {
        assert!((a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9);
    }
}

#[test]
fn solving_a_distorted_scene_agrees_within_the_stated_tolerance() {
    let synth = distorted_scene().generate(&Noise::default(), true).unwrap();
    let results = solve_all(&synth);
    assert_eq!(results.len(), synth.truth.len());
    let mut worst: f64 = 0.0;
    for (r, t) in results.iter().zip(&synth.truth) {
        worst = worst.max(rel(r.depth_m.unwrap(), t.depth_m));
    }
    // Box corners of a distorted card are not the distorted corners of its box: ~1e-3.
    assert!(worst < 3e-3, "worst relative error {worst}");
    assert!(worst > 0.0);
}

#[test]
fn noisy_scenes_stay_within_a_few_sigma() {
    let noise = Noise {
        click_px: 0.5,
        box_px: 0.5,
        seed: 3,
    };
    let synth = Scene::demo().unwrap().generate(&noise, true).unwrap();
    let results = solve_all(&synth);
    let mut beyond = 0;
    for (r, t) in results.iter().zip(&synth.truth) {
        let err = (r.depth_m.unwrap() - t.depth_m).abs();
        // σ is for 1 px; the noise here is 0.5 px.
        if err > 4.0 * 0.5 * r.sigma_depth_m.unwrap() {
            beyond += 1;
        }
    }
    assert!(beyond <= 1, "{beyond} of {} beyond 4σ", results.len());
}

#[test]
fn rendered_frames_show_the_objects_inside_their_boxes() {
    let scene = Scene::demo().unwrap();
    let camera = scene.camera().unwrap();
    let synth = scene.generate(&Noise::default(), false).unwrap();
    for frame in [0_usize, 7] {
        let image = deskrange::synth::render::render_frame(&scene, &camera, frame);
        assert_eq!((image.width(), image.height()), (1280, 800));
        for t in synth.truth.iter().filter(|t| t.frame == frame as u64) {
            let object = scene
                .objects
                .iter()
                .find(|o| o.track_id == t.track_id)
                .unwrap();
            let b = t.bbox_xyxy_px;
            let centre = image.get_pixel(
                ((b[0] + b[2]) / 2.0).round() as u32,
                ((b[1] + b[3]) / 2.0).round() as u32,
            );
            assert_eq!(
                centre.0, object.rgb,
                "track {} at frame {frame}",
                t.track_id
            );
            // Just outside the box's bottom edge the object is gone (nearer objects aside).
            let below = image.get_pixel(
                ((b[0] + b[2]) / 2.0).round() as u32,
                (b[3] + 3.0).round() as u32,
            );
            assert_ne!(below.0, object.rgb);
        }
        // The marker's bottom edge is dark, the table just below it is not.
        let m = synth.profile.marker.unwrap();
        let mid = [
            (m.left_px.unwrap()[0] + m.right_px.unwrap()[0]) / 2.0,
            m.left_px.unwrap()[1],
        ];
        assert_eq!(
            image.get_pixel(mid[0] as u32, (mid[1] - 2.0) as u32).0,
            scene.render.marker_rgb
        );
        assert_ne!(
            image.get_pixel(mid[0] as u32, (mid[1] + 3.0) as u32).0,
            scene.render.marker_rgb
        );
    }
}

#[test]
fn a_scene_with_an_object_out_of_view_is_refused() {
    let text = deskrange::synth::DEMO_SCENE_TOML
        .replace("path = [[1.30, 0.35, 0.0]]", "path = [[1.30, 3.5, 0.0]]");
    let e = Scene::from_toml_str(&text)
        .unwrap()
        .generate(&Noise::default(), false)
        .unwrap_err();
    assert!(
        format!("{e:#}").contains("object 4 leaves the image"),
        "{e:#}"
    );
    let e =
        Scene::from_toml_str(&text.replace("deskrange/scene@1", "deskrange/scene@9")).unwrap_err();
    assert!(format!("{e:#}").contains("unknown scene schema"));
}

#[test]
fn the_committed_demo_is_what_synth_makes() {
    let demo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/demo");
    let dir = tempfile::tempdir().unwrap();
    let scene = Scene::demo().unwrap();
    deskrange::synth::write_dir(&scene, &Noise::default(), true, true, dir.path(), |_, _| {})
        .unwrap();
    for f in ["profile.toml", "detections.jsonl", "truth.jsonl"] {
        assert_eq!(
            std::fs::read_to_string(demo.join(f)).unwrap(),
            std::fs::read_to_string(dir.path().join(f)).unwrap(),
            "assets/demo/{f} is stale: run `deskrange synth --hints --out assets/demo`"
        );
    }
    let names = (0..scene.frame_count())
        .map(|frame| format!("frame_{frame:04}.png"))
        .chain(["background/empty.png".to_owned()]);
    for name in names {
        let committed = image::open(demo.join(&name)).unwrap().to_rgb8();
        let fresh = image::open(dir.path().join(&name)).unwrap().to_rgb8();
        assert!(committed == fresh, "assets/demo/{name} is stale");
    }
    // The truth file parses as the contract's records.
    let truth: Vec<TruthRecord> = std::fs::read_to_string(demo.join("truth.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let frames: Vec<FrameRecord> = formats::read_frames(
        std::fs::File::open(demo.join("detections.jsonl"))
            .map(std::io::BufReader::new)
            .unwrap(),
    )
    .unwrap();
    assert_eq!(
        truth.len(),
        frames.iter().map(|f| f.detections.len()).sum::<usize>()
    );
}
