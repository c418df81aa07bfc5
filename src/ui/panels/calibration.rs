//! The calibration sections of the side panel: the profile's name, the marker's bottom edge, and
//! the operator's measurements (H, θ, W, L', X, φ).

use egui::Ui;

use super::{error_for, mono_line_ui, status_line_ui, text_field_ui};
use crate::ui::work::End;
use crate::ui::{App, Command, theme};

/// Marker ends closer than this to the edge's row count as horizontal, degrees.
const MARKER_LEVEL_TOLERANCE_DEG: f64 = 1.0;

fn marker_end_ui(ui: &mut Ui, label: &str, value: &mut Option<[f64; 2]>) {
    ui.horizontal(|ui| {
        ui.label(label);
        match value {
            Some(p) => {
                ui.add(
                    egui::DragValue::new(&mut p[0])
                        .speed(theme::MARKER_DRAG_SPEED_PX)
                        .fixed_decimals(2)
                        .prefix("u "),
                );
                ui.add(
                    egui::DragValue::new(&mut p[1])
                        .speed(theme::MARKER_DRAG_SPEED_PX)
                        .fixed_decimals(2)
                        .prefix("v "),
                );
            }
            None => {
                ui.weak("not clicked");
            }
        }
    });
}

/// The marker's edge: two summary rows (raw, undistorted) and one row for what needs the
/// operator (the end to click, the marker's error, a marker off horizontal). The three rows are
/// always there, empty when there is nothing to say, so the fields below hold still.
fn marker_summary_ui(ui: &mut Ui, app: &App) {
    let ends = app
        .work
        .form
        .marker_left_px
        .zip(app.work.form.marker_right_px);
    let raw = ends.map(|(l, r)| {
        format!(
            "raw Δu {:.2} px, v {:.2} px",
            (r[0] - l[0]).abs(),
            0.5 * (l[1] + r[1])
        )
    });
    let marker = ends
        .and(app.work.eval.calibration.as_ref().ok())
        .and_then(|cal| cal.marker());
    let undistorted = marker.map(|m| {
        format!(
            "Δu_mark {:.3} px, v_mark {:.3} px (undistorted)",
            m.width_px, m.bottom_v_px
        )
    });
    let tilt_deg = marker
        .and_then(|m| m.ends_px)
        .map(|[ul, ur]| (ur[1] - ul[1]).atan2(ur[0] - ul[0]).to_degrees())
        .filter(|t| t.abs() > MARKER_LEVEL_TOLERANCE_DEG);
    let attention = if let Some(end) = app.work.pointer.pick {
        Some((
            theme::MARKER,
            format!(
                "Click the {} end of the marker's bottom edge",
                if end == End::Left { "left" } else { "right" }
            ),
        ))
    } else if let Some(e) = error_for(app, "marker") {
        Some((theme::RED, e.to_owned()))
    } else {
        tilt_deg.map(|tilt| {
            (
                theme::AIR,
                format!(
                    "The marker's bottom edge is {tilt:.1}° off horizontal in the image: check that the marker lies square to the camera's heading, or that the camera has no roll (the paper's model assumes none)."
                ),
            )
        })
    };
    mono_line_ui(ui, raw);
    mono_line_ui(ui, undistorted);
    status_line_ui(ui, attention.as_ref().map(|(c, t)| (*c, t.as_str())));
}

/// The profile's name and the marker: pick its ends on the image, or type or drag them.
pub(super) fn marker_section_ui(ui: &mut Ui, app: &mut App, commands: &mut Vec<Command>) {
    ui.heading("Calibration");
    let name_error = error_for(app, "schema").map(str::to_owned);
    text_field_ui(
        ui,
        "Profile name",
        &mut app.work.form.name,
        "bench-a",
        name_error.as_deref(),
    );
    ui.separator();
    ui.strong("1. Marker: its bottom edge");
    ui.horizontal(|ui| {
        if ui.button("Pick marker ends").clicked() {
            commands.push(Command::PickMarker);
        }
        if ui.button("Clear marker").clicked() {
            commands.push(Command::ClearMarker);
        }
    });
    marker_end_ui(ui, "Left ", &mut app.work.form.marker_left_px);
    marker_end_ui(ui, "Right", &mut app.work.form.marker_right_px);
    marker_summary_ui(ui, app);
}

/// The operator's measurements, and L (Eq. 13) once they calibrate.
pub(super) fn workspace_section_ui(ui: &mut Ui, app: &mut App) {
    ui.strong("2. Workspace (m, cm or mm; degrees)");
    let f = &mut app.work.form;
    let errors: Vec<Option<String>> = [
        "workspace.camera_height_m",
        "workspace.camera_tilt_deg",
        "workspace.marker_width_m",
        "workspace.marker_distance_m",
        "workspace.camera_offset_m",
        "workspace.camera_roll_deg",
    ]
    .iter()
    .map(|field| match &app.work.eval.calibration {
        Err(e) if e.field == *field => Some(e.message.clone()),
        _ => None,
    })
    .collect();
    let err = |i: usize| errors.get(i).and_then(Option::as_deref);
    text_field_ui(
        ui,
        "Camera height H",
        &mut f.camera_height,
        "e.g. 58 cm",
        err(0),
    );
    text_field_ui(ui, "Camera tilt θ", &mut f.camera_tilt, "e.g. 30°", err(1));
    text_field_ui(
        ui,
        "Marker width W",
        &mut f.marker_width,
        "e.g. 6.3 cm",
        err(2),
    );
    text_field_ui(
        ui,
        "Marker distance L'",
        &mut f.marker_distance,
        "90 cm",
        err(3),
    );
    text_field_ui(
        ui,
        "Camera offset X",
        &mut f.camera_offset,
        "0 m if unset",
        err(4),
    );
    text_field_ui(ui, "Camera roll φ", &mut f.camera_roll, "none (0°)", err(5));
    // Three rows, always: L, the marker's depth, and the calibration's state (its error in full
    // on hover when it is longer than the panel).
    let (l_row, depth_row, state_row) = match &app.work.eval.calibration {
        Ok(cal) => match cal.l_m() {
            Some(l_m) => (
                Some(format!("L (Eq. 13) = {l_m:.4} m")),
                Some(format!(
                    "marker depth L·cos θ = {:.4} m",
                    l_m * cal.tilt_rad().cos()
                )),
                (theme::DESK, "Calibrated: distances are live.".to_owned()),
            ),
            None => (
                Some("no marker: the table plane alone gives the distances".to_owned()),
                None,
                (theme::DESK, "Calibrated: distances are live.".to_owned()),
            ),
        },
        Err(e) => (
            None,
            None,
            (theme::AIR, format!("Not calibrated yet: {}", e.message)),
        ),
    };
    mono_line_ui(ui, l_row);
    mono_line_ui(ui, depth_row);
    let (color, text) = &state_row;
    status_line_ui(ui, Some((*color, text.as_str())));
}
