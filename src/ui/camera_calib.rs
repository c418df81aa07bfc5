//! *Calibrate camera* (side panel): a chessboard's corners found on each new frame on screen (a
//! worker thread: the UI never waits for the finder), drawn on the image; views taken by
//! themselves when the board holds still and is new ([`crate::calib::views`], as ROS
//! `camera_calibration` takes them), the image's coverage in x, y, size and skew as ROS shows it;
//! then a calibration (on the worker too) with each view's error, the worst droppable, and *Use
//! these intrinsics* with the profile's before/after.

use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender, channel};

use egui::Ui;

use crate::calib::chessboard::{GrayView, find_chessboard};
use crate::calib::intrinsics::{Board, CalibrateError, IntrinsicsFit, calibrate};
use crate::calib::views::{NEW_VIEW_DISTANCE, ViewChooser};
use crate::solver::Profile;
use crate::source::Frame;
use crate::ui::{App, theme};

/// Why the board as typed is unusable or a fit gave nothing.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraCalibError {
    /// The inner corners as typed are not `COLSxROWS`.
    #[error("{message}")]
    Board {
        /// What the board parser said, quoting the text.
        message: String,
    },
    /// The square's side as typed is not a length.
    #[error("square: {message}")]
    Square {
        /// What the length parser said.
        message: String,
    },
    /// A square side that is not positive.
    #[error("square: must be > 0, got {square_m} m")]
    SquareNotPositive {
        /// The side read, metres.
        square_m: f64,
    },
    /// *Calibrate* before any view was taken.
    #[error("no views taken yet")]
    NoViews,
    /// The worker thread could not be started.
    #[error("the finder is not running")]
    NoFinder,
    /// The worker thread has ended.
    #[error("the finder stopped")]
    FinderStopped,
    /// The fit failed.
    #[error(transparent)]
    Fit(#[from] CalibrateError),
}

/// A frame on screen: its index and live sequence number.
type Key = (usize, Option<u64>);

/// A profile proposed and its changed fields (field, before, after).
pub type Proposal = (Profile, Vec<(String, String, String)>);

enum Job {
    Find(Key, Arc<Frame>, [usize; 2]),
    Fit(Board, Vec<Vec<[f64; 2]>>, [u32; 2]),
}

enum Done {
    Found(Key, [u32; 2], Option<Vec<[f64; 2]>>),
    Fitted(Result<IntrinsicsFit, CameraCalibError>),
}

/// The worker thread: finds boards and fits, one job at a time.
struct Worker {
    tx: Sender<Job>,
    rx: Receiver<Done>,
}

impl Worker {
    fn start() -> Option<Self> {
        let (tx, jobs) = channel::<Job>();
        let (done, rx) = channel::<Done>();
        std::thread::Builder::new()
            .name("deskrange-chessboard".to_owned())
            .spawn(move || {
                for job in jobs {
                    let out = match job {
                        Job::Find(key, frame, [cols, rows]) => {
                            let gray = frame.gray();
                            let size = [frame.width_px, frame.height_px];
                            let corners = GrayView::new(size[0] as usize, size[1] as usize, &gray)
                                .ok()
                                .and_then(|v| find_chessboard(v, cols, rows).ok());
                            Done::Found(key, size, corners)
                        }
                        Job::Fit(board, views, [w, h]) => Done::Fitted(
                            calibrate(&board, &views, w, h).map_err(CameraCalibError::from),
                        ),
                    };
                    if done.send(out).is_err() {
                        return;
                    }
                }
            })
            .ok()?;
        Some(Self { tx, rx })
    }
}

/// One view taken.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibView {
    /// The frame it came from.
    pub frame: usize,
    /// Its inner corners, raw pixels.
    pub corners: Vec<[f64; 2]>,
}

/// The section's state.
pub struct CameraCalib {
    /// The board's inner corners as typed (`9x6`).
    pub board: String,
    /// One square's side as typed (`25mm`).
    pub square: String,
    /// Find the board on each new frame and take views.
    pub capturing: bool,
    /// How far a new view must be from every view taken (ROS's 0.2).
    pub min_change: f64,
    /// The views taken.
    pub views: Vec<CalibView>,
    /// Their image size.
    pub size: Option<[u32; 2]>,
    /// The last frame looked at and the board found in it (raw pixels).
    pub last: Option<(Key, Option<Vec<[f64; 2]>>)>,
    /// The last fit, over `views` as they were then.
    pub fit: Option<Result<IntrinsicsFit, CameraCalibError>>,
    /// *Use these intrinsics*: the profile it would make and the changed fields.
    pub proposal: Option<Proposal>,
    chooser: ViewChooser,
    worker: Option<Worker>,
    busy: bool,
    fitting: bool,
}

impl Default for CameraCalib {
    fn default() -> Self {
        Self {
            board: "9x6".to_owned(),
            square: "25mm".to_owned(),
            capturing: false,
            min_change: NEW_VIEW_DISTANCE,
            views: Vec::new(),
            size: None,
            last: None,
            fit: None,
            proposal: None,
            chooser: ViewChooser::default(),
            worker: None,
            busy: false,
            fitting: false,
        }
    }
}

impl std::fmt::Debug for CameraCalib {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CameraCalib")
            .field("views", &self.views.len())
            .field("capturing", &self.capturing)
            .finish_non_exhaustive()
    }
}

impl CameraCalib {
    /// The board as typed, or why not.
    pub fn board(&self) -> Result<Board, CameraCalibError> {
        let [cols, rows] = crate::calib::parse_board(&self.board)
            .map_err(|message| CameraCalibError::Board { message })?;
        let square_m = crate::solver::paper::parse_length_m(&self.square)
            .map_err(|message| CameraCalibError::Square { message })?;
        if !(square_m > 0.0) {
            return Err(CameraCalibError::SquareNotPositive { square_m });
        }
        Ok(Board {
            cols,
            rows,
            square_m,
        })
    }

    /// Whether the worker is finding a board or fitting.
    pub fn is_busy(&self) -> bool {
        self.busy || self.fitting
    }

    /// Drop view `i` (the fit no longer matches the views).
    pub fn drop_view(&mut self, i: usize) {
        if i < self.views.len() {
            self.views.remove(i);
            self.chooser.drop_view(i);
            self.fit = None;
            self.proposal = None;
        }
    }

    /// Forget every view.
    pub fn clear(&mut self) {
        self.views.clear();
        self.chooser = ViewChooser::default();
        self.size = None;
        self.fit = None;
        self.proposal = None;
    }

    /// Start a fit over the views on the worker.
    pub fn start_fit(&mut self) -> Result<(), CameraCalibError> {
        let board = self.board()?;
        let size = self.size.ok_or(CameraCalibError::NoViews)?;
        let worker = self.worker.as_ref().ok_or(CameraCalibError::NoFinder)?;
        let views = self.views.iter().map(|v| v.corners.clone()).collect();
        worker
            .tx
            .send(Job::Fit(board, views, size))
            .map_err(|_| CameraCalibError::FinderStopped)?;
        self.fitting = true;
        Ok(())
    }

    fn take(&mut self, done: Done, still_anyway: bool) {
        match done {
            Done::Found(key, size, corners) => {
                self.busy = false;
                let Ok(board) = self.board() else {
                    return;
                };
                match &corners {
                    Some(c) if self.size.is_none_or(|s| s == size) => {
                        if self
                            .chooser
                            .offer(
                                c,
                                [board.cols, board.rows],
                                size,
                                self.min_change,
                                still_anyway,
                            )
                            .is_some()
                        {
                            self.size = Some(size);
                            self.views.push(CalibView {
                                frame: key.0,
                                corners: c.clone(),
                            });
                            self.fit = None;
                            self.proposal = None;
                        }
                    }
                    Some(_) => {}
                    None => self.chooser.missed(),
                }
                self.last = Some((key, corners));
            }
            Done::Fitted(fit) => {
                self.fitting = false;
                self.fit = Some(fit);
            }
        }
    }
}

impl App {
    /// Each frame: collect the worker's answers, and hand it the frame on screen when it is new.
    pub(super) fn feed_camera_calib(&mut self) {
        if !self.work.camera_calib.capturing && !self.work.camera_calib.fitting {
            return;
        }
        // A paused frame does not move: it counts as still.
        let still_anyway = self.work.live.is_none() && !self.work.playback.playing;
        let calib = &mut self.work.camera_calib;
        if calib.worker.is_none() {
            calib.worker = Worker::start();
        }
        let answers: Vec<Done> = calib
            .worker
            .as_ref()
            .map(|w| w.rx.try_iter().collect())
            .unwrap_or_default();
        for done in answers {
            calib.take(done, still_anyway);
        }
        let key = self.shown_key();
        let calib = &mut self.work.camera_calib;
        if !calib.capturing || calib.busy || key.is_none() {
            return;
        }
        if calib.last.as_ref().map(|(k, _)| Some(*k)) == Some(key) {
            return;
        }
        let (Some(key), Some(frame), Ok(board)) =
            (key, self.work.playback.shown.clone(), calib.board())
        else {
            return;
        };
        if let Some(w) = &calib.worker
            && w.tx
                .send(Job::Find(key, frame, [board.cols, board.rows]))
                .is_ok()
        {
            calib.busy = true;
            calib.last = Some((key, None));
        }
    }

    /// *Use these intrinsics*: the profile with the fit's `[camera]`, and what changes.
    pub fn propose_intrinsics(&mut self) {
        let calib = &self.work.camera_calib;
        let (Some(Ok(fit)), Some(size), Ok(board)) = (&calib.fit, calib.size, calib.board()) else {
            return;
        };
        let before = self.work.eval.profile.clone();
        let mut after = before.clone();
        after.set_camera(crate::calib::camera_section(
            fit,
            &board,
            size,
            calib.views.len(),
        ));
        let diff = crate::ui::profile_diff(&before, &after);
        self.work.camera_calib.proposal = Some((after, diff));
    }

    /// *Apply to the profile*: the proposed `[camera]` into the form.
    pub fn apply_intrinsics(&mut self) {
        if let Some((after, _)) = self.work.camera_calib.proposal.take() {
            self.set_form(crate::ui::form::ProfileForm::from_profile(&after));
            self.message(
                crate::ui::Level::Info,
                "intrinsics from the chessboard applied to the profile",
            );
        }
    }
}

/// The corners found on the frame on screen, joined row by row.
pub(crate) fn corners_overlay_ui(painter: &egui::Painter, app: &App) {
    let calib = &app.work.camera_calib;
    if !calib.capturing {
        return;
    }
    let Some((key, Some(corners))) = &calib.last else {
        return;
    };
    if app.shown_key() != Some(*key) {
        return;
    }
    let Ok(board) = calib.board() else {
        return;
    };
    let v = &app.work.view;
    let taken = calib.views.last().is_some_and(|t| &t.corners == corners);
    let colour = if taken { theme::DESK } else { theme::MARKER };
    for row in corners.chunks(board.cols) {
        let pts: Vec<egui::Pos2> = row.iter().map(|p| v.screen_from_image(*p)).collect();
        painter.add(egui::Shape::line(
            pts.clone(),
            egui::Stroke::new(theme::THIN_STROKE_WIDTH, colour),
        ));
        for p in pts {
            painter.circle_stroke(
                p,
                theme::CONTACT_RADIUS,
                egui::Stroke::new(theme::THIN_STROKE_WIDTH, colour),
            );
        }
    }
}

/// The *Calibrate camera* section.
pub fn camera_calib_section_ui(ui: &mut Ui, app: &mut App) {
    egui::CollapsingHeader::new("Calibrate camera (chessboard)").show(ui, |ui| {
        let calib = &mut app.work.camera_calib;
        ui.horizontal(|ui| {
            ui.label("Inner corners");
            ui.add(egui::TextEdit::singleline(&mut calib.board).desired_width(50.0));
            ui.label("square");
            ui.add(egui::TextEdit::singleline(&mut calib.square).desired_width(60.0));
        });
        if let Err(e) = calib.board() {
            ui.colored_label(theme::RED, e.to_string());
        }
        ui.checkbox(
            &mut calib.capturing,
            "Find the board and take views when it is still and new",
        );
        ui.add(
            egui::Slider::new(&mut calib.min_change, 0.0..=0.5)
                .text("new view: change ≥")
                .fixed_decimals(2),
        );
        if calib.capturing {
            let text = match &calib.last {
                Some((_, Some(c))) => format!("board found: {} corners", c.len()),
                Some((_, None)) if calib.busy => "looking…".to_owned(),
                Some((_, None)) => "no whole board in this frame".to_owned(),
                None => "waiting for a frame".to_owned(),
            };
            ui.label(text);
        }
        let cover = calib.chooser.coverage();
        for (name, value) in ["X", "Y", "Size", "Skew"].iter().zip(cover) {
            ui.add(
                egui::ProgressBar::new(value.clamp(0.0, 1.0) as f32)
                    .text(format!("{name} {value:.2}"))
                    .desired_height(12.0),
            );
        }
        views_ui(ui, app);
    });
}

fn views_ui(ui: &mut Ui, app: &mut App) {
    let calib = &mut app.work.camera_calib;
    let per_view = match &calib.fit {
        Some(Ok(fit)) => fit.per_view_rms_px.clone(),
        _ => Vec::new(),
    };
    let worst = per_view
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map(|(i, _)| i);
    let mut dropped = None;
    for (i, v) in calib.views.iter().enumerate() {
        ui.horizontal(|ui| {
            let rms = per_view
                .get(i)
                .map_or_else(|| "—".to_owned(), |r| format!("{r:.3} px"));
            let text = format!("view {}: frame {}, {rms}", i + 1, v.frame);
            if Some(i) == worst && per_view.len() > 1 {
                ui.colored_label(theme::AIR, format!("{text} (worst)"));
            } else {
                ui.label(text);
            }
            if ui.small_button("Drop").clicked() {
                dropped = Some(i);
            }
        });
    }
    if let Some(i) = dropped {
        calib.drop_view(i);
    }
    ui.horizontal(|ui| {
        let n = calib.views.len();
        if ui
            .add_enabled(
                n >= 3 && !calib.fitting,
                egui::Button::new(format!("Calibrate ({n} views)")),
            )
            .clicked()
            && let Err(e) = calib.start_fit()
        {
            calib.fit = Some(Err(e));
        }
        if ui
            .add_enabled(n > 0, egui::Button::new("Clear views"))
            .clicked()
        {
            calib.clear();
        }
    });
    if calib.fitting {
        ui.label("calibrating…");
    }
    match &calib.fit {
        Some(Ok(fit)) => {
            let s = &fit.sigma;
            ui.monospace(format!(
                "fx {:.2} ± {:.2}  fy {:.2} ± {:.2}\ncx {:.2} ± {:.2}  cy {:.2} ± {:.2}\nRMS {:.3} px over {} views",
                fit.fx_px, s.fx_px, fit.fy_px, s.fy_px, fit.cx_px, s.cx_px, fit.cy_px, s.cy_px,
                fit.rms_px, per_view.len()
            ));
            if ui.button("Use these intrinsics…").clicked() {
                app.propose_intrinsics();
            }
        }
        Some(Err(e)) => {
            ui.colored_label(theme::RED, e.to_string());
        }
        None => {}
    }
    proposal_ui(ui, app);
}

fn proposal_ui(ui: &mut Ui, app: &mut App) {
    let Some((_, diff)) = app.work.camera_calib.proposal.clone() else {
        return;
    };
    ui.label("The profile would change:");
    egui::Grid::new("intrinsics-diff")
        .striped(true)
        .show(ui, |ui| {
            for (field, old, new) in &diff {
                ui.monospace(field);
                ui.monospace(old);
                ui.monospace(new);
                ui.end_row();
            }
        });
    ui.horizontal(|ui| {
        if ui.button("Apply to the profile").clicked() {
            app.apply_intrinsics();
        }
        if ui.button("Cancel").clicked() {
            app.work.camera_calib.proposal = None;
        }
    });
}

#[cfg(test)]
#[path = "camera_calib_tests.rs"]
mod tests;
