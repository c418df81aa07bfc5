//! The *Robot: register it* section: the touch-point registration of `calibrate robot --touch`
//! in the app. The touch table is typed or pasted as the CLI's CSV (`world_x_m,…,robot_z_m`,
//! one touched point a line: e.g. the tag's corners, (±s/2, ±s/2, 0) in a tag-anchored world),
//! *Fit* runs the same rigid fit and lists each point's residual with the largest marked, and
//! *Apply* writes `[robot]` into the profile (its frame name as typed), after which every output
//! is in the robot's base frame. The gripper-tag registration is the command line's
//! (`calibrate robot --gripper-tag`).

use egui::Ui;

use crate::solver::profile::{DEFAULT_ROBOT_FRAME, RobotSection};
use crate::solver::robot::{RobotFit, fit_robot_from_world};

/// The section's state.
#[derive(Debug, Default)]
pub struct RobotRegister {
    /// The touch table as typed or pasted (the CLI's CSV).
    pub csv: String,
    /// The frame name to write (empty: the profile's, else `base_link`).
    pub frame: String,
    /// The last fit, or why there is none.
    pub fit: Option<Result<RobotFit, String>>,
}

/// The touch-point table's header, as the CLI's (`calibrate robot --touch`).
pub fn touch_header() -> String {
    crate::cli::calibrate_robot::TOUCH_HEADER.join(",")
}

/// Fit `[robot]` to the touch table as typed.
///
/// # Errors
/// The table's first wrong line and column, or why the points fix no rigid transform.
pub fn fit_table(csv: &str) -> Result<RobotFit, String> {
    let pairs = crate::cli::calibrate_robot::parse_touch_csv(csv, "the touch table")
        .map_err(|e| e.to_string())?;
    fit_robot_from_world(&pairs).map_err(|e| format!("the touch table: {e}"))
}

/// The section.
pub fn robot_register_ui(ui: &mut Ui, app: &mut super::App) {
    egui::CollapsingHeader::new("Robot: register it (touch points)").show(ui, |ui| {
        match &app.work.form.passthrough.robot {
            Some(r) => {
                ui.label(format!(
                    "[robot] frame {}: every output is in the robot's base frame{}",
                    r.frame,
                    r.residual_m
                        .map_or_else(String::new, |e| format!(" (fit RMS {:.2} mm)", e * 1e3))
                ));
                if ui.button("Remove [robot]").clicked() {
                    app.work.form.passthrough.robot = None;
                }
            }
            None => {
                ui.label("no [robot]: outputs are in the World frame (the table's)");
            }
        }
        ui.label(format!(
            "touched points, one a line (world point as this profile's World frame gives it, \
             robot point as the robot reports its tool tip), header {}",
            touch_header()
        ));
        let reg = &mut app.work.robot_register;
        ui.add(
            egui::TextEdit::multiline(&mut reg.csv)
                .hint_text(touch_header())
                .desired_rows(6)
                .code_editor(),
        );
        ui.horizontal(|ui| {
            ui.label("robot frame");
            ui.add(
                egui::TextEdit::singleline(&mut reg.frame)
                    .hint_text(DEFAULT_ROBOT_FRAME)
                    .desired_width(100.0),
            );
            if ui.button("Fit").clicked() {
                reg.fit = Some(fit_table(&reg.csv));
            }
        });
        let mut apply = None;
        match &reg.fit {
            Some(Ok(fit)) => {
                for (i, e) in fit.residuals_m.iter().enumerate() {
                    let mark = if i == fit.worst_point {
                        "  (the largest)"
                    } else {
                        ""
                    };
                    ui.label(format!("point {}: {:.3} mm{mark}", i + 1, e * 1e3));
                }
                ui.label(format!(
                    "RMS residual {:.3} mm over {} points",
                    fit.rms_residual_m * 1e3,
                    fit.residuals_m.len()
                ));
                if ui.button("Apply [robot] to the profile").clicked() {
                    apply = Some(fit.clone());
                }
            }
            Some(Err(e)) => {
                ui.colored_label(ui.visuals().error_fg_color, e);
            }
            None => {}
        }
        if let Some(fit) = apply {
            let typed = app.work.robot_register.frame.trim();
            let frame = crate::cli::calibrate_robot::robot_frame_name(
                (!typed.is_empty()).then_some(typed),
                app.work.form.passthrough.robot.as_ref(),
            );
            app.work.form.passthrough.robot = Some(RobotSection {
                frame,
                robot_from_world: fit.robot_from_world.to_matrix_row_major().to_vec(),
                residual_m: Some(fit.rms_residual_m),
            });
        }
    });
}
