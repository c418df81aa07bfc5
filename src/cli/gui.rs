//! `deskrange gui`: the desktop app.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use super::args::{parse_camera_format, parse_camera_size, parse_window_size};
use super::live::live_input;
use super::rerun_args::RerunArgs;

/// `deskrange gui`.
#[derive(Debug, Args, Default)]
pub struct GuiArgs {
    /// A profile to open.
    #[arg(long)]
    pub profile: Option<PathBuf>,
    /// Images: a file, a folder or a glob (quote it).
    #[arg(long)]
    pub images: Option<String>,
    /// Detections (JSONL) for those images (frame N is the N-th image).
    #[arg(long)]
    pub detections: Option<PathBuf>,
    /// A session folder to reopen.
    #[arg(long)]
    pub session: Option<PathBuf>,
    /// Start playing the sequence.
    #[arg(long)]
    pub play: bool,
    /// Play for this many seconds, print the measured frame rates to stderr and quit.
    #[arg(long, value_name = "SECONDS")]
    pub measure_fps: Option<f64>,
    /// Initial window size in points, `WIDTHxHEIGHT`.
    #[arg(long, value_name = "WxH", value_parser = parse_window_size)]
    pub window_size: Option<[f32; 2]>,
    /// Rerun logging of the frames the app shows (also in the app's Rerun section).
    #[command(flatten)]
    pub rerun: RerunArgs,
    /// Open an MJPEG stream live (`http://host:port/path`).
    #[arg(long, conflicts_with_all = ["stream", "replay"])]
    pub mjpeg: Option<String>,
    /// Open a V4L2 camera (`/dev/video0`) or an FFmpeg stream (`rtsp://…`) live.
    #[arg(long, conflicts_with = "replay")]
    pub stream: Option<String>,
    /// Camera frame size `WxH` for `--stream /dev/videoN`.
    #[arg(long, value_parser = parse_camera_size)]
    pub camera_size: Option<[u32; 2]>,
    /// Camera pixel format (V4L2 only): mjpeg, yuyv422, nv12, yuv420p, h264, rgb24, gray
    /// (default: the camera's).
    #[arg(long, value_parser = parse_camera_format)]
    pub camera_format: Option<String>,
    /// Replay images, a folder, a glob or a video as a live source, looping.
    #[arg(long)]
    pub replay: Option<String>,
    /// Frame rate of `--replay`, frames per second.
    #[arg(long, default_value_t = 30.0)]
    pub replay_fps: f64,
}

/// `deskrange gui` (and `deskrange` alone).
pub(super) fn run(args: GuiArgs) -> Result<()> {
    crate::ui::run(crate::ui::AppArgs {
        profile: args.profile,
        images: args.images,
        detections: args.detections,
        session: args.session,
        play: args.play,
        measure_fps_s: args.measure_fps,
        window_size: args.window_size,
        rerun: args.rerun.rerun,
        rerun_images: args.rerun.rerun_images,
        live: live_input(
            args.mjpeg.as_deref(),
            args.stream.as_deref(),
            args.camera_size,
            args.camera_format.as_deref(),
            args.replay.as_deref(),
            args.replay_fps,
            crate::live::Pacing::Clock,
        ),
    })
}
