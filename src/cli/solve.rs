//! `deskrange solve`: detections (JSONL) and a profile in, results (JSONL) out.

use std::fs;
use std::io::{self, BufRead, BufReader};
use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result};
use clap::Args;
use indicatif::ProgressBar;

use super::mcap_args::McapArgs;
use super::rerun_args::RerunArgs;
use super::{open_output, progress_bar};
use crate::formats;
use crate::pipeline::{FrameOut, Sinks};
use crate::session;
use crate::solver::Solver;
use crate::solver::smooth::SmoothConfig;

/// The hold and handover rules with the robot at `robot_at` (World metres; `None`: the camera's
/// foot on the table).
pub(super) fn handover_config(
    robot_at: Option<[f64; 3]>,
) -> crate::solver::handover::HandoverConfig {
    crate::solver::handover::HandoverConfig {
        robot_in_world_m: robot_at,
        ..Default::default()
    }
}

/// `deskrange solve`.
#[derive(Debug, Args)]
pub struct SolveArgs {
    /// The calibration profile (TOML).
    #[arg(long)]
    pub profile: PathBuf,
    /// Detections, one frame per line; `-` reads standard input.
    #[arg(long)]
    pub detections: PathBuf,
    /// Results file; standard output when absent or `-`.
    #[arg(long)]
    pub output: Option<PathBuf>,
    /// Rerun logging (no frame is dropped: the solve waits for the logger).
    #[command(flatten)]
    pub rerun: RerunArgs,
    /// MCAP recording.
    #[command(flatten)]
    pub mcap: McapArgs,
    /// Smooth each track with a Kalman filter and predict where a moving object will stop:
    /// rows gain `filtered_point_in_world_m`, `velocity_in_world_m_s`, `sigma_filtered_m` and,
    /// while it moves, `motion_end_in_world_m`, `motion_end_time_s`.
    #[arg(long)]
    pub smooth: bool,
    /// Frames per second, for `--smooth` where a frame has no `time_s`.
    #[arg(long, default_value_t = 30.0, value_parser = super::args::positive_rate)]
    pub frame_rate: f64,
    /// Where the robot is, World metres `x,y,z`, for the hands' *handover ready* state (default:
    /// the camera's foot on the table).
    #[arg(long, value_parser = super::args::parse_point)]
    pub robot_at: Option<[f64; 3]>,
}

/// `deskrange solve`.
pub(super) fn run(args: &SolveArgs) -> Result<()> {
    args.mcap.refuse_images("solve")?;
    let (_, calibration) = session::load_profile(&args.profile)?;
    let mut solver = Solver::new(calibration).with_handover(handover_config(args.robot_at));
    if args.smooth {
        solver = solver.with_smoothing(SmoothConfig::default(), args.frame_rate);
    }
    let (input, total): (Box<dyn BufRead>, u64) = if args.detections == Path::new("-") {
        (Box::new(BufReader::new(io::stdin().lock())), 0)
    } else {
        let file = fs::File::open(&args.detections)
            .with_context(|| format!("opening detections {}", args.detections.display()))?;
        let len = file.metadata().map(|m| m.len()).unwrap_or(0);
        (Box::new(BufReader::with_capacity(1 << 16, file)), len)
    };
    let output = open_output(args.output.as_deref())?;
    let bar = if total > 0 {
        progress_bar(total, "solving")
    } else {
        ProgressBar::hidden()
    };
    // The outputs beside the results file: Rerun (waited for: nothing dropped) and MCAP.
    let mut sinks = Sinks::default();
    if let Some(l) = args.rerun.start()? {
        l.set_scene(crate::rerun_log::Scene::from_calibration(
            solver.calibration(),
        ));
        sinks.push(Box::new(crate::sinks::RerunSink::new(l, false)));
    }
    let geometry = crate::sinks::ros2::CellGeometry::from_calibration(solver.calibration());
    if let Some(sink) = args.mcap.start(Some(geometry), false)? {
        sinks.push(Box::new(sink));
    }
    let summary = formats::solve_stream_observed(
        &mut solver,
        input,
        output,
        |bytes| {
            if bytes & 0xFFFF < 256 {
                bar.set_position(bytes);
            }
        },
        |record, results| {
            let out = FrameOut {
                record,
                results,
                detect_time: std::time::Duration::ZERO,
                latency: None,
                capture_time_unix_s: None,
            };
            sinks.frame(&out, None)?;
            anyhow::Ok(())
        },
    )
    .with_context(|| format!("solving {}", args.detections.display()))?;
    bar.finish_and_clear();
    for line in sinks.finish()? {
        eprintln!("{line}");
    }
    eprintln!(
        "solved {} detections in {} frames: {} ok, {} errors",
        summary.detections, summary.frames, summary.ok, summary.errors
    );
    Ok(())
}
