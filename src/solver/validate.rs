//! The rules of each profile section, one function per section: each refusal names the field and
//! the rule it breaks. [`Calibration::from_profile`](crate::solver::Calibration::from_profile)
//! applies them in the file contract's order.

use crate::solver::camera::{Distortion, Intrinsics, UndistortedPixel};
use crate::solver::error::ProfileError;
use crate::solver::profile::{
    CameraSection, DistanceModel, MarkerSection, RobotSection, SheetSection, TagSection,
    UncertaintySection, WorkspaceSection,
};
use crate::solver::robot::RobotFrame;
use crate::solver::transform::RigidTransform;

/// Largest deviation from orthonormality accepted in the rotation block of an explicit
/// `world_from_camera` (rounded matrices, as in the file contract's example, pass and are used as
/// given).
pub const ROTATION_TOLERANCE: f64 = 0.01;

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

pub(super) fn finite(field: &str, value: f64) -> Result<f64, ProfileError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(ProfileError::invalid(field, "a finite number", value))
    }
}

pub(super) fn positive(field: &str, value: f64) -> Result<f64, ProfileError> {
    let value = finite(field, value)?;
    if value > 0.0 {
        Ok(value)
    } else {
        Err(ProfileError::invalid(field, "> 0", value))
    }
}

pub(super) fn non_negative(field: &str, value: f64) -> Result<f64, ProfileError> {
    let value = finite(field, value)?;
    if value >= 0.0 {
        Ok(value)
    } else {
        Err(ProfileError::invalid(field, ">= 0", value))
    }
}

pub(super) fn validate_camera(camera: &CameraSection) -> Result<Intrinsics, ProfileError> {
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

pub(super) fn validate_marker(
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

pub(super) fn validate_world_from_camera(matrix: &[f64]) -> Result<RigidTransform, ProfileError> {
    validate_rigid("world_from_camera.matrix", matrix)
}

/// A rigid 4×4 row-major transform: 16 finite numbers, last row `0 0 0 1`, an orthonormal
/// rotation block with determinant +1; `field` names it in errors.
pub(super) fn validate_rigid(field: &str, matrix: &[f64]) -> Result<RigidTransform, ProfileError> {
    let Ok(m) = <[f64; 16]>::try_from(matrix) else {
        return Err(ProfileError::invalid(
            field,
            "16 numbers (4×4, row-major)",
            format!("{} numbers", matrix.len()),
        ));
    };
    for (i, v) in m.iter().enumerate() {
        finite(&format!("{field}[{i}]"), *v)?;
    }
    let last_row = [m[12], m[13], m[14], m[15]];
    let is_last_row = last_row
        .iter()
        .zip([0.0, 0.0, 0.0, 1.0])
        .all(|(a, b): (&f64, f64)| (a - b).abs() <= f64::EPSILON);
    if !is_last_row {
        return Err(ProfileError::invalid(
            field,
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
            field,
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

/// `[[tag.tags]]`: the table plane fitted to every tag listed, each refusal naming its entry.
pub(super) fn plane_from_tag_list(
    tag: &TagSection,
    k: &Intrinsics,
) -> Result<crate::solver::sheet::SheetPlane, ProfileError> {
    use crate::solver::tags::{TagOnTable, TagsError, plane_from_tags};
    let mut seen = Vec::with_capacity(tag.tags.len());
    for (i, entry) in tag.tags.iter().enumerate() {
        let size_m = positive(&format!("tag.tags[{i}].size_m"), entry.size_m)?;
        for (j, c) in entry.corners_px.iter().enumerate() {
            finite(&format!("tag.tags[{i}].corners_px[{j}][0]"), c[0])?;
            finite(&format!("tag.tags[{i}].corners_px[{j}][1]"), c[1])?;
        }
        if tag.tags.iter().take(i).any(|e| e.id == entry.id) {
            return Err(ProfileError::invalid(
                format!("tag.tags[{i}].id"),
                "listed once",
                entry.id,
            ));
        }
        seen.push(TagOnTable {
            id: entry.id,
            size_m,
            corners_px: entry.corners_px,
        });
    }
    if let Some(id) = tag.id
        && !tag.tags.iter().any(|e| e.id == id)
    {
        return Err(ProfileError::invalid(
            "tag.id",
            "one of the ids in [[tag.tags]] (the world tag is one of the tags fitted)",
            id,
        ));
    }
    plane_from_tags(k, &seen).map(|p| p.plane).map_err(|e| {
        let field = match &e {
            TagsError::OffPlane { id, .. } | TagsError::Tag { id, .. } => tag
                .tags
                .iter()
                .position(|t| t.id == *id)
                .map_or_else(|| "tag.tags".to_owned(), |i| format!("tag.tags[{i}]")),
            TagsError::None | TagsError::NotBelow(_) => "tag.tags".to_owned(),
        };
        ProfileError::invalid(
            field,
            "a tag of this size lying flat on the common table plane",
            e,
        )
    })
}

/// `[tag] world`: whether the World frame is the tag's (`true`) or the default (`false`).
pub(super) fn tag_world_is_tag(tag: &TagSection) -> Result<bool, ProfileError> {
    use crate::solver::profile::{TAG_WORLD_CAMERA, TAG_WORLD_TAG};
    match tag.world.as_deref() {
        None | Some(TAG_WORLD_CAMERA) => Ok(false),
        Some(TAG_WORLD_TAG) => Ok(true),
        Some(other) => Err(ProfileError::invalid(
            "tag.world",
            format!(
                "\"{TAG_WORLD_TAG}\" (the World frame at the tag's centre) or \"{TAG_WORLD_CAMERA}\" (the default, under the camera)"
            ),
            format!("\"{other}\""),
        )),
    }
}

/// A ROS frame name given in field `field`: not empty, no spaces, no leading `/` (tf2 refuses
/// one); the refusal shows `example`. `[camera] frame_id` and `[robot] frame` both.
pub(super) fn validate_frame_name(
    field: &str,
    name: &str,
    example: &str,
) -> Result<String, ProfileError> {
    if name.is_empty() || name.chars().any(char::is_whitespace) || name.starts_with('/') {
        return Err(ProfileError::invalid(
            field,
            format!("a frame name without spaces or a leading / (e.g. \"{example}\")"),
            format!("\"{name}\""),
        ));
    }
    Ok(name.to_owned())
}

/// `[robot]`: a frame name and a rigid `robot_from_world`, each refusal naming its field.
pub(super) fn validate_robot(robot: &RobotSection) -> Result<RobotFrame, ProfileError> {
    let frame = validate_frame_name("robot.frame", robot.frame.trim(), "base_link")?;
    let robot_from_world = validate_rigid("robot.robot_from_world", &robot.robot_from_world)?;
    let residual_m = robot
        .residual_m
        .map(|r| non_negative("robot.residual_m", r))
        .transpose()?;
    Ok(RobotFrame {
        frame,
        robot_from_world,
        residual_m,
    })
}

pub(super) fn validate_uncertainty(
    u: &UncertaintySection,
) -> Result<UncertaintySection, ProfileError> {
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
/// The AprilTag 3 families a `[tag]` may name.
pub const TAG_FAMILIES: [&str; 8] = [
    "tag36h11",
    "tag25h9",
    "tag16h5",
    "tagCircle21h7",
    "tagCircle49h12",
    "tagCustom48h12",
    "tagStandard41h12",
    "tagStandard52h13",
];

/// A `[tag]` as the square sheet it is: its corners turned so that the near edge (the one lowest
/// in the image) comes first, as near-left, near-right, far-right, far-left.
pub(super) fn sheet_from_tag(
    tag: &TagSection,
    intrinsics: Option<&Intrinsics>,
) -> Result<SheetSection, ProfileError> {
    if !TAG_FAMILIES.contains(&tag.family.as_str()) {
        return Err(ProfileError::invalid(
            "tag.family",
            format!(
                "one of the AprilTag 3 families ({})",
                TAG_FAMILIES.join(", ")
            ),
            format!("\"{}\"", tag.family),
        ));
    }
    let size_m = positive("tag.size_m", tag.size_m)?;
    for (i, c) in tag.corners_px.iter().enumerate() {
        finite(&format!("tag.corners_px[{i}][0]"), c[0])?;
        finite(&format!("tag.corners_px[{i}][1]"), c[1])?;
    }
    if intrinsics.is_none() {
        return Err(ProfileError::invalid(
            "tag",
            "given with [camera] intrinsics (the tag's pose comes from K)",
            "no [camera]",
        ));
    }
    let corners_px = crate::solver::sheet::near_edge_first(tag.corners_px);
    Ok(SheetSection {
        width_m: size_m,
        depth_m: size_m,
        corners_px,
    })
}

/// H, θ, φ of a camera given by its pose in a world whose z = 0 plane is the table (a robot's
/// hand-eye calibration): the plane model, no marker.
pub(super) fn workspace_from_world_from_camera(
    world_from_camera: &RigidTransform,
) -> Result<WorkspaceSection, ProfileError> {
    const FIELD: &str = "world_from_camera.matrix";
    let height_m = world_from_camera.translation_m[2];
    if !(height_m > 0.0) {
        return Err(ProfileError::invalid(
            format!("{FIELD}[11] (the camera's height above the table, z = 0)"),
            "> 0",
            height_m,
        ));
    }
    // The world's up axis in camera coordinates: the rotation's third row.
    let normal_in_camera = world_from_camera.rotation[2];
    let (tilt_rad, roll_rad) = crate::solver::sheet::tilt_roll_from_normal(normal_in_camera);
    let tilt_deg = tilt_rad.to_degrees();
    if !(tilt_deg > 0.0 && tilt_deg < 90.0) {
        return Err(ProfileError::invalid(
            FIELD,
            "a camera looking down at the table (tilt in (0°, 90°))",
            format!("tilt {tilt_deg:.2}°"),
        ));
    }
    Ok(WorkspaceSection {
        camera_height_m: height_m,
        camera_tilt_deg: tilt_deg,
        marker_width_m: None,
        marker_distance_m: None,
        camera_offset_m: 0.0,
        camera_roll_deg: Some(roll_rad.to_degrees()),
        model: Some(DistanceModel::Plane),
    })
}

/// H, θ, φ (and, without `[workspace]`/`[marker]`, an automatic marker: the near edge) from a
/// rectangle lying on the table; `section` names it in errors (`sheet` or `tag`).
pub(super) fn workspace_from_sheet(
    sheet: &SheetSection,
    section: &str,
    intrinsics: Option<&Intrinsics>,
    workspace: Option<&WorkspaceSection>,
    marker: Option<&MarkerSection>,
    uncertainty: &mut UncertaintySection,
) -> Result<(WorkspaceSection, MarkerSection), ProfileError> {
    use crate::solver::sheet;
    let Some(k) = intrinsics else {
        return Err(ProfileError::invalid(
            section,
            format!("needs [camera] intrinsics (the {section}'s pose comes from K)"),
            "no [camera]",
        ));
    };
    for (i, c) in sheet.corners_px.iter().enumerate() {
        finite(&format!("{section}.corners_px[{i}][0]"), c[0])?;
        finite(&format!("{section}.corners_px[{i}][1]"), c[1])?;
    }
    let plane = sheet::plane_from_sheet(k, sheet.corners_px, sheet.width_m, sheet.depth_m)
        .map_err(|e| {
            let field = match e {
                sheet::PlaneError::Size(f) => f.replace("sheet", section),
                _ => format!("{section}.corners_px"),
            };
            ProfileError::invalid(
                field,
                "a rectangle of this size lying on the table, seen by this camera",
                e,
            )
        })?;
    workspace_from_plane(&plane, sheet, section, k, workspace, marker, uncertainty)
}

/// H, θ, φ and their σ from a fitted plane (a sheet's or the tags'), and, without
/// `[workspace]`/`[marker]`, the automatic marker: `sheet`'s near edge.
pub(super) fn workspace_from_plane(
    plane: &crate::solver::sheet::SheetPlane,
    sheet: &SheetSection,
    section: &str,
    k: &Intrinsics,
    workspace: Option<&WorkspaceSection>,
    marker: Option<&MarkerSection>,
    uncertainty: &mut UncertaintySection,
) -> Result<(WorkspaceSection, MarkerSection), ProfileError> {
    let tilt_deg = plane.tilt_rad.to_degrees();
    let roll_deg = plane.roll_rad.to_degrees();
    let click = uncertainty.click_px;
    uncertainty.camera_height_m = plane.sigma_per_px[0] * click;
    uncertainty.camera_tilt_deg = plane.sigma_per_px[1].to_degrees() * click;
    uncertainty.camera_roll_deg = plane.sigma_per_px[2].to_degrees() * click;
    let given = workspace.and_then(|ws| Some((ws.marker_width_m?, ws.marker_distance_m?, ws)));
    let (w, l, offset, m) = match (given, marker) {
        (Some((w, l, ws)), Some(m)) => (w, l, ws.camera_offset_m, *m),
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
                    format!("{section}.corners_px"),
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
            marker_width_m: Some(w),
            marker_distance_m: Some(l),
            camera_offset_m: offset,
            camera_roll_deg: Some(roll_deg),
            model: Some(DistanceModel::Plane),
        },
        m,
    ))
}
