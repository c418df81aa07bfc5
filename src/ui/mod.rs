//! The desktop app (egui/eframe, wgpu renderer): load frames and detections, calibrate a workspace
//! by clicking the marker's bottom edge and typing H, θ, W, L', watch distances appear, keep
//! profiles and sessions.
//!
//! One [`App`] (`app.rs`): what is persisted ([`State`], eframe storage, `state.rs`) is kept apart
//! from what is not ([`Work`], `work.rs`: worker handles, textures, channels, grouped by concern).
//! Each frame lays out the panels (`panels/`, drawing with the colours and sizes of `theme.rs`);
//! panels push [`Command`]s (`command.rs`), applied once at the end of the frame. Decoding runs on
//! the source's worker thread (`playback.rs`), the detector on its own (`detect.rs`), live sources
//! and the Rerun log in `live.rs`; files and dialogs in `files.rs`.

pub mod accuracy;
mod app;
pub mod camera_calib;
mod command;
pub mod compare;
pub mod demo;
pub mod detect;
mod files;
pub mod form;
pub mod fused_view;
pub mod hands;
pub mod live;
mod panels;
mod playback;
pub mod robot_register;
pub mod robots;
pub mod smooth;
mod state;
pub mod table_grid;
pub mod tag_live;
mod theme;
pub mod view;
mod work;

pub use app::{App, AppArgs};
pub use command::Command;
pub use demo::DemoFrames;
pub use panels::profile_diff;
pub use state::{Overlay, State};
pub use work::{
    DetectorRun, Dialogs, End, FpsMeter, Level, Message, PathDialog, Playback, Pointer, Purpose,
    Remark, SortKey, Work,
};

use anyhow::Result;

/// The value behind a mutex shared with a worker thread, even if the worker panicked while holding
/// it (the UI keeps showing the last value rather than panicking too).
fn locked<T>(m: &std::sync::Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn egui_wgpu_options(no_vsync: bool) -> eframe::egui_wgpu::WgpuConfiguration {
    let mut o = eframe::egui_wgpu::WgpuConfiguration::default();
    if no_vsync {
        o.surface.present_mode = eframe::wgpu::PresentMode::AutoNoVsync;
    }
    o
}

/// Open the app window.
///
/// # Errors
/// No display, no graphics adapter.
pub fn run(args: AppArgs) -> Result<()> {
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("deskrange")
            .with_inner_size(args.window_size.unwrap_or(theme::WINDOW_SIZE))
            .with_drag_and_drop(true)
            .with_transparent(false),
        renderer: eframe::Renderer::Wgpu,
        // Dithering costs a noise function per pixel; it hides banding in gradients, which this
        // app does not draw, and software renderers (llvmpipe) pay for it on every frame.
        dithering: false,
        wgpu_options: egui_wgpu_options(args.measure_fps_s.is_some()),
        ..eframe::NativeOptions::default()
    };
    eframe::run_native(
        "deskrange",
        options,
        Box::new(move |cc| Ok(Box::new(App::new(cc, &args)))),
    )
    .map_err(|e| anyhow::anyhow!("the app could not start: {e}"))
}
