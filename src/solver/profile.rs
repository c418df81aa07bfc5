//! The calibration profile, `schema = "deskrange/profile@1"`, exactly as the file contract
//! (`docs/geometry.md`) defines it. Lengths in metres, angles in degrees, pixels in `_px`.
//!
//! [`Profile`] is the file's content. Turning it into a calibration, or refusing it naming the
//! field and the rule, is [`Profile::validate`], which lives with the calibration (`calibration`)
//! so that these types depend on nothing but their error type. Reading and writing files is not
//! done here (see `session`): this module parses and prints text.

use serde::{Deserialize, Serialize};

use crate::solver::error::ProfileError;

/// The one schema this version reads and writes.
pub const PROFILE_SCHEMA: &str = "deskrange/profile@1";

/// A calibration profile as stored in TOML.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Profile {
    /// Always [`PROFILE_SCHEMA`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub schema: Option<String>,
    /// A name for the workspace (free text).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Intrinsics: needed for 3D points, undistortion and `fx/fy`; optional for distances.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<CameraSection>,
    /// The operator's measurements of the workspace (required).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub workspace: Option<WorkspaceSection>,
    /// The marker's bottom edge in the image (required).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub marker: Option<MarkerSection>,
    /// An explicit camera pose; default: the World frame of the file contract.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub world_from_camera: Option<WorldFromCameraSection>,
    /// Standard deviations of the operator's inputs, for `sigma_depth_m`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<UncertaintySection>,
    /// A sheet of known size lying on the table: with `[camera]`, its four corners give H, θ, φ
    /// (and the plane model); `[workspace]` and `[marker]` are then optional.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sheet: Option<SheetSection>,
    /// A printed AprilTag lying flat on the table: with `[camera]`, its four detected corners give
    /// H, θ, φ exactly as `[sheet]` does.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tag: Option<TagSection>,
    /// The robot's base frame: with it, every output point is `robot_from_world · point` (the
    /// robot's frame) instead of a World point.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot: Option<RobotSection>,
    /// The cell's Zenoh link: Zenoh's own JSON5 configuration file, as `--zenoh-config` takes it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub zenoh: Option<ZenohSection>,
}

/// `[zenoh]`: the cell's link to the robot's Zenoh router (TLS certificates, user / password,
/// endpoints), so a cell's command line need not carry it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ZenohSection {
    /// Zenoh's JSON5 configuration file (the file `zenohd` and rmw_zenoh read), relative to the
    /// profile's folder unless absolute. Used as `--zenoh-config` is (which overrides it).
    pub config: String,
}

/// The default `[robot] frame`.
pub const DEFAULT_ROBOT_FRAME: &str = "base_link";

fn default_robot_frame() -> String {
    DEFAULT_ROBOT_FRAME.to_owned()
}

/// `[robot]`: the robot's base frame and its pose relative to the World frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSection {
    /// The robot's base frame name (outputs' `frame_id`, the tf parent); default `base_link`.
    #[serde(default = "default_robot_frame")]
    pub frame: String,
    /// `point_in_robot = robot_from_world · point_in_world`: 16 numbers, a rigid 4×4 transform,
    /// row-major, metres.
    pub robot_from_world: Vec<f64>,
    /// The RMS residual of the touch-point fit it came from, metres (informative).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub residual_m: Option<f64>,
}

/// `[tag]`: a printed AprilTag lying flat on the table and its four detected corners.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TagSection {
    /// The AprilTag 3 family, e.g. `tag36h11`.
    pub family: String,
    /// The tag's id (absent: the first tag of the family found).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub id: Option<u32>,
    /// The side of the black square, metres (AprilTag's convention), not the white margin.
    pub size_m: f64,
    /// Raw pixels, as detected, in the tag's own corner order (AprilTag: bottom-left,
    /// bottom-right, top-right, top-left of the printed tag; counter-clockwise on screen).
    pub corners_px: [[f64; 2]; 4],
    /// The corners' σ, pixels, as the detector measured it (absent: `uncertainty.click_px`);
    /// the σ of H, θ, φ follow from it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub corner_sigma_px: Option<f64>,
    /// Which World frame: `"tag"` puts its origin at the tag's centre, x along the tag's x axis
    /// (the print's bottom edge, left → right), z up (the table's normal), so that every camera
    /// calibrated to this tag shares one world; `"camera"` or absent: the file contract's default
    /// World frame (origin under the camera).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub world: Option<String>,
    /// Every tag the plane was fitted to (`[[tag.tags]]`, `calibrate tag` with several tags in
    /// view); the fields above are then the world tag's (`id`, the largest by default). Empty: the
    /// one tag above gives the plane.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub tags: Vec<TagEntry>,
}

/// `[[tag.tags]]`: one of the tags the table plane was fitted to.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TagEntry {
    /// The tag's id (of the `[tag]` family).
    pub id: u32,
    /// The side of its black square, metres.
    pub size_m: f64,
    /// Raw pixels, as detected, in the tag's own corner order.
    pub corners_px: [[f64; 2]; 4],
    /// Its corners' RMS residual against the common plane, pixels (informative).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub residual_px: Option<f64>,
}

/// `[tag] world = "tag"`.
pub const TAG_WORLD_TAG: &str = "tag";
/// `[tag] world = "camera"` (the default).
pub const TAG_WORLD_CAMERA: &str = "camera";

/// `[sheet]`: a rectangle lying flat on the table and its four clicked corners.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SheetSection {
    /// The near edge, metres (A4 long edge: 0.297).
    pub width_m: f64,
    /// The side edges, metres (A4: 0.210).
    pub depth_m: f64,
    /// Raw pixels, as seen in the image: near-left, near-right, far-right, far-left.
    pub corners_px: [[f64; 2]; 4],
}

/// `[camera]`: intrinsics of the raw image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSection {
    /// Image width, pixels.
    pub width_px: u32,
    /// Image height, pixels.
    pub height_px: u32,
    /// Focal length along u, pixels.
    pub fx_px: f64,
    /// Focal length along v, pixels.
    pub fy_px: f64,
    /// Principal point column, pixels.
    pub cx_px: f64,
    /// Principal point row, pixels.
    pub cy_px: f64,
    /// `k1 k2 p1 p2 k3` (OpenCV order); 4 values mean `k3 = 0`. Absent: no distortion.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distortion: Option<DistortionList>,
    /// How these intrinsics were measured (`deskrange calibrate intrinsics`), when they were.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration: Option<CameraCalibrationSection>,
    /// The camera's ROS frame (`/tf_static`'s child, `camera_info`'s and the images'
    /// `frame_id`); default `deskrange_camera_optical`. Give each camera of a multi-camera cell
    /// its own (`a_camera_optical`, …), or tf2 sees one frame published by all of them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame_id: Option<String>,
}

impl CameraSection {
    /// The intrinsics these fields give, checked as a profile's are.
    ///
    /// # Errors
    /// The first field out of range, named (`camera.fx_px`, …).
    pub fn intrinsics(&self) -> Result<crate::solver::Intrinsics, ProfileError> {
        crate::solver::validate::validate_camera(self)
    }
}

/// `[camera.calibration]`: the board calibration the intrinsics came from (informative; the
/// solver does not read it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraCalibrationSection {
    /// RMS reprojection error over all views, pixels.
    pub rms_px: f64,
    /// Views used.
    pub views: u32,
    /// The board: `chessboard COLSxROWS` (inner corners).
    pub board: String,
    /// Side of one square, metres.
    pub square_m: f64,
    /// 1σ of `fx_px fy_px cx_px cy_px`, pixels.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma_px: Option<[f64; 4]>,
    /// 1σ of `k1 k2 p1 p2 k3`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma_distortion: Option<[f64; 5]>,
}

/// The distortion list as written in the file (4 or 5 values are valid).
pub type DistortionList = Vec<f64>;

/// `[workspace]`: what the operator measured.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorkspaceSection {
    /// H: height of the camera centre above the table top, metres.
    pub camera_height_m: f64,
    /// θ: tilt of the optical axis below horizontal, degrees, in (0°, 90°).
    pub camera_tilt_deg: f64,
    /// W: true width of the marker's bottom edge, metres (optional with `model = "plane"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub marker_width_m: Option<f64>,
    /// L′: horizontal distance from the world Y-O-Z plane to the marker's bottom edge, metres
    /// (optional with `model = "plane"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub marker_distance_m: Option<f64>,
    /// X_camera: horizontal distance from the world Y-O-Z plane to the camera centre, metres.
    #[serde(default)]
    pub camera_offset_m: f64,
    /// φ: roll of the camera about its optical axis, degrees, in (−180°, 180°] (absent: 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera_roll_deg: Option<f64>,
    /// Which on-desk distance to use (absent: `plane` when `camera_roll_deg` is given, else
    /// `marker`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<DistanceModel>,
}

/// The on-desk distance model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DistanceModel {
    /// The paper's Eq. 7 from the marker (exact only without roll; needs no intrinsics).
    Marker,
    /// The undistorted pixel ray intersected with the table plane `n·X + H = 0` (needs K; exact
    /// with roll).
    Plane,
}

/// `[marker]`: either the two clicked ends of the bottom edge (raw pixels) or the paper's
/// `Pix_mark` directly (already undistorted).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct MarkerSection {
    /// Left end of the bottom edge, raw pixels `[u, v]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub left_px: Option<[f64; 2]>,
    /// Right end of the bottom edge, raw pixels `[u, v]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub right_px: Option<[f64; 2]>,
    /// Δu_mark directly, undistorted pixels.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub width_px: Option<f64>,
    /// v_mark directly, undistorted pixels.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bottom_v_px: Option<f64>,
}

/// `[world_from_camera]`: a rigid 4×4 transform, row-major, metres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldFromCameraSection {
    /// 16 numbers, row-major; the last row must be `0 0 0 1`.
    pub matrix: Vec<f64>,
}

/// `[uncertainty]`: one standard deviation of each input. All optional.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UncertaintySection {
    /// σ of H, metres.
    pub camera_height_m: f64,
    /// σ of θ, degrees.
    pub camera_tilt_deg: f64,
    /// σ of W, metres.
    pub marker_width_m: f64,
    /// σ of L′, metres.
    pub marker_distance_m: f64,
    /// σ of X_camera, metres.
    pub camera_offset_m: f64,
    /// σ of φ, degrees.
    pub camera_roll_deg: f64,
    /// σ of each box edge, pixels (default 1).
    pub box_edge_px: f64,
    /// σ of each coordinate of each marker click, pixels (default 1).
    pub click_px: f64,
}

impl Default for UncertaintySection {
    fn default() -> Self {
        Self {
            camera_height_m: 0.0,
            camera_tilt_deg: 0.0,
            marker_width_m: 0.0,
            marker_distance_m: 0.0,
            camera_offset_m: 0.0,
            camera_roll_deg: 0.0,
            box_edge_px: 1.0,
            click_px: 1.0,
        }
    }
}

impl Profile {
    /// Replace `[camera]` with new intrinsics (a calibration, an import), keeping the camera's
    /// ROS frame name (`frame_id`) when the new section gives none.
    pub fn set_camera(&mut self, mut camera: CameraSection) {
        if camera.frame_id.is_none() {
            camera.frame_id = self.camera.as_ref().and_then(|c| c.frame_id.clone());
        }
        self.camera = Some(camera);
    }

    /// Parse TOML text (syntax and types only; call [`Profile::validate`] for the rules).
    ///
    /// # Errors
    /// [`ProfileError::Syntax`] with the TOML parser's message (it names the line and the key).
    pub fn from_toml_str(text: &str) -> Result<Self, ProfileError> {
        toml::from_str(text).map_err(|e| ProfileError::Syntax(e.to_string().trim_end().to_owned()))
    }

    /// Print as TOML (the schema line first).
    ///
    /// # Errors
    /// Only if a value cannot be represented in TOML (never for a validated profile).
    pub fn to_toml_string(&self) -> Result<String, ProfileError> {
        toml::to_string(self).map_err(|e| ProfileError::Syntax(e.to_string()))
    }
}
