//! The calibration sections of the side panel: the profile's name, the marker's bottom edge, and
//! the operator's measurements (H, θ, W, L', X, φ).

use egui::Ui;

use super::{error_for, text_field_ui};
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

/// The marker's edge in the undistorted image and whether it is level.
fn marker_summary_ui(ui: &mut Ui, app: &App) {
    let (Some(l), Some(r)) = (app.work.form.marker_left_px, app.work.form.marker_right_px) else {
        return;
    };
    ui.monospace(format!(
        "raw Δu {:.2} px, v {:.2} px",
        (r[0] - l[0]).abs(),
        0.5 * (l[1] + r[1])
    ));
    if let Ok(cal) = &app.work.eval.calibration
        && let Some(m) = cal.marker()
    {
        ui.monospace(format!(
            "Δu_mark {:.3} px, v_mark {:.3} px (undistorted)",
            m.width_px, m.bottom_v_px
        ));
        if let Some([ul, ur]) = m.ends_px {
            let tilt = (ur[1] - ul[1]).atan2(ur[0] - ul[0]).to_degrees();
            if tilt.abs() > MARKER_LEVEL_TOLERANCE_DEG {
                ui.colored_label(
                    theme::AIR,
                    format!(
                        "The marker's bottom edge is {tilt:.1}° off horizontal in the image: check that the marker lies square to the camera's heading, or that the camera has no roll (the paper's model assumes none)."
                    ),
                );
            }
        }
    }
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
    if let Some(end) = app.work.pointer.pick {
        ui.colored_label(
            theme::MARKER,
            format!(
                "Click the {} end of the marker's bottom edge",
                if end == End::Left { "left" } else { "right" }
            ),
        );
    }
    marker_end_ui(ui, "Left ", &mut app.work.form.marker_left_px);
    marker_end_ui(ui, "Right", &mut app.work.form.marker_right_px);
    if let Some(e) = error_for(app, "marker").map(str::to_owned) {
        ui.colored_label(theme::RED, e);
    }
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
    match &app.work.eval.calibration {
        Ok(cal) => {
            match cal.l_m() {
                Some(l_m) => {
                    ui.monospace(format!("L (Eq. 13) = {l_m:.4} m"));
                    ui.monospace(format!(
                        "marker depth L·cos θ = {:.4} m",
                        l_m * cal.tilt_rad().cos()
                    ));
                }
                None => {
                    ui.monospace("no marker: the table plane alone gives the distances");
                }
            }
            ui.colored_label(theme::DESK, "Calibrated: distances are live.");
        }
        Err(e) => {
            ui.colored_label(theme::AIR, format!("Not calibrated yet: {}", e.message));
        }
    }
}
