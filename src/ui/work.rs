//! What the app holds and does not persist ([`Work`]), grouped by concern: the profile being
//! edited and the detections with their results at the top (the accuracy checks read them there),
//! then playback, the pointer on the image, the detector, dialogs, the live source and Rerun.

use std::collections::{BTreeMap, BTreeSet, HashMap, VecDeque};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::mpsc::{self, Receiver, Sender};
use std::time::Instant;

use super::form::{Evaluation, ProfileForm};
use super::view::ImageView;
use super::{Command, accuracy, detect, live};
use crate::formats::{FrameOutcomes, FrameRecord};
use crate::intrinsics_io::ExportFormat;
use crate::solver::Profile;
use crate::source::{Frame, FrameSource, SourceWorker};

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

/// Sort columns of the results table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SortKey {
    /// Track id.
    Track,
    /// Label.
    Label,
    /// Depth.
    Depth,
    /// σ.
    Sigma,
}

/// Frame-rate measurement of the UI loop.
#[derive(Debug, Clone, Default)]
pub struct FpsMeter {
    times: VecDeque<Instant>,
}

impl FpsMeter {
    pub(super) fn tick(&mut self, now: Instant) {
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
pub(super) struct Measure {
    pub(super) seconds: f64,
    pub(super) started: Option<Instant>,
    pub(super) frames_drawn: u64,
    pub(super) frames_advanced: u64,
}

/// The frame source and what of it is on screen.
pub struct Playback {
    /// The frame source.
    pub source: Option<SourceWorker>,
    /// A second reader of the source for the detector thread.
    pub source_template: Option<Box<dyn FrameSource>>,
    /// The description of the source.
    pub source_label: String,
    /// Frames in the source.
    pub frame_count: usize,
    /// The frame shown or about to be.
    pub current: usize,
    /// The frame on screen.
    pub shown: Option<Arc<Frame>>,
    /// The live sequence number of the frame on screen (`None` for file sources).
    pub shown_seq: Option<u64>,
    pub(super) texture: Option<egui::TextureHandle>,
    /// Which frame the texture holds: its index, and its sequence number when live.
    pub(crate) texture_key: Option<(usize, Option<u64>)>,
    /// The frame asked of the source and not yet answered.
    pub(super) requested: Option<usize>,
    /// Frames that could not be decoded (skipped and counted).
    pub failed_frames: BTreeSet<usize>,
    /// Playing.
    pub playing: bool,
    pub(super) play_next_at: Option<Instant>,
    /// Frames the sequence advanced while playing.
    pub frames_played: u64,
}

/// What a press or drag on the image does, and where the cursor is.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Pointer {
    /// The end the next click places (pick mode).
    pub pick: Option<End>,
    /// The end being dragged.
    pub drag: Option<End>,
    /// The cursor's image position.
    pub cursor_px: Option<[f64; 2]>,
    /// Painting an exclusion zone on the image.
    pub painting_zone: bool,
    /// Where the zone being painted started (image pixels).
    pub zone_start_px: Option<[f64; 2]>,
}

/// The detector run over the frames, and the empty workspace it compares against.
#[derive(Default)]
pub struct DetectorRun {
    /// The detector running over the frames.
    pub job: Option<detect::DetectJob>,
    /// The empty workspace captured for the background-model detector.
    pub background: Option<Arc<Frame>>,
    /// When detected frames were last merged into the detections.
    pub(super) merged_at: Option<Instant>,
    /// The next merge replaces the loaded detections instead of adding to them.
    pub(super) fresh: bool,
    /// The difference mask overlay (View › Difference mask).
    pub mask_view: super::panels::MaskView,
}

/// The path dialog, the unsaved-changes question and the re-marking comparison.
pub struct Dialogs {
    /// A path dialog.
    pub path: Option<PathDialog>,
    /// A command waiting for "discard unsaved changes?".
    pub pending: Option<Command>,
    /// The re-marking flow.
    pub remark: Option<Remark>,
    /// Paths picked in the native file dialog (its own thread) come back here.
    pub(super) picks_tx: Sender<(Purpose, PathBuf)>,
    pub(super) picks_rx: Receiver<(Purpose, PathBuf)>,
}

impl Default for Dialogs {
    fn default() -> Self {
        let (picks_tx, picks_rx) = mpsc::channel();
        Self {
            path: None,
            pending: None,
            remark: None,
            picks_tx,
            picks_rx,
        }
    }
}

/// Which detections the outcomes were solved for (so they are solved again only on a change).
#[derive(Debug, Clone, Default)]
pub(super) struct Solved {
    /// Frame number → index into the detections.
    pub(super) frame_lookup: HashMap<u64, usize>,
    /// The profile and detections version the outcomes belong to.
    pub(super) outcomes_for: Option<(Profile, usize)>,
    /// Bumped whenever the detections are replaced.
    pub(super) detections_version: usize,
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
    /// The detections, one record per frame.
    pub detections: Vec<FrameRecord>,
    /// Results for every detection, solved in order.
    pub outcomes: Vec<FrameOutcomes>,
    /// Where the detections came from.
    pub detections_path: Option<PathBuf>,
    pub(super) solved: Solved,
    /// The frame source and the frame on screen.
    pub playback: Playback,
    /// Zoom and pan.
    pub view: ImageView,
    /// What the pointer on the image does.
    pub pointer: Pointer,
    /// The detector over the frames.
    pub detector: DetectorRun,
    /// Path dialogs, the unsaved-changes question, re-marking.
    pub dialogs: Dialogs,
    /// The live source, when one is open.
    pub live: Option<live::LiveRun>,
    /// The V4L2 cameras last listed.
    pub cameras: Option<Vec<String>>,
    /// The Rerun log, when on.
    pub rerun: Option<crate::rerun_log::RerunLogger>,
    pub(super) rerun_scene_for: Option<Profile>,
    pub(super) rerun_logged: Option<(usize, Option<u64>, bool)>,
    /// The table grid drawn (View › Table grid), for the profile it was made for.
    pub table_grid: Option<super::table_grid::TableGrid>,
    /// *Calibrate camera*: the chessboard views and their fit.
    pub camera_calib: super::camera_calib::CameraCalib,
    /// The open sequence smoothed (View › Smoothed tracks), per detections record.
    pub smoothed: super::smooth::Smoothed,
    /// The open sequence's hand states (hold, handover), per detections record.
    pub hand_states: super::hands::HandStates,
    /// *Find the tag* on each new frame.
    pub tag_finder: super::tag_live::TagFinder,
    pub(super) smoothed_for: Option<(bool, Profile, usize)>,
    /// The robot outputs, when started.
    pub robots: Option<super::robots::RobotRun>,
    /// The fused view of the other cells, when started.
    pub fused_view: Option<super::fused_view::FusedView>,
    /// *Robot: register it*: the touch table and its fit.
    pub robot_register: super::robot_register::RobotRegister,
    /// Sheet calibration in progress.
    pub sheet: accuracy::SheetState,
    /// *Compare with a second camera*: its fields and the last comparison.
    pub compare: super::compare::Compare,
    /// Estimate the roll along with the tilt.
    pub estimate_roll: bool,
    /// Tape-measured distances typed per detection: (frame, detection index) → text.
    pub measured: BTreeMap<(u64, usize), String>,
    /// The x axis of the tape-error plot.
    pub tape_axis: accuracy::TapeAxis,
    /// Results table sort: column and ascending.
    pub sort: (SortKey, bool),
    /// Messages, newest last.
    pub messages: Vec<Message>,
    /// UI frame rate.
    pub fps: FpsMeter,
    pub(super) measure: Option<Measure>,
}

impl Work {
    /// Nothing loaded: an empty form, no source, no detections.
    pub(super) fn new(playing: bool, measure_fps_s: Option<f64>) -> Self {
        let form = ProfileForm::default();
        let eval = form.evaluate();
        let saved_profile = eval.profile.clone();
        Self {
            form,
            eval,
            profile_path: None,
            saved_profile,
            detections: Vec::new(),
            outcomes: Vec::new(),
            detections_path: None,
            solved: Solved::default(),
            playback: Playback {
                source: None,
                source_template: None,
                source_label: String::new(),
                frame_count: 0,
                current: 0,
                shown: None,
                shown_seq: None,
                texture: None,
                texture_key: None,
                requested: None,
                failed_frames: BTreeSet::new(),
                playing: playing || measure_fps_s.is_some(),
                play_next_at: None,
                frames_played: 0,
            },
            view: ImageView::default(),
            pointer: Pointer::default(),
            detector: DetectorRun::default(),
            dialogs: Dialogs::default(),
            live: None,
            cameras: None,
            rerun: None,
            table_grid: None,
            camera_calib: super::camera_calib::CameraCalib::default(),
            robot_register: super::robot_register::RobotRegister::default(),
            smoothed: Vec::new(),
            hand_states: Vec::new(),
            tag_finder: super::tag_live::TagFinder::default(),
            smoothed_for: None,
            robots: None,
            fused_view: None,
            rerun_scene_for: None,
            rerun_logged: None,
            sheet: accuracy::SheetState::default(),
            compare: super::compare::Compare::default(),
            estimate_roll: false,
            measured: BTreeMap::new(),
            tape_axis: accuracy::TapeAxis::Column,
            sort: (SortKey::Track, true),
            messages: Vec::new(),
            fps: FpsMeter::default(),
            measure: measure_fps_s.map(|seconds| Measure {
                seconds,
                started: None,
                frames_drawn: 0,
                frames_advanced: 0,
            }),
        }
    }
}
