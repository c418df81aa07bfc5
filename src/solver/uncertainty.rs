//! First-order uncertainty: how the noise of the box edges, the marker clicks and the operator's
//! `[uncertainty]` (H, θ, φ, W, L′, X_camera) reaches each distance of [`plane`].
//!
//! Every σ is `sqrt(Σ (∂D/∂x · σ_x)²)` (plus the covariance terms where two inputs share a noise
//! source), with the partial derivatives written out next to the formula they differentiate.
//! The marker clicks' own covariance (Δu_mark, v_mark) is computed where the marker is read, in
//! [`validate`].
//!
//! [`plane`]: crate::solver::plane
//! [`validate`]: crate::solver::validate

use crate::solver::calibration::{Calibration, MarkerPart};
use crate::solver::error::DetectionError;

/// A depth with its first-order standard deviation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthReading {
    /// D: distance to the camera plane (camera-frame z), metres.
    pub depth_m: f64,
    /// First-order standard deviation of `depth_m`, metres.
    pub sigma_depth_m: f64,
}

impl DepthReading {
    /// A depth and the variance of its first-order propagation.
    ///
    /// # Errors
    /// [`DetectionError::NonFinite`] when the σ is not finite.
    pub(super) fn from_variance(depth_m: f64, var_m2: f64) -> Result<Self, DetectionError> {
        let sigma_depth_m = var_m2.max(0.0).sqrt();
        if !sigma_depth_m.is_finite() {
            return Err(DetectionError::NonFinite {
                quantity: "depth uncertainty",
            });
        }
        Ok(Self {
            depth_m,
            sigma_depth_m,
        })
    }
}

/// The variances of a box's measured quantities from `box_edge_px` noise on each edge, carried
/// through the undistortion's Jacobians, px².
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct BoxEdgeVariances {
    /// Variance of the contact row.
    pub(super) contact_v_px2: f64,
    /// Variance of the contact column.
    pub(super) contact_u_px2: f64,
    /// Covariance of the contact column and row.
    pub(super) contact_uv_px2: f64,
    /// Variance of the bottom edge's width.
    pub(super) bottom_width_px2: f64,
}

/// The variances of a box's contact point (bottom centre) and bottom-edge width, from the
/// Jacobians `∂(u, v)_undistorted / ∂(u, v)_raw` at the contact point and at the two bottom
/// corners, for a σ of `box_edge_px` on each box edge.
pub(super) fn box_edge_variances(
    box_edge_px: f64,
    contact: [[f64; 2]; 2],
    left: [[f64; 2]; 2],
    right: [[f64; 2]; 2],
) -> BoxEdgeVariances {
    let var_edge = box_edge_px * box_edge_px;
    let j = contact;
    // The contact column is the mean of two edges (σ²/2), its row one edge (σ²).
    let contact_v_px2 = var_edge * (0.5 * j[1][0] * j[1][0] + j[1][1] * j[1][1]);
    let contact_u_px2 = var_edge * (0.5 * j[0][0] * j[0][0] + j[0][1] * j[0][1]);
    let contact_uv_px2 = var_edge * (0.5 * j[0][0] * j[1][0] + j[0][1] * j[1][1]);
    let (jl, jr) = (left, right);
    let shared_row = jr[0][1] - jl[0][1];
    let bottom_width_px2 =
        var_edge * (jr[0][0] * jr[0][0] + jl[0][0] * jl[0][0] + shared_row * shared_row);
    BoxEdgeVariances {
        contact_v_px2,
        contact_u_px2,
        contact_uv_px2,
        bottom_width_px2,
    }
}

/// Eq. 11's σ: `D_air` times the root of the summed relative variances of the desk reading and of
/// both widths (first order).
pub(super) fn sigma_in_air(
    depth_m: f64,
    desk: DepthReading,
    desk_width_px: f64,
    var_desk_width_px2: f64,
    air_width_px: f64,
    var_air_width_px2: f64,
) -> f64 {
    let rel_var = (desk.sigma_depth_m / desk.depth_m).powi(2)
        + var_desk_width_px2 / (desk_width_px * desk_width_px)
        + var_air_width_px2 / (air_width_px * air_width_px);
    depth_m * rel_var.max(0.0).sqrt()
}

impl Calibration {
    /// Whether any of H, θ, W, L′, X_camera has a stated σ.
    fn has_operator_uncertainty(&self) -> bool {
        let u = &self.uncertainty;
        u.marker_width_m > 0.0
            || u.camera_height_m > 0.0
            || self.sigma_tilt_rad > 0.0
            || self.var_l_prime_m2 > 0.0
    }

    /// The variance of Eq. 7's `D = L / den`, `den = sec θ − k`, `k = c·Δv_mo`, from the contact
    /// row's variance, the marker clicks and the `[uncertainty]` of H, θ, W, L′, X_camera, m².
    pub(super) fn var_depth_on_desk(
        &self,
        mp: &MarkerPart,
        depth_m: f64,
        inv_den: f64,
        k: f64,
        var_contact_v_px2: f64,
    ) -> f64 {
        let m = &mp.reading;
        let c = mp.c_per_px;
        // Partial derivatives of D (q = D/den): one division per detection.
        let q = depth_m * inv_den;
        let qk = q * k;
        let g_v_mark = q * c; // ∂D/∂v_mark = −∂D/∂v_obj
        let g_width = -qk * mp.inv_width_px; // ∂D/∂Δu_mark
        let u = &self.uncertainty;
        let mut var = g_v_mark * g_v_mark * (var_contact_v_px2 + m.var_bottom_v_px2)
            + g_width * g_width * m.var_width_px2
            + 2.0 * g_v_mark * g_width * m.cov_v_width_px2;
        if self.has_operator_uncertainty() {
            let g_w = qk / mp.width_m; // ∂D/∂W
            // ∂D/∂H (L depends on H through Eq. 13)
            let g_h = (self.tan_tilt - depth_m * k / self.camera_height_m) * inv_den;
            let g_tilt = (self.camera_height_m * self.sec_tilt * self.sec_tilt
                - depth_m * self.sec_tilt * self.tan_tilt)
                * inv_den; // ∂D/∂θ
            // ∂D/∂L′ = −∂D/∂X_camera = 1/den
            var += (g_w * u.marker_width_m).powi(2)
                + (g_h * u.camera_height_m).powi(2)
                + (g_tilt * self.sigma_tilt_rad).powi(2)
                + inv_den * inv_den * self.var_l_prime_m2;
        }
        var
    }

    /// The variance of the plane model's `D = −H / (n·r)` for the ray `r = K⁻¹ (u, v, 1)`, from the
    /// contact point's (co)variances and the `[uncertainty]` of H, θ and φ, m².
    pub(super) fn var_depth_on_plane(
        &self,
        r: [f64; 3],
        depth_m: f64,
        var_contact_u_px2: f64,
        var_contact_v_px2: f64,
        cov_contact_uv_px2: f64,
    ) -> f64 {
        let dot = |a: [f64; 3]| a[0] * r[0] + a[1] * r[1] + a[2] * r[2];
        let n = self.normal_in_camera;
        let h = self.camera_height_m;
        // ∂D/∂s = D²/H; s depends on u, v (through r), θ and φ (through n).
        let g = depth_m * depth_m / h;
        let gu = g * n[0] * self.inv_focal_px[0];
        let gv = g * n[1] * self.inv_focal_px[1];
        let un = &self.uncertainty;
        gu * gu * var_contact_u_px2
            + gv * gv * var_contact_v_px2
            + 2.0 * gu * gv * cov_contact_uv_px2
            + (depth_m / h * un.camera_height_m).powi(2)
            + (g * dot(self.dnormal_dtilt) * self.sigma_tilt_rad).powi(2)
            + (g * dot(self.dnormal_droll) * self.sigma_roll_rad).powi(2)
    }
}

/// The 3×3 covariance of a solved point in the World frame, m²: σ_depth along the pixel ray (the
/// distance's uncertainty moves the point along it) and `pixel_sigma_px` of box-edge noise across
/// it (`range / fx` per pixel).
pub fn point_covariance_in_world_m2(
    point_in_camera_m: [f64; 3],
    depth_m: f64,
    sigma_depth_m: f64,
    world_from_camera_rotation: &[[f64; 3]; 3],
    fx_px: f64,
    pixel_sigma_px: f64,
) -> [[f64; 3]; 3] {
    let mut c = [[0.0; 3]; 3];
    if !(depth_m > 0.0 && fx_px > 0.0) {
        return c;
    }
    // d point / d depth in the camera frame, turned into the World frame.
    let u_cam = point_in_camera_m.map(|v| v / depth_m);
    let m = world_from_camera_rotation;
    let u = m.map(|row| row[0] * u_cam[0] + row[1] * u_cam[1] + row[2] * u_cam[2]);
    let [x, y, z] = point_in_camera_m;
    let range_m = (x * x + y * y + z * z).sqrt();
    let sigma_lateral_m = range_m / fx_px * pixel_sigma_px;
    let norm2 = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).max(1e-300);
    for (i, (row, ui)) in c.iter_mut().zip(u).enumerate() {
        for (j, (v, uj)) in row.iter_mut().zip(u).enumerate() {
            let uu = ui * uj;
            let identity = if i == j { 1.0 } else { 0.0 };
            *v = sigma_depth_m * sigma_depth_m * uu
                + sigma_lateral_m * sigma_lateral_m * (identity - uu / norm2);
        }
    }
    c
}

#[cfg(test)]
mod tests {
    use crate::solver::calibration::Calibration;
    use crate::solver::calibration::tests::profile;

    #[test]
    fn operator_terms_of_sigma_match_finite_differences() {
        // For each operator input: σ² with only that input's σ stated, minus σ² with none, is
        // (∂D/∂input · σ)²; compare ∂D/∂input with a central difference of Eq. 7.
        let row = 650.0;
        let base = Calibration::from_profile(&profile("")).unwrap();
        let base_var = base.depth_on_desk(row, 1.0).unwrap().sigma_depth_m.powi(2);
        let cases = [
            ("camera_height_m", 0.6),
            ("camera_tilt_deg", 35.0),
            ("marker_width_m", 0.1),
            ("marker_distance_m", 0.9),
            ("camera_offset_m", 0.05),
        ];
        for (key, value) in cases {
            let sigma = 0.01 * value;
            let stated =
                Calibration::from_profile(&profile(&format!("[uncertainty]\n{key} = {sigma:?}\n")))
                    .unwrap();
            let var = stated
                .depth_on_desk(row, 1.0)
                .unwrap()
                .sigma_depth_m
                .powi(2);
            let analytic = (var - base_var).max(0.0).sqrt() / sigma;
            let h = 1e-6 * value;
            let at = |v: f64| {
                let mut p = profile("");
                let ws = p.workspace.as_mut().unwrap();
                match key {
                    "camera_height_m" => ws.camera_height_m = v,
                    "camera_tilt_deg" => ws.camera_tilt_deg = v,
                    "marker_width_m" => ws.marker_width_m = Some(v),
                    "marker_distance_m" => ws.marker_distance_m = Some(v),
                    _ => ws.camera_offset_m = v,
                }
                Calibration::from_profile(&p)
                    .unwrap()
                    .depth_on_desk(row, 0.0)
                    .unwrap()
                    .depth_m
            };
            let numeric = ((at(value + h) - at(value - h)) / (2.0 * h)).abs();
            assert!(
                (analytic - numeric).abs() <= 1e-4 * numeric.max(1e-3),
                "{key}: analytic {analytic} vs numeric {numeric}"
            );
        }
        // 1° of tilt is felt away from the marker's row (at the row where the optical axis meets
        // the table its first-order effect vanishes, since the clicked marker absorbs it).
        let tilted =
            Calibration::from_profile(&profile("[uncertainty]\ncamera_tilt_deg = 1.0\n")).unwrap();
        let d = tilted.depth_on_desk(row, 1.0).unwrap();
        let rel = (d.sigma_depth_m.powi(2) - base_var).sqrt() / d.depth_m;
        assert!(rel > 0.002 && rel < 0.1, "{rel}");
    }
}
