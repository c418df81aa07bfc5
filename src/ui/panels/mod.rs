//! The panels of the app. Each draws into a `Ui`; what it changes beyond its own widgets (the
//! form's fields, the settings it shows) it asks for with a [`Command`], applied at the end of the
//! frame. None does I/O.
//!
//! One file per panel or section: the menu bar and status bar, the side panel's sections
//! (calibration, intrinsics, detector; the accuracy checks are `ui/accuracy.rs`, live and Rerun
//! `ui/live.rs`), the results table, the image, the dialogs.

mod calibration;
mod detector;
mod dialogs;
mod image;
mod intrinsics;
mod mask;
mod menu;
mod results;
mod status;

use egui::Ui;

pub use dialogs::{dialogs_ui, profile_diff};
pub use image::image_panel_ui;
pub use mask::MaskView;
pub use menu::{dropped_files, shortcuts, top_bar_ui};
pub use results::results_panel_ui;
pub use status::status_bar_ui;

use super::{App, Command, accuracy, live, robots, theme};

/// The side panel: calibration, intrinsics, re-marking, the accuracy checks, the detector, the
/// live source and Rerun.
pub fn workspace_panel_ui(ui: &mut Ui, app: &mut App, commands: &mut Vec<Command>) {
    egui::Panel::left("workspace")
        .resizable(true)
        .default_size(theme::SIDE_PANEL_WIDTH)
        .show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| {
                calibration::marker_section_ui(ui, app, commands);
                ui.separator();
                calibration::workspace_section_ui(ui, app);
                ui.separator();
                intrinsics::intrinsics_section_ui(ui, app, commands);
                crate::ui::camera_calib::camera_calib_section_ui(ui, app);
                ui.separator();
                if app.work.dialogs.remark.is_none()
                    && ui.button("The table height changed…").clicked()
                {
                    commands.push(Command::StartRemark);
                }
                accuracy::accuracy_section_ui(ui, app);
                detector::detector_section_ui(ui, app, commands);
                live::live_section_ui(ui, app);
                robots::robots_section_ui(ui, app);
                crate::ui::robot_register::robot_register_ui(ui, app);
                crate::ui::compare::compare_section_ui(ui, app);
            });
        });
}

/// The message of the profile's error when it is about `field`.
fn error_for<'a>(app: &'a App, field: &str) -> Option<&'a str> {
    match &app.work.eval.calibration {
        Err(e) if e.field == field => Some(e.message.as_str()),
        _ => None,
    }
}

/// A labelled one-line text field with a fixed slot beside it for its error: a red ! whose hover
/// shows the message (the section's status line shows it in full). The slot takes the same space
/// whether the error is there or not, so the fields below never move when it comes and goes.
fn text_field_ui(ui: &mut Ui, label: &str, value: &mut String, hint: &str, error: Option<&str>) {
    ui.horizontal(|ui| {
        let l = ui.add_sized(theme::FIELD_LABEL_SIZE, egui::Label::new(label));
        let field = ui
            .add(
                egui::TextEdit::singleline(value)
                    .hint_text(hint)
                    .desired_width(theme::FIELD_WIDTH),
            )
            .labelled_by(l.id);
        let slot = egui::vec2(theme::ERROR_SLOT_WIDTH, field.rect.height());
        let (rect, response) = ui.allocate_exact_size(slot, egui::Sense::hover());
        if let Some(e) = error {
            ui.put(
                rect,
                egui::Label::new(egui::RichText::new("!").strong().color(theme::RED)),
            );
            response.on_hover_text(e);
        }
    });
}

/// One line of status that always takes one row: the text truncated to the panel's width (the
/// whole of it on hover), or an empty row. Sections end with these, so a message appearing,
/// changing or going never moves what is below it.
fn status_line_ui(ui: &mut Ui, line: Option<(egui::Color32, &str)>) {
    fixed_line_ui(
        ui,
        line.map(|(color, text)| egui::RichText::new(text).color(color)),
        &egui::TextStyle::Body,
    );
}

/// A monospace [`status_line_ui`] (figures).
fn mono_line_ui(ui: &mut Ui, text: Option<String>) {
    fixed_line_ui(
        ui,
        text.map(|t| egui::RichText::new(t).monospace()),
        &egui::TextStyle::Monospace,
    );
}

fn fixed_line_ui(ui: &mut Ui, text: Option<egui::RichText>, style: &egui::TextStyle) {
    let height = ui.text_style_height(style);
    let (rect, _) = ui.allocate_exact_size(
        egui::vec2(ui.available_width(), height),
        egui::Sense::hover(),
    );
    if let Some(t) = text {
        ui.put(rect, egui::Label::new(t).truncate());
    }
}
