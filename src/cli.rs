//! The command line: argument definitions and one handler per subcommand.

use std::fmt::Write as _;
use std::fs;
use std::io::{self, BufRead, BufReader, BufWriter, IsTerminal as _, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result, bail};
use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

use crate::formats::{self, ResultRecord, Status};
use crate::intrinsics_io::{self, ExportFormat};
use crate::session;
use crate::solver::{Profile, Solver};
use crate::synth::{self, Noise, Scene, TruthRecord};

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
    /// Render a synthetic workspace: PNG frames, profile, detections and ground truth.
    Synth(SynthArgs),
    /// Find boxes in images (YOLO ONNX, palm detector, workspace background model, or boxes from
    /// another program), filter false hits, track, and write detections.
    Detect(Box<DetectArgs>),
    /// Measure accuracy.
    #[command(subcommand)]
    Eval(EvalCommand),
    /// List the V4L2 cameras (`/dev/video*`).
    Cameras,
    /// Detect and solve a live MJPEG stream, newest frame first, and send the results to robots
    /// (JSON lines over TCP or UDP) and/or a file.
    Live(Box<LiveArgs>),
}

/// `deskrange live`.
#[derive(Debug, Args)]
pub struct LiveArgs {
    /// An MJPEG stream: `http://host:port/path` serving `multipart/x-mixed-replace` JPEGs.
    #[arg(long, conflicts_with_all = ["stream", "replay"], required_unless_present_any = ["stream", "replay"])]
    pub mjpeg: Option<String>,
    /// A V4L2 camera (`/dev/video0`) or a stream FFmpeg reads (`rtsp://…`, `http://…/x.mkv`).
    #[arg(long, conflicts_with = "replay")]
    pub stream: Option<String>,
    /// Replay images, a folder, a glob or a video as a live camera at `--replay-fps`, looping.
    #[arg(long)]
    pub replay: Option<String>,
    /// Frame rate of `--replay`, frames per second.
    #[arg(long, default_value_t = 30.0)]
    pub replay_fps: f64,
    /// Print a status line (fps, drops, latency, memory) every this many seconds (0: never).
    #[arg(long, default_value_t = 0.0)]
    pub report_every: f64,
    /// Camera frame size `WxH` (V4L2 only; default: the camera's).
    #[arg(long, value_parser = parse_camera_size)]
    pub camera_size: Option<[u32; 2]>,
    /// Camera pixel format (V4L2 only): mjpeg, yuyv422, nv12, yuv420p, h264, rgb24, gray
    /// (default: the camera's).
    #[arg(long, value_parser = parse_camera_format)]
    pub camera_format: Option<String>,
    /// The calibration profile.
    #[arg(long)]
    pub profile: PathBuf,
    /// Detector settings (TOML, `deskrange/detect@1`).
    #[arg(long)]
    pub settings: Option<PathBuf>,
    /// The detector (default: the settings file's, else workspace).
    #[arg(long, value_enum)]
    pub backend: Option<crate::detect::BackendKind>,
    /// Workspace: an image of the empty workspace.
    #[arg(long)]
    pub background: Option<PathBuf>,
    /// Workspace: do not run the palm detector.
    #[arg(long)]
    pub no_hands: bool,
    /// YOLO: the model.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Serve results as JSON lines to every TCP client connecting here (e.g. 127.0.0.1:7000).
    #[arg(long)]
    pub serve_tcp: Option<std::net::SocketAddr>,
    /// Send results as UDP datagrams (one JSON line each) to this address.
    #[arg(long)]
    pub udp: Option<std::net::SocketAddr>,
    /// Also write the results JSONL here (`-`: standard output).
    #[arg(long)]
    pub output: Option<PathBuf>,
    /// Stop after this many processed frames (0: run until interrupted).
    #[arg(long, default_value_t = 0)]
    pub frames: u64,
    /// Stop after this many seconds (0: no limit).
    #[arg(long, default_value_t = 0.0)]
    pub seconds: f64,
    /// Rerun logging.
    #[command(flatten)]
    pub rerun: RerunArgs,
}

/// `--rerun` and `--rerun-images`, shared by `gui`, `solve`, `detect` and `live`.
#[derive(Debug, Args, Default, Clone)]
pub struct RerunArgs {
    /// Log to Rerun: `spawn` (start the `rerun` viewer from `pip install rerun-sdk==0.36.3`),
    /// `connect` or `connect=URL` (a running viewer, default rerun+http://127.0.0.1:9876/proxy),
    /// or `save=PATH.rrd`.
    #[arg(long, value_name = "spawn|connect[=URL]|save=PATH")]
    pub rerun: Option<crate::rerun_log::RerunTarget>,
    /// How frames go to Rerun.
    #[arg(long, value_enum, default_value = "jpeg")]
    pub rerun_images: crate::rerun_log::ImageMode,
}

impl RerunArgs {
    /// The logger, when `--rerun` was given.
    ///
    /// # Errors
    /// The destination cannot be opened.
    pub fn start(&self) -> Result<Option<crate::rerun_log::RerunLogger>> {
        self.start_as(false)
    }

    /// [`Self::start`], for a run without an end (`live`) when `live`.
    ///
    /// # Errors
    /// The destination cannot be opened.
    pub fn start_as(&self, live: bool) -> Result<Option<crate::rerun_log::RerunLogger>> {
        use crate::rerun_log::RerunLogger;
        let Some(target) = &self.rerun else {
            return Ok(None);
        };
        let logger = if live {
            RerunLogger::start_live(target, self.rerun_images)?
        } else {
            RerunLogger::start(target, self.rerun_images)?
        };
        eprintln!("logging to Rerun: {target}");
        Ok(Some(logger))
    }
}

/// Close a logger and say what it did.
fn finish_rerun(logger: Option<crate::rerun_log::RerunLogger>) -> Result<()> {
    if let Some(l) = logger {
        let target = l.target().clone();
        let counts = l.finish()?;
        eprintln!(
            "Rerun ({target}): {} frames logged, {} dropped (queue full)",
            counts.logged, counts.dropped
        );
    }
    Ok(())
}

/// `deskrange eval …`.
#[derive(Debug, Subcommand)]
pub enum EvalCommand {
    /// On-desk distance error against real RGB-D frames (`<frame>/{depth.png, camera.json}`), for
    /// the paper's method, the paper's with estimated tilt, the plane model and sheet calibration.
    Rgbd {
        /// A folder of frame folders (or of source folders of frame folders).
        dir: PathBuf,
        /// Write `report.md` and `report.json` here (created); the Markdown goes to stdout too.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Perturbation draws per frame.
        #[arg(long, default_value_t = 10)]
        draws: usize,
        /// Seed of the perturbations.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Every method's error on `deskrange synth` scenes against H, θ, roll, click noise and lens
    /// distortion, and the in-air method against lift height (1 px box noise).
    Synth {
        /// The base scene (default: the embedded demo).
        #[arg(long)]
        scene: Option<PathBuf>,
        /// Write `synth-report.md` and `synth-report.json` here (created).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Noise draws per point.
        #[arg(long, default_value_t = 5)]
        draws: usize,
        /// Seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
}

/// `deskrange detect`.
#[derive(Debug, Args)]
pub struct DetectArgs {
    /// Images: a file, a folder or a glob (quote it). Optional for `--backend external` with
    /// `--boxes`, which then converts, filters and tracks the boxes alone.
    #[arg(long)]
    pub images: Option<String>,
    /// The detector.
    #[arg(long, value_enum)]
    pub backend: Option<crate::detect::BackendKind>,
    /// Detector settings (TOML, `deskrange/detect@1`); flags override it.
    #[arg(long)]
    pub settings: Option<PathBuf>,
    /// ONNX inference engine.
    #[arg(long, value_enum)]
    pub engine: Option<crate::detect::EngineChoice>,
    /// YOLO: the model (`.onnx`, YOLOv5 or YOLOv8/11 export). Palm: a replacement model.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Class names (one per line, or `{0: 'a', 1: 'b'}`), for YOLO models and YOLO txt labels.
    #[arg(long)]
    pub names: Option<PathBuf>,
    /// Minimum score.
    #[arg(long)]
    pub score_min: Option<f64>,
    /// YOLO input size for models with dynamic input, pixels.
    #[arg(long)]
    pub input_size: Option<usize>,
    /// Workspace: an image of the empty workspace.
    #[arg(long)]
    pub background: Option<PathBuf>,
    /// Workspace: do not run the palm detector.
    #[arg(long)]
    pub no_hands: bool,
    /// External: boxes from a detections JSONL, a MOTChallenge `.txt` or a folder of YOLO txt.
    #[arg(long)]
    pub boxes: Option<PathBuf>,
    /// Exclusion zone `x0,y0,x1,y1` in pixels (repeatable): boxes centred in it are dropped.
    #[arg(long, value_parser = parse_rect)]
    pub exclude: Vec<[f64; 4]>,
    /// Smallest box area kept, pixels².
    #[arg(long)]
    pub min_area: Option<f64>,
    /// Largest box area kept, pixels².
    #[arg(long)]
    pub max_area: Option<f64>,
    /// Image rows `V0,V1` of the table's near edge: hands lying there are not handovers.
    #[arg(long, value_parser = parse_pair)]
    pub table_edge_rows: Option<[f64; 2]>,
    /// Leave `track_id` out instead of tracking.
    #[arg(long)]
    pub no_track: bool,
    /// Output format.
    #[arg(long, value_enum, default_value = "jsonl")]
    pub format: crate::detect::external::ExternalFormat,
    /// Output file (a folder for `--format yolo`); standard output when absent.
    #[arg(long)]
    pub output: Option<PathBuf>,
    /// Frame rate for `time_s`, Hz (0: leave it out).
    #[arg(long, default_value_t = 0.0)]
    pub frame_rate: f64,
    /// A profile: with `--rerun`, the boxes are solved and logged with their 3D points.
    #[arg(long)]
    pub profile: Option<PathBuf>,
    /// Rerun logging.
    #[command(flatten)]
    pub rerun: RerunArgs,
}

fn parse_camera_size(s: &str) -> Result<[u32; 2], String> {
    crate::live::ffmpeg::parse_camera_size(s).map_err(|e| e.to_string())
}

fn parse_camera_format(s: &str) -> Result<String, String> {
    crate::live::ffmpeg::CameraMode::new(None, Some(s))
        .map(|m| m.format.unwrap_or_default())
        .map_err(|e| e.to_string())
}

fn parse_numbers<const N: usize>(text: &str) -> Result<[f64; N], String> {
    let values: Vec<f64> = text
        .split(',')
        .map(|v| {
            v.trim()
                .parse::<f64>()
                .map_err(|_| format!("{v:?} is not a number"))
        })
        .collect::<Result<_, _>>()?;
    let values: [f64; N] = values
        .try_into()
        .map_err(|_| format!("expected {N} comma-separated numbers"))?;
    if values.iter().any(|v| !v.is_finite()) {
        return Err("every number must be finite".to_owned());
    }
    Ok(values)
}

fn parse_rect(text: &str) -> Result<[f64; 4], String> {
    let r = parse_numbers::<4>(text)?;
    if !(r[0] < r[2] && r[1] < r[3]) {
        return Err("expected x0,y0,x1,y1 with x0 < x1 and y0 < y1".to_owned());
    }
    Ok(r)
}

fn parse_pair(text: &str) -> Result<[f64; 2], String> {
    parse_numbers::<2>(text)
}

/// `deskrange gui`.
#[cfg(feature = "gui")]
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

#[cfg(feature = "gui")]
fn parse_window_size(s: &str) -> Result<[f32; 2], String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("window size \"{s}\" must be WIDTHxHEIGHT, e.g. 1400x860"))?;
    let parse = |v: &str| match v.trim().parse::<f32>() {
        Ok(n) if n.is_finite() && (200.0..=10000.0).contains(&n) => Ok(n),
        _ => Err(format!(
            "window size \"{s}\": {v} must be a number of points in 200..=10000"
        )),
    };
    Ok([parse(w)?, parse(h)?])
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
    /// Results file; standard output when absent.
    #[arg(long)]
    pub output: Option<PathBuf>,
    /// Rerun logging (no frame is dropped: the solve waits for the logger).
    #[command(flatten)]
    pub rerun: RerunArgs,
}

/// `deskrange profile …`.
#[derive(Debug, Subcommand)]
pub enum ProfileCommand {
    /// Validate a profile and print what the solver derives from it.
    Validate {
        /// The profile.
        profile: PathBuf,
    },
    /// Put intrinsics from a ROS camera_info YAML, an OpenCV YAML or JSON into a profile.
    ImportIntrinsics {
        /// The intrinsics file.
        file: PathBuf,
        /// The profile to update (its other sections are kept).
        #[arg(long)]
        profile: PathBuf,
        /// Write the updated profile here instead of over `--profile`.
        #[arg(long)]
        output: Option<PathBuf>,
    },
    /// Calibrate the table plane from a sheet of known size lying on it: its four clicked corners
    /// (raw pixels: near-left, near-right, far-right, far-left) and the profile's intrinsics give H,
    /// θ and φ, written into `[workspace]` (with `model = "plane"`) and their σ into
    /// `[uncertainty]`.
    Sheet {
        /// The profile to update (needs `[camera]`).
        #[arg(long)]
        profile: PathBuf,
        /// The corners `u,v u,v u,v u,v` (near-left, near-right, far-right, far-left).
        #[arg(long, num_args = 4, value_parser = parse_pair)]
        corners: Vec<[f64; 2]>,
        /// Sheet size: `a4` (0.297 × 0.210 m, long edge near), `a4-portrait`, `letter`,
        /// `letter-portrait`, or `WIDTHxDEPTH` in metres (the near edge first).
        #[arg(long, default_value = "a4")]
        size: String,
        /// σ of each corner click, pixels (default: the profile's `uncertainty.click_px`, else 0.5).
        #[arg(long)]
        click_px: Option<f64>,
        /// Write the updated profile here instead of over `--profile`.
        #[arg(long)]
        output: Option<PathBuf>,
    },
    /// Estimate the tilt θ (and roll φ) from the clicked marker with K, H, W and L′, and report
    /// how far the typed θ and φ disagree with the marker (the health check).
    Check {
        /// The profile (needs `[camera]` and the marker's two ends).
        profile: PathBuf,
        /// Keep the roll at the profile's value and estimate θ alone.
        #[arg(long)]
        fixed_roll: bool,
    },
    /// Write a profile (or its intrinsics) in another format.
    Export {
        /// The profile.
        #[arg(long)]
        profile: PathBuf,
        /// The format.
        #[arg(long, value_enum)]
        format: ExportFormat,
        /// Output file; standard output when absent.
        #[arg(long)]
        output: Option<PathBuf>,
    },
}

/// `deskrange synth`.
#[derive(Debug, Args)]
pub struct SynthArgs {
    /// The scene (TOML, `deskrange/scene@1`); the embedded demo scene when absent.
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Output folder (created).
    #[arg(long)]
    pub out: PathBuf,
    /// Write `support` hints into the detections.
    #[arg(long)]
    pub hints: bool,
    /// σ of the marker clicks, pixels.
    #[arg(long, default_value_t = 0.0)]
    pub click_noise_px: f64,
    /// σ of each box edge, pixels.
    #[arg(long, default_value_t = 0.0)]
    pub box_noise_px: f64,
    /// Seed of the noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Skip the PNG frames.
    #[arg(long)]
    pub no_images: bool,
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
        Command::Demo => demo(),
        #[cfg(feature = "gui")]
        Command::Gui(args) => crate::ui::run(crate::ui::AppArgs {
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
            ),
        }),
        Command::Solve(args) => solve(&args),
        Command::Profile(cmd) => profile(cmd),
        Command::Synth(args) => synth_cmd(&args),
        Command::Detect(args) => detect_cmd(&args),
        Command::Eval(EvalCommand::Rgbd {
            dir,
            out,
            draws,
            seed,
        }) => eval_rgbd(&dir, out.as_deref(), draws, seed),
        Command::Live(args) => live_cmd(&args),
        Command::Cameras => {
            let cams = crate::live::ffmpeg::list_cameras();
            if cams.is_empty() {
                eprintln!("no V4L2 cameras (/dev/video*) on this machine");
            }
            for c in cams {
                println!("{c}");
            }
            Ok(())
        }
        Command::Eval(EvalCommand::Synth {
            scene,
            out,
            draws,
            seed,
        }) => eval_synth_cmd(scene.as_deref(), out.as_deref(), draws, seed),
    }
}

fn live_cmd(args: &LiveArgs) -> Result<()> {
    use crate::detect::{DetectSettings, Pipeline, PixelsRef};
    use crate::live::{LiveStatus, robot};
    use std::time::{Duration, Instant};
    let (_, calibration) = session::load_profile(&args.profile)?;
    let mut solver = Solver::new(calibration);
    let mut settings = match &args.settings {
        Some(p) => DetectSettings::load(p)?,
        None => DetectSettings::default(),
    };
    if let Some(b) = args.backend {
        settings.backend = b;
    }
    settings.workspace.background = args.background.clone().or(settings.workspace.background);
    if args.no_hands {
        settings.workspace.hands = false;
    }
    settings.yolo.model = args.model.clone().or(settings.yolo.model);
    let detector = settings.build(None)?;
    eprintln!("detector: {}", detector.describe());
    let mut pipeline = Pipeline::new(detector, settings.filter.clone(), settings.tracker);
    let mut outputs = Vec::new();
    if let Some(a) = args.serve_tcp {
        let o = robot::ResultOutput::tcp(a)?;
        if let robot::ResultOutput::Tcp { address, .. } = &o {
            eprintln!("serving results on tcp://{address}");
        }
        outputs.push(o);
    }
    if let Some(a) = args.udp {
        outputs.push(robot::ResultOutput::udp(a)?);
        eprintln!("sending results to udp://{a}");
    }
    let mut file = match args.output.as_deref() {
        Some(p) if p == Path::new("-") => Some(open_output(None)?),
        Some(p) => Some(open_output(Some(p))?),
        None => None,
    };
    let stats = robot::OutputStats::default();
    let rerun = args.rerun.start_as(true)?;
    if let Some(l) = &rerun {
        l.set_scene(crate::rerun_log::Scene::from_calibration(
            solver.calibration(),
        ));
    }
    let live = live_input(
        args.mjpeg.as_deref(),
        args.stream.as_deref(),
        args.camera_size,
        args.camera_format.as_deref(),
        args.replay.as_deref(),
        args.replay_fps,
    )
    .context("give --mjpeg URL, --stream URL|/dev/videoN or --replay IMAGES|VIDEO")?
    .open()?;
    eprintln!("reading {}", live.describe);
    let started = Instant::now();
    let (mut processed, mut latency_s, mut detect_s) = (0u64, 0.0f64, 0.0f64);
    let mut last_status = LiveStatus::Connecting;
    // The periodic report: frames and latency since the last one.
    let mut report_at =
        (args.report_every > 0.0).then(|| started + Duration::from_secs_f64(args.report_every));
    let (mut report_frames, mut report_latency_s, mut report_since) = (0u64, 0.0f64, started);
    loop {
        if let Some(at) = report_at.filter(|at| Instant::now() >= *at) {
            let now = Instant::now();
            let span = now.duration_since(report_since).as_secs_f64();
            let counts = rerun
                .as_ref()
                .map(crate::rerun_log::RerunLogger::counts)
                .unwrap_or_default();
            eprintln!(
                "report t_s={:.0} fps={:.2} processed={processed} source_frames={} source_dropped={} corrupt={} reconnects={} rerun_logged={} rerun_dropped={} latency_ms={:.2} rss_mib={}",
                now.duration_since(started).as_secs_f64(),
                report_frames as f64 / span.max(1e-9),
                live.stats.frames.load(std::sync::atomic::Ordering::Relaxed),
                live.stats
                    .dropped
                    .load(std::sync::atomic::Ordering::Relaxed),
                live.stats
                    .corrupt
                    .load(std::sync::atomic::Ordering::Relaxed),
                live.stats
                    .reconnects
                    .load(std::sync::atomic::Ordering::Relaxed),
                counts.logged,
                counts.dropped,
                1e3 * report_latency_s / report_frames.max(1) as f64,
                resident_mib().map_or_else(|| "?".to_owned(), |m| format!("{m:.1}")),
            );
            (report_frames, report_latency_s, report_since) = (0, 0.0, now);
            report_at = Some(at + Duration::from_secs_f64(args.report_every));
        }
        if args.frames > 0 && processed >= args.frames {
            break;
        }
        if args.seconds > 0.0 && started.elapsed().as_secs_f64() >= args.seconds {
            break;
        }
        let status = live.status();
        if status != last_status {
            match &status {
                LiveStatus::Retrying {
                    error,
                    attempt,
                    wait,
                } => {
                    eprintln!(
                        "stream lost ({error}); retry {attempt} in {:.1} s",
                        wait.as_secs_f64()
                    );
                }
                LiveStatus::Streaming => eprintln!("streaming"),
                _ => {}
            }
            last_status = status;
        }
        let Some(f) = live.wait(Duration::from_millis(100)) else {
            continue;
        };
        let pixels = PixelsRef::rgba(f.frame.width_px, f.frame.height_px, &f.frame.rgba);
        let out = match pipeline.process(f.seq, &pixels) {
            Ok(o) => o,
            Err(e) => {
                eprintln!("frame {}: {}", f.seq, crate::error_chain::ErrorChain(&e));
                continue;
            }
        };
        detect_s += out.detect_time.as_secs_f64();
        let rec = out.record(Some(f.time_s));
        let results = formats::solve_record(&mut solver, &rec);
        for o in &outputs {
            o.send(&results, &stats)?;
        }
        if let Some(w) = file.as_mut() {
            for r in &results {
                serde_json::to_writer(&mut *w, r)?;
                w.write_all(b"\n")?;
            }
            w.flush()?;
        }
        let latency = f.decoded_at.elapsed().as_secs_f64();
        latency_s += latency;
        report_latency_s += latency;
        report_frames += 1;
        processed += 1;
        // Live: never wait for the logger; a full queue drops the frame (counted).
        if let Some(l) = &rerun {
            l.try_log(crate::rerun_log::FrameLog {
                frame: rec.frame,
                time_s: rec.time_s,
                image: Some(std::sync::Arc::clone(&f.frame)),
                detections: rec.detections,
                results,
            });
        }
    }
    live.stop();
    finish_rerun(rerun)?;
    let s = &live.stats;
    let n = processed.max(1) as f64;
    eprintln!(
        "{processed} frames processed in {:.1} s; source: {} decoded, {} dropped (newest frame only), {} corrupt, {} reconnects; {:.1} ms in the detector and {:.1} ms from decode to results per frame; {} result lines sent",
        started.elapsed().as_secs_f64(),
        s.frames.load(std::sync::atomic::Ordering::Relaxed),
        s.dropped.load(std::sync::atomic::Ordering::Relaxed),
        s.corrupt.load(std::sync::atomic::Ordering::Relaxed),
        s.reconnects.load(std::sync::atomic::Ordering::Relaxed),
        1e3 * detect_s / n,
        1e3 * latency_s / n,
        stats.lines.load(std::sync::atomic::Ordering::Relaxed)
    );
    Ok(())
}

fn eval_synth_cmd(scene: Option<&Path>, out: Option<&Path>, draws: usize, seed: u64) -> Result<()> {
    if draws == 0 {
        bail!("--draws must be at least 1");
    }
    let base = match scene {
        Some(p) => Scene::from_toml_str(
            &fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
        )
        .with_context(|| p.display().to_string())?,
        None => Scene::demo()?,
    };
    let bar = progress_bar(1, "sweeping");
    let report = crate::eval::eval_synth(&base, draws, seed, |done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    });
    bar.finish_and_clear();
    let md = crate::eval::synth_markdown(&report);
    if let Some(out) = out {
        fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
        session::write_atomic(&out.join("synth-report.md"), md.as_bytes())?;
        session::write_atomic(
            &out.join("synth-report.json"),
            serde_json::to_string_pretty(&report)?.as_bytes(),
        )?;
    }
    write_text(None, &md)
}

fn eval_rgbd(dir: &Path, out: Option<&Path>, draws: usize, seed: u64) -> Result<()> {
    use crate::eval;
    if draws == 0 {
        bail!("--draws must be at least 1");
    }
    let frames = eval::find_frames(dir)?;
    let bar = progress_bar(frames.len() as u64, "evaluating");
    let mut reports = Vec::new();
    let mut pooled: Vec<Vec<f64>> = vec![Vec::new(); eval::METHODS.len()];
    let mut plotted: Vec<Vec<[f64; 4]>> = vec![Vec::new(); eval::METHODS.len()];
    let mut size_px = [0.0f64; 2];
    let mut failed = vec![0usize; eval::METHODS.len()];
    for (i, f) in frames.iter().enumerate() {
        bar.set_position(i as u64);
        let name = f.strip_prefix(dir).unwrap_or(f).display().to_string();
        let name = if name.is_empty() {
            f.display().to_string()
        } else {
            name
        };
        match eval::eval_frame(f, &name, draws, seed.wrapping_add(i as u64)) {
            Ok((report, (errors, samples))) => {
                for (p, s) in plotted.iter_mut().zip(samples) {
                    p.extend(s);
                }
                if let Ok(text) = fs::read_to_string(f.join("camera.json"))
                    && let Ok(c) = serde_json::from_str::<eval::FrameCamera>(&text)
                {
                    size_px = [
                        size_px[0].max(f64::from(c.width_px)),
                        size_px[1].max(f64::from(c.height_px)),
                    ];
                }
                for ((p, e), (fl, m)) in pooled
                    .iter_mut()
                    .zip(errors)
                    .zip(failed.iter_mut().zip(&report.methods))
                {
                    p.extend(e);
                    *fl += m.failed;
                }
                reports.push(report);
            }
            Err(e) => bar.suspend(|| eprintln!("skipping {name}: {e:#}")),
        }
    }
    bar.finish_and_clear();
    if reports.is_empty() {
        bail!("no frame could be evaluated");
    }
    let overall = pooled
        .into_iter()
        .zip(failed)
        .zip(eval::METHODS)
        .map(|((e, f), m)| {
            let mut e = e;
            e.sort_by(f64::total_cmp);
            let pct = |q: f64| {
                e.get(((e.len().max(1) - 1) as f64 * q).round() as usize)
                    .map_or(f64::NAN, |v| 100.0 * v)
            };
            eval::MethodStats {
                method: m.to_owned(),
                median_percent: pct(0.5),
                p95_percent: pct(0.95),
                samples: e.len(),
                failed: f,
            }
        })
        .collect();
    let report = eval::Report {
        frames: reports,
        overall,
        draws,
        seed,
    };
    let mut md = eval::markdown(&report);
    if let Some(out) = out {
        fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
        md.push_str(&eval::write_plots(out, &plotted, size_px)?);
        session::write_atomic(&out.join("report.md"), md.as_bytes())?;
        session::write_atomic(
            &out.join("report.json"),
            serde_json::to_string_pretty(&report)?.as_bytes(),
        )?;
    }
    write_text(None, &md)
}

fn detect_settings(args: &DetectArgs) -> Result<crate::detect::DetectSettings> {
    use crate::detect::{BackendKind, DetectSettings, Zone};
    let mut s = match &args.settings {
        Some(p) => DetectSettings::load(p)?,
        None => DetectSettings::default(),
    };
    if let Some(b) = args.backend {
        s.backend = b;
    }
    if let Some(e) = args.engine {
        s.engine = e;
    }
    match s.backend {
        BackendKind::Yolo => {
            s.yolo.model = args.model.clone().or(s.yolo.model);
            s.yolo.names = args.names.clone().or(s.yolo.names);
            s.yolo.score_min = args.score_min.or(s.yolo.score_min);
            s.yolo.input_size_px = args.input_size.or(s.yolo.input_size_px);
        }
        BackendKind::Palm | BackendKind::Workspace => {
            s.palm.model = args.model.clone().or(s.palm.model);
            s.palm.score_min = args.score_min.or(s.palm.score_min);
        }
        BackendKind::External => {
            s.external.names = args.names.clone().or(s.external.names);
        }
    }
    s.workspace.background = args.background.clone().or(s.workspace.background);
    if args.no_hands {
        s.workspace.hands = false;
    }
    s.external.path = args.boxes.clone().or(s.external.path);
    for (i, r) in args.exclude.iter().enumerate() {
        s.filter
            .zones
            .push(Zone::rect(&format!("--exclude {}", i + 1), *r));
    }
    if let Some(a) = args.min_area {
        s.filter.min_area_px = a;
    }
    if let Some(a) = args.max_area {
        s.filter.max_area_px = a;
    }
    if let Some(r) = args.table_edge_rows {
        s.filter.table_edge_rows_px = Some(r);
    }
    s.filter
        .validate()
        .map_err(|e| anyhow::anyhow!("filter: {e}"))?;
    Ok(s)
}

fn detect_cmd(args: &DetectArgs) -> Result<()> {
    use crate::detect::{Pipeline, PixelsRef, external};
    let settings = detect_settings(args)?;
    // Images (a file, a folder, a glob) or a video file.
    let mut images = args
        .images
        .as_deref()
        .map(crate::source::video::open_frames)
        .transpose()?;
    let first_wh = match images.as_mut() {
        Some(source) => {
            let n = source.frame_count().unwrap_or(0);
            (0..n)
                .find_map(|i| source.read(i).ok())
                .map(|f| (f.width_px, f.height_px))
        }
        None => None,
    };
    // Boxes from a file with no images are streamed through the filter and tracker line by line
    // (constant memory) instead of being loaded as a detector.
    let streaming_boxes =
        images.is_none() && settings.backend == crate::detect::BackendKind::External;
    let detector: Box<dyn crate::detect::Detector> = if streaming_boxes {
        let path =
            settings.external.path.clone().context(
                "give --images, or --backend external --boxes FILE to convert boxes alone",
            )?;
        Box::new(external::ExternalDetector::new(
            &[],
            format!("external boxes streamed from {}", path.display()),
        ))
    } else {
        settings.build(first_wh.map(|(w, h)| [w, h]))?
    };
    eprintln!("detector: {}", detector.describe());
    let mut pipeline = Pipeline::new(detector, settings.filter.clone(), settings.tracker);
    let time_of = |frame: u64| (args.frame_rate > 0.0).then(|| frame as f64 / args.frame_rate);
    // With --rerun, every frame goes to the log (waiting for it: nothing is dropped); with a
    // profile too, its boxes are solved for the 3D view.
    let rerun = args.rerun.start()?;
    let mut rerun_solver = match &args.profile {
        Some(p) => Some(Solver::new(session::load_profile(p)?.1)),
        None => None,
    };
    if let (Some(l), Some(s)) = (&rerun, &rerun_solver) {
        l.set_scene(crate::rerun_log::Scene::from_calibration(s.calibration()));
    }
    let mut to_rerun = |rec: &formats::FrameRecord, image: Option<crate::source::Frame>| {
        let Some(l) = &rerun else {
            return Ok(());
        };
        let results = rerun_solver
            .as_mut()
            .map(|s| formats::solve_record(s, rec))
            .unwrap_or_default();
        l.log(crate::rerun_log::FrameLog {
            frame: rec.frame,
            time_s: rec.time_s,
            image: image.map(std::sync::Arc::new),
            detections: rec.detections.clone(),
            results,
        })
    };
    // JSONL and MOT stream out frame by frame; YOLO txt needs every label first.
    let mut output = match args.format {
        external::ExternalFormat::Yolo => None,
        _ => Some(open_output(args.output.as_deref())?),
    };
    let mut held: Vec<formats::FrameRecord> = Vec::new();
    let (mut frames, mut boxes) = (0usize, 0usize);
    let mut emit = |rec: formats::FrameRecord| -> Result<()> {
        frames += 1;
        boxes += rec.detections.len();
        match (&mut output, args.format) {
            (Some(out), external::ExternalFormat::Jsonl) => {
                serde_json::to_writer(&mut *out, &rec)?;
                out.write_all(b"\n")?;
            }
            (Some(out), _) => {
                out.write_all(external::write_mot(std::slice::from_ref(&rec)).as_bytes())?;
            }
            (None, _) => held.push(rec),
        }
        Ok(())
    };
    // Detector time per frame; the first frame (engine warm-up) is reported apart.
    let (mut dropped, mut skipped, mut detect_s) = (0usize, 0usize, 0.0f64);
    let mut first_s: Option<f64> = None;
    match images.as_mut() {
        Some(source) => {
            let n = source.frame_count().unwrap_or(0);
            let bar = progress_bar(n as u64, "detecting");
            for i in 0..n {
                bar.set_position(i as u64);
                let frame = i as u64;
                let image = match source.read(i) {
                    Ok(f) => f,
                    Err(e) => {
                        let e = crate::error_chain::ErrorChain(&e);
                        bar.suspend(|| eprintln!("skipping frame {frame}: {e}"));
                        skipped += 1;
                        continue;
                    }
                };
                let where_ = source.locator(i).unwrap_or_default();
                let out = pipeline
                    .process(
                        frame,
                        &PixelsRef::rgba(image.width_px, image.height_px, &image.rgba),
                    )
                    .with_context(|| format!("frame {frame} ({where_})"))?;
                dropped += out.dropped.len();
                if first_s.is_none() {
                    first_s = Some(out.detect_time.as_secs_f64());
                } else {
                    detect_s += out.detect_time.as_secs_f64();
                }
                let mut rec = out.record(time_of(frame));
                if args.no_track {
                    rec.detections.iter_mut().for_each(|d| d.track_id = None);
                }
                to_rerun(&rec, Some(image))?;
                emit(rec)?;
            }
            bar.finish_and_clear();
        }
        None => {
            let path = settings.external.path.as_deref().context(
                "give --images, or --backend external --boxes FILE to convert boxes alone",
            )?;
            let format = external::ExternalFormat::guess(path);
            if format == external::ExternalFormat::Yolo {
                bail!("YOLO txt labels are normalised to the image size: give --images too");
            }
            let mut each = |f: formats::FrameRecord| -> Result<()> {
                let boxes = f.detections.iter().map(external::box_of).collect();
                let out = pipeline.filter_and_track(f.frame, boxes, std::time::Duration::ZERO);
                dropped += out.dropped.len();
                let mut rec = out.record(f.time_s.or_else(|| time_of(f.frame)));
                if args.no_track {
                    rec.detections.iter_mut().for_each(|d| d.track_id = None);
                }
                to_rerun(&rec, None)?;
                emit(rec)
            };
            if format == external::ExternalFormat::Jsonl {
                let file =
                    fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
                for (i, line) in BufReader::with_capacity(1 << 16, file).lines().enumerate() {
                    let line = line
                        .with_context(|| format!("{}: reading line {}", path.display(), i + 1))?;
                    if line.trim().is_empty() {
                        continue;
                    }
                    each(
                        formats::parse_frame_line(&line, i as u64 + 1)
                            .with_context(|| path.display().to_string())?,
                    )?;
                }
            } else {
                for f in external::read_path(path, format, None)? {
                    each(f)?;
                }
            }
        }
    }
    if let Some(mut out) = output {
        out.flush()?;
    }
    finish_rerun(rerun)?;
    if args.format == external::ExternalFormat::Yolo {
        let dir = args
            .output
            .as_deref()
            .context("--format yolo writes a folder: give --output DIR")?;
        let (w, h) = first_wh.context("--format yolo needs --images (for the image size)")?;
        let mut names: Vec<String> = Vec::new();
        if let Some(n) = &args.names {
            names = crate::detect::yolo::read_names_file(n)?;
        }
        for r in &held {
            for d in &r.detections {
                let label = d.label.clone().unwrap_or_else(|| "object".to_owned());
                if !names.contains(&label) {
                    names.push(label);
                }
            }
        }
        external::write_yolo_dir(
            &held,
            dir,
            &external::YoloTxtContext {
                image_wh: [w, h],
                names: names.clone(),
            },
        )?;
        session::write_atomic(
            &dir.join("classes.txt"),
            (names.join("\n") + "\n").as_bytes(),
        )?;
    }
    eprintln!(
        "{frames} frames, {boxes} boxes, {dropped} dropped by the filter, {skipped} unreadable frames skipped{}",
        match first_s {
            Some(first) if frames > 1 => format!(
                ", {:.1} ms per frame in the detector (mean of frames 2–{frames}; the first took \
                 {:.1} ms)",
                1e3 * detect_s / (frames - 1) as f64,
                1e3 * first
            ),
            Some(first) => format!(", {:.1} ms in the detector", 1e3 * first),
            None => String::new(),
        }
    );
    Ok(())
}

/// The live input named by `--mjpeg`, `--stream` (with `--camera-size`) or `--replay` (with
/// `--replay-fps`).
fn live_input(
    mjpeg: Option<&str>,
    stream: Option<&str>,
    camera_size: Option<[u32; 2]>,
    camera_format: Option<&str>,
    replay: Option<&str>,
    replay_fps: f64,
) -> Option<crate::live::LiveInput> {
    use crate::live::LiveInput;
    match (mjpeg, stream, replay) {
        (Some(u), _, _) => Some(LiveInput::Mjpeg(u.to_owned())),
        (None, Some(s), _) => Some(LiveInput::Stream(
            s.to_owned(),
            crate::live::ffmpeg::CameraMode {
                size: camera_size,
                format: camera_format.map(str::to_owned),
            },
        )),
        (None, None, Some(r)) => Some(LiveInput::Replay(r.to_owned(), replay_fps)),
        (None, None, None) => None,
    }
}

/// This process's resident memory, MiB (Linux `/proc/self/status`).
pub fn resident_mib() -> Option<f64> {
    let status = fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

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

fn open_output(path: Option<&Path>) -> Result<Box<dyn Write>> {
    Ok(match path {
        None => Box::new(BufWriter::new(io::stdout().lock())),
        Some(p) => Box::new(BufWriter::with_capacity(
            1 << 16,
            fs::File::create(p).with_context(|| format!("creating {}", p.display()))?,
        )),
    })
}

fn solve(args: &SolveArgs) -> Result<()> {
    let (_, calibration) = session::load_profile(&args.profile)?;
    let mut solver = Solver::new(calibration);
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
    let rerun = args.rerun.start()?;
    if let Some(l) = &rerun {
        l.set_scene(crate::rerun_log::Scene::from_calibration(
            solver.calibration(),
        ));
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
        |frame, results| match &rerun {
            Some(l) => l.log(crate::rerun_log::FrameLog {
                frame: frame.frame,
                time_s: frame.time_s,
                image: None,
                detections: frame.detections,
                results,
            }),
            None => Ok(()),
        },
    )
    .with_context(|| format!("solving {}", args.detections.display()))?;
    bar.finish_and_clear();
    finish_rerun(rerun)?;
    eprintln!(
        "solved {} detections in {} frames: {} ok, {} errors",
        summary.detections, summary.frames, summary.ok, summary.errors
    );
    Ok(())
}

fn write_text(path: Option<&Path>, text: &str) -> Result<()> {
    match path {
        Some(p) => session::write_atomic(p, text.as_bytes()),
        None => {
            let mut out = io::stdout().lock();
            out.write_all(text.as_bytes())?;
            out.flush()?;
            Ok(())
        }
    }
}

pub use crate::solver::sheet::HEALTH_WARN_PERCENT;

fn sheet_size(text: &str) -> Result<(f64, f64)> {
    Ok(match text.to_ascii_lowercase().as_str() {
        "a4" => (0.297, 0.210),
        "a4-portrait" => (0.210, 0.297),
        "letter" => (0.2794, 0.2159),
        "letter-portrait" => (0.2159, 0.2794),
        other => {
            let (w, d) = other.split_once('x').with_context(|| {
                format!("--size {other:?}: expected a4, letter, or WIDTHxDEPTH in metres")
            })?;
            let parse = |v: &str| -> Result<f64> {
                let x: f64 = v
                    .trim()
                    .parse()
                    .with_context(|| format!("--size: {v:?} is not a number"))?;
                if !(x > 0.0 && x.is_finite()) {
                    bail!("--size: {x} must be > 0");
                }
                Ok(x)
            };
            (parse(w)?, parse(d)?)
        }
    })
}

/// The marker as the plane model sees it, from a validated calibration.
fn marker_geometry(
    cal: &crate::solver::Calibration,
) -> Result<crate::solver::sheet::MarkerGeometry> {
    let ends = cal.marker().ends_px.context(
        "the check needs the marker's two clicked ends (marker.left_px, marker.right_px)",
    )?;
    Ok(crate::solver::sheet::MarkerGeometry {
        ends_px: ends,
        width_m: cal.marker_width_m(),
        forward_m: cal.marker_distance_m() - cal.camera_offset_m(),
        camera_height_m: cal.camera_height_m(),
    })
}

fn profile_check(path: &Path, fixed_roll: bool) -> Result<()> {
    use crate::solver::sheet::{estimate_tilt_roll, marker_residuals};
    let (_, cal) = session::load_profile(path)?;
    let k = *cal
        .intrinsics()
        .context("the check needs [camera] intrinsics (the plane model intersects pixel rays)")?;
    let m = marker_geometry(&cal)?;
    let (tilt, roll) = (cal.tilt_rad(), cal.roll_rad());
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{}: typed θ = {:.3}°, φ = {:.3}°",
        path.display(),
        tilt.to_degrees(),
        roll.to_degrees()
    );
    let now = marker_residuals(&k, &m, tilt, roll)
        .context("a marker end lies above the horizon at the typed θ, φ")?;
    let percent = 100.0 * now.distance_m.abs() / m.forward_m.abs();
    let _ = writeln!(
        out,
        "health: with the typed θ, φ the plane puts the marker at {:+.1} mm ({percent:.2} %) from L′ − X_camera, its width off by {:+.1} mm, skewed by {:+.1} mm",
        1e3 * now.distance_m,
        1e3 * now.width_m,
        1e3 * now.skew_m
    );
    match estimate_tilt_roll(&k, &m, tilt, fixed_roll.then_some(roll)) {
        Ok((t, r, res)) => {
            let _ = writeln!(
                out,
                "estimate: θ = {:.3}° ({:+.3}° from typed), φ = {:.3}° ({:+.3}°); residual width {:+.2} mm",
                t.to_degrees(),
                (t - tilt).to_degrees(),
                r.to_degrees(),
                (r - roll).to_degrees(),
                1e3 * res.width_m
            );
            // The implied distance change at the marker: the plane depth there, both ways.
            let _ = writeln!(
                out,
                "         using it would move distances at the marker by about {:+.2} %",
                -100.0 * now.distance_m / m.forward_m
            );
        }
        Err(e) => {
            let _ = writeln!(out, "estimate: {e}");
        }
    }
    if percent > HEALTH_WARN_PERCENT {
        let _ = writeln!(
            out,
            "WARNING: the marker and the typed tilt/roll disagree by {percent:.2} % (limit {HEALTH_WARN_PERCENT} %): re-measure θ or use the estimate"
        );
    }
    write_text(None, &out)
}

fn profile_sheet(
    path: &Path,
    corners: &[[f64; 2]],
    size: &str,
    click_px: Option<f64>,
    output: Option<&Path>,
) -> Result<()> {
    use crate::solver::DistanceModel;
    let (mut profile, cal) = session::load_profile(path)?;
    let k = *cal
        .intrinsics()
        .context("sheet calibration needs [camera] intrinsics")?;
    let corners: [[f64; 2]; 4] = corners
        .try_into()
        .map_err(|_| anyhow::anyhow!("--corners: give exactly four u,v pairs"))?;
    let (width, depth) = sheet_size(size)?;
    let plane = crate::solver::sheet::plane_from_sheet(&k, corners, width, depth)
        .context("sheet calibration")?;
    let click = click_px
        .or_else(|| profile.uncertainty.map(|u| u.click_px).filter(|v| *v > 0.0))
        .unwrap_or(0.5);
    let ws = profile
        .workspace
        .as_mut()
        .context("the profile needs [workspace] (W and L′ are kept for the health check)")?;
    ws.camera_height_m = plane.camera_height_m;
    ws.camera_tilt_deg = plane.tilt_rad.to_degrees();
    ws.camera_roll_deg = Some(plane.roll_rad.to_degrees());
    ws.model = Some(DistanceModel::Plane);
    let u = profile.uncertainty.get_or_insert_with(Default::default);
    u.camera_height_m = plane.sigma_per_px[0] * click;
    u.camera_tilt_deg = plane.sigma_per_px[1].to_degrees() * click;
    u.camera_roll_deg = plane.sigma_per_px[2].to_degrees() * click;
    u.click_px = click;
    // Refuse to write what would not load.
    crate::solver::Calibration::from_profile(&profile).context("the updated profile")?;
    let target = output.unwrap_or(path);
    session::save_profile(target, &profile)?;
    eprintln!(
        "sheet {width} × {depth} m: H = {:.4} ± {:.4} m, θ = {:.3} ± {:.3}°, φ = {:.3} ± {:.3}° (corner σ {click} px); reprojection RMS {:.3} px (DLT alone {:.3} px); wrote {}",
        plane.camera_height_m,
        plane.sigma_per_px[0] * click,
        plane.tilt_rad.to_degrees(),
        plane.sigma_per_px[1].to_degrees() * click,
        plane.roll_rad.to_degrees(),
        plane.sigma_per_px[2].to_degrees() * click,
        plane.rms_px,
        plane.dlt_rms_px,
        target.display()
    );
    Ok(())
}

fn profile(cmd: ProfileCommand) -> Result<()> {
    match cmd {
        ProfileCommand::Sheet {
            profile,
            corners,
            size,
            click_px,
            output,
        } => profile_sheet(&profile, &corners, &size, click_px, output.as_deref()),
        ProfileCommand::Check {
            profile,
            fixed_roll,
        } => profile_check(&profile, fixed_roll),
        ProfileCommand::Validate { profile } => {
            let (_, cal) = session::load_profile(&profile)?;
            let m = cal.marker();
            let mut out = String::new();
            let _ = writeln!(out, "{}: valid", profile.display());
            let _ = writeln!(out, "  L (Eq. 13)            {:.4} m", cal.l_m());
            let _ = writeln!(
                out,
                "  marker Δu_mark        {:.3} px (undistorted)",
                m.width_px
            );
            let _ = writeln!(
                out,
                "  marker v_mark         {:.3} px (undistorted)",
                m.bottom_v_px
            );
            let _ = writeln!(
                out,
                "  marker depth L·cos θ  {:.4} m",
                cal.l_m() * cal.tilt_rad().cos()
            );
            let _ = match cal.intrinsics() {
                Some(k) => writeln!(
                    out,
                    "  intrinsics            {}×{} px, fx {} fy {}, distortion {:?}",
                    k.width_px,
                    k.height_px,
                    k.fx_px,
                    k.fy_px,
                    k.distortion.to_array()
                ),
                None => writeln!(
                    out,
                    "  intrinsics            none (distances only, no 3D points)"
                ),
            };
            write_text(None, &out)
        }
        ProfileCommand::ImportIntrinsics {
            file,
            profile,
            output,
        } => {
            let mut p = session::read_profile(&profile)?;
            let text = fs::read_to_string(&file)
                .with_context(|| format!("reading intrinsics {}", file.display()))?;
            let fallback = p.camera.as_ref().map(|c| (c.width_px, c.height_px));
            let (camera, format) = intrinsics_io::import_intrinsics(&text, fallback)
                .with_context(|| format!("importing intrinsics from {}", file.display()))?;
            p.camera = Some(camera);
            // The profile must stay loadable with the new intrinsics (the marker is undistorted
            // with them).
            p.validate().with_context(|| {
                format!("{} with these intrinsics is refused", profile.display())
            })?;
            let target = output.as_deref().unwrap_or(&profile);
            session::save_profile(target, &p)?;
            eprintln!(
                "imported {format:?} intrinsics from {} into {}",
                file.display(),
                target.display()
            );
            Ok(())
        }
        ProfileCommand::Export {
            profile,
            format,
            output,
        } => {
            let p = session::read_profile(&profile)?;
            let text = intrinsics_io::export_profile(&p, format)
                .with_context(|| format!("exporting {}", profile.display()))?;
            write_text(output.as_deref(), &text)
        }
    }
}

fn synth_cmd(args: &SynthArgs) -> Result<()> {
    let scene = match &args.scene {
        Some(path) => Scene::from_toml_str(
            &fs::read_to_string(path)
                .with_context(|| format!("reading scene {}", path.display()))?,
        )
        .with_context(|| format!("scene {}", path.display()))?,
        None => Scene::demo()?,
    };
    for (name, v) in [
        ("--click-noise-px", args.click_noise_px),
        ("--box-noise-px", args.box_noise_px),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            bail!("{name} must be a finite number >= 0, got {v}");
        }
    }
    let noise = Noise {
        click_px: args.click_noise_px,
        box_px: args.box_noise_px,
        seed: args.seed,
    };
    let bar = progress_bar(scene.frame_count() as u64, "rendering");
    let out = synth::write_dir(
        &scene,
        &noise,
        args.hints,
        !args.no_images,
        &args.out,
        |done, _| {
            bar.set_position(done as u64);
        },
    )?;
    bar.finish_and_clear();
    eprintln!(
        "wrote {} frames, {} detections to {}",
        out.frames.len(),
        out.truth.len(),
        args.out.display()
    );
    Ok(())
}

/// The embedded demo: `assets/demo/{profile.toml, detections.jsonl, truth.jsonl}`.
pub const DEMO_PROFILE: &str = include_str!("../assets/demo/profile.toml");
/// The demo's detections.
pub const DEMO_DETECTIONS: &str = include_str!("../assets/demo/detections.jsonl");
/// The demo's ground truth.
pub const DEMO_TRUTH: &str = include_str!("../assets/demo/truth.jsonl");

fn demo() -> Result<()> {
    let (_, calibration) = Profile::load_str(DEMO_PROFILE).context("the embedded demo profile")?;
    let mut solver = Solver::new(calibration);
    let mut results = Vec::new();
    formats::solve_stream(
        &mut solver,
        DEMO_DETECTIONS.as_bytes(),
        &mut results,
        |_| {},
    )?;
    let truth: Vec<TruthRecord> = DEMO_TRUTH
        .lines()
        .map(serde_json::from_str)
        .collect::<Result<_, _>>()
        .context("the embedded demo truth")?;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "deskrange demo: the embedded synthetic workspace (assets/demo), solved from its"
    );
    let _ = writeln!(
        out,
        "profile and detections alone, against the scene's ground truth."
    );
    let _ = writeln!(
        out,
        "(`deskrange` alone opens the same workspace in the desktop app.)\n"
    );
    let _ = writeln!(
        out,
        "{:>5} {:>5} {:<7} {:<5} {:>9} {:>8} {:>9} {:>10}  point_in_world_m",
        "frame", "track", "label", "where", "depth_m", "±σ_mm", "truth_m", "error_mm"
    );
    for (line, t) in results
        .split(|b| *b == b'\n')
        .filter(|l| !l.is_empty())
        .zip(&truth)
    {
        let r: ResultRecord = serde_json::from_slice(line)?;
        if r.status == Status::Error {
            let _ = writeln!(
                out,
                "{:>5} {:>5?} error: {}",
                r.frame,
                r.track_id,
                r.error.unwrap_or_default()
            );
            continue;
        }
        let depth = r.depth_m.unwrap_or(f64::NAN);
        let support = r.support.map_or("?", |s| {
            if s == formats::SupportRecord::Desk {
                "desk"
            } else {
                "air"
            }
        });
        let p = r.point_in_world_m.unwrap_or_default();
        let _ = writeln!(
            out,
            "{:>5} {:>5} {:<7} {:<5} {:>9.4} {:>8.1} {:>9.4} {:>10.6}  [{:.3}, {:.3}, {:.3}]",
            r.frame,
            r.track_id.unwrap_or_default(),
            r.label.as_deref().unwrap_or(""),
            support,
            depth,
            1000.0 * r.sigma_depth_m.unwrap_or_default(),
            t.depth_m,
            1000.0 * (depth - t.depth_m),
            p[0],
            p[1],
            p[2]
        );
    }
    let _ = writeln!(
        out,
        "\nNext: `deskrange solve --profile assets/demo/profile.toml --detections assets/demo/detections.jsonl`"
    );
    write_text(None, &out)
}
