//! The command line: [`Cli`] and [`Command`], dispatched by [`run`] to one module per subcommand,
//! each holding its clap arguments beside its handler; the helpers they share live here.

use std::fs;
use std::io::{self, BufWriter, IsTerminal as _, Write};
use std::path::Path;

use anyhow::{Context as _, Result};
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

use crate::session;

mod args;
pub mod calibrate;
pub mod calibrate_gripper;
mod calibrate_live;
pub(crate) mod calibrate_robot;
mod calibrate_tag;
mod demo;
mod detect;
mod eval;
mod fuse;
#[cfg(feature = "gui")]
mod gui;
mod live;
mod mcap_args;
mod profile;
mod rerun_args;
mod solve;
mod synth;
mod zenoh_args;

pub use calibrate::CalibrateCommand;
pub use demo::{DEMO_DETECTIONS, DEMO_PROFILE, DEMO_TRUTH};
pub use detect::DetectArgs;
pub use eval::EvalCommand;
#[cfg(feature = "gui")]
pub use gui::GuiArgs;
pub use live::LiveArgs;
pub use profile::ProfileCommand;
pub use rerun_args::RerunArgs;
pub use solve::SolveArgs;
pub use synth::SynthArgs;

pub use crate::solver::sheet::HEALTH_WARN_PERCENT;

/// deskrange: 3D positions of objects on and above a table from one RGB camera.
#[derive(Debug, Parser)]
#[command(name = "deskrange", version, about, long_about = None)]
pub struct Cli {
    /// What to do; without one, the app opens on the embedded demo (`demo` without the app).
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Solve the embedded demo workspace on the command line and compare with its ground truth.
    Demo,
    /// Open the desktop app (on the embedded demo when given nothing to open).
    #[cfg(feature = "gui")]
    Gui(GuiArgs),
    /// Solve detections (JSONL) with a profile into results (JSONL).
    Solve(SolveArgs),
    /// Check, convert and export profiles.
    #[command(subcommand)]
    Profile(ProfileCommand),
    /// Set a cell up: the camera's intrinsics from views of a chessboard.
    #[command(subcommand)]
    Calibrate(CalibrateCommand),
    /// Render a synthetic workspace: PNG frames, profile, detections and ground truth.
    Synth(SynthArgs),
    /// Find boxes in images (YOLO ONNX, palm detector, workspace background model, or boxes from
    /// another program), filter false hits, track, and write detections.
    Detect(Box<DetectArgs>),
    /// Measure accuracy.
    #[command(subcommand)]
    Eval(EvalCommand),
    /// List the V4L2 capture devices (`/dev/video*`) with their formats, sizes and frame rates.
    Cameras,
    /// Detect and solve a live MJPEG stream, newest frame first, and send the results to robots
    /// (JSON lines over TCP or UDP) and/or a file.
    Live(Box<LiveArgs>),
    /// Fuse many cells' objects into one world: every camera's `/<cell>/detections`, live over
    /// Zenoh or from their MCAP recordings, associated across cameras and fused by their
    /// covariances, one fused track per object.
    Fuse(Box<fuse::FuseArgs>),
}

/// Run a parsed command line.
///
/// # Errors
/// Whatever the subcommand reports; `main` prints it with its causes.
pub fn run(cli: Cli) -> Result<()> {
    #[cfg(feature = "gui")]
    let default = Command::Gui(GuiArgs::default());
    #[cfg(not(feature = "gui"))]
    let default = Command::Demo;
    match cli.command.unwrap_or(default) {
        Command::Demo => demo::run(),
        #[cfg(feature = "gui")]
        Command::Gui(args) => gui::run(args),
        Command::Solve(args) => solve::run(&args),
        Command::Profile(cmd) => profile::run(cmd),
        Command::Calibrate(cmd) => calibrate::run(&cmd),
        Command::Synth(args) => synth::run(&args),
        Command::Detect(args) => detect::run(&args),
        Command::Eval(cmd) => eval::run(cmd),
        Command::Live(args) => live::run(&args),
        Command::Fuse(args) => fuse::run(&args),
        Command::Cameras => cameras(),
    }
}

/// `deskrange cameras`: the capture devices, each with its formats, sizes and frame rates.
fn cameras() -> Result<()> {
    let (cameras, other, errors) = crate::live::v4l2::capture_devices();
    for c in &cameras {
        print!("{c}");
    }
    for e in &errors {
        eprintln!("{}", crate::error_chain::ErrorChain(e));
    }
    if other > 0 {
        eprintln!("{other} video node(s) that capture no video (UVC metadata nodes) left out");
    }
    if cameras.is_empty() {
        eprintln!("no V4L2 capture devices (/dev/video*) on this machine");
    }
    Ok(())
}

/// This process's resident memory, MiB (Linux `/proc/self/status`).
pub fn resident_mib() -> Option<f64> {
    let status = fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// A progress bar on standard error when it is a terminal, else a hidden one.
fn progress_bar(total: u64, what: &str) -> ProgressBar {
    if !io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {percent:>3}% {elapsed_precise} eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_message(what.to_owned());
    bar
}

/// A buffered writer to `path`, or to standard output when `None`.
fn open_output(path: Option<&Path>) -> Result<Box<dyn Write + Send>> {
    Ok(match path.filter(|p| *p != Path::new("-")) {
        None => Box::new(BufWriter::new(io::stdout())),
        Some(p) => Box::new(BufWriter::with_capacity(
            1 << 16,
            fs::File::create(p).with_context(|| format!("creating {}", p.display()))?,
        )),
    })
}

/// Write `text` to `path` (atomically), or to standard output when `None`.
fn write_text(path: Option<&Path>, text: &str) -> Result<()> {
    match path {
        Some(p) => Ok(session::write_atomic(p, text.as_bytes())?),
        None => {
            let mut out = io::stdout().lock();
            out.write_all(text.as_bytes())?;
            out.flush()?;
            Ok(())
        }
    }
}
