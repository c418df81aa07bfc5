//! `deskrange synth`: a synthetic workspace on the solver's own camera model.
//!
//! A scene (TOML, `schema = "deskrange/scene@1"`) places a camera over a table, a marker on it and
//! objects on or above it over a sequence of frames. Each object is a flat card of known width and
//! height standing on its bottom edge and facing the camera (its plane perpendicular to the optical
//! axis), so its bottom edge lies at one depth: its box bottom is the table row of its contact
//! point, and its box width scales exactly with 1/depth when it is lifted — the two facts the
//! paper's Eq. 7 and Eq. 11 rest on. Without lens distortion the solver must reproduce the truth to
//! rounding; with distortion, box corners are distorted projections and agreement is ~1e-3.
//!
//! Outputs: one PNG per frame, `profile.toml`, `detections.jsonl` (the true boxes, optionally
//! perturbed), `truth.jsonl` (true depth and 3D points per detection).

pub mod render;
pub mod rng;
pub mod views;

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::formats::{DetectionRecord, FormatError, FrameRecord, SupportRecord};
use crate::solver::calibration::RigidTransform;
use crate::solver::profile::{
    CameraSection, MarkerSection, PROFILE_SCHEMA, Profile, WorkspaceSection,
};
use crate::solver::{Distortion, Intrinsics, ProfileError};
use rng::Rng;

/// Why a scene could not be read, generated or written.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// The scene TOML does not parse into a scene.
    #[error("the scene is not valid")]
    Toml(#[source] toml::de::Error),
    /// A schema other than [`SCENE_SCHEMA`].
    #[error(
        "unknown scene schema \"{schema}\": this deskrange reads \"{expected}\"",
        expected = SCENE_SCHEMA
    )]
    Schema {
        /// The schema the scene names.
        schema: String,
    },
    /// The scene's camera fails the profile's rules.
    #[error("the scene's camera is not valid")]
    Camera(#[source] ProfileError),
    /// A scene without intrinsics.
    #[error("the scene needs [camera] intrinsics")]
    NoIntrinsics,
    /// A marker without a positive size.
    #[error(
        "marker.width_m and marker.depth_m must be > 0 (marker.width_m = {width_m}, marker.depth_m = {depth_m})"
    )]
    MarkerSize {
        /// `marker.width_m`.
        width_m: f64,
        /// `marker.depth_m`.
        depth_m: f64,
    },
    /// The marker does not project into the image.
    #[error("the marker is behind the camera")]
    MarkerBehind,
    /// The marker's bottom edge is not inside the image.
    #[error("the marker's bottom edge leaves the image: {left_px:?} .. {right_px:?}")]
    MarkerOutside {
        /// Its left end, image pixels.
        left_px: [f64; 2],
        /// Its right end, image pixels.
        right_px: [f64; 2],
    },
    /// The profile made from the scene fails the profile's rules.
    #[error("the generated profile is not valid")]
    Profile(#[source] ProfileError),
    /// An object without a positive size.
    #[error("object {track_id} must have width_m and height_m > 0")]
    ObjectSize {
        /// The object's `track_id`.
        track_id: u64,
    },
    /// An object path below the table.
    #[error("object {track_id} is below the table at frame {frame}")]
    BelowTable {
        /// The object's `track_id`.
        track_id: u64,
        /// The frame.
        frame: usize,
    },
    /// An object behind the camera.
    #[error("object {track_id} is behind the camera at frame {frame}")]
    ObjectBehind {
        /// The object's `track_id`.
        track_id: u64,
        /// The frame.
        frame: usize,
    },
    /// An object whose box is not inside the image.
    #[error("object {track_id} leaves the image at frame {frame}: box {bbox_xyxy_px:?}")]
    ObjectOutside {
        /// The object's `track_id`.
        track_id: u64,
        /// The frame.
        frame: usize,
        /// Its box, image pixels.
        bbox_xyxy_px: [f64; 4],
    },
    /// An output folder that cannot be created.
    #[error("creating {}", path.display())]
    CreateDir {
        /// The folder.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// An image that cannot be encoded.
    #[error("encoding {}", path.display())]
    Encode {
        /// The file it was for.
        path: PathBuf,
        /// The encoder's error.
        #[source]
        source: image::ImageError,
    },
    /// A record that cannot be written as JSON Lines.
    #[error(transparent)]
    Format(#[from] FormatError),
    /// A file that cannot be written (the error of [`crate::session`], naming the file).
    #[error(transparent)]
    Write(Box<dyn std::error::Error + Send + Sync>),
    /// A `[[view]]` name that is empty, repeated, or not letters, digits and `_`.
    #[error("view name {name:?} must be unique and made of letters, digits and _")]
    ViewName {
        /// The name.
        name: String,
    },
    /// An object's `in_views` naming no `[[view]]`.
    #[error("object {track_id}: in_views names {name:?}, which is no [[view]]")]
    UnknownView {
        /// The object's `track_id`.
        track_id: u64,
        /// The name.
        name: String,
    },
    /// A `[tag]` that cannot be drawn.
    #[error("[tag]: {reason}")]
    Tag {
        /// What is wrong with it.
        reason: String,
    },
    /// One view of a multi-camera scene.
    #[error("view {name:?}")]
    View {
        /// The view's name.
        name: String,
        /// What went wrong in it.
        #[source]
        source: Box<SynthError>,
    },
}

impl SynthError {
    fn write(e: impl Into<Box<dyn std::error::Error + Send + Sync>>) -> Self {
        Self::Write(e.into())
    }
}

/// The one scene schema.
pub const SCENE_SCHEMA: &str = "deskrange/scene@1";

/// The embedded demo scene (`assets/demo/scene.toml`).
pub const DEMO_SCENE_TOML: &str = include_str!("../../assets/demo/scene.toml");

/// A synthetic workspace.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Always [`SCENE_SCHEMA`].
    pub schema: String,
    /// Name, copied into the profile.
    #[serde(default)]
    pub name: Option<String>,
    /// Number of frames; default: the longest object path.
    #[serde(default)]
    pub frames: Option<usize>,
    /// Frame rate for `time_s`, Hz.
    #[serde(default = "default_rate")]
    pub frame_rate_hz: f64,
    /// Intrinsics (profile `[camera]` layout).
    pub camera: CameraSection,
    /// The camera pose over the table.
    pub workspace: SceneWorkspace,
    /// The marker on the table.
    pub marker: SceneMarker,
    /// Colours and table extent.
    #[serde(default)]
    pub render: RenderSection,
    /// The objects.
    #[serde(default, rename = "object")]
    pub objects: Vec<SceneObject>,
    /// More than one camera (`[[view]]`): each renders the same objects into its own folder
    /// ([`views`]); `[workspace]` and `[marker]` are then the defaults of each view's.
    #[serde(default, rename = "view", skip_serializing_if = "Vec::is_empty")]
    pub views: Vec<views::SceneView>,
    /// A printed AprilTag lying on the table at the World's origin, x along the World's x — the
    /// tag every camera of a multi-camera scene is calibrated to (`calibrate tag --world tag`
    /// on a view's `background/empty.png` gives that view's `[world_from_camera]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tag: Option<SceneTag>,
    /// Set on a view's scene ([`Scene::view_scene`]): where this camera's own frame (x along its
    /// heading) lies in the scene's shared World, so that the table is drawn where it is in that
    /// World and the profile and truth are given in it.
    #[serde(skip)]
    pub world_from_view: Option<views::PlanarPose>,
}

fn default_rate() -> f64 {
    30.0
}

/// A tag on the table (`[tag]` in a scene): centred on the World's origin, its printed x axis
/// along the World's x, its printed top towards +y; one white cell of margin round the black
/// square, as printed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneTag {
    /// `tag36h11` (the default), `tag25h9` or `tag16h5`.
    #[serde(default = "default_tag_family")]
    pub family: String,
    /// Its id in the family.
    #[serde(default)]
    pub id: u32,
    /// Side of the black square, metres.
    pub size_m: f64,
}

fn default_tag_family() -> String {
    "tag36h11".to_owned()
}

impl SceneTag {
    /// The printed pattern (`true` = white, border included), or why there is none.
    ///
    /// # Errors
    /// An unknown family, an id past its last, a size that is not a positive length.
    pub fn pattern(&self) -> Result<Vec<Vec<bool>>, SynthError> {
        let bad = |reason: String| SynthError::Tag { reason };
        if !(self.size_m.is_finite() && self.size_m > 0.0) {
            return Err(bad(format!(
                "size_m must be a positive length, got {}",
                self.size_m
            )));
        }
        let family =
            crate::calib::apriltag::TagFamily::from_name(&self.family).ok_or_else(|| {
                bad(format!(
                    "family {:?}: not one of tag36h11, tag25h9, tag16h5",
                    self.family
                ))
            })?;
        family.pattern(self.id).ok_or_else(|| {
            bad(format!(
                "id {}: {} has ids 0–{}",
                self.id,
                family,
                family.id_count() - 1
            ))
        })
    }

    /// At least half the printed tag's side, its white margin included, metres (the margin is
    /// one cell: a third of the black square's side at most, tag16h5's 6 cells).
    pub fn outer_half_m(&self) -> f64 {
        0.5 * self.size_m * 8.0 / 6.0
    }

    /// Whether World table point (x, y) is white on the tag (its margin included), black, or
    /// off it (`None`); `pattern` is the family's pattern of the tag's id.
    pub fn shade_at(&self, pattern: &[Vec<bool>], x_m: f64, y_m: f64) -> Option<bool> {
        let w = pattern.len() as f64;
        // Tag coordinates −1..1 over the black square, v down as printed.
        let (u, v) = (x_m / (0.5 * self.size_m), -y_m / (0.5 * self.size_m));
        let (col, row) = (((u + 1.0) / 2.0 * w).floor(), ((v + 1.0) / 2.0 * w).floor());
        if col < -1.0 || row < -1.0 || col > w || row > w {
            return None;
        }
        if col < 0.0 || row < 0.0 || col >= w || row >= w {
            return Some(true);
        }
        pattern
            .get(row as usize)
            .and_then(|r| r.get(col as usize))
            .copied()
    }
}

/// Camera pose: H, θ, X_camera.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneWorkspace {
    /// H, metres.
    pub camera_height_m: f64,
    /// θ, degrees.
    pub camera_tilt_deg: f64,
    /// X_camera, metres.
    #[serde(default)]
    pub camera_offset_m: f64,
    /// φ: the camera's roll about its optical axis, degrees (0: the paper's camera). A rolled
    /// scene's profile carries it (and so uses the plane model).
    #[serde(default)]
    pub camera_roll_deg: f64,
}

/// A flat marker lying on the table; its bottom (near) edge is what the operator clicks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneMarker {
    /// W: width of the bottom edge, metres.
    pub width_m: f64,
    /// L′: world x of the bottom edge, metres.
    pub distance_m: f64,
    /// World y of the marker's centre, metres (left positive).
    #[serde(default)]
    pub lateral_m: f64,
    /// Extent away from the camera, metres (visual only).
    #[serde(default = "default_marker_depth")]
    pub depth_m: f64,
}

fn default_marker_depth() -> f64 {
    0.03
}

/// Colours (RGB) and the table's extent in world x and y, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderSection {
    /// Table top colour.
    pub table_rgb: [u8; 3],
    /// Colour above and beside the table.
    pub wall_rgb: [u8; 3],
    /// Marker colour.
    pub marker_rgb: [u8; 3],
    /// Table extent along world x, metres.
    pub table_x_m: [f64; 2],
    /// Table extent along world y, metres.
    pub table_y_m: [f64; 2],
    /// Spacing of the faint grid on the table, metres (0: none).
    pub grid_m: f64,
}

impl Default for RenderSection {
    fn default() -> Self {
        Self {
            table_rgb: [196, 160, 118],
            wall_rgb: [200, 205, 212],
            marker_rgb: [25, 25, 30],
            table_x_m: [-1.0, 2.5],
            table_y_m: [-0.9, 0.9],
            grid_m: 0.1,
        }
    }
}

/// A card standing on its bottom edge, facing the camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneObject {
    /// Track id in the detections.
    pub track_id: u64,
    /// Label in the detections.
    #[serde(default = "default_label")]
    pub label: String,
    /// Width of the bottom edge (along world y), metres.
    pub width_m: f64,
    /// Height (in its plane), metres.
    pub height_m: f64,
    /// Colour.
    #[serde(default = "default_object_rgb")]
    pub rgb: [u8; 3],
    /// Per frame: world `[x, y, lift]` of the bottom-edge centre, metres. The last entry holds
    /// for later frames.
    pub path: Vec<[f64; 3]>,
    /// An occluder (a hand or an arm passing in front of a camera): drawn, never detected, and
    /// an object whose box it covers by half or more from nearer the camera is not detected in
    /// that frame. It may leave the image.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub occluder: bool,
    /// With `[[view]]`s: the views it is in (empty: every view), e.g. a hand close to one camera
    /// and out of the others' sight.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub in_views: Vec<String>,
}

fn default_label() -> String {
    "object".to_owned()
}

fn default_object_rgb() -> [u8; 3] {
    [200, 60, 50]
}

/// Noise added to what the operator and the detector report (the truth stays exact).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Noise {
    /// σ of each coordinate of each marker click, pixels.
    pub click_px: f64,
    /// σ of each box edge, pixels.
    pub box_px: f64,
    /// Seed of the noise.
    pub seed: u64,
}

/// The truth of one detection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TruthRecord {
    /// Frame number.
    pub frame: u64,
    /// Track id.
    pub track_id: u64,
    /// Label.
    pub label: String,
    /// Desk (lift 0) or air.
    pub support: SupportRecord,
    /// Depth of the contact point (camera z), metres.
    pub depth_m: f64,
    /// Contact point, camera frame, metres.
    pub point_in_camera_m: [f64; 3],
    /// Contact point, world frame, metres.
    pub point_in_world_m: [f64; 3],
    /// The noise-free box, raw pixels.
    pub bbox_xyxy_px: [f64; 4],
}

/// Everything a scene produces except the images.
#[derive(Debug, Clone, PartialEq)]
pub struct Synth {
    /// The profile an operator would have made (clicks perturbed by the noise).
    pub profile: Profile,
    /// The detections, one record per frame.
    pub frames: Vec<FrameRecord>,
    /// The truth, one record per detection, in the same order.
    pub truth: Vec<TruthRecord>,
}

/// The scene's camera: intrinsics and pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneCamera {
    /// K and distortion.
    pub intrinsics: Intrinsics,
    /// The default World frame pose.
    pub world_from_camera: RigidTransform,
}

impl SceneCamera {
    /// A world point in the camera frame.
    pub fn camera_from_world(&self, p: [f64; 3]) -> [f64; 3] {
        let r = &self.world_from_camera.rotation;
        let t = &self.world_from_camera.translation_m;
        let d = [p[0] - t[0], p[1] - t[1], p[2] - t[2]];
        [
            r[0][0] * d[0] + r[1][0] * d[1] + r[2][0] * d[2],
            r[0][1] * d[0] + r[1][1] * d[1] + r[2][1] * d[2],
            r[0][2] * d[0] + r[1][2] * d[1] + r[2][2] * d[2],
        ]
    }

    /// A world point to a raw pixel (`None` behind the camera).
    pub fn project_world(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        self.intrinsics.project_to_raw_px(self.camera_from_world(p))
    }

    /// The raw pixels of a sheet lying on the table, its near edge (`width_m`, across the world
    /// x axis, centred on y = 0) at world x = `near_x_m`, its sides `depth_m` long: near-left,
    /// near-right, far-right, far-left, the order `[sheet] corners_px` takes. `None` when a corner
    /// is behind the camera.
    pub fn sheet_corners_px(
        &self,
        near_x_m: f64,
        width_m: f64,
        depth_m: f64,
    ) -> Option<[[f64; 2]; 4]> {
        let half = 0.5 * width_m;
        let far = near_x_m + depth_m;
        let mut out = [[0.0; 2]; 4];
        for (slot, [x, y]) in out.iter_mut().zip([
            [near_x_m, half],
            [near_x_m, -half],
            [far, -half],
            [far, half],
        ]) {
            *slot = self.project_world([x, y, 0.0])?;
        }
        Some(out)
    }
}

impl Scene {
    /// Parse a scene from TOML.
    ///
    /// # Errors
    /// TOML errors, an unknown schema.
    pub fn from_toml_str(text: &str) -> Result<Self, SynthError> {
        let scene: Self = toml::from_str(text).map_err(SynthError::Toml)?;
        if scene.schema != SCENE_SCHEMA {
            return Err(SynthError::Schema {
                schema: scene.schema,
            });
        }
        if let Some(tag) = &scene.tag {
            tag.pattern()?;
        }
        Ok(scene)
    }

    /// The embedded demo scene.
    ///
    /// # Errors
    /// Never for the shipped file (a test checks it).
    pub fn demo() -> Result<Self, SynthError> {
        Self::from_toml_str(DEMO_SCENE_TOML)
    }

    /// Number of frames.
    pub fn frame_count(&self) -> usize {
        self.frames
            .unwrap_or_else(|| self.objects.iter().map(|o| o.path.len()).max().unwrap_or(1))
    }

    /// The camera, validated through the same rules as a profile.
    ///
    /// # Errors
    /// Invalid intrinsics or pose, naming the field.
    pub fn camera(&self) -> Result<SceneCamera, SynthError> {
        let profile = self.profile_template(MarkerSection {
            width_px: Some(1.0),
            bottom_v_px: Some(0.0),
            ..MarkerSection::default()
        });
        let calibration = profile.validate().map_err(SynthError::Camera)?;
        let intrinsics = *calibration.intrinsics().ok_or(SynthError::NoIntrinsics)?;
        Ok(SceneCamera {
            intrinsics,
            world_from_camera: *calibration.world_from_camera(),
        })
    }

    fn profile_template(&self, marker: MarkerSection) -> Profile {
        Profile {
            schema: Some(PROFILE_SCHEMA.to_owned()),
            name: self.name.clone(),
            camera: Some(self.camera.clone()),
            workspace: Some(WorkspaceSection {
                camera_height_m: self.workspace.camera_height_m,
                camera_tilt_deg: self.workspace.camera_tilt_deg,
                marker_width_m: Some(self.marker.width_m),
                marker_distance_m: Some(self.marker.distance_m),
                camera_offset_m: self.workspace.camera_offset_m,
                camera_roll_deg: (self.workspace.camera_roll_deg != 0.0)
                    .then_some(self.workspace.camera_roll_deg),
                model: None,
            }),
            marker: Some(marker),
            world_from_camera: None,
            uncertainty: None,
            sheet: None,
            tag: None,
            robot: None,
            zenoh: None,
        }
    }

    /// Where object `index` is at `frame`: world `[x, y, lift]`.
    pub fn object_position(&self, index: usize, frame: usize) -> Option<[f64; 3]> {
        let object = self.objects.get(index)?;
        object
            .path
            .get(frame)
            .or_else(|| object.path.last())
            .copied()
    }

    /// The occluders' boxes at `frame` (raw pixels, not clipped to the image) with their depth.
    fn occluder_boxes(&self, camera: &SceneCamera, frame: usize) -> Vec<([f64; 4], f64)> {
        (0..self.objects.len())
            .filter(|&i| self.objects.get(i).is_some_and(|o| o.occluder))
            .filter_map(|i| self.card_in_camera(camera, i, frame))
            .filter(|card| card[4] > 0.0)
            .map(|card| (card_box(&camera.intrinsics, card), card[4]))
            .collect()
    }

    /// The object's card in the camera frame at `frame`: `(x_left, x_right, y_top, y_bottom, z)`.
    pub fn card_in_camera(
        &self,
        camera: &SceneCamera,
        index: usize,
        frame: usize,
    ) -> Option<[f64; 5]> {
        let object = self.objects.get(index)?;
        let [x, y, lift] = self.object_position(index, frame)?;
        let c = camera.camera_from_world([x, y, lift]);
        let half = 0.5 * object.width_m;
        Some([c[0] - half, c[0] + half, c[1] - object.height_m, c[1], c[2]])
    }

    /// Generate profile, detections and truth (no images).
    ///
    /// # Errors
    /// An object or the marker outside the image or behind the camera, invalid sizes.
    pub fn generate(&self, noise: &Noise, hints: bool) -> Result<Synth, SynthError> {
        let camera = self.camera()?;
        let k = camera.intrinsics;
        let (w, h) = (f64::from(k.width_px), f64::from(k.height_px));
        let inside = |p: [f64; 2]| p[0] >= 0.0 && p[0] <= w - 1.0 && p[1] >= 0.0 && p[1] <= h - 1.0;
        let mut rng = Rng::new(noise.seed);
        let m = &self.marker;
        if !(m.width_m > 0.0 && m.depth_m > 0.0) {
            return Err(SynthError::MarkerSize {
                width_m: m.width_m,
                depth_m: m.depth_m,
            });
        }
        let left_w = [m.distance_m, m.lateral_m + 0.5 * m.width_m, 0.0];
        let right_w = [m.distance_m, m.lateral_m - 0.5 * m.width_m, 0.0];
        let (Some(left), Some(right)) =
            (camera.project_world(left_w), camera.project_world(right_w))
        else {
            return Err(SynthError::MarkerBehind);
        };
        if !(inside(left) && inside(right)) {
            return Err(SynthError::MarkerOutside {
                left_px: left,
                right_px: right,
            });
        }
        let mut click = |p: [f64; 2]| {
            [
                p[0] + noise.click_px * rng.gaussian(),
                p[1] + noise.click_px * rng.gaussian(),
            ]
        };
        let marker = MarkerSection {
            left_px: Some(click(left)),
            right_px: Some(click(right)),
            ..MarkerSection::default()
        };
        let mut profile = self.profile_template(marker);
        if let Some(pose) = &self.world_from_view {
            profile.world_from_camera = Some(crate::solver::profile::WorldFromCameraSection {
                matrix: pose
                    .transform()
                    .compose(&camera.world_from_camera)
                    .to_matrix_row_major()
                    .to_vec(),
            });
        }
        profile.validate().map_err(SynthError::Profile)?;

        let mut frames = Vec::new();
        let mut truth = Vec::new();
        for frame in 0..self.frame_count() {
            let mut record = FrameRecord {
                frame: frame as u64,
                time_s: Some(frame as f64 / self.frame_rate_hz),
                capture_time_unix_s: None,
                detections: Vec::new(),
            };
            let occluders = self.occluder_boxes(&camera, frame);
            for (index, object) in self.objects.iter().enumerate() {
                if object.occluder {
                    continue;
                }
                if !(object.width_m > 0.0 && object.height_m > 0.0) {
                    return Err(SynthError::ObjectSize {
                        track_id: object.track_id,
                    });
                }
                let Some([x, y, lift]) = self.object_position(index, frame) else {
                    continue;
                };
                if lift < 0.0 {
                    return Err(SynthError::BelowTable {
                        track_id: object.track_id,
                        frame,
                    });
                }
                let Some(card) = self.card_in_camera(&camera, index, frame) else {
                    continue;
                };
                let [xl, xr, yt, yb, z] = card;
                if z <= 0.0 {
                    return Err(SynthError::ObjectBehind {
                        track_id: object.track_id,
                        frame,
                    });
                }
                let bbox = card_box(&k, [xl, xr, yt, yb, z]);
                if !(inside([bbox[0], bbox[1]]) && inside([bbox[2], bbox[3]])) {
                    return Err(SynthError::ObjectOutside {
                        track_id: object.track_id,
                        frame,
                        bbox_xyxy_px: bbox,
                    });
                }
                if views::occluded(bbox, z, &occluders) {
                    continue;
                }
                let support = if lift > 0.0 {
                    SupportRecord::Air
                } else {
                    SupportRecord::Desk
                };
                let noisy = bbox.map(|v| v + noise.box_px * rng.gaussian());
                let point_in_camera_m = camera.camera_from_world([x, y, lift]);
                let point_in_world_m = self.world_from_view.map_or([x, y, lift], |pose| {
                    pose.transform().transform_point([x, y, lift])
                });
                record.detections.push(DetectionRecord {
                    track_id: Some(object.track_id),
                    label: Some(object.label.clone()),
                    score: None,
                    bbox_xyxy_px: noisy,
                    support: hints.then_some(support),
                    hand: None,
                });
                truth.push(TruthRecord {
                    frame: frame as u64,
                    track_id: object.track_id,
                    label: object.label.clone(),
                    support,
                    depth_m: point_in_camera_m[2],
                    point_in_camera_m,
                    point_in_world_m,
                    bbox_xyxy_px: bbox,
                });
            }
            frames.push(record);
        }
        Ok(Synth {
            profile,
            frames,
            truth,
        })
    }
}

/// The raw-image box of a fronto-parallel card `(x_left, x_right, y_top, y_bottom, z)` (camera
/// frame): exact without distortion, the hull of densely sampled distorted edges with it.
pub fn card_box(k: &Intrinsics, card: [f64; 5]) -> [f64; 4] {
    let [xl, xr, yt, yb, z] = card;
    let project = |x: f64, y: f64| {
        let (xd, yd) = k.distortion.distort(x / z, y / z);
        [k.fx_px * xd + k.cx_px, k.fy_px * yd + k.cy_px]
    };
    if k.distortion == Distortion::default() {
        let a = project(xl, yt);
        let b = project(xr, yb);
        return [a[0], a[1], b[0], b[1]];
    }
    const SAMPLES: usize = 256;
    let mut bbox = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for i in 0..=SAMPLES {
        let t = i as f64 / SAMPLES as f64;
        let x = xl + (xr - xl) * t;
        let y = yt + (yb - yt) * t;
        for p in [
            project(x, yt),
            project(x, yb),
            project(xl, y),
            project(xr, y),
        ] {
            bbox[0] = bbox[0].min(p[0]);
            bbox[1] = bbox[1].min(p[1]);
            bbox[2] = bbox[2].max(p[0]);
            bbox[3] = bbox[3].max(p[1]);
        }
    }
    bbox
}

/// Generate a scene into `out`: `frame_NNNN.png` and `background/empty.png` (the workspace
/// without objects; unless `images` is false), `profile.toml`, `detections.jsonl`, `truth.jsonl`. `on_frame(done, total)` reports rendering progress.
///
/// # Errors
/// As [`Scene::generate`], and I/O errors naming the file.
pub fn write_dir(
    scene: &Scene,
    noise: &Noise,
    hints: bool,
    images: bool,
    out: &std::path::Path,
    mut on_frame: impl FnMut(usize, usize),
) -> Result<Synth, SynthError> {
    let synth = scene.generate(noise, hints)?;
    std::fs::create_dir_all(out).map_err(|source| SynthError::CreateDir {
        path: out.to_path_buf(),
        source,
    })?;
    crate::session::save_profile(&out.join("profile.toml"), &synth.profile)
        .map_err(SynthError::write)?;
    crate::session::write_atomic(
        &out.join("detections.jsonl"),
        crate::formats::to_jsonl(&synth.frames)?.as_bytes(),
    )
    .map_err(SynthError::write)?;
    crate::session::write_atomic(
        &out.join("truth.jsonl"),
        crate::formats::to_jsonl(&synth.truth)?.as_bytes(),
    )
    .map_err(SynthError::write)?;
    if images {
        let camera = scene.camera()?;
        let total = scene.frame_count();
        let background = out.join("background");
        std::fs::create_dir_all(&background).map_err(|source| SynthError::CreateDir {
            path: background.clone(),
            source,
        })?;
        let path = background.join("empty.png");
        let mut bytes = Vec::new();
        render::render_empty(scene, &camera)
            .write_to(
                &mut std::io::Cursor::new(&mut bytes),
                image::ImageFormat::Png,
            )
            .map_err(|source| SynthError::Encode {
                path: path.clone(),
                source,
            })?;
        crate::session::write_atomic(&path, &bytes).map_err(SynthError::write)?;
        for frame in 0..total {
            let image = render::render_frame(scene, &camera, frame);
            let path = out.join(format!("frame_{frame:04}.png"));
            let mut bytes = Vec::new();
            image
                .write_to(
                    &mut std::io::Cursor::new(&mut bytes),
                    image::ImageFormat::Png,
                )
                .map_err(|source| SynthError::Encode {
                    path: path.clone(),
                    source,
                })?;
            crate::session::write_atomic(&path, &bytes).map_err(SynthError::write)?;
            on_frame(frame + 1, total);
        }
    }
    Ok(synth)
}
