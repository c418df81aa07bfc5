//! The calibration health check of a validated profile: the clicked marker against the table plane
//! the typed θ and φ give ([`marker_residuals`]), and the θ (and φ) the marker itself implies
//! ([`estimate_tilt_roll`]). `deskrange profile check` and the app's check section both show this.

use crate::solver::Calibration;
use crate::solver::sheet::{
    HEALTH_WARN_PERCENT, MarkerGeometry, MarkerResiduals, PlaneError, estimate_tilt_roll,
    marker_residuals,
};

/// Why a profile cannot be checked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum HealthError {
    /// No `[camera]`: the plane model needs K to intersect pixel rays with the table.
    #[error("the check needs [camera] intrinsics (the plane model intersects pixel rays)")]
    NoIntrinsics,
    /// A plane profile without a marker: nothing to check the plane against.
    #[error("the check needs a marker (W, L′ and [marker]); this plane profile has none")]
    NoMarker,
    /// No `marker.left_px` / `marker.right_px`.
    #[error("the check needs the marker's two clicked ends (marker.left_px, marker.right_px)")]
    NoMarkerEnds,
}

/// The marker as the plane model sees it: its undistorted clicked ends, W, L′ − X_camera and H.
///
/// # Errors
/// [`HealthError::NoMarker`] without a marker, [`HealthError::NoMarkerEnds`] when the profile
/// has no clicked ends.
pub fn marker_geometry(cal: &Calibration) -> Result<MarkerGeometry, HealthError> {
    let (Some(marker), Some(width_m), Some(distance_m)) =
        (cal.marker(), cal.marker_width_m(), cal.marker_distance_m())
    else {
        return Err(HealthError::NoMarker);
    };
    let ends_px = marker.ends_px.ok_or(HealthError::NoMarkerEnds)?;
    Ok(MarkerGeometry {
        ends_px,
        width_m,
        forward_m: distance_m - cal.camera_offset_m(),
        camera_height_m: cal.camera_height_m(),
    })
}

/// The health check's findings.
#[derive(Debug, Clone, PartialEq)]
pub struct HealthCheck {
    /// The marker checked.
    pub marker: MarkerGeometry,
    /// The typed tilt θ, radians.
    pub tilt_rad: f64,
    /// The typed roll φ, radians.
    pub roll_rad: f64,
    /// The marker constraints' residuals at the typed θ and φ (`None`: a marker end lies above
    /// the horizon there).
    pub residuals: Option<MarkerResiduals>,
    /// θ, φ (radians) and the residuals left, estimated from the marker starting at the typed θ
    /// (φ held at the typed value when the check was asked for a fixed roll).
    pub estimate: Result<(f64, f64, MarkerResiduals), PlaneError>,
}

impl HealthCheck {
    /// How far the plane puts the marker from L′ − X_camera at the typed θ, φ: per cent of that
    /// distance, unsigned.
    pub fn distance_percent(&self) -> Option<f64> {
        self.residuals
            .map(|r| 100.0 * r.distance_m.abs() / self.marker.forward_m.abs())
    }

    /// About how much using the estimate would move distances at the marker, per cent (signed).
    pub fn estimate_shift_percent(&self) -> Option<f64> {
        self.residuals
            .map(|r| -100.0 * r.distance_m / self.marker.forward_m)
    }

    /// Whether the marker and the typed θ, φ disagree by more than [`HEALTH_WARN_PERCENT`].
    pub fn warns(&self) -> bool {
        self.distance_percent()
            .is_some_and(|p| p > HEALTH_WARN_PERCENT)
    }
}

/// Check a calibration: residuals at its θ, φ and the estimate from the marker (with φ held at
/// the profile's value when `fixed_roll`).
///
/// # Errors
/// No intrinsics, or no clicked marker ends.
pub fn health_check(cal: &Calibration, fixed_roll: bool) -> Result<HealthCheck, HealthError> {
    let k = cal.intrinsics().ok_or(HealthError::NoIntrinsics)?;
    let marker = marker_geometry(cal)?;
    let (tilt_rad, roll_rad) = (cal.tilt_rad(), cal.roll_rad());
    Ok(HealthCheck {
        marker,
        tilt_rad,
        roll_rad,
        residuals: marker_residuals(k, &marker, tilt_rad, roll_rad),
        estimate: estimate_tilt_roll(k, &marker, tilt_rad, fixed_roll.then_some(roll_rad)),
    })
}
