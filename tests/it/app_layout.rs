//! What the operator sees hold still: the calibration form's fields stay where they are while a
//! message beside or below them comes and goes, the image fills its panel (and follows it when the
//! window is resized) until the operator zooms, and `gui --profile P` alone says what to open.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::float_cmp)]

use crate::app::{calibrate_demo, harness, type_into, wait_for_frame};

use deskrange::ui::{App, AppArgs, State};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable as _;

/// The fields and buttons whose places must not change, and their rectangles now.
fn places(h: &Harness<'_, App>) -> Vec<(&'static str, egui::Rect)> {
    [
        "Camera height H",
        "Camera tilt θ",
        "Marker width W",
        "Marker distance L'",
        "Camera offset X",
        "Camera roll φ",
        "The table height changed…",
    ]
    .into_iter()
    .map(|label| (label, h.get_by_label(label).rect()))
    .collect()
}

fn assert_same_places(before: &[(&str, egui::Rect)], h: &Harness<'_, App>, when: &str) {
    for ((label, was), (_, now)) in before.iter().zip(places(h)) {
        let moved = (was.min - now.min)
            .length()
            .max((was.max - now.max).length());
        // Within half a point (egui rounds layout to 1/32 point): nothing a click notices.
        assert!(
            moved < 0.5,
            "{label} moved by {moved} points when {when}: {was:?} → {now:?}"
        );
    }
}

#[test]
fn the_form_holds_still_while_messages_come_and_go() {
    let mut h = harness(AppArgs::default(), State::default());
    calibrate_demo(&mut h);
    assert!(h.state().work.eval.calibration.is_ok());
    let calibrated = places(&h);

    // A bad height: its message appears (a red ! beside the field, in full on the status line).
    type_into(&mut h, "Camera height H", "x");
    h.run_steps(2);
    let e = h.state().work.eval.calibration.as_ref().unwrap_err();
    assert_eq!(e.field, "workspace.camera_height_m");
    assert!(h.query_by_label("!").is_some(), "the field is marked");
    assert!(
        h.query_by_label_contains("Not calibrated yet: ").is_some(),
        "the status line says why"
    );
    assert_same_places(&calibrated, &h, "the height's message appeared");

    // Fixed again: the message goes, nothing moves back.
    h.get_by_label("Camera height H").focus();
    h.step();
    h.key_press(egui::Key::End);
    h.key_press(egui::Key::Backspace);
    h.run_steps(3);
    assert!(
        h.state().work.eval.calibration.is_ok(),
        "60 cm again: {:?}",
        h.state().work.form.camera_height
    );
    assert!(h.query_by_label("!").is_none());
    assert_same_places(&calibrated, &h, "the height's message went");

    // The marker's prompt and its error, above the fields, take their reserved row.
    h.get_by_label("Pick marker ends").click();
    h.run_steps(2);
    assert!(h.query_by_label_contains("Click the left end").is_some());
    assert_same_places(&calibrated, &h, "the marker's prompt appeared");
    h.get_by_label("Clear marker").click();
    h.run_steps(3);
    assert!(h.state().work.form.marker_left_px.is_none());
    assert_same_places(&calibrated, &h, "the marker was cleared");
}

#[test]
fn the_image_fills_its_panel_and_follows_it_until_zoomed() {
    let mut h = harness(AppArgs::default(), State::default());
    wait_for_frame(&mut h, 0);
    h.run_steps(2);
    let fills = |h: &Harness<'_, App>| {
        let v = &h.state().work.view;
        let [w, ht] = v.image_size;
        let want = (v.rect.width() / w as f32).min(v.rect.height() / ht as f32);
        ((v.zoom - want).abs() < 1e-4, v.zoom, want)
    };
    let (ok, zoom, want) = fills(&h);
    assert!(ok, "zoom {zoom}, fitted {want}");
    // The window grows: the image grows with it.
    h.set_size(egui::vec2(1800.0, 1100.0));
    h.run_steps(3);
    let (ok, zoom2, want2) = fills(&h);
    assert!(
        ok && zoom2 > zoom,
        "zoom {zoom2}, fitted {want2}, before {zoom}"
    );
}

#[test]
fn a_profile_alone_says_what_to_open() {
    let dir = tempfile::tempdir().unwrap();
    let profile = dir.path().join("bench.toml");
    std::fs::write(&profile, deskrange::ui::demo::START_PROFILE).unwrap();
    let args = AppArgs {
        profile: Some(profile.clone()),
        ..AppArgs::default()
    };
    let mut h = harness(args, State::default());
    h.run_steps(3);
    assert!(h.state().work.profile_path.is_some(), "the profile opened");
    assert!(
        h.query_by_label_contains("bench.toml is open").is_some(),
        "the view names the profile"
    );
    assert!(h.query_by_label_contains("No frame yet").is_some());
    // Its buttons work: the demo's frames open.
    h.get_by_label("Load demo").click();
    wait_for_frame(&mut h, 0);
    assert!(h.query_by_label_contains("No frame yet").is_none());
}
