//! The real app driven through egui_kittest: the demo calibrated by hand (clicks on the marker's
//! ends, typed H, θ, W, L'), the distances that appear, save/reopen of profiles and sessions, a
//! corrupt image in a folder, unsaved-changes protection and the re-marking flow.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::float_cmp
)]

use std::time::Duration;

use crate::clips;

use deskrange::solver::Profile;
use deskrange::ui::{App, AppArgs, Command, Level, State};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable as _;

pub(crate) fn harness(args: AppArgs, state: State) -> Harness<'static, App> {
    harness_sized(args, state, egui::vec2(1400.0, 860.0))
}

/// A taller window, so the whole side panel is on screen (clipped widgets take no clicks).
pub(crate) fn harness_sized(
    args: AppArgs,
    state: State,
    size: egui::Vec2,
) -> Harness<'static, App> {
    Harness::builder()
        .with_size(size)
        .build_eframe(move |cc| App::with_state(cc.egui_ctx.clone(), state, &args))
}

/// Step until the frame asked for is on screen (decoding runs on the worker thread).
pub(crate) fn wait_for_frame(h: &mut Harness<'_, App>, index: usize) {
    for _ in 0..400 {
        h.step();
        if h.state()
            .work
            .playback
            .shown
            .as_ref()
            .is_some_and(|f| f.index == index)
        {
            h.step();
            return;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    panic!("frame {index} never arrived");
}

fn click_at(h: &mut Harness<'_, App>, pos: egui::Pos2) {
    h.event(egui::Event::PointerMoved(pos));
    h.step();
    h.event(egui::Event::PointerButton {
        pos,
        button: egui::PointerButton::Primary,
        pressed: true,
        modifiers: egui::Modifiers::NONE,
    });
    h.step();
    h.event(egui::Event::PointerButton {
        pos,
        button: egui::PointerButton::Primary,
        pressed: false,
        modifiers: egui::Modifiers::NONE,
    });
    h.step();
    h.step();
}

pub(crate) fn type_into(h: &mut Harness<'_, App>, label: &str, text: &str) {
    h.get_by_label(label).click();
    h.step();
    h.get_by_label(label).type_text(text);
    h.step();
    h.step();
}

/// The demo's true marker ends (the generated profile the start profile lacks).
fn true_marker() -> ([f64; 2], [f64; 2]) {
    let (p, _) = Profile::load_str(include_str!("../../assets/demo/profile.toml")).unwrap();
    let m = p.marker.unwrap();
    (m.left_px.unwrap(), m.right_px.unwrap())
}

pub(crate) fn calibrate_demo(h: &mut Harness<'_, App>) {
    wait_for_frame(h, 0);
    assert!(
        h.state().work.eval.calibration.is_err(),
        "the demo starts half-finished"
    );
    h.get_by_label("Pick marker ends").click();
    h.step();
    let (l, r) = true_marker();
    let pl = h.state().screen_pos_of_image_px(l);
    click_at(h, pl);
    let pr = h.state().screen_pos_of_image_px(r);
    click_at(h, pr);
    type_into(h, "Camera height H", "60 cm");
    type_into(h, "Camera tilt θ", "35");
    type_into(h, "Marker width W", "100 mm");
    type_into(h, "Marker distance L'", "0.9 m");
    h.run_steps(3);
}

#[test]
fn the_demo_is_calibrated_by_hand_and_distances_appear() {
    let mut h = harness(AppArgs::default(), State::default());
    calibrate_demo(&mut h);
    let app = h.state();
    let (l, r) = true_marker();
    let got_l = app.work.form.marker_left_px.unwrap();
    let got_r = app.work.form.marker_right_px.unwrap();
    // Clicks land where they were aimed, to a fraction of a pixel (screen points are f32).
    for (g, t) in [(got_l, l), (got_r, r)] {
        assert!(
            (g[0] - t[0]).abs() < 0.01 && (g[1] - t[1]).abs() < 0.01,
            "{g:?} vs {t:?}"
        );
    }
    let cal = app.work.eval.calibration.as_ref().expect("calibrated");
    let m = cal.marker().expect("a marker");
    assert!(
        (m.width_px - (r[0] - l[0])).abs() < 0.02,
        "Δu_mark {}",
        m.width_px
    );
    assert!(
        (m.bottom_v_px - 0.5 * (l[1] + r[1])).abs() < 0.01,
        "v_mark {}",
        m.bottom_v_px
    );
    // Track 1 (the red box) on frame 0 is at 0.8356 m: the table shows it.
    let (record, outcomes) = app.current_detections().unwrap();
    let i = record
        .detections
        .iter()
        .position(|d| d.track_id == Some(1))
        .unwrap();
    let depth = outcomes.unwrap()[i].as_ref().unwrap().depth.depth_m;
    assert!((depth - 0.835_637).abs() < 1e-4, "{depth}");
    assert!(
        h.query_by_label("0.8356").is_some(),
        "the results table shows 0.8356 m"
    );
    assert!(h.query_by_label_contains("Calibrated").is_some());
    // Typed units were read as SI: 60 cm → 0.6 m.
    assert!((cal.camera_height_m() - 0.6).abs() < 1e-12);
    assert!(h.state().is_dirty());
}

#[test]
fn a_bad_value_is_shown_next_to_its_field() {
    let mut h = harness(AppArgs::default(), State::default());
    calibrate_demo(&mut h);
    type_into(&mut h, "Camera tilt θ", "0"); // "35" + "0" = 350°
    h.run_steps(2);
    let e = h.state().work.eval.calibration.as_ref().unwrap_err();
    assert_eq!(e.field, "workspace.camera_tilt_deg");
    assert!(
        !h.query_all_by_label_contains("workspace.camera_tilt_deg must be in (0°, 90°)")
            .collect::<Vec<_>>()
            .is_empty()
    );
}

#[test]
fn profiles_and_sessions_save_and_reopen_with_the_same_numbers() {
    let dir = tempfile::tempdir().unwrap();
    let state = State {
        sessions_root: dir.path().join("sessions"),
        ..State::default()
    };
    let mut h = harness(AppArgs::default(), state.clone());
    calibrate_demo(&mut h);
    let profile_path = dir.path().join("bench.toml");
    h.state_mut()
        .run_command(Command::SaveProfileAs(profile_path.clone()));
    h.step();
    assert!(!h.state().is_dirty());
    let saved = std::fs::read_to_string(&profile_path).unwrap();
    let (reloaded, _) = Profile::load_str(&saved).unwrap();
    assert_eq!(reloaded, h.state().work.eval.profile);
    h.state_mut()
        .run_command(Command::SaveSession("demo run".to_owned()));
    h.step();
    let session_dir = dir.path().join("sessions/demo run");
    for f in [
        "session.toml",
        "profile.toml",
        "frames.txt",
        "detections.jsonl",
        "results.jsonl",
    ] {
        assert!(session_dir.join(f).is_file(), "{f}");
    }
    let results_before = std::fs::read_to_string(session_dir.join("results.jsonl")).unwrap();
    assert_eq!(results_before.lines().count(), 48);
    let outcomes_before = h.state().work.outcomes.clone();

    // A fresh app opening the profile: not dirty, same calibration.
    let mut h2 = harness(
        AppArgs {
            profile: Some(profile_path),
            ..AppArgs::default()
        },
        state.clone(),
    );
    h2.step();
    assert!(!h2.state().is_dirty());
    assert_eq!(h2.state().work.eval.profile, reloaded);

    // A fresh app reopening the session: exactly the same numbers, no warning.
    let mut h3 = harness(
        AppArgs {
            session: Some(session_dir.clone()),
            ..AppArgs::default()
        },
        state,
    );
    wait_for_frame(&mut h3, 0);
    assert_eq!(h3.state().work.outcomes, outcomes_before);
    assert!(
        h3.state()
            .messages()
            .iter()
            .all(|m| m.level != Level::Warning),
        "{:?}",
        h3.state().messages()
    );
    let replayed =
        deskrange::formats::result_records(&h3.state().work.detections, &h3.state().work.outcomes);
    let mut text = String::new();
    for r in &replayed {
        text.push_str(&serde_json::to_string(r).unwrap());
        text.push('\n');
    }
    assert_eq!(text, results_before);
}

#[test]
fn a_corrupt_image_in_a_folder_is_skipped_counted_and_shown() {
    let dir = tempfile::tempdir().unwrap();
    let demo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/demo");
    std::fs::copy(demo.join("frame_0000.png"), dir.path().join("a.png")).unwrap();
    std::fs::write(
        dir.path().join("b.png"),
        b"\x89PNG\r\n\x1a\nthis is not an image",
    )
    .unwrap();
    std::fs::copy(demo.join("frame_0002.png"), dir.path().join("c.png")).unwrap();
    let args = AppArgs {
        images: Some(dir.path().display().to_string()),
        ..AppArgs::default()
    };
    let mut h = harness(args, State::default());
    wait_for_frame(&mut h, 0);
    assert_eq!(h.state().work.playback.frame_count, 3);
    h.state_mut().run_command(Command::Step(1));
    // The bad frame is skipped: frame 2 comes up instead.
    wait_for_frame(&mut h, 2);
    assert_eq!(
        h.state()
            .work
            .playback
            .failed_frames
            .iter()
            .copied()
            .collect::<Vec<_>>(),
        vec![1]
    );
    let warning = h
        .state()
        .messages()
        .iter()
        .find(|m| m.level == Level::Warning)
        .unwrap();
    assert!(
        warning.text.contains("frame 1 skipped") && warning.text.contains("b.png"),
        "{}",
        warning.text
    );
    assert!(h.query_by_label_contains("1 frame(s) skipped").is_some());
}

#[test]
fn unsaved_changes_are_not_discarded_without_asking() {
    let mut h = harness(AppArgs::default(), State::default());
    calibrate_demo(&mut h);
    h.state_mut().run_command(Command::LoadDemo);
    h.run_steps(2);
    assert!(h.state().work.dialogs.pending.is_some());
    assert!(h.query_by_label("Unsaved changes").is_some());
    h.get_by_label("Keep editing").click();
    h.run_steps(2);
    assert!(h.state().work.dialogs.pending.is_none());
    assert!(
        h.state().work.eval.calibration.is_ok(),
        "the work is still there"
    );
    h.state_mut().run_command(Command::LoadDemo);
    h.run_steps(2);
    h.get_by_label("Discard changes").click();
    h.run_steps(3);
    assert!(
        h.state().work.eval.calibration.is_err(),
        "back to the half-finished demo"
    );
}

#[test]
fn re_marking_keeps_the_camera_and_compares_old_and_new() {
    let mut h = harness(AppArgs::default(), State::default());
    calibrate_demo(&mut h);
    let before = h.state().work.eval.profile.clone();
    h.get_by_label("The table height changed…").click();
    h.run_steps(2);
    let f = &h.state().work.form;
    assert!(
        f.camera_height.is_empty() && f.marker_left_px.is_none() && f.marker_right_px.is_none()
    );
    assert_eq!(h.state().work.eval.profile.camera, before.camera);
    // The new table is 2 cm lower: H grows by 2 cm; click the same marker ends again.
    let (l, r) = true_marker();
    let pl = h.state().screen_pos_of_image_px(l);
    click_at(&mut h, pl);
    let pr = h.state().screen_pos_of_image_px(r);
    click_at(&mut h, pr);
    type_into(&mut h, "Camera height H", "62 cm");
    h.run_steps(3);
    let diff = deskrange::ui::profile_diff(
        &h.state()
            .work
            .dialogs
            .remark
            .as_ref()
            .unwrap()
            .before_eval
            .profile,
        &h.state().work.eval.profile,
    );
    assert!(
        h.query_by_label("workspace.camera_height_m").is_some(),
        "the diff lists H: {diff:?}"
    );
    assert!(
        h.query_by_label_contains("How far this frame's distances moved")
            .is_some()
    );
    h.get_by_label("Keep the new profile").click();
    h.run_steps(2);
    assert!(h.state().work.dialogs.remark.is_none());
    let cal = h.state().work.eval.calibration.as_ref().unwrap();
    assert!((cal.camera_height_m() - 0.62).abs() < 1e-12);
}

#[test]
fn the_diff_lists_exactly_the_changed_fields() {
    let (a, _) = Profile::load_str(include_str!("../../assets/demo/profile.toml")).unwrap();
    let mut b = a.clone();
    b.workspace.as_mut().unwrap().camera_height_m = 0.62;
    let diff = deskrange::ui::profile_diff(&a, &b);
    assert_eq!(
        diff,
        vec![(
            "workspace.camera_height_m".to_owned(),
            "0.6".to_owned(),
            "0.62".to_owned()
        )]
    );
}

/// Every character the app's strings use has a glyph in egui's fonts (a missing one would show as
/// a box to the operator; kittest makes it a panic).
#[test]
fn every_ui_character_has_a_glyph() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/ui");
    // src/ui and its subfolders (src/ui/panels).
    let mut files = Vec::new();
    let mut dirs = vec![dir];
    while let Some(d) = dirs.pop() {
        for entry in std::fs::read_dir(d).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                dirs.push(path);
            } else {
                files.push(path);
            }
        }
    }
    let mut chars = std::collections::BTreeSet::new();
    for path in files {
        let text = std::fs::read_to_string(path).unwrap();
        for line in text.lines() {
            let code = line.trim_start();
            if code.starts_with("//") {
                continue;
            }
            let mut in_string = false;
            for c in code.chars() {
                if c == '"' {
                    in_string = !in_string;
                } else if in_string && !c.is_ascii() {
                    chars.insert(c);
                }
            }
        }
    }
    assert!(
        chars.contains(&'θ'),
        "the scan found the UI's strings: {chars:?}"
    );
    let mut missing = Vec::new();
    for c in chars {
        let ok = std::panic::catch_unwind(|| {
            let mut h = Harness::new_ui(move |ui| {
                ui.label(c.to_string());
                ui.monospace(c.to_string());
            });
            h.run();
        })
        .is_ok();
        if !ok {
            missing.push(c);
        }
    }
    assert!(missing.is_empty(), "no glyph for {missing:?}");
}

/// Step until the detector's job is finished; how many UI frames were drawn while it ran and
/// the progress values (frames done) those frames showed.
fn wait_for_detector(h: &mut Harness<'_, App>) -> Vec<usize> {
    let mut progress_seen = Vec::new();
    for _ in 0..3000 {
        h.step();
        let Some(job) = h.state().work.detector.job.as_ref() else {
            std::thread::sleep(Duration::from_millis(10));
            continue;
        };
        if job.finished && job.pending.is_empty() {
            h.step();
            return progress_seen;
        }
        progress_seen.push(job.done);
        std::thread::sleep(Duration::from_millis(10));
    }
    panic!("the detector never finished");
}

#[test]
fn the_workspace_detector_runs_off_the_ui_thread_on_the_demo() {
    let mut state = State::default();
    state.detect.workspace.hands = false;
    let mut h = harness(AppArgs::default(), state);
    wait_for_frame(&mut h, 0);
    calibrate_demo(&mut h);
    h.get_by_label("Detect all frames").click();
    h.step();
    assert!(
        h.state().work.detector.job.is_some(),
        "the button starts the job"
    );
    let progress_seen = wait_for_detector(&mut h);
    // The UI kept drawing while the detector worked: frames were drawn between the first and the
    // last detected frame, showing the job part-way (a detector on the UI thread would block the
    // one frame that started it until all 12 were done).
    assert!(
        progress_seen.len() >= 2 && progress_seen.iter().any(|&d| 0 < d && d < 12),
        "UI frames while the detector ran, with the frames done then: {progress_seen:?}"
    );
    let app = h.state();
    let job = app.work.detector.job.as_ref().unwrap();
    assert_eq!((job.done, job.skipped), (12, 0));
    assert!(
        job.description
            .as_deref()
            .unwrap()
            .contains("workspace background model")
    );
    assert!(job.latency_ms().is_some() && job.fps().is_some());
    let boxes: usize = app.work.detections.iter().map(|f| f.detections.len()).sum();
    assert_eq!(boxes, 48);
    let ids: std::collections::BTreeSet<u64> = app
        .work
        .detections
        .iter()
        .flat_map(|f| f.detections.iter().filter_map(|d| d.track_id))
        .collect();
    assert_eq!(ids.len(), 4, "{ids:?}");
    assert!(
        app.messages()
            .iter()
            .any(|m| m.text.starts_with("detector finished"))
    );
    // The detected boxes are solved like loaded ones.
    let solved = app
        .work
        .outcomes
        .iter()
        .flatten()
        .filter(|r| r.is_ok())
        .count();
    assert_eq!(solved, 48);
    // And the panel shows the detector's speed.
    h.get_by_label_contains("ms per frame in the detector");
}

#[test]
fn a_model_that_is_not_onnx_is_reported_and_the_detections_stay() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("broken.onnx");
    std::fs::write(&bad, "not a model").unwrap();
    let mut state = State::default();
    state.detect.backend = deskrange::detect::BackendKind::Yolo;
    state.detect.yolo.model = Some(bad);
    let mut h = harness(AppArgs::default(), state);
    wait_for_frame(&mut h, 0);
    let before = h.state().work.detections.clone();
    h.state_mut().start_detection();
    wait_for_detector(&mut h);
    let app = h.state();
    assert_eq!(
        app.work.detections, before,
        "the loaded detections are untouched"
    );
    assert!(
        app.messages().iter().any(|m| m.level == Level::Error
            && m.text.contains("broken.onnx")
            && m.text.contains("not an ONNX model")),
        "{:?}",
        app.messages()
    );
}

#[test]
fn an_exclusion_zone_is_painted_by_dragging_on_the_image() {
    let mut h = harness(AppArgs::default(), State::default());
    wait_for_frame(&mut h, 0);
    h.state_mut().work.pointer.painting_zone = true;
    let a = h.state().screen_pos_of_image_px([100.0, 100.0]);
    let b = h.state().screen_pos_of_image_px([300.0, 250.0]);
    h.event(egui::Event::PointerMoved(a));
    h.step();
    h.event(egui::Event::PointerButton {
        pos: a,
        button: egui::PointerButton::Primary,
        pressed: true,
        modifiers: egui::Modifiers::NONE,
    });
    h.step();
    for t in 1..=10 {
        let p = a + (b - a) * (t as f32 / 10.0);
        h.event(egui::Event::PointerMoved(p));
        h.step();
    }
    h.event(egui::Event::PointerButton {
        pos: b,
        button: egui::PointerButton::Primary,
        pressed: false,
        modifiers: egui::Modifiers::NONE,
    });
    h.step();
    h.step();
    let zones = &h.state().state.detect.filter.zones;
    assert_eq!(zones.len(), 1, "{zones:?}");
    let r = &zones[0].polygon_px;
    assert!(
        (r[0][0] - 100.0).abs() < 3.0 && (r[2][1] - 250.0).abs() < 3.0,
        "{r:?}"
    );
    assert!(!h.state().work.pointer.painting_zone);
}

#[test]
fn sheet_corners_clicked_on_the_image_calibrate_h_tilt_and_roll() {
    let mut h = harness_sized(
        AppArgs::default(),
        State::default(),
        egui::vec2(1400.0, 1500.0),
    );
    calibrate_demo(&mut h);
    // The health check agrees with the typed θ on the demo, and the estimate is 35°.
    h.get_by_label("Check: the marker against the plane")
        .click();
    h.run_steps(20);
    h.get_by_label_contains("marker vs plane: 0.0");
    h.get_by_label_contains("estimated θ = 35.00°");
    // A virtual A4 sheet on the demo table, its corners clicked in order.
    let scene = deskrange::synth::Scene::demo().unwrap();
    let cam = scene.camera().unwrap();
    let corners = cam.sheet_corners_px(0.80, 0.297, 0.21).unwrap();
    // Start from a wrong θ: the sheet fixes it.
    h.state_mut().work.form.camera_tilt = "38".to_owned();
    h.state_mut().refresh();
    h.run_steps(3);
    h.get_by_label_contains("above the limit");
    h.get_by_label("Check: the marker against the plane")
        .click();
    h.run_steps(5);
    h.get_by_label("Sheet calibration (no tape measure)")
        .click();
    h.run_steps(20);
    h.get_by_label("Pick sheet corners").click();
    h.step();
    for c in corners {
        let p = h.state().screen_pos_of_image_px(c);
        click_at(&mut h, p);
    }
    assert_eq!(h.state().work.sheet.corners_px.len(), 4);
    assert!(!h.state().work.sheet.picking);
    h.get_by_label_contains("H = 0.600");
    h.get_by_label("Apply to the profile (plane model)").click();
    h.run_steps(3);
    let cal = h
        .state()
        .work
        .eval
        .calibration
        .as_ref()
        .expect("the profile is complete")
        .clone();
    assert!(
        (cal.camera_height_m() - 0.6).abs() < 2e-3,
        "{}",
        cal.camera_height_m()
    );
    assert!((cal.tilt_rad().to_degrees() - 35.0).abs() < 0.1);
    assert_eq!(cal.model(), deskrange::solver::DistanceModel::Plane);
}

#[test]
fn tape_measured_distances_give_errors_and_a_plot() {
    let mut h = harness(AppArgs::default(), State::default());
    calibrate_demo(&mut h);
    h.get_by_label_contains("Errors against the tape measure (0 detections)");
    // Frame 0, detection 0: the truth's range (the demo's truth file) typed as a tape measure,
    // 2 % too short for detection 1, and nonsense for detection 2.
    let truth: Vec<deskrange::synth::TruthRecord> = include_str!("../../assets/demo/truth.jsonl")
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let range = |i: usize| {
        let p = truth[i].point_in_camera_m;
        (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()
    };
    let frame = h.state().work.detections[0].frame;
    h.state_mut()
        .work
        .measured
        .insert((frame, 0), format!("{} m", range(0)));
    h.state_mut()
        .work
        .measured
        .insert((frame, 1), format!("{} cm", 100.0 * range(1) * 0.98));
    h.state_mut()
        .work
        .measured
        .insert((frame, 2), "abc".to_owned());
    h.run_steps(3);
    h.get_by_label_contains("Errors against the tape measure (2 detections)");
    let points = deskrange::ui::accuracy::tape_points(h.state());
    assert_eq!(points.len(), 2);
    assert!(points[0].2.abs() < 1e-6, "{points:?}");
    assert!(
        (points[1].2 - (1.0 / 0.98 - 1.0)).abs() < 1e-6,
        "{points:?}"
    );
    h.get_by_label_contains("cannot read \"abc\"");
    h.get_by_label("image row v").click();
    h.run_steps(2);
    assert_eq!(
        h.state().work.tape_axis,
        deskrange::ui::accuracy::TapeAxis::Row
    );
}

#[test]
#[ignore = "needs ffmpeg on PATH (apt-get install ffmpeg)"]
fn a_video_file_opens_like_a_folder_of_frames() {
    let dir = tempfile::tempdir().unwrap();
    let video = clips::demo_video(dir.path());
    let mut h = harness(AppArgs::default(), State::default());
    h.step();
    h.state_mut()
        .run_command(Command::OpenImages(video.display().to_string()));
    wait_for_frame(&mut h, 0);
    assert_eq!(h.state().work.playback.frame_count, 12);
    assert!(
        h.state().work.playback.source_label.starts_with("video "),
        "{}",
        h.state().work.playback.source_label
    );
    h.state_mut().work.playback.current = 7;
    wait_for_frame(&mut h, 7);
    let want = image::load_from_memory(deskrange::ui::demo::FRAMES[7])
        .unwrap()
        .to_rgba8();
    assert!(
        h.state().work.playback.shown.as_ref().unwrap().rgba == want.into_raw(),
        "frame 7 is exactly the PNG"
    );
}

fn last_error(h: &Harness<'_, App>) -> String {
    h.state()
        .messages()
        .iter()
        .rev()
        .find(|m| m.level == Level::Error)
        .map(|m| m.text.clone())
        .unwrap_or_default()
}

#[test]
fn bad_profiles_and_detections_are_reported_and_leave_the_work_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = harness(AppArgs::default(), State::default());
    calibrate_demo(&mut h);
    let profile_before = h.state().work.eval.profile.clone();
    let detections_before = h.state().work.detections.clone();
    // A profile from a newer schema (confirming the discard of the unsaved calibration).
    let newer = dir.path().join("newer.toml");
    std::fs::write(
        &newer,
        include_str!("../../assets/demo/profile.toml")
            .replace("deskrange/profile@1", "deskrange/profile@2"),
    )
    .unwrap();
    h.state_mut()
        .run_command(Command::Confirmed(Box::new(Command::OpenProfile(newer))));
    h.step();
    assert!(last_error(&h).contains("profile@2"), "{}", last_error(&h));
    assert_eq!(h.state().work.eval.profile, profile_before);
    // A detections file with a bad line.
    let bad = dir.path().join("dets.jsonl");
    let mut text = include_str!("../../assets/demo/detections.jsonl").to_owned();
    text.push_str("{\"frame\": 12, \"detections\": [{\"bbox_xyxy_px\": [1, 2, 3]}]}\n");
    std::fs::write(&bad, text).unwrap();
    h.state_mut().run_command(Command::OpenDetections(bad));
    h.step();
    assert!(last_error(&h).contains("line 13"), "{}", last_error(&h));
    assert_eq!(h.state().work.detections, detections_before);
}

#[test]
#[ignore = "needs ffmpeg on PATH (apt-get install ffmpeg)"]
fn bad_videos_are_reported_and_leave_the_work_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = harness(AppArgs::default(), State::default());
    calibrate_demo(&mut h);
    let profile_before = h.state().work.eval.profile.clone();
    // A truncated video: opened, its unreadable frames skipped and counted, the rest shown.
    let full = clips::testsrc(dir.path(), "full.avi", "320x240", 2, &["-c:v", "mjpeg"]);
    let bytes = std::fs::read(&full).unwrap();
    let cut = dir.path().join("cut.avi");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    h.state_mut()
        .run_command(Command::OpenImages(cut.display().to_string()));
    wait_for_frame(&mut h, 0);
    assert!(h.state().work.playback.frame_count > 0);
    assert_eq!(
        h.state().work.eval.profile,
        profile_before,
        "the calibration stays"
    );
    // A video that is no video at all: refused by name, the current frames stay.
    let fake = dir.path().join("fake.mp4");
    std::fs::write(&fake, "not a video").unwrap();
    let frames_before = h.state().work.playback.frame_count;
    h.state_mut()
        .run_command(Command::OpenImages(fake.display().to_string()));
    h.step();
    assert!(last_error(&h).contains("fake.mp4"), "{}", last_error(&h));
    assert_eq!(h.state().work.playback.frame_count, frames_before);
}

#[test]
fn a_live_replay_with_the_detector_shows_solved_boxes_and_logs_to_rerun() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("app.rrd");
    let mut h = harness(AppArgs::default(), State::default());
    let demo = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/demo");
    h.state_mut()
        .run_command(Command::OpenProfile(format!("{demo}/profile.toml").into()));
    h.state_mut().state.detect.backend = deskrange::detect::BackendKind::Workspace;
    h.state_mut().state.detect.workspace.hands = false;
    h.state_mut().start_rerun(
        &deskrange::rerun_log::RerunTarget::Save(rrd.clone()),
        deskrange::rerun_log::ImageMode::Jpeg,
    );
    h.state_mut().start_live(
        &deskrange::live::LiveInput::Replay(demo.to_owned(), 30.0, deskrange::live::Pacing::Clock),
        true,
    );
    let mut solved = false;
    // A generous deadline: the detector runs on a loaded CI machine too.
    let deadline = std::time::Instant::now() + Duration::from_secs(120);
    while std::time::Instant::now() < deadline {
        h.step();
        let app = h.state();
        if let Some((record, Some(outcomes))) = app.current_detections()
            && record.detections.len() == 4
            && outcomes.iter().all(Result::is_ok)
            && app.work.live.as_ref().is_some_and(|r| r.shown >= 10)
        {
            solved = true;
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(
        solved,
        "no solved live frame: {:?}",
        h.state().messages().last()
    );
    let run = h.state().work.live.as_ref().unwrap();
    assert!(run.latency.count > 0);
    // Each latency is a real duration: above zero and below the time this test has waited.
    let (mean, p95) = run.latency.mean_p95_ms().unwrap();
    let waited_ms = 1e3
        * (Duration::from_secs(120)
            - deadline.saturating_duration_since(std::time::Instant::now()))
        .as_secs_f64();
    assert!(
        0.0 < mean && 0.0 < p95 && mean < waited_ms && p95 < waited_ms,
        "latency mean {mean} ms, p95 {p95} ms, after {waited_ms} ms"
    );
    // The section shows the stream's state and counters.
    h.get_by_label("Live source").click();
    h.run_steps(4);
    assert!(h.query_by_label_contains("fps shown").is_some());
    h.state_mut().stop_live();
    h.state_mut().stop_rerun();
    h.step();
    let last = h.state().messages().last().unwrap().text.clone();
    assert!(last.contains("frames logged"), "{last}");
    assert!(std::fs::metadata(&rrd).unwrap().len() > 10_000);
}

#[test]
fn a_live_source_that_is_not_there_is_reported_and_retried() {
    // Tall enough for the whole side panel (a clipped label is not in the tree).
    let mut h = harness_sized(
        AppArgs::default(),
        State::default(),
        egui::vec2(1400.0, 1400.0),
    );
    // Nothing listens on port 9 (discard) of the loopback.
    h.state_mut().start_live(
        &deskrange::live::LiveInput::Mjpeg("http://127.0.0.1:9/stream".to_owned()),
        false,
    );
    let mut retrying = false;
    for _ in 0..300 {
        h.step();
        if let Some(r) = &h.state().work.live
            && matches!(
                r.live.status(),
                deskrange::live::LiveStatus::Retrying { .. }
            )
        {
            retrying = true;
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(retrying);
    // The Live section says so (the app keeps running and retrying).
    h.get_by_label("Live source").click();
    h.run_steps(4);
    assert!(h.query_by_label_contains("lost: ").is_some());
    h.state_mut().stop_live();
    h.step();
    assert!(h.state().work.live.is_none());
}

#[test]
fn a_camera_is_opened_from_the_form_with_its_size_and_format() {
    let mut h = harness_sized(
        AppArgs::default(),
        State::default(),
        egui::vec2(1400.0, 1400.0),
    );
    {
        let s = &mut h.state_mut().state;
        s.live_kind = deskrange::ui::live::LiveKind::Stream;
        s.live_input = "/dev/video97".to_owned();
        s.camera_size = "640".to_owned();
        s.camera_format = "mjpeg".to_owned();
    }
    h.get_by_label("Live source").click();
    h.run_steps(4);
    h.get_by_label("Connect").click();
    h.run_steps(2);
    // A malformed size is refused naming it; nothing is opened.
    let last = h.state().messages().last().unwrap().text.clone();
    assert!(last.contains("camera size \"640\""), "{last}");
    assert!(h.state().work.live.is_none());
    h.state_mut().state.camera_size = "640x480".to_owned();
    h.get_by_label("Connect").click();
    h.run_steps(2);
    let run = h.state().work.live.as_ref().unwrap();
    assert_eq!(
        run.input,
        deskrange::live::LiveInput::Stream(
            "/dev/video97".to_owned(),
            deskrange::live::ffmpeg::CameraMode::new(Some([640, 480]), Some("mjpeg")).unwrap()
        )
    );
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    while !matches!(
        h.state().work.live.as_ref().unwrap().live.status(),
        deskrange::live::LiveStatus::Retrying { .. }
    ) {
        assert!(std::time::Instant::now() < deadline, "no error reported");
        h.step();
        std::thread::sleep(Duration::from_millis(10));
    }
    h.run_steps(2);
    assert!(
        h.query_by_label_contains("no camera at /dev/video97")
            .is_some()
    );
}

#[test]
fn ctrl_o_and_ctrl_shift_s_open_the_path_dialogs() {
    use deskrange::ui::Purpose;
    let mut h = harness(AppArgs::default(), State::default());
    h.step();
    for (modifiers, key, purpose) in [
        (egui::Modifiers::COMMAND, egui::Key::O, Purpose::OpenProfile),
        (
            egui::Modifiers::COMMAND | egui::Modifiers::SHIFT,
            egui::Key::S,
            Purpose::SaveProfileAs,
        ),
    ] {
        h.state_mut().work.dialogs.path = None;
        let errors_before = h
            .state()
            .messages()
            .iter()
            .filter(|m| m.level == Level::Error)
            .count();
        h.event(egui::Event::Key {
            key,
            physical_key: None,
            pressed: true,
            repeat: false,
            modifiers,
        });
        h.run_steps(2);
        let dialog = h.state().work.dialogs.path.as_ref();
        assert_eq!(dialog.map(|d| d.purpose), Some(purpose), "{key:?}");
        let errors = h
            .state()
            .messages()
            .iter()
            .filter(|m| m.level == Level::Error)
            .count();
        assert_eq!(errors, errors_before, "{:?}", h.state().messages().last());
    }
}

/// Draw tag36h11 `id` onto `frame` (the demo's camera), lens distortion aside: a square of side
/// `size_m` flat on the table, centred across the view, its near edge `near_m` out; AprilTag's
/// bottom-left, bottom-right, top-right, top-left at its near-left, near-right, far-right,
/// far-left.
fn draw_tag(frame: &mut deskrange::source::Frame, near_m: f64, size_m: f64, id: u32) {
    use nalgebra::{SMatrix, SVector};
    let scene = deskrange::synth::Scene::demo().unwrap();
    let cam = scene.camera().unwrap();
    let corners = cam.sheet_corners_px(near_m, size_m, size_m).unwrap();
    let tag = [[-1.0, 1.0], [1.0, 1.0], [1.0, -1.0], [-1.0, -1.0]];
    let mut a = SMatrix::<f64, 8, 8>::zeros();
    let mut b = SVector::<f64, 8>::zeros();
    for (k, (t, p)) in tag.iter().zip(corners).enumerate() {
        let (x, y, u, v) = (t[0], t[1], p[0], p[1]);
        a.row_mut(2 * k)
            .copy_from_slice(&[x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y]);
        a.row_mut(2 * k + 1)
            .copy_from_slice(&[0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y]);
        b[2 * k] = u;
        b[2 * k + 1] = v;
    }
    let hv = a.lu().solve(&b).unwrap();
    let hm = nalgebra::Matrix3::new(hv[0], hv[1], hv[2], hv[3], hv[4], hv[5], hv[6], hv[7], 1.0);
    let inv = hm.try_inverse().unwrap();
    let grid = deskrange::calib::apriltag::TagFamily::Tag36h11
        .pattern(id)
        .unwrap();
    let w = frame.width_px as usize;
    for y in 0..frame.height_px as usize {
        for x in 0..w {
            let mut sum = 0.0;
            let mut inside = false;
            for k in 0..16 {
                let p = inv
                    * nalgebra::Vector3::new(
                        x as f64 - 0.375 + 0.25 * f64::from(k % 4),
                        y as f64 - 0.375 + 0.25 * f64::from(k / 4),
                        1.0,
                    );
                let (u, v) = (p.x / p.z, p.y / p.z);
                let (cx, cy) = (((u + 1.0) * 4.0).floor(), ((v + 1.0) * 4.0).floor());
                if cx < -1.0 || cy < -1.0 || cx > 8.0 || cy > 8.0 {
                    sum += f64::NAN;
                    continue;
                }
                inside = true;
                let white = cx < 0.0
                    || cy < 0.0
                    || cx >= 8.0
                    || cy >= 8.0
                    || grid[cy as usize][cx as usize];
                sum += if white { 220.0 } else { 30.0 };
            }
            if inside && sum.is_finite() {
                let v = (sum / 16.0) as u8;
                frame.rgba[(y * w + x) * 4..(y * w + x) * 4 + 3].copy_from_slice(&[v, v, v]);
            }
        }
    }
}

/// *Find the tag* with two tags in view: both, each of the size typed, give one plane.
#[test]
fn find_the_tag_fits_every_tag_in_view() {
    let mut h = harness_sized(
        AppArgs::default(),
        State::default(),
        egui::vec2(1400.0, 1500.0),
    );
    calibrate_demo(&mut h);
    let mut frame = (**h.state().work.playback.shown.as_ref().unwrap()).clone();
    draw_tag(&mut frame, 0.70, 0.08, 17);
    draw_tag(&mut frame, 0.95, 0.08, 23);
    h.state_mut().work.playback.shown = Some(std::sync::Arc::new(frame));
    h.run_steps(2);
    h.get_by_label("Sheet calibration (no tape measure)")
        .click();
    h.run_steps(10);
    h.state_mut().work.sheet.tag_size = "8cm".to_owned();
    h.get_by_label("Find the tag").click();
    h.run_steps(5);
    h.get_by_label_contains("2 tags (ids ");
    assert_eq!(h.state().work.sheet.tags.len(), 2);
    let mut ids: Vec<u32> = h.state().work.sheet.tags.iter().map(|t| t.id).collect();
    ids.sort_unstable();
    assert_eq!(ids, [17, 23]);
    h.get_by_label_contains("H = 0.60");
    // Picking corners by hand leaves the tags.
    h.get_by_label("Pick sheet corners").click();
    h.run_steps(2);
    assert!(h.state().work.sheet.tags.is_empty());
}

/// *Find the tag*: a tag36h11 tag drawn onto the demo's table (lens distortion aside) is found
/// on the frame on screen and calibrates H and θ through the sheet machinery.
#[test]
fn find_the_tag_calibrates_the_plane_from_the_frame_on_screen() {
    let mut h = harness_sized(
        AppArgs::default(),
        State::default(),
        egui::vec2(1400.0, 1500.0),
    );
    calibrate_demo(&mut h);
    let mut frame = (**h.state().work.playback.shown.as_ref().unwrap()).clone();
    draw_tag(&mut frame, 0.80, 0.10, 17);
    h.state_mut().work.playback.shown = Some(std::sync::Arc::new(frame));
    h.run_steps(2);
    // Re-marking by the tag: the table moved, so the old plane is set aside and the tag gives the
    // new one (no marker clicked, no tape measure).
    h.get_by_label("The table height changed…").click();
    h.run_steps(2);
    assert!(h.state().work.eval.calibration.is_err(), "H cleared");
    h.get_by_label("Sheet calibration (no tape measure)")
        .click();
    h.run_steps(10);
    h.get_by_label("Find the tag").click();
    h.run_steps(5);
    h.get_by_label_contains("tag id 17 found");
    assert_eq!(h.state().work.sheet.corners_px.len(), 4);
    assert_eq!(h.state().work.sheet.size_m, Some((0.1, 0.1)));
    h.get_by_label_contains("H = 0.60");
    h.get_by_label("Apply to the profile (plane model)").click();
    h.run_steps(3);
    let cal = h
        .state()
        .work
        .eval
        .calibration
        .as_ref()
        .expect("complete")
        .clone();
    assert!(
        (cal.camera_height_m() - 0.6).abs() < 5e-3,
        "{}",
        cal.camera_height_m()
    );
    assert!((cal.tilt_rad().to_degrees() - 35.0).abs() < 0.3);
    // The re-marking compares the old and the new profile and keeps the new one.
    h.get_by_label("Keep the new profile").click();
    h.run_steps(2);
    assert!(h.state().work.dialogs.remark.is_none());
    assert!(h.state().work.eval.calibration.is_ok());

    // Live: the finder looks at each new frame on a worker thread; the frame on screen is one.
    h.state_mut().work.sheet.corners_px.clear();
    h.get_by_label("Keep finding it on each new frame (live)")
        .click();
    let start = std::time::Instant::now();
    while h.state().work.tag_finder.counts.0 == 0 || h.state().work.tag_finder.is_busy() {
        assert!(
            start.elapsed().as_secs() < 60,
            "the live finder never answered"
        );
        h.step();
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    assert_eq!(h.state().work.tag_finder.counts, (1, 1));
    assert_eq!(h.state().work.sheet.corners_px.len(), 4);
    h.run_steps(2);
    h.get_by_label_contains("tag id 17 found");
    // The same frame is not looked at again.
    h.run_steps(5);
    assert_eq!(h.state().work.tag_finder.counts.0, 1);
}
