//! The panels of the app. Each draws into a `Ui` and pushes [`Command`]s; none does I/O.

use egui::{
    Color32, Key, KeyboardShortcut, Modifiers, RichText, Sense, Stroke, StrokeKind, Ui, vec2,
};

use super::{App, Command, End, Level, Purpose};
use crate::formats::FrameRecord;
use crate::intrinsics_io::ExportFormat;
use crate::solver::{DetectionError, Solution, Support};

pub(super) const RED: Color32 = Color32::from_rgb(230, 70, 60);
pub(super) const DESK: Color32 = Color32::from_rgb(70, 210, 110);
pub(super) const AIR: Color32 = Color32::from_rgb(255, 170, 40);
const MARKER: Color32 = Color32::from_rgb(255, 60, 200);
/// Marker ends closer than this to the edge's row count as horizontal, degrees.
pub const MARKER_LEVEL_TOLERANCE_DEG: f64 = 1.0;

/// Sort columns of the results table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SortKey {
    /// Track id.
    Track,
    /// Label.
    Label,
    /// Depth.
    Depth,
    /// σ.
    Sigma,
}

/// Keyboard shortcuts: Ctrl+O open, Ctrl+S save, Ctrl+Shift+S save as, ←/→ frames, Space
/// play/pause, F fit (the single keys only while no text field has focus).
pub fn shortcuts(ctx: &egui::Context, commands: &mut Vec<Command>) {
    let save_as = KeyboardShortcut::new(Modifiers::COMMAND | Modifiers::SHIFT, Key::S);
    let save = KeyboardShortcut::new(Modifiers::COMMAND, Key::S);
    let open = KeyboardShortcut::new(Modifiers::COMMAND, Key::O);
    let typing = ctx.memory(|m| m.focused().is_some());
    ctx.input_mut(|i| {
        if i.consume_shortcut(&save_as) {
            commands.push(Command::SaveProfileAs(std::path::PathBuf::new()));
        } else if i.consume_shortcut(&save) {
            commands.push(Command::SaveProfile);
        }
        if i.consume_shortcut(&open) {
            commands.push(Command::OpenProfile(std::path::PathBuf::new()));
        }
        if !typing {
            if i.consume_key(Modifiers::NONE, Key::ArrowRight) {
                commands.push(Command::Step(1));
            }
            if i.consume_key(Modifiers::NONE, Key::ArrowLeft) {
                commands.push(Command::Step(-1));
            }
            if i.consume_key(Modifiers::NONE, Key::Space) {
                commands.push(Command::TogglePlay);
            }
            if i.consume_key(Modifiers::NONE, Key::F) {
                commands.push(Command::ZoomFit);
            }
        }
    });
}

/// Files dropped on the window: a profile (.toml), detections (.jsonl), intrinsics (.yaml/.yml),
/// a session folder, or images.
pub fn dropped_files(ctx: &egui::Context, commands: &mut Vec<Command>) {
    let dropped: Vec<std::path::PathBuf> = ctx.input(|i| {
        i.raw
            .dropped_files
            .iter()
            .map(|f| f.path().to_path_buf())
            .filter(|p| !p.as_os_str().is_empty())
            .collect()
    });
    if dropped.is_empty() {
        return;
    }
    let mut images = Vec::new();
    for path in dropped {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .unwrap_or_default();
        match ext.as_str() {
            "toml" => commands.push(Command::OpenProfile(path)),
            "jsonl" => commands.push(Command::OpenDetections(path)),
            "yaml" | "yml" => commands.push(Command::ImportIntrinsics(path)),
            _ if path.join("session.toml").is_file() => commands.push(Command::OpenSession(path)),
            _ if path.is_dir() => commands.push(Command::OpenImages(path.display().to_string())),
            _ => images.push(path),
        }
    }
    if !images.is_empty() {
        images.sort();
        commands.push(Command::OpenImagePaths(images));
    }
}

/// Menus and playback controls.
pub fn top_bar_ui(ui: &mut Ui, app: &mut App, commands: &mut Vec<Command>) {
    egui::Panel::top("top_bar").show(ui, |ui| {
        egui::MenuBar::new().ui(ui, |ui| {
            ui.menu_button("File", |ui| {
                if ui.button("Open profile…").clicked() {
                    app.open_dialog(Purpose::OpenProfile);
                }
                if ui.button("Save profile").clicked() {
                    commands.push(Command::SaveProfile);
                }
                if ui.button("Save profile as…").clicked() {
                    app.open_dialog(Purpose::SaveProfileAs);
                }
                if ui.button("Export…").clicked() {
                    app.open_dialog(Purpose::Export);
                }
                if ui.button("Import intrinsics…").clicked() {
                    app.open_dialog(Purpose::ImportIntrinsics);
                }
                ui.separator();
                if ui.button("Open images…").clicked() {
                    app.open_dialog(Purpose::OpenImages);
                }
                if ui.button("Open detections…").clicked() {
                    app.open_dialog(Purpose::OpenDetections);
                }
                ui.separator();
                if ui.button("Save session…").clicked() {
                    app.open_dialog(Purpose::SaveSession);
                }
                if ui.button("Open session…").clicked() {
                    app.open_dialog(Purpose::OpenSession);
                }
                if ui.button("Load demo").clicked() {
                    commands.push(Command::LoadDemo);
                }
            });
            ui.menu_button("View", |ui| {
                let o = &mut app.state.overlay;
                ui.checkbox(&mut o.boxes, "Boxes");
                ui.checkbox(&mut o.labels, "Labels");
                ui.checkbox(&mut o.contact, "Contact points");
                ui.checkbox(&mut o.errors, "Failed detections");
                ui.checkbox(&mut o.marker, "Marker");
                ui.checkbox(&mut o.grid, "Pixel grid");
                ui.checkbox(&mut app.state.show_table, "Results table");
                if ui.button("Zoom to fit (F)").clicked() {
                    commands.push(Command::ZoomFit);
                }
            });
            ui.separator();
            let n = app.work.frame_count;
            if ui
                .button("Previous")
                .on_hover_text("Left arrow key")
                .clicked()
            {
                commands.push(Command::Step(-1));
            }
            let play = if app.work.playing { "Pause" } else { "Play" };
            if ui.button(play).on_hover_text("Space").clicked() {
                commands.push(Command::TogglePlay);
            }
            if ui.button("Next").on_hover_text("Right arrow key").clicked() {
                commands.push(Command::Step(1));
            }
            if n > 1 {
                let mut i = app.work.current;
                let r = ui.add(egui::Slider::new(&mut i, 0..=n - 1).show_value(false));
                if r.changed() {
                    commands.push(Command::GoTo(i));
                }
            }
            ui.label(format!(
                "frame {} / {n}",
                if n == 0 { 0 } else { app.work.current + 1 }
            ));
            ui.separator();
            let dirty = if app.is_dirty() { " • unsaved" } else { "" };
            let name = app
                .work
                .profile_path
                .as_ref()
                .map_or_else(|| "unsaved profile".to_owned(), |p| p.display().to_string());
            ui.label(format!("{name}{dirty}"));
        });
    });
}

/// Cursor position, zoom, frame rate, skipped frames, the last message.
pub fn status_bar_ui(ui: &mut Ui, app: &App) {
    egui::Panel::bottom("status_bar").show(ui, |ui| {
        ui.horizontal(|ui| {
            match app.work.cursor_px {
                Some([u, v]) => ui.monospace(format!("u {u:8.2}  v {v:8.2} px")),
                None => ui.monospace("u     —     v     —   px"),
            };
            ui.separator();
            ui.label(format!("zoom {:.0} %", app.work.view.zoom * 100.0));
            ui.separator();
            ui.label(format!("{:.0} fps", app.work.fps.fps()));
            if let Some(run) = &app.work.live {
                ui.separator();
                ui.label(format!("live {:.0} fps", run.fps.fps()));
                if let Some((mean, p95)) = run.latency.mean_p95_ms() {
                    ui.label(format!("decode to overlay {mean:.1} ms (p95 {p95:.1})"));
                }
                let dropped = run
                    .live
                    .stats
                    .dropped
                    .load(std::sync::atomic::Ordering::Relaxed)
                    + run.ui_dropped();
                if dropped > 0 {
                    ui.colored_label(AIR, format!("{dropped} dropped"));
                }
            }
            if let Some(l) = &app.work.rerun {
                let c = l.counts();
                ui.separator();
                ui.label(format!("Rerun {} logged", c.logged));
                if c.dropped > 0 {
                    ui.colored_label(AIR, format!("{} dropped", c.dropped));
                }
            }
            if !app.work.failed_frames.is_empty() {
                ui.separator();
                ui.colored_label(
                    AIR,
                    format!(
                        "{} frame(s) skipped (unreadable)",
                        app.work.failed_frames.len()
                    ),
                );
            }
            ui.separator();
            ui.label(&app.work.source_label);
            if let Some(m) = app.work.messages.last() {
                ui.separator();
                let color = match m.level {
                    Level::Info => ui.visuals().text_color(),
                    Level::Warning => AIR,
                    Level::Error => RED,
                };
                ui.colored_label(color, &m.text);
            }
        });
    });
}

fn error_for<'a>(app: &'a App, field: &str) -> Option<&'a str> {
    match &app.work.eval.calibration {
        Err(e) if e.field == field => Some(e.message.as_str()),
        _ => None,
    }
}

fn text_field_ui(ui: &mut Ui, label: &str, value: &mut String, hint: &str, error: Option<&str>) {
    ui.horizontal(|ui| {
        let l = ui.add_sized(vec2(130.0, 18.0), egui::Label::new(label));
        ui.add(
            egui::TextEdit::singleline(value)
                .hint_text(hint)
                .desired_width(110.0),
        )
        .labelled_by(l.id);
    });
    if let Some(e) = error {
        ui.colored_label(RED, e);
    }
}

fn marker_end_ui(ui: &mut Ui, label: &str, value: &mut Option<[f64; 2]>) {
    ui.horizontal(|ui| {
        ui.label(label);
        match value {
            Some(p) => {
                ui.add(
                    egui::DragValue::new(&mut p[0])
                        .speed(0.05)
                        .fixed_decimals(2)
                        .prefix("u "),
                );
                ui.add(
                    egui::DragValue::new(&mut p[1])
                        .speed(0.05)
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
    if let Ok(cal) = &app.work.eval.calibration {
        let m = cal.marker();
        ui.monospace(format!(
            "Δu_mark {:.3} px, v_mark {:.3} px (undistorted)",
            m.width_px, m.bottom_v_px
        ));
        if let Some([ul, ur]) = m.ends_px {
            let tilt = (ur[1] - ul[1]).atan2(ur[0] - ul[0]).to_degrees();
            if tilt.abs() > MARKER_LEVEL_TOLERANCE_DEG {
                ui.colored_label(
                    AIR,
                    format!(
                        "The marker's bottom edge is {tilt:.1}° off horizontal in the image: check that the marker lies square to the camera's heading, or that the camera has no roll (the paper's model assumes none)."
                    ),
                );
            }
        }
    }
}

/// Calibration: the marker, the operator's measurements, the intrinsics, re-marking.
pub fn workspace_panel_ui(ui: &mut Ui, app: &mut App, commands: &mut Vec<Command>) {
    egui::Panel::left("workspace")
        .resizable(true)
        .default_size(330.0)
        .show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| {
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
                        app.work.pick = Some(End::Left);
                    }
                    if ui.button("Clear marker").clicked() {
                        app.work.form.marker_left_px = None;
                        app.work.form.marker_right_px = None;
                        app.work.form.marker_direct = None;
                    }
                });
                if let Some(end) = app.work.pick {
                    ui.colored_label(
                        MARKER,
                        format!(
                            "Click the {} end of the marker's bottom edge",
                            if end == End::Left { "left" } else { "right" }
                        ),
                    );
                }
                marker_end_ui(ui, "Left ", &mut app.work.form.marker_left_px);
                marker_end_ui(ui, "Right", &mut app.work.form.marker_right_px);
                if let Some(e) = error_for(app, "marker").map(str::to_owned) {
                    ui.colored_label(RED, e);
                }
                marker_summary_ui(ui, app);
                ui.separator();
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
                        ui.monospace(format!("L (Eq. 13) = {:.4} m", cal.l_m()));
                        ui.monospace(format!(
                            "marker depth L·cos θ = {:.4} m",
                            cal.l_m() * cal.tilt_rad().cos()
                        ));
                        ui.colored_label(DESK, "Calibrated: distances are live.");
                    }
                    Err(e) => {
                        ui.colored_label(AIR, format!("Not calibrated yet: {}", e.message));
                    }
                }
                ui.separator();
                egui::CollapsingHeader::new("3. Camera intrinsics")
                    .default_open(false)
                    .show(ui, |ui| {
                        let c = &mut app.work.form.camera;
                        ui.checkbox(&mut c.enabled, "Known intrinsics (3D points, undistortion)");
                        if c.enabled {
                            for (label, value) in [
                                ("width px", &mut c.width_px),
                                ("height px", &mut c.height_px),
                                ("fx px", &mut c.fx_px),
                                ("fy px", &mut c.fy_px),
                                ("cx px", &mut c.cx_px),
                                ("cy px", &mut c.cy_px),
                            ] {
                                text_field_ui(ui, label, value, "", None);
                            }
                            ui.label("distortion k1 k2 p1 p2 k3");
                            ui.horizontal(|ui| {
                                for d in &mut c.distortion {
                                    ui.add(egui::TextEdit::singleline(d).desired_width(48.0));
                                }
                            });
                        }
                        if let Some(e) = app
                            .work
                            .eval
                            .calibration
                            .as_ref()
                            .err()
                            .filter(|e| e.field.starts_with("camera"))
                        {
                            ui.colored_label(RED, &e.message);
                        }
                        if ui.button("Import ROS / OpenCV YAML…").clicked() {
                            app.open_dialog(Purpose::ImportIntrinsics);
                        }
                    });
                ui.separator();
                if app.work.remark.is_none() && ui.button("The table height changed…").clicked() {
                    commands.push(Command::StartRemark);
                }
                super::accuracy::accuracy_section_ui(ui, app);
                super::detect::detector_section_ui(ui, app);
                super::live::live_section_ui(ui, app);
            });
        });
}

fn outcome_text(o: &Result<Solution, DetectionError>) -> String {
    match o {
        Ok(s) => crate::formats::distance_text(s.depth.depth_m, s.depth.sigma_depth_m),
        Err(e) => e.to_string(),
    }
}

/// The current frame's detections and distances, sortable by clicking a column header.
pub fn results_panel_ui(ui: &mut Ui, app: &mut App) {
    egui::Panel::right("results")
        .resizable(true)
        .default_size(520.0)
        .show(ui, |ui| {
            ui.heading("Distances");
            // Tape-measured distances typed per detection (taken out while the frame's rows
            // borrow the app, put back below).
            let mut measured = std::mem::take(&mut app.work.measured);
            let frame_no = app.current_detections().map(|(r, _)| r.frame);
            let shown = results_table_ui(ui, app, &mut measured);
            app.work.measured = measured;
            if let Some(k) = shown {
                app.work.sort = if app.work.sort.0 == k {
                    (k, !app.work.sort.1)
                } else {
                    (k, true)
                };
            }
            let _ = frame_no;
            super::accuracy::tape_errors_ui(ui, app);
        });
}

/// This frame's rows; returns the column whose header was clicked.
fn results_table_ui(
    ui: &mut Ui,
    app: &App,
    measured: &mut std::collections::BTreeMap<(u64, usize), String>,
) -> Option<SortKey> {
    {
        {
            let Some((record, outcomes)) = app.current_detections() else {
                ui.weak("No detections for this frame.");
                return None;
            };
            let Some(outcomes) = outcomes else {
                ui.weak("Calibrate to see distances.");
                return None;
            };
            let mut rows: Vec<usize> = (0..record.detections.len()).collect();
            let (key, ascending) = app.work.sort;
            let depth = |i: usize| {
                outcomes
                    .get(i)
                    .and_then(|o| o.as_ref().ok())
                    .map_or(f64::INFINITY, |s| s.depth.depth_m)
            };
            let sigma = |i: usize| {
                outcomes
                    .get(i)
                    .and_then(|o| o.as_ref().ok())
                    .map_or(f64::INFINITY, |s| s.depth.sigma_depth_m)
            };
            rows.sort_by(|&a, &b| {
                let da = record.detections.get(a);
                let db = record.detections.get(b);
                let o = match key {
                    SortKey::Track => da
                        .and_then(|d| d.track_id)
                        .cmp(&db.and_then(|d| d.track_id)),
                    SortKey::Label => da
                        .and_then(|d| d.label.clone())
                        .cmp(&db.and_then(|d| d.label.clone())),
                    SortKey::Depth => depth(a).total_cmp(&depth(b)),
                    SortKey::Sigma => sigma(a).total_cmp(&sigma(b)),
                };
                if ascending { o } else { o.reverse() }
            });
            let mut clicked = None;
            egui_extras::TableBuilder::new(ui)
                .striped(true)
                .cell_layout(egui::Layout::left_to_right(egui::Align::Center))
                .columns(egui_extras::Column::auto().at_least(34.0), 10)
                .header(20.0, |mut h| {
                    for (label, k) in [
                        ("track", Some(SortKey::Track)),
                        ("label", Some(SortKey::Label)),
                        ("where", None),
                        ("depth m", Some(SortKey::Depth)),
                        ("± mm", Some(SortKey::Sigma)),
                        ("x m", None),
                        ("y m", None),
                        ("z m", None),
                        ("tape m", None),
                        ("error %", None),
                    ] {
                        h.col(|ui| {
                            let arrow = if Some(key) == k {
                                if ascending { " ^" } else { " v" }
                            } else {
                                ""
                            };
                            if ui
                                .button(RichText::new(format!("{label}{arrow}")).strong())
                                .clicked()
                                && let Some(k) = k
                            {
                                clicked = Some(k);
                            }
                        });
                    }
                })
                .body(|mut body| {
                    for i in rows {
                        let (Some(d), Some(o)) = (record.detections.get(i), outcomes.get(i)) else {
                            continue;
                        };
                        body.row(18.0, |mut row| {
                            row.col(|ui| {
                                ui.label(d.track_id.map_or("—".to_owned(), |t| t.to_string()));
                            });
                            row.col(|ui| {
                                ui.label(d.label.as_deref().unwrap_or(""));
                            });
                            match o {
                                Ok(s) => {
                                    row.col(|ui| {
                                        ui.colored_label(
                                            if s.support == Support::Desk {
                                                DESK
                                            } else {
                                                AIR
                                            },
                                            s.support.as_str(),
                                        );
                                    });
                                    row.col(|ui| {
                                        ui.monospace(format!("{:.4}", s.depth.depth_m));
                                    });
                                    row.col(|ui| {
                                        ui.monospace(format!(
                                            "{:.1}",
                                            1000.0 * s.depth.sigma_depth_m
                                        ));
                                    });
                                    for axis in 0..3 {
                                        row.col(|ui| {
                                            match s
                                                .position
                                                .and_then(|p| p.point_in_world_m.get(axis).copied())
                                            {
                                                Some(v) => ui.monospace(format!("{v:.3}")),
                                                None => ui.weak("—"),
                                            };
                                        });
                                    }
                                    let text = measured.entry((record.frame, i)).or_default();
                                    row.col(|ui| {
                                        ui.add(
                                            egui::TextEdit::singleline(text)
                                                .hint_text("tape")
                                                .desired_width(56.0),
                                        )
                                        .on_hover_text(
                                            "Tape-measured distance from the camera (range; the \
                                             depth without intrinsics), e.g. 0.82 or 82 cm",
                                        );
                                    });
                                    row.col(|ui| {
                                        match super::accuracy::tape_error(text, s) {
                                            Some(Ok(e)) => {
                                                ui.monospace(format!("{:+.2}", 100.0 * e))
                                            }
                                            Some(Err(msg)) => ui.colored_label(RED, msg),
                                            None => ui.weak(""),
                                        };
                                    });
                                    if text.is_empty() {
                                        measured.remove(&(record.frame, i));
                                    }
                                }
                                Err(e) => {
                                    row.col(|ui| {
                                        ui.colored_label(RED, "error");
                                    });
                                    for _ in 0..4 {
                                        row.col(|_| {});
                                    }
                                    row.col(|ui| {
                                        ui.colored_label(RED, e.to_string());
                                    });
                                }
                            }
                        });
                    }
                });
            clicked
        }
    }
}

fn overlay_ui(
    painter: &egui::Painter,
    app: &App,
    record: &FrameRecord,
    outcomes: Option<&crate::formats::FrameOutcomes>,
) {
    let v = &app.work.view;
    let o = app.state.overlay;
    for (i, d) in record.detections.iter().enumerate() {
        let outcome = outcomes.and_then(|os| os.get(i));
        let color = match outcome {
            Some(Ok(s)) if s.support == Support::Desk => DESK,
            Some(Ok(_)) => AIR,
            Some(Err(_)) => RED,
            None => Color32::LIGHT_GRAY,
        };
        if matches!(outcome, Some(Err(_))) && !o.errors {
            continue;
        }
        let [x0, y0, x1, y1] = d.bbox_xyxy_px;
        let rect =
            egui::Rect::from_min_max(v.screen_from_image([x0, y0]), v.screen_from_image([x1, y1]));
        if o.boxes {
            painter.rect_stroke(rect, 0.0, Stroke::new(2.0, color), StrokeKind::Middle);
        }
        if o.contact {
            painter.circle_filled(v.screen_from_image([0.5 * (x0 + x1), y1]), 3.5, color);
        }
        if o.labels {
            let who = format!(
                "#{} {}",
                d.track_id.map_or("—".to_owned(), |t| t.to_string()),
                d.label.as_deref().unwrap_or("")
            );
            let text = match outcome {
                Some(Ok(s)) => {
                    format!("{who} · {} · {}", s.support.as_str(), outcome_text(&Ok(*s)))
                }
                Some(Err(e)) => format!("{who} · {e}"),
                None => who,
            };
            let galley =
                painter.layout_no_wrap(text, egui::FontId::proportional(13.0), Color32::WHITE);
            let pos = rect.left_top() - vec2(0.0, galley.size().y + 2.0);
            painter.rect_filled(
                egui::Rect::from_min_size(pos, galley.size()).expand(2.0),
                2.0,
                Color32::from_black_alpha(170),
            );
            painter.galley(pos, galley, Color32::WHITE);
        }
    }
}

fn marker_overlay_ui(painter: &egui::Painter, app: &App) {
    let v = &app.work.view;
    let ends = [app.work.form.marker_left_px, app.work.form.marker_right_px];
    if let [Some(l), Some(r)] = ends {
        painter.line_segment(
            [v.screen_from_image(l), v.screen_from_image(r)],
            Stroke::new(2.0, MARKER),
        );
    }
    for (p, name) in ends.iter().zip(["L", "R"]) {
        if let Some(p) = p {
            let s = v.screen_from_image(*p);
            painter.circle_stroke(s, 6.0, Stroke::new(2.0, MARKER));
            painter.line_segment(
                [s - vec2(9.0, 0.0), s + vec2(9.0, 0.0)],
                Stroke::new(1.0, MARKER),
            );
            painter.line_segment(
                [s - vec2(0.0, 9.0), s + vec2(0.0, 9.0)],
                Stroke::new(1.0, MARKER),
            );
            painter.text(
                s + vec2(8.0, -16.0),
                egui::Align2::LEFT_TOP,
                name,
                egui::FontId::monospace(13.0),
                MARKER,
            );
        }
    }
}

/// The image with its overlays; zoom with the wheel, pan by dragging, click or drag marker ends.
pub fn image_panel_ui(ui: &mut Ui, app: &mut App) {
    egui::CentralPanel::default().show(ui, |ui| {
        let (rect, response) = ui.allocate_exact_size(ui.available_size(), Sense::click_and_drag());
        app.work.view.rect = rect;
        if app.work.view.fit_pending && app.work.view.image_size[0] > 0 {
            app.work.view.fit();
        }
        let painter = ui.painter_at(rect);
        painter.rect_filled(rect, 0.0, Color32::from_gray(24));
        let Some(texture) = app.work.texture.as_ref().map(egui::TextureHandle::id) else {
            painter.text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                "No frame yet: open images (File > Open images…) or drop files here",
                egui::FontId::proportional(16.0),
                Color32::GRAY,
            );
            return;
        };
        let image_rect = app.work.view.image_rect();
        painter.image(
            texture,
            image_rect,
            egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)),
            Color32::WHITE,
        );
        if app.state.overlay.grid {
            app.work.view.grid_ui(&painter);
        }
        if let Some((record, outcomes)) = app.current_detections() {
            overlay_ui(&painter, app, record, outcomes);
        }
        if app.state.overlay.marker {
            marker_overlay_ui(&painter, app);
        }
        super::accuracy::sheet_overlay_ui(&painter, app);
        // Input.
        let hover = response.hover_pos();
        app.work.cursor_px = hover.map(|p| app.work.view.image_from_screen(p));
        if let Some(p) = hover {
            let (scroll, zoom) = ui.input(|i| (i.smooth_scroll_delta.y, i.zoom_delta()));
            let factor = zoom * (scroll * 0.003).exp();
            if (factor - 1.0).abs() > 1e-4 {
                app.work.view.zoom_about(p, factor);
            }
        }
        let near_end = |app: &App, s: egui::Pos2| -> Option<End> {
            [
                (End::Left, app.work.form.marker_left_px),
                (End::Right, app.work.form.marker_right_px),
            ]
            .into_iter()
            .filter_map(|(e, p)| p.map(|p| (e, app.work.view.screen_from_image(p).distance(s))))
            .filter(|(_, d)| *d <= 10.0)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(e, _)| e)
        };
        zones_overlay_ui(&painter, app);
        if app.work.painting_zone {
            zone_painting_ui(&painter, &response, app);
            return;
        }
        if response.drag_started_by(egui::PointerButton::Primary)
            && let Some(p) = response.interact_pointer_pos()
        {
            app.work.drag = near_end(app, p);
        }
        if response.dragged() {
            match (app.work.drag, response.interact_pointer_pos()) {
                (Some(end), Some(p)) if response.dragged_by(egui::PointerButton::Primary) => {
                    let at = app.work.view.image_from_screen(p);
                    let slot = match end {
                        End::Left => &mut app.work.form.marker_left_px,
                        End::Right => &mut app.work.form.marker_right_px,
                    };
                    *slot = Some(at);
                    app.work.form.marker_direct = None;
                }
                _ => app.work.view.offset += response.drag_delta(),
            }
        }
        if response.drag_stopped() {
            app.work.drag = None;
        }
        if response.clicked()
            && app.work.sheet.picking
            && let Some(p) = response.interact_pointer_pos()
        {
            let at = app.work.view.image_from_screen(p);
            app.work.sheet.click(at);
        } else if response.clicked()
            && let (Some(end), Some(p)) = (app.work.pick, response.interact_pointer_pos())
        {
            let at = app.work.view.image_from_screen(p);
            match end {
                End::Left => {
                    app.work.form.marker_left_px = Some(at);
                    app.work.pick = Some(End::Right);
                }
                End::Right => {
                    app.work.form.marker_right_px = Some(at);
                    app.work.pick = None;
                }
            }
            app.work.form.marker_direct = None;
        }
        if (app.work.pick.is_some() || app.work.drag.is_some() || app.work.sheet.picking)
            && app.work.view.zoom < 6.0
            && let (Some(p), Some(at)) = (hover, app.work.cursor_px)
        {
            app.work.view.loupe_ui(&painter, texture, p, at);
        }
    });
}

fn zones_overlay_ui(painter: &egui::Painter, app: &App) {
    for z in &app.state.detect.filter.zones {
        let points: Vec<egui::Pos2> = z
            .polygon_px
            .iter()
            .map(|p| app.work.view.screen_from_image(*p))
            .collect();
        painter.add(egui::Shape::convex_polygon(
            points.clone(),
            Color32::from_rgba_unmultiplied(220, 40, 40, 50),
            egui::Stroke::new(1.5, Color32::from_rgb(220, 60, 60)),
        ));
        if let Some(first) = points.first() {
            painter.text(
                *first + egui::vec2(4.0, 4.0),
                egui::Align2::LEFT_TOP,
                format!("excluded: {}", z.name),
                egui::FontId::proportional(12.0),
                Color32::from_rgb(255, 120, 120),
            );
        }
    }
}

/// Dragging paints a rectangular exclusion zone (the false-hit filter's).
fn zone_painting_ui(painter: &egui::Painter, response: &egui::Response, app: &mut App) {
    let at = response
        .interact_pointer_pos()
        .map(|p| app.work.view.image_from_screen(p));
    if response.drag_started_by(egui::PointerButton::Primary) {
        // Where the button went down, not where the drag was recognised.
        let origin = response.ctx.input(|i| i.pointer.press_origin());
        app.work.zone_start_px = origin.map(|p| app.work.view.image_from_screen(p)).or(at);
    }
    if let (Some(a), Some(b)) = (app.work.zone_start_px, at) {
        let r = egui::Rect::from_two_pos(
            app.work.view.screen_from_image(a),
            app.work.view.screen_from_image(b),
        );
        painter.rect_stroke(
            r,
            0.0,
            egui::Stroke::new(1.5, Color32::from_rgb(220, 60, 60)),
            egui::StrokeKind::Middle,
        );
        if response.drag_stopped() {
            let n = app.state.detect.filter.zones.len() + 1;
            if let Some(z) = super::detect::zone_from_drag(a, b, n) {
                app.state.detect.filter.zones.push(z);
            }
            app.work.zone_start_px = None;
            app.work.painting_zone = false;
        }
    }
}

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
    if let Some(mut d) = app.work.dialog.take() {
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
                    ui.add(egui::TextEdit::singleline(&mut d.path).desired_width(360.0))
                        .labelled_by(l.id);
                    if d.purpose != Purpose::SaveSession && ui.button("Browse…").clicked() {
                        app.browse(d.purpose);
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
            app.work.dialog = Some(d);
        }
    }
    if let Some(pending) = app.work.pending.clone() {
        egui::Modal::new(egui::Id::unique("deskrange-discard")).show(ctx, |ui| {
            ui.heading("Unsaved changes");
            ui.label("The profile has changes that are not saved. Discard them?");
            ui.horizontal(|ui| {
                if ui.button("Discard changes").clicked() {
                    app.work.pending = None;
                    commands.push(Command::Confirmed(Box::new(pending.clone())));
                }
                if ui.button("Keep editing").clicked() {
                    app.work.pending = None;
                }
            });
        });
    }
    if let Some(r) = &app.work.remark {
        let before = r.before_eval.clone();
        let after = app.work.eval.clone();
        egui::Window::new("Re-marking: the table height changed")
            .default_width(460.0)
            .anchor(egui::Align2::RIGHT_BOTTOM, [-12.0, -36.0])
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
