//! `deskrange live`: detect and solve a live stream, newest frame first, and send the results to
//! robots and/or a file.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result};
use clap::Args;

use super::args::{parse_camera_format, parse_camera_size};
use super::rerun_args::{RerunArgs, finish_rerun};
use super::{open_output, resident_mib};
use crate::formats;
use crate::session;
use crate::solver::Solver;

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

/// `deskrange live`.
pub(super) fn run(args: &LiveArgs) -> Result<()> {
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
                eprintln!("frame {}: {e:#}", f.seq);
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

/// The live input named by `--mjpeg`, `--stream` (with `--camera-size`) or `--replay` (with
/// `--replay-fps`).
pub(super) fn live_input(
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
