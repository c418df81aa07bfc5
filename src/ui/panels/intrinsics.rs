//! The intrinsics section of the side panel: K and the distortion typed, or imported from a ROS /
//! OpenCV / JSON file.

use egui::Ui;

use super::{error_for, status_line_ui, text_field_ui};
use crate::ui::work::Purpose;
use crate::ui::{App, Command, theme};

/// Known intrinsics (3D points, undistortion), collapsed until opened.
pub(super) fn intrinsics_section_ui(ui: &mut Ui, app: &mut App, commands: &mut Vec<Command>) {
    egui::CollapsingHeader::new("3. Camera intrinsics")
        .default_open(false)
        .show(ui, |ui| {
            let keys = [
                "camera.width_px",
                "camera.height_px",
                "camera.fx_px",
                "camera.fy_px",
                "camera.cx_px",
                "camera.cy_px",
            ];
            let errors = keys.map(|k| error_for(app, k).map(str::to_owned));
            let c = &mut app.work.form.camera;
            ui.checkbox(&mut c.enabled, "Known intrinsics (3D points, undistortion)");
            if c.enabled {
                for ((label, value), error) in [
                    ("width px", &mut c.width_px),
                    ("height px", &mut c.height_px),
                    ("fx px", &mut c.fx_px),
                    ("fy px", &mut c.fy_px),
                    ("cx px", &mut c.cx_px),
                    ("cy px", &mut c.cy_px),
                ]
                .into_iter()
                .zip(&errors)
                {
                    text_field_ui(ui, label, value, "", error.as_deref());
                }
                ui.label("distortion k1 k2 p1 p2 k3");
                ui.horizontal(|ui| {
                    for d in &mut c.distortion {
                        ui.add(
                            egui::TextEdit::singleline(d)
                                .desired_width(theme::DISTORTION_FIELD_WIDTH),
                        );
                    }
                });
            }
            let error = app
                .work
                .eval
                .calibration
                .as_ref()
                .err()
                .filter(|e| e.field.starts_with("camera"));
            status_line_ui(ui, error.map(|e| (theme::RED, e.message.as_str())));
            if ui.button("Import ROS / OpenCV YAML…").clicked() {
                commands.push(Command::OpenDialog(Purpose::ImportIntrinsics));
            }
        });
}
