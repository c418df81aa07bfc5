//! *Calibrate camera* in the app, on OpenCV's 13 sample photos opened as a sequence: the board
//! found on each frame off the UI thread, views taken when new, the fit against OpenCV's figure,
//! the worst view dropped, and the intrinsics applied to the profile after its before/after.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use std::path::Path;
use std::time::{Duration, Instant};

use crate::app::{harness_sized, wait_for_frame};

use deskrange::ui::{App, AppArgs, Command, State};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable as _;

fn step_until(h: &mut Harness<'_, App>, what: &str, done: impl Fn(&App) -> bool) {
    let start = Instant::now();
    while !done(h.state()) {
        assert!(start.elapsed() < Duration::from_secs(60), "never: {what}");
        h.step();
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn a_chessboard_calibrates_the_camera_in_the_app() {
    let photos = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/chessboard/left*.jpg")
        .display()
        .to_string();
    let args = AppArgs {
        images: Some(photos),
        ..AppArgs::default()
    };
    let mut h = harness_sized(args, State::default(), egui::vec2(1400.0, 2600.0));
    wait_for_frame(&mut h, 0);
    h.get_by_label("Calibrate camera (chessboard)").click();
    h.run_steps(2);
    h.get_by_label("Find the board and take views when it is still and new")
        .click();
    h.state_mut().work.camera_calib.min_change = 0.05;
    for i in 0..13 {
        h.state_mut().run_command(Command::GoTo(i));
        wait_for_frame(&mut h, i);
        step_until(&mut h, "the board looked for", |a| {
            let c = &a.work.camera_calib;
            !c.is_busy() && c.last.as_ref().is_some_and(|(k, _)| k.0 == i)
        });
        let found = h.state().work.camera_calib.last.as_ref().unwrap().1.clone();
        assert_eq!(
            found.map(|c| c.len()),
            Some(54),
            "frame {i}: the whole board"
        );
    }
    h.run_steps(2);
    let views = h.state().work.camera_calib.views.len();
    assert!(views >= 8, "{views} views taken");
    h.get_by_label(&format!("Calibrate ({views} views)"))
        .click();
    step_until(&mut h, "the fit", |a| a.work.camera_calib.fit.is_some());
    let fit = h.state().work.camera_calib.fit.clone().unwrap().unwrap();
    h.run_steps(2);
    assert!((fit.fx_px / 536.07 - 1.0).abs() < 0.01, "fx {}", fit.fx_px);
    assert!(fit.rms_px < 0.6, "RMS {}", fit.rms_px);
    // The worst view is marked and can be dropped; the fit then has to be made again.
    assert!(h.query_by_label_contains("(worst)").is_some());
    let worst = fit
        .per_view_rms_px
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .unwrap()
        .0;
    h.state_mut().work.camera_calib.drop_view(worst);
    assert_eq!(h.state().work.camera_calib.views.len(), views - 1);
    assert!(h.state().work.camera_calib.fit.is_none());
    h.run_steps(2);
    h.get_by_label(&format!("Calibrate ({} views)", views - 1))
        .click();
    step_until(&mut h, "the second fit", |a| {
        a.work.camera_calib.fit.is_some()
    });
    let fit = h.state().work.camera_calib.fit.clone().unwrap().unwrap();
    h.run_steps(2);
    // Its before/after, then applied.
    h.get_by_label("Use these intrinsics…").click();
    h.run_steps(2);
    let (_, diff) = h.state().work.camera_calib.proposal.clone().unwrap();
    assert!(
        diff.iter().any(|(field, _, _)| field == "camera.fx_px"),
        "{diff:?}"
    );
    h.get_by_label("Apply to the profile").click();
    h.run_steps(2);
    let camera = h.state().work.eval.profile.camera.clone().unwrap();
    assert!(
        (camera.fx_px - fit.fx_px).abs() < 1e-9,
        "{} vs {}",
        camera.fx_px,
        fit.fx_px
    );
    assert_eq!((camera.width_px, camera.height_px), (640, 480));
}
