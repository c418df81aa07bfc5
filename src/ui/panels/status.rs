//! The status bar: cursor position, zoom, frame rates, drops, the last message.

use egui::Ui;

use crate::ui::{App, Level, theme};

/// Cursor position, zoom, frame rate, skipped frames, the last message.
pub fn status_bar_ui(ui: &mut Ui, app: &App) {
    egui::Panel::bottom("status_bar").show(ui, |ui| {
        ui.horizontal(|ui| {
            match app.work.pointer.cursor_px {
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
                    ui.colored_label(theme::AIR, format!("{dropped} dropped"));
                }
            }
            if let Some(l) = &app.work.rerun {
                let c = l.counts();
                ui.separator();
                ui.label(format!("Rerun {} logged", c.logged));
                if c.dropped > 0 {
                    ui.colored_label(theme::AIR, format!("{} dropped", c.dropped));
                }
            }
            if !app.work.playback.failed_frames.is_empty() {
                ui.separator();
                ui.colored_label(
                    theme::AIR,
                    format!(
                        "{} frame(s) skipped (unreadable)",
                        app.work.playback.failed_frames.len()
                    ),
                );
            }
            ui.separator();
            ui.label(&app.work.playback.source_label);
            if let Some(m) = app.work.messages.last() {
                ui.separator();
                let color = match m.level {
                    Level::Info => ui.visuals().text_color(),
                    Level::Warning => theme::AIR,
                    Level::Error => theme::RED,
                };
                ui.colored_label(color, &m.text);
            }
        });
    });
}
