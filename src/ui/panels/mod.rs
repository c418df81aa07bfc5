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

use super::{App, Command, accuracy, live, theme};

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
                ui.separator();
                if app.work.dialogs.remark.is_none()
                    && ui.button("The table height changed…").clicked()
                {
                    commands.push(Command::StartRemark);
                }
                accuracy::accuracy_section_ui(ui, app);
                detector::detector_section_ui(ui, app, commands);
                live::live_section_ui(ui, app);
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

/// A labelled one-line text field, with its error below it.
fn text_field_ui(ui: &mut Ui, label: &str, value: &mut String, hint: &str, error: Option<&str>) {
    ui.horizontal(|ui| {
        let l = ui.add_sized(theme::FIELD_LABEL_SIZE, egui::Label::new(label));
        ui.add(
            egui::TextEdit::singleline(value)
                .hint_text(hint)
                .desired_width(theme::FIELD_WIDTH),
        )
        .labelled_by(l.id);
    });
    if let Some(e) = error {
        ui.colored_label(theme::RED, e);
    }
}
