//! *View › Table grid*: the table plane the profile defines, drawn on the image as a 10 cm grid
//! (the same grid Rerun shows in 3D), so an operator sees at a glance whether the calibrated plane
//! lies on the real table: after *Find the tag*, after a sheet, after typing H and θ. With
//! `[robot]`, the grid's lines are those of constant robot x and y, and the robot base's x, y, z
//! axes (15 cm, red, green, blue) are drawn where the registration puts them.

use egui::{Painter, Stroke};

use crate::rerun_log::Scene;
use crate::solver::{Calibration, Profile};
use crate::ui::{App, theme};

/// Points per grid line when it is drawn through the lens (straight lines on the table bend).
const SAMPLES_PER_LINE: usize = 24;

/// The raw pixel of a World point, when the profile has intrinsics and the point is in front.
pub fn pixel_of(calibration: &Calibration, p: [f64; 3]) -> Option<[f64; 2]> {
    let k = calibration.intrinsics()?;
    let c = calibration.world_from_camera().inverse_transform_point(p);
    (c[2] > 0.0).then(|| k.project_to_raw_px(c)).flatten()
}

/// The segments `a → b` (output-frame metres) as raw-pixel polylines, each split where it leaves
/// the image's front; far outside the image the lens model no longer holds (a polynomial folds
/// back), so the lines stop a quarter of the image beyond its edges.
fn polylines(calibration: &Calibration, segments: &[[[f64; 3]; 2]]) -> Vec<Vec<[f64; 2]>> {
    let Some(k) = calibration.intrinsics() else {
        return Vec::new();
    };
    let (w, h) = (f64::from(k.width_px), f64::from(k.height_px));
    let near_image = |p: &[f64; 2]| {
        (-0.25 * w..=1.25 * w).contains(&p[0]) && (-0.25 * h..=1.25 * h).contains(&p[1])
    };
    let mut out = Vec::new();
    for [a, b] in segments {
        let mut line = Vec::new();
        for i in 0..=SAMPLES_PER_LINE {
            let t = i as f64 / SAMPLES_PER_LINE as f64;
            let p = [
                a[0] + t * (b[0] - a[0]),
                a[1] + t * (b[1] - a[1]),
                a[2] + t * (b[2] - a[2]),
            ];
            match pixel_of(calibration, p).filter(near_image) {
                Some(px) => line.push(px),
                None if line.len() > 1 => out.push(std::mem::take(&mut line)),
                None => line.clear(),
            }
        }
        if line.len() > 1 {
            out.push(line);
        }
    }
    out
}

/// The grid's lines as raw-pixel polylines (each split where it leaves the image's front).
pub fn grid_polylines(calibration: &Calibration) -> Vec<Vec<[f64; 2]>> {
    polylines(
        calibration,
        &Scene::from_calibration(calibration).table_grid_m,
    )
}

/// Length of the robot base's axes drawn, metres: as long as in Rerun.
pub use crate::rerun_log::ROBOT_AXIS_M;

/// With `[robot]`: the robot base's x, y, z axes (each [`ROBOT_AXIS_M`] from its origin) as
/// raw-pixel polylines, the visible parts of each, by axis (0 = x); empty without `[robot]`.
pub fn robot_axes_polylines(calibration: &Calibration) -> Vec<(usize, Vec<[f64; 2]>)> {
    if calibration.robot().is_none() {
        return Vec::new();
    }
    // The output frame is the robot's: its axes start at the origin.
    let l = ROBOT_AXIS_M;
    [[l, 0.0, 0.0], [0.0, l, 0.0], [0.0, 0.0, l]]
        .into_iter()
        .enumerate()
        .flat_map(|(axis, tip)| {
            polylines(calibration, &[[[0.0; 3], tip]])
                .into_iter()
                .map(move |line| (axis, line))
        })
        .collect()
}

impl App {
    /// Recompute the grid when the profile changed (or drop it when the overlay is off).
    pub(super) fn refresh_table_grid(&mut self) {
        if !self.state.overlay.table_grid {
            self.work.table_grid = None;
            return;
        }
        if self
            .work
            .table_grid
            .as_ref()
            .is_some_and(|(p, _, _)| p == &self.work.eval.profile)
        {
            return;
        }
        let (lines, axes) = match &self.work.eval.calibration {
            Ok(cal) => (grid_polylines(cal), robot_axes_polylines(cal)),
            Err(_) => (Vec::new(), Vec::new()),
        };
        self.work.table_grid = Some((self.work.eval.profile.clone(), lines, axes));
    }
}

/// Draw the grid.
pub(crate) fn table_grid_overlay_ui(painter: &Painter, app: &App) {
    let Some((_, lines, axes)) = &app.work.table_grid else {
        return;
    };
    let v = &app.work.view;
    let stroke = Stroke::new(theme::THIN_STROKE_WIDTH, theme::TABLE_GRID);
    for line in lines {
        let pts: Vec<egui::Pos2> = line.iter().map(|p| v.screen_from_image(*p)).collect();
        painter.add(egui::Shape::line(pts, stroke));
    }
    let colours = crate::rerun_log::AXIS_RGB.map(|[r, g, b]| egui::Color32::from_rgb(r, g, b));
    for (axis, line) in axes {
        let colour = colours.get(*axis).copied().unwrap_or(theme::TABLE_GRID);
        let pts: Vec<egui::Pos2> = line.iter().map(|p| v.screen_from_image(*p)).collect();
        painter.add(egui::Shape::line(pts, Stroke::new(3.0, colour)));
    }
}

/// The profile a grid was made for, its lines, and (with `[robot]`) the robot base's axes by
/// axis.
pub type TableGrid = (Profile, Vec<Vec<[f64; 2]>>, Vec<(usize, Vec<[f64; 2]>)>);
