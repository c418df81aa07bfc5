//! The desktop app (egui/eframe, wgpu renderer): load frames and detections, calibrate a workspace
//! by clicking the marker's bottom edge and typing H, θ, W, L', watch distances appear, keep
//! profiles and sessions.
//!
//! One [`App`]: what is persisted ([`State`], eframe storage) is kept apart from what is not
//! ([`Work`]: worker handles, textures, channels). `ui` lays out panels; panels push
//! [`Command`]s, applied once at the end of the frame. Decoding runs on the source's worker thread.

pub mod accuracy;
pub mod detect;
pub mod form;
pub mod live;
mod panels;
pub mod view;

pub use panels::profile_diff;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc::{self, Receiver, Sender};
use std::time::{Duration, Instant};

use anyhow::{Context as _, Result};
use serde::{Deserialize, Serialize};

use crate::error_chain::ErrorChain;
use crate::formats::{self, FrameRecord};
use crate::intrinsics_io::ExportFormat;
use crate::session::{self, Session};
use crate::solver::Profile;
use crate::source::{Decoded, Frame, FrameSource, ImageFiles, SourceError, SourceWorker};
use form::{Evaluation, ProfileForm};
use view::ImageView;

/// The embedded demo: 12 frames made by `deskrange synth`, their detections and a half-finished
/// profile (intrinsics only: the operator clicks the marker and types the rest).
pub mod demo {
    /// The frames, PNG.
    pub const FRAMES: [&[u8]; 12] = [
        include_bytes!("../../assets/demo/frame_0000.png"),
        include_bytes!("../../assets/demo/frame_0001.png"),
        include_bytes!("../../assets/demo/frame_0002.png"),
        include_bytes!("../../assets/demo/frame_0003.png"),
        include_bytes!("../../assets/demo/frame_0004.png"),
        include_bytes!("../../assets/demo/frame_0005.png"),
        include_bytes!("../../assets/demo/frame_0006.png"),
        include_bytes!("../../assets/demo/frame_0007.png"),
        include_bytes!("../../assets/demo/frame_0008.png"),
        include_bytes!("../../assets/demo/frame_0009.png"),
        include_bytes!("../../assets/demo/frame_0010.png"),
        include_bytes!("../../assets/demo/frame_0011.png"),
    ];
    /// The empty workspace (for the background-model detector), PNG.
    pub const BACKGROUND: &[u8] = include_bytes!("../../assets/demo/background/empty.png");
    /// The detections.
    pub const DETECTIONS: &str = include_str!("../../assets/demo/detections.jsonl");
    /// The profile the operator starts from.
    pub const START_PROFILE: &str = include_str!("../../assets/demo/profile-start.toml");
}

/// The embedded demo frames as a source.
#[derive(Debug, Clone, Copy, Default)]
pub struct DemoFrames;

impl FrameSource for DemoFrames {
    fn try_clone(&self) -> Option<Box<dyn FrameSource>> {
        Some(Box::new(Self))
    }

    fn frame_count(&self) -> Option<usize> {
        Some(demo::FRAMES.len())
    }

    fn describe(&self) -> String {
        "the embedded demo (12 frames)".to_owned()
    }

    fn locator(&self, index: usize) -> Option<String> {
        (index < demo::FRAMES.len()).then(|| format!("demo:frame_{index:04}.png"))
    }

    fn read(&mut self, index: usize) -> Result<Frame, SourceError> {
        let bytes = demo::FRAMES.get(index).ok_or(SourceError::NoFrame {
            index,
            count: demo::FRAMES.len(),
        })?;
        let image = image::load_from_memory(bytes).map_err(|source| SourceError::Decode {
            path: format!("demo:frame_{index:04}.png").into(),
            source,
        })?;
        Ok(Frame::from_image(index, &image))
    }
}

/// What the app was started with (`deskrange gui …`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AppArgs {
    /// A profile to open.
    pub profile: Option<PathBuf>,
    /// Images: a file, a folder or a glob.
    pub images: Option<String>,
    /// A detections file.
    pub detections: Option<PathBuf>,
    /// A session folder to open.
    pub session: Option<PathBuf>,
    /// Start playing.
    pub play: bool,
    /// Play for this many seconds, print the measured frame rate to stderr and quit.
    pub measure_fps_s: Option<f64>,
    /// Initial window size, points.
    pub window_size: Option<[f32; 2]>,
    /// Start logging to Rerun here.
    pub rerun: Option<crate::rerun_log::RerunTarget>,
    /// How frames go to Rerun.
    pub rerun_images: crate::rerun_log::ImageMode,
    /// Open this live source.
    pub live: Option<crate::live::LiveInput>,
}

impl AppArgs {
    /// Nothing given: the embedded demo.
    pub fn is_demo(&self) -> bool {
        self.profile.is_none()
            && self.images.is_none()
            && self.detections.is_none()
            && self.session.is_none()
            && self.live.is_none()
    }
}

/// Which overlays are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Overlay {
    /// Detection boxes.
    pub boxes: bool,
    /// Labels with distance ± σ, desk/air, track.
    pub labels: bool,
    /// The contact point (box bottom centre).
    pub contact: bool,
    /// Boxes whose distance failed, with the reason.
    pub errors: bool,
    /// The marker's bottom edge.
    pub marker: bool,
    /// The pixel grid when zoomed in.
    pub grid: bool,
}

impl Default for Overlay {
    fn default() -> Self {
        Self {
            boxes: true,
            labels: true,
            contact: true,
            errors: true,
            marker: true,
            grid: true,
        }
    }
}

/// What the app persists between runs (eframe storage).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct State {
    /// The profile last opened or saved.
    pub last_profile: Option<PathBuf>,
    /// The session last opened or saved.
    pub last_session: Option<PathBuf>,
    /// Overlay toggles.
    pub overlay: Overlay,
    /// Whether the results table is shown.
    pub show_table: bool,
    /// Where sessions are saved.
    pub sessions_root: PathBuf,
    /// Playback rate, frames per second.
    pub playback_fps: f64,
    /// Detector settings.
    pub detect: crate::detect::DetectSettings,
    /// The live source form: kind, URL / device / path, replay rate, detector on or off.
    pub live_kind: live::LiveKind,
    /// What the live form opens.
    pub live_input: String,
    /// Replay rate, frames per second.
    pub replay_fps: f64,
    /// Camera frame size `WxH` (empty: the camera's).
    pub camera_size: String,
    /// Camera pixel format (empty: the camera's).
    pub camera_format: String,
    /// Whether live frames go through the detector.
    pub live_detect: bool,
    /// Rerun destination (`spawn`, `connect=URL`, `save=PATH`).
    pub rerun_target: String,
    /// How frames go to Rerun.
    pub rerun_images: crate::rerun_log::ImageMode,
}

impl Default for State {
    fn default() -> Self {
        Self {
            last_profile: None,
            last_session: None,
            overlay: Overlay::default(),
            show_table: true,
            sessions_root: PathBuf::from("sessions"),
            playback_fps: 30.0,
            detect: crate::detect::DetectSettings::default(),
            live_kind: live::LiveKind::default(),
            live_input: String::new(),
            replay_fps: 30.0,
            camera_size: String::new(),
            camera_format: String::new(),
            live_detect: false,
            rerun_target: "spawn".to_owned(),
            rerun_images: crate::rerun_log::ImageMode::default(),
        }
    }
}

/// One end of the marker's bottom edge.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum End {
    /// The left end.
    Left,
    /// The right end.
    Right,
}

/// How serious a message is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    /// Information.
    Info,
    /// Something the operator should look at.
    Warning,
    /// Something failed.
    Error,
}

/// A message in the status bar and the message log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Message {
    /// How serious.
    pub level: Level,
    /// What.
    pub text: String,
}

/// What the panels ask for; applied at the end of the frame.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// Open a profile (asks before discarding unsaved changes).
    OpenProfile(PathBuf),
    /// Save over the current profile file (or ask for one).
    SaveProfile,
    /// Save to a new path.
    SaveProfileAs(PathBuf),
    /// Export the profile.
    ExportProfile(ExportFormat, PathBuf),
    /// Import intrinsics from a ROS / OpenCV / JSON file into the form.
    ImportIntrinsics(PathBuf),
    /// Open images: a file, a folder or a glob.
    OpenImages(String),
    /// Open these image files (dropped or picked).
    OpenImagePaths(Vec<PathBuf>),
    /// Open a detections file.
    OpenDetections(PathBuf),
    /// Save the current work as `sessions/<name>`.
    SaveSession(String),
    /// Open a session folder.
    OpenSession(PathBuf),
    /// Back to the embedded demo.
    LoadDemo,
    /// Show frame `n`.
    GoTo(usize),
    /// Step by ± frames.
    Step(i64),
    /// Play or pause.
    TogglePlay,
    /// Fit the image to the view.
    ZoomFit,
    /// "The table height changed": start re-marking.
    StartRemark,
    /// Finish re-marking: keep the new profile (true) or restore the old one (false).
    FinishRemark(bool),
    /// Run a command whose unsaved-changes question was answered "discard".
    Confirmed(Box<Command>),
}

impl Command {
    fn discards_profile(&self) -> bool {
        matches!(
            self,
            Self::OpenProfile(_) | Self::OpenSession(_) | Self::LoadDemo
        )
    }
}

/// The re-marking flow: the profile before, kept for the comparison.
#[derive(Debug, Clone, PartialEq)]
pub struct Remark {
    /// The form before re-marking.
    pub before: ProfileForm,
    /// Its evaluation.
    pub before_eval: Evaluation,
}

/// A dialog with a path field (the native dialog may be unavailable; typing a path always works).
#[derive(Debug, Clone, PartialEq)]
pub struct PathDialog {
    /// What the path is for.
    pub purpose: Purpose,
    /// The typed path.
    pub path: String,
    /// Export format (export only).
    pub format: ExportFormat,
}

/// What a path is asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Purpose {
    /// Open a profile.
    OpenProfile,
    /// Save the profile as.
    SaveProfileAs,
    /// Export the profile.
    Export,
    /// Import intrinsics.
    ImportIntrinsics,
    /// Open images.
    OpenImages,
    /// Open detections.
    OpenDetections,
    /// Open a session folder.
    OpenSession,
    /// Save a session (the path field holds its name).
    SaveSession,
}

/// Frame-rate measurement of the UI loop.
#[derive(Debug, Clone, Default)]
pub struct FpsMeter {
    times: std::collections::VecDeque<Instant>,
}

impl FpsMeter {
    fn tick(&mut self, now: Instant) {
        self.times.push_back(now);
        while self.times.len() > 120 {
            self.times.pop_front();
        }
    }

    /// Frames per second over the last ≤ 120 frames.
    pub fn fps(&self) -> f64 {
        match (self.times.front(), self.times.back()) {
            (Some(a), Some(b)) if self.times.len() > 1 => {
                let dt = b.duration_since(*a).as_secs_f64();
                if dt > 0.0 {
                    (self.times.len() - 1) as f64 / dt
                } else {
                    0.0
                }
            }
            _ => 0.0,
        }
    }
}

/// The `--measure-fps` run.
#[derive(Debug, Clone)]
struct Measure {
    seconds: f64,
    started: Option<Instant>,
    frames_drawn: u64,
    frames_advanced: u64,
}

/// What the app holds and does not persist.
pub struct Work {
    /// The editable profile.
    pub form: ProfileForm,
    /// Its evaluation (recomputed when the form changes).
    pub eval: Evaluation,
    /// The file the profile lives in.
    pub profile_path: Option<PathBuf>,
    /// The profile as last saved or opened (dirty = differs from the form's).
    pub saved_profile: Profile,
    /// The frame source.
    pub source: Option<SourceWorker>,
    /// Frames in the source.
    pub frame_count: usize,
    /// The frame shown or about to be.
    pub current: usize,
    /// The frame on screen.
    pub shown: Option<Arc<Frame>>,
    texture: Option<egui::TextureHandle>,
    /// Which frame the texture holds: its index, and its sequence number when live.
    pub(crate) texture_key: Option<(usize, Option<u64>)>,
    /// The live sequence number of the frame on screen (`None` for file sources).
    pub shown_seq: Option<u64>,
    /// The live source, when one is open.
    pub live: Option<live::LiveRun>,
    /// The V4L2 cameras last listed.
    pub cameras: Option<Vec<String>>,
    /// The Rerun log, when on.
    pub rerun: Option<crate::rerun_log::RerunLogger>,
    rerun_scene_for: Option<Profile>,
    rerun_logged: Option<(usize, Option<u64>, bool)>,
    requested: Option<usize>,
    /// Frames that could not be decoded (skipped and counted).
    pub failed_frames: std::collections::BTreeSet<usize>,
    /// Playing.
    pub playing: bool,
    play_next_at: Option<Instant>,
    /// The detections, one record per frame.
    pub detections: Vec<FrameRecord>,
    frame_lookup: HashMap<u64, usize>,
    /// Where they came from.
    pub detections_path: Option<PathBuf>,
    /// Results for every detection, solved in order.
    pub outcomes: Vec<formats::FrameOutcomes>,
    outcomes_for: Option<(Profile, usize)>,
    detections_version: usize,
    /// Zoom and pan.
    pub view: ImageView,
    /// The end the next click places (pick mode).
    pub pick: Option<End>,
    /// The end being dragged.
    pub drag: Option<End>,
    /// Messages, newest last.
    pub messages: Vec<Message>,
    /// A path dialog.
    pub dialog: Option<PathDialog>,
    /// A command waiting for "discard unsaved changes?".
    pub pending: Option<Command>,
    /// The re-marking flow.
    pub remark: Option<Remark>,
    /// Results table sort: column and ascending.
    pub sort: (panels::SortKey, bool),
    /// The cursor's image position.
    pub cursor_px: Option<[f64; 2]>,
    picks_tx: Sender<(Purpose, PathBuf)>,
    picks_rx: Receiver<(Purpose, PathBuf)>,
    /// UI frame rate.
    pub fps: FpsMeter,
    measure: Option<Measure>,
    /// Frames the sequence advanced while playing.
    pub frames_played: u64,
    /// The description of the source.
    pub source_label: String,
    /// A second reader of the source for the detector thread.
    pub source_template: Option<Box<dyn FrameSource>>,
    /// The empty workspace captured for the background-model detector.
    pub background: Option<Arc<Frame>>,
    /// The detector running over the frames.
    pub detect_job: Option<detect::DetectJob>,
    detect_merged_at: Option<Instant>,
    detect_fresh: bool,
    /// Painting an exclusion zone on the image.
    pub painting_zone: bool,
    /// Where the zone being painted started (image pixels).
    pub zone_start_px: Option<[f64; 2]>,
    /// Sheet calibration in progress.
    pub sheet: accuracy::SheetState,
    /// Estimate the roll along with the tilt.
    pub estimate_roll: bool,
    /// Tape-measured distances typed per detection: (frame, detection index) → text.
    pub measured: std::collections::BTreeMap<(u64, usize), String>,
    /// The x axis of the tape-error plot.
    pub tape_axis: accuracy::TapeAxis,
}

/// The app.
pub struct App {
    /// Persisted.
    pub state: State,
    /// Not persisted.
    pub work: Work,
    ctx: egui::Context,
}

fn read_detections(path: &Path) -> Result<Vec<FrameRecord>> {
    let file = std::fs::File::open(path)
        .with_context(|| format!("opening detections {}", path.display()))?;
    formats::read_frames(std::io::BufReader::new(file))
        .with_context(|| format!("detections {}", path.display()))
}

impl App {
    /// Create the app (eframe's creation context gives storage and the egui context).
    pub fn new(cc: &eframe::CreationContext<'_>, args: &AppArgs) -> Self {
        let state: State = cc
            .storage
            .and_then(|s| eframe::get_value(s, eframe::APP_KEY))
            .unwrap_or_default();
        Self::with_state(cc.egui_ctx.clone(), state, args)
    }

    /// Create the app from an explicit state (tests).
    pub fn with_state(ctx: egui::Context, state: State, args: &AppArgs) -> Self {
        let (picks_tx, picks_rx) = mpsc::channel();
        let form = ProfileForm::default();
        let eval = form.evaluate();
        let saved_profile = eval.profile.clone();
        let mut app = Self {
            state,
            work: Work {
                eval,
                form,
                profile_path: None,
                saved_profile,
                source: None,
                frame_count: 0,
                current: 0,
                shown: None,
                texture: None,
                texture_key: None,
                shown_seq: None,
                live: None,
                cameras: None,
                rerun: None,
                rerun_scene_for: None,
                rerun_logged: None,
                requested: None,
                failed_frames: std::collections::BTreeSet::new(),
                playing: args.play || args.measure_fps_s.is_some(),
                play_next_at: None,
                detections: Vec::new(),
                frame_lookup: HashMap::new(),
                detections_path: None,
                outcomes: Vec::new(),
                outcomes_for: None,
                detections_version: 0,
                view: ImageView::default(),
                pick: None,
                drag: None,
                messages: Vec::new(),
                dialog: None,
                pending: None,
                remark: None,
                sort: (panels::SortKey::Track, true),
                cursor_px: None,
                picks_tx,
                picks_rx,
                fps: FpsMeter::default(),
                measure: args.measure_fps_s.map(|seconds| Measure {
                    seconds,
                    started: None,
                    frames_drawn: 0,
                    frames_advanced: 0,
                }),
                frames_played: 0,
                source_label: String::new(),
                source_template: None,
                background: None,
                detect_job: None,
                detect_merged_at: None,
                detect_fresh: false,
                painting_zone: false,
                zone_start_px: None,
                sheet: accuracy::SheetState::default(),
                estimate_roll: false,
                measured: std::collections::BTreeMap::new(),
                tape_axis: accuracy::TapeAxis::Column,
            },
            ctx,
        };
        if args.is_demo() {
            app.load_demo();
        } else {
            if let Some(s) = &args.session {
                app.run_command(Command::OpenSession(s.clone()));
            }
            if let Some(p) = &args.profile {
                app.run_command(Command::OpenProfile(p.clone()));
            }
            if let Some(i) = &args.images {
                app.run_command(Command::OpenImages(i.clone()));
            }
            if let Some(d) = &args.detections {
                app.run_command(Command::OpenDetections(d.clone()));
            }
            if let Some(input) = &args.live {
                let detect = app.state.live_detect;
                app.start_live(input, detect);
            }
        }
        if let Some(t) = &args.rerun {
            app.start_rerun(t, args.rerun_images);
        }
        app
    }

    fn message(&mut self, level: Level, text: impl Into<String>) {
        self.work.messages.push(Message {
            level,
            text: text.into(),
        });
        if self.work.messages.len() > 200 {
            self.work.messages.remove(0);
        }
    }

    /// The newest messages.
    pub fn messages(&self) -> &[Message] {
        &self.work.messages
    }

    /// Whether the profile differs from the file it came from.
    pub fn is_dirty(&self) -> bool {
        self.work.eval.profile != self.work.saved_profile
    }

    fn set_form(&mut self, form: ProfileForm) {
        self.work.form = form;
        self.refresh();
    }

    /// Re-evaluate the form and re-solve the detections when either changed.
    pub fn refresh(&mut self) {
        self.work.eval = self.work.form.evaluate();
        let key = (self.work.eval.profile.clone(), self.work.detections_version);
        if self.work.outcomes_for.as_ref() == Some(&key) {
            return;
        }
        self.work.outcomes = match &self.work.eval.calibration {
            Ok(cal) => formats::solve_frames(cal, &self.work.detections),
            Err(_) => Vec::new(),
        };
        self.work.outcomes_for = Some(key);
    }

    fn set_source(&mut self, source: Box<dyn FrameSource>) {
        let ctx = self.ctx.clone();
        self.work.source_template = source.try_clone();
        match SourceWorker::spawn(source, move || ctx.request_repaint()) {
            Ok(worker) => {
                self.work.frame_count = worker.frame_count().unwrap_or(0);
                self.work.source_label = worker.describe().to_owned();
                self.work.source = Some(worker);
                self.work.current = 0;
                self.work.shown = None;
                self.work.texture_key = None;
                self.work.shown_seq = None;
                self.work.requested = None;
                self.work.failed_frames.clear();
                self.work.view.fit_pending = true;
            }
            Err(e) => self.message(Level::Error, ErrorChain(&e).to_string()),
        }
    }

    fn set_detections(&mut self, frames: Vec<FrameRecord>, path: Option<PathBuf>) {
        self.work.frame_lookup = frames
            .iter()
            .enumerate()
            .map(|(i, f)| (f.frame, i))
            .collect();
        self.work.detections = frames;
        self.work.detections_path = path;
        self.work.detections_version += 1;
        self.refresh();
    }

    fn load_demo(&mut self) {
        self.set_source(Box::new(DemoFrames));
        match image::load_from_memory(demo::BACKGROUND) {
            Ok(img) => self.work.background = Some(Arc::new(Frame::from_image(usize::MAX, &img))),
            Err(e) => self.message(Level::Error, format!("the demo background: {e}")),
        }
        match formats::read_frames(demo::DETECTIONS.as_bytes()) {
            Ok(frames) => self.set_detections(frames, None),
            Err(e) => self.message(
                Level::Error,
                format!("the demo detections: {}", ErrorChain(&e)),
            ),
        }
        match Profile::from_toml_str(demo::START_PROFILE) {
            Ok(p) => {
                self.work.saved_profile = p.clone();
                self.work.profile_path = None;
                self.set_form(ProfileForm::from_profile(&p));
                self.work.saved_profile = self.work.eval.profile.clone();
            }
            Err(e) => self.message(Level::Error, format!("the demo profile: {e}")),
        }
        self.message(
            Level::Info,
            "Demo loaded: pick the marker's two bottom corners, then type H = 60 cm, θ = 35°, W = 10 cm, L' = 90 cm.",
        );
    }

    /// The detections and results of the frame on screen.
    pub fn current_detections(&self) -> Option<(&FrameRecord, Option<&formats::FrameOutcomes>)> {
        if let Some(run) = &self.work.live {
            let (r, outcomes) = run.current.as_ref()?;
            return Some((&r.record, (!outcomes.is_empty()).then_some(outcomes)));
        }
        // The frame on screen (while playing, `current` may be one ahead of it).
        let on_screen = self
            .work
            .shown
            .as_ref()
            .map_or(self.work.current, |f| f.index);
        let i = *self.work.frame_lookup.get(&(on_screen as u64))?;
        let record = self.work.detections.get(i)?;
        Some((record, self.work.outcomes.get(i)))
    }

    /// Whether a frame is on screen.
    pub fn has_frame(&self) -> bool {
        self.work.shown.is_some()
    }

    /// Apply one command (also used by tests).
    pub fn run_command(&mut self, command: Command) {
        if command.discards_profile() && self.is_dirty() {
            self.work.pending = Some(command);
            return;
        }
        let command = match command {
            Command::Confirmed(inner) => *inner,
            other => other,
        };
        if let Err(e) = self.apply(command) {
            self.message(Level::Error, format!("{e:#}"));
        }
    }

    fn apply(&mut self, command: Command) -> Result<()> {
        match command {
            Command::OpenProfile(path) => {
                let p = session::read_profile(&path)?;
                // A half-finished profile opens (the form shows what is missing); one of another
                // schema is refused before anything is replaced.
                if let Some(schema) = p.schema.as_deref()
                    && schema != crate::solver::PROFILE_SCHEMA
                {
                    anyhow::bail!(
                        "{} is a {schema:?} profile; this deskrange reads {:?}: nothing was changed",
                        path.display(),
                        crate::solver::PROFILE_SCHEMA
                    );
                }
                self.work.profile_path = Some(path.clone());
                self.set_form(ProfileForm::from_profile(&p));
                self.work.saved_profile = self.work.eval.profile.clone();
                if let Err(e) = &self.work.eval.calibration {
                    self.message(
                        Level::Warning,
                        format!("{} is not complete yet: {}", path.display(), e.message),
                    );
                }
                self.state.last_profile = Some(path);
            }
            Command::SaveProfile => match self.work.profile_path.clone() {
                Some(path) => self.save_profile_to(&path)?,
                None => self.open_dialog(Purpose::SaveProfileAs),
            },
            Command::SaveProfileAs(path) => self.save_profile_to(&path)?,
            Command::ExportProfile(format, path) => {
                let text = crate::intrinsics_io::export_profile(&self.work.eval.profile, format)?;
                session::write_atomic(&path, text.as_bytes())?;
                self.message(
                    Level::Info,
                    format!("exported {format:?} to {}", path.display()),
                );
            }
            Command::ImportIntrinsics(path) => {
                let text = std::fs::read_to_string(&path)
                    .with_context(|| format!("reading {}", path.display()))?;
                let fallback = self
                    .work
                    .eval
                    .profile
                    .camera
                    .as_ref()
                    .map(|c| (c.width_px, c.height_px));
                let (camera, format) = crate::intrinsics_io::import_intrinsics(&text, fallback)
                    .with_context(|| format!("importing {}", path.display()))?;
                let mut p = self.work.eval.profile.clone();
                p.camera = Some(camera);
                let mut form = ProfileForm::from_profile(&p);
                form.camera_height.clone_from(&self.work.form.camera_height);
                form.camera_tilt.clone_from(&self.work.form.camera_tilt);
                form.marker_width.clone_from(&self.work.form.marker_width);
                form.marker_distance
                    .clone_from(&self.work.form.marker_distance);
                form.camera_offset.clone_from(&self.work.form.camera_offset);
                self.set_form(form);
                self.message(
                    Level::Info,
                    format!("imported {format:?} intrinsics from {}", path.display()),
                );
            }
            Command::OpenImages(spec) => {
                let source = crate::source::video::open_frames(&spec)?;
                self.set_source(source);
            }
            Command::OpenImagePaths(paths) => {
                let files = ImageFiles::from_paths(paths)?;
                self.set_source(Box::new(files));
            }
            Command::OpenDetections(path) => {
                let frames = read_detections(&path)?;
                let n: usize = frames.iter().map(|f| f.detections.len()).sum();
                self.set_detections(frames, Some(path.clone()));
                self.message(
                    Level::Info,
                    format!("{n} detections from {}", path.display()),
                );
            }
            Command::SaveSession(name) => self.save_session(&name)?,
            Command::OpenSession(dir) => self.open_session(&dir)?,
            Command::LoadDemo => self.load_demo(),
            Command::GoTo(n) => {
                if self.work.frame_count > 0 {
                    self.work.current = n.min(self.work.frame_count - 1);
                }
            }
            Command::Step(d) => {
                if self.work.frame_count > 0 {
                    let n = self.work.frame_count as i64;
                    self.work.current = (self.work.current as i64 + d).rem_euclid(n) as usize;
                }
            }
            Command::TogglePlay => {
                self.work.playing = !self.work.playing;
                self.work.play_next_at = None;
            }
            Command::ZoomFit => self.work.view.fit_pending = true,
            Command::StartRemark => {
                let before = self.work.form.clone();
                let before_eval = self.work.eval.clone();
                let mut form = before.clone();
                form.camera_height.clear();
                form.marker_left_px = None;
                form.marker_right_px = None;
                form.marker_direct = None;
                self.work.remark = Some(Remark {
                    before,
                    before_eval,
                });
                self.set_form(form);
                self.work.pick = Some(End::Left);
                self.message(
                    Level::Info,
                    "Re-marking: type the new camera height H and click the marker's ends again.",
                );
            }
            Command::FinishRemark(accept) => {
                if let Some(r) = self.work.remark.take()
                    && !accept
                {
                    self.set_form(r.before);
                }
            }
            Command::Confirmed(inner) => return self.apply(*inner),
        }
        Ok(())
    }

    fn save_profile_to(&mut self, path: &Path) -> Result<()> {
        session::save_profile(path, &self.work.eval.profile)?;
        self.work.saved_profile = self.work.eval.profile.clone();
        self.work.profile_path = Some(path.to_path_buf());
        self.state.last_profile = Some(path.to_path_buf());
        self.message(Level::Info, format!("saved {}", path.display()));
        if let Err(e) = &self.work.eval.calibration {
            self.message(
                Level::Warning,
                format!("saved, but not complete yet: {}", e.message),
            );
        }
        Ok(())
    }

    fn save_session(&mut self, name: &str) -> Result<()> {
        let frames = self
            .work
            .source
            .as_ref()
            .map(|s| s.locators().to_vec())
            .unwrap_or_default();
        let session = Session {
            name: name.trim().to_owned(),
            profile: self.work.eval.profile.clone(),
            frames,
            results: formats::result_records(&self.work.detections, &self.work.outcomes),
            detections: self.work.detections.clone(),
            measured: self
                .work
                .measured
                .iter()
                .map(|(&(frame, index), distance)| session::MeasuredRecord {
                    frame,
                    index,
                    distance: distance.clone(),
                })
                .collect(),
        };
        let dir = session::save_session(&self.state.sessions_root, &session)?;
        self.message(Level::Info, format!("saved session {}", dir.display()));
        self.state.last_session = Some(dir);
        Ok(())
    }

    fn open_session(&mut self, dir: &Path) -> Result<()> {
        let s = session::load_session(dir)?;
        let demo = s.frames.iter().all(|f| f.starts_with("demo:"));
        if demo && !s.frames.is_empty() {
            self.set_source(Box::new(DemoFrames));
        } else if !s.frames.is_empty() {
            let paths = s.frames.iter().map(PathBuf::from).collect();
            self.set_source(Box::new(ImageFiles::from_paths(paths)?));
        }
        self.set_detections(s.detections, None);
        self.work.measured = s
            .measured
            .into_iter()
            .map(|m| ((m.frame, m.index), m.distance))
            .collect();
        self.work.profile_path = None;
        self.set_form(ProfileForm::from_profile(&s.profile));
        self.work.saved_profile = self.work.eval.profile.clone();
        let replayed = formats::result_records(&self.work.detections, &self.work.outcomes);
        if !s.results.is_empty() && replayed != s.results {
            self.message(
                Level::Warning,
                format!(
                    "session {}: the results replayed differ from the saved ones",
                    dir.display()
                ),
            );
        }
        self.state.last_session = Some(dir.to_path_buf());
        self.message(Level::Info, format!("opened session {}", dir.display()));
        Ok(())
    }

    fn open_dialog(&mut self, purpose: Purpose) {
        let path = match purpose {
            Purpose::SaveProfileAs | Purpose::OpenProfile => self
                .work
                .profile_path
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_else(|| "profile.toml".to_owned()),
            Purpose::SaveSession => "session-1".to_owned(),
            _ => String::new(),
        };
        self.work.dialog = Some(PathDialog {
            purpose,
            path,
            format: ExportFormat::Ros,
        });
    }

    /// Pick a file with the native dialog on its own thread; the answer comes back as a command.
    fn browse(&self, purpose: Purpose) {
        let tx = self.work.picks_tx.clone();
        let ctx = self.ctx.clone();
        let _ = std::thread::Builder::new()
            .name("deskrange-file-dialog".to_owned())
            .spawn(move || {
                let dialog = rfd::FileDialog::new();
                let picked = match purpose {
                    Purpose::SaveProfileAs | Purpose::Export => dialog.save_file(),
                    Purpose::OpenImages | Purpose::OpenSession => dialog.pick_folder(),
                    _ => dialog.pick_file(),
                };
                if let Some(p) = picked {
                    let _ = tx.send((purpose, p));
                    ctx.request_repaint();
                }
            });
    }

    /// Start the detector over every frame of the source, replacing the loaded detections.
    pub fn start_detection(&mut self) {
        let Some(source) = self
            .work
            .source_template
            .as_ref()
            .and_then(|s| s.try_clone())
        else {
            self.message(Level::Error, "the detector needs frames: open images first");
            return;
        };
        if let Some(job) = &self.work.detect_job {
            job.cancel();
        }
        let ctx = self.ctx.clone();
        self.work.detect_job = Some(detect::DetectJob::spawn(
            source,
            self.state.detect.clone(),
            self.work.background.clone(),
            move || ctx.request_repaint(),
        ));
        self.work.detect_merged_at = None;
        // The loaded detections stay until the first detected frame arrives, so a detector that
        // fails to start leaves them untouched.
        self.work.detect_fresh = true;
    }

    fn poll_detection(&mut self) {
        let Some(job) = &mut self.work.detect_job else {
            return;
        };
        let messages = job.poll();
        let due = job.finished
            || self
                .work
                .detect_merged_at
                .is_none_or(|t| t.elapsed() >= std::time::Duration::from_millis(250));
        let merge = due && !job.pending.is_empty();
        let pending = if merge {
            std::mem::take(&mut job.pending)
        } else {
            Vec::new()
        };
        let finished_now = job.finished && job.pending.is_empty();
        for (error, text) in messages {
            self.message(if error { Level::Error } else { Level::Warning }, text);
        }
        if merge {
            let mut frames = if self.work.detect_fresh {
                Vec::new()
            } else {
                std::mem::take(&mut self.work.detections)
            };
            self.work.detect_fresh = false;
            frames.extend(pending);
            frames.sort_by_key(|f| f.frame);
            self.work.detect_merged_at = Some(Instant::now());
            self.set_detections(frames, None);
        }
        if finished_now
            && let Some(job) = self.work.detect_job.as_ref()
            && job.total > 0
            && self.work.detect_merged_at.is_some()
            && job.done + job.skipped == job.total
            && self
                .work
                .messages
                .last()
                .is_none_or(|m| !m.text.starts_with("detector finished"))
        {
            let text = format!(
                "detector finished: {} frames, {} boxes",
                job.done,
                self.work
                    .detections
                    .iter()
                    .map(|f| f.detections.len())
                    .sum::<usize>()
            );
            self.message(Level::Info, text);
            self.work.detect_merged_at = None;
        }
    }

    fn poll_workers(&mut self) {
        self.poll_detection();
        let picks: Vec<_> = self.work.picks_rx.try_iter().collect();
        for (purpose, path) in picks {
            if let Some(d) = &mut self.work.dialog
                && d.purpose == purpose
            {
                d.path = path.display().to_string();
            }
        }
        let Some(source) = &self.work.source else {
            return;
        };
        for reply in source.poll() {
            match reply {
                Decoded::Frame(f) => {
                    if self.work.requested == Some(f.index) {
                        self.work.requested = None;
                    }
                    if f.index == self.work.current {
                        self.work.shown = Some(f);
                    }
                }
                Decoded::Failed { index, reason } => {
                    if self.work.requested == Some(index) {
                        self.work.requested = None;
                    }
                    if self.work.failed_frames.insert(index) {
                        self.work.messages.push(Message {
                            level: Level::Warning,
                            text: format!("frame {index} skipped: {reason}"),
                        });
                    }
                    if index == self.work.current
                        && self.work.frame_count > self.work.failed_frames.len()
                    {
                        // Skip the bad frame in the direction of play.
                        self.work.current = (index + 1) % self.work.frame_count;
                    }
                }
            }
        }
    }

    fn advance_playback(&mut self, now: Instant) {
        if !self.work.playing || self.work.frame_count == 0 {
            return;
        }
        let period = Duration::from_secs_f64(1.0 / self.state.playback_fps.clamp(0.5, 240.0));
        let due = *self.work.play_next_at.get_or_insert(now);
        // Advance only once the frame shown is the frame asked for (never queue decodes).
        let ready = self
            .work
            .shown
            .as_ref()
            .is_some_and(|f| f.index == self.work.current);
        if now >= due && ready {
            self.work.current = (self.work.current + 1) % self.work.frame_count;
            self.work.frames_played += 1;
            if let Some(m) = self.work.measure.as_mut() {
                m.frames_advanced += 1;
            }
            let next = due + period;
            self.work.play_next_at = Some(if next < now { now + period } else { next });
        }
        self.ctx
            .request_repaint_after(period.min(Duration::from_millis(5)));
    }

    fn request_current(&mut self) {
        let Some(source) = &self.work.source else {
            return;
        };
        let shown = self.work.shown.as_ref().map(|f| f.index);
        if shown != Some(self.work.current) && self.work.requested != Some(self.work.current) {
            source.request(self.work.current);
            self.work.requested = Some(self.work.current);
        }
    }

    fn upload_texture(&mut self) {
        let Some(frame) = &self.work.shown else {
            return;
        };
        let key = (frame.index, self.work.shown_seq);
        if self.work.texture_key == Some(key) {
            return;
        }
        let size = [frame.width_px as usize, frame.height_px as usize];
        let image = egui::ColorImage::from_rgba_unmultiplied(size, &frame.rgba);
        let options = egui::TextureOptions::NEAREST;
        match &mut self.work.texture {
            Some(t) => t.set(image, options),
            None => self.work.texture = Some(self.ctx.load_texture("frame", image, options)),
        }
        if self.work.view.image_size != [frame.width_px, frame.height_px] {
            self.work.view.image_size = [frame.width_px, frame.height_px];
            self.work.view.fit_pending = true;
        }
        self.work.texture_key = Some(key);
    }

    fn finish_measure(&mut self, now: Instant) {
        let Some(m) = &mut self.work.measure else {
            return;
        };
        m.frames_drawn += 1;
        // Measuring: draw as fast as the machine allows.
        self.ctx.request_repaint();
        let started = *m.started.get_or_insert(now);
        let elapsed = now.duration_since(started).as_secs_f64();
        if elapsed >= m.seconds {
            if let Some(run) = &self.work.live {
                let (mean, p95) = run.latency.mean_p95_ms().unwrap_or_default();
                let (own, own_p95) = run.overlay.mean_p95_ms().unwrap_or_default();
                eprintln!(
                    "live over {elapsed:.1} s: {} frames shown ({:.1} /s), decode to overlay {mean:.2} ms mean, {p95:.2} ms p95 (the app's part, frame taken to overlay built: {own:.2} ms mean, {own_p95:.2} ms p95), {} dropped at the source, {} before the UI",
                    run.shown,
                    run.shown as f64 / elapsed,
                    run.live
                        .stats
                        .dropped
                        .load(std::sync::atomic::Ordering::Relaxed),
                    run.ui_dropped()
                );
            }
            eprintln!(
                "measured over {elapsed:.1} s: {:.1} UI frames/s, {:.1} sequence frames/s ({} advanced, {} skipped frames)",
                m.frames_drawn as f64 / elapsed,
                m.frames_advanced as f64 / elapsed,
                m.frames_advanced,
                self.work.failed_frames.len()
            );
            self.ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            self.work.measure = None;
        }
    }

    /// The screen point of an image pixel in the last frame's view (tests drive clicks with it).
    pub fn screen_pos_of_image_px(&self, p: [f64; 2]) -> egui::Pos2 {
        self.work.view.screen_from_image(p)
    }
}

impl eframe::App for App {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let now = Instant::now();
        self.work.fps.tick(now);
        self.poll_workers();
        self.poll_live();
        self.advance_playback(now);
        self.request_current();
        self.upload_texture();
        let mut commands = Vec::new();
        panels::shortcuts(ui.ctx(), &mut commands);
        panels::dropped_files(ui.ctx(), &mut commands);
        let before = self.work.form.clone();
        panels::top_bar_ui(ui, self, &mut commands);
        panels::status_bar_ui(ui, self);
        panels::workspace_panel_ui(ui, self, &mut commands);
        if self.state.show_table {
            panels::results_panel_ui(ui, self);
        }
        panels::image_panel_ui(ui, self);
        panels::dialogs_ui(ui.ctx(), self, &mut commands);
        if self.work.form != before {
            self.refresh();
        }
        for c in commands {
            self.run_command(c);
        }
        let title = format!(
            "deskrange — {}{}",
            self.work
                .profile_path
                .as_ref()
                .map_or_else(|| "unsaved profile".to_owned(), |p| p.display().to_string()),
            if self.is_dirty() { " •" } else { "" }
        );
        ui.ctx()
            .send_viewport_cmd(egui::ViewportCommand::Title(title));
        self.finish_live_frame();
        self.log_to_rerun();
        self.finish_measure(now);
    }

    fn clear_color(&self, _visuals: &egui::Visuals) -> [f32; 4] {
        // Opaque: nothing behind the window shows through, and no alpha to composite.
        egui::Color32::from_gray(24).to_normalized_gamma_f32()
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        eframe::set_value(storage, eframe::APP_KEY, &self.state);
    }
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
            .with_inner_size(args.window_size.unwrap_or([1400.0, 860.0]))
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
