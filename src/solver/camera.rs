//! The pinhole camera (OpenCV RDF frame: x right, y down, z forward) with Brown–Conrady lens
//! distortion (`k1 k2 p1 p2 k3`, OpenCV order) and its iterative inverse.
//!
//! Pixels are image pixels, origin top-left, u right, v down. "Raw" pixels are where a detector or
//! a click puts them (distorted); "undistorted" pixels are where an ideal pinhole camera with the
//! same `K` would have put them.

use crate::solver::error::DetectionError;

/// Brown–Conrady distortion coefficients in OpenCV order (dimensionless, on normalised coordinates).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Distortion {
    /// Radial r² coefficient.
    pub k1: f64,
    /// Radial r⁴ coefficient.
    pub k2: f64,
    /// First tangential coefficient.
    pub p1: f64,
    /// Second tangential coefficient.
    pub p2: f64,
    /// Radial r⁶ coefficient.
    pub k3: f64,
}

/// Largest residual (normalised image coordinates) the inverse accepts: ~1e-10 px at f = 1000 px.
const UNDISTORT_TOLERANCE: f64 = 1e-13;
const UNDISTORT_MAX_ITERATIONS: usize = 40;

/// A 2×2 matrix, row-major.
pub type Mat2 = [[f64; 2]; 2];

impl Distortion {
    /// From `[k1, k2, p1, p2, k3]`.
    pub fn from_array(c: [f64; 5]) -> Self {
        let [k1, k2, p1, p2, k3] = c;
        Self { k1, k2, p1, p2, k3 }
    }

    /// As `[k1, k2, p1, p2, k3]`.
    pub fn to_array(self) -> [f64; 5] {
        [self.k1, self.k2, self.p1, self.p2, self.k3]
    }

    /// True when every coefficient is exactly zero (the identity; the fast path).
    pub fn is_zero(&self) -> bool {
        self.to_array().iter().all(|c| *c == 0.0)
    }

    /// Distort ideal normalised coordinates `(x, y) = (X/Z, Y/Z)` into distorted ones.
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
        (xd, yd)
    }

    /// The distortion and its Jacobian `∂(xd, yd)/∂(x, y)`, row-major.
    pub fn distort_with_jacobian(&self, x: f64, y: f64) -> ((f64, f64), [[f64; 2]; 2]) {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        // d(radial)/d(r²)
        let dr = self.k1 + r2 * (2.0 * self.k2 + 3.0 * self.k3 * r2);
        let xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
        let cross = 2.0 * x * y * dr + 2.0 * self.p1 * x + 2.0 * self.p2 * y;
        let j = [
            [
                radial + 2.0 * x * x * dr + 2.0 * self.p1 * y + 6.0 * self.p2 * x,
                cross,
            ],
            [
                cross,
                radial + 2.0 * y * y * dr + 6.0 * self.p1 * y + 2.0 * self.p2 * x,
            ],
        ];
        ((xd, yd), j)
    }

    /// Invert the distortion by Newton's method: the ideal `(x, y)` with `distort(x, y) = (xd, yd)`,
    /// and the inverse Jacobian `∂(x, y)/∂(xd, yd)` there. `None` when it does not converge or
    /// lands beyond the fold of the model (Jacobian not positive definite in determinant).
    pub fn undistort(&self, xd: f64, yd: f64) -> Option<((f64, f64), Mat2)> {
        // Start from one fixed-point step (radial part only), then Newton.
        let r2 = xd * xd + yd * yd;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let (mut x, mut y) = if radial > 0.1 {
            (xd / radial, yd / radial)
        } else {
            (xd, yd)
        };
        for _ in 0..UNDISTORT_MAX_ITERATIONS {
            let ((fx, fy), j) = self.distort_with_jacobian(x, y);
            let (ex, ey) = (fx - xd, fy - yd);
            let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
            if !(det.is_finite() && det > 0.0) {
                return None;
            }
            let inv_det = 1.0 / det;
            let inv = [
                [j[1][1] * inv_det, -j[0][1] * inv_det],
                [-j[1][0] * inv_det, j[0][0] * inv_det],
            ];
            let step_x = inv[0][0] * ex + inv[0][1] * ey;
            let step_y = inv[1][0] * ex + inv[1][1] * ey;
            x -= step_x;
            y -= step_y;
            if !(x.is_finite() && y.is_finite()) {
                return None;
            }
            // Newton converges quadratically: after a step of 1e-8 the residual is ~1e-16, so
            // check it with the (cheaper) distortion alone; the Jacobian a step back equals the
            // one here to ~1e-8 relative, and it only carries noise.
            if step_x.abs() <= 1e-8 && step_y.abs() <= 1e-8 {
                let (fx, fy) = self.distort(x, y);
                if (fx - xd).abs() <= UNDISTORT_TOLERANCE && (fy - yd).abs() <= UNDISTORT_TOLERANCE
                {
                    return Some(((x, y), inv));
                }
            }
        }
        None
    }
}

/// Camera intrinsics: image size, the pinhole matrix `K` and the lens distortion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Image width in pixels.
    pub width_px: u32,
    /// Image height in pixels.
    pub height_px: u32,
    /// Focal length along u, pixels.
    pub fx_px: f64,
    /// Focal length along v, pixels.
    pub fy_px: f64,
    /// Principal point column, pixels.
    pub cx_px: f64,
    /// Principal point row, pixels.
    pub cy_px: f64,
    /// Lens distortion (zero for an ideal pinhole).
    pub distortion: Distortion,
}

/// A raw pixel after undistortion, with the Jacobian of the undistortion there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UndistortedPixel {
    /// `(u, v)` of the ideal pinhole image, pixels.
    pub pixel_px: [f64; 2],
    /// `∂(u, v)_undistorted / ∂(u, v)_raw`, row-major, dimensionless. Used to carry pixel noise.
    pub jacobian: [[f64; 2]; 2],
}

impl UndistortedPixel {
    /// The identity undistortion of a pixel (no intrinsics, or no distortion).
    pub fn identity(pixel_px: [f64; 2]) -> Self {
        Self {
            pixel_px,
            jacobian: [[1.0, 0.0], [0.0, 1.0]],
        }
    }
}

impl Intrinsics {
    /// `fx / fy`: the paper's `dv / du` (Eq. 6), 1 for square pixels.
    pub fn aspect_fx_over_fy(&self) -> f64 {
        self.fx_px / self.fy_px
    }

    /// Undistort a raw pixel (Brown–Conrady inverse, Newton iterations to < 1e-10 px).
    ///
    /// # Errors
    /// [`DetectionError::Undistort`] where the model cannot be inverted (far outside the lens's
    /// valid region).
    #[inline]
    pub fn undistort_pixel(&self, raw_px: [f64; 2]) -> Result<UndistortedPixel, DetectionError> {
        if self.distortion.is_zero() {
            return Ok(UndistortedPixel::identity(raw_px));
        }
        let xd = (raw_px[0] - self.cx_px) / self.fx_px;
        let yd = (raw_px[1] - self.cy_px) / self.fy_px;
        let Some(((x, y), inv)) = self.distortion.undistort(xd, yd) else {
            return Err(DetectionError::Undistort {
                u_px: raw_px[0],
                v_px: raw_px[1],
            });
        };
        let (fx, fy) = (self.fx_px, self.fy_px);
        Ok(UndistortedPixel {
            pixel_px: [fx * x + self.cx_px, fy * y + self.cy_px],
            jacobian: [
                [inv[0][0], inv[0][1] * fx / fy],
                [inv[1][0] * fy / fx, inv[1][1]],
            ],
        })
    }

    /// Distort an ideal (undistorted) pixel into the raw image.
    pub fn distort_pixel(&self, undistorted_px: [f64; 2]) -> [f64; 2] {
        let x = (undistorted_px[0] - self.cx_px) / self.fx_px;
        let y = (undistorted_px[1] - self.cy_px) / self.fy_px;
        let (xd, yd) = self.distortion.distort(x, y);
        [self.fx_px * xd + self.cx_px, self.fy_px * yd + self.cy_px]
    }

    /// Project a point in the camera frame (metres, z > 0) to a raw (distorted) pixel.
    /// `None` behind the camera.
    pub fn project_to_raw_px(&self, point_in_camera_m: [f64; 3]) -> Option<[f64; 2]> {
        let [x, y, z] = point_in_camera_m;
        if z <= 0.0 {
            return None;
        }
        let (xd, yd) = self.distortion.distort(x / z, y / z);
        Some([self.fx_px * xd + self.cx_px, self.fy_px * yd + self.cy_px])
    }

    /// Eq. 12, first line: `D · K⁻¹ (u, v, 1)ᵀ` for an undistorted pixel and a depth `D` (metres).
    #[inline]
    pub fn back_project(&self, undistorted_px: [f64; 2], depth_m: f64) -> [f64; 3] {
        [
            depth_m * (undistorted_px[0] - self.cx_px) / self.fx_px,
            depth_m * (undistorted_px[1] - self.cy_px) / self.fy_px,
            depth_m,
        ]
    }
}

#[cfg(test)]
#[allow(clippy::float_cmp)]
mod tests {
    use super::*;

    fn lens() -> Intrinsics {
        Intrinsics {
            width_px: 1280,
            height_px: 800,
            fx_px: 983.2,
            fy_px: 992.7,
            cx_px: 623.7,
            cy_px: 402.6,
            distortion: Distortion::from_array([-0.118, 0.0131, 0.000_165, -0.000_823, 0.002]),
        }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let d = lens().distortion;
        let h = 1e-6;
        for &(x, y) in &[(0.1, -0.2), (-0.5, 0.3), (0.6, 0.4), (0.0, 0.0)] {
            let (_, j) = d.distort_with_jacobian(x, y);
            let (ax, ay) = d.distort(x + h, y);
            let (bx, by) = d.distort(x - h, y);
            let (cx, cy) = d.distort(x, y + h);
            let (dx, dy) = d.distort(x, y - h);
            let numeric = [
                [(ax - bx) / (2.0 * h), (cx - dx) / (2.0 * h)],
                [(ay - by) / (2.0 * h), (cy - dy) / (2.0 * h)],
            ];
            for r in 0..2 {
                for c in 0..2 {
                    assert!(
                        (j[r][c] - numeric[r][c]).abs() < 1e-8,
                        "{j:?} vs {numeric:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn undistortion_inverts_distortion_to_1e_9_px_over_the_image() {
        let k = lens();
        for iu in 0..=20 {
            for iv in 0..=20 {
                let raw = [f64::from(iu) * 1279.0 / 20.0, f64::from(iv) * 799.0 / 20.0];
                let u = k.undistort_pixel(raw).unwrap();
                let back = k.distort_pixel(u.pixel_px);
                assert!((back[0] - raw[0]).abs() < 1e-9 && (back[1] - raw[1]).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn undistortion_jacobian_is_the_inverse_of_the_pixel_jacobian() {
        let k = lens();
        let raw = [1100.0, 90.0];
        let u = k.undistort_pixel(raw).unwrap();
        let h = 1e-4;
        let du = k.undistort_pixel([raw[0] + h, raw[1]]).unwrap().pixel_px;
        let dv = k.undistort_pixel([raw[0], raw[1] + h]).unwrap().pixel_px;
        let numeric = [
            [(du[0] - u.pixel_px[0]) / h, (dv[0] - u.pixel_px[0]) / h],
            [(du[1] - u.pixel_px[1]) / h, (dv[1] - u.pixel_px[1]) / h],
        ];
        for r in 0..2 {
            for c in 0..2 {
                assert!(
                    (u.jacobian[r][c] - numeric[r][c]).abs() < 1e-5,
                    "{:?} vs {numeric:?}",
                    u.jacobian
                );
            }
        }
    }

    #[test]
    fn zero_distortion_is_the_identity_and_far_pixels_are_refused() {
        let mut k = lens();
        k.distortion = Distortion::default();
        let u = k.undistort_pixel([3.0, 4.0]).unwrap();
        assert_eq!(u, UndistortedPixel::identity([3.0, 4.0]));
        k.distortion = Distortion::from_array([-0.9, 0.0, 0.0, 0.0, 0.0]);
        assert!(k.undistort_pixel([-4000.0, 3000.0]).is_err());
    }
}
