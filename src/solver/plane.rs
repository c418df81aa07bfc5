//! The paper's formulas on a validated [`Calibration`]: a box measured in the undistorted image,
//! its on-desk distance by Eq. 7 or by the table plane (the pixel ray meeting `n·X + H = 0`), the
//! in-air distance by Eq. 11 as corrected in the file contract, and the 3D point by Eq. 12.
//! Eq. 13 (L from L′) is computed once, when the profile is validated (see [`calibration`]).
//!
//! Each depth comes with its first-order σ; the propagation itself is in [`uncertainty`].
//!
//! [`calibration`]: crate::solver::calibration
//! [`uncertainty`]: crate::solver::uncertainty

use crate::solver::calibration::Calibration;
use crate::solver::camera::UndistortedPixel;
use crate::solver::error::DetectionError;
use crate::solver::profile::DistanceModel;
use crate::solver::uncertainty::{self, DepthReading};

/// A contact point closer than this to the table's horizon row (pixels) has no on-desk distance.
pub const HORIZON_MARGIN_PX: f64 = 1e-3;

/// Box coordinates beyond this magnitude are refused: no image is that large, and products of such
/// coordinates overflow (found by fuzzing: a box edge at 1.2e237 px gave an infinite range).
pub const MAX_BOX_COORD_PX: f64 = 1e7;

/// A box whose bottom edge is narrower than this after undistortion (pixels) is refused: no
/// detector draws one, and Eq. 11's width ratio against it underflows (found by fuzzing: a desk
/// reference 6.6e-322 px wide gave a lifted object a depth of 0 ± 0).
pub const MIN_BOX_WIDTH_PX: f64 = 1e-3;

/// One box measured for the geometry: its contact point and bottom-edge width, undistorted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxMeasurement {
    /// Bottom-centre `((x0+x1)/2, y1)`, undistorted pixels.
    pub contact_px: [f64; 2],
    /// Variance of the contact row from box-edge noise, px².
    pub var_contact_v_px2: f64,
    /// Variance of the contact column from box-edge noise, px².
    pub var_contact_u_px2: f64,
    /// Covariance of the contact column and row (through the undistortion), px².
    pub cov_contact_uv_px2: f64,
    /// Width of the bottom edge between the undistorted `(x0, y1)` and `(x1, y1)`, pixels.
    pub bottom_width_px: f64,
    /// Variance of that width from box-edge noise, px².
    pub var_bottom_width_px2: f64,
}

/// The 3D position of a contact point (Eq. 12).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Position {
    /// `D · K⁻¹ (u, v, 1)ᵀ`, camera frame (RDF), metres.
    pub point_in_camera_m: [f64; 3],
    /// `world_from_camera · point_in_camera_m`, metres: the World frame, or with `[robot]` the
    /// robot's base frame (`robot_from_world · table_world_from_camera · point_in_camera_m`).
    pub point_in_world_m: [f64; 3],
    /// Euclidean distance from the camera centre, metres.
    pub range_m: f64,
}

impl Calibration {
    /// The on-desk depth of a measured box with the profile's model (Eq. 7 or the plane).
    ///
    /// # Errors
    /// [`DetectionError::AboveHorizon`] when the contact point is not on the table in front.
    #[inline]
    pub fn depth_on_table(&self, m: &BoxMeasurement) -> Result<DepthReading, DetectionError> {
        match self.model {
            DistanceModel::Marker => self.depth_on_desk(m.contact_px[1], m.var_contact_v_px2),
            DistanceModel::Plane => self.depth_on_plane(m),
        }
    }

    /// The plane model: the undistorted pixel ray `r = K⁻¹ (u, v, 1)` meets the table
    /// `n·X + H = 0` at `depth = −H / (n·r)`; no hit when `n·r ≥ 0` (at or above the horizon).
    /// σ from the contact point's noise and the `[uncertainty]` of H, θ and φ.
    ///
    /// # Errors
    /// [`DetectionError::AboveHorizon`]; without intrinsics [`DetectionError::NonFinite`] (the
    /// profile validation never lets that happen).
    pub fn depth_on_plane(&self, m: &BoxMeasurement) -> Result<DepthReading, DetectionError> {
        let Some(k) = self.intrinsics.as_ref() else {
            return Err(DetectionError::NonFinite {
                quantity: "ray (no intrinsics)",
            });
        };
        let [u, v] = m.contact_px;
        let r = [
            (u - k.cx_px) * self.inv_focal_px[0],
            (v - k.cy_px) * self.inv_focal_px[1],
            1.0,
        ];
        let n = self.normal_in_camera;
        let s = n[0] * r[0] + n[1] * r[1] + n[2] * r[2];
        // Within HORIZON_MARGIN_PX of the horizon counts as on it.
        let ds_per_px = (n[0] * self.inv_focal_px[0]).hypot(n[1] * self.inv_focal_px[1]);
        if !(s < -HORIZON_MARGIN_PX * ds_per_px) {
            return Err(DetectionError::AboveHorizon { bottom_v_px: v });
        }
        let h = self.camera_height_m;
        let depth_m = -h / s;
        if !depth_m.is_finite() {
            return Err(DetectionError::NonFinite { quantity: "depth" });
        }
        let var = self.var_depth_on_plane(
            r,
            depth_m,
            m.var_contact_u_px2,
            m.var_contact_v_px2,
            m.cov_contact_uv_px2,
        );
        DepthReading::from_variance(depth_m, var)
    }

    /// Undistort a raw pixel (identity without intrinsics).
    ///
    /// # Errors
    /// [`DetectionError::Undistort`] outside the lens model's invertible region.
    #[inline]
    pub fn undistort(&self, raw_px: [f64; 2]) -> Result<UndistortedPixel, DetectionError> {
        match &self.intrinsics {
            None => Ok(UndistortedPixel::identity(raw_px)),
            Some(k) => k.undistort_pixel(raw_px),
        }
    }

    /// Measure a raw box `[x0, y0, x1, y1]`: its undistorted contact point (bottom centre) and the
    /// width of its undistorted bottom edge, with their variances from `box_edge_px` noise.
    ///
    /// # Errors
    /// [`DetectionError::BadBox`], [`DetectionError::ZeroWidth`], [`DetectionError::Undistort`].
    #[inline]
    pub fn measure_box(&self, bbox_xyxy_px: [f64; 4]) -> Result<BoxMeasurement, DetectionError> {
        let [x0, y0, x1, y1] = bbox_xyxy_px;
        if !bbox_xyxy_px.iter().all(|v| v.is_finite()) {
            return Err(DetectionError::BadBox {
                reason: "must be four finite numbers",
            });
        }
        if !bbox_xyxy_px.iter().all(|v| v.abs() <= MAX_BOX_COORD_PX) {
            return Err(DetectionError::BadBox {
                reason: "must lie within ±10 000 000 px (no image is that large)",
            });
        }
        if !(x0 < x1 && y0 <= y1) {
            return Err(DetectionError::BadBox {
                reason: "must have x0 < x1 and y0 <= y1",
            });
        }
        let contact = self.undistort([0.5 * (x0 + x1), y1])?;
        let left = self.undistort([x0, y1])?;
        let right = self.undistort([x1, y1])?;
        let bottom_width_px = right.pixel_px[0] - left.pixel_px[0];
        if !(bottom_width_px >= MIN_BOX_WIDTH_PX) {
            return Err(DetectionError::ZeroWidth);
        }
        let var = uncertainty::box_edge_variances(
            self.uncertainty.box_edge_px,
            contact.jacobian,
            left.jacobian,
            right.jacobian,
        );
        Ok(BoxMeasurement {
            contact_px: contact.pixel_px,
            var_contact_v_px2: var.contact_v_px2,
            var_contact_u_px2: var.contact_u_px2,
            cov_contact_uv_px2: var.contact_uv_px2,
            bottom_width_px,
            var_bottom_width_px2: var.bottom_width_px2,
        })
    }

    /// Eq. 7: `D_desk = L / (sec θ − (W/H) · (Δv_mo/Δu_mark) · (fx/fy))`, with
    /// `Δv_mo = v_mark − v_obj`, for an undistorted contact row, and its first-order σ from the
    /// contact row's variance, the marker clicks and the `[uncertainty]` of H, θ, W, L′, X_camera.
    ///
    /// # Errors
    /// [`DetectionError::AboveHorizon`] when the denominator is ≤ 0; [`DetectionError::NoMarker`]
    /// for a plane profile without a marker.
    #[inline]
    pub fn depth_on_desk(
        &self,
        contact_v_px: f64,
        var_contact_v_px2: f64,
    ) -> Result<DepthReading, DetectionError> {
        let Some(mp) = &self.marker else {
            return Err(DetectionError::NoMarker);
        };
        let dv = mp.reading.bottom_v_px - contact_v_px;
        let c = mp.c_per_px;
        let k = c * dv;
        let den = self.sec_tilt - k;
        // At or above the horizon: within HORIZON_MARGIN_PX of its row counts as on it (one pixel
        // of Δv_mo moves the denominator by c).
        if !(den > HORIZON_MARGIN_PX * c) {
            return Err(DetectionError::AboveHorizon {
                bottom_v_px: contact_v_px,
            });
        }
        let inv_den = 1.0 / den;
        let depth_m = mp.l_m * inv_den;
        if !depth_m.is_finite() {
            return Err(DetectionError::NonFinite { quantity: "depth" });
        }
        let var = self.var_depth_on_desk(mp, depth_m, inv_den, k, var_contact_v_px2);
        DepthReading::from_variance(depth_m, var)
    }

    /// Eq. 11 as corrected in the file contract: `D_air = D_desk · Δu_desk / Δu_air`, with the
    /// relative variances of the desk reading and of both widths added (first order).
    ///
    /// # Errors
    /// [`DetectionError::ZeroWidth`] for a width under [`MIN_BOX_WIDTH_PX`].
    #[inline]
    pub fn depth_in_air(
        desk: DepthReading,
        desk_width_px: f64,
        var_desk_width_px2: f64,
        air_width_px: f64,
        var_air_width_px2: f64,
    ) -> Result<DepthReading, DetectionError> {
        if !(desk_width_px >= MIN_BOX_WIDTH_PX && air_width_px >= MIN_BOX_WIDTH_PX) {
            return Err(DetectionError::ZeroWidth);
        }
        let depth_m = desk.depth_m * desk_width_px / air_width_px;
        let sigma_depth_m = uncertainty::sigma_in_air(
            depth_m,
            desk,
            desk_width_px,
            var_desk_width_px2,
            air_width_px,
            var_air_width_px2,
        );
        if !(depth_m.is_finite() && sigma_depth_m.is_finite()) {
            return Err(DetectionError::NonFinite { quantity: "depth" });
        }
        Ok(DepthReading {
            depth_m,
            sigma_depth_m,
        })
    }

    /// Eq. 12: the undistorted contact pixel back-projected to `depth_m`, in the camera and world
    /// frames (the robot's frame with `[robot]`). `None` without intrinsics (no `K`).
    #[inline]
    pub fn position(&self, contact_px: [f64; 2], depth_m: f64) -> Option<Position> {
        let k = self.intrinsics.as_ref()?;
        let point_in_camera_m = [
            depth_m * (contact_px[0] - k.cx_px) * self.inv_focal_px[0],
            depth_m * (contact_px[1] - k.cy_px) * self.inv_focal_px[1],
            depth_m,
        ];
        self.position_of_camera_point(point_in_camera_m)
    }

    /// A camera-frame point (metres) with its World point (the output frame: the robot's with
    /// `[robot]`) and range; `None` without intrinsics (the same condition as [`Self::position`]).
    pub fn position_of_camera_point(&self, point_in_camera_m: [f64; 3]) -> Option<Position> {
        self.intrinsics.as_ref()?;
        let point_in_world_m = self.output_from_camera.transform_point(point_in_camera_m);
        let [x, y, z] = point_in_camera_m;
        Some(Position {
            point_in_camera_m,
            point_in_world_m,
            range_m: (x * x + y * y + z * z).sqrt(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::calibration::tests::profile;

    #[test]
    fn huge_box_coordinates_are_refused_not_overflowed() {
        // Found by the fuzzer: range_m came out infinite for this box.
        let cal = profile("").validate().unwrap();
        let e = cal
            .measure_box([0.0, 0.0, 1.204_769_300_117_430_3e237, 0.0])
            .unwrap_err();
        assert!(matches!(e, DetectionError::BadBox { .. }), "{e}");
        assert!(cal.measure_box([-1e7, 0.0, 1e7, 10.0]).is_ok());
    }

    #[test]
    fn eq11_is_the_width_ratio_not_its_inverse() {
        let desk = DepthReading {
            depth_m: 1.0,
            sigma_depth_m: 0.01,
        };
        let air = Calibration::depth_in_air(desk, 50.0, 2.0, 100.0, 2.0).unwrap();
        assert!(
            (air.depth_m - 0.5).abs() < 1e-15,
            "twice as wide is half as far"
        );
        assert!(Calibration::depth_in_air(desk, 50.0, 2.0, 0.0, 2.0).is_err());
    }
}
