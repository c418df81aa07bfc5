//! *View › Smoothed tracks* in the app: the solver's filter runs over the open sequence once the
//! profile calibrates, its points follow the raw ones, the demo's carried cup gets a predicted
//! end while it moves, and every frame draws with the overlay on.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use crate::app::{calibrate_demo, harness, wait_for_frame};

use deskrange::ui::{AppArgs, Command, State};

#[test]
fn smoothed_tracks_follow_the_raw_ones_and_predict_where_they_stop() {
    let mut h = harness(AppArgs::default(), State::default());
    calibrate_demo(&mut h);
    assert!(h.state().work.smoothed.is_empty(), "off by default");
    h.state_mut().state.overlay.smooth = true;
    h.run_steps(2);
    let app = h.state();
    assert_eq!(app.work.smoothed.len(), app.work.detections.len());
    let rows = deskrange::formats::result_records(&app.work.detections, &app.work.outcomes);
    let mut compared = 0;
    let mut ends = 0;
    for (frame, smoothed) in app.work.smoothed.iter().enumerate() {
        assert_eq!(smoothed.len(), app.work.detections[frame].detections.len());
        for (d, s) in app.work.detections[frame].detections.iter().zip(smoothed) {
            let raw = rows
                .iter()
                .find(|r| r.frame == app.work.detections[frame].frame && r.track_id == d.track_id)
                .and_then(|r| r.point_in_world_m);
            if let (Some(s), Some(raw)) = (s, raw) {
                let gap = (0..3)
                    .map(|k| (s.point_in_world_m[k] - raw[k]).powi(2))
                    .sum::<f64>();
                assert!(gap.sqrt() < 0.08, "frame {frame}: {gap}");
                compared += 1;
                ends += usize::from(s.motion_end.is_some());
            }
        }
    }
    assert!(compared >= 40, "{compared}");
    assert!(ends > 0, "the carried cup never got a predicted end");
    // Every frame draws with the overlay on.
    for i in 0..12 {
        h.state_mut().run_command(Command::GoTo(i));
        wait_for_frame(&mut h, i);
    }
    // Off again: nothing kept.
    h.state_mut().state.overlay.smooth = false;
    h.run_steps(2);
    assert!(h.state().work.smoothed.is_empty());
}

#[test]
fn the_table_grid_lies_on_the_calibrated_plane() {
    let mut h = harness(AppArgs::default(), State::default());
    calibrate_demo(&mut h);
    h.state_mut().state.overlay.table_grid = true;
    h.run_steps(2);
    let app = h.state();
    let (_, lines, _) = app.work.table_grid.as_ref().expect("the grid");
    assert!(lines.len() >= 10, "{} lines", lines.len());
    // The projection the grid is drawn with puts the marker's table ends where they were clicked.
    let cal = app.work.eval.calibration.as_ref().unwrap();
    let scene = deskrange::rerun_log::Scene::from_calibration(cal);
    let [a, b] = scene.marker_world_m.unwrap();
    let (l, r) = (
        app.work.form.marker_left_px.unwrap(),
        app.work.form.marker_right_px.unwrap(),
    );
    for (world, clicked) in [(a, l), (b, r)] {
        let px = deskrange::ui::table_grid::pixel_of(cal, world).unwrap();
        assert!(
            (px[0] - clicked[0]).hypot(px[1] - clicked[1]) < 0.05,
            "{px:?} vs {clicked:?}"
        );
    }
    // Every drawn point is near the image (1280×800; the lines stop a quarter beyond it).
    for p in lines.iter().flatten() {
        assert!(
            (-320.0..=1600.0).contains(&p[0]) && (-200.0..=1000.0).contains(&p[1]),
            "{p:?}"
        );
    }
    h.state_mut().state.overlay.table_grid = false;
    h.run_steps(2);
    assert!(h.state().work.table_grid.is_none());
}
