//! `deskrange eval rgbd DIR`: on-desk distance accuracy against a real depth sensor.
//!
//! For each frame (`<frame>/{color.png, depth.png, camera.json}`): the table is found in the
//! sensor's points ([`find_table`]: the flat surface with the largest connected region, its border
//! of mixed pixels left out, refitted by least squares); a virtual marker (W = 0.10 m)
//! and a virtual A4 sheet are placed on that plane in view; the operator's inputs are perturbed the
//! way a tape measure and an inclinometer would (H ± 5 mm, θ ± 1°, marker clicks ± 0.5 px, sheet
//! corners σ 0.3 px); and every table pixel's depth is predicted by each method and compared with
//! the sensor's reading there.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result, bail};
use serde::{Deserialize, Serialize};

use crate::solver::camera::{Distortion, Intrinsics};
use crate::solver::profile::{CameraSection, MarkerSection, WorkspaceSection};
use crate::solver::sheet::{
    MarkerGeometry, estimate_tilt_roll, normal_from_tilt_roll, plane_from_sheet,
    tilt_roll_from_normal,
};
use crate::solver::{Calibration, DistanceModel, PROFILE_SCHEMA, Profile};
use crate::synth::rng::Rng;

use crate::solver::vec3::{V3, add, cross, dot, ray_plane_scale, scale, sub, unit};

/// `camera.json` of a frame.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct FrameCamera {
    /// Width, pixels.
    pub width_px: u32,
    /// Height, pixels.
    pub height_px: u32,
    /// fx.
    pub fx_px: f64,
    /// fy.
    pub fy_px: f64,
    /// cx.
    pub cx_px: f64,
    /// cy.
    pub cy_px: f64,
    /// Metres per depth unit.
    pub depth_unit_m: f64,
}

/// The methods compared.
pub const METHODS: [&str; 4] = [
    "paper (measured H, θ)",
    "paper (estimated θ)",
    "plane (true roll)",
    "sheet (0.3 px)",
];

/// Per-frame results.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrameReport {
    /// `<source>/<frame>`.
    pub frame: String,
    /// Fitted H, metres.
    pub camera_height_m: f64,
    /// Fitted θ, degrees.
    pub tilt_deg: f64,
    /// Fitted φ, degrees.
    pub roll_deg: f64,
    /// Table pixels compared.
    pub table_pixels: usize,
    /// RMS distance of the table's points ([`find_table`]) from the fitted plane, millimetres.
    pub plane_rms_mm: f64,
    /// Per method: median and p95 of |relative depth error|, per cent, and pixels the method
    /// could not solve.
    pub methods: Vec<MethodStats>,
}

/// One method's statistics.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MethodStats {
    /// Name (see [`METHODS`]).
    pub method: String,
    /// Median |error| / depth, per cent.
    pub median_percent: f64,
    /// 95th percentile, per cent.
    pub p95_percent: f64,
    /// Predictions made.
    pub samples: usize,
    /// Pixels it could not solve (above its horizon, bad calibration draw).
    pub failed: usize,
}

/// The whole report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    /// Frames.
    pub frames: Vec<FrameReport>,
    /// All frames pooled.
    pub overall: Vec<MethodStats>,
    /// Perturbation draws per frame.
    pub draws: usize,
    /// Seed.
    pub seed: u64,
}

/// Frame folders under `dir` (any depth ≤ 2 holding `depth.png` and `camera.json`), sorted.
pub fn find_frames(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let has = |p: &Path| p.join("depth.png").is_file() && p.join("camera.json").is_file();
    if has(dir) {
        out.push(dir.to_path_buf());
    }
    for entry in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let p = entry?.path();
        if !p.is_dir() {
            continue;
        }
        if has(&p) {
            out.push(p.clone());
        }
        if let Ok(inner) = std::fs::read_dir(&p) {
            for e in inner.flatten() {
                if e.path().is_dir() && has(&e.path()) {
                    out.push(e.path());
                }
            }
        }
    }
    out.sort();
    if out.is_empty() {
        bail!(
            "{}: no frame folders with depth.png and camera.json",
            dir.display()
        );
    }
    Ok(out)
}

/// Smallest-eigenvalue eigenvector of a symmetric 3×3 matrix (Jacobi rotations).
#[allow(clippy::indexing_slicing, clippy::needless_range_loop)]
fn smallest_eigenvector(mut a: [[f64; 3]; 3]) -> V3 {
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _ in 0..50 {
        let (mut p, mut q, mut big) = (0, 1, 0.0);
        for i in 0..3 {
            for j in i + 1..3 {
                if a[i][j].abs() > big {
                    big = a[i][j].abs();
                    p = i;
                    q = j;
                }
            }
        }
        if big < 1e-18 {
            break;
        }
        let theta = 0.5 * (2.0 * a[p][q]).atan2(a[q][q] - a[p][p]);
        let (s, c) = theta.sin_cos();
        for k in 0..3 {
            let (akp, akq) = (a[k][p], a[k][q]);
            a[k][p] = c * akp - s * akq;
            a[k][q] = s * akp + c * akq;
        }
        for k in 0..3 {
            let (apk, aqk) = (a[p][k], a[q][k]);
            a[p][k] = c * apk - s * aqk;
            a[q][k] = s * apk + c * aqk;
        }
        for row in &mut v {
            let (vkp, vkq) = (row[p], row[q]);
            row[p] = c * vkp - s * vkq;
            row[q] = s * vkp + c * vkq;
        }
    }
    let i = (0..3)
        .min_by(|&x, &y| a[x][x].total_cmp(&a[y][y]))
        .unwrap_or(0);
    [v[0][i], v[1][i], v[2][i]]
}

/// A plane `n·X + h = 0` with `n` pointing at the camera (so `h > 0` is the camera's height).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// Upward unit normal, camera coordinates.
    pub normal: V3,
    /// H, metres.
    pub height_m: f64,
}

fn refit(points: &[V3]) -> Option<Plane> {
    let n = points.len() as f64;
    if points.len() < 3 {
        return None;
    }
    let c = scale(points.iter().fold([0.0; 3], |s, p| add(s, *p)), 1.0 / n);
    let mut cov = [[0.0; 3]; 3];
    for p in points {
        let d = sub(*p, c);
        for (i, row) in cov.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v += d.get(i).copied().unwrap_or(0.0) * d.get(j).copied().unwrap_or(0.0);
            }
        }
    }
    let mut normal = unit(smallest_eigenvector(cov));
    if dot(normal, c) > 0.0 {
        normal = scale(normal, -1.0);
    }
    Some(Plane {
        normal,
        height_m: -dot(normal, c),
    })
}

/// RANSAC for the dominant plane among the points `use_point` admits (1 cm threshold), then
/// least-squares refits narrowing the band; returns the plane and the final band, metres.
fn dominant_plane(
    points: &[V3],
    use_point: &dyn Fn(usize) -> bool,
    rng: &mut Rng,
) -> Option<(Plane, f64)> {
    let candidates: Vec<usize> = (0..points.len()).filter(|&i| use_point(i)).collect();
    if candidates.len() < 100 {
        return None;
    }
    let threshold = 0.01;
    let sample: Vec<usize> = candidates
        .iter()
        .copied()
        .step_by((candidates.len() / 4000).max(1))
        .collect();
    let mut best: Option<(Plane, usize)> = None;
    for _ in 0..400 {
        let pick = |rng: &mut Rng| {
            candidates
                .get((rng.next_u64() % candidates.len() as u64) as usize)
                .and_then(|&i| points.get(i))
        };
        let (a, b, c) = (pick(rng)?, pick(rng)?, pick(rng)?);
        let n = cross(sub(*b, *a), sub(*c, *a));
        if dot(n, n) < 1e-12 {
            continue;
        }
        let mut n = unit(n);
        if dot(n, *a) > 0.0 {
            n = scale(n, -1.0);
        }
        let plane = Plane {
            normal: n,
            height_m: -dot(n, *a),
        };
        let count = sample
            .iter()
            .filter(|&&i| {
                points
                    .get(i)
                    .is_some_and(|p| (dot(plane.normal, *p) + plane.height_m).abs() < threshold)
            })
            .count();
        if best.is_none_or(|(_, c)| count > c) {
            best = Some((plane, count));
        }
    }
    let (mut plane, _) = best?;
    let mut band = threshold;
    for _ in 0..4 {
        let pts: Vec<V3> = candidates
            .iter()
            .filter_map(|&i| points.get(i).copied())
            .filter(|p| (dot(plane.normal, *p) + plane.height_m).abs() < band)
            .collect();
        plane = refit(&pts)?;
        // Narrow the band to three times the inliers' RMS (never wider than 1 cm): what is left
        // is the table, not the bottom centimetre of the objects on it.
        let rms = (pts
            .iter()
            .map(|p| (dot(plane.normal, *p) + plane.height_m).powi(2))
            .sum::<f64>()
            / pts.len().max(1) as f64)
            .sqrt();
        band = (3.0 * rms).clamp(0.002, threshold);
    }
    Some((plane, band))
}

/// The table in a depth frame: `points` are the sensor's readings on a grid of `grid_w` columns
/// (row-major `cells`, each the index of its point or `None` where the sensor had none).
///
/// The three most dominant planes are found one after another (RANSAC with a 1 cm band, then
/// refits narrowing the band to 3× the inliers' RMS, each plane's 1 cm band removed before the
/// next); each plane's surface is its [`table_region`]; the table is the plane with the largest
/// surface, refitted to it. The largest connected surface rather than the most inliers: a carpet
/// seen around a low table has more points in the table's band than the cluttered table top, but
/// in pieces.
pub fn find_table(
    points: &[V3],
    cells: &[Option<usize>],
    grid_w: usize,
    rng: &mut Rng,
) -> Option<(Plane, Vec<usize>)> {
    let mut taken = vec![false; points.len()];
    let mut best: Option<(Plane, Vec<usize>)> = None;
    for _ in 0..3 {
        let free = |i: usize| !taken.get(i).copied().unwrap_or(true);
        let Some((plane, band)) = dominant_plane(points, &free, rng) else {
            break;
        };
        let distance = |p: &V3| (dot(plane.normal, *p) + plane.height_m).abs();
        let inliers: Vec<usize> = (0..points.len())
            .filter(|&i| points.get(i).is_some_and(|p| distance(p) < band))
            .collect();
        let region = table_region(cells, grid_w, &inliers);
        if region.len() >= 100 && best.as_ref().is_none_or(|(_, r)| region.len() > r.len()) {
            let surface: Vec<V3> = region
                .iter()
                .filter_map(|&i| points.get(i).copied())
                .collect();
            if let Some(fitted) = refit(&surface) {
                best = Some((fitted, region));
            }
        }
        for (i, t) in taken.iter_mut().enumerate() {
            if points.get(i).is_some_and(|p| distance(p) < 0.01) {
                *t = true;
            }
        }
    }
    best
}

/// The table itself among a plane's inliers, on a grid of `grid_w` columns (row-major `cells`, each
/// the index of its point or `None` where the sensor had no reading): the largest 4-connected
/// region of inlier cells, less every cell with a neighbour (8-neighbourhood) outside that region.
///
/// The plane's band also takes in other surfaces at the table's height (a chair's seat behind the
/// table, a shelf) and the mixed pixels along depth edges (an object's rim, the table's own edge),
/// whose readings lie between two surfaces; neither is the table, and both would be charged to the
/// methods as error.
pub fn table_region(cells: &[Option<usize>], grid_w: usize, inliers: &[usize]) -> Vec<usize> {
    if grid_w == 0 || cells.is_empty() {
        return Vec::new();
    }
    let grid_h = cells.len() / grid_w;
    let max_point = cells.iter().flatten().max().map_or(0, |m| m + 1);
    let mut is_inlier = vec![false; max_point];
    for &i in inliers {
        if let Some(f) = is_inlier.get_mut(i) {
            *f = true;
        }
    }
    let on = |c: usize| {
        cells
            .get(c)
            .copied()
            .flatten()
            .is_some_and(|i| is_inlier.get(i).copied().unwrap_or(false))
    };
    // Label the 4-connected regions, keep the largest.
    let mut label = vec![0u32; grid_w * grid_h];
    let (mut best, mut best_size, mut next) = (0u32, 0usize, 0u32);
    let mut stack = Vec::new();
    for start in 0..grid_w * grid_h {
        if !on(start) || label.get(start).copied().unwrap_or(1) != 0 {
            continue;
        }
        next += 1;
        let mut size = 0;
        stack.push(start);
        if let Some(l) = label.get_mut(start) {
            *l = next;
        }
        while let Some(c) = stack.pop() {
            size += 1;
            let (x, y) = (c % grid_w, c / grid_w);
            let neighbours = [
                (x > 0).then(|| c - 1),
                (x + 1 < grid_w).then_some(c + 1),
                (y > 0).then(|| c - grid_w),
                (y + 1 < grid_h).then_some(c + grid_w),
            ];
            for n in neighbours.into_iter().flatten() {
                if on(n) && label.get(n).copied() == Some(0) {
                    if let Some(l) = label.get_mut(n) {
                        *l = next;
                    }
                    stack.push(n);
                }
            }
        }
        if size > best_size {
            (best, best_size) = (next, size);
        }
    }
    if best == 0 {
        return Vec::new();
    }
    let inside = |x: isize, y: isize| {
        x >= 0
            && y >= 0
            && (x as usize) < grid_w
            && (y as usize) < grid_h
            && label.get(y as usize * grid_w + x as usize).copied() == Some(best)
    };
    (0..grid_w * grid_h)
        .filter(|&c| {
            let (x, y) = ((c % grid_w) as isize, (c / grid_w) as isize);
            (-1..=1).all(|dy| (-1..=1).all(|dx| inside(x + dx, y + dy)))
        })
        .filter_map(|c| cells.get(c).copied().flatten())
        .collect()
}

/// The `q` quantile of sorted values (nearest rank; NaN when empty).
pub(crate) fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let at = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted.get(at).copied().unwrap_or(f64::NAN)
}

fn stats(method: &str, mut errors: Vec<f64>, failed: usize) -> MethodStats {
    errors.sort_by(f64::total_cmp);
    MethodStats {
        method: method.to_owned(),
        median_percent: 100.0 * percentile(&errors, 0.5),
        p95_percent: 100.0 * percentile(&errors, 0.95),
        samples: errors.len(),
        failed,
    }
}

fn camera_section(c: &FrameCamera) -> CameraSection {
    CameraSection {
        width_px: c.width_px,
        height_px: c.height_px,
        fx_px: c.fx_px,
        fy_px: c.fy_px,
        cx_px: c.cx_px,
        cy_px: c.cy_px,
        distortion: None,
    }
}

fn marker_profile(
    c: &FrameCamera,
    h: f64,
    tilt_deg: f64,
    w: f64,
    l: f64,
    ends: [[f64; 2]; 2],
    plane: Option<(f64, DistanceModel)>,
) -> Profile {
    Profile {
        schema: Some(PROFILE_SCHEMA.to_owned()),
        name: None,
        camera: Some(camera_section(c)),
        workspace: Some(WorkspaceSection {
            camera_height_m: h,
            camera_tilt_deg: tilt_deg,
            marker_width_m: w,
            marker_distance_m: l,
            camera_offset_m: 0.0,
            camera_roll_deg: plane.map(|p| p.0),
            model: plane.map(|p| p.1),
        }),
        marker: Some(MarkerSection {
            left_px: Some(ends[0]),
            right_px: Some(ends[1]),
            width_px: None,
            bottom_v_px: None,
        }),
        world_from_camera: None,
        uncertainty: None,
        sheet: None,
    }
}

/// Per method: the |relative errors| of every prediction, and a subsample of
/// `[u, v, sensor depth m, signed relative error]` for the plots.
pub type FrameSamples = (Vec<Vec<f64>>, Vec<Vec<[f64; 4]>>);

/// Plot samples kept per method and frame.
const PLOT_SAMPLES: usize = 3000;

/// Evaluate one frame folder.
///
/// # Errors
/// Unreadable files, or no table plane found.
pub fn eval_frame(
    dir: &Path,
    name: &str,
    draws: usize,
    seed: u64,
) -> Result<(FrameReport, FrameSamples)> {
    let camera: FrameCamera = serde_json::from_str(
        &std::fs::read_to_string(dir.join("camera.json"))
            .with_context(|| format!("reading {}/camera.json", dir.display()))?,
    )
    .with_context(|| format!("{}/camera.json", dir.display()))?;
    let depth = image::open(dir.join("depth.png"))
        .with_context(|| format!("reading {}/depth.png", dir.display()))?
        .to_luma16();
    if (depth.width(), depth.height()) != (camera.width_px, camera.height_px) {
        bail!(
            "{}: depth.png is {}×{}, camera.json says {}×{}",
            dir.display(),
            depth.width(),
            depth.height(),
            camera.width_px,
            camera.height_px
        );
    }
    let k = Intrinsics {
        width_px: camera.width_px,
        height_px: camera.height_px,
        fx_px: camera.fx_px,
        fy_px: camera.fy_px,
        cx_px: camera.cx_px,
        cy_px: camera.cy_px,
        distortion: Distortion::default(),
    };
    let ray = |u: f64, v: f64| k.back_project([u, v], 1.0);
    let mut pixels: Vec<([f64; 2], f64)> = Vec::new();
    let mut points = Vec::new();
    // Every second pixel each way; `cells` maps that grid to the points.
    let grid_w = camera.width_px.div_ceil(2) as usize;
    let mut cells = vec![None; grid_w * camera.height_px.div_ceil(2) as usize];
    for (u, v, p) in depth.enumerate_pixels() {
        if u % 2 != 0 || v % 2 != 0 || p.0[0] == 0 {
            continue;
        }
        if let Some(c) = cells.get_mut((v / 2) as usize * grid_w + (u / 2) as usize) {
            *c = Some(points.len());
        }
        let d = f64::from(p.0[0]) * camera.depth_unit_m;
        let (uf, vf) = (f64::from(u), f64::from(v));
        pixels.push(([uf, vf], d));
        points.push(scale(ray(uf, vf), d));
    }
    let mut rng = Rng::new(seed);
    let (plane, inliers) = find_table(&points, &cells, grid_w, &mut rng)
        .with_context(|| format!("{}: no table plane in the depth", dir.display()))?;
    let rms = (inliers
        .iter()
        .filter_map(|&i| points.get(i))
        .map(|p| (dot(plane.normal, *p) + plane.height_m).powi(2))
        .sum::<f64>()
        / inliers.len().max(1) as f64)
        .sqrt();
    let (tilt, roll) = tilt_roll_from_normal(plane.normal);
    let n = plane.normal;
    let h = plane.height_m;
    // The camera's heading on the table, and "right" across it (towards +x in the image).
    let f = unit(sub([0.0, 0.0, 1.0], scale(n, n[2])));
    let mut across = unit(cross(n, f));
    if across[0] < 0.0 {
        across = scale(across, -1.0);
    }
    let foot = scale(n, -h);
    let hit = |px: [f64; 2]| -> Option<V3> {
        let r = ray(px[0], px[1]);
        ray_plane_scale(r, n, h).map(|t| scale(r, t))
    };
    let project = |p: V3| {
        [
            k.fx_px * p[0] / p[2] + k.cx_px,
            k.fy_px * p[1] / p[2] + k.cy_px,
        ]
    };
    let (w, hgt) = (f64::from(camera.width_px), f64::from(camera.height_px));
    let inside = |p: [f64; 2]| p[0] >= 2.0 && p[1] >= 2.0 && p[0] <= w - 3.0 && p[1] <= hgt - 3.0;
    // The table point seen lowest in the middle of the image that holds the marker and the sheet.
    let centre_px = |rows: &[f64]| -> Option<V3> {
        [0.5, 0.35, 0.65, 0.25, 0.75].iter().find_map(|&fx| {
            rows.iter().find_map(|&fy| {
                let p = hit([fx * w, fy * hgt])?;
                // Table all around the spot (not an object, not a hole in the depth).
                let near = inliers
                    .iter()
                    .filter(|&&i| {
                        points
                            .get(i)
                            .is_some_and(|q| dot(sub(*q, p), sub(*q, p)) < 0.06 * 0.06)
                    })
                    .count();
                (near >= 40).then_some(p)
            })
        })
    };
    let marker_w = 0.10;
    let marker_mid =
        centre_px(&[0.75, 0.7, 0.65, 0.6, 0.55, 0.5, 0.8, 0.45, 0.4]).with_context(|| {
            format!(
                "{}: no table in the lower middle of the image for the virtual marker",
                dir.display()
            )
        })?;
    let marker_ends = [
        sub(marker_mid, scale(across, 0.5 * marker_w)),
        add(marker_mid, scale(across, 0.5 * marker_w)),
    ]
    .map(project);
    if !marker_ends.iter().all(|p| inside(*p)) {
        bail!(
            "{}: the virtual marker falls outside the image",
            dir.display()
        );
    }
    let l_prime = dot(f, sub(marker_mid, foot));
    let sheet_centre = centre_px(&[0.6, 0.55, 0.65, 0.5, 0.7, 0.45]).unwrap_or(marker_mid);
    let (sw, sd) = (0.297, 0.210);
    let corner = |a: f64, b: f64| {
        project(add(
            sheet_centre,
            add(scale(across, a * 0.5 * sw), scale(f, b * 0.5 * sd)),
        ))
    };
    let sheet = [
        corner(-1.0, -1.0),
        corner(1.0, -1.0),
        corner(1.0, 1.0),
        corner(-1.0, 1.0),
    ];

    // The table pixels to predict (at most ~20 000).
    let table: Vec<([f64; 2], f64)> = {
        let step = (inliers.len() / 20_000).max(1);
        inliers
            .iter()
            .step_by(step)
            .filter_map(|&i| pixels.get(i).copied())
            .collect()
    };
    let mut errors: Vec<Vec<f64>> = vec![Vec::new(); METHODS.len()];
    let mut signed: Vec<Vec<[f64; 4]>> = vec![Vec::new(); METHODS.len()];
    let mut failed = vec![0usize; METHODS.len()];
    let mut record = |m: usize, depth: Option<f64>, px: [f64; 2], truth: f64| match depth {
        Some(d) if d.is_finite() && d > 0.0 => {
            if let (Some(e), Some(s)) = (errors.get_mut(m), signed.get_mut(m)) {
                e.push((d - truth).abs() / truth);
                s.push([px[0], px[1], truth, (d - truth) / truth]);
            }
        }
        _ => {
            if let Some(f) = failed.get_mut(m) {
                *f += 1;
            }
        }
    };
    // The plane model with the true plane: no draws needed.
    for (px, truth) in &table {
        record(2, ray_plane_scale(ray(px[0], px[1]), n, h), *px, *truth);
    }
    let eq7 = |cal: &Calibration, px: [f64; 2]| -> Option<f64> {
        let m = cal
            .measure_box([px[0] - 0.5, px[1] - 1.0, px[0] + 0.5, px[1]])
            .ok()?;
        cal.depth_on_table(&m).ok().map(|r| r.depth_m)
    };
    for _ in 0..draws {
        let h_meas = h + rng.range(-0.005, 0.005);
        let tilt_meas = tilt.to_degrees() + rng.range(-1.0, 1.0);
        let clicks = marker_ends.map(|[u, v]| [u + rng.range(-0.5, 0.5), v + rng.range(-0.5, 0.5)]);
        // The paper's method with the measured inputs (no roll: the paper has none).
        let paper = Calibration::from_profile(&marker_profile(
            &camera, h_meas, tilt_meas, marker_w, l_prime, clicks, None,
        ))
        .ok();
        // The same with θ estimated from the marker (K, H, W, L′ known; roll taken as 0).
        let geometry = MarkerGeometry {
            ends_px: clicks,
            width_m: marker_w,
            forward_m: l_prime,
            camera_height_m: h_meas,
        };
        let estimated = estimate_tilt_roll(&k, &geometry, tilt_meas.to_radians(), Some(0.0))
            .ok()
            .and_then(|(t, _, _)| {
                Calibration::from_profile(&marker_profile(
                    &camera,
                    h_meas,
                    t.to_degrees(),
                    marker_w,
                    l_prime,
                    clicks,
                    None,
                ))
                .ok()
            });
        // Sheet calibration with 0.3 px corner noise.
        let noisy = sheet.map(|[u, v]| [u + 0.3 * rng.gaussian(), v + 0.3 * rng.gaussian()]);
        let sheet_plane = plane_from_sheet(&k, noisy, sw, sd).ok().map(|p| {
            (
                normal_from_tilt_roll(p.tilt_rad, p.roll_rad),
                p.camera_height_m,
            )
        });
        for (px, truth) in &table {
            record(0, paper.as_ref().and_then(|c| eq7(c, *px)), *px, *truth);
            record(1, estimated.as_ref().and_then(|c| eq7(c, *px)), *px, *truth);
            let r = ray(px[0], px[1]);
            record(
                3,
                sheet_plane.and_then(|(sn, sh)| ray_plane_scale(r, sn, sh)),
                *px,
                *truth,
            );
        }
    }
    let methods = METHODS
        .iter()
        .enumerate()
        .map(|(i, m)| {
            stats(
                m,
                errors.get(i).cloned().unwrap_or_default(),
                failed.get(i).copied().unwrap_or(0),
            )
        })
        .collect();
    Ok((
        FrameReport {
            frame: name.to_owned(),
            camera_height_m: h,
            tilt_deg: tilt.to_degrees(),
            roll_deg: roll.to_degrees(),
            table_pixels: table.len(),
            plane_rms_mm: 1e3 * rms,
            methods,
        },
        (
            errors,
            signed
                .into_iter()
                .map(|v| {
                    let step = (v.len() / PLOT_SAMPLES).max(1);
                    v.into_iter().step_by(step).collect()
                })
                .collect(),
        ),
    ))
}

/// A method's `median / p95` table cell, `n/a` when it never ran.
fn cell(m: &MethodStats) -> String {
    if m.samples == 0 {
        " n/a |".to_owned()
    } else {
        format!(" {:.2} / {:.2} |", m.median_percent, m.p95_percent)
    }
}

/// The Markdown table of a report.
pub fn markdown(report: &Report) -> String {
    let mut out = String::new();
    out.push_str("| frame | H m | θ° | φ° | table px | plane rms mm |");
    for m in METHODS {
        out.push_str(&format!(" {m} median / p95 % |"));
    }
    out.push('\n');
    out.push_str("|---|---|---|---|---|---|");
    for _ in METHODS {
        out.push_str("---|");
    }
    out.push('\n');
    for f in &report.frames {
        out.push_str(&format!(
            "| {} | {:.3} | {:.1} | {:.1} | {} | {:.1} |",
            f.frame, f.camera_height_m, f.tilt_deg, f.roll_deg, f.table_pixels, f.plane_rms_mm
        ));
        for m in &f.methods {
            out.push_str(&cell(m));
        }
        out.push('\n');
    }
    out.push_str("| **all frames** | | | | | |");
    for m in &report.overall {
        out.push_str(&format!(
            " **{:.2} / {:.2}** |",
            m.median_percent, m.p95_percent
        ));
    }
    out.push('\n');
    if report
        .frames
        .iter()
        .any(|f| f.methods.iter().any(|m| m.samples == 0))
    {
        out.push_str(
            "\nn/a: the method could not run on that frame in any draw (the θ estimate, which \
             takes the roll as 0 as the paper does, refuses a marker skewed by a large roll).\n",
        );
    }
    out
}

/// The three plots (signed error against image row, column and sensor depth), as PNG files in
/// `out`; returns the Markdown that shows them with a legend.
///
/// # Errors
/// A write error.
pub fn write_plots(out: &Path, samples: &[Vec<[f64; 4]>], size_px: [f64; 2]) -> Result<String> {
    use crate::plot::{PALETTE, Series, scatter};
    let mut md = String::from("\n**Legend:** ");
    for (i, m) in METHODS.iter().enumerate() {
        let c = PALETTE.get(i).copied().unwrap_or([0, 0, 0]);
        md.push_str(&format!("{m}: rgb({}, {}, {}); ", c[0], c[1], c[2]));
    }
    md.push_str("signed relative depth error in per cent, clipped to ±10 % for display.\n\n");
    let max_depth = samples.iter().flatten().map(|s| s[2]).fold(0.0, f64::max);
    let axes: [(&str, &str, usize, [f64; 2]); 3] = [
        ("error_vs_row.png", "image row v (px)", 1, [0.0, size_px[1]]),
        (
            "error_vs_column.png",
            "image column u (px)",
            0,
            [0.0, size_px[0]],
        ),
        (
            "error_vs_distance.png",
            "sensor depth (m)",
            2,
            [0.0, (max_depth * 10.0).ceil() / 10.0],
        ),
    ];
    for (file, what, axis, x_range) in axes {
        let series: Vec<Series> = samples
            .iter()
            .enumerate()
            .map(|(i, v)| Series {
                rgb: PALETTE.get(i).copied().unwrap_or([0, 0, 0]),
                points: v
                    .iter()
                    .map(|s| [s.get(axis).copied().unwrap_or(0.0), 100.0 * s[3]])
                    .collect(),
            })
            .collect();
        let img = scatter(&series, x_range, [-10.0, 10.0], 900, 420);
        let mut bytes = Vec::new();
        img.write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Png,
        )
        .with_context(|| format!("encoding {file}"))?;
        crate::session::write_atomic(&out.join(file), &bytes)?;
        md.push_str(&format!(
            "![error against {what}]({file})\n\n*Error (%) against {what}.*\n\n"
        ));
    }
    Ok(md)
}

/// One row of a synthetic sweep: a parameter value and each method's on-desk error.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepRow {
    /// The swept parameter's value.
    pub value: f64,
    /// Per method (see [`METHODS`]).
    pub methods: Vec<MethodStats>,
}

/// A sweep over one parameter.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Sweep {
    /// What is swept ("camera height H (m)").
    pub parameter: String,
    /// Rows.
    pub rows: Vec<SweepRow>,
}

/// The in-air method against lift height.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LiftRow {
    /// Lift above the table, metres.
    pub lift_m: f64,
    /// Median |relative error| of the in-air distance, per cent.
    pub median_percent: f64,
    /// 95th percentile, per cent.
    pub p95_percent: f64,
    /// Detections compared.
    pub samples: usize,
}

/// `deskrange eval synth`'s report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SynthReport {
    /// Sweeps of the on-desk methods.
    pub sweeps: Vec<Sweep>,
    /// The in-air method with 1 px box noise.
    pub lift: Vec<LiftRow>,
    /// Noise draws per point.
    pub draws: usize,
}

/// The four on-desk methods' profiles for a generated scene: the paper's Eq. 7 (roll ignored),
/// the paper's with θ estimated from the marker, the plane model with the true roll, and sheet
/// calibration from an A4 sheet's corners with `click_px` noise.
fn method_profiles(
    scene: &crate::synth::Scene,
    synth: &crate::synth::Synth,
    click_px: f64,
    rng: &mut Rng,
) -> Vec<Option<Profile>> {
    let camera = scene.camera().ok();
    let mut paper = synth.profile.clone();
    if let Some(ws) = paper.workspace.as_mut() {
        ws.camera_roll_deg = None;
        ws.model = Some(DistanceModel::Marker);
    }
    let mut plane = synth.profile.clone();
    if let Some(ws) = plane.workspace.as_mut() {
        ws.camera_roll_deg = Some(scene.workspace.camera_roll_deg);
        ws.model = Some(DistanceModel::Plane);
    }
    let estimated = (|| {
        let cal = Calibration::from_profile(&paper).ok()?;
        let k = *cal.intrinsics()?;
        let ends = cal.marker().ends_px?;
        let g = MarkerGeometry {
            ends_px: ends,
            width_m: cal.marker_width_m(),
            forward_m: cal.marker_distance_m() - cal.camera_offset_m(),
            camera_height_m: cal.camera_height_m(),
        };
        let (t, _, _) = estimate_tilt_roll(&k, &g, cal.tilt_rad(), Some(0.0)).ok()?;
        let mut p = paper.clone();
        p.workspace.as_mut()?.camera_tilt_deg = t.to_degrees();
        Some(p)
    })();
    let sheet = (|| {
        let cam = camera?;
        let clean = cam.sheet_corners_px(scene.marker.distance_m + 0.05, 0.297, 0.210)?;
        let px = clean.map(|[u, v]| [u + click_px * rng.gaussian(), v + click_px * rng.gaussian()]);
        let fit = plane_from_sheet(&cam.intrinsics, px, 0.297, 0.210).ok()?;
        let mut p = synth.profile.clone();
        let ws = p.workspace.as_mut()?;
        ws.camera_height_m = fit.camera_height_m;
        ws.camera_tilt_deg = fit.tilt_rad.to_degrees();
        ws.camera_roll_deg = Some(fit.roll_rad.to_degrees());
        ws.model = Some(DistanceModel::Plane);
        Some(p)
    })();
    vec![Some(paper), estimated, Some(plane), sheet]
}

/// Relative errors of the solved detections against the truth, split desk / air.
fn solved_errors(profile: &Profile, synth: &crate::synth::Synth) -> Option<(Vec<f64>, Vec<f64>)> {
    let cal = Calibration::from_profile(profile).ok()?;
    let outcomes = crate::formats::solve_frames(&cal, &synth.frames);
    let (mut desk, mut air) = (Vec::new(), Vec::new());
    for (o, t) in outcomes.iter().flatten().zip(&synth.truth) {
        let e = match o {
            Ok(s) => (s.depth.depth_m - t.depth_m).abs() / t.depth_m,
            Err(_) => f64::INFINITY,
        };
        match t.support {
            crate::formats::SupportRecord::Desk => desk.push(e),
            crate::formats::SupportRecord::Air => air.push(e),
        }
    }
    Some((desk, air))
}

/// Sweeps of H, θ, roll, click noise and lens distortion over `base`, and the in-air method
/// against lift height. `progress(done, total)` is called as it goes.
pub fn eval_synth(
    base: &crate::synth::Scene,
    draws: usize,
    seed: u64,
    mut progress: impl FnMut(usize, usize),
) -> SynthReport {
    use crate::synth::{Noise, Scene};
    type Edit = fn(&mut Scene, f64, &mut Noise);
    let sweeps: [(&str, &[f64], Edit); 5] = [
        ("camera height H (m)", &[0.5, 0.6, 0.7, 0.8], |s, v, _| {
            s.workspace.camera_height_m = v;
        }),
        ("tilt θ (°)", &[25.0, 30.0, 35.0, 45.0], |s, v, _| {
            s.workspace.camera_tilt_deg = v;
        }),
        ("roll φ (°)", &[0.0, 5.0, 10.0, 15.0], |s, v, _| {
            s.workspace.camera_roll_deg = v;
        }),
        (
            "marker click noise σ (px)",
            &[0.0, 0.5, 1.0, 2.0],
            |_, v, n| {
                n.click_px = v;
            },
        ),
        ("lens distortion k1", &[0.0, -0.1, -0.2, 0.1], |s, v, _| {
            s.camera.distortion = Some(vec![v, 0.0, 0.0, 0.0, 0.0]);
        }),
    ];
    let lifts = [0.05, 0.10, 0.15, 0.20, 0.30];
    let total = sweeps.iter().map(|s| s.1.len()).sum::<usize>() + lifts.len();
    let mut done = 0;
    let mut rng = Rng::new(seed);
    let mut out = Vec::new();
    for (name, values, edit) in sweeps {
        let mut rows = Vec::new();
        for &v in values {
            let mut errors: Vec<Vec<f64>> = vec![Vec::new(); METHODS.len()];
            let mut failed = vec![0usize; METHODS.len()];
            for d in 0..draws {
                let mut scene = base.clone();
                let mut noise = Noise {
                    click_px: 0.5,
                    box_px: 1.0,
                    seed: seed.wrapping_add(d as u64 * 7919),
                };
                edit(&mut scene, v, &mut noise);
                let Ok(synth) = scene.generate(&noise, false) else {
                    failed.iter_mut().for_each(|f| *f += 1);
                    continue;
                };
                for (m, profile) in method_profiles(&scene, &synth, 0.3, &mut rng)
                    .into_iter()
                    .enumerate()
                {
                    match profile.as_ref().and_then(|p| solved_errors(p, &synth)) {
                        Some((desk, _)) => {
                            if let Some(e) = errors.get_mut(m) {
                                e.extend(desk.iter().filter(|e| e.is_finite()));
                            }
                            if let Some(f) = failed.get_mut(m) {
                                *f += desk.iter().filter(|e| !e.is_finite()).count();
                            }
                        }
                        None => {
                            if let Some(f) = failed.get_mut(m) {
                                *f += 1;
                            }
                        }
                    }
                }
            }
            rows.push(SweepRow {
                value: v,
                methods: METHODS
                    .iter()
                    .enumerate()
                    .map(|(i, m)| {
                        stats(
                            m,
                            errors.get(i).cloned().unwrap_or_default(),
                            failed.get(i).copied().unwrap_or(0),
                        )
                    })
                    .collect(),
            });
            done += 1;
            progress(done, total);
        }
        out.push(Sweep {
            parameter: name.to_owned(),
            rows,
        });
    }
    // The in-air method: one object 10 frames on the desk, then 20 frames held at the lift.
    let mut lift_rows = Vec::new();
    for lift in lifts {
        let mut errors = Vec::new();
        for d in 0..draws {
            let mut scene = base.clone();
            let mut object = match scene.objects.first() {
                Some(o) => o.clone(),
                None => break,
            };
            object.path = (0..30)
                .map(|f| [0.8, 0.0, if f < 10 { 0.0 } else { lift }])
                .collect();
            scene.objects = vec![object];
            scene.frames = Some(30);
            let noise = Noise {
                click_px: 0.5,
                box_px: 1.0,
                seed: seed.wrapping_add(d as u64 * 104_729),
            };
            let Ok(synth) = scene.generate(&noise, false) else {
                continue;
            };
            if let Some((_, air)) = solved_errors(&synth.profile, &synth) {
                errors.extend(air);
            }
        }
        let s = stats("air", errors, 0);
        lift_rows.push(LiftRow {
            lift_m: lift,
            median_percent: s.median_percent,
            p95_percent: s.p95_percent,
            samples: s.samples,
        });
        done += 1;
        progress(done, total);
    }
    SynthReport {
        sweeps: out,
        lift: lift_rows,
        draws,
    }
}

/// The Markdown of a synthetic report.
pub fn synth_markdown(r: &SynthReport) -> String {
    let mut out = String::new();
    for sweep in &r.sweeps {
        out.push_str(&format!(
            "\n**{}** (on-desk |error|, median / p95 %; n/a: the method could not run, e.g. the θ \
             estimate refuses a marker skewed by an unmodelled roll)\n\n| value |",
            sweep.parameter
        ));
        for m in METHODS {
            out.push_str(&format!(" {m} |"));
        }
        out.push_str("\n|---|");
        for _ in METHODS {
            out.push_str("---|");
        }
        out.push('\n');
        for row in &sweep.rows {
            out.push_str(&format!("| {} |", row.value));
            for m in &row.methods {
                out.push_str(&cell(m));
            }
            out.push('\n');
        }
    }
    out.push_str("\n**In the air** (corrected Eq. 11, 1 px box noise, 0.5 px clicks)\n\n| lift m | median % | p95 % | detections |\n|---|---|---|---|\n");
    for l in &r.lift {
        out.push_str(&format!(
            "| {:.2} | {:.2} | {:.2} | {} |\n",
            l.lift_m, l.median_percent, l.p95_percent, l.samples
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::table_region;

    /// `rows` as a grid: `#` an inlier, `.` a reading off the plane, ` ` no reading.
    fn grid(rows: &[&str]) -> (Vec<Option<usize>>, usize, Vec<usize>) {
        let w = rows.first().map_or(0, |r| r.len());
        let (mut cells, mut inliers) = (Vec::new(), Vec::new());
        for ch in rows.iter().flat_map(|r| r.chars()) {
            match ch {
                ' ' => cells.push(None),
                c => {
                    if c == '#' {
                        inliers.push(cells.len());
                    }
                    cells.push(Some(cells.len()));
                }
            }
        }
        (cells, w, inliers)
    }

    #[test]
    fn the_largest_region_less_its_border_is_kept() {
        let (cells, w, inliers) = grid(&[
            "##.......",
            "##.######",
            "...######",
            "...######",
            "...######",
            "...###  #",
        ]);
        let mut kept = table_region(&cells, w, &inliers);
        kept.sort_unstable();
        // The 2×2 patch at the top left is another surface; of the big one, only the cells whose
        // eight neighbours are all in it remain (not the image border, not beside the hole).
        let expected: Vec<usize> = [
            (2, 4),
            (2, 5),
            (2, 6),
            (2, 7),
            (3, 4),
            (3, 5),
            (3, 6),
            (3, 7),
            (4, 4),
        ]
        .iter()
        .map(|(row, col)| row * 9 + col)
        .collect();
        assert_eq!(kept, expected);
    }

    #[test]
    fn nothing_in_nothing_out() {
        assert!(table_region(&[], 0, &[]).is_empty());
        let (cells, w, _) = grid(&["...", "..."]);
        assert!(table_region(&cells, w, &[]).is_empty());
    }
}
