//! What the panels ask for ([`Command`]) and how the app does it ([`App::run_command`]): panels
//! push commands while they draw, and the app applies them once, at the end of the frame.

use std::path::PathBuf;

use anyhow::{Context as _, Result};

use super::form::ProfileForm;
use super::work::{End, Purpose, Remark, SortKey};
use super::{App, Level, detect};
use crate::intrinsics_io::ExportFormat;
use crate::session;
use crate::source::ImageFiles;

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
    /// The unsaved-changes question answered "discard": run the command that waits for it.
    DiscardChanges,
    /// The unsaved-changes question answered "keep editing": forget the command that waits.
    KeepEditing,
    /// Ask for a path (a dialog with a path field).
    OpenDialog(Purpose),
    /// Fill the path dialog from the native file dialog (on its own thread).
    Browse(Purpose),
    /// The next two clicks on the image place the marker's left, then right end.
    PickMarker,
    /// Forget the marker's ends.
    ClearMarker,
    /// A click in pick mode placed this end here (image pixels); the next click places the other.
    PlaceMarkerEnd(End, [f64; 2]),
    /// This end was dragged here (image pixels).
    MoveMarkerEnd(End, [f64; 2]),
    /// A click placed the sheet's next corner here (image pixels).
    PlaceSheetCorner([f64; 2]),
    /// Sort the results table by this column (the same column again: the other way round).
    SortBy(SortKey),
    /// Use the frame on screen as the empty workspace (the background-model detector's).
    CaptureBackground,
    /// Start (true) or stop painting an exclusion zone on the image.
    PaintZone(bool),
    /// The zone being painted ends: add the rectangle between these two image points (unless it
    /// is too small) and stop painting.
    FinishZone([f64; 2], [f64; 2]),
    /// Remove the exclusion zone at this index.
    RemoveZone(usize),
    /// Remove every exclusion zone.
    ClearZones,
    /// Run the detector over every frame (replacing the loaded detections).
    StartDetection,
    /// Stop the detector.
    StopDetection,
}

impl Command {
    fn discards_profile(&self) -> bool {
        matches!(
            self,
            Self::OpenProfile(_) | Self::OpenSession(_) | Self::LoadDemo
        )
    }
}

impl App {
    /// Apply one command (also used by tests).
    pub fn run_command(&mut self, command: Command) {
        if command.discards_profile() && self.is_dirty() {
            self.work.dialogs.pending = Some(command);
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
                p.set_camera(camera);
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
                let frames = super::files::read_detections(&path)?;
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
                if self.work.playback.frame_count > 0 {
                    self.work.playback.current = n.min(self.work.playback.frame_count - 1);
                }
            }
            Command::Step(d) => {
                if self.work.playback.frame_count > 0 {
                    let n = self.work.playback.frame_count as i64;
                    self.work.playback.current =
                        (self.work.playback.current as i64 + d).rem_euclid(n) as usize;
                }
            }
            Command::TogglePlay => {
                self.work.playback.playing = !self.work.playback.playing;
                self.work.playback.play_next_at = None;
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
                self.work.dialogs.remark = Some(Remark {
                    before,
                    before_eval,
                });
                self.set_form(form);
                self.work.pointer.pick = Some(End::Left);
                self.message(
                    Level::Info,
                    "Re-marking: type the new camera height H and click the marker's ends again.",
                );
            }
            Command::FinishRemark(accept) => {
                if let Some(r) = self.work.dialogs.remark.take()
                    && !accept
                {
                    self.set_form(r.before);
                }
            }
            Command::Confirmed(inner) => return self.apply(*inner),
            Command::DiscardChanges => {
                if let Some(waiting) = self.work.dialogs.pending.take() {
                    return self.apply(waiting);
                }
            }
            Command::KeepEditing => self.work.dialogs.pending = None,
            Command::OpenDialog(purpose) => self.open_dialog(purpose),
            Command::Browse(purpose) => self.browse(purpose),
            Command::PickMarker => self.work.pointer.pick = Some(End::Left),
            Command::ClearMarker => {
                let f = &mut self.work.form;
                f.marker_left_px = None;
                f.marker_right_px = None;
                f.marker_direct = None;
                self.refresh();
            }
            Command::PlaceMarkerEnd(end, at) => {
                self.set_marker_end(end, at);
                self.work.pointer.pick = match end {
                    End::Left => Some(End::Right),
                    End::Right => None,
                };
            }
            Command::MoveMarkerEnd(end, at) => self.set_marker_end(end, at),
            Command::PlaceSheetCorner(at) => self.work.sheet.click(at),
            Command::SortBy(key) => {
                let (current, ascending) = self.work.sort;
                self.work.sort = if current == key {
                    (key, !ascending)
                } else {
                    (key, true)
                };
            }
            Command::CaptureBackground => {
                self.work.detector.background = self.work.playback.shown.clone();
                self.state.detect.workspace.background = None;
            }
            Command::PaintZone(on) => self.work.pointer.painting_zone = on,
            Command::FinishZone(a, b) => {
                let zones = &mut self.state.detect.filter.zones;
                if let Some(z) = detect::zone_from_drag(a, b, zones.len() + 1) {
                    zones.push(z);
                }
                self.work.pointer.zone_start_px = None;
                self.work.pointer.painting_zone = false;
            }
            Command::RemoveZone(i) => {
                let zones = &mut self.state.detect.filter.zones;
                if i < zones.len() {
                    zones.remove(i);
                }
            }
            Command::ClearZones => self.state.detect.filter.zones.clear(),
            Command::StartDetection => self.start_detection(),
            Command::StopDetection => {
                if let Some(job) = &self.work.detector.job {
                    job.cancel();
                }
            }
        }
        Ok(())
    }

    /// Put one marker end here (image pixels): the marker is then given by its ends.
    fn set_marker_end(&mut self, end: End, at: [f64; 2]) {
        let f = &mut self.work.form;
        match end {
            End::Left => f.marker_left_px = Some(at),
            End::Right => f.marker_right_px = Some(at),
        }
        f.marker_direct = None;
        self.refresh();
    }
}
