//! Typed errors of the solver: one variant per reason, carrying the field and the value.

use thiserror::Error;

/// Why a profile was refused. Every message names the field (as `section.key`) and the rule.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ProfileError {
    /// The text is not TOML, or a value has the wrong type, or a required key is missing.
    #[error("profile is not a valid deskrange profile: {0}")]
    Syntax(String),
    /// The `schema` key is absent.
    #[error("schema is missing: the first line of a profile must be schema = \"{expected}\"")]
    MissingSchema {
        /// The schema this version reads.
        expected: &'static str,
    },
    /// The `schema` key names a schema this version does not read.
    #[error("unknown schema \"{found}\": this deskrange reads \"{expected}\"")]
    UnknownSchema {
        /// What the file says.
        found: String,
        /// The schema this version reads.
        expected: &'static str,
    },
    /// A required `[section]` is absent.
    #[error("[{0}] is missing: a profile needs it")]
    MissingSection(&'static str),
    /// A value breaks a rule (`workspace.camera_height_m must be > 0, got -0.5`).
    #[error("{field} must be {rule}, got {value}")]
    Invalid {
        /// `section.key` of the value.
        field: String,
        /// The rule it breaks, phrased to follow "must be".
        rule: String,
        /// The offending value as text (`NaN` and `inf` included).
        value: String,
    },
    /// The `[marker]` section has neither or both of its two forms.
    #[error(
        "[marker] must give either left_px and right_px (the clicked ends of its bottom edge) or width_px and bottom_v_px, {0}"
    )]
    MarkerForm(&'static str),
}

impl ProfileError {
    /// Shorthand for [`ProfileError::Invalid`].
    pub fn invalid(
        field: impl Into<String>,
        rule: impl Into<String>,
        value: impl std::fmt::Display,
    ) -> Self {
        Self::Invalid {
            field: field.into(),
            rule: rule.into(),
            value: value.to_string(),
        }
    }
}

/// Why one detection has no result. The run goes on; the result row says this reason.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum DetectionError {
    /// The box bottom is at or above the table's horizon in the image (Eq. 7 denominator ≤ 0).
    #[error("box bottom is at or above the table horizon (row {bottom_v_px:.2} px)")]
    AboveHorizon {
        /// The undistorted row of the contact point.
        bottom_v_px: f64,
    },
    /// An in-air detection whose track has never been seen on the desk.
    #[error("in-air detection has no desk reference: track {track} was never seen on the desk")]
    NoDeskReference {
        /// The track id, or `none` for an untracked detection.
        track: String,
    },
    /// The box is not a box.
    #[error("bbox_xyxy_px {reason}")]
    BadBox {
        /// What is wrong with it.
        reason: &'static str,
    },
    /// The box's bottom edge has no width after undistortion (under
    /// [`crate::solver::plane::MIN_BOX_WIDTH_PX`]: Eq. 11 would divide by it).
    #[error("box bottom edge is narrower than 0.001 px after undistortion (no width for Eq. 11)")]
    ZeroWidth,
    /// The iterative inverse of the lens distortion did not converge at this pixel.
    #[error(
        "pixel ({u_px:.2}, {v_px:.2}) lies outside the region where the lens distortion model can be inverted"
    )]
    Undistort {
        /// Column of the raw pixel.
        u_px: f64,
        /// Row of the raw pixel.
        v_px: f64,
    },
    /// Eq. 7 was asked of a plane profile that has no marker (W, L′ and `[marker]` absent).
    #[error("the marker model (Eq. 7) needs a marker, and this plane profile has none")]
    NoMarker,
    /// A hand read by its landmarks needs the intrinsics (`[camera]`).
    #[error("a hand's distance from its landmarks needs the intrinsics ([camera])")]
    NoIntrinsics,
    /// A computed quantity was not finite (never printed; reported as this error instead).
    #[error("the {quantity} came out non-finite")]
    NonFinite {
        /// Which quantity.
        quantity: &'static str,
    },
}
