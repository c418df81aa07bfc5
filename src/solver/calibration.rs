//! A validated profile with its derived quantities, and the paper's formulas on it.
//!
//! Notation (paper → code): H `camera_height_m`, θ `tilt_rad`, W `marker_width_m`, L′
//! `marker_distance_m`, X_camera `camera_offset_m`, L `l_m` (Eq. 13), Δu_mark / v_mark
//! `marker.width_px` / `marker.bottom_v_px` (undistorted pixels).

use crate::solver::camera::{Distortion, Intrinsics, UndistortedPixel};
use crate::solver::error::{DetectionError, ProfileError};
use crate::solver::profile::{
    CameraSection, DistanceModel, MarkerSection, PROFILE_SCHEMA, Profile, UncertaintySection,
    WorkspaceSection,
};

/// Largest deviation from orthonormality accepted in the rotation block of an explicit
/// `world_from_camera` (rounded matrices, as in the file contract's example, pass and are used as
/// given).
pub const ROTATION_TOLERANCE: f64 = 0.01;

/// A contact point closer than this to the table's horizon row (pixels) has no on-desk distance.
pub const HORIZON_MARGIN_PX: f64 = 1e-3;

/// Box coordinates beyond this magnitude are refused: no image is that large, and products of such
/// coordinates overflow (found by fuzzing: a box edge at 1.2e237 px gave an infinite range).
pub const MAX_BOX_COORD_PX: f64 = 1e7;

/// A rigid transform `target_from_source`: `p_target = rotation · p_source + translation_m`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidTransform {
    /// 3×3 rotation, row-major.
    pub rotation: [[f64; 3]; 3],
    /// Translation, metres.
    pub translation_m: [f64; 3],
}

impl RigidTransform {
    /// Apply to a point.
    pub fn transform_point(&self, p: [f64; 3]) -> [f64; 3] {
        let r = &self.rotation;
        let t = &self.translation_m;
        [
            r[0][0] * p[0] + r[0][1] * p[1] + r[0][2] * p[2] + t[0],
            r[1][0] * p[0] + r[1][1] * p[1] + r[1][2] * p[2] + t[1],
            r[2][0] * p[0] + r[2][1] * p[1] + r[2][2] * p[2] + t[2],
        ]
    }

    /// As a 4×4 row-major matrix.
    pub fn to_matrix_row_major(&self) -> [f64; 16] {
        let r = &self.rotation;
        let t = &self.translation_m;
        [
            r[0][0], r[0][1], r[0][2], t[0], //
            r[1][0], r[1][1], r[1][2], t[1], //
            r[2][0], r[2][1], r[2][2], t[2], //
            0.0, 0.0, 0.0, 1.0,
        ]
    }

    /// The default World frame of the file contract for tilt θ, offset X_camera and height H:
    /// columns `x_cam = (0, −1, 0)`, `y_cam = (−sin θ, 0, −cos θ)`, `z_cam = (cos θ, 0, −sin θ)`,
    /// camera centre `(X_camera, 0, H)`.
    pub fn default_world_from_camera(
        tilt_rad: f64,
        camera_offset_m: f64,
        camera_height_m: f64,
    ) -> Self {
        let (s, c) = tilt_rad.sin_cos();
        Self {
            rotation: [[0.0, -s, c], [-1.0, 0.0, 0.0], [0.0, -c, -s]],
            translation_m: [camera_offset_m, 0.0, camera_height_m],
        }
    }

    /// The same camera rolled by φ about its optical axis:
    /// `world_from_camera(θ, φ) = world_from_camera(θ, 0) · Rz(φ)`.
    pub fn default_world_from_rolled_camera(
        tilt_rad: f64,
        roll_rad: f64,
        camera_offset_m: f64,
        camera_height_m: f64,
    ) -> Self {
        let mut t = Self::default_world_from_camera(tilt_rad, camera_offset_m, camera_height_m);
        let (s, c) = roll_rad.sin_cos();
        let rz = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]];
        let r0 = t.rotation;
        for (row, r0_row) in t.rotation.iter_mut().zip(r0) {
            for (j, out) in row.iter_mut().enumerate() {
                *out = r0_row
                    .iter()
                    .zip(rz)
                    .map(|(a, rz_row)| a * rz_row.get(j).copied().unwrap_or(0.0))
                    .sum();
            }
        }
        t
    }
}

/// The marker's bottom edge in the undistorted image, with its click-noise covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerReading {
    /// Δu_mark: width of the bottom edge, undistorted pixels.
    pub width_px: f64,
    /// v_mark: row of the bottom edge (mean of the two ends), undistorted pixels.
    pub bottom_v_px: f64,
    /// Variance of Δu_mark, px².
    pub var_width_px2: f64,
    /// Variance of v_mark, px².
    pub var_bottom_v_px2: f64,
    /// Covariance of v_mark and Δu_mark, px².
    pub cov_v_width_px2: f64,
    /// Undistorted ends `[left, right]` when the marker was given by its clicked ends.
    pub ends_px: Option<[[f64; 2]; 2]>,
}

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
    fn from_variance(depth_m: f64, var_m2: f64) -> Result<Self, DetectionError> {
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

/// The 3D position of a contact point (Eq. 12).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Position {
    /// `D · K⁻¹ (u, v, 1)ᵀ`, camera frame (RDF), metres.
    pub point_in_camera_m: [f64; 3],
    /// `world_from_camera · point_in_camera_m`, metres.
    pub point_in_world_m: [f64; 3],
    /// Euclidean distance from the camera centre, metres.
    pub range_m: f64,
}

/// A validated profile: every input checked, every derived quantity computed once.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    intrinsics: Option<Intrinsics>,
    camera_height_m: f64,
    tilt_rad: f64,
    marker_width_m: f64,
    marker_distance_m: f64,
    camera_offset_m: f64,
    l_m: f64,
    sec_tilt: f64,
    tan_tilt: f64,
    aspect_fx_over_fy: f64,
    marker: MarkerReading,
    world_from_camera: RigidTransform,
    uncertainty: UncertaintySection,
    /// σ of θ, radians.
    sigma_tilt_rad: f64,
    /// φ, radians.
    roll_rad: f64,
    /// σ of φ, radians.
    sigma_roll_rad: f64,
    /// The on-desk model in force.
    model: DistanceModel,
    /// The table's upward normal in camera coordinates, `n = (−sin φ cos θ, −cos φ cos θ, −sin θ)`,
    /// and its derivatives by θ and φ.
    normal_in_camera: [f64; 3],
    dnormal_dtilt: [f64; 3],
    dnormal_droll: [f64; 3],
    /// `c = (W/H)·(fx/fy)/Δu_mark`, so that Eq. 7's `k = c·Δv_mo` (per pixel of Δv_mo).
    c_per_px: f64,
    /// `1 / Δu_mark`.
    inv_marker_width_px: f64,
    /// `1 / fx`, `1 / fy` (1 without intrinsics).
    inv_focal_px: [f64; 2],
    /// σ² of L′ and X_camera together (they enter Eq. 13 with the same weight).
    var_l_prime_m2: f64,
}

fn finite(field: &str, value: f64) -> Result<f64, ProfileError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(ProfileError::invalid(field, "a finite number", value))
    }
}

fn positive(field: &str, value: f64) -> Result<f64, ProfileError> {
    let value = finite(field, value)?;
    if value > 0.0 {
        Ok(value)
    } else {
        Err(ProfileError::invalid(field, "> 0", value))
    }
}

fn non_negative(field: &str, value: f64) -> Result<f64, ProfileError> {
    let value = finite(field, value)?;
    if value >= 0.0 {
        Ok(value)
    } else {
        Err(ProfileError::invalid(field, ">= 0", value))
    }
}

fn validate_camera(camera: &CameraSection) -> Result<Intrinsics, ProfileError> {
    if camera.width_px == 0 {
        return Err(ProfileError::invalid("camera.width_px", "> 0", 0));
    }
    if camera.height_px == 0 {
        return Err(ProfileError::invalid("camera.height_px", "> 0", 0));
    }
    let distortion = match camera.distortion.as_deref() {
        None => Distortion::default(),
        Some(list) => {
            if !(list.len() == 4 || list.len() == 5) {
                return Err(ProfileError::invalid(
                    "camera.distortion",
                    "4 or 5 coefficients (k1 k2 p1 p2 [k3], OpenCV order)",
                    format!("{} coefficients", list.len()),
                ));
            }
            let mut c = [0.0; 5];
            for (slot, (i, value)) in c.iter_mut().zip(list.iter().enumerate()) {
                *slot = finite(&format!("camera.distortion[{i}]"), *value)?;
            }
            Distortion::from_array(c)
        }
    };
    Ok(Intrinsics {
        width_px: camera.width_px,
        height_px: camera.height_px,
        fx_px: positive("camera.fx_px", camera.fx_px)?,
        fy_px: positive("camera.fy_px", camera.fy_px)?,
        cx_px: finite("camera.cx_px", camera.cx_px)?,
        cy_px: finite("camera.cy_px", camera.cy_px)?,
        distortion,
    })
}

fn undistort_click(
    intrinsics: Option<&Intrinsics>,
    field: &str,
    raw: [f64; 2],
) -> Result<UndistortedPixel, ProfileError> {
    finite(&format!("{field}[0]"), raw[0])?;
    finite(&format!("{field}[1]"), raw[1])?;
    match intrinsics {
        None => Ok(UndistortedPixel::identity(raw)),
        Some(k) => k.undistort_pixel(raw).map_err(|_| {
            ProfileError::invalid(
                field,
                "inside the region where the lens distortion can be inverted",
                format!("[{}, {}]", raw[0], raw[1]),
            )
        }),
    }
}

fn validate_marker(
    marker: &MarkerSection,
    intrinsics: Option<&Intrinsics>,
    click_sigma_px: f64,
) -> Result<MarkerReading, ProfileError> {
    let var_click = click_sigma_px * click_sigma_px;
    let by_ends = marker.left_px.is_some() || marker.right_px.is_some();
    let direct = marker.width_px.is_some() || marker.bottom_v_px.is_some();
    match (by_ends, direct) {
        (true, true) => Err(ProfileError::MarkerForm("not both")),
        (false, false) => Err(ProfileError::MarkerForm("and it gives neither")),
        (true, false) => {
            let (Some(left), Some(right)) = (marker.left_px, marker.right_px) else {
                return Err(ProfileError::MarkerForm("and it gives only one end"));
            };
            let l = undistort_click(intrinsics, "marker.left_px", left)?;
            let r = undistort_click(intrinsics, "marker.right_px", right)?;
            let signed_width = r.pixel_px[0] - l.pixel_px[0];
            let width_px = signed_width.abs();
            if !(width_px > 0.0) {
                return Err(ProfileError::invalid(
                    "marker width in pixels (|right_px.u − left_px.u|, undistorted)",
                    "> 0",
                    width_px,
                ));
            }
            let s = signed_width.signum();
            let (jl, jr) = (l.jacobian, r.jacobian);
            let row_u = |j: [[f64; 2]; 2]| j[0][0] * j[0][0] + j[0][1] * j[0][1];
            let row_v = |j: [[f64; 2]; 2]| j[1][0] * j[1][0] + j[1][1] * j[1][1];
            let uv = |j: [[f64; 2]; 2]| j[1][0] * j[0][0] + j[1][1] * j[0][1];
            Ok(MarkerReading {
                width_px,
                bottom_v_px: 0.5 * (l.pixel_px[1] + r.pixel_px[1]),
                var_width_px2: var_click * (row_u(jl) + row_u(jr)),
                var_bottom_v_px2: 0.25 * var_click * (row_v(jl) + row_v(jr)),
                cov_v_width_px2: 0.5 * s * var_click * (uv(jr) - uv(jl)),
                ends_px: Some([l.pixel_px, r.pixel_px]),
            })
        }
        (false, true) => {
            let (Some(width_px), Some(bottom_v_px)) = (marker.width_px, marker.bottom_v_px) else {
                return Err(ProfileError::MarkerForm(
                    "and width_px and bottom_v_px must come together",
                ));
            };
            // Treated as if measured from two clicks: Δu from two ends, v as their mean.
            Ok(MarkerReading {
                width_px: positive("marker.width_px", width_px)?,
                bottom_v_px: finite("marker.bottom_v_px", bottom_v_px)?,
                var_width_px2: 2.0 * var_click,
                var_bottom_v_px2: 0.5 * var_click,
                cov_v_width_px2: 0.0,
                ends_px: None,
            })
        }
    }
}

fn validate_world_from_camera(matrix: &[f64]) -> Result<RigidTransform, ProfileError> {
    const FIELD: &str = "world_from_camera.matrix";
    let Ok(m) = <[f64; 16]>::try_from(matrix) else {
        return Err(ProfileError::invalid(
            FIELD,
            "16 numbers (4×4, row-major)",
            format!("{} numbers", matrix.len()),
        ));
    };
    for (i, v) in m.iter().enumerate() {
        finite(&format!("{FIELD}[{i}]"), *v)?;
    }
    let last_row = [m[12], m[13], m[14], m[15]];
    let is_last_row = last_row
        .iter()
        .zip([0.0, 0.0, 0.0, 1.0])
        .all(|(a, b): (&f64, f64)| (a - b).abs() <= f64::EPSILON);
    if !is_last_row {
        return Err(ProfileError::invalid(
            FIELD,
            "a rigid transform whose last row is [0, 0, 0, 1]",
            format!("{last_row:?}"),
        ));
    }
    let rotation = [[m[0], m[1], m[2]], [m[4], m[5], m[6]], [m[8], m[9], m[10]]];
    let column = |j: usize| rotation.map(|row| row.get(j).copied().unwrap_or(0.0));
    let mut worst: f64 = 0.0;
    for i in 0..3 {
        for j in 0..3 {
            let dot: f64 = column(i).iter().zip(column(j)).map(|(a, b)| a * b).sum();
            let expected = if i == j { 1.0 } else { 0.0 };
            worst = worst.max((dot - expected).abs());
        }
    }
    let r = &rotation;
    let det = r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
        - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
        + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]);
    if worst > ROTATION_TOLERANCE || det <= 0.0 {
        return Err(ProfileError::invalid(
            FIELD,
            format!(
                "a rigid transform (rotation block orthonormal to within {ROTATION_TOLERANCE}, determinant +1)"
            ),
            format!("max |RᵀR − I| = {worst:.4}, det = {det:.4}"),
        ));
    }
    Ok(RigidTransform {
        rotation,
        translation_m: [m[3], m[7], m[11]],
    })
}

fn validate_uncertainty(u: &UncertaintySection) -> Result<UncertaintySection, ProfileError> {
    Ok(UncertaintySection {
        camera_height_m: non_negative("uncertainty.camera_height_m", u.camera_height_m)?,
        camera_tilt_deg: non_negative("uncertainty.camera_tilt_deg", u.camera_tilt_deg)?,
        marker_width_m: non_negative("uncertainty.marker_width_m", u.marker_width_m)?,
        marker_distance_m: non_negative("uncertainty.marker_distance_m", u.marker_distance_m)?,
        camera_offset_m: non_negative("uncertainty.camera_offset_m", u.camera_offset_m)?,
        camera_roll_deg: non_negative("uncertainty.camera_roll_deg", u.camera_roll_deg)?,
        box_edge_px: non_negative("uncertainty.box_edge_px", u.box_edge_px)?,
        click_px: non_negative("uncertainty.click_px", u.click_px)?,
    })
}

/// `[workspace]` and `[marker]` as a `[sheet]` implies them: H, θ, φ from the sheet's pose and the
/// plane model; W, L′ and the marker from the profile where given, else the sheet's near edge
/// (width `width_m`, its midpoint's forward distance from the camera's foot, its two corners).
/// The σ of H, θ, φ come from the corner clicks (`uncertainty.click_px`).
fn workspace_from_sheet(
    sheet: &crate::solver::profile::SheetSection,
    intrinsics: Option<&Intrinsics>,
    workspace: Option<&WorkspaceSection>,
    marker: Option<&MarkerSection>,
    uncertainty: &mut UncertaintySection,
) -> Result<(WorkspaceSection, MarkerSection), ProfileError> {
    use crate::solver::sheet;
    let Some(k) = intrinsics else {
        return Err(ProfileError::invalid(
            "sheet",
            "needs [camera] intrinsics (the sheet's pose comes from K)",
            "no [camera]",
        ));
    };
    for (i, c) in sheet.corners_px.iter().enumerate() {
        finite(&format!("sheet.corners_px[{i}][0]"), c[0])?;
        finite(&format!("sheet.corners_px[{i}][1]"), c[1])?;
    }
    let plane = sheet::plane_from_sheet(k, sheet.corners_px, sheet.width_m, sheet.depth_m)
        .map_err(|e| {
            let field = match e {
                sheet::PlaneError::Size(f) => f.to_owned(),
                _ => "sheet.corners_px".to_owned(),
            };
            ProfileError::invalid(
                field,
                "a rectangle of this size lying on the table, seen by this camera",
                e,
            )
        })?;
    let tilt_deg = plane.tilt_rad.to_degrees();
    let roll_deg = plane.roll_rad.to_degrees();
    let click = uncertainty.click_px;
    uncertainty.camera_height_m = plane.sigma_per_px[0] * click;
    uncertainty.camera_tilt_deg = plane.sigma_per_px[1].to_degrees() * click;
    uncertainty.camera_roll_deg = plane.sigma_per_px[2].to_degrees() * click;
    let (w, l, offset, m) = match (workspace, marker) {
        (Some(ws), Some(m)) => (
            ws.marker_width_m,
            ws.marker_distance_m,
            ws.camera_offset_m,
            *m,
        ),
        _ => {
            // The near edge on the plane: its midpoint's forward distance from the foot.
            let n = plane.normal_in_camera;
            let h = plane.camera_height_m;
            let hit = |p: [f64; 2]| -> Option<[f64; 3]> {
                let u = k.undistort_pixel(p).ok()?.pixel_px;
                let r = k.back_project(u, 1.0);
                crate::solver::vec3::ray_plane_scale(r, n, h)
                    .map(|t| crate::solver::vec3::scale(r, t))
            };
            let (Some(a), Some(b)) = (hit(sheet.corners_px[0]), hit(sheet.corners_px[1])) else {
                return Err(ProfileError::invalid(
                    "sheet.corners_px",
                    "near corners below the horizon",
                    "above it",
                ));
            };
            use crate::solver::vec3::{add, dot, scale, sub, unit};
            // The camera's heading on the table (the optical axis projected onto it), and the
            // edge's midpoint ahead of the camera's foot along it.
            let f = unit(sub([0.0, 0.0, 1.0], scale(n, n[2])));
            let mid = scale(add(a, b), 0.5);
            let forward = dot(f, sub(mid, scale(n, -h)));
            let marker = MarkerSection {
                left_px: Some(sheet.corners_px[0]),
                right_px: Some(sheet.corners_px[1]),
                width_px: None,
                bottom_v_px: None,
            };
            (sheet.width_m, forward, 0.0, marker)
        }
    };
    Ok((
        WorkspaceSection {
            camera_height_m: plane.camera_height_m,
            camera_tilt_deg: tilt_deg,
            marker_width_m: w,
            marker_distance_m: l,
            camera_offset_m: offset,
            camera_roll_deg: Some(roll_deg),
            model: Some(DistanceModel::Plane),
        },
        m,
    ))
}

impl Calibration {
    /// Validate a profile. See [`Profile::validate`].
    ///
    /// # Errors
    /// The first broken rule, naming the field.
    pub fn from_profile(profile: &Profile) -> Result<Self, ProfileError> {
        match profile.schema.as_deref() {
            None => {
                return Err(ProfileError::MissingSchema {
                    expected: PROFILE_SCHEMA,
                });
            }
            Some(PROFILE_SCHEMA) => {}
            Some(other) => {
                return Err(ProfileError::UnknownSchema {
                    found: other.to_owned(),
                    expected: PROFILE_SCHEMA,
                });
            }
        }
        let intrinsics = profile.camera.as_ref().map(validate_camera).transpose()?;
        let mut uncertainty = validate_uncertainty(&profile.uncertainty.unwrap_or_default())?;
        // A sheet gives H, θ, φ (and, where they are absent, the workspace and the marker: the
        // sheet's near edge is a marker of known width at a known distance).
        let from_sheet = match &profile.sheet {
            Some(sheet) => Some(workspace_from_sheet(
                sheet,
                intrinsics.as_ref(),
                profile.workspace.as_ref(),
                profile.marker.as_ref(),
                &mut uncertainty,
            )?),
            None => None,
        };
        let (workspace, marker) = match (&from_sheet, &profile.workspace, &profile.marker) {
            (Some((w, m)), _, _) => (w, m),
            (None, Some(w), Some(m)) => (w, m),
            (None, None, _) => return Err(ProfileError::MissingSection("workspace")),
            (None, _, None) => return Err(ProfileError::MissingSection("marker")),
        };
        let WorkspaceSection {
            camera_height_m,
            camera_tilt_deg,
            marker_width_m,
            marker_distance_m,
            camera_offset_m,
            camera_roll_deg,
            model,
        } = *workspace;
        let roll_deg = match camera_roll_deg {
            None => 0.0,
            Some(r) => {
                let r = finite("workspace.camera_roll_deg", r)?;
                if !(r > -180.0 && r <= 180.0) {
                    return Err(ProfileError::invalid(
                        "workspace.camera_roll_deg",
                        "in (−180°, 180°]",
                        r,
                    ));
                }
                r
            }
        };
        let model = model.unwrap_or(if camera_roll_deg.is_some() {
            DistanceModel::Plane
        } else {
            DistanceModel::Marker
        });
        if model == DistanceModel::Plane && intrinsics.is_none() {
            return Err(ProfileError::invalid(
                "workspace.model",
                "\"marker\" without [camera] intrinsics (the plane model intersects pixel rays with the table)",
                "\"plane\"",
            ));
        }
        let camera_height_m = positive("workspace.camera_height_m", camera_height_m)?;
        let camera_tilt_deg = finite("workspace.camera_tilt_deg", camera_tilt_deg)?;
        if !(camera_tilt_deg > 0.0 && camera_tilt_deg < 90.0) {
            return Err(ProfileError::invalid(
                "workspace.camera_tilt_deg",
                "in (0°, 90°) (0° looks at the horizon, 90° straight down)",
                camera_tilt_deg,
            ));
        }
        let marker_width_m = positive("workspace.marker_width_m", marker_width_m)?;
        let marker_distance_m = finite("workspace.marker_distance_m", marker_distance_m)?;
        let camera_offset_m = finite("workspace.camera_offset_m", camera_offset_m)?;
        let tilt_rad = camera_tilt_deg.to_radians();
        let tan_tilt = tilt_rad.tan();
        let sec_tilt = 1.0 / tilt_rad.cos();
        // Eq. 13: L = L′ − (X_camera − H·tan θ)
        let l_m = marker_distance_m - (camera_offset_m - camera_height_m * tan_tilt);
        if !(l_m > 0.0) {
            return Err(ProfileError::invalid(
                "derived L = marker_distance_m − (camera_offset_m − camera_height_m·tan θ) (Eq. 13)",
                "> 0: the marker must lie beyond where the camera plane meets the table",
                l_m,
            ));
        }
        let marker = validate_marker(marker, intrinsics.as_ref(), uncertainty.click_px)?;
        let roll_rad = roll_deg.to_radians();
        let world_from_camera = match &profile.world_from_camera {
            Some(section) => validate_world_from_camera(&section.matrix)?,
            None => RigidTransform::default_world_from_rolled_camera(
                tilt_rad,
                roll_rad,
                camera_offset_m,
                camera_height_m,
            ),
        };
        let (st, ct) = tilt_rad.sin_cos();
        let (sr, cr) = roll_rad.sin_cos();
        Ok(Self {
            aspect_fx_over_fy: intrinsics
                .as_ref()
                .map_or(1.0, Intrinsics::aspect_fx_over_fy),
            intrinsics,
            camera_height_m,
            tilt_rad,
            marker_width_m,
            marker_distance_m,
            camera_offset_m,
            l_m,
            sec_tilt,
            tan_tilt,
            marker,
            world_from_camera,
            sigma_tilt_rad: uncertainty.camera_tilt_deg.to_radians(),
            roll_rad,
            sigma_roll_rad: uncertainty.camera_roll_deg.to_radians(),
            model,
            normal_in_camera: [-sr * ct, -cr * ct, -st],
            dnormal_dtilt: [sr * st, cr * st, -ct],
            dnormal_droll: [-cr * ct, sr * ct, 0.0],
            c_per_px: marker_width_m
                * intrinsics
                    .as_ref()
                    .map_or(1.0, Intrinsics::aspect_fx_over_fy)
                / (camera_height_m * marker.width_px),
            inv_marker_width_px: 1.0 / marker.width_px,
            inv_focal_px: intrinsics
                .as_ref()
                .map_or([1.0, 1.0], |k| [1.0 / k.fx_px, 1.0 / k.fy_px]),
            var_l_prime_m2: uncertainty.marker_distance_m.powi(2)
                + uncertainty.camera_offset_m.powi(2),
            uncertainty,
        })
    }

    fn has_operator_uncertainty(&self) -> bool {
        let u = &self.uncertainty;
        u.marker_width_m > 0.0
            || u.camera_height_m > 0.0
            || self.sigma_tilt_rad > 0.0
            || self.var_l_prime_m2 > 0.0
    }

    /// φ, radians.
    pub fn roll_rad(&self) -> f64 {
        self.roll_rad
    }

    /// The on-desk model in force.
    pub fn model(&self) -> DistanceModel {
        self.model
    }

    /// The table's upward unit normal in camera coordinates.
    pub fn normal_in_camera(&self) -> [f64; 3] {
        self.normal_in_camera
    }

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
        let dot = |a: [f64; 3]| a[0] * r[0] + a[1] * r[1] + a[2] * r[2];
        let n = self.normal_in_camera;
        let s = dot(n);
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
        // ∂D/∂s = D²/H; s depends on u, v (through r), θ and φ (through n).
        let g = depth_m * depth_m / h;
        let gu = g * n[0] * self.inv_focal_px[0];
        let gv = g * n[1] * self.inv_focal_px[1];
        let un = &self.uncertainty;
        let var = gu * gu * m.var_contact_u_px2
            + gv * gv * m.var_contact_v_px2
            + 2.0 * gu * gv * m.cov_contact_uv_px2
            + (depth_m / h * un.camera_height_m).powi(2)
            + (g * dot(self.dnormal_dtilt) * self.sigma_tilt_rad).powi(2)
            + (g * dot(self.dnormal_droll) * self.sigma_roll_rad).powi(2);
        DepthReading::from_variance(depth_m, var)
    }

    /// The intrinsics, when the profile has `[camera]`.
    pub fn intrinsics(&self) -> Option<&Intrinsics> {
        self.intrinsics.as_ref()
    }

    /// H, metres.
    pub fn camera_height_m(&self) -> f64 {
        self.camera_height_m
    }

    /// θ, radians.
    pub fn tilt_rad(&self) -> f64 {
        self.tilt_rad
    }

    /// W, metres.
    pub fn marker_width_m(&self) -> f64 {
        self.marker_width_m
    }

    /// L′, metres.
    pub fn marker_distance_m(&self) -> f64 {
        self.marker_distance_m
    }

    /// X_camera, metres.
    pub fn camera_offset_m(&self) -> f64 {
        self.camera_offset_m
    }

    /// Eq. 13: `L = L′ − (X_camera − H·tan θ)`, metres.
    pub fn l_m(&self) -> f64 {
        self.l_m
    }

    /// The marker as the solver uses it (undistorted).
    pub fn marker(&self) -> &MarkerReading {
        &self.marker
    }

    /// The camera pose used for `point_in_world_m`.
    pub fn world_from_camera(&self) -> &RigidTransform {
        &self.world_from_camera
    }

    /// The standard deviations in force.
    pub fn uncertainty(&self) -> &UncertaintySection {
        &self.uncertainty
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
        let var_edge = self.uncertainty.box_edge_px * self.uncertainty.box_edge_px;
        let contact = self.undistort([0.5 * (x0 + x1), y1])?;
        let left = self.undistort([x0, y1])?;
        let right = self.undistort([x1, y1])?;
        let bottom_width_px = right.pixel_px[0] - left.pixel_px[0];
        if !(bottom_width_px > 0.0) {
            return Err(DetectionError::ZeroWidth);
        }
        let j = contact.jacobian;
        // The contact column is the mean of two edges (σ²/2), its row one edge (σ²).
        let var_contact_v_px2 = var_edge * (0.5 * j[1][0] * j[1][0] + j[1][1] * j[1][1]);
        let var_contact_u_px2 = var_edge * (0.5 * j[0][0] * j[0][0] + j[0][1] * j[0][1]);
        let cov_contact_uv_px2 = var_edge * (0.5 * j[0][0] * j[1][0] + j[0][1] * j[1][1]);
        let (jl, jr) = (left.jacobian, right.jacobian);
        let shared_row = jr[0][1] - jl[0][1];
        let var_bottom_width_px2 =
            var_edge * (jr[0][0] * jr[0][0] + jl[0][0] * jl[0][0] + shared_row * shared_row);
        Ok(BoxMeasurement {
            contact_px: contact.pixel_px,
            var_contact_v_px2,
            var_contact_u_px2,
            cov_contact_uv_px2,
            bottom_width_px,
            var_bottom_width_px2,
        })
    }

    /// Eq. 7: `D_desk = L / (sec θ − (W/H) · (Δv_mo/Δu_mark) · (fx/fy))`, with
    /// `Δv_mo = v_mark − v_obj`, for an undistorted contact row, and its first-order σ from the
    /// contact row's variance, the marker clicks and the `[uncertainty]` of H, θ, W, L′, X_camera.
    ///
    /// # Errors
    /// [`DetectionError::AboveHorizon`] when the denominator is ≤ 0.
    #[inline]
    pub fn depth_on_desk(
        &self,
        contact_v_px: f64,
        var_contact_v_px2: f64,
    ) -> Result<DepthReading, DetectionError> {
        let m = &self.marker;
        let dv = m.bottom_v_px - contact_v_px;
        let c = self.c_per_px;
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
        let depth_m = self.l_m * inv_den;
        if !depth_m.is_finite() {
            return Err(DetectionError::NonFinite { quantity: "depth" });
        }
        // Partial derivatives of D (q = D/den): one division per detection.
        let q = depth_m * inv_den;
        let qk = q * k;
        let g_v_mark = q * c; // ∂D/∂v_mark = −∂D/∂v_obj
        let g_width = -qk * self.inv_marker_width_px; // ∂D/∂Δu_mark
        let u = &self.uncertainty;
        let mut var = g_v_mark * g_v_mark * (var_contact_v_px2 + m.var_bottom_v_px2)
            + g_width * g_width * m.var_width_px2
            + 2.0 * g_v_mark * g_width * m.cov_v_width_px2;
        if self.has_operator_uncertainty() {
            let g_w = qk / self.marker_width_m; // ∂D/∂W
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
        DepthReading::from_variance(depth_m, var)
    }

    /// Eq. 11 as corrected in the file contract: `D_air = D_desk · Δu_desk / Δu_air`, with the
    /// relative variances of the desk reading and of both widths added (first order).
    ///
    /// # Errors
    /// [`DetectionError::ZeroWidth`] for a non-positive width.
    #[inline]
    pub fn depth_in_air(
        desk: DepthReading,
        desk_width_px: f64,
        var_desk_width_px2: f64,
        air_width_px: f64,
        var_air_width_px2: f64,
    ) -> Result<DepthReading, DetectionError> {
        if !(desk_width_px > 0.0 && air_width_px > 0.0) {
            return Err(DetectionError::ZeroWidth);
        }
        let depth_m = desk.depth_m * desk_width_px / air_width_px;
        let rel_var = (desk.sigma_depth_m / desk.depth_m).powi(2)
            + var_desk_width_px2 / (desk_width_px * desk_width_px)
            + var_air_width_px2 / (air_width_px * air_width_px);
        let sigma_depth_m = depth_m * rel_var.max(0.0).sqrt();
        if !(depth_m.is_finite() && sigma_depth_m.is_finite()) {
            return Err(DetectionError::NonFinite { quantity: "depth" });
        }
        Ok(DepthReading {
            depth_m,
            sigma_depth_m,
        })
    }

    /// Eq. 12: the undistorted contact pixel back-projected to `depth_m`, in the camera and world
    /// frames. `None` without intrinsics (no `K`).
    #[inline]
    pub fn position(&self, contact_px: [f64; 2], depth_m: f64) -> Option<Position> {
        let k = self.intrinsics.as_ref()?;
        let point_in_camera_m = [
            depth_m * (contact_px[0] - k.cx_px) * self.inv_focal_px[0],
            depth_m * (contact_px[1] - k.cy_px) * self.inv_focal_px[1],
            depth_m,
        ];
        let point_in_world_m = self.world_from_camera.transform_point(point_in_camera_m);
        let [x, y, z] = point_in_camera_m;
        Some(Position {
            point_in_camera_m,
            point_in_world_m,
            range_m: (x * x + y * y + z * z).sqrt(),
        })
    }
}

#[cfg(test)]
#[allow(clippy::float_cmp)]
mod tests {
    use super::*;

    fn profile(extra: &str) -> Profile {
        let text = format!(
            "schema = \"deskrange/profile@1\"\n[workspace]\ncamera_height_m = 0.6\ncamera_tilt_deg = 35.0\n\
             marker_width_m = 0.1\nmarker_distance_m = 0.9\ncamera_offset_m = 0.05\n[marker]\nwidth_px = 83.2\nbottom_v_px = 378.9\n{extra}"
        );
        Profile::from_toml_str(&text).unwrap()
    }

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
    fn default_world_from_camera_has_the_contract_axes() {
        let t = RigidTransform::default_world_from_camera(0.6, 0.2, 0.7);
        let (s, c) = 0.6_f64.sin_cos();
        // Columns are x_cam, y_cam, z_cam in world coordinates.
        let col = |j: usize| [t.rotation[0][j], t.rotation[1][j], t.rotation[2][j]];
        assert_eq!(col(0), [0.0, -1.0, 0.0]);
        assert_eq!(col(1), [-s, 0.0, -c]);
        assert_eq!(col(2), [c, 0.0, -s]);
        assert_eq!(t.transform_point([0.0; 3]), [0.2, 0.0, 0.7]);
        let m = t.to_matrix_row_major();
        assert_eq!(m[3], 0.2);
        assert_eq!(m[15], 1.0);
    }

    #[test]
    fn eq13_and_the_marker_row_read_back_their_own_depth() {
        let cal = Calibration::from_profile(&profile("")).unwrap();
        let expected_l = 0.9 - (0.05 - 0.6 * 35.0_f64.to_radians().tan());
        assert!((cal.l_m() - expected_l).abs() < 1e-15);
        // An object at the marker's own row is at the marker's depth L·cos θ.
        let d = cal.depth_on_desk(cal.marker().bottom_v_px, 0.0).unwrap();
        assert!((d.depth_m - cal.l_m() * cal.tilt_rad().cos()).abs() < 1e-12);
    }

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
                    "marker_width_m" => ws.marker_width_m = v,
                    "marker_distance_m" => ws.marker_distance_m = v,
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
