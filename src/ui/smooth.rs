//! *View › Smoothed tracks*: the solver's Kalman filter and motion-end predictor (`--smooth`) run
//! over the open sequence, frame by frame in order, and drawn on the image: each track's filtered
//! point (a ring) and, while it moves, where its reach is predicted to end (a cross with its
//! 1σ ellipse on the table, and in how many seconds).

use egui::{Painter, Stroke};

use crate::formats::{FrameRecord, ResultRecord};
use crate::solver::smooth::SmoothConfig;
use crate::solver::{Calibration, Solver};
use crate::ui::table_grid::pixel_of;
use crate::ui::{App, theme};

/// The smallest σ circle drawn, metres (so a confident end still shows a ring).
const MIN_DRAWN_SIGMA_M: f64 = 0.005;

/// One detection's smoothed row: what the overlay draws.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmoothedPoint {
    /// The filtered point, World metres.
    pub point_in_world_m: [f64; 3],
    /// Its σ, metres.
    pub sigma_m: f64,
    /// The predicted end of the motion, World metres, and its time, seconds.
    pub motion_end: Option<([f64; 3], f64)>,
    /// The end point's σ, metres.
    pub motion_end_sigma_m: f64,
    /// The frame's time, seconds.
    pub time_s: f64,
}

/// Every frame's smoothed rows, in detection order (`None`: no filtered point for it).
pub type Smoothed = Vec<Vec<Option<SmoothedPoint>>>;

fn point_of(row: &ResultRecord, time_s: f64) -> Option<SmoothedPoint> {
    let point_in_world_m = row.filtered_point_in_world_m?;
    Some(SmoothedPoint {
        point_in_world_m,
        sigma_m: row.sigma_filtered_m.unwrap_or(0.0),
        motion_end: row.motion_end_in_world_m.zip(row.motion_end_time_s),
        motion_end_sigma_m: row.sigma_motion_end_m.unwrap_or(0.0),
        time_s,
    })
}

/// Run the filter over `frames` in order (`fps` gives the time of a frame without `time_s`).
pub fn smooth_frames(calibration: &Calibration, frames: &[FrameRecord], fps: f64) -> Smoothed {
    let mut solver = Solver::new(calibration.clone()).with_smoothing(SmoothConfig::default(), fps);
    frames
        .iter()
        .map(|f| {
            let t = f
                .time_s
                .unwrap_or_else(|| if fps > 0.0 { f.frame as f64 / fps } else { 0.0 });
            crate::formats::solve_record(&mut solver, f)
                .iter()
                .map(|row| point_of(row, t))
                .collect()
        })
        .collect()
}

/// Draw the filtered points and predicted ends of the frame on screen.
pub(crate) fn smoothed_overlay_ui(painter: &Painter, app: &App, record_index: usize) {
    let Ok(cal) = &app.work.eval.calibration else {
        return;
    };
    let Some(rows) = app.work.smoothed.get(record_index) else {
        return;
    };
    let v = &app.work.view;
    let ring = Stroke::new(theme::THIN_STROKE_WIDTH * 2.0, theme::SMOOTHED);
    for s in rows.iter().flatten() {
        if let Some(px) = pixel_of(cal, s.point_in_world_m) {
            painter.circle_stroke(v.screen_from_image(px), theme::CONTACT_RADIUS * 2.0, ring);
        }
        let Some((end, end_time_s)) = s.motion_end else {
            continue;
        };
        let Some(px) = pixel_of(cal, end) else {
            continue;
        };
        let centre = v.screen_from_image(px);
        let arm = theme::CONTACT_RADIUS * 2.5;
        let cross = Stroke::new(theme::BOX_STROKE_WIDTH, theme::MOTION_END);
        painter.line_segment(
            [centre - egui::vec2(arm, arm), centre + egui::vec2(arm, arm)],
            cross,
        );
        painter.line_segment(
            [
                centre - egui::vec2(arm, -arm),
                centre + egui::vec2(arm, -arm),
            ],
            cross,
        );
        // The 1σ circle on the table around the end point, as the camera sees it.
        let outline: Vec<egui::Pos2> = (0..=32)
            .filter_map(|i| {
                let a = f64::from(i) / 32.0 * std::f64::consts::TAU;
                let r = s.motion_end_sigma_m.max(MIN_DRAWN_SIGMA_M);
                let q = [end[0] + r * a.cos(), end[1] + r * a.sin(), end[2]];
                pixel_of(cal, q).map(|p| v.screen_from_image(p))
            })
            .collect();
        painter.add(egui::Shape::line(
            outline,
            Stroke::new(theme::THIN_STROKE_WIDTH, theme::MOTION_END),
        ));
        painter.text(
            centre + egui::vec2(arm + 2.0, -arm),
            egui::Align2::LEFT_BOTTOM,
            format!("ends in {:.2} s", (end_time_s - s.time_s).max(0.0)),
            egui::FontId::proportional(theme::LABEL_FONT_SIZE),
            theme::MOTION_END,
        );
    }
}

impl App {
    /// Re-run the filter when the toggle, the profile or the detections changed.
    pub(super) fn refresh_smoothed(&mut self) {
        let key = (
            self.state.overlay.smooth,
            self.work.eval.profile.clone(),
            self.work.solved.detections_version,
        );
        if self.work.smoothed_for.as_ref() == Some(&key) {
            return;
        }
        self.work.smoothed = match (&self.work.eval.calibration, self.state.overlay.smooth) {
            (Ok(cal), true) => smooth_frames(cal, &self.work.detections, self.state.playback_fps),
            _ => Vec::new(),
        };
        self.work.hand_states = match &self.work.eval.calibration {
            Ok(cal) => {
                crate::ui::hands::hand_states(cal, &self.work.detections, self.state.playback_fps)
            }
            Err(_) => Vec::new(),
        };
        self.work.smoothed_for = Some(key);
    }
}
