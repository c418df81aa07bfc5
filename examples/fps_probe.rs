//! A bare eframe window (one label) that repaints continuously and prints its frame rate: the
//! ceiling of eframe + wgpu on this machine's renderer, to compare `deskrange gui --measure-fps`
//! with. `cargo run --release --example fps_probe [SECONDS]`.
#![allow(missing_docs)]

use std::time::Instant;

struct Probe {
    start: Instant,
    frames: u64,
    seconds: f64,
}

impl eframe::App for Probe {
    fn clear_color(&self, _visuals: &egui::Visuals) -> [f32; 4] {
        [0.1, 0.1, 0.1, 1.0]
    }

    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.frames += 1;
        egui::CentralPanel::default().show(ui, |ui| {
            ui.label(format!("frame {}", self.frames));
        });
        let elapsed = self.start.elapsed().as_secs_f64();
        if elapsed > self.seconds {
            eprintln!(
                "probe: {:.1} frames/s over {elapsed:.1} s",
                self.frames as f64 / elapsed
            );
            ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
        }
        ui.ctx().request_repaint();
    }
}

fn main() -> Result<(), eframe::Error> {
    let seconds = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(4.0);
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default().with_inner_size([1400.0, 860.0]),
        dithering: false,
        ..eframe::NativeOptions::default()
    };
    eframe::run_native(
        "fps probe",
        options,
        Box::new(move |_| {
            Ok(Box::new(Probe {
                start: Instant::now(),
                frames: 0,
                seconds,
            }))
        }),
    )
}
