//! Profiles, sessions and detections on disk, and the path dialogs that ask where.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result};

use super::form::ProfileForm;
use super::work::{PathDialog, Purpose};
use super::{App, DemoFrames, Level};
use crate::formats::{self, FrameRecord};
use crate::intrinsics_io::ExportFormat;
use crate::session::{self, Session};
use crate::source::ImageFiles;

pub(super) fn read_detections(path: &Path) -> Result<Vec<FrameRecord>> {
    let file = std::fs::File::open(path)
        .with_context(|| format!("opening detections {}", path.display()))?;
    formats::read_frames(std::io::BufReader::new(file))
        .with_context(|| format!("detections {}", path.display()))
}

impl App {
    pub(super) fn save_profile_to(&mut self, path: &Path) -> Result<()> {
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

    pub(super) fn save_session(&mut self, name: &str) -> Result<()> {
        let frames = self
            .work
            .playback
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

    pub(super) fn open_session(&mut self, dir: &Path) -> Result<()> {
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

    pub(super) fn open_dialog(&mut self, purpose: Purpose) {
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
        self.work.dialogs.path = Some(PathDialog {
            purpose,
            path,
            format: ExportFormat::Ros,
        });
    }

    /// Pick a file with the native dialog on its own thread; the answer comes back over a channel
    /// and fills the path dialog (`poll_workers`).
    pub(super) fn browse(&self, purpose: Purpose) {
        let tx = self.work.dialogs.picks_tx.clone();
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

    /// Paths picked in the native file dialog fill the path dialog they were picked for.
    pub(super) fn poll_picks(&mut self) {
        let picks: Vec<_> = self.work.dialogs.picks_rx.try_iter().collect();
        for (purpose, path) in picks {
            if let Some(d) = &mut self.work.dialogs.path
                && d.purpose == purpose
            {
                d.path = path.display().to_string();
            }
        }
    }
}
