//! Eye-to-hand registration with a tag on the gripper: a fixed camera sees a tag fixed to the
//! robot's gripper in several robot poses; with the robot's `base_from_gripper` of each pose, the
//! camera's pose in the robot base (`base_from_camera`) and the tag's pose on the gripper
//! (`gripper_from_tag`) follow from `base_from_camera · camera_from_tag_i = base_from_gripper_i ·
//! gripper_from_tag` — the AX = ZB problem of OpenCV's `calibrateRobotWorldHandEye`.
//!
//! The start is algebraic: each view's tag pose from its corners (the plane homography), then
//! the rotations from the null space of the stacked Kronecker equations `R_X R_Ai = R_Bi R_Z`
//! (Shah, 2013) and the translations by linear least squares. The answer is the
//! maximum-likelihood one under corner noise: Levenberg–Marquardt on the tags' corners'
//! reprojection error in raw pixels over all views, both unknowns at once (12 parameters), the
//! robot's poses taken as exact. Its covariance gives the σ reported.

#![allow(
    clippy::indexing_slicing,
    reason = "fixed-size matrices: every index is within the dimensions their construction or the loop bounds give"
)]

use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, SymmetricEigen, Vector3};
use thiserror::Error;

use crate::solver::camera::Intrinsics;
use crate::solver::robot::nearest_rotation;
use crate::solver::sheet::planar_pose;
use crate::solver::tags::local_corners;
use crate::solver::transform::RigidTransform;

/// The fewest views a fit accepts (two robot motions about different axes fix both unknowns;
/// one more view checks them). 10–20 are usual.
pub const MIN_VIEWS: usize = 3;

/// The gripper's rotations between the views must spread by at least this much (degrees, RMS)
/// about a second axis: rotations about one axis only leave the translation along it unknown.
pub const MIN_SECOND_AXIS_DEG: f64 = 2.0;

/// One robot pose: where the robot says the gripper is, and where the camera sees the tag.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripperTagView {
    /// The gripper's pose in the robot's base frame, metres.
    pub base_from_gripper: RigidTransform,
    /// The tag's four corners, raw pixels, AprilTag's order (bottom-left, bottom-right,
    /// top-right, top-left of the print).
    pub corners_px: [[f64; 2]; 4],
}

/// The fitted poses and how well they explain the views.
#[derive(Debug, Clone, PartialEq)]
pub struct GripperTagFit {
    /// The camera's pose in the robot's base frame.
    pub base_from_camera: RigidTransform,
    /// The tag's pose on the gripper.
    pub gripper_from_tag: RigidTransform,
    /// RMS reprojection residual over every corner of every view, raw pixels.
    pub rms_px: f64,
    /// Each view's RMS corner residual, pixels, in the order given.
    pub residuals_px: Vec<f64>,
    /// The view (from 0) with the largest residual.
    pub worst_view: usize,
    /// The RMS corner residual as a distance at each view's tag (pixels × depth / focal length),
    /// metres.
    pub residual_m: f64,
    /// σ of the camera's position in the base frame (the root of the covariance's trace), metres.
    pub camera_position_sigma_m: f64,
    /// σ of the camera's rotation (the root of the covariance's trace), degrees.
    pub camera_rotation_sigma_deg: f64,
}

/// Why the views give no registration.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum HandEyeError {
    /// Too few views.
    #[error("{count} views of the gripper's tag: at least {MIN_VIEWS} are needed (10–20 usual)")]
    TooFew {
        /// How many were given.
        count: usize,
    },
    /// A view with a non-finite number.
    #[error("view {view}: a pose or corner that is not a finite number")]
    NotFinite {
        /// The view, from 1.
        view: usize,
    },
    /// A view whose corners give no tag pose.
    #[error("view {view}: the tag's corners give no pose (degenerate or behind the camera)")]
    TagPose {
        /// The view, from 1.
        view: usize,
    },
    /// The gripper turned about one axis only.
    #[error(
        "the gripper's rotations between the views spread by {second_axis_deg:.2}° about a second \
         axis (at least {MIN_SECOND_AXIS_DEG}° needed): turn the gripper about two different axes \
         between the poses"
    )]
    OneAxis {
        /// RMS spread about the second axis, degrees.
        second_axis_deg: f64,
    },
    /// The algebra or the fit failed (never for consistent views).
    #[error("the fit failed: {0}")]
    Fit(&'static str),
    /// The fitted poses put the tag behind the camera in a view.
    #[error("view {view}: the fitted poses put the tag behind the camera")]
    Behind {
        /// The view, from 1.
        view: usize,
    },
}

/// A rigid transform as (rotation, translation) matrices.
type Pose = (Matrix3<f64>, Vector3<f64>);

fn to_pose(t: &RigidTransform) -> Pose {
    let r = &t.rotation;
    (
        Matrix3::from_fn(|i, j| r[i][j]),
        Vector3::from(t.translation_m),
    )
}

fn from_pose((r, t): &Pose) -> RigidTransform {
    RigidTransform {
        rotation: [0, 1, 2].map(|i| [0, 1, 2].map(|j| r[(i, j)])),
        translation_m: [t[0], t[1], t[2]],
    }
}

fn compose(a: &Pose, b: &Pose) -> Pose {
    (a.0 * b.0, a.0 * b.1 + a.1)
}

fn inverse(a: &Pose) -> Pose {
    let rt = a.0.transpose();
    (rt, -(rt * a.1))
}

/// The tag's corners in its own frame (x right, y up the print, z out of it), AprilTag's order.
fn tag_corners(size_m: f64) -> [Vector3<f64>; 4] {
    local_corners(size_m).map(|[x, y]| Vector3::new(x, y, 0.0))
}

/// `camera_from_tag` from the corners' homography (undistorted, normalised), or `None`.
fn tag_pose(k: &Intrinsics, size_m: f64, corners_px: &[[f64; 2]; 4]) -> Option<Pose> {
    let mut normalised = [[0.0; 2]; 4];
    for (raw, n) in corners_px.iter().zip(&mut normalised) {
        let [x, y, _] = k.back_project(k.undistort_pixel(*raw).ok()?.pixel_px, 1.0);
        *n = [x, y];
    }
    let (r, t) = planar_pose(&local_corners(size_m), &normalised)?;
    let t = Vector3::from(t);
    (t[2] > 0.0).then(|| (Matrix3::from_fn(|i, j| r[i][j]), t))
}

/// RMS spread of the gripper's rotations (relative to the first view) about their second
/// principal axis, degrees.
fn second_axis_spread_deg(views: &[GripperTagView]) -> f64 {
    let Some(first) = views.first() else {
        return 0.0;
    };
    let r0 = to_pose(&first.base_from_gripper).0;
    let mut scatter = Matrix3::zeros();
    for v in views {
        let relative =
            Rotation3::from_matrix_unchecked(r0.transpose() * to_pose(&v.base_from_gripper).0);
        let w = relative.scaled_axis();
        scatter += w * w.transpose();
    }
    let mut eig: Vec<f64> = SymmetricEigen::new(scatter / views.len() as f64)
        .eigenvalues
        .iter()
        .map(|e| e.max(0.0))
        .collect();
    eig.sort_by(|a, b| b.total_cmp(a));
    eig.get(1).copied().unwrap_or(0.0).sqrt().to_degrees()
}

/// The algebraic start: `(base_from_camera, gripper_from_tag)`.
fn closed_form(views: &[GripperTagView], tags: &[Pose]) -> Option<(Pose, Pose)> {
    let n = views.len();
    let mut m = DMatrix::<f64>::zeros(9 * n, 18);
    let mut bs = Vec::with_capacity(n);
    for (i, (view, a)) in views.iter().zip(tags).enumerate() {
        let b = to_pose(&view.base_from_gripper);
        let left = a.0.transpose().kronecker(&Matrix3::identity());
        let right = -Matrix3::identity().kronecker(&b.0);
        m.view_mut((9 * i, 0), (9, 9)).copy_from(&left);
        m.view_mut((9 * i, 9), (9, 9)).copy_from(&right);
        bs.push(b);
    }
    let eig = SymmetricEigen::new(m.transpose() * &m);
    let (smallest, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    let v = eig.eigenvectors.column(smallest);
    let rx = Matrix3::from_iterator(v.rows(0, 9).iter().copied());
    let rz = Matrix3::from_iterator(v.rows(9, 9).iter().copied());
    let det = rx.determinant();
    if !(det.abs() > 1e-12) {
        return None;
    }
    let alpha = det.signum() / det.abs().cbrt();
    let rx = nearest_rotation(&(alpha * rx))?;
    let rz = nearest_rotation(&(alpha * rz))?;
    // t_X − R_Bi t_Z = t_Bi − R_X t_Ai.
    let mut a = DMatrix::<f64>::zeros(3 * n, 6);
    let mut rhs = DVector::<f64>::zeros(3 * n);
    for (i, (b, tag)) in bs.iter().zip(tags).enumerate() {
        a.view_mut((3 * i, 0), (3, 3))
            .copy_from(&Matrix3::identity());
        a.view_mut((3 * i, 3), (3, 3)).copy_from(&(-b.0));
        rhs.rows_mut(3 * i, 3).copy_from(&(b.1 - rx * tag.1));
    }
    let t = a.svd(true, true).solve(&rhs, 1e-12).ok()?;
    Some((
        (rx, Vector3::new(t[0], t[1], t[2])),
        (rz, Vector3::new(t[3], t[4], t[5])),
    ))
}

/// Each corner's residual (x, y), raw pixels, and each view's tag depth; `None` when a tag is
/// behind the camera (with its view, from 0).
fn residuals(
    k: &Intrinsics,
    size_m: f64,
    views: &[GripperTagView],
    x: &Pose,
    z: &Pose,
) -> Result<(Vec<f64>, Vec<f64>), usize> {
    let camera_from_base = inverse(x);
    let local = tag_corners(size_m);
    let mut out = Vec::with_capacity(8 * views.len());
    let mut depths = Vec::with_capacity(views.len());
    for (i, view) in views.iter().enumerate() {
        let camera_from_tag = compose(
            &compose(&camera_from_base, &to_pose(&view.base_from_gripper)),
            z,
        );
        depths.push(camera_from_tag.1[2]);
        for (p, seen) in local.iter().zip(&view.corners_px) {
            let c = camera_from_tag.0 * p + camera_from_tag.1;
            let px = k.project_to_raw_px([c[0], c[1], c[2]]).ok_or(i)?;
            out.push(px[0] - seen[0]);
            out.push(px[1] - seen[1]);
        }
    }
    Ok((out, depths))
}

/// The poses moved by the 12 small parameters: rotation vectors (left) and translations of X,
/// then of Z.
fn perturbed(x: &Pose, z: &Pose, d: &[f64]) -> (Pose, Pose) {
    let g = |i: usize| d.get(i).copied().unwrap_or(0.0);
    let turn =
        |o: usize| Rotation3::from_scaled_axis(Vector3::new(g(o), g(o + 1), g(o + 2))).into_inner();
    let shift = |o: usize| Vector3::new(g(o), g(o + 1), g(o + 2));
    (
        (turn(0) * x.0, x.1 + shift(3)),
        (turn(6) * z.0, z.1 + shift(9)),
    )
}

fn cost(r: &[f64]) -> f64 {
    r.iter().map(|v| v * v).sum()
}

/// Levenberg–Marquardt from `(x, z)`; the poses and the parameters' Gauss–Newton normal matrix
/// at the end.
fn refine(
    k: &Intrinsics,
    size_m: f64,
    views: &[GripperTagView],
    mut x: Pose,
    mut z: Pose,
) -> Result<(Pose, Pose, DMatrix<f64>), usize> {
    let mut r = residuals(k, size_m, views, &x, &z)?.0;
    let mut c = cost(&r);
    let mut lambda = 1e-3;
    let mut jtj = DMatrix::<f64>::zeros(12, 12);
    for _ in 0..200 {
        let m = r.len();
        let mut j = DMatrix::<f64>::zeros(m, 12);
        for p in 0..12 {
            let h = 1e-7;
            let mut d = [0.0; 12];
            d[p] = h;
            let (xp, zp) = perturbed(&x, &z, &d);
            d[p] = -h;
            let (xm, zm) = perturbed(&x, &z, &d);
            let rp = residuals(k, size_m, views, &xp, &zp)?.0;
            let rm = residuals(k, size_m, views, &xm, &zm)?.0;
            for (row, (a, b)) in rp.iter().zip(&rm).enumerate() {
                j[(row, p)] = (a - b) / (2.0 * h);
            }
        }
        jtj = j.transpose() * &j;
        let g = j.transpose() * DVector::from_column_slice(&r);
        let mut improved = false;
        for _ in 0..10 {
            let mut a = jtj.clone();
            for d in 0..12 {
                a[(d, d)] += lambda * jtj[(d, d)].max(1e-12);
            }
            let Some(step) = a.cholesky().map(|ch| ch.solve(&(-&g))) else {
                lambda *= 10.0;
                continue;
            };
            let (xn, zn) = perturbed(&x, &z, step.as_slice());
            if let Ok((rn, _)) = residuals(k, size_m, views, &xn, &zn) {
                let cn = cost(&rn);
                if cn < c {
                    let done = c - cn <= 1e-14 * c.max(1e-30) || step.norm() < 1e-13;
                    (x, z, r, c) = (xn, zn, rn, cn);
                    lambda = (lambda * 0.3).max(1e-12);
                    improved = true;
                    if done {
                        return Ok((x, z, jtj));
                    }
                    break;
                }
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    Ok((x, z, jtj))
}

/// Fit `base_from_camera` and `gripper_from_tag` to the views of a tag of side `size_m` (its
/// black square, metres) fixed to the gripper.
///
/// # Errors
/// [`HandEyeError`]: too few views, a non-finite number, a view without a tag pose, rotations
/// about one axis only, a failed fit.
pub fn fit_gripper_tag(
    k: &Intrinsics,
    size_m: f64,
    views: &[GripperTagView],
) -> Result<GripperTagFit, HandEyeError> {
    if views.len() < MIN_VIEWS {
        return Err(HandEyeError::TooFew { count: views.len() });
    }
    for (i, v) in views.iter().enumerate() {
        let t = &v.base_from_gripper;
        let finite = t.rotation.iter().flatten().all(|x| x.is_finite())
            && t.translation_m.iter().all(|x| x.is_finite())
            && v.corners_px.iter().flatten().all(|x| x.is_finite());
        if !finite {
            return Err(HandEyeError::NotFinite { view: i + 1 });
        }
    }
    let second_axis_deg = second_axis_spread_deg(views);
    if !(second_axis_deg >= MIN_SECOND_AXIS_DEG) {
        return Err(HandEyeError::OneAxis { second_axis_deg });
    }
    let mut tags = Vec::with_capacity(views.len());
    for (i, v) in views.iter().enumerate() {
        tags.push(tag_pose(k, size_m, &v.corners_px).ok_or(HandEyeError::TagPose { view: i + 1 })?);
    }
    let (x0, z0) = closed_form(views, &tags).ok_or(HandEyeError::Fit("the algebraic start"))?;
    let (x, z, jtj) =
        refine(k, size_m, views, x0, z0).map_err(|view| HandEyeError::Behind { view: view + 1 })?;
    let (r, depths) = residuals(k, size_m, views, &x, &z)
        .map_err(|view| HandEyeError::Behind { view: view + 1 })?;
    let residuals_px: Vec<f64> = r.chunks(8).map(|c| (cost(c) / 4.0).sqrt()).collect();
    let worst_view = residuals_px
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map_or(0, |(i, _)| i);
    let rms_px = (cost(&r) / (r.len() / 2).max(1) as f64).sqrt();
    let focal_px = 0.5 * (k.fx_px + k.fy_px);
    let residual_m = (residuals_px
        .iter()
        .zip(&depths)
        .map(|(e, d)| (e * d / focal_px).powi(2))
        .sum::<f64>()
        / views.len() as f64)
        .sqrt();
    let dof = r.len().saturating_sub(12).max(1) as f64;
    let variance = cost(&r) / dof;
    let covariance = jtj
        .try_inverse()
        .ok_or(HandEyeError::Fit("the views do not fix every parameter"))?
        * variance;
    let trace = |from: usize| {
        (0..3)
            .map(|i| covariance[(from + i, from + i)])
            .sum::<f64>()
            .max(0.0)
            .sqrt()
    };
    let fit = GripperTagFit {
        base_from_camera: from_pose(&x),
        gripper_from_tag: from_pose(&z),
        rms_px,
        residuals_px,
        worst_view,
        residual_m,
        camera_position_sigma_m: trace(3),
        camera_rotation_sigma_deg: trace(0).to_degrees(),
    };
    let numbers = [
        fit.rms_px,
        fit.residual_m,
        fit.camera_position_sigma_m,
        fit.camera_rotation_sigma_deg,
    ];
    if numbers.iter().all(|v| v.is_finite()) {
        Ok(fit)
    } else {
        Err(HandEyeError::Fit("a residual or σ that is not finite"))
    }
}

#[cfg(test)]
#[path = "hand_eye_tests.rs"]
mod tests;
