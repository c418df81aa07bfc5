//! Live sources in the app (MJPEG, V4L2 cameras and FFmpeg streams, replays) with the detector
//! on the newest frame, and the Rerun log of what the app shows.
//!
//! A live source runs on its own thread (`crate::live`); a second thread takes its newest frame,
//! runs the detector when one is switched on, and leaves the result in a newest-only slot the UI
//! takes each frame: nothing queues, and every replaced frame is counted as a drop.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use egui::Ui;

use super::locked;
use super::{App, Level};
use crate::detect::{DetectSettings, Pipeline, PixelsRef};
use crate::error_chain::ErrorChain;
use crate::formats::{FrameOutcomes, FrameRecord};
use crate::live::{Live, LiveFrame, LiveInput, LiveStatus};
use crate::rerun_log::{FrameLog, ImageMode, RerunLogger, RerunTarget, Scene};
use crate::solver::{Profile, Solver};

/// A frame from the live worker: the pixels and, with a detector, its boxes.
#[derive(Debug, Clone)]
pub struct LiveResult {
    /// The frame.
    pub frame: LiveFrame,
    /// Its detections (none without a detector).
    pub record: FrameRecord,
}

#[derive(Default)]
struct Shared {
    newest: Mutex<Option<LiveResult>>,
    dropped: AtomicU64,
    detect_ms_x1000: AtomicU64,
    detected: AtomicU64,
    error: Mutex<Option<String>>,
}

/// The last latencies, for the mean and the 95th percentile.
#[derive(Debug, Default, Clone)]
pub struct LatencyMeter {
    samples_ms: VecDeque<f64>,
    /// All samples ever taken.
    pub count: u64,
}

impl LatencyMeter {
    const KEEP: usize = 600;

    /// Add one latency.
    pub fn push(&mut self, ms: f64) {
        if ms.is_finite() {
            self.samples_ms.push_back(ms);
            self.count += 1;
            if self.samples_ms.len() > Self::KEEP {
                self.samples_ms.pop_front();
            }
        }
    }

    /// Mean and 95th percentile of the kept samples, ms.
    pub fn mean_p95_ms(&self) -> Option<(f64, f64)> {
        if self.samples_ms.is_empty() {
            return None;
        }
        let mut v: Vec<f64> = self.samples_ms.iter().copied().collect();
        v.sort_by(f64::total_cmp);
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        Some((mean, crate::eval::percentile(&v, 0.95)))
    }
}

/// A running live source in the app.
pub struct LiveRun {
    /// What it reads.
    pub input: LiveInput,
    /// The source.
    pub live: Live,
    shared: Arc<Shared>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    /// Whether the detector runs on each newest frame.
    pub detecting: bool,
    /// Frame → overlay latency (decode done → the overlay of that frame built), which includes
    /// the wait for the UI's next frame.
    pub latency: LatencyMeter,
    /// The app's own part of it: the UI took the frame → its overlay built (solving, texture
    /// upload, drawing the boxes and labels).
    pub overlay: LatencyMeter,
    picked_at: Option<Instant>,
    /// The frame on screen, its detections and their results.
    pub current: Option<(LiveResult, FrameOutcomes)>,
    /// The result rows of the frame on screen (hands' hold and handover state included).
    pub rows: Vec<crate::formats::ResultRecord>,
    /// Whether the frame on screen still needs its latency taken.
    pub latency_pending: bool,
    solver: Option<(Profile, Solver)>,
    /// Frames the UI showed.
    pub shown: u64,
    /// Frames shown per second.
    pub fps: super::FpsMeter,
}

impl std::fmt::Debug for LiveRun {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveRun")
            .field("input", &self.input)
            .field("shown", &self.shown)
            .finish_non_exhaustive()
    }
}

impl LiveRun {
    /// Start the source and its worker; `detector` runs on each newest frame when given.
    ///
    /// # Errors
    /// The source cannot start (a malformed URL, an unreadable replay input).
    pub fn start(
        input: LiveInput,
        detector: Option<(DetectSettings, Option<Arc<crate::source::Frame>>)>,
        repaint: impl Fn() + Send + 'static,
    ) -> anyhow::Result<Self> {
        let live = input.open()?;
        let shared = Arc::new(Shared::default());
        let stop = Arc::new(AtomicBool::new(false));
        let detecting = detector.is_some();
        let thread = {
            let (live, shared, stop) = (live.clone(), Arc::clone(&shared), Arc::clone(&stop));
            std::thread::Builder::new()
                .name("deskrange-live-detect".to_owned())
                .spawn(move || worker(&live, &shared, &stop, detector, &repaint))?
        };
        Ok(Self {
            input,
            live,
            shared,
            stop,
            thread: Some(thread),
            detecting,
            latency: LatencyMeter::default(),
            overlay: LatencyMeter::default(),
            picked_at: None,
            current: None,
            rows: Vec::new(),
            latency_pending: false,
            solver: None,
            shown: 0,
            fps: super::FpsMeter::default(),
        })
    }

    /// Frames the worker replaced before the UI took them.
    pub fn ui_dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }

    /// Mean detector time per frame, ms.
    pub fn detect_ms(&self) -> Option<f64> {
        let n = self.shared.detected.load(Ordering::Relaxed);
        (n > 0).then(|| self.shared.detect_ms_x1000.load(Ordering::Relaxed) as f64 / 1e3 / n as f64)
    }

    /// Take the newest result, solving its boxes with `calibration` (the solver keeps the tracks'
    /// desk references between frames; a changed profile starts a fresh one). `true` when a new
    /// frame arrived.
    pub fn poll(
        &mut self,
        profile: &Profile,
        calibration: Option<&crate::solver::Calibration>,
    ) -> bool {
        let newest = locked(&self.shared.newest).take();
        let Some(result) = newest else {
            return false;
        };
        self.picked_at = Some(Instant::now());
        let (rows, outcomes) = match calibration {
            Some(cal) => {
                if self.solver.as_ref().is_none_or(|(p, _)| p != profile) {
                    self.solver = Some((profile.clone(), Solver::new(cal.clone())));
                }
                match self.solver.as_mut() {
                    Some((_, solver)) => {
                        crate::formats::solve_record_with_outcomes(solver, &result.record)
                    }
                    None => (Vec::new(), Vec::new()),
                }
            }
            None => (Vec::new(), Vec::new()),
        };
        self.rows = rows;
        self.current = Some((result, outcomes));
        self.latency_pending = true;
        self.shown += 1;
        self.fps.tick(Instant::now());
        true
    }

    /// The worker's last error (a detector that failed), if any.
    pub fn error(&self) -> Option<String> {
        locked(&self.shared.error).clone()
    }

    /// Stop the source and the worker.
    pub fn stop(&mut self) {
        self.live.stop();
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for LiveRun {
    fn drop(&mut self) {
        self.stop();
    }
}

fn worker(
    live: &Live,
    shared: &Shared,
    stop: &AtomicBool,
    detector: Option<(DetectSettings, Option<Arc<crate::source::Frame>>)>,
    repaint: &dyn Fn(),
) {
    let mut pipeline: Option<Pipeline> = None;
    let mut settings = detector;
    while !stop.load(Ordering::Relaxed) {
        let Some(frame) = live.wait(Duration::from_millis(100)) else {
            if matches!(live.status(), LiveStatus::Stopped) {
                break;
            }
            continue;
        };
        // Built on the first frame: the workspace detector needs the image size.
        if let Some((s, background)) = settings.take() {
            let wh = [frame.frame.width_px, frame.frame.height_px];
            let bg = background
                .as_deref()
                .map(|b| PixelsRef::rgba(b.width_px, b.height_px, &b.rgba));
            match s.build_live_pipeline(Some(wh), bg.as_ref()) {
                Ok(p) => pipeline = Some(p),
                Err(e) => {
                    *locked(&shared.error) = Some(format!("the detector: {}", ErrorChain(&e)));
                }
            }
        }
        let record = match pipeline.as_mut() {
            Some(p) => {
                let f = &frame.frame;
                match p.process(
                    frame.seq,
                    &PixelsRef::rgba(f.width_px, f.height_px, &f.rgba),
                ) {
                    Ok(out) => {
                        shared.detected.fetch_add(1, Ordering::Relaxed);
                        shared.detect_ms_x1000.fetch_add(
                            (out.detect_time.as_secs_f64() * 1e6) as u64,
                            Ordering::Relaxed,
                        );
                        let mut record = out.record(Some(frame.time_s));
                        record.capture_time_unix_s = crate::pipeline::unix_s_of(frame.decoded_at);
                        record
                    }
                    Err(e) => {
                        *locked(&shared.error) =
                            Some(format!("frame {}: {}", frame.seq, ErrorChain(&e)));
                        empty_record(&frame)
                    }
                }
            }
            None => empty_record(&frame),
        };
        let replaced = locked(&shared.newest).replace(LiveResult { frame, record });
        if replaced.is_some() {
            shared.dropped.fetch_add(1, Ordering::Relaxed);
        }
        repaint();
    }
}

fn empty_record(frame: &LiveFrame) -> FrameRecord {
    FrameRecord {
        frame: frame.seq,
        time_s: Some(frame.time_s),
        capture_time_unix_s: crate::pipeline::unix_s_of(frame.decoded_at),
        detections: Vec::new(),
    }
}

/// The live input the form describes.
fn form_input(state: &super::State) -> Result<LiveInput, String> {
    let text = state.live_input.trim();
    if text.is_empty() {
        return Err("give a URL, a device or a path".to_owned());
    }
    Ok(match state.live_kind {
        LiveKind::Mjpeg => LiveInput::Mjpeg(text.to_owned()),
        LiveKind::Stream => {
            let size = match state.camera_size.trim() {
                "" => None,
                s => Some(crate::live::ffmpeg::parse_camera_size(s).map_err(|e| e.to_string())?),
            };
            let mode = crate::live::ffmpeg::CameraMode::new(size, Some(&state.camera_format))
                .map_err(|e| e.to_string())?;
            LiveInput::Stream(text.to_owned(), mode)
        }
        LiveKind::Replay => LiveInput::Replay(
            text.to_owned(),
            state.replay_fps,
            crate::live::Pacing::Clock,
        ),
    })
}

/// Which kind of live source the form opens.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum LiveKind {
    /// MJPEG over HTTP.
    #[default]
    Mjpeg,
    /// A V4L2 camera or an FFmpeg stream.
    Stream,
    /// A replay of files.
    Replay,
}

impl App {
    /// Open a live source (replacing the file source on screen).
    pub fn start_live(&mut self, input: &LiveInput, with_detector: bool) {
        self.stop_live();
        let detector = with_detector.then(|| {
            (
                self.state.detect.clone(),
                self.work.detector.background.clone(),
            )
        });
        let ctx = self.ctx.clone();
        match LiveRun::start(input.clone(), detector, move || ctx.request_repaint()) {
            Ok(run) => {
                self.work.playback.playing = false;
                self.work.playback.source = None;
                self.work.playback.frame_count = 0;
                self.work.playback.shown = None;
                self.work.playback.source_label = format!("live: {input}");
                self.work.view.fit_pending = true;
                self.work.live = Some(run);
                self.message(Level::Info, format!("live: reading {input}"));
            }
            Err(e) => self.message(Level::Error, format!("live {input}: {e:#}")),
        }
    }

    /// Close the live source.
    pub fn stop_live(&mut self) {
        if let Some(mut run) = self.work.live.take() {
            run.stop();
            self.work.playback.shown = None;
            self.work.playback.texture_key = None;
            self.message(Level::Info, format!("live: {} closed", run.input));
        }
    }

    /// Take the live worker's newest frame onto the screen.
    pub(super) fn poll_live(&mut self) {
        let profile = self.work.eval.profile.clone();
        let cal = self.work.eval.calibration.as_ref().ok().cloned();
        let Some(run) = self.work.live.as_mut() else {
            return;
        };
        if run.poll(&profile, cal.as_ref())
            && let Some((r, _)) = &run.current
        {
            self.work.playback.shown = Some(Arc::clone(&r.frame.frame));
            self.work.playback.shown_seq = Some(r.frame.seq);
        }
        // Keep polling while the source runs (the worker also asks for a repaint per frame).
        self.ctx.request_repaint_after(Duration::from_millis(50));
    }

    /// After the frame's overlay is built: take its latency once.
    pub(super) fn finish_live_frame(&mut self) {
        if let Some(run) = self.work.live.as_mut()
            && run.latency_pending
            && let Some((r, _)) = &run.current
        {
            let ms = r.frame.decoded_at.elapsed().as_secs_f64() * 1e3;
            run.latency.push(ms);
            if let Some(t) = run.picked_at {
                run.overlay.push(t.elapsed().as_secs_f64() * 1e3);
            }
            run.latency_pending = false;
        }
    }

    /// Start logging to Rerun.
    pub fn start_rerun(&mut self, target: &RerunTarget, images: ImageMode) {
        self.work.rerun = None;
        match RerunLogger::start_live(target, images) {
            Ok(l) => {
                self.work.rerun = Some(l);
                self.work.rerun_scene_for = None;
                self.work.rerun_logged = None;
                self.message(Level::Info, format!("Rerun: logging to {target}"));
            }
            Err(e) => self.message(Level::Error, format!("Rerun: {}", ErrorChain(&e))),
        }
    }

    /// Stop logging to Rerun (what is queued is written first).
    pub fn stop_rerun(&mut self) {
        if let Some(l) = self.work.rerun.take() {
            let target = l.target().clone();
            match l.finish() {
                Ok(c) => self.message(
                    Level::Info,
                    format!(
                        "Rerun ({target}): {} frames logged, {} dropped",
                        c.logged, c.dropped
                    ),
                ),
                Err(e) => {
                    self.message(
                        Level::Error,
                        format!("Rerun ({target}): {}", ErrorChain(&e)),
                    );
                }
            }
        }
    }

    /// The frame on screen: its index and live sequence number (`None`: no frame).
    pub(super) fn shown_key(&self) -> Option<(usize, Option<u64>)> {
        let frame = self.work.playback.shown.as_ref()?;
        Some((frame.index, self.work.playback.shown_seq))
    }

    /// The frame on screen as the outputs take it: its boxes, their solved results (when the
    /// profile calibrates), its times, and its pixels.
    pub(super) fn shown_frame_out(
        &self,
    ) -> Option<(crate::pipeline::FrameOut, Option<Arc<crate::source::Frame>>)> {
        let frame = self.work.playback.shown.clone()?;
        let live_rows = self
            .work
            .live
            .as_ref()
            .filter(|run| !run.rows.is_empty())
            .map(|run| run.rows.clone());
        let (mut record, results) = match (self.current_detections(), live_rows) {
            (Some((record, _)), Some(rows)) => (record.clone(), rows),
            (Some((record, outcomes)), None) => {
                let mut results = match outcomes {
                    Some(o) if o.len() == record.detections.len() => {
                        crate::formats::result_records(
                            std::slice::from_ref(record),
                            std::slice::from_ref(o),
                        )
                    }
                    _ => Vec::new(),
                };
                if let Some(states) = self
                    .current_record_index()
                    .and_then(|i| self.work.hand_states.get(i))
                {
                    crate::ui::hands::merge_hand_states(&mut results, states);
                }
                (record.clone(), results)
            }
            (None, _) => (
                FrameRecord {
                    frame: self.work.playback.shown_seq.unwrap_or(frame.index as u64),
                    time_s: None,
                    capture_time_unix_s: None,
                    detections: Vec::new(),
                },
                Vec::new(),
            ),
        };
        record.time_s = record.time_s.or_else(|| {
            (self.work.live.is_none() && self.state.playback_fps > 0.0)
                .then(|| record.frame as f64 / self.state.playback_fps)
        });
        let capture_time_unix_s = record.capture_time_unix_s;
        Some((
            crate::pipeline::FrameOut {
                record,
                results,
                detect_time: Duration::ZERO,
                latency: None,
                capture_time_unix_s,
            },
            Some(frame),
        ))
    }

    /// Log the frame on screen once (and the scene when the profile changed); never waits.
    pub(super) fn log_to_rerun(&mut self) {
        if self.work.rerun.is_none() {
            return;
        }
        if let Ok(cal) = &self.work.eval.calibration
            && self.work.rerun_scene_for.as_ref() != Some(&self.work.eval.profile)
        {
            if let Some(l) = &self.work.rerun {
                l.set_scene(Scene::from_calibration(cal));
            }
            self.work.rerun_scene_for = Some(self.work.eval.profile.clone());
            self.work.rerun_logged = None;
        }
        let Some((index, seq)) = self.shown_key() else {
            return;
        };
        let key = (index, seq, self.work.rerun_scene_for.is_some());
        if self.work.rerun_logged == Some(key) {
            return;
        }
        let Some((out, image)) = self.shown_frame_out() else {
            return;
        };
        if let Some(l) = &self.work.rerun {
            l.try_log(FrameLog {
                frame: out.record.frame,
                time_s: out.record.time_s,
                capture_time_unix_s: out.capture_time_unix_s,
                image,
                detections: out.record.detections,
                results: out.results,
            });
        }
        self.work.rerun_logged = Some(key);
    }
}

/// The Live and Rerun sections of the side panel.
pub fn live_section_ui(ui: &mut Ui, app: &mut App) {
    egui::CollapsingHeader::new("Live source").show(ui, |ui| {
        let running = app.work.live.is_some();
        ui.add_enabled_ui(!running, |ui| {
            ui.horizontal(|ui| {
                ui.selectable_value(&mut app.state.live_kind, LiveKind::Mjpeg, "MJPEG");
                ui.selectable_value(
                    &mut app.state.live_kind,
                    LiveKind::Stream,
                    "Camera / stream",
                );
                ui.selectable_value(&mut app.state.live_kind, LiveKind::Replay, "Replay");
            });
            let hint = match app.state.live_kind {
                LiveKind::Mjpeg => "http://127.0.0.1:8080/stream",
                LiveKind::Stream => "/dev/video0 or rtsp://…",
                LiveKind::Replay => "frames/ or clip.mp4",
            };
            ui.add(
                egui::TextEdit::singleline(&mut app.state.live_input)
                    .hint_text(hint)
                    .desired_width(250.0),
            );
            if app.state.live_kind == LiveKind::Stream {
                ui.horizontal_wrapped(|ui| {
                    if ui.small_button("Find cameras").clicked() {
                        app.work.cameras = Some(crate::live::ffmpeg::list_cameras());
                    }
                    match &app.work.cameras {
                        Some(c) if c.is_empty() => {
                            ui.weak("no V4L2 cameras (/dev/video*)");
                        }
                        Some(c) => {
                            for cam in c.clone() {
                                let dev =
                                    cam.split_whitespace().next().unwrap_or_default().to_owned();
                                if ui.small_button(&cam).clicked() {
                                    app.state.live_input = dev;
                                }
                            }
                        }
                        None => {}
                    }
                });
            }
            if app.state.live_kind == LiveKind::Stream {
                ui.horizontal(|ui| {
                    ui.label("Size");
                    ui.add(
                        egui::TextEdit::singleline(&mut app.state.camera_size)
                            .hint_text("camera's")
                            .desired_width(80.0),
                    );
                    egui::ComboBox::from_id_salt("camera_format")
                        .selected_text(if app.state.camera_format.is_empty() {
                            "camera's format"
                        } else {
                            app.state.camera_format.as_str()
                        })
                        .show_ui(ui, |ui| {
                            ui.selectable_value(
                                &mut app.state.camera_format,
                                String::new(),
                                "camera's format",
                            );
                            for f in crate::live::ffmpeg::CAMERA_FORMATS {
                                ui.selectable_value(
                                    &mut app.state.camera_format,
                                    (*f).to_owned(),
                                    *f,
                                );
                            }
                        });
                });
            }
            if app.state.live_kind == LiveKind::Replay {
                ui.add(
                    egui::DragValue::new(&mut app.state.replay_fps)
                        .range(1.0..=240.0)
                        .suffix(" fps"),
                );
            }
            ui.checkbox(
                &mut app.state.live_detect,
                "Run the detector on each newest frame",
            );
        });
        ui.horizontal(|ui| {
            if running {
                if ui.button("Disconnect").clicked() {
                    app.stop_live();
                }
            } else if ui.button("Connect").clicked() {
                match form_input(&app.state) {
                    Ok(input) => app.start_live(&input, app.state.live_detect),
                    Err(e) => app.message(Level::Error, format!("live: {e}")),
                }
            }
        });
        if let Some(run) = &app.work.live {
            live_stats_ui(ui, run);
        }
    });
    egui::CollapsingHeader::new("Rerun").show(ui, |ui| {
        let running = app.work.rerun.is_some();
        ui.add_enabled_ui(!running, |ui| {
            ui.horizontal(|ui| {
                ui.label("Destination");
                ui.add(
                    egui::TextEdit::singleline(&mut app.state.rerun_target)
                        .hint_text("spawn | connect=URL | save=PATH.rrd")
                        .desired_width(180.0),
                );
            });
            ui.horizontal(|ui| {
                ui.label("Images");
                ui.selectable_value(&mut app.state.rerun_images, ImageMode::Auto, "auto")
                    .on_hover_text("H.264 when FFmpeg is on PATH, else JPEG");
                ui.selectable_value(&mut app.state.rerun_images, ImageMode::H264, "H.264");
                ui.selectable_value(&mut app.state.rerun_images, ImageMode::Jpeg, "JPEG");
                ui.selectable_value(&mut app.state.rerun_images, ImageMode::Raw, "raw");
                ui.selectable_value(&mut app.state.rerun_images, ImageMode::Off, "off");
            });
        });
        ui.horizontal(|ui| {
            if running {
                if ui.button("Stop logging").clicked() {
                    app.stop_rerun();
                }
            } else if ui.button("Start logging").clicked() {
                match app.state.rerun_target.parse::<RerunTarget>() {
                    Ok(t) => {
                        let images = app.state.rerun_images;
                        app.start_rerun(&t, images);
                    }
                    Err(e) => app.message(Level::Error, format!("Rerun: {e}")),
                }
            }
        });
        if let Some(l) = &app.work.rerun {
            let c = l.counts();
            ui.monospace(format!(
                "{}: {} frames logged, {} dropped (queue full)",
                l.target(),
                c.logged,
                c.dropped
            ));
        }
        ui.weak("The viewer: `pip install rerun-sdk==0.36.3` puts `rerun` on PATH.");
    });
}

fn live_stats_ui(ui: &mut Ui, run: &LiveRun) {
    match run.live.status() {
        LiveStatus::Connecting => {
            ui.label("connecting…");
        }
        LiveStatus::Streaming => {
            ui.colored_label(super::theme::DESK, "streaming");
        }
        LiveStatus::Retrying {
            error,
            attempt,
            wait,
        } => {
            ui.colored_label(
                super::theme::AIR,
                format!(
                    "lost: {error}; retry {attempt} in {:.1} s",
                    wait.as_secs_f64()
                ),
            );
        }
        LiveStatus::Stopped => {
            ui.label("stopped");
        }
    }
    let s = &run.live.stats;
    ui.monospace(format!(
        "{:.1} fps shown, {} decoded\ndropped: {} at the source, {} before the UI\n{} corrupt, {} reconnects",
        run.fps.fps(),
        s.frames.load(Ordering::Relaxed),
        s.dropped.load(Ordering::Relaxed),
        run.ui_dropped(),
        s.corrupt.load(Ordering::Relaxed),
        s.reconnects.load(Ordering::Relaxed),
    ));
    if let Some((mean, p95)) = run.latency.mean_p95_ms() {
        ui.monospace(format!("decode to overlay {mean:.2} ms (p95 {p95:.2} ms)"));
    }
    if let Some((mean, p95)) = run.overlay.mean_p95_ms() {
        ui.monospace(format!("  of which the app {mean:.2} ms (p95 {p95:.2} ms)"));
    }
    if let Some(ms) = run.detect_ms() {
        ui.monospace(format!("detector {ms:.1} ms per frame"));
    }
    if let Some(e) = run.error() {
        ui.colored_label(super::theme::RED, e);
    }
}
