//! The static part of a recording (camera, table grid, marker) from a calibration.

use crate::solver::calibration::RigidTransform;
use crate::solver::vec3;
use crate::solver::{Calibration, Intrinsics};

/// Grid spacing of `world/table`, metres.
const GRID_STEP_M: f64 = 0.1;
/// How far the table grid reaches from the camera foot at most, metres.
const GRID_REACH_M: f64 = 3.0;

/// The static part of the scene: camera, table, marker — from a calibration, in the frame of the
/// results' points (the World frame, or with `[robot]` the robot's base frame).
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// The camera's pose in the results' frame (`Calibration::world_from_camera`).
    pub world_from_camera: RigidTransform,
    /// K and the image size, when the profile has them.
    pub intrinsics: Option<Intrinsics>,
    /// The marker's bottom edge in the image, raw pixels (left, right), when clicked.
    pub marker_raw_px: Option<[[f64; 2]; 2]>,
    /// The same edge on the table, metres, in the results' frame.
    pub marker_world_m: Option<[[f64; 3]; 2]>,
    /// Grid lines on the table (`world/table`), metres, in the results' frame.
    pub table_grid_m: Vec<[[f64; 3]; 2]>,
    /// With `[robot]`: the robot base frame's name (the results' frame, whose axes are drawn at
    /// `world/robot_base`) and the table World frame's pose in it (`world/table/axes`).
    pub robot: Option<(String, RigidTransform)>,
}

impl Scene {
    /// The scene of a calibration.
    pub fn from_calibration(calibration: &Calibration) -> Self {
        // The table is z = 0 of the World frame: found there, then moved to the results' frame.
        let table_world_from_camera = *calibration.table_world_from_camera();
        let output_from_table_world = calibration.output_from_table_world();
        let out = |p: [f64; 3]| output_from_table_world.transform_point(p);
        let intrinsics = calibration.intrinsics().copied();
        let ends = calibration.marker().and_then(|m| m.ends_px);
        let marker_raw_px = match (ends, intrinsics) {
            (Some([a, b]), Some(k)) => Some([k.distort_pixel(a), k.distort_pixel(b)]),
            (Some(e), None) => Some(e),
            _ => None,
        };
        let marker_world_m = match (ends, intrinsics) {
            (Some([a, b]), Some(k)) => table_point(&table_world_from_camera, &k, a)
                .zip(table_point(&table_world_from_camera, &k, b))
                .map(|(a, b)| [out(a), out(b)]),
            _ => None,
        };
        let table_grid_m = intrinsics
            .map(|k| {
                table_grid(
                    &table_world_from_camera,
                    &k,
                    calibration.robot().map(|r| &r.robot_from_world),
                )
                .into_iter()
                .map(|[a, b]| [out(a), out(b)])
                .collect()
            })
            .unwrap_or_default();
        Self {
            world_from_camera: *calibration.world_from_camera(),
            intrinsics,
            marker_raw_px,
            marker_world_m,
            table_grid_m,
            robot: calibration
                .robot()
                .map(|r| (r.frame.clone(), r.robot_from_world)),
        }
    }
}

/// The ray through an undistorted pixel, world frame (not normalised).
fn ray_in_world(world_from_camera: &RigidTransform, k: &Intrinsics, px: [f64; 2]) -> [f64; 3] {
    let d = k.back_project(px, 1.0);
    let r = &world_from_camera.rotation;
    [vec3::dot(r[0], d), vec3::dot(r[1], d), vec3::dot(r[2], d)]
}

/// Where the ray through an undistorted pixel meets the table (z = 0), if in front of the camera.
fn table_point(
    world_from_camera: &RigidTransform,
    k: &Intrinsics,
    px: [f64; 2],
) -> Option<[f64; 3]> {
    let c = world_from_camera.translation_m;
    let d = ray_in_world(world_from_camera, k, px);
    if !(d[2] < -1e-9) {
        return None;
    }
    let s = -c[2] / d[2];
    let p = vec3::add(c, vec3::scale(d, s));
    p.iter().all(|v| v.is_finite()).then_some(p)
}

/// Grid lines over the table area the image sees, at most [`GRID_REACH_M`] from the camera foot:
/// lines of constant World x and y, or with `[robot]` (`robot_from_world`) of constant robot x
/// and y where they cross the table (so the grid reads in the robot's coordinates), table World
/// metres.
fn table_grid(
    world_from_camera: &RigidTransform,
    k: &Intrinsics,
    robot_from_world: Option<&RigidTransform>,
) -> Vec<[[f64; 3]; 2]> {
    let c = world_from_camera.translation_m;
    let (w, h) = (f64::from(k.width_px), f64::from(k.height_px));
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    // Sample the image border; where a ray misses the table, take its direction to the reach.
    let n = 16;
    for i in 0..=n {
        let t = f64::from(i) / f64::from(n);
        for px in [[t * w, 0.0], [t * w, h], [0.0, t * h], [w, t * h]] {
            let p = table_point(world_from_camera, k, px).unwrap_or_else(|| {
                let d = ray_in_world(world_from_camera, k, px);
                let flat = vec3::unit([d[0], d[1], 0.0]);
                vec3::add([c[0], c[1], 0.0], vec3::scale(flat, GRID_REACH_M))
            });
            let off = [p[0] - c[0], p[1] - c[1]];
            let r = off[0].hypot(off[1]);
            let s = if r > GRID_REACH_M {
                GRID_REACH_M / r
            } else {
                1.0
            };
            let (x, y) = (c[0] + off[0] * s, c[1] + off[1] * s);
            if x.is_finite() && y.is_finite() {
                xs.push(x);
                ys.push(y);
            }
        }
    }
    let (Some(x0), Some(x1)) = (min(&xs), max(&xs)) else {
        return Vec::new();
    };
    let (Some(y0), Some(y1)) = (min(&ys), max(&ys)) else {
        return Vec::new();
    };
    if let Some(robot) = robot_from_world {
        return robot_grid(robot, [x0, x1, y0, y1]);
    }
    let snap = |v: f64, up: bool| {
        let q = v / GRID_STEP_M;
        (if up { q.ceil() } else { q.floor() }) * GRID_STEP_M
    };
    let (x0, x1, y0, y1) = (
        snap(x0, false),
        snap(x1, true),
        snap(y0, false),
        snap(y1, true),
    );
    let mut lines = Vec::new();
    let steps = |a: f64, b: f64| ((b - a) / GRID_STEP_M).round() as i64;
    for i in 0..=steps(x0, x1) {
        let x = x0 + i as f64 * GRID_STEP_M;
        lines.push([[x, y0, 0.0], [x, y1, 0.0]]);
    }
    for i in 0..=steps(y0, y1) {
        let y = y0 + i as f64 * GRID_STEP_M;
        lines.push([[x0, y, 0.0], [x1, y, 0.0]]);
    }
    lines
}

/// Lines of constant robot x and y (every [`GRID_STEP_M`]) on the table, within the table World
/// rectangle `[x0, x1, y0, y1]`. A robot axis within about 11° of the table's normal crosses
/// the table in lines too dense to read: that family is left out.
fn robot_grid(robot_from_world: &RigidTransform, rect: [f64; 4]) -> Vec<[[f64; 3]; 2]> {
    let [x0, x1, y0, y1] = rect;
    let corners = [[x0, y0], [x1, y0], [x1, y1], [x0, y1]];
    let mut lines = Vec::new();
    for axis in 0..2 {
        let (Some(row), Some(t)) = (
            robot_from_world.rotation.get(axis),
            robot_from_world.translation_m.get(axis),
        ) else {
            continue;
        };
        // robot coordinate = n · (u, v) + t on the table (z = 0).
        let n = [row[0], row[1]];
        if n[0].hypot(n[1]) < 0.2 {
            continue;
        }
        let values: Vec<f64> = corners
            .iter()
            .map(|c| n[0] * c[0] + n[1] * c[1] + t)
            .collect();
        let (Some(lo), Some(hi)) = (min(&values), max(&values)) else {
            continue;
        };
        let first = (lo / GRID_STEP_M).ceil() as i64;
        let last = (hi / GRID_STEP_M).floor() as i64;
        for i in first..=last {
            let c = i as f64 * GRID_STEP_M;
            if let Some([a, b]) = clip_to_rect(n, c - t, rect) {
                lines.push([[a[0], a[1], 0.0], [b[0], b[1], 0.0]]);
            }
        }
    }
    lines
}

/// The part of the line `n · p = d` inside the rectangle `[x0, x1, y0, y1]`, if any.
fn clip_to_rect(n: [f64; 2], d: f64, rect: [f64; 4]) -> Option<[[f64; 2]; 2]> {
    let [x0, x1, y0, y1] = rect;
    let mut hits: Vec<[f64; 2]> = Vec::new();
    for x in [x0, x1] {
        if n[1].abs() > 1e-12 {
            let y = (d - n[0] * x) / n[1];
            if (y0..=y1).contains(&y) {
                hits.push([x, y]);
            }
        }
    }
    for y in [y0, y1] {
        if n[0].abs() > 1e-12 {
            let x = (d - n[1] * y) / n[0];
            if (x0..=x1).contains(&x) {
                hits.push([x, y]);
            }
        }
    }
    // The two hits farthest apart along the line.
    let along = |p: &[f64; 2]| -n[1] * p[0] + n[0] * p[1];
    let a = hits.iter().min_by(|p, q| along(p).total_cmp(&along(q)))?;
    let b = hits.iter().max_by(|p, q| along(p).total_cmp(&along(q)))?;
    ((a[0] - b[0]).hypot(a[1] - b[1]) > 1e-9).then_some([*a, *b])
}

fn min(v: &[f64]) -> Option<f64> {
    v.iter().copied().reduce(f64::min)
}

fn max(v: &[f64]) -> Option<f64> {
    v.iter().copied().reduce(f64::max)
}
