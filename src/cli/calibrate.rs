//! `deskrange calibrate intrinsics`: a chessboard's views → the profile's `[camera]` and
//! `[camera.calibration]`.

use std::path::PathBuf;

use anyhow::{Context as _, Result, bail};
use clap::{Args, Subcommand};

use super::progress_bar;
use crate::calib::chessboard::{GrayView, find_chessboard};
use crate::calib::intrinsics::{Board, IntrinsicsFit, calibrate};
use crate::session;
use crate::solver::paper::parse_length_m;
use crate::solver::{PROFILE_SCHEMA, Profile};

/// `deskrange calibrate …`.
#[derive(Debug, Subcommand)]
pub enum CalibrateCommand {
    /// The camera's intrinsics (K and the lens distortion) from views of a chessboard.
    Intrinsics(IntrinsicsArgs),
    /// The table plane from one printed AprilTag lying flat on it (`[tag]`).
    Tag(super::calibrate_tag::TagArgs),
    /// The robot's base frame from points it touched, known in the World frame (`[robot]`).
    Robot(super::calibrate_robot::RobotArgs),
}

/// `deskrange calibrate intrinsics`.
#[derive(Debug, Args)]
pub struct IntrinsicsArgs {
    /// The views: image files (a glob such as `board/*.png`, or a folder).
    #[arg(long, required_unless_present_any = ["video", "stream", "mjpeg", "replay"], conflicts_with_all = ["video", "stream", "mjpeg", "replay"])]
    pub images: Option<String>,
    /// The views: every `--every`-th frame of a video file.
    #[arg(long, conflicts_with_all = ["stream", "mjpeg", "replay"])]
    pub video: Option<PathBuf>,
    /// With `--video`: use every this many frames.
    #[arg(long, default_value_t = 15)]
    pub every: usize,
    /// The views from a live V4L2 camera (`/dev/video0`) or an FFmpeg stream (`rtsp://…`),
    /// taken by themselves when the board is still and in a new place, size or tilt.
    #[arg(long, conflicts_with_all = ["mjpeg", "replay"])]
    pub stream: Option<String>,
    /// Camera frame size `WxH` for `--stream /dev/videoN`.
    #[arg(long, value_parser = super::args::parse_camera_size, requires = "stream")]
    pub camera_size: Option<[u32; 2]>,
    /// The views from an MJPEG stream (`http://host:port/path`), as `--stream`.
    #[arg(long, conflicts_with = "replay")]
    pub mjpeg: Option<String>,
    /// The views from images, a folder or a video replayed as a live camera, as `--stream`.
    #[arg(long)]
    pub replay: Option<String>,
    /// Frame rate of `--replay`, frames per second.
    #[arg(long, default_value_t = 30.0)]
    pub replay_fps: f64,
    /// `--replay` each frame only once the previous one was processed (at most `--replay-fps`):
    /// none dropped however slow the machine, as `ros2 bag play` without real time.
    #[arg(long, requires = "replay")]
    pub replay_paced: bool,
    /// From a live source: how many views to take.
    #[arg(long, default_value_t = 15)]
    pub views: usize,
    /// From a live source: how far a new view must be from every view taken, in the (x, y, size,
    /// skew) of ROS `camera_calibration` (each 0–1).
    #[arg(long, default_value_t = crate::calib::views::NEW_VIEW_DISTANCE)]
    pub min_view_change: f64,
    /// From a live source: stop taking views after this many seconds.
    #[arg(long, default_value_t = 120.0)]
    pub seconds: f64,
    /// Inner corners of the board, `COLSxROWS` (e.g. `9x6`).
    #[arg(long, value_parser = crate::calib::parse_board)]
    pub chessboard: [usize; 2],
    /// Side of one square, with its unit (`25mm`, `2.5cm`, `0.025m`).
    #[arg(long, value_parser = parse_positive_length)]
    pub square: f64,
    /// The profile to write: its `[camera]` is replaced (the rest kept) or a new profile made.
    #[arg(long)]
    pub output: PathBuf,
}

/// A positive length as the command line takes it (`8cm`, `80mm`, `0.08`: metres), or why not.
///
/// # Errors
/// Not a number with a unit deskrange reads, or not positive.
pub fn parse_positive_length(text: &str) -> Result<f64, String> {
    match parse_length_m(text)? {
        v if v > 0.0 => Ok(v),
        v => Err(format!("must be > 0, got {v} m")),
    }
}

/// Run a `calibrate` subcommand.
///
/// # Errors
/// Unreadable inputs, no board found, a calibration that fails, an output that cannot be
/// written — each named.
pub(super) fn run(command: &CalibrateCommand) -> Result<()> {
    match command {
        CalibrateCommand::Intrinsics(args) => intrinsics(args),
        CalibrateCommand::Tag(args) => super::calibrate_tag::run(args),
        CalibrateCommand::Robot(args) => super::calibrate_robot::run(args),
    }
}

fn intrinsics(args: &IntrinsicsArgs) -> Result<()> {
    let [cols, rows] = args.chessboard;
    if let Some(input) = super::live::live_input(
        args.mjpeg.as_deref(),
        args.stream.as_deref(),
        args.camera_size,
        None,
        args.replay.as_deref(),
        args.replay_fps,
        super::live::pacing(args.replay_paced),
    ) {
        if args.views < 3 {
            bail!(
                "--views {}: a calibration needs at least 3 views",
                args.views
            );
        }
        if !(args.seconds.is_finite() && args.seconds > 0.0) {
            bail!("--seconds {}: must be > 0", args.seconds);
        }
        if !(args.min_view_change.is_finite() && args.min_view_change >= 0.0) {
            bail!("--min-view-change {}: must be ≥ 0", args.min_view_change);
        }
        let taken = super::calibrate_live::capture(
            &input,
            args.chessboard,
            args.views,
            args.min_view_change,
            std::time::Duration::from_secs_f64(args.seconds),
        )?;
        let Some(size) = taken.size else {
            bail!("{input}: no frame arrived in {} s", args.seconds);
        };
        eprintln!("board {cols}x{rows}: {} views taken", taken.views.len());
        return write_calibration(args, &taken.views, &taken.names, size);
    }
    let (spec, step) = match (&args.images, &args.video) {
        (Some(glob), _) => (glob.clone(), 1),
        (None, Some(video)) => (video.display().to_string(), args.every.max(1)),
        (None, None) => bail!("give --images GLOB or --video FILE"),
    };
    let mut source = crate::source::video::open_frames(&spec)
        .with_context(|| format!("opening the views {spec}"))?;
    let count = source.frame_count().unwrap_or(0);
    let bar = progress_bar(count as u64, "finding the board");
    let mut views = Vec::new();
    let mut names = Vec::new();
    let mut size: Option<[u32; 2]> = None;
    let mut missed = Vec::new();
    for index in (0..count).step_by(step) {
        bar.set_position(index as u64);
        let name = source
            .locator(index)
            .unwrap_or_else(|| format!("frame {index}"));
        let frame = match source.read(index) {
            Ok(f) => f,
            Err(e) => {
                eprintln!("skipped {name}: {e}");
                missed.push(name);
                continue;
            }
        };
        let wh = [frame.width_px, frame.height_px];
        if let Some(first) = size
            && first != wh
        {
            bail!(
                "{name} is {}×{} px, the first view {}×{}: all views must come from the same camera mode",
                wh[0],
                wh[1],
                first[0],
                first[1]
            );
        }
        size = Some(wh);
        let gray = frame.gray();
        let view = GrayView::new(wh[0] as usize, wh[1] as usize, &gray)
            .with_context(|| format!("{name}: the decoded frame"))?;
        match find_chessboard(view, cols, rows) {
            Ok(corners) => {
                views.push(corners);
                names.push(name);
            }
            Err(e) => {
                bar.suspend(|| eprintln!("{name}: board not used: {e}"));
                missed.push(name);
            }
        }
    }
    bar.finish_and_clear();
    let Some([width_px, height_px]) = size else {
        bail!("{spec}: no views could be read");
    };
    eprintln!(
        "board {cols}x{rows} found in {} of {} views",
        views.len(),
        views.len() + missed.len()
    );
    write_calibration(args, &views, &names, [width_px, height_px])
}

/// Calibrate from the views and write the profile's `[camera]`.
fn write_calibration(
    args: &IntrinsicsArgs,
    views: &[Vec<[f64; 2]>],
    names: &[String],
    [width_px, height_px]: [u32; 2],
) -> Result<()> {
    let [cols, rows] = args.chessboard;
    let board = Board {
        cols,
        rows,
        square_m: args.square,
    };
    let fit = calibrate(&board, views, width_px, height_px)
        .with_context(|| format!("calibrating from {} views", views.len()))?;
    print_fit(&fit, names);
    let mut profile = if args.output.exists() {
        session::read_profile(&args.output)?
    } else {
        Profile {
            schema: Some(PROFILE_SCHEMA.to_owned()),
            ..Profile::default()
        }
    };
    profile.set_camera(crate::calib::camera_section(
        &fit,
        &board,
        [width_px, height_px],
        views.len(),
    ));
    session::save_profile(&args.output, &profile)?;
    eprintln!("wrote [camera] to {}", args.output.display());
    Ok(())
}

fn print_fit(fit: &IntrinsicsFit, names: &[String]) {
    let s = &fit.sigma;
    eprintln!(
        "fx {:.2} ± {:.2} px, fy {:.2} ± {:.2} px, cx {:.2} ± {:.2} px, cy {:.2} ± {:.2} px",
        fit.fx_px, s.fx_px, fit.fy_px, s.fy_px, fit.cx_px, s.cx_px, fit.cy_px, s.cy_px
    );
    eprintln!(
        "distortion k1 k2 p1 p2 k3 = {:?}",
        fit.distortion.map(|d| (d * 1e6).round() / 1e6)
    );
    eprintln!(
        "RMS reprojection error {:.3} px over {} views",
        fit.rms_px,
        names.len()
    );
    for (name, rms) in names.iter().zip(&fit.per_view_rms_px) {
        eprintln!("  {rms:.3} px  {name}");
    }
    for &i in &fit.outlier_views {
        if let Some(name) = names.get(i) {
            eprintln!("outlier view: {name} (drop it and calibrate again)");
        }
    }
}
