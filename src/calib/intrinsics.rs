//! Camera intrinsics from chessboard views: Zhang's closed-form initialisation followed by
//! Levenberg–Marquardt on the reprojection error (OpenCV's `calibrateCamera` model).
//!
//! Frames and units: board points are in the board frame in metres (z = 0, x along the board's
//! columns, y along its rows, as OpenCV's object points); image points are raw pixel coordinates
//! with the centre of pixel (0, 0) at (0.0, 0.0). The lens model is OpenCV's Brown–Conrady with
//! five coefficients `k1 k2 p1 p2 k3`:
//! `x_d = x(1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2x²)`,
//! `y_d = y(1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2y²) + 2 p2 x y`, `u = fx x_d + cx`, `v = fy y_d + cy`.

// The numeric kernels index nalgebra matrices and per-view blocks whose sizes are fixed by the
// board and the parameter count, checked once on entry (`calibrate` refuses a view with the wrong
// number of corners); `.get()` on every element of a Jacobian would hide the algebra.
#![allow(clippy::indexing_slicing)]

use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, SVector, Vector3};

/// Number of intrinsic parameters estimated: fx fy cx cy k1 k2 p1 p2 k3.
const N_INTRINSICS: usize = 9;
/// Parameters per view: a rotation increment (3) and a translation (3).
const N_POSE: usize = 6;
/// Largest number of Levenberg–Marquardt iterations.
const MAX_ITERATIONS: usize = 200;

/// A planar chessboard target.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Board {
    /// Inner corners along a row (the fast direction of the corner order).
    pub cols: usize,
    /// Inner corners along a column.
    pub rows: usize,
    /// Side of one square, metres.
    pub square_m: f64,
}

/// 1σ uncertainties of the fitted intrinsics (Gauss–Newton covariance scaled by the residual
/// variance, as OpenCV's `stdDeviationsIntrinsics`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct IntrinsicsSigma {
    /// σ of the focal length along x, pixels.
    pub fx_px: f64,
    /// σ of the focal length along y, pixels.
    pub fy_px: f64,
    /// σ of the principal point x, pixels.
    pub cx_px: f64,
    /// σ of the principal point y, pixels.
    pub cy_px: f64,
    /// σ of `k1 k2 p1 p2 k3` (dimensionless).
    pub distortion: [f64; 5],
}

/// Result of [`calibrate`].
#[derive(Clone, Debug, PartialEq)]
pub struct IntrinsicsFit {
    /// Focal length along x, pixels.
    pub fx_px: f64,
    /// Focal length along y, pixels.
    pub fy_px: f64,
    /// Principal point x, pixels (centre of pixel (0,0) is 0.0).
    pub cx_px: f64,
    /// Principal point y, pixels.
    pub cy_px: f64,
    /// OpenCV distortion coefficients `k1 k2 p1 p2 k3`.
    pub distortion: [f64; 5],
    /// RMS reprojection error over all corners, pixels (OpenCV's returned RMS).
    pub rms_px: f64,
    /// RMS reprojection error of each view, pixels.
    pub per_view_rms_px: Vec<f64>,
    /// 1σ uncertainties of the intrinsics.
    pub sigma: IntrinsicsSigma,
    /// Pose of the board in each view: (rotation vector, rad; translation, m), camera_from_board.
    pub camera_from_board: Vec<([f64; 3], [f64; 3])>,
    /// Views whose RMS is above 3x the median RMS (and above 0.05 px).
    pub outlier_views: Vec<usize>,
    /// Levenberg–Marquardt iterations used.
    pub iterations: usize,
}

/// Why [`calibrate`] failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrateError {
    /// Fewer views than the model needs.
    #[error("too few views: {views} given, at least {needed} needed")]
    TooFewViews {
        /// Views given.
        views: usize,
        /// Views needed.
        needed: usize,
    },
    /// A board dimension or square size is unusable.
    #[error("invalid board: {field} = {value}")]
    InvalidBoard {
        /// Field name.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// The image size is zero.
    #[error("invalid image size: {width_px} x {height_px} px")]
    InvalidImageSize {
        /// Image width, px.
        width_px: u32,
        /// Image height, px.
        height_px: u32,
    },
    /// A view does not have `cols * rows` corners.
    #[error("view {view} has {found} corners, expected {expected}")]
    WrongCornerCount {
        /// Index of the view.
        view: usize,
        /// Corners in it.
        found: usize,
        /// `cols * rows`.
        expected: usize,
    },
    /// A corner coordinate is NaN or infinite.
    #[error("view {view} corner {corner} is not finite")]
    NonFiniteCorner {
        /// Index of the view.
        view: usize,
        /// Index of the corner in the view.
        corner: usize,
    },
    /// The views do not constrain the intrinsics (e.g. all boards parallel).
    #[error("degenerate views: {reason}")]
    Degenerate {
        /// What is degenerate.
        reason: String,
    },
    /// Levenberg–Marquardt did not converge.
    #[error("not converged after {iterations} iterations (rms {rms_px} px)")]
    NotConverged {
        /// Iterations run.
        iterations: usize,
        /// RMS at the end, px.
        rms_px: f64,
    },
    /// A NaN or infinity appeared in the named quantity.
    #[error("non-finite value in {what}")]
    NonFinite {
        /// Quantity that became non-finite.
        what: &'static str,
    },
}

/// Board corner positions in the board frame, metres, in the corner order of the detector:
/// row by row, `x = col * square_m`, `y = row * square_m`, `z = 0`.
#[must_use]
pub fn board_points_m(board: &Board) -> Vec<[f64; 3]> {
    (0..board.rows)
        .flat_map(|r| {
            (0..board.cols)
                .map(move |c| [c as f64 * board.square_m, r as f64 * board.square_m, 0.0])
        })
        .collect()
}

/// Intrinsics in the optimiser's order.
#[derive(Clone, Copy, Debug)]
struct Intr {
    p: SVector<f64, N_INTRINSICS>,
}

#[derive(Clone, Copy, Debug)]
struct Pose {
    camera_from_board: Rotation3<f64>,
    t_m: Vector3<f64>,
}

/// Projects a point with intrinsics `ip` (fx fy cx cy k1 k2 p1 p2 k3); returns the pixel and,
/// if wanted, d(u,v)/d(intrinsics) (2x9) and d(u,v)/d(point in camera) (2x3).
fn project_point(
    ip: &SVector<f64, N_INTRINSICS>,
    pc: &Vector3<f64>,
) -> ([f64; 2], [[f64; 9]; 2], [[f64; 3]; 2]) {
    let (fx, fy, cx, cy) = (ip[0], ip[1], ip[2], ip[3]);
    let (k1, k2, p1, p2, k3) = (ip[4], ip[5], ip[6], ip[7], ip[8]);
    let iz = 1.0 / pc.z;
    let x = pc.x * iz;
    let y = pc.y * iz;
    let r2 = x * x + y * y;
    let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
    let dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2);
    let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
    let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
    let u = fx * xd + cx;
    let v = fy * yd + cy;
    let d_intr = [
        [
            xd,
            0.0,
            1.0,
            0.0,
            fx * x * r2,
            fx * x * r2 * r2,
            fx * 2.0 * x * y,
            fx * (r2 + 2.0 * x * x),
            fx * x * r2 * r2 * r2,
        ],
        [
            0.0,
            yd,
            0.0,
            1.0,
            fy * y * r2,
            fy * y * r2 * r2,
            fy * (r2 + 2.0 * y * y),
            fy * 2.0 * x * y,
            fy * y * r2 * r2 * r2,
        ],
    ];
    let dxd_dx = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x;
    let dxd_dy = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y;
    let dyd_dx = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y;
    let dyd_dy = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x;
    // d(x, y)/d(pc) = [[iz, 0, -x iz], [0, iz, -y iz]]
    let du = [fx * dxd_dx, fx * dxd_dy];
    let dv = [fy * dyd_dx, fy * dyd_dy];
    let d_pc = [
        [du[0] * iz, du[1] * iz, -(du[0] * x + du[1] * y) * iz],
        [dv[0] * iz, dv[1] * iz, -(dv[0] * x + dv[1] * y) * iz],
    ];
    ([u, v], d_intr, d_pc)
}

/// Projects `point_in_board_m` into the image of view `view` of `fit`, pixels. Returns `None`
/// when the view does not exist.
#[must_use]
pub fn project(fit: &IntrinsicsFit, view: usize, point_in_board_m: [f64; 3]) -> Option<[f64; 2]> {
    let (rvec, t) = fit.camera_from_board.get(view)?;
    let rot = Rotation3::new(Vector3::from(*rvec));
    let pc = rot * Vector3::from(point_in_board_m) + Vector3::from(*t);
    Some(project_camera_point(fit, [pc.x, pc.y, pc.z]))
}

/// Projects a point in the camera frame (metres, z forward) with the fitted intrinsics, pixels.
#[must_use]
pub fn project_camera_point(fit: &IntrinsicsFit, point_in_camera_m: [f64; 3]) -> [f64; 2] {
    let d = fit.distortion;
    let ip = SVector::<f64, 9>::from([
        fit.fx_px, fit.fy_px, fit.cx_px, fit.cy_px, d[0], d[1], d[2], d[3], d[4],
    ]);
    project_point(&ip, &Vector3::from(point_in_camera_m)).0
}

/// Homography image_from_board (board in metres, z dropped) by the normalised DLT.
fn homography(board_xy: &[[f64; 3]], img: &[[f64; 2]]) -> Option<Matrix3<f64>> {
    let n = board_xy.len() as f64;
    let norm = |pts: &mut dyn Iterator<Item = [f64; 2]>| -> Matrix3<f64> {
        let v: Vec<[f64; 2]> = pts.collect();
        let (mx, my) = v
            .iter()
            .fold((0.0, 0.0), |a, p| (a.0 + p[0] / n, a.1 + p[1] / n));
        let d = v
            .iter()
            .map(|p| ((p[0] - mx).powi(2) + (p[1] - my).powi(2)).sqrt())
            .sum::<f64>()
            / n;
        let s = if d > 0.0 {
            std::f64::consts::SQRT_2 / d
        } else {
            1.0
        };
        Matrix3::new(s, 0.0, -s * mx, 0.0, s, -s * my, 0.0, 0.0, 1.0)
    };
    let tb = norm(&mut board_xy.iter().map(|p| [p[0], p[1]]));
    let ti = norm(&mut img.iter().copied());
    let mut a = DMatrix::<f64>::zeros(2 * board_xy.len(), 9);
    for (k, (b, q)) in board_xy.iter().zip(img).enumerate() {
        let pb = tb * Vector3::new(b[0], b[1], 1.0);
        let pi = ti * Vector3::new(q[0], q[1], 1.0);
        let (x, y, u, v) = (pb.x, pb.y, pi.x, pi.y);
        let r0 = [x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y, -u];
        let r1 = [0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y, -v];
        for c in 0..9 {
            a[(2 * k, c)] = r0[c];
            a[(2 * k + 1, c)] = r1[c];
        }
    }
    let ata = a.transpose() * &a;
    let eig = ata.symmetric_eigen();
    let (imin, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.total_cmp(y.1))?;
    let h = eig.eigenvectors.column(imin);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let hm = ti.try_inverse()? * hn * tb;
    let s = hm[(2, 2)];
    if !s.is_finite() || s.abs() < 1e-300 {
        return None;
    }
    Some(hm / s)
}

/// Zhang's v_ij row for B = K^-T K^-1 with b = (B11, B12, B22, B13, B23, B33).
fn zhang_v(h: &Matrix3<f64>, i: usize, j: usize) -> [f64; 6] {
    let hi = h.column(i);
    let hj = h.column(j);
    [
        hi[0] * hj[0],
        hi[0] * hj[1] + hi[1] * hj[0],
        hi[1] * hj[1],
        hi[2] * hj[0] + hi[0] * hj[2],
        hi[2] * hj[1] + hi[1] * hj[2],
        hi[2] * hj[2],
    ]
}

/// Closed-form K from homographies. With `general` the principal point is estimated, otherwise
/// it is fixed at `centre` and only fx, fy are solved (OpenCV's initialisation).
fn zhang_k(hs: &[Matrix3<f64>], centre: [f64; 2], general: bool) -> Option<Matrix3<f64>> {
    if general {
        let mut v = DMatrix::<f64>::zeros(2 * hs.len(), 6);
        for (k, h) in hs.iter().enumerate() {
            let v12 = zhang_v(h, 0, 1);
            let v11 = zhang_v(h, 0, 0);
            let v22 = zhang_v(h, 1, 1);
            for c in 0..6 {
                v[(2 * k, c)] = v12[c];
                v[(2 * k + 1, c)] = v11[c] - v22[c];
            }
        }
        let eig = (v.transpose() * &v).symmetric_eigen();
        let mut order: Vec<usize> = (0..6).collect();
        order.sort_by(|a, b| eig.eigenvalues[*a].total_cmp(&eig.eigenvalues[*b]));
        let (i0, i1) = (*order.first()?, *order.get(1)?);
        // A (near) two-dimensional null space means the views do not determine K.
        if eig.eigenvalues[i1] <= 1e-10 * eig.eigenvalues.max().max(1e-300) {
            return None;
        }
        let b = eig.eigenvectors.column(i0);
        let (b11, b12, b22, b13, b23, b33) = (b[0], b[1], b[2], b[3], b[4], b[5]);
        let den = b11 * b22 - b12 * b12;
        let v0 = (b12 * b13 - b11 * b23) / den;
        let lambda = b33 - (b13 * b13 + v0 * (b12 * b13 - b11 * b23)) / b11;
        let alpha2 = lambda / b11;
        let beta2 = lambda * b11 / den;
        if !(alpha2 > 0.0 && beta2 > 0.0) {
            return None;
        }
        let alpha = alpha2.sqrt();
        let beta = beta2.sqrt();
        let gamma = -b12 * alpha * alpha * beta / lambda;
        let u0 = gamma * v0 / beta - b13 * alpha * alpha / lambda;
        let k = Matrix3::new(alpha, 0.0, u0, 0.0, beta, v0, 0.0, 0.0, 1.0);
        return k.iter().all(|x| x.is_finite()).then_some(k);
    }
    // Principal point fixed: with H' = T H (T moves the centre to 0), B = diag(a, b, 1)
    // and h1'^T B h2' = 0, h1'^T B h1' = h2'^T B h2' give two equations in (a, b) per view.
    let t = Matrix3::new(1.0, 0.0, -centre[0], 0.0, 1.0, -centre[1], 0.0, 0.0, 1.0);
    let mut ata = nalgebra::Matrix2::<f64>::zeros();
    let mut atb = nalgebra::Vector2::<f64>::zeros();
    for h in hs {
        // Both columns share one scale (the second equation needs it).
        let hp = t * h;
        let hp = hp / hp.norm();
        let (h1, h2) = (hp.column(0), hp.column(1));
        let rows = [
            ([h1[0] * h2[0], h1[1] * h2[1]], -h1[2] * h2[2]),
            (
                [h1[0] * h1[0] - h2[0] * h2[0], h1[1] * h1[1] - h2[1] * h2[1]],
                -(h1[2] * h1[2] - h2[2] * h2[2]),
            ),
        ];
        for (r, rhs) in rows {
            let rv = nalgebra::Vector2::from(r);
            ata += rv * rv.transpose();
            atb += rv * rhs;
        }
    }
    let sol = ata.try_inverse()? * atb;
    if !(sol.x > 0.0 && sol.y > 0.0) {
        return None;
    }
    let fx = (1.0 / sol.x).sqrt();
    let fy = (1.0 / sol.y).sqrt();
    let k = Matrix3::new(fx, 0.0, centre[0], 0.0, fy, centre[1], 0.0, 0.0, 1.0);
    k.iter().all(|x| x.is_finite()).then_some(k)
}

/// Board pose from K and a homography image_from_board.
fn pose_from_homography(k: &Matrix3<f64>, h: &Matrix3<f64>) -> Option<Pose> {
    let m = k.try_inverse()? * h;
    let (c1, c2, c3) = (
        m.column(0).into_owned(),
        m.column(1).into_owned(),
        m.column(2).into_owned(),
    );
    let mut lambda = 2.0 / (c1.norm() + c2.norm());
    if c3.z * lambda < 0.0 {
        lambda = -lambda;
    }
    let r1 = c1 * lambda;
    let r2 = c2 * lambda;
    let r3 = r1.cross(&r2);
    let r = Matrix3::from_columns(&[r1, r2, r3]);
    let svd = r.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut rot = u * vt;
    if rot.determinant() < 0.0 {
        rot = -rot;
    }
    Some(Pose {
        camera_from_board: Rotation3::from_matrix_unchecked(rot),
        t_m: c3 * lambda,
    })
}

/// Per-view sums for the normal equations.
struct Normal {
    jtj: DMatrix<f64>,
    jtr: DVector<f64>,
    cost: f64,
    per_view_sq: Vec<f64>,
}

fn residuals(
    intr: &Intr,
    poses: &[Pose],
    pts: &[[f64; 3]],
    views: &[Vec<[f64; 2]>],
    with_jac: bool,
) -> Normal {
    let np = N_INTRINSICS + N_POSE * poses.len();
    let mut out = Normal {
        jtj: if with_jac {
            DMatrix::zeros(np, np)
        } else {
            DMatrix::zeros(0, 0)
        },
        jtr: if with_jac {
            DVector::zeros(np)
        } else {
            DVector::zeros(0)
        },
        cost: 0.0,
        per_view_sq: vec![0.0; poses.len()],
    };
    for (vi, (pose, view)) in poses.iter().zip(views).enumerate() {
        let mut ui = SVector::<f64, 9>::zeros();
        let mut uu = nalgebra::SMatrix::<f64, 9, 9>::zeros();
        let mut vv = nalgebra::SMatrix::<f64, 6, 6>::zeros();
        let mut wv = nalgebra::SMatrix::<f64, 9, 6>::zeros();
        let mut pv = SVector::<f64, 6>::zeros();
        let mut sq = 0.0;
        for (b, q) in pts.iter().zip(view) {
            let rb = pose.camera_from_board * Vector3::from(*b);
            let pc = rb + pose.t_m;
            let (uv, d_intr, d_pc) = project_point(&intr.p, &pc);
            let r = [uv[0] - q[0], uv[1] - q[1]];
            sq += r[0] * r[0] + r[1] * r[1];
            if !with_jac {
                continue;
            }
            for (row, res) in d_intr.iter().zip(d_pc.iter()).zip(r) {
                let (di, dp) = row;
                let a = SVector::<f64, 9>::from(*di);
                let g = Vector3::from(*dp);
                // Left rotation increment: d(R b)/d(omega) = -[R b]x, so g^T (-[rb]x) = (rb x g)^T.
                let gw = rb.cross(&g);
                let pj = SVector::<f64, 6>::from([gw.x, gw.y, gw.z, g.x, g.y, g.z]);
                uu += a * a.transpose();
                vv += pj * pj.transpose();
                wv += a * pj.transpose();
                ui += a * res;
                pv += pj * res;
            }
        }
        if let Some(s) = out.per_view_sq.get_mut(vi) {
            *s = sq;
        }
        out.cost += sq;
        if with_jac {
            let o = N_INTRINSICS + N_POSE * vi;
            let mut m = out.jtj.view_mut((0, 0), (9, 9));
            m += uu;
            out.jtj.view_mut((o, o), (6, 6)).copy_from(&vv);
            out.jtj.view_mut((0, o), (9, 6)).copy_from(&wv);
            out.jtj.view_mut((o, 0), (6, 9)).copy_from(&wv.transpose());
            let mut g = out.jtr.rows_mut(0, 9);
            g += ui;
            out.jtr.rows_mut(o, 6).copy_from(&pv);
        }
    }
    out
}

fn apply_step(intr: &Intr, poses: &[Pose], delta: &DVector<f64>) -> (Intr, Vec<Pose>) {
    let mut ni = *intr;
    for (k, p) in ni.p.iter_mut().enumerate() {
        *p += delta.get(k).copied().unwrap_or(0.0);
    }
    let np = poses
        .iter()
        .enumerate()
        .map(|(vi, pose)| {
            let o = N_INTRINSICS + N_POSE * vi;
            let d = |k: usize| delta.get(o + k).copied().unwrap_or(0.0);
            let w = Vector3::new(d(0), d(1), d(2));
            Pose {
                camera_from_board: Rotation3::new(w) * pose.camera_from_board,
                t_m: pose.t_m + Vector3::new(d(3), d(4), d(5)),
            }
        })
        .collect();
    (ni, np)
}

/// Calibrates a camera from chessboard corners (one `Vec` of `cols * rows` pixel corners per
/// view, in [`board_points_m`] order).
///
/// # Errors
/// [`CalibrateError`] naming the bad input, a degenerate view set, non-convergence or a NaN.
pub fn calibrate(
    board: &Board,
    views: &[Vec<[f64; 2]>],
    image_width_px: u32,
    image_height_px: u32,
) -> Result<IntrinsicsFit, CalibrateError> {
    if board.cols < 2 || board.rows < 2 {
        let (field, value) = if board.cols < 2 {
            ("cols", board.cols)
        } else {
            ("rows", board.rows)
        };
        return Err(CalibrateError::InvalidBoard {
            field,
            value: value as f64,
        });
    }
    if !(board.square_m > 0.0 && board.square_m.is_finite()) {
        return Err(CalibrateError::InvalidBoard {
            field: "square_m",
            value: board.square_m,
        });
    }
    if image_width_px == 0 || image_height_px == 0 {
        return Err(CalibrateError::InvalidImageSize {
            width_px: image_width_px,
            height_px: image_height_px,
        });
    }
    if views.len() < 2 {
        return Err(CalibrateError::TooFewViews {
            views: views.len(),
            needed: 2,
        });
    }
    let expected = board.cols * board.rows;
    for (vi, v) in views.iter().enumerate() {
        if v.len() != expected {
            return Err(CalibrateError::WrongCornerCount {
                view: vi,
                found: v.len(),
                expected,
            });
        }
        if let Some(ci) = v
            .iter()
            .position(|p| !(p[0].is_finite() && p[1].is_finite()))
        {
            return Err(CalibrateError::NonFiniteCorner {
                view: vi,
                corner: ci,
            });
        }
    }
    let pts = board_points_m(board);
    let hs: Vec<Matrix3<f64>> = views
        .iter()
        .map(|v| homography(&pts, v))
        .collect::<Option<_>>()
        .ok_or_else(|| CalibrateError::Degenerate {
            reason: "a view's homography is singular".into(),
        })?;
    let centre = [
        (f64::from(image_width_px) - 1.0) / 2.0,
        (f64::from(image_height_px) - 1.0) / 2.0,
    ];
    let general = (views.len() >= 3)
        .then(|| zhang_k(&hs, centre, true))
        .flatten()
        .filter(|k| {
            // Accept the free principal point only if it is plausible (inside the image, fx ~ fy).
            k[(0, 2)] > 0.0
                && k[(0, 2)] < f64::from(image_width_px)
                && k[(1, 2)] > 0.0
                && k[(1, 2)] < f64::from(image_height_px)
                && (k[(0, 0)] / k[(1, 1)] - 1.0).abs() < 0.5
        });
    let k0 = general
        .or_else(|| zhang_k(&hs, centre, false))
        .ok_or_else(|| CalibrateError::Degenerate {
            reason: "the focal length is not determined (boards parallel or fronto-parallel)"
                .into(),
        })?;
    let mut poses: Vec<Pose> = hs
        .iter()
        .map(|h| pose_from_homography(&k0, h))
        .collect::<Option<_>>()
        .ok_or(CalibrateError::NonFinite {
            what: "initial pose",
        })?;
    let mut intr = Intr {
        p: SVector::from([
            k0[(0, 0)],
            k0[(1, 1)],
            k0[(0, 2)],
            k0[(1, 2)],
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ]),
    };
    // Levenberg–Marquardt with Marquardt's diagonal scaling.
    let mut lambda = 1e-3;
    let mut current = residuals(&intr, &poses, &pts, views, true);
    let mut iterations = 0;
    let mut converged = false;
    let mut last_rel = f64::INFINITY;
    while iterations < MAX_ITERATIONS {
        iterations += 1;
        if !current.cost.is_finite() {
            return Err(CalibrateError::NonFinite {
                what: "reprojection error",
            });
        }
        let mut accepted = false;
        for _ in 0..12 {
            let mut a = current.jtj.clone();
            for i in 0..a.nrows() {
                let d = a[(i, i)];
                a[(i, i)] = d + lambda * d.max(1e-12);
            }
            let Some(ch) = a.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let delta = -ch.solve(&current.jtr);
            let (ni, np) = apply_step(&intr, &poses, &delta);
            let trial = residuals(&ni, &np, &pts, views, false);
            if trial.cost.is_finite() && trial.cost <= current.cost {
                let rel = (current.cost - trial.cost) / current.cost.max(1e-300);
                let step = delta.norm() / (1.0 + intr.p.norm());
                intr = ni;
                poses = np;
                lambda = (lambda / 10.0).max(1e-12);
                current = residuals(&intr, &poses, &pts, views, true);
                accepted = true;
                last_rel = rel;
                if rel < 1e-14 || step < 1e-14 || current.cost < 1e-24 {
                    converged = true;
                }
                break;
            }
            lambda *= 10.0;
        }
        if !accepted {
            // No decrease possible from here: the minimum is reached to machine precision.
            converged = current.jtr.norm() < 1e-6 * (1.0 + current.cost) || lambda > 1e6;
            break;
        }
        if converged {
            break;
        }
    }
    let n_res = 2 * expected * views.len();
    let rms_px = (current.cost / (expected * views.len()) as f64).sqrt();
    // Still creeping along a flat valley (e.g. k3) at the iteration limit: converged enough.
    converged |= last_rel < 1e-9;
    if !converged {
        return Err(CalibrateError::NotConverged { iterations, rms_px });
    }
    if !intr.p.iter().all(|x| x.is_finite()) {
        return Err(CalibrateError::NonFinite { what: "intrinsics" });
    }
    // Parallel boards leave the focal length and principal point coupled (Sturm & Maybank).
    let normals: Vec<Vector3<f64>> = poses
        .iter()
        .map(|p| p.camera_from_board * Vector3::z())
        .collect();
    let max_angle = normals
        .iter()
        .flat_map(|a| {
            normals
                .iter()
                .map(move |b| a.dot(b).clamp(-1.0, 1.0).acos())
        })
        .fold(0.0_f64, f64::max);
    if max_angle < 2f64.to_radians() {
        return Err(CalibrateError::Degenerate {
            reason: format!(
                "all boards parallel (largest angle between board normals {:.3} deg)",
                max_angle.to_degrees()
            ),
        });
    }
    // Covariance: (J^T J)^-1 * sigma^2 with sigma^2 = cost / (n_res - n_params).
    let dof = n_res.saturating_sub(current.jtj.nrows()).max(1);
    let var = current.cost / dof as f64;
    let cov_diag: Vec<f64> = match current.jtj.clone().cholesky() {
        Some(ch) => {
            let mut e = DMatrix::<f64>::zeros(current.jtj.nrows(), N_INTRINSICS);
            for i in 0..N_INTRINSICS {
                e[(i, i)] = 1.0;
            }
            let inv = ch.solve(&e);
            (0..N_INTRINSICS)
                .map(|i| (inv[(i, i)] * var).max(0.0).sqrt())
                .collect()
        }
        None => vec![f64::INFINITY; N_INTRINSICS],
    };
    let c = |i: usize| cov_diag.get(i).copied().unwrap_or(f64::NAN);
    let per_view_rms_px: Vec<f64> = current
        .per_view_sq
        .iter()
        .map(|s| (s / expected as f64).sqrt())
        .collect();
    let mut sorted = per_view_rms_px.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted.get(sorted.len() / 2).copied().unwrap_or(0.0);
    let outlier_views = per_view_rms_px
        .iter()
        .enumerate()
        .filter(|(_, r)| **r > 3.0 * median && **r > 0.05)
        .map(|(i, _)| i)
        .collect();
    let p = intr.p;
    Ok(IntrinsicsFit {
        fx_px: p[0],
        fy_px: p[1],
        cx_px: p[2],
        cy_px: p[3],
        distortion: [p[4], p[5], p[6], p[7], p[8]],
        rms_px,
        per_view_rms_px,
        sigma: IntrinsicsSigma {
            fx_px: c(0),
            fy_px: c(1),
            cx_px: c(2),
            cy_px: c(3),
            distortion: [c(4), c(5), c(6), c(7), c(8)],
        },
        camera_from_board: poses
            .iter()
            .map(|p| {
                let w = p.camera_from_board.scaled_axis();
                ([w.x, w.y, w.z], [p.t_m.x, p.t_m.y, p.t_m.z])
            })
            .collect(),
        outlier_views,
        iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Small deterministic PRNG (xorshift64*) with Gaussian samples.
    struct Rng(u64);
    impl Rng {
        fn uniform(&mut self) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
        }
        fn gauss(&mut self) -> f64 {
            let u = self.uniform().max(1e-300);
            let v = self.uniform();
            (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
        }
    }

    const TRUE_K: [f64; 4] = [810.0, 795.0, 331.0, 238.5];
    const TRUE_D: [f64; 5] = [-0.28, 0.11, 0.0012, -0.0009, -0.02];

    fn truth(poses: &[([f64; 3], [f64; 3])]) -> IntrinsicsFit {
        IntrinsicsFit {
            fx_px: TRUE_K[0],
            fy_px: TRUE_K[1],
            cx_px: TRUE_K[2],
            cy_px: TRUE_K[3],
            distortion: TRUE_D,
            rms_px: 0.0,
            per_view_rms_px: vec![],
            sigma: IntrinsicsSigma::default(),
            camera_from_board: poses.to_vec(),
            outlier_views: vec![],
            iterations: 0,
        }
    }

    fn board() -> Board {
        Board {
            cols: 9,
            rows: 6,
            square_m: 0.025,
        }
    }

    /// Board poses looking at the board from 0.3..0.5 m with tilts up to ~35 degrees.
    fn poses(n: usize, rng: &mut Rng) -> Vec<([f64; 3], [f64; 3])> {
        (0..n)
            .map(|_| {
                let w = [
                    0.6 * (rng.uniform() - 0.5),
                    0.6 * (rng.uniform() - 0.5),
                    0.4 * (rng.uniform() - 0.5),
                ];
                let rot = Rotation3::new(Vector3::from(w));
                let centre_in_board = Vector3::new(0.1, 0.0625, 0.0);
                let target = Vector3::new(
                    0.08 * (rng.uniform() - 0.5),
                    0.06 * (rng.uniform() - 0.5),
                    0.3 + 0.2 * rng.uniform(),
                );
                let t = target - rot * centre_in_board;
                (w, [t.x, t.y, t.z])
            })
            .collect()
    }

    fn exact_views(poses: &[([f64; 3], [f64; 3])]) -> Vec<Vec<[f64; 2]>> {
        let fit = truth(poses);
        let pts = board_points_m(&board());
        (0..poses.len())
            .map(|v| pts.iter().map(|p| project(&fit, v, *p).unwrap()).collect())
            .collect()
    }

    fn rel(a: f64, b: f64, scale: f64) -> f64 {
        (a - b).abs() / b.abs().max(scale)
    }

    #[test]
    fn board_points_follow_opencv_layout() {
        let p = board_points_m(&board());
        assert_eq!(p.len(), 54);
        assert!((p[1][0] - 0.025).abs() < 1e-15 && p[1][1].abs() < 1e-15);
        assert!((p[9][1] - 0.025).abs() < 1e-15 && p[9][0].abs() < 1e-15);
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let ip =
            SVector::<f64, 9>::from([800.0, 790.0, 320.0, 240.0, -0.3, 0.1, 0.002, -0.001, -0.02]);
        let pc = Vector3::new(0.11, -0.07, 0.42);
        let (_, di, dp) = project_point(&ip, &pc);
        for k in 0..9 {
            let h = 1e-6 * ip[k].abs().max(1e-3);
            let mut a = ip;
            a[k] += h;
            let mut b = ip;
            b[k] -= h;
            let (ua, _, _) = project_point(&a, &pc);
            let (ub, _, _) = project_point(&b, &pc);
            for r in 0..2 {
                let num = (ua[r] - ub[r]) / (2.0 * h);
                assert!(
                    (num - di[r][k]).abs() < 1e-5 * (1.0 + num.abs()),
                    "intr {k} row {r}: {num} vs {}",
                    di[r][k]
                );
            }
        }
        for k in 0..3 {
            let h = 1e-7;
            let mut a = pc;
            a[k] += h;
            let mut b = pc;
            b[k] -= h;
            let (ua, _, _) = project_point(&ip, &a);
            let (ub, _, _) = project_point(&ip, &b);
            for r in 0..2 {
                let num = (ua[r] - ub[r]) / (2.0 * h);
                assert!(
                    (num - dp[r][k]).abs() < 1e-4 * (1.0 + num.abs()),
                    "pc {k} row {r}: {num} vs {}",
                    dp[r][k]
                );
            }
        }
    }

    #[test]
    fn recovers_truth_from_exact_corners() {
        let mut rng = Rng(7);
        let ps = poses(12, &mut rng);
        let views = exact_views(&ps);
        for v in &views {
            assert!(
                v.iter()
                    .all(|p| p[0] > 0.0 && p[0] < 640.0 && p[1] > 0.0 && p[1] < 480.0),
                "view leaves the image"
            );
        }
        let fit = calibrate(&board(), &views, 640, 480).unwrap();
        let got = [fit.fx_px, fit.fy_px, fit.cx_px, fit.cy_px];
        for (g, t) in got.iter().zip(TRUE_K) {
            assert!(rel(*g, t, 1.0) < 1e-6, "{got:?} vs {TRUE_K:?}");
        }
        for (g, t) in fit.distortion.iter().zip(TRUE_D) {
            assert!(
                rel(*g, t, 0.01) < 1e-6,
                "{:?} vs {TRUE_D:?}",
                fit.distortion
            );
        }
        assert!(fit.rms_px < 1e-6, "rms {}", fit.rms_px);
        assert!(fit.outlier_views.is_empty());
        // Poses and the projection round trip.
        let pts = board_points_m(&board());
        for (v, view) in views.iter().enumerate() {
            for (p, q) in pts.iter().zip(view) {
                let u = project(&fit, v, *p).unwrap();
                assert!((u[0] - q[0]).abs() < 1e-6 && (u[1] - q[1]).abs() < 1e-6);
            }
            let t = fit.camera_from_board[v].1;
            assert!((t[2] - ps[v].1[2]).abs() < 1e-8, "translation of view {v}");
        }
        assert!(project(&fit, 99, [0.0; 3]).is_none());
    }

    #[test]
    fn noisy_corners_within_three_sigma() {
        let mut rng = Rng(11);
        let ps = poses(20, &mut rng);
        let mut views = exact_views(&ps);
        let noise_px = 0.2;
        for v in &mut views {
            for p in v.iter_mut() {
                p[0] += noise_px * rng.gauss();
                p[1] += noise_px * rng.gauss();
            }
        }
        let fit = calibrate(&board(), &views, 640, 480).unwrap();
        // OpenCV's RMS: sqrt(mean squared 2-D distance) = sqrt(2) sigma sqrt(1 - params/residuals).
        assert!(
            (fit.rms_px - noise_px * 2f64.sqrt()).abs() < 0.03,
            "rms {}",
            fit.rms_px
        );
        let got = [
            fit.fx_px,
            fit.fy_px,
            fit.cx_px,
            fit.cy_px,
            fit.distortion[0],
            fit.distortion[1],
            fit.distortion[2],
            fit.distortion[3],
            fit.distortion[4],
        ];
        let s = &fit.sigma;
        let sig = [
            s.fx_px,
            s.fy_px,
            s.cx_px,
            s.cy_px,
            s.distortion[0],
            s.distortion[1],
            s.distortion[2],
            s.distortion[3],
            s.distortion[4],
        ];
        let tru = [
            TRUE_K[0], TRUE_K[1], TRUE_K[2], TRUE_K[3], TRUE_D[0], TRUE_D[1], TRUE_D[2], TRUE_D[3],
            TRUE_D[4],
        ];
        for k in 0..9 {
            assert!(sig[k] > 0.0 && sig[k].is_finite());
            assert!(
                (got[k] - tru[k]).abs() < 3.0 * sig[k],
                "param {k}: {} vs {} (sigma {})",
                got[k],
                tru[k],
                sig[k]
            );
        }
        assert!(s.fx_px < 5.0, "sigma fx {}", s.fx_px);
    }

    #[test]
    fn flags_an_outlier_view() {
        let mut rng = Rng(3);
        let ps = poses(10, &mut rng);
        let mut views = exact_views(&ps);
        for (vi, v) in views.iter_mut().enumerate() {
            let n = if vi == 4 { 2.0 } else { 0.1 };
            for p in v.iter_mut() {
                p[0] += n * rng.gauss();
                p[1] += n * rng.gauss();
            }
        }
        let fit = calibrate(&board(), &views, 640, 480).unwrap();
        assert_eq!(fit.outlier_views, vec![4]);
    }

    #[test]
    fn two_views_use_the_fixed_centre_initialisation() {
        let mut rng = Rng(5);
        let ps = poses(2, &mut rng);
        let views = exact_views(&ps);
        let fit = calibrate(&board(), &views, 640, 480).unwrap();
        assert!(fit.rms_px < 1e-3, "rms {}", fit.rms_px);
    }

    #[test]
    fn errors_name_the_problem() {
        let mut rng = Rng(9);
        let ps = poses(4, &mut rng);
        let views = exact_views(&ps);
        let e = calibrate(&board(), &views[..1], 640, 480).unwrap_err();
        assert_eq!(
            e,
            CalibrateError::TooFewViews {
                views: 1,
                needed: 2
            }
        );
        let mut bad = views.clone();
        bad[2].pop();
        let e = calibrate(&board(), &bad, 640, 480).unwrap_err();
        assert_eq!(
            e,
            CalibrateError::WrongCornerCount {
                view: 2,
                found: 53,
                expected: 54
            }
        );
        assert!(e.to_string().contains("view 2"));
        let mut bad = views.clone();
        bad[1][7][0] = f64::NAN;
        assert_eq!(
            calibrate(&board(), &bad, 640, 480).unwrap_err(),
            CalibrateError::NonFiniteCorner { view: 1, corner: 7 }
        );
        let b = Board {
            square_m: -1.0,
            ..board()
        };
        assert!(
            calibrate(&b, &views, 640, 480)
                .unwrap_err()
                .to_string()
                .contains("square_m")
        );
        let b = Board { cols: 1, ..board() };
        assert!(
            calibrate(&b, &views, 640, 480)
                .unwrap_err()
                .to_string()
                .contains("cols")
        );
        assert!(matches!(
            calibrate(&board(), &views, 0, 480),
            Err(CalibrateError::InvalidImageSize { .. })
        ));
        // All boards parallel to each other (same rotation, different positions).
        let mut par = ps.clone();
        for (k, p) in par.iter_mut().enumerate() {
            p.0 = ps[0].0;
            p.1[0] += 0.01 * k as f64;
        }
        let e = calibrate(&board(), &exact_views(&par), 640, 480).unwrap_err();
        assert!(matches!(e, CalibrateError::Degenerate { .. }), "{e:?}");
    }
}
