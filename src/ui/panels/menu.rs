//! The menu bar with the playback controls, keyboard shortcuts and files dropped on the window.

use egui::{Key, KeyboardShortcut, Modifiers, Ui};

use crate::ui::work::Purpose;
use crate::ui::{App, Command};

/// Keyboard shortcuts: Ctrl+O open, Ctrl+S save, Ctrl+Shift+S save as, ←/→ frames, Space
/// play/pause, F fit (the single keys only while no text field has focus).
pub fn shortcuts(ctx: &egui::Context, commands: &mut Vec<Command>) {
    let save_as = KeyboardShortcut::new(Modifiers::COMMAND | Modifiers::SHIFT, Key::S);
    let save = KeyboardShortcut::new(Modifiers::COMMAND, Key::S);
    let open = KeyboardShortcut::new(Modifiers::COMMAND, Key::O);
    let typing = ctx.memory(|m| m.focused().is_some());
    ctx.input_mut(|i| {
        if i.consume_shortcut(&save_as) {
            commands.push(Command::OpenDialog(Purpose::SaveProfileAs));
        } else if i.consume_shortcut(&save) {
            commands.push(Command::SaveProfile);
        }
        if i.consume_shortcut(&open) {
            commands.push(Command::OpenDialog(Purpose::OpenProfile));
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
                    commands.push(Command::OpenDialog(Purpose::OpenProfile));
                }
                if ui.button("Save profile").clicked() {
                    commands.push(Command::SaveProfile);
                }
                if ui.button("Save profile as…").clicked() {
                    commands.push(Command::OpenDialog(Purpose::SaveProfileAs));
                }
                if ui.button("Export…").clicked() {
                    commands.push(Command::OpenDialog(Purpose::Export));
                }
                if ui.button("Import intrinsics…").clicked() {
                    commands.push(Command::OpenDialog(Purpose::ImportIntrinsics));
                }
                ui.separator();
                if ui.button("Open images…").clicked() {
                    commands.push(Command::OpenDialog(Purpose::OpenImages));
                }
                if ui.button("Open detections…").clicked() {
                    commands.push(Command::OpenDialog(Purpose::OpenDetections));
                }
                ui.separator();
                if ui.button("Save session…").clicked() {
                    commands.push(Command::OpenDialog(Purpose::SaveSession));
                }
                if ui.button("Open session…").clicked() {
                    commands.push(Command::OpenDialog(Purpose::OpenSession));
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
                ui.checkbox(&mut o.mask, "Difference mask (workspace detector)");
                ui.checkbox(&mut o.smooth, "Smoothed tracks and where they stop");
                ui.checkbox(
                    &mut o.table_grid,
                    "Table grid (10 cm, the calibrated plane)",
                );
                ui.checkbox(&mut app.state.show_table, "Results table");
                if ui.button("Zoom to fit (F)").clicked() {
                    commands.push(Command::ZoomFit);
                }
            });
            ui.separator();
            let n = app.work.playback.frame_count;
            if ui
                .button("Previous")
                .on_hover_text("Left arrow key")
                .clicked()
            {
                commands.push(Command::Step(-1));
            }
            let play = if app.work.playback.playing {
                "Pause"
            } else {
                "Play"
            };
            if ui.button(play).on_hover_text("Space").clicked() {
                commands.push(Command::TogglePlay);
            }
            if ui.button("Next").on_hover_text("Right arrow key").clicked() {
                commands.push(Command::Step(1));
            }
            if n > 1 {
                let mut i = app.work.playback.current;
                let r = ui.add(egui::Slider::new(&mut i, 0..=n - 1).show_value(false));
                if r.changed() {
                    commands.push(Command::GoTo(i));
                }
            }
            ui.label(format!(
                "frame {} / {n}",
                if n == 0 {
                    0
                } else {
                    app.work.playback.current + 1
                }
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
