//! Path dialogs, the unsaved-changes question, and the re-marking comparison.

use crate::intrinsics_io::ExportFormat;
use crate::ui::work::Purpose;
use crate::ui::{App, Command, theme};

/// The title of the path dialog asked for this.
fn purpose_title(p: Purpose) -> &'static str {
    match p {
        Purpose::OpenProfile => "Open profile",
        Purpose::SaveProfileAs => "Save profile as",
        Purpose::Export => "Export profile",
        Purpose::ImportIntrinsics => "Import intrinsics (ROS camera_info / OpenCV YAML / JSON)",
        Purpose::OpenImages => "Open images (a file, a folder or a glob)",
        Purpose::OpenDetections => "Open detections (JSONL)",
        Purpose::OpenSession => "Open session (a folder under sessions/)",
        Purpose::SaveSession => "Save session as sessions/<name>",
    }
}

/// Path dialogs, the unsaved-changes question, the re-marking comparison.
pub fn dialogs_ui(ctx: &egui::Context, app: &mut App, commands: &mut Vec<Command>) {
    if let Some(mut d) = app.work.dialogs.path.take() {
        let mut keep = true;
        egui::Window::new(purpose_title(d.purpose))
            .collapsible(false)
            .show(ctx, |ui| {
                ui.horizontal(|ui| {
                    let l = ui.label(if d.purpose == Purpose::SaveSession {
                        "Name"
                    } else {
                        "Path"
                    });
                    ui.add(
                        egui::TextEdit::singleline(&mut d.path)
                            .desired_width(theme::PATH_FIELD_WIDTH),
                    )
                    .labelled_by(l.id);
                    if d.purpose != Purpose::SaveSession && ui.button("Browse…").clicked() {
                        commands.push(Command::Browse(d.purpose));
                    }
                });
                if d.purpose == Purpose::Export {
                    egui::ComboBox::from_label("Format")
                        .selected_text(format!("{:?}", d.format))
                        .show_ui(ui, |ui| {
                            for f in [
                                ExportFormat::Toml,
                                ExportFormat::Ros,
                                ExportFormat::Opencv,
                                ExportFormat::Json,
                            ] {
                                ui.selectable_value(&mut d.format, f, format!("{f:?}"));
                            }
                        });
                }
                ui.horizontal(|ui| {
                    if ui.button("OK").clicked() && !d.path.trim().is_empty() {
                        let path = std::path::PathBuf::from(d.path.trim());
                        commands.push(match d.purpose {
                            Purpose::OpenProfile => Command::OpenProfile(path),
                            Purpose::SaveProfileAs => Command::SaveProfileAs(path),
                            Purpose::Export => Command::ExportProfile(d.format, path),
                            Purpose::ImportIntrinsics => Command::ImportIntrinsics(path),
                            Purpose::OpenImages => Command::OpenImages(d.path.trim().to_owned()),
                            Purpose::OpenDetections => Command::OpenDetections(path),
                            Purpose::OpenSession => Command::OpenSession(path),
                            Purpose::SaveSession => Command::SaveSession(d.path.trim().to_owned()),
                        });
                        keep = false;
                    }
                    if ui.button("Cancel").clicked() {
                        keep = false;
                    }
                });
            });
        if keep {
            app.work.dialogs.path = Some(d);
        }
    }
    if app.work.dialogs.pending.is_some() {
        egui::Modal::new(egui::Id::unique("deskrange-discard")).show(ctx, |ui| {
            ui.heading("Unsaved changes");
            ui.label("The profile has changes that are not saved. Discard them?");
            ui.horizontal(|ui| {
                if ui.button("Discard changes").clicked() {
                    commands.push(Command::DiscardChanges);
                }
                if ui.button("Keep editing").clicked() {
                    commands.push(Command::KeepEditing);
                }
            });
        });
    }
    if let Some(r) = &app.work.dialogs.remark {
        let before = r.before_eval.clone();
        let after = app.work.eval.clone();
        egui::Window::new("Re-marking: the table height changed")
            .default_width(theme::REMARK_WINDOW_WIDTH)
            .anchor(egui::Align2::RIGHT_BOTTOM, theme::REMARK_WINDOW_OFFSET)
            .show(ctx, |ui| {
            ui.label("Type the new camera height H and click the marker's two ends again. K, θ, W, L' and X_camera are kept.");
            egui::Grid::new("remark_diff").striped(true).show(ui, |ui| {
                ui.strong("field");
                ui.strong("before");
                ui.strong("after");
                ui.end_row();
                for (name, a, b) in profile_diff(&before.profile, &after.profile) {
                    ui.label(name);
                    ui.monospace(a);
                    ui.monospace(b);
                    ui.end_row();
                }
            });
            if let (Ok(c0), Ok(c1)) = (&before.calibration, &after.calibration)
                && let Some((record, _)) = app.current_detections()
            {
                ui.separator();
                ui.strong("How far this frame's distances moved");
                let old = crate::formats::solve_frames(c0, std::slice::from_ref(record));
                let new = crate::formats::solve_frames(c1, std::slice::from_ref(record));
                egui::Grid::new("remark_moves").striped(true).show(ui, |ui| {
                    for ((d, a), b) in record.detections.iter().zip(old.concat()).zip(new.concat()) {
                        ui.label(format!("#{} {}", d.track_id.unwrap_or_default(), d.label.as_deref().unwrap_or("")));
                        match (a, b) {
                            (Ok(a), Ok(b)) => {
                                ui.monospace(format!("{:.4} -> {:.4} m ({:+.1} mm)", a.depth.depth_m, b.depth.depth_m, 1000.0 * (b.depth.depth_m - a.depth.depth_m)));
                            }
                            _ => {
                                ui.label("—");
                            }
                        }
                        ui.end_row();
                    }
                });
            }
            ui.horizontal(|ui| {
                let ready = after.calibration.is_ok();
                if ui.add_enabled(ready, egui::Button::new("Keep the new profile")).clicked() {
                    commands.push(Command::FinishRemark(true));
                }
                if ui.button("Restore the old profile").clicked() {
                    commands.push(Command::FinishRemark(false));
                }
            });
        });
    }
}

/// Every field of two profiles, as text, where they differ.
pub fn profile_diff(
    a: &crate::solver::Profile,
    b: &crate::solver::Profile,
) -> Vec<(String, String, String)> {
    fn flatten(p: &crate::solver::Profile) -> std::collections::BTreeMap<String, String> {
        let mut out = std::collections::BTreeMap::new();
        if let Ok(toml::Value::Table(t)) = toml::Value::try_from(p) {
            for (k, v) in t {
                match v {
                    toml::Value::Table(inner) => {
                        for (k2, v2) in inner {
                            out.insert(format!("{k}.{k2}"), v2.to_string());
                        }
                    }
                    other => {
                        out.insert(k, other.to_string());
                    }
                }
            }
        }
        out
    }
    let (fa, fb) = (flatten(a), flatten(b));
    let mut keys: Vec<&String> = fa.keys().chain(fb.keys()).collect();
    keys.sort();
    keys.dedup();
    keys.into_iter()
        .filter_map(|k| {
            let x = fa.get(k).cloned().unwrap_or_else(|| "—".to_owned());
            let y = fb.get(k).cloned().unwrap_or_else(|| "—".to_owned());
            (x != y).then(|| (k.clone(), x, y))
        })
        .collect()
}
