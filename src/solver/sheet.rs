//! The table plane from K alone, two ways beyond the paper:
//!
//! - **Sheet calibration**: a rectangle of known size lying flat on the table (an A4 sheet) and its
//!   four clicked corners give the plane's pose — a DLT homography, decomposed, then refined by
//!   Levenberg–Marquardt on the reprojection error — and from it H, θ and φ.
//! - **Tilt (and roll) from the marker**: with K, H, W and L′ known, the θ (and φ) under which the
//!   clicked marker ends, intersected with the table, lie W apart, across the camera's heading, at
//!   L′ − X_camera in front of the camera's foot. The same residuals at the typed θ and φ are the
//!   calibration **health check**.
//!
//! Conventions as `docs/geometry.md`: camera frame RDF; the table's upward normal in camera
//! coordinates `n = (−sin φ cos θ, −cos φ cos θ, −sin θ)`; the plane `n·X + H = 0`.

// Fixed-size arrays indexed by loops over their own lengths.
#![allow(clippy::indexing_slicing, clippy::needless_range_loop)]

use crate::solver::camera::Intrinsics;
use crate::solver::error::DetectionError;
use crate::solver::transform::RigidTransform;

use crate::solver::vec3::{V3, add, cross, dot, norm, ray_plane_scale, scale, sub};

/// The health check's limit: above this the marker and the plane disagree enough to warn, per cent
/// of the marker's distance (1° of tilt error is about 4 % at the demo's geometry).
pub const HEALTH_WARN_PERCENT: f64 = 1.5;

/// A square's corners (e.g. a tag's, in AprilTag's order: bottom-left, bottom-right, top-right,
/// top-left of the print), which run counter-clockwise on screen as near-left, near-right,
/// far-right, far-left do, turned so that the near edge — the one whose midpoint is lowest in
/// the image — comes first: the `[sheet]` order.
pub fn near_edge_first(corners_px: [[f64; 2]; 4]) -> [[f64; 2]; 4] {
    let mut next = corners_px;
    next.rotate_left(1);
    let near = corners_px
        .iter()
        .zip(&next)
        .enumerate()
        .max_by(|(_, (a1, b1)), (_, (a2, b2))| (a1[1] + b1[1]).total_cmp(&(a2[1] + b2[1])))
        .map_or(0, |(i, _)| i);
    let mut out = corners_px;
    out.rotate_left(near);
    out
}

/// The table's upward normal in camera coordinates for tilt θ and roll φ.
pub fn normal_from_tilt_roll(tilt_rad: f64, roll_rad: f64) -> V3 {
    let (st, ct) = tilt_rad.sin_cos();
    let (sr, cr) = roll_rad.sin_cos();
    [-sr * ct, -cr * ct, -st]
}

/// θ and φ of an upward normal (inverse of [`normal_from_tilt_roll`] for cos θ > 0).
pub fn tilt_roll_from_normal(n: V3) -> (f64, f64) {
    let len = norm(n);
    let n = scale(n, 1.0 / len);
    ((-n[2]).clamp(-1.0, 1.0).asin(), (-n[0]).atan2(-n[1]))
}

/// Why a plane could not be found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlaneError {
    /// A corner could not be undistorted.
    #[error("corner {index}: {source}")]
    Corner {
        /// 0 near-left, 1 near-right, 2 far-right, 3 far-left.
        index: usize,
        /// Why.
        source: DetectionError,
    },
    /// The corners do not make a usable homography (three in a line, repeated, crossed).
    #[error("the four corners do not outline a rectangle seen in perspective ({0})")]
    Degenerate(&'static str),
    /// A size is not positive.
    #[error("{0} must be > 0")]
    Size(&'static str),
    /// The solution puts the plane behind or above the camera.
    #[error("the fitted table plane is not below the camera (H = {0} m)")]
    NotBelow(f64),
    /// The marker equations did not converge.
    #[error(
        "the tilt estimate did not converge (residual {0:.3e} m): check the marker clicks, H, W and L′"
    )]
    NoConvergence(f64),
}

/// The table plane from a sheet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SheetPlane {
    /// H: the camera's height above the table, metres.
    pub camera_height_m: f64,
    /// θ, radians.
    pub tilt_rad: f64,
    /// φ, radians.
    pub roll_rad: f64,
    /// The upward normal in camera coordinates.
    pub normal_in_camera: V3,
    /// RMS reprojection error of the corners after refinement, pixels.
    pub rms_px: f64,
    /// The same for the DLT homography alone, pixels.
    pub dlt_rms_px: f64,
    /// σ of H, θ, φ for 1 px of corner click noise (scale by the click σ).
    pub sigma_per_px: [f64; 3],
}

/// Rodrigues: rotation matrix (row-major) of a rotation vector.
fn rotation(w: V3) -> [V3; 3] {
    let angle = norm(w);
    if angle < 1e-15 {
        return [[1.0, -w[2], w[1]], [w[2], 1.0, -w[0]], [-w[1], w[0], 1.0]];
    }
    let k = scale(w, 1.0 / angle);
    let (s, c) = angle.sin_cos();
    let v = 1.0 - c;
    [
        [
            c + k[0] * k[0] * v,
            k[0] * k[1] * v - k[2] * s,
            k[0] * k[2] * v + k[1] * s,
        ],
        [
            k[1] * k[0] * v + k[2] * s,
            c + k[1] * k[1] * v,
            k[1] * k[2] * v - k[0] * s,
        ],
        [
            k[2] * k[0] * v - k[1] * s,
            k[2] * k[1] * v + k[0] * s,
            c + k[2] * k[2] * v,
        ],
    ]
}

/// Rotation vector of a rotation matrix.
fn rotation_vector(r: &[V3; 3]) -> V3 {
    let trace = r[0][0] + r[1][1] + r[2][2];
    let angle = ((trace - 1.0) * 0.5).clamp(-1.0, 1.0).acos();
    let axis = [r[2][1] - r[1][2], r[0][2] - r[2][0], r[1][0] - r[0][1]];
    let s = angle.sin();
    if s.abs() < 1e-9 {
        if angle < 1.0 {
            return scale(axis, 0.5);
        }
        // Near 180°: the axis from the largest diagonal entry.
        let i = if r[0][0] >= r[1][1] && r[0][0] >= r[2][2] {
            0
        } else if r[1][1] >= r[2][2] {
            1
        } else {
            2
        };
        let mut a = [0.0; 3];
        for (j, slot) in a.iter_mut().enumerate() {
            *slot = if j == i {
                ((r[i][i] + 1.0) * 0.5).max(0.0).sqrt()
            } else {
                (r[i][j] + r[j][i]) / (4.0 * ((r[i][i] + 1.0) * 0.5).max(1e-30).sqrt())
            };
        }
        return scale(a, angle / norm(a).max(1e-30));
    }
    scale(axis, angle / (2.0 * s))
}

fn mat_vec(m: &[V3; 3], v: V3) -> V3 {
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}

/// Solve `a x = b` (n×n, Gaussian elimination with partial pivoting).
fn solve_linear<const N: usize>(mut a: [[f64; N]; N], mut b: [f64; N]) -> Option<[f64; N]> {
    for col in 0..N {
        let pivot = (col..N).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[pivot][col].abs() < 1e-300 {
            return None;
        }
        a.swap(col, pivot);
        b.swap(col, pivot);
        for row in col + 1..N {
            let f = a[row][col] / a[col][col];
            for k in col..N {
                a[row][k] -= f * a[col][k];
            }
            b[row] -= f * b[col];
        }
    }
    let mut x = [0.0; N];
    for row in (0..N).rev() {
        let mut s = b[row];
        for k in row + 1..N {
            s -= a[row][k] * x[k];
        }
        x[row] = s / a[row][row];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// The sheet corners in the sheet's own plane: near-left at the origin, x along the near edge,
/// y away from the camera.
fn sheet_points(width_m: f64, depth_m: f64) -> [[f64; 2]; 4] {
    [
        [0.0, 0.0],
        [width_m, 0.0],
        [width_m, depth_m],
        [0.0, depth_m],
    ]
}

/// DLT homography (h33 = 1) mapping sheet-plane points to normalised image points.
fn homography(src: &[[f64; 2]; 4], dst: &[[f64; 2]; 4]) -> Option<[[f64; 3]; 3]> {
    let mut a = [[0.0; 8]; 8];
    let mut b = [0.0; 8];
    for i in 0..4 {
        let [x, y] = src[i];
        let [u, v] = dst[i];
        a[2 * i] = [x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y];
        b[2 * i] = u;
        a[2 * i + 1] = [0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y];
        b[2 * i + 1] = v;
    }
    let h = solve_linear(a, b)?;
    Some([[h[0], h[1], h[2]], [h[3], h[4], h[5]], [h[6], h[7], 1.0]])
}

/// The pose of a planar square or sheet from its four corners: `camera_from_plane` as a
/// row-major rotation and a translation, from the homography of its own plane's points
/// (`plane_pts`, z = 0) to the corners' normalised image points; `None` when degenerate.
pub(crate) fn planar_pose(
    plane_pts: &[[f64; 2]; 4],
    normalised: &[[f64; 2]; 4],
) -> Option<([V3; 3], V3)> {
    frame_from_homography(&homography(plane_pts, normalised)?)
}

/// Pose (rotation vector, translation) of the sheet from a homography in normalised coordinates.
fn pose_from_homography(h: &[[f64; 3]; 3]) -> Option<(V3, V3)> {
    let (r, t) = frame_from_homography(h)?;
    let w = rotation_vector(&r);
    (w.iter().all(|v| v.is_finite())).then_some((w, t))
}

/// Rotation (row-major) and translation of the plane from a homography in normalised coordinates.
fn frame_from_homography(h: &[[f64; 3]; 3]) -> Option<([V3; 3], V3)> {
    let h1 = [h[0][0], h[1][0], h[2][0]];
    let h2 = [h[0][1], h[1][1], h[2][1]];
    let h3 = [h[0][2], h[1][2], h[2][2]];
    let mut s = 2.0 / (norm(h1) + norm(h2));
    if h3[2] * s < 0.0 {
        s = -s;
    }
    let r1 = scale(h1, s);
    let r1 = scale(r1, 1.0 / norm(r1));
    // Gram–Schmidt for r2, then r3 = r1 × r2.
    let r2 = scale(h2, s);
    let r2 = sub(r2, scale(r1, dot(r1, r2)));
    let r2 = scale(r2, 1.0 / norm(r2));
    let r3 = cross(r1, r2);
    let t = scale(h3, s);
    // Columns r1 r2 r3 → row-major matrix.
    let r = [
        [r1[0], r2[0], r3[0]],
        [r1[1], r2[1], r3[1]],
        [r1[2], r2[2], r3[2]],
    ];
    (r.iter().flatten().chain(&t).all(|v| v.is_finite())).then_some((r, t))
}

/// Undistorted pixel of a point in camera coordinates.
fn project(k: &Intrinsics, p: V3) -> [f64; 2] {
    [
        k.fx_px * p[0] / p[2] + k.cx_px,
        k.fy_px * p[1] / p[2] + k.cy_px,
    ]
}

fn residuals(
    k: &Intrinsics,
    params: &[f64; 6],
    plane_pts: &[[f64; 2]; 4],
    px: &[[f64; 2]; 4],
) -> [f64; 8] {
    let r = rotation([params[0], params[1], params[2]]);
    let t = [params[3], params[4], params[5]];
    let mut out = [0.0; 8];
    for i in 0..4 {
        let p = add(mat_vec(&r, [plane_pts[i][0], plane_pts[i][1], 0.0]), t);
        let q = project(k, p);
        out[2 * i] = q[0] - px[i][0];
        out[2 * i + 1] = q[1] - px[i][1];
    }
    out
}

fn rms(r: &[f64; 8]) -> f64 {
    (r.iter().map(|v| v * v).sum::<f64>() / 4.0).sqrt()
}

/// Levenberg–Marquardt on the 8 corner residuals over the 6 pose parameters (numeric Jacobian).
fn refine(
    k: &Intrinsics,
    mut params: [f64; 6],
    plane_pts: &[[f64; 2]; 4],
    px: &[[f64; 2]; 4],
) -> [f64; 6] {
    let mut lambda = 1e-3;
    let mut r = residuals(k, &params, plane_pts, px);
    let mut cost: f64 = r.iter().map(|v| v * v).sum();
    for _ in 0..100 {
        let mut jac = [[0.0; 6]; 8];
        for j in 0..6 {
            let h = 1e-7 * params[j].abs().max(1.0);
            let mut p1 = params;
            p1[j] += h;
            let mut p0 = params;
            p0[j] -= h;
            let (r1, r0) = (
                residuals(k, &p1, plane_pts, px),
                residuals(k, &p0, plane_pts, px),
            );
            for i in 0..8 {
                jac[i][j] = (r1[i] - r0[i]) / (2.0 * h);
            }
        }
        let mut jtj = [[0.0; 6]; 6];
        let mut jtr = [0.0; 6];
        for a in 0..6 {
            for b in 0..6 {
                jtj[a][b] = (0..8).map(|i| jac[i][a] * jac[i][b]).sum();
            }
            jtr[a] = -(0..8).map(|i| jac[i][a] * r[i]).sum::<f64>();
        }
        let mut improved = false;
        for _ in 0..20 {
            let mut damped = jtj;
            for (a, row) in damped.iter_mut().enumerate() {
                row[a] += lambda * jtj[a][a].max(1e-12);
            }
            let Some(step) = solve_linear(damped, jtr) else {
                lambda *= 10.0;
                continue;
            };
            let mut trial = params;
            for (p, s) in trial.iter_mut().zip(step) {
                *p += s;
            }
            let rt = residuals(k, &trial, plane_pts, px);
            let ct: f64 = rt.iter().map(|v| v * v).sum();
            if ct.is_finite() && ct < cost {
                let small = (cost - ct) < 1e-30 + 1e-16 * cost;
                params = trial;
                r = rt;
                cost = ct;
                lambda = (lambda * 0.3).max(1e-12);
                improved = !small;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    params
}

fn fit(
    k: &Intrinsics,
    corners_px: &[[f64; 2]; 4],
    width_m: f64,
    depth_m: f64,
) -> Result<(V3, f64, f64, f64), PlaneError> {
    let mut px = [[0.0; 2]; 4];
    let mut normalised = [[0.0; 2]; 4];
    for (i, c) in corners_px.iter().enumerate() {
        let u = k
            .undistort_pixel(*c)
            .map_err(|source| PlaneError::Corner { index: i, source })?
            .pixel_px;
        px[i] = u;
        normalised[i] = [(u[0] - k.cx_px) / k.fx_px, (u[1] - k.cy_px) / k.fy_px];
    }
    let plane_pts = sheet_points(width_m, depth_m);
    let h = homography(&plane_pts, &normalised).ok_or(PlaneError::Degenerate("no homography"))?;
    let (w, t) = pose_from_homography(&h).ok_or(PlaneError::Degenerate("no pose"))?;
    let start = [w[0], w[1], w[2], t[0], t[1], t[2]];
    let dlt_rms = rms(&residuals(k, &start, &plane_pts, &px));
    let p = refine(k, start, &plane_pts, &px);
    let refined_rms = rms(&residuals(k, &p, &plane_pts, &px));
    let r = rotation([p[0], p[1], p[2]]);
    let t = [p[3], p[4], p[5]];
    let mut n = [r[0][2], r[1][2], r[2][2]];
    if dot(n, t) > 0.0 {
        n = scale(n, -1.0);
    }
    let height = -dot(n, t);
    if !(height > 0.0) || !refined_rms.is_finite() {
        return Err(PlaneError::NotBelow(height));
    }
    Ok((n, height, refined_rms, dlt_rms))
}

/// The table plane from a rectangle of `width_m` (near edge) × `depth_m` lying on it and its
/// four clicked corners (raw pixels: near-left, near-right, far-right, far-left).
///
/// # Errors
/// Non-positive sizes, a corner beyond the lens model, degenerate corners, or a plane not below
/// the camera.
pub fn plane_from_sheet(
    k: &Intrinsics,
    corners_px: [[f64; 2]; 4],
    width_m: f64,
    depth_m: f64,
) -> Result<SheetPlane, PlaneError> {
    if !(width_m > 0.0) {
        return Err(PlaneError::Size("sheet.width_m"));
    }
    if !(depth_m > 0.0) {
        return Err(PlaneError::Size("sheet.depth_m"));
    }
    let (n, height, rms_px, dlt_rms_px) = fit(k, &corners_px, width_m, depth_m)?;
    let (tilt, roll) = tilt_roll_from_normal(n);
    // σ per pixel of click noise: numeric Jacobian of (H, θ, φ) by each corner coordinate.
    let mut var = [0.0; 3];
    let step = 1e-3;
    for i in 0..8 {
        let mut plus = corners_px;
        let mut minus = corners_px;
        plus[i / 2][i % 2] += step;
        minus[i / 2][i % 2] -= step;
        let (Ok(a), Ok(b)) = (
            fit(k, &plus, width_m, depth_m),
            fit(k, &minus, width_m, depth_m),
        ) else {
            continue;
        };
        let (ta, ra) = tilt_roll_from_normal(a.0);
        let (tb, rb) = tilt_roll_from_normal(b.0);
        let droll = (ra - rb + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        for (v, d) in var.iter_mut().zip([a.1 - b.1, ta - tb, droll]) {
            *v += (d / (2.0 * step)).powi(2);
        }
    }
    Ok(SheetPlane {
        camera_height_m: height,
        tilt_rad: tilt,
        roll_rad: roll,
        normal_in_camera: n,
        rms_px,
        dlt_rms_px,
        sigma_per_px: var.map(f64::sqrt),
    })
}

/// What the marker says about the camera, for given θ and φ: the residuals of its three
/// constraints, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerResiduals {
    /// Intersected ends' distance minus W.
    pub width_m: f64,
    /// Forward distance of the edge's midpoint from the camera's foot minus (L′ − X_camera).
    pub distance_m: f64,
    /// Forward component of the edge (0 when it lies across the camera's heading).
    pub skew_m: f64,
}

/// The marker as the plane model sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerGeometry {
    /// Undistorted left and right ends, pixels.
    pub ends_px: [[f64; 2]; 2],
    /// W, metres.
    pub width_m: f64,
    /// L′ − X_camera: the edge's forward distance from the camera's foot, metres.
    pub forward_m: f64,
    /// H, metres.
    pub camera_height_m: f64,
}

/// The camera's heading on the table: the optical axis projected onto the plane, unit length.
fn heading(n: V3) -> V3 {
    let z = [0.0, 0.0, 1.0];
    let f = sub(z, scale(n, dot(z, n)));
    scale(f, 1.0 / norm(f).max(1e-300))
}

/// A fitted sheet's (or tag's) centre and the tips of its axes in the camera frame, metres:
/// `[centre, x tip, y tip, z tip]`, x along the near edge (near-left → near-right), y along its
/// side (near-left → far-left), z the table's upward normal, each `length_m` long — what the app
/// draws over the tag. The corners (raw pixels, `[sheet] corners_px`'s order) are undistorted and
/// their rays met with the fitted plane. `None` where a corner cannot be undistorted or its ray
/// does not meet the plane.
pub fn sheet_axes_in_camera(
    k: &Intrinsics,
    corners_px: [[f64; 2]; 4],
    plane: &SheetPlane,
    length_m: f64,
) -> Option<[V3; 4]> {
    let n = plane.normal_in_camera;
    let hit = |raw: [f64; 2]| -> Option<V3> {
        let r = k.back_project(k.undistort_pixel(raw).ok()?.pixel_px, 1.0);
        ray_plane_scale(r, n, plane.camera_height_m).map(|t| scale(r, t))
    };
    let [nl, nr, fr, fl] = corners_px;
    let [a, b, c, d] = [hit(nl)?, hit(nr)?, hit(fr)?, hit(fl)?];
    let centre = scale(add(add(a, b), add(c, d)), 0.25);
    let tip = |dir: V3| add(centre, scale(dir, length_m / norm(dir).max(1e-300)));
    Some([
        centre,
        tip(sub(add(b, c), add(a, d))),
        tip(sub(add(c, d), add(a, b))),
        tip(n),
    ])
}

/// `[tag] world = "tag"`: the camera's pose in the tag's frame — origin at the tag's centre, x
/// along the tag's x axis (the print's bottom-left → bottom-right edge), z the table's upward
/// normal, y = z × x (bottom-left → top-left for a tag lying face up) — so that every camera
/// calibrated to the same tag shares one World frame. `tag_corners_px` are raw pixels in the
/// tag's own order (AprilTag: bottom-left, bottom-right, top-right, top-left of the print); the
/// plane is `normal_in_camera · X + camera_height_m = 0`. `None` where a corner cannot be
/// undistorted, its ray misses the plane, or the tag has no width.
pub fn tag_world_from_camera(
    k: &Intrinsics,
    tag_corners_px: [[f64; 2]; 4],
    normal_in_camera: V3,
    camera_height_m: f64,
) -> Option<RigidTransform> {
    let n = scale(normal_in_camera, 1.0 / norm(normal_in_camera).max(1e-300));
    let hit = |raw: [f64; 2]| -> Option<V3> {
        let r = k.back_project(k.undistort_pixel(raw).ok()?.pixel_px, 1.0);
        ray_plane_scale(r, n, camera_height_m).map(|t| scale(r, t))
    };
    let [bl, br, tr, tl] = tag_corners_px;
    let [a, b, c, d] = [hit(bl)?, hit(br)?, hit(tr)?, hit(tl)?];
    let centre = scale(add(add(a, b), add(c, d)), 0.25);
    // The x edge direction, made to lie in the plane exactly.
    let along = sub(add(b, c), add(a, d));
    let along = sub(along, scale(n, dot(along, n)));
    let length = norm(along);
    if !(length > 0.0 && length.is_finite()) {
        return None;
    }
    let x = scale(along, 1.0 / length);
    let y = cross(n, x);
    // Rows: the tag's axes in camera coordinates, so `p_tag = R · (p_camera − centre)`.
    let rotation = [x, y, n];
    let translation_m = rotation.map(|row| -dot(row, centre));
    let t = RigidTransform {
        rotation,
        translation_m,
    };
    t.translation_m.iter().all(|v| v.is_finite()).then_some(t)
}

/// Residuals of the marker constraints at θ, φ (`None` when an end is above the horizon).
pub fn marker_residuals(
    k: &Intrinsics,
    m: &MarkerGeometry,
    tilt_rad: f64,
    roll_rad: f64,
) -> Option<MarkerResiduals> {
    let n = normal_from_tilt_roll(tilt_rad, roll_rad);
    let hit = |p: [f64; 2]| -> Option<V3> {
        let r = k.back_project(p, 1.0);
        ray_plane_scale(r, n, m.camera_height_m).map(|t| scale(r, t))
    };
    let (a, b) = (hit(m.ends_px[0])?, hit(m.ends_px[1])?);
    let f = heading(n);
    let foot = scale(n, -m.camera_height_m);
    let mid = scale(add(a, b), 0.5);
    Some(MarkerResiduals {
        width_m: norm(sub(a, b)) - m.width_m,
        distance_m: dot(f, sub(mid, foot)) - m.forward_m,
        skew_m: dot(f, sub(b, a)),
    })
}

/// θ (and φ unless `fixed_roll_rad` is given) from the marker, by Gauss–Newton from `start`.
/// Returns θ, φ and the final residuals.
///
/// # Errors
/// No convergence (inconsistent inputs).
pub fn estimate_tilt_roll(
    k: &Intrinsics,
    m: &MarkerGeometry,
    start_tilt_rad: f64,
    fixed_roll_rad: Option<f64>,
) -> Result<(f64, f64, MarkerResiduals), PlaneError> {
    let mut x = [start_tilt_rad, fixed_roll_rad.unwrap_or(0.0)];
    let free = if fixed_roll_rad.is_some() { 1 } else { 2 };
    let res = |x: [f64; 2]| -> Option<[f64; 3]> {
        let r = marker_residuals(k, m, x[0], x[1])?;
        Some([r.width_m, r.distance_m, r.skew_m])
    };
    for _ in 0..60 {
        let Some(r0) = res(x) else { break };
        let mut jac = [[0.0; 2]; 3];
        for j in 0..free {
            let h = 1e-7;
            let (mut xp, mut xm) = (x, x);
            xp[j] += h;
            xm[j] -= h;
            let (Some(rp), Some(rm)) = (res(xp), res(xm)) else {
                return Err(PlaneError::NoConvergence(f64::NAN));
            };
            for i in 0..3 {
                jac[i][j] = (rp[i] - rm[i]) / (2.0 * h);
            }
        }
        // Normal equations (1 or 2 unknowns).
        let step = if free == 1 {
            let jtj: f64 = (0..3).map(|i| jac[i][0] * jac[i][0]).sum();
            let jtr: f64 = (0..3).map(|i| jac[i][0] * r0[i]).sum();
            [-jtr / jtj, 0.0]
        } else {
            let mut a = [[0.0; 2]; 2];
            let mut b = [0.0; 2];
            for p in 0..2 {
                for q in 0..2 {
                    a[p][q] = (0..3).map(|i| jac[i][p] * jac[i][q]).sum();
                }
                b[p] = -(0..3).map(|i| jac[i][p] * r0[i]).sum::<f64>();
            }
            solve_linear(a, b).unwrap_or([0.0; 2])
        };
        // Keep steps sane (at most 10°).
        let limit = 10f64.to_radians();
        x[0] += step[0].clamp(-limit, limit);
        x[1] += step[1].clamp(-limit, limit);
        if step[0].abs() + step[1].abs() < 1e-13 {
            break;
        }
    }
    let r = marker_residuals(k, m, x[0], x[1]).ok_or(PlaneError::NoConvergence(f64::NAN))?;
    // With θ (and φ) free the fit leaves one residual (the three constraints over-determine
    // it); with noise-free inputs all vanish. Refuse what is plainly inconsistent.
    let worst = r.width_m.abs().max(r.distance_m.abs()).max(r.skew_m.abs());
    if !worst.is_finite()
        || worst > 0.05 * m.forward_m.abs().max(m.width_m)
        || !(x[0] > 0.0 && x[0] < std::f64::consts::FRAC_PI_2)
    {
        return Err(PlaneError::NoConvergence(worst));
    }
    Ok((x[0], x[1], r))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing)]
    use super::*;

    #[test]
    fn rodrigues_round_trips() {
        for w in [
            [0.1, -0.2, 0.3],
            [0.0, 0.0, 0.0],
            [3.0, 0.1, 0.0],
            [0.0, -1.2, 2.5],
        ] {
            let back = rotation_vector(&rotation(w));
            for (a, b) in w.iter().zip(back) {
                assert!((a - b).abs() < 1e-9, "{w:?} -> {back:?}");
            }
        }
    }

    #[test]
    fn the_axes_of_a_sheet_are_its_edges_and_the_table_normal() {
        use crate::solver::transform::RigidTransform;
        let k = Intrinsics {
            width_px: 1280,
            height_px: 800,
            fx_px: 910.0,
            fy_px: 905.0,
            cx_px: 641.0,
            cy_px: 399.0,
            distortion: crate::solver::camera::Distortion::from_array([
                -0.08, 0.02, 0.001, -0.0005, 0.0,
            ]),
        };
        let (tilt, roll, height_m) = (0.7, 0.05, 0.62);
        let world_from_camera =
            RigidTransform::default_world_from_rolled_camera(tilt, roll, 0.0, height_m);
        let to_camera = |p: V3| world_from_camera.inverse_transform_point(p);
        let (near_m, side_m) = (0.55, 0.10);
        let world = [
            [near_m, 0.5 * side_m, 0.0],
            [near_m, -0.5 * side_m, 0.0],
            [near_m + side_m, -0.5 * side_m, 0.0],
            [near_m + side_m, 0.5 * side_m, 0.0],
        ];
        let corners = world.map(|p| k.project_to_raw_px(to_camera(p)).unwrap());
        let plane = plane_from_sheet(&k, corners, side_m, side_m).unwrap();
        let got = sheet_axes_in_camera(&k, corners, &plane, 0.05).unwrap();
        // In the world: the centre, then x towards the right (−Y), y away (+X), z up, 5 cm each.
        let c = [near_m + 0.5 * side_m, 0.0, 0.0];
        let want = [
            c,
            [c[0], -0.05, 0.0],
            [c[0] + 0.05, 0.0, 0.0],
            [c[0], 0.0, 0.05],
        ]
        .map(to_camera);
        for (g, w) in got.iter().zip(want) {
            assert!(norm(sub(*g, w)) < 1e-9, "{g:?} vs {w:?}");
        }
    }

    #[test]
    fn the_tag_world_puts_the_tag_centre_at_the_origin() {
        let k = Intrinsics {
            width_px: 1280,
            height_px: 800,
            fx_px: 910.0,
            fy_px: 905.0,
            cx_px: 641.0,
            cy_px: 399.0,
            distortion: crate::solver::camera::Distortion::from_array([
                -0.08, 0.02, 0.001, -0.0005, 0.0,
            ]),
        };
        let (tilt, roll, height_m) = (0.7, 0.05, 0.62);
        let camera_world_from_camera =
            RigidTransform::default_world_from_rolled_camera(tilt, roll, 0.0, height_m);
        // A 10 cm tag 0.6 m ahead, turned by 30° on the table; its frame in the camera's World.
        let (s, c) = 30f64.to_radians().sin_cos();
        let centre = [0.6, 0.04, 0.0];
        let in_camera_world = |p: [f64; 3]| {
            [
                centre[0] + c * p[0] - s * p[1],
                centre[1] + s * p[0] + c * p[1],
                p[2],
            ]
        };
        let h = 0.05;
        // AprilTag's order: bottom-left, bottom-right, top-right, top-left of the print.
        let tag = [[-h, -h, 0.0], [h, -h, 0.0], [h, h, 0.0], [-h, h, 0.0]];
        let to_camera = |p: V3| camera_world_from_camera.inverse_transform_point(p);
        let corners = tag.map(|p| k.project_to_raw_px(to_camera(in_camera_world(p))).unwrap());
        let plane = plane_from_sheet(&k, near_edge_first(corners), 0.1, 0.1).unwrap();
        let tag_from_camera =
            tag_world_from_camera(&k, corners, plane.normal_in_camera, plane.camera_height_m)
                .unwrap();
        // Table points, the tag's corners and a point above the tag, in the tag's frame.
        for p in [
            [0.0, 0.0, 0.0],
            [0.3, -0.2, 0.0],
            [-0.1, 0.25, 0.0],
            [h, h, 0.0],
            [0.02, -0.01, 0.15],
        ] {
            let got = tag_from_camera.transform_point(to_camera(in_camera_world(p)));
            assert!(norm(sub(got, p)) < 1e-9, "{got:?} vs {p:?}");
        }
    }

    #[test]
    fn normal_and_angles_round_trip() {
        for (t, r) in [(0.6, 0.0), (0.3, -0.2), (1.2, 3.0), (0.5, -3.1)] {
            let (t2, r2) = tilt_roll_from_normal(normal_from_tilt_roll(t, r));
            assert!((t - t2).abs() < 1e-12 && (r - r2).abs() < 1e-12);
        }
    }
}
