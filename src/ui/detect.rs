//! Running a detector over the frames off the UI thread, and its section of the side panel.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver};
use std::thread;
use std::time::{Duration, Instant};

use egui::Ui;

use crate::detect::{BackendKind, DetectSettings, EngineChoice, Pipeline, PixelsRef, Zone};
use crate::error_chain::ErrorChain;
use crate::formats::FrameRecord;
use crate::source::{Frame, FrameSource};

/// What the detector thread reports.
#[derive(Debug)]
pub enum JobEvent {
    /// The detector was built.
    Started(String),
    /// One frame done.
    Frame {
        /// Its detections (track ids from the tracker).
        record: FrameRecord,
        /// Time in the detector.
        detect_time: Duration,
        /// Boxes the filter dropped.
        dropped: usize,
    },
    /// A frame that could not be decoded (skipped and counted).
    Skipped(usize, String),
    /// The detector failed to build or run.
    Failed(String),
    /// All frames done (or cancelled).
    Finished,
}

/// A running detection job.
pub struct DetectJob {
    events: Receiver<JobEvent>,
    cancel: Arc<AtomicBool>,
    /// Frames in the source.
    pub total: usize,
    /// Frames done.
    pub done: usize,
    /// Frames skipped.
    pub skipped: usize,
    /// Boxes dropped by the filter.
    pub dropped: usize,
    /// Sum of detector time, for the mean latency.
    pub detect_time: Duration,
    /// When it started (for the frame rate).
    pub started: Instant,
    /// The detector's description once built.
    pub description: Option<String>,
    /// Whether the thread finished.
    pub finished: bool,
    /// Frames received and not yet merged into the app's detections.
    pub pending: Vec<FrameRecord>,
}

impl std::fmt::Debug for DetectJob {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DetectJob")
            .field("total", &self.total)
            .field("done", &self.done)
            .finish_non_exhaustive()
    }
}

impl DetectJob {
    /// Start detecting every frame of `source` with `settings`; `background` is the captured
    /// empty workspace for the workspace backend when no file is set.
    pub fn spawn(
        mut source: Box<dyn FrameSource>,
        settings: DetectSettings,
        background: Option<Arc<Frame>>,
        repaint: impl Fn() + Send + 'static,
    ) -> Self {
        let (tx, rx) = mpsc::channel();
        let cancel = Arc::new(AtomicBool::new(false));
        let stop = cancel.clone();
        let total = source.frame_count().unwrap_or(0);
        let spawned = thread::Builder::new()
            .name("deskrange-detect".to_owned())
            .spawn(move || {
                let send = |e: JobEvent| {
                    let _ = tx.send(e);
                    repaint();
                };
                let bg = background
                    .as_deref()
                    .map(|f| PixelsRef::rgba(f.width_px, f.height_px, &f.rgba));
                let detector = match settings.build_with_background(None, bg.as_ref()) {
                    Ok(d) => d,
                    Err(e) => {
                        send(JobEvent::Failed(ErrorChain(&e).to_string()));
                        send(JobEvent::Finished);
                        return;
                    }
                };
                send(JobEvent::Started(detector.describe()));
                let mut pipeline =
                    Pipeline::new(detector, settings.filter.clone(), settings.tracker);
                for index in 0..total {
                    if stop.load(Ordering::Relaxed) {
                        break;
                    }
                    let frame = match source.read(index) {
                        Ok(f) => f,
                        Err(e) => {
                            send(JobEvent::Skipped(index, ErrorChain(&e).to_string()));
                            continue;
                        }
                    };
                    let pixels = PixelsRef::rgba(frame.width_px, frame.height_px, &frame.rgba);
                    match pipeline.process(index as u64, &pixels) {
                        Ok(out) => send(JobEvent::Frame {
                            record: out.record(None),
                            detect_time: out.detect_time,
                            dropped: out.dropped.len(),
                        }),
                        Err(e) => {
                            send(JobEvent::Failed(format!(
                                "frame {index}: {}",
                                ErrorChain(&e)
                            )));
                            break;
                        }
                    }
                }
                send(JobEvent::Finished);
            });
        let mut job = Self {
            events: rx,
            cancel,
            total,
            done: 0,
            skipped: 0,
            dropped: 0,
            detect_time: Duration::ZERO,
            started: Instant::now(),
            description: None,
            finished: false,
            pending: Vec::new(),
        };
        if let Err(e) = spawned {
            job.finished = true;
            job.description = Some(format!("could not start the detector thread: {e}"));
        }
        job
    }

    /// Ask the thread to stop after the current frame.
    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }

    /// Drain the thread's events; returns failures and skips as messages.
    pub fn poll(&mut self) -> Vec<(bool, String)> {
        let mut messages = Vec::new();
        for e in self.events.try_iter() {
            match e {
                JobEvent::Started(d) => self.description = Some(d),
                JobEvent::Frame {
                    record,
                    detect_time,
                    dropped,
                } => {
                    self.done += 1;
                    self.dropped += dropped;
                    self.detect_time += detect_time;
                    self.pending.push(record);
                }
                JobEvent::Skipped(i, why) => {
                    self.skipped += 1;
                    messages.push((false, format!("detector: frame {i} skipped: {why}")));
                }
                JobEvent::Failed(why) => messages.push((true, format!("detector: {why}"))),
                JobEvent::Finished => self.finished = true,
            }
        }
        messages
    }

    /// Mean time in the detector per frame.
    pub fn latency_ms(&self) -> Option<f64> {
        (self.done > 0).then(|| 1e3 * self.detect_time.as_secs_f64() / self.done as f64)
    }

    /// Frames per second over the job so far.
    pub fn fps(&self) -> Option<f64> {
        let s = self.started.elapsed().as_secs_f64();
        (self.done > 0 && s > 0.0).then(|| self.done as f64 / s)
    }
}

fn path_field(ui: &mut Ui, label: &str, value: &mut Option<std::path::PathBuf>, hint: &str) {
    let mut text = value
        .as_ref()
        .map(|p| p.display().to_string())
        .unwrap_or_default();
    ui.horizontal(|ui| {
        ui.label(label);
        if ui
            .add(egui::TextEdit::singleline(&mut text).hint_text(hint))
            .changed()
        {
            *value = (!text.trim().is_empty()).then(|| std::path::PathBuf::from(text.trim()));
        }
    });
}

/// The detector section of the side panel.
pub fn detector_section_ui(ui: &mut Ui, app: &mut super::App) {
    ui.separator();
    ui.heading("Detector");
    let s = &mut app.state.detect;
    egui::ComboBox::from_label("backend")
        .selected_text(match s.backend {
            BackendKind::Yolo => "YOLO ONNX model",
            BackendKind::Palm => "hands (palm detector)",
            BackendKind::Workspace => "workspace (no weights)",
            BackendKind::External => "external boxes",
        })
        .show_ui(ui, |ui| {
            ui.selectable_value(
                &mut s.backend,
                BackendKind::Workspace,
                "workspace (no weights)",
            );
            ui.selectable_value(&mut s.backend, BackendKind::Palm, "hands (palm detector)");
            ui.selectable_value(&mut s.backend, BackendKind::Yolo, "YOLO ONNX model");
            ui.selectable_value(&mut s.backend, BackendKind::External, "external boxes");
        });
    match s.backend {
        BackendKind::Yolo => {
            path_field(ui, "model", &mut s.yolo.model, "yolov8n.onnx");
            path_field(ui, "names", &mut s.yolo.names, "from the model's metadata");
            let mut score = s.yolo.score_min.unwrap_or(0.25);
            if ui
                .add(egui::Slider::new(&mut score, 0.05..=0.95).text("min score"))
                .changed()
            {
                s.yolo.score_min = Some(score);
            }
        }
        BackendKind::Palm => {
            path_field(
                ui,
                "model",
                &mut s.palm.model,
                "shipped palm_detection_full.onnx",
            );
        }
        BackendKind::Workspace => {
            path_field(
                ui,
                "background",
                &mut s.workspace.background,
                "or capture below",
            );
            ui.horizontal(|ui| {
                let can = app.work.shown.is_some();
                if ui
                    .add_enabled(
                        can,
                        egui::Button::new("Use this frame as the empty workspace"),
                    )
                    .clicked()
                {
                    app.work.background = app.work.shown.clone();
                    app.state.detect.workspace.background = None;
                }
            });
            let s = &mut app.state.detect;
            if let Some(bg) = &app.work.background
                && s.workspace.background.is_none()
            {
                let from = if bg.index == usize::MAX {
                    "the demo's empty table".to_owned()
                } else {
                    format!("frame {}", bg.index)
                };
                ui.label(format!(
                    "empty workspace: {from} ({} × {})",
                    bg.width_px, bg.height_px
                ));
            }
            ui.checkbox(&mut s.workspace.hands, "cut out hands (palm detector)");
            let mut diff = s.workspace.options.diff_min;
            if ui
                .add(egui::Slider::new(&mut diff, 5..=120).text("difference threshold"))
                .changed()
            {
                s.workspace.options.diff_min = diff;
            }
        }
        BackendKind::External => {
            path_field(
                ui,
                "boxes",
                &mut s.external.path,
                "dets.jsonl, det.txt, yolo labels/",
            );
            let mut listen = s.external.listen.clone().unwrap_or_default();
            ui.horizontal(|ui| {
                ui.label("or listen on");
                if ui
                    .add(egui::TextEdit::singleline(&mut listen).hint_text("127.0.0.1:7878"))
                    .changed()
                {
                    s.external.listen =
                        (!listen.trim().is_empty()).then(|| listen.trim().to_owned());
                }
            });
        }
    }
    let s = &mut app.state.detect;
    if s.backend != BackendKind::External && s.backend != BackendKind::Workspace
        || (s.backend == BackendKind::Workspace && s.workspace.hands)
    {
        egui::ComboBox::from_label("engine")
            .selected_text(format!("{:?}", s.engine))
            .show_ui(ui, |ui| {
                ui.selectable_value(&mut s.engine, EngineChoice::Auto, "Auto");
                ui.selectable_value(&mut s.engine, EngineChoice::Ort, "Ort");
                ui.selectable_value(&mut s.engine, EngineChoice::Tract, "Tract");
            });
    }
    egui::CollapsingHeader::new("False-hit filter").show(ui, |ui| {
        let s = &mut app.state.detect;
        ui.add(
            egui::DragValue::new(&mut s.filter.min_area_px)
                .prefix("min area px² ")
                .range(0.0..=1e7),
        );
        ui.add(
            egui::DragValue::new(&mut s.filter.max_area_px)
                .prefix("max area px² (0: none) ")
                .range(0.0..=1e8),
        );
        let mut edge = s.filter.table_edge_rows_px.is_some();
        if ui
            .checkbox(
                &mut edge,
                "hands resting on the table edge are not handovers",
            )
            .changed()
        {
            s.filter.table_edge_rows_px = edge.then_some([700.0, 800.0]);
        }
        if let Some(rows) = &mut s.filter.table_edge_rows_px {
            ui.horizontal(|ui| {
                ui.add(egui::DragValue::new(&mut rows[0]).prefix("rows "));
                ui.add(egui::DragValue::new(&mut rows[1]).prefix("to "));
            });
        }
        ui.label("Exclusion zones (robot arm, body): drag on the image while painting.");
        ui.horizontal(|ui| {
            let painting = app.work.painting_zone;
            if ui.selectable_label(painting, "Paint a zone").clicked() {
                app.work.painting_zone = !painting;
            }
            if ui.button("Clear zones").clicked() {
                app.state.detect.filter.zones.clear();
            }
        });
        let s = &mut app.state.detect;
        let mut remove = None;
        for (i, z) in s.filter.zones.iter().enumerate() {
            ui.horizontal(|ui| {
                let [x0, y0] = z.polygon_px.first().copied().unwrap_or_default();
                let [x1, y1] = z.polygon_px.get(2).copied().unwrap_or_default();
                ui.label(format!("{}: ({x0:.0}, {y0:.0})–({x1:.0}, {y1:.0})", z.name));
                if ui.small_button("remove").clicked() {
                    remove = Some(i);
                }
            });
        }
        if let Some(i) = remove {
            s.filter.zones.remove(i);
        }
    });
    if let Err(e) = app.state.detect.filter.validate() {
        ui.colored_label(ui.visuals().error_fg_color, format!("filter.{e}"));
    }
    ui.horizontal(|ui| {
        let running = app.work.detect_job.as_ref().is_some_and(|j| !j.finished);
        if running {
            if ui.button("Stop").clicked()
                && let Some(j) = &app.work.detect_job
            {
                j.cancel();
            }
        } else if ui
            .add_enabled(
                app.work.source_template.is_some(),
                egui::Button::new("Detect all frames"),
            )
            .on_hover_text("Runs on its own thread; the results replace the loaded detections")
            .clicked()
        {
            app.start_detection();
        }
    });
    if let Some(job) = &app.work.detect_job {
        if !job.finished && job.total > 0 {
            ui.add(
                egui::ProgressBar::new(job.done as f32 / job.total as f32)
                    .text(format!("{} / {} frames", job.done, job.total)),
            );
        }
        if let Some(d) = &job.description {
            ui.label(d);
        }
        let mut line = format!("{} frames", job.done);
        if let Some(ms) = job.latency_ms() {
            line.push_str(&format!(", {ms:.1} ms per frame in the detector"));
        }
        if let Some(fps) = job.fps() {
            line.push_str(&format!(", {fps:.1} fps"));
        }
        line.push_str(&format!(", {} boxes dropped by the filter", job.dropped));
        if job.skipped > 0 {
            line.push_str(&format!(", {} frames skipped", job.skipped));
        }
        ui.label(line);
    }
}

/// A painted zone: the rectangle between two image points.
pub fn zone_from_drag(a: [f64; 2], b: [f64; 2], n: usize) -> Option<Zone> {
    let r = [
        a[0].min(b[0]),
        a[1].min(b[1]),
        a[0].max(b[0]),
        a[1].max(b[1]),
    ];
    (r[2] - r[0] >= 2.0 && r[3] - r[1] >= 2.0).then(|| Zone::rect(&format!("zone {n}"), r))
}
