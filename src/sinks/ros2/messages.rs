//! The message types, field for field as their `.msg` definitions (the CDR encoding is serde's
//! field order).

use serde::Serialize;
use serde::ser::SerializeTuple as _;

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
pub struct Time {
    /// Seconds since the Unix epoch.
    pub sec: i32,
    /// Nanoseconds within the second.
    pub nanosec: u32,
}

impl Time {
    /// From seconds since the Unix epoch (nanoseconds rounded; out-of-range values saturate
    /// at the ends of ROS 2's 32-bit seconds, and a non-finite time is the epoch).
    pub fn from_unix_s(t_s: f64) -> Self {
        if !t_s.is_finite() {
            return Self::default();
        }
        // Whole seconds first: t·1e9 would be past f64's exact integers (2^53 ns ≈ 104 days).
        let mut sec = t_s.floor();
        let mut nanosec = ((t_s - sec) * 1e9).round();
        if nanosec >= 1e9 {
            sec += 1.0;
            nanosec = 0.0;
        }
        Self {
            sec: sec.clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32,
            nanosec: nanosec as u32,
        }
    }

    /// Seconds since the Unix epoch.
    pub fn as_unix_s(self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }

    /// Nanoseconds since the Unix epoch (MCAP's log and publish times); 0 before it.
    pub fn as_unix_ns(self) -> u64 {
        u64::try_from(i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)).unwrap_or(0)
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct Header {
    /// When the frame was captured.
    pub stamp: Time,
    /// The frame the positions are in.
    pub frame_id: String,
}

/// `geometry_msgs/msg/Point` and `geometry_msgs/msg/Vector3` (the same fields).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct Xyz {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

impl From<[f64; 3]> for Xyz {
    fn from(v: [f64; 3]) -> Self {
        Self {
            x: v[0],
            y: v[1],
            z: v[2],
        }
    }
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

/// `geometry_msgs/msg/Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct Pose {
    /// Position, metres.
    pub position: Xyz,
    /// Orientation.
    pub orientation: Quaternion,
}

/// A fixed-size `float64[N]` (CDR: no length in front).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct F64Array<const N: usize>(pub [f64; N]);

impl<const N: usize> Serialize for F64Array<N> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(N)?;
        for v in &self.0 {
            t.serialize_element(v)?;
        }
        t.end()
    }
}

/// `geometry_msgs/msg/PoseWithCovariance`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PoseWithCovariance {
    /// The pose.
    pub pose: Pose,
    /// 6×6 row-major (x, y, z, rot x, rot y, rot z), m² and rad².
    pub covariance: F64Array<36>,
}

/// `vision_msgs/msg/ObjectHypothesis`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ObjectHypothesis {
    /// The class (deskrange: the label).
    pub class_id: String,
    /// Confidence in [0, 1].
    pub score: f64,
}

/// `vision_msgs/msg/ObjectHypothesisWithPose`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ObjectHypothesisWithPose {
    /// Class and score.
    pub hypothesis: ObjectHypothesis,
    /// Where, with its covariance.
    pub pose: PoseWithCovariance,
}

/// `vision_msgs/msg/BoundingBox3D`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BoundingBox3D {
    /// Centre pose.
    pub center: Pose,
    /// Size, metres (zero where unknown).
    pub size: Xyz,
}

/// `vision_msgs/msg/Detection3D`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Detection3D {
    /// The frame's header.
    pub header: Header,
    /// One hypothesis: the label and the solved point.
    pub results: Vec<ObjectHypothesisWithPose>,
    /// The point as a box of unknown size.
    pub bbox: BoundingBox3D,
    /// The track id as text (empty when untracked).
    pub id: String,
}

/// `vision_msgs/msg/Detection3DArray`: one frame's results.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Detection3DArray {
    /// Capture time and [`WORLD_FRAME_ID`](super::WORLD_FRAME_ID).
    pub header: Header,
    /// One per solved detection, in input order (empty for a frame with none: a heartbeat).
    pub detections: Vec<Detection3D>,
}

/// `sensor_msgs/msg/RegionOfInterest`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
pub struct RegionOfInterest {
    /// Left edge.
    pub x_offset: u32,
    /// Top edge.
    pub y_offset: u32,
    /// Height (0: the full image).
    pub height: u32,
    /// Width (0: the full image).
    pub width: u32,
    /// Whether to rectify the region.
    pub do_rectify: bool,
}

/// `sensor_msgs/msg/CameraInfo`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CameraInfo {
    /// Capture time and [`super::CAMERA_FRAME_ID`].
    pub header: Header,
    /// Image height, px.
    pub height: u32,
    /// Image width, px.
    pub width: u32,
    /// `plumb_bob`.
    pub distortion_model: String,
    /// k1 k2 p1 p2 k3.
    pub d: Vec<f64>,
    /// The intrinsic matrix, row-major.
    pub k: F64Array<9>,
    /// Rectification: identity (a monocular camera).
    pub r: F64Array<9>,
    /// Projection: K with a zero fourth column.
    pub p: F64Array<12>,
    /// 0: no binning.
    pub binning_x: u32,
    /// 0: no binning.
    pub binning_y: u32,
    /// The full image.
    pub roi: RegionOfInterest,
}

/// `geometry_msgs/msg/Transform`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct Transform {
    /// Metres.
    pub translation: Xyz,
    /// Rotation.
    pub rotation: Quaternion,
}

/// `geometry_msgs/msg/TransformStamped`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TransformStamped {
    /// Stamp and the parent frame.
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// parent_from_child.
    pub transform: Transform,
}

/// `tf2_msgs/msg/TFMessage`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TfMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

/// `geometry_msgs/msg/PointStamped`: on `/<cell>/motion_end`, where a moving track is predicted
/// to stop, stamped with the predicted time.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct PointStamped {
    /// The predicted end time and the World frame.
    pub header: Header,
    /// The predicted end point, metres.
    pub point: Xyz,
}

/// `sensor_msgs/msg/CompressedImage`: the camera's frame on `/<cell>/image_raw/compressed` (what
/// `image_transport`'s compressed transport publishes), beside `/<cell>/camera_info`.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct CompressedImage {
    /// Capture time and [`super::CAMERA_FRAME_ID`].
    pub header: Header,
    /// `jpeg`.
    pub format: String,
    /// The encoded image.
    pub data: Vec<u8>,
}

impl CompressedImage {
    /// The frame as a JPEG stamped `stamp_s` in the camera's optical frame `frame_id`
    /// ([`super::CAMERA_FRAME_ID`] unless the profile names another).
    ///
    /// # Errors
    /// The frame cannot be encoded as a JPEG.
    pub fn jpeg(
        stamp_s: f64,
        frame_id: &str,
        frame: &crate::source::Frame,
    ) -> Result<Self, image::ImageError> {
        Ok(Self {
            header: Header {
                stamp: Time::from_unix_s(stamp_s),
                frame_id: frame_id.to_owned(),
            },
            format: "jpeg".to_owned(),
            data: frame.jpeg(crate::rerun_log::JPEG_QUALITY)?,
        })
    }
}
