//! Profile → [`Calibration`]: a validated profile with its derived quantities, computed once.
//!
//! [`Profile::validate`] (here, so that the profile types need nothing of this module) applies the
//! rules of [`validate`](crate::solver::validate) section by section and precomputes what the
//! formulas of [`plane`](crate::solver::plane) and [`uncertainty`](crate::solver::uncertainty)
//! need, among them Eq. 13.
//!
//! Notation (paper → code): H `camera_height_m`, θ `tilt_rad`, W `marker_width_m`, L′
//! `marker_distance_m`, X_camera `camera_offset_m`, L `l_m` (Eq. 13), Δu_mark / v_mark
//! `marker.width_px` / `marker.bottom_v_px` (undistorted pixels).

use crate::solver::camera::Intrinsics;
use crate::solver::error::ProfileError;
use crate::solver::profile::{
    DistanceModel, MarkerSection, PROFILE_SCHEMA, Profile, UncertaintySection, WorkspaceSection,
};
use crate::solver::validate::{
    finite, plane_from_tag_list, positive, sheet_from_tag, tag_world_is_tag, validate_camera,
    validate_marker, validate_robot, validate_uncertainty, validate_world_from_camera,
    workspace_from_plane, workspace_from_sheet, workspace_from_world_from_camera,
};

// What a calibration holds, at the paths it has always had.
pub use crate::solver::robot::RobotFrame;
pub use crate::solver::transform::RigidTransform;
pub use crate::solver::validate::{MarkerReading, ROTATION_TOLERANCE};

/// What the marker adds to a calibration: Eq. 7 and Eq. 13's inputs, and the health check's.
/// Absent for a plane profile without a marker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct MarkerPart {
    /// The marker as the solver uses it (undistorted).
    pub(super) reading: MarkerReading,
    /// W, metres.
    pub(super) width_m: f64,
    /// L′, metres.
    pub(super) distance_m: f64,
    /// L (Eq. 13), metres.
    pub(super) l_m: f64,
    /// `c = (W/H)·(fx/fy)/Δu_mark`, so that Eq. 7's `k = c·Δv_mo` (per pixel of Δv_mo).
    pub(super) c_per_px: f64,
    /// `1 / Δu_mark`.
    pub(super) inv_width_px: f64,
}

/// A validated profile: every input checked, every derived quantity computed once.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    pub(super) intrinsics: Option<Intrinsics>,
    pub(super) camera_height_m: f64,
    pub(super) tilt_rad: f64,
    pub(super) camera_offset_m: f64,
    pub(super) sec_tilt: f64,
    pub(super) tan_tilt: f64,
    pub(super) marker: Option<MarkerPart>,
    /// The camera's pose in the World frame (the table is its z = 0 plane).
    pub(super) table_world_from_camera: RigidTransform,
    /// `[robot]`, when given.
    pub(super) robot: Option<RobotFrame>,
    /// `[camera] frame_id`, when given.
    pub(super) camera_frame: Option<String>,
    /// The camera's pose in the frame outputs are given in: `robot_from_world ·
    /// table_world_from_camera` with `[robot]`, else `table_world_from_camera`.
    pub(super) output_from_camera: RigidTransform,
    pub(super) uncertainty: UncertaintySection,
    /// σ of θ, radians.
    pub(super) sigma_tilt_rad: f64,
    /// φ, radians.
    pub(super) roll_rad: f64,
    /// σ of φ, radians.
    pub(super) sigma_roll_rad: f64,
    /// The on-desk model in force.
    pub(super) model: DistanceModel,
    /// The table's upward normal in camera coordinates, `n = (−sin φ cos θ, −cos φ cos θ, −sin θ)`,
    /// and its derivatives by θ and φ.
    pub(super) normal_in_camera: [f64; 3],
    pub(super) dnormal_dtilt: [f64; 3],
    pub(super) dnormal_droll: [f64; 3],
    /// `1 / fx`, `1 / fy` (1 without intrinsics).
    pub(super) inv_focal_px: [f64; 2],
    /// σ² of L′ and X_camera together (they enter Eq. 13 with the same weight).
    pub(super) var_l_prime_m2: f64,
}

impl Profile {
    /// Parse and validate in one step.
    ///
    /// # Errors
    /// Any [`ProfileError`].
    pub fn load_str(text: &str) -> Result<(Self, Calibration), ProfileError> {
        let profile = Self::from_toml_str(text)?;
        let calibration = profile.validate()?;
        Ok((profile, calibration))
    }

    /// Check every rule and precompute what the solver needs.
    ///
    /// # Errors
    /// The first broken rule, naming the field.
    pub fn validate(&self) -> Result<Calibration, ProfileError> {
        Calibration::from_profile(self)
    }
}

/// Where the table plane of a profile comes from, and the marker that goes with it.
fn plane_source(
    profile: &Profile,
    intrinsics: Option<&Intrinsics>,
    world_from_camera: Option<&RigidTransform>,
    uncertainty: &mut UncertaintySection,
) -> Result<(WorkspaceSection, Option<MarkerSection>), ProfileError> {
    // A sheet or a tag gives H, θ, φ (and, where they are absent, the workspace and the marker:
    // the near edge is a marker of known width at a known distance).
    let sheet = match (&profile.sheet, &profile.tag) {
        (Some(_), Some(_)) => {
            return Err(ProfileError::invalid(
                "tag",
                "absent when [sheet] gives the table plane (give one of the two)",
                "both [sheet] and [tag]",
            ));
        }
        (Some(sheet), None) => Some((*sheet, "sheet")),
        (None, Some(tag)) => Some((sheet_from_tag(tag, intrinsics)?, "tag")),
        (None, None) => None,
    };
    if let Some((sheet, section)) = sheet {
        // A detected tag's corners carry the detector's σ rather than a click's.
        let click_px = uncertainty.click_px;
        if let Some(sigma) = profile.tag.as_ref().and_then(|t| t.corner_sigma_px) {
            uncertainty.click_px = super::validate::non_negative("tag.corner_sigma_px", sigma)?;
        }
        let found = match (&profile.tag, intrinsics) {
            // Several tags: one plane fitted to them all; the world tag's near edge is the marker.
            (Some(tag), Some(k)) if !tag.tags.is_empty() => {
                plane_from_tag_list(tag, k).and_then(|plane| {
                    workspace_from_plane(
                        &plane,
                        &sheet,
                        section,
                        k,
                        profile.workspace.as_ref(),
                        profile.marker.as_ref(),
                        uncertainty,
                    )
                })
            }
            _ => workspace_from_sheet(
                &sheet,
                section,
                intrinsics,
                profile.workspace.as_ref(),
                profile.marker.as_ref(),
                uncertainty,
            ),
        };
        uncertainty.click_px = click_px;
        let (w, m) = found?;
        return Ok((w, Some(m)));
    }
    match (&profile.workspace, world_from_camera) {
        (Some(w), _) => Ok((*w, profile.marker)),
        (None, Some(t)) => Ok((workspace_from_world_from_camera(t)?, profile.marker)),
        (None, None) => Err(ProfileError::MissingSection("workspace")),
    }
}

/// The marker's part, when the profile gives one; required by the marker model (Eq. 7).
fn marker_part(
    model: DistanceModel,
    workspace: &WorkspaceSection,
    marker: Option<&MarkerSection>,
    intrinsics: Option<&Intrinsics>,
    uncertainty: &UncertaintySection,
) -> Result<Option<MarkerPart>, ProfileError> {
    let (width_m, distance_m, marker) = match (
        workspace.marker_width_m,
        workspace.marker_distance_m,
        marker,
    ) {
        (Some(w), Some(l), Some(m)) => (w, l, m),
        (None, None, None) if model == DistanceModel::Plane => return Ok(None),
        (None, ..) => return Err(missing_marker_field("workspace.marker_width_m", model)),
        (_, None, _) => return Err(missing_marker_field("workspace.marker_distance_m", model)),
        (_, _, None) => return Err(ProfileError::MissingSection("marker")),
    };
    let width_m = positive("workspace.marker_width_m", width_m)?;
    let distance_m = finite("workspace.marker_distance_m", distance_m)?;
    let h = workspace.camera_height_m;
    // Eq. 13: L = L′ − (X_camera − H·tan θ)
    let l_m =
        distance_m - (workspace.camera_offset_m - h * workspace.camera_tilt_deg.to_radians().tan());
    if !(l_m > 0.0) {
        return Err(ProfileError::invalid(
            "derived L = marker_distance_m − (camera_offset_m − camera_height_m·tan θ) (Eq. 13)",
            "> 0: the marker must lie beyond where the camera plane meets the table",
            l_m,
        ));
    }
    let reading = validate_marker(marker, intrinsics, uncertainty.click_px)?;
    let aspect = intrinsics.map_or(1.0, Intrinsics::aspect_fx_over_fy);
    Ok(Some(MarkerPart {
        reading,
        width_m,
        distance_m,
        l_m,
        c_per_px: width_m * aspect / (h * reading.width_px),
        inv_width_px: 1.0 / reading.width_px,
    }))
}

fn missing_marker_field(field: &'static str, model: DistanceModel) -> ProfileError {
    let rule = match model {
        DistanceModel::Marker => "given: the marker model (Eq. 7) needs W, L′ and [marker]",
        DistanceModel::Plane => {
            "given with the other marker inputs (W, L′ and [marker] come together, or none of them)"
        }
    };
    ProfileError::invalid(field, rule, "nothing")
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
        let explicit_pose = profile
            .world_from_camera
            .as_ref()
            .map(|s| validate_world_from_camera(&s.matrix))
            .transpose()?;
        let (workspace, marker_section) = plane_source(
            profile,
            intrinsics.as_ref(),
            explicit_pose.as_ref(),
            &mut uncertainty,
        )?;
        let WorkspaceSection {
            camera_height_m,
            camera_tilt_deg,
            camera_offset_m,
            camera_roll_deg,
            model,
            ..
        } = workspace;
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
        // Without any marker input, a camera with intrinsics means the plane model.
        let no_marker = workspace.marker_width_m.is_none()
            && workspace.marker_distance_m.is_none()
            && marker_section.is_none();
        let model = model.unwrap_or(
            if camera_roll_deg.is_some() || (no_marker && intrinsics.is_some()) {
                DistanceModel::Plane
            } else {
                DistanceModel::Marker
            },
        );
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
        let camera_offset_m = finite("workspace.camera_offset_m", camera_offset_m)?;
        let marker = marker_part(
            model,
            &workspace,
            marker_section.as_ref(),
            intrinsics.as_ref(),
            &uncertainty,
        )?;
        let tilt_rad = camera_tilt_deg.to_radians();
        let roll_rad = roll_deg.to_radians();
        let world_from_camera = explicit_pose.unwrap_or_else(|| {
            RigidTransform::default_world_from_rolled_camera(
                tilt_rad,
                roll_rad,
                camera_offset_m,
                camera_height_m,
            )
        });
        let (st, ct) = tilt_rad.sin_cos();
        let (sr, cr) = roll_rad.sin_cos();
        let normal_in_camera = [-sr * ct, -cr * ct, -st];
        let world_from_camera = match &profile.tag {
            Some(tag) if tag_world_is_tag(tag)? => {
                if profile.world_from_camera.is_some() {
                    return Err(ProfileError::invalid(
                        "tag.world",
                        "\"camera\" or absent when [world_from_camera] gives the World frame (give one of the two)",
                        "\"tag\"",
                    ));
                }
                let k = intrinsics
                    .as_ref()
                    .ok_or(ProfileError::MissingSection("camera"))?;
                crate::solver::sheet::tag_world_from_camera(
                    k,
                    tag.corners_px,
                    normal_in_camera,
                    camera_height_m,
                )
                .ok_or_else(|| {
                    ProfileError::invalid(
                        "tag.corners_px",
                        "four corners on the table in front of the camera (for world = \"tag\")",
                        format!("{:?}", tag.corners_px),
                    )
                })?
            }
            _ => world_from_camera,
        };
        let robot = profile.robot.as_ref().map(validate_robot).transpose()?;
        let camera_frame = profile
            .camera
            .as_ref()
            .and_then(|c| c.frame_id.as_deref())
            .map(|name| {
                crate::solver::validate::validate_frame_name(
                    "camera.frame_id",
                    name,
                    "a_camera_optical",
                )
            })
            .transpose()?;
        let output_from_camera = robot.as_ref().map_or(world_from_camera, |r| {
            r.robot_from_world.compose(&world_from_camera)
        });
        Ok(Self {
            intrinsics,
            camera_height_m,
            tilt_rad,
            camera_offset_m,
            sec_tilt: 1.0 / ct,
            tan_tilt: tilt_rad.tan(),
            marker,
            table_world_from_camera: world_from_camera,
            robot,
            camera_frame,
            output_from_camera,
            sigma_tilt_rad: uncertainty.camera_tilt_deg.to_radians(),
            roll_rad,
            sigma_roll_rad: uncertainty.camera_roll_deg.to_radians(),
            model,
            normal_in_camera,
            dnormal_dtilt: [sr * st, cr * st, -ct],
            dnormal_droll: [-cr * ct, sr * ct, 0.0],
            inv_focal_px: intrinsics
                .as_ref()
                .map_or([1.0, 1.0], |k| [1.0 / k.fx_px, 1.0 / k.fy_px]),
            var_l_prime_m2: uncertainty.marker_distance_m.powi(2)
                + uncertainty.camera_offset_m.powi(2),
            uncertainty,
        })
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

    /// W, metres (`None`: a plane profile without a marker).
    pub fn marker_width_m(&self) -> Option<f64> {
        self.marker.map(|m| m.width_m)
    }

    /// L′, metres (`None`: a plane profile without a marker).
    pub fn marker_distance_m(&self) -> Option<f64> {
        self.marker.map(|m| m.distance_m)
    }

    /// X_camera, metres.
    pub fn camera_offset_m(&self) -> f64 {
        self.camera_offset_m
    }

    /// Eq. 13: `L = L′ − (X_camera − H·tan θ)`, metres (`None` without a marker).
    pub fn l_m(&self) -> Option<f64> {
        self.marker.map(|m| m.l_m)
    }

    /// The marker as the solver uses it (undistorted; `None`: a plane profile without one).
    pub fn marker(&self) -> Option<&MarkerReading> {
        self.marker.as_ref().map(|m| &m.reading)
    }

    /// The camera's pose in the frame every output point (`point_in_world_m`, the filtered and
    /// predicted points, a hand's grasp point) is given in: the World frame, or with `[robot]` the
    /// robot's base frame (`robot_from_world · table_world_from_camera`). Use it to relate an
    /// output point to the camera; use [`Calibration::table_world_from_camera`] for the table
    /// (z = 0 only there).
    pub fn world_from_camera(&self) -> &RigidTransform {
        &self.output_from_camera
    }

    /// The camera's pose in the World frame of the file contract, whose z = 0 plane is the table
    /// (the same as [`Calibration::world_from_camera`] without `[robot]`).
    pub fn table_world_from_camera(&self) -> &RigidTransform {
        &self.table_world_from_camera
    }

    /// `[robot]`: the robot's base frame, when the profile gives one.
    pub fn robot(&self) -> Option<&RobotFrame> {
        self.robot.as_ref()
    }

    /// The camera's ROS frame name when the profile gives one (`[camera] frame_id`).
    pub fn camera_frame(&self) -> Option<&str> {
        self.camera_frame.as_deref()
    }

    /// The transform from the World frame (the table's) to the output frame: `robot_from_world`
    /// with `[robot]`, else the identity.
    pub fn output_from_table_world(&self) -> RigidTransform {
        self.robot
            .as_ref()
            .map_or(RigidTransform::IDENTITY, |r| r.robot_from_world)
    }

    /// The standard deviations in force.
    pub fn uncertainty(&self) -> &UncertaintySection {
        &self.uncertainty
    }
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    /// The worked example's marker profile, with `extra` appended.
    pub(crate) fn profile(extra: &str) -> Profile {
        let text = format!(
            "schema = \"deskrange/profile@1\"\n[workspace]\ncamera_height_m = 0.6\ncamera_tilt_deg = 35.0\n\
             marker_width_m = 0.1\nmarker_distance_m = 0.9\ncamera_offset_m = 0.05\n[marker]\nwidth_px = 83.2\nbottom_v_px = 378.9\n{extra}"
        );
        Profile::from_toml_str(&text).unwrap()
    }

    const PLANE: &str = "schema = \"deskrange/profile@1\"\n[camera]\nwidth_px = 640\nheight_px = 480\n\
        fx_px = 600.0\nfy_px = 600.0\ncx_px = 320.0\ncy_px = 240.0\n[workspace]\ncamera_height_m = 0.6\n\
        camera_tilt_deg = 40.0\ncamera_roll_deg = 5.0\n";

    /// A robot base 0.42 m ahead, turned by 90° about z, its origin 5 cm below the table.
    const ROBOT: &str = "[robot]\nrobot_from_world = [0.0, -1.0, 0.0, 0.42,  1.0, 0.0, 0.0, -0.1,  \
        0.0, 0.0, 1.0, -0.05,  0.0, 0.0, 0.0, 1.0]\n";

    #[test]
    #[allow(clippy::float_cmp)] // the camera-frame point is the same computation, bit for bit
    fn with_a_robot_every_point_is_in_the_robot_frame() {
        let (_, table) = Profile::load_str(PLANE).unwrap();
        let (profile, robot) = Profile::load_str(&format!("{PLANE}{ROBOT}")).unwrap();
        let frame = robot.robot().unwrap();
        assert_eq!(frame.frame, "base_link");
        assert_eq!(profile.robot.as_ref().unwrap().frame, "base_link");
        for px in [[320.0, 400.0], [100.0, 300.0], [600.0, 470.0]] {
            let m = table
                .measure_box([px[0] - 5.0, px[1] - 20.0, px[0] + 5.0, px[1]])
                .unwrap();
            let depth = table.depth_on_table(&m).unwrap();
            let in_table = table.position(m.contact_px, depth.depth_m).unwrap();
            // The table stays the World frame's z = 0 plane ...
            assert!(in_table.point_in_world_m[2].abs() < 1e-12);
            // ... the depth does not depend on the robot ...
            let depth_r = robot.depth_on_table(&m).unwrap();
            assert!((depth_r.depth_m - depth.depth_m).abs() < 1e-15);
            // ... and the point is robot_from_world · the World point.
            let in_robot = robot.position(m.contact_px, depth_r.depth_m).unwrap();
            let [x, y, z] = in_table.point_in_world_m;
            let expected = [-y + 0.42, x - 0.1, z - 0.05];
            for (a, b) in in_robot.point_in_world_m.iter().zip(expected) {
                assert!(
                    (a - b).abs() < 1e-12,
                    "{:?} vs {expected:?}",
                    in_robot.point_in_world_m
                );
            }
            assert_eq!(in_robot.point_in_camera_m, in_table.point_in_camera_m);
            let back = robot
                .world_from_camera()
                .inverse_transform_point(in_robot.point_in_world_m);
            for (a, b) in back.iter().zip(in_robot.point_in_camera_m) {
                assert!((a - b).abs() < 1e-12);
            }
        }
        assert_eq!(robot.table_world_from_camera(), table.world_from_camera());
    }

    /// A camera 0.62 m above the table, tilted 40° and rolled 3°, and a 10 cm tag lying 0.6 m
    /// ahead turned by 30°: the tag's corners as detected and a map from the tag's frame to the
    /// camera's.
    fn tag_scene() -> (String, impl Fn([f64; 3]) -> [f64; 3]) {
        let camera_world_from_camera = RigidTransform::default_world_from_rolled_camera(
            40f64.to_radians(),
            3f64.to_radians(),
            0.0,
            0.62,
        );
        let (s, c) = 30f64.to_radians().sin_cos();
        let to_camera = move |p: [f64; 3]| {
            camera_world_from_camera.inverse_transform_point([
                0.6 + c * p[0] - s * p[1],
                0.04 + s * p[0] + c * p[1],
                p[2],
            ])
        };
        let (fx, fy, cx, cy) = (600.0, 602.0, 321.0, 239.0);
        let project = |p: [f64; 3]| [fx * p[0] / p[2] + cx, fy * p[1] / p[2] + cy];
        let h = 0.05;
        let corners =
            [[-h, -h, 0.0], [h, -h, 0.0], [h, h, 0.0], [-h, h, 0.0]].map(|p| project(to_camera(p)));
        let text = format!(
            "schema = \"deskrange/profile@1\"\n[camera]\nwidth_px = 640\nheight_px = 480\n\
             fx_px = {fx}\nfy_px = {fy}\ncx_px = {cx}\ncy_px = {cy}\n[tag]\nfamily = \"tag36h11\"\n\
             size_m = 0.1\ncorners_px = {corners:?}\n"
        );
        (text, to_camera)
    }

    #[test]
    fn world_tag_puts_the_origin_at_the_tag_centre() {
        let (text, to_camera) = tag_scene();
        let (_, beside) = Profile::load_str(&text).unwrap();
        let (profile, cal) = Profile::load_str(&format!("{text}world = \"tag\"\n")).unwrap();
        assert_eq!(profile.tag.unwrap().world.as_deref(), Some("tag"));
        // The plane is the tag's either way; only the World frame moves.
        assert!((cal.camera_height_m() - beside.camera_height_m()).abs() < 1e-15);
        assert!((cal.camera_height_m() - 0.62).abs() < 1e-9);
        let k = *cal.intrinsics().unwrap();
        for p in [
            [0.0, 0.0, 0.0],
            [0.25, -0.1, 0.0],
            [-0.15, 0.2, 0.0],
            [0.05, 0.05, 0.0],
        ] {
            let in_camera = to_camera(p);
            let [u, v] = k.project_to_raw_px(in_camera).unwrap();
            let m = cal.measure_box([u - 4.0, v - 30.0, u + 4.0, v]).unwrap();
            let depth = cal.depth_on_table(&m).unwrap();
            let got = cal.position(m.contact_px, depth.depth_m).unwrap();
            for (a, b) in got.point_in_world_m.iter().zip(p) {
                assert!((a - b).abs() < 1e-9, "{:?} vs {p:?}", got.point_in_world_m);
            }
        }
        // A point above the table too: the frame is rigid, z up.
        let p = [0.02, -0.03, 0.2];
        let got = cal.world_from_camera().transform_point(to_camera(p));
        for (a, b) in got.iter().zip(p) {
            assert!((a - b).abs() < 1e-9, "{got:?} vs {p:?}");
        }
        // "camera" is the default World frame.
        let (_, camera) = Profile::load_str(&format!("{text}world = \"camera\"\n")).unwrap();
        assert_eq!(camera.world_from_camera(), beside.world_from_camera());
    }

    /// `[[tag.tags]]` entries for tags of `size_m` at `(x, y)` turned by `yaw` in the frame of
    /// the scene's first tag, lifted by `lift_m`.
    fn tag_entries(
        to_camera: &impl Fn([f64; 3]) -> [f64; 3],
        tags: &[(u32, f64, f64, f64, f64, f64)],
    ) -> String {
        let (fx, fy, cx, cy) = (600.0, 602.0, 321.0, 239.0);
        let project = |p: [f64; 3]| [fx * p[0] / p[2] + cx, fy * p[1] / p[2] + cy];
        let mut text = String::new();
        for &(id, size_m, x, y, yaw, lift_m) in tags {
            let (s, c) = yaw.sin_cos();
            let h = 0.5 * size_m;
            let corners = [[-h, -h], [h, -h], [h, h], [-h, h]].map(|l| {
                project(to_camera([
                    x + c * l[0] - s * l[1],
                    y + s * l[0] + c * l[1],
                    lift_m,
                ]))
            });
            text.push_str(&format!(
                "[[tag.tags]]\nid = {id}\nsize_m = {size_m}\ncorners_px = {corners:?}\n"
            ));
        }
        text
    }

    #[test]
    fn every_tag_listed_fits_one_plane() {
        let (text, to_camera) = tag_scene();
        let tags = [
            (0, 0.1, 0.0, 0.0, 0.0, 0.0),
            (23, 0.05, 0.2, -0.15, 0.7, 0.0),
            (5, 0.08, -0.1, 0.25, -2.0, 0.0),
        ];
        let text = format!(
            "{text}world = \"tag\"\nid = 0\n{}",
            tag_entries(&to_camera, &tags)
        );
        let (profile, cal) = Profile::load_str(&text).unwrap();
        assert_eq!(profile.tag.as_ref().unwrap().tags.len(), 3);
        assert!((cal.camera_height_m() - 0.62).abs() < 1e-9);
        assert!((cal.tilt_rad() - 40f64.to_radians()).abs() < 1e-9);
        assert!((cal.roll_rad() - 3f64.to_radians()).abs() < 1e-9);
        // The world tag is tag 0: a point in its frame comes back.
        let p = [0.3, 0.1, 0.0];
        let got = cal.world_from_camera().transform_point(to_camera(p));
        for (a, b) in got.iter().zip(p) {
            assert!((a - b).abs() < 1e-9, "{got:?}");
        }
        // Tag 23, made 10 cm wide, on a 4 cm book is off the plane, named.
        let mut off = tags;
        off[1].1 = 0.1;
        off[1].5 = 0.04;
        let (base, _) = tag_scene();
        let e = Profile::load_str(&format!("{base}id = 0\n{}", tag_entries(&to_camera, &off)))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("tag.tags[1] must be a tag of this size lying flat"),
            "{e}"
        );
        assert!(e.contains("tag 23 is off the common table plane"), "{e}");
        let e = Profile::load_str(&format!("{base}id = 7\n{}", tag_entries(&to_camera, &tags)))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("tag.id must be one of the ids in [[tag.tags]]"),
            "{e}"
        );
    }

    #[test]
    fn a_tag_world_is_refused_naming_its_field() {
        let (text, _) = tag_scene();
        let e = Profile::load_str(&format!("{text}world = \"table\"\n")).unwrap_err();
        assert!(
            e.to_string().starts_with("tag.world must be \"tag\""),
            "{e}"
        );
        let e = Profile::load_str(&format!(
            "{text}world = \"tag\"\n[world_from_camera]\nmatrix = [1.0, 0.0, 0.0, 0.0,  0.0, -1.0, 0.0, 0.0,  \
             0.0, 0.0, -1.0, 0.6,  0.0, 0.0, 0.0, 1.0]\n"
        ))
        .unwrap_err();
        assert!(
            e.to_string()
                .starts_with("tag.world must be \"camera\" or absent"),
            "{e}"
        );
    }

    #[test]
    fn a_robot_section_is_refused_naming_its_field() {
        let cases = [
            (
                "[robot]\nrobot_from_world = [1.0, 0.0, 0.0]\n",
                "robot.robot_from_world must be 16 numbers",
            ),
            (
                "[robot]\nrobot_from_world = [1.0, 0.0, 0.0, 0.0,  0.0, 1.0, 0.0, 0.0,  0.0, 0.0, 1.0, 0.0,  0.0, 0.0, 1.0, 1.0]\n",
                "robot.robot_from_world must be a rigid transform whose last row is [0, 0, 0, 1]",
            ),
            (
                "[robot]\nrobot_from_world = [1.0, 0.0, 0.0, 0.0,  0.0, 1.0, 0.0, 0.0,  0.0, 0.0, -1.0, 0.0,  0.0, 0.0, 0.0, 1.0]\n",
                "robot.robot_from_world must be a rigid transform (rotation block orthonormal",
            ),
            (
                "[robot]\nrobot_from_world = [2.0, 0.0, 0.0, 0.0,  0.0, 1.0, 0.0, 0.0,  0.0, 0.0, 1.0, 0.0,  0.0, 0.0, 0.0, 1.0]\n",
                "robot.robot_from_world must be a rigid transform (rotation block orthonormal",
            ),
            (
                "[robot]\nrobot_from_world = [1.0, 0.0, 0.0, nan,  0.0, 1.0, 0.0, 0.0,  0.0, 0.0, 1.0, 0.0,  0.0, 0.0, 0.0, 1.0]\n",
                "robot.robot_from_world[3] must be a finite number",
            ),
            (
                "[robot]\nframe = \"base link\"\nrobot_from_world = [1.0, 0.0, 0.0, 0.0,  0.0, 1.0, 0.0, 0.0,  0.0, 0.0, 1.0, 0.0,  0.0, 0.0, 0.0, 1.0]\n",
                "robot.frame must be a frame name without spaces",
            ),
            (
                "[robot]\nresidual_m = -0.001\nrobot_from_world = [1.0, 0.0, 0.0, 0.0,  0.0, 1.0, 0.0, 0.0,  0.0, 0.0, 1.0, 0.0,  0.0, 0.0, 0.0, 1.0]\n",
                "robot.residual_m must be",
            ),
        ];
        for (section, expected) in cases {
            let e = Profile::load_str(&format!("{PLANE}{section}")).unwrap_err();
            assert!(
                e.to_string().starts_with(expected),
                "{e}\nexpected: {expected}"
            );
        }
        let e = Profile::load_str(&format!("{PLANE}[robot]\nframe = \"base_link\"\n")).unwrap_err();
        assert!(e.to_string().contains("robot_from_world"), "{e}");
    }

    #[test]
    fn eq13_and_the_marker_row_read_back_their_own_depth() {
        let cal = Calibration::from_profile(&profile("")).unwrap();
        let expected_l = 0.9 - (0.05 - 0.6 * 35.0_f64.to_radians().tan());
        let l_m = cal.l_m().unwrap();
        assert!((l_m - expected_l).abs() < 1e-15);
        // An object at the marker's own row is at the marker's depth L·cos θ.
        let d = cal
            .depth_on_desk(cal.marker().unwrap().bottom_v_px, 0.0)
            .unwrap();
        assert!((d.depth_m - l_m * cal.tilt_rad().cos()).abs() < 1e-12);
    }
}
