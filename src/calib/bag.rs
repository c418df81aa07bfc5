//! The robot's poses and the camera's images from a ROS 2 recording (an MCAP file, rosbag2's
//! default storage): `/tf` and `/tf_static` (`tf2_msgs/msg/TFMessage`) give the transform tree,
//! an image topic (`sensor_msgs/msg/Image` or `CompressedImage`) the frames, each stamped by its
//! header. For `calibrate robot --gripper-tag --bag`: the gripper's pose in the robot's base at
//! each image's stamp, as tf2's `lookupTransform(base, gripper, stamp)` gives it (each dynamic
//! edge interpolated between its two samples around the stamp, translation linearly, rotation by
//! slerp), and whether the robot stood still then.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use serde::Deserialize;

use crate::fuse::mcap_in::{self, FuseInputError, Header, McapMessage, Xyz, cdr_string};
use crate::solver::transform::RigidTransform;

/// Why a recording gives no poses or images.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    /// The file cannot be read.
    #[error("{}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// Not an MCAP file, a damaged one, or a message that does not decode.
    #[error(transparent)]
    Mcap(#[from] FuseInputError),
    /// A message of the image topic or of `/tf` that does not decode.
    #[error("{}: message {index} of {topic}: {message}", path.display())]
    Decode {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// Its number on the topic, from 0.
        index: usize,
        /// Why.
        message: String,
    },
    /// No message on the image topic.
    #[error(
        "{}: no sensor_msgs/msg/Image or CompressedImage messages on {topic} (topics with images: {found})",
        path.display()
    )]
    NoImages {
        /// The file.
        path: PathBuf,
        /// The topic asked for.
        topic: String,
        /// The image topics the file has, comma-separated.
        found: String,
    },
    /// A frame given two parents.
    #[error("{}: frame {child:?} has two parents in /tf, {first:?} and {second:?}", path.display())]
    TwoParents {
        /// The file.
        path: PathBuf,
        /// The frame.
        child: String,
        /// Its first parent.
        first: String,
        /// The other.
        second: String,
    },
}

/// Why a transform cannot be looked up.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TfError {
    /// A frame no transform names.
    #[error("no transform names frame {0:?}")]
    UnknownFrame(String),
    /// Two frames in different trees.
    #[error("frames {0:?} and {1:?} are not connected in the transform tree")]
    NotConnected(String, String),
    /// A stamp outside a dynamic edge's samples.
    #[error(
        "the transform {parent} -> {child} is known from {first_s:.3} s to {last_s:.3} s, not at {t_s:.3} s"
    )]
    Extrapolation {
        /// The edge's parent frame.
        parent: String,
        /// Its child frame.
        child: String,
        /// The stamp asked for, seconds.
        t_s: f64,
        /// Its first sample, seconds.
        first_s: f64,
        /// Its last sample, seconds.
        last_s: f64,
    },
}

/// One frame of the image topic, as 8-bit grey.
#[derive(Debug, Clone, PartialEq)]
pub struct BagImage {
    /// Its header's stamp, seconds.
    pub stamp_s: f64,
    /// Its number on the topic, from 0.
    pub index: usize,
    /// Width, pixels.
    pub width_px: u32,
    /// Height, pixels.
    pub height_px: u32,
    /// Row-major grey levels.
    pub gray: Vec<u8>,
}

/// One edge of the tree: a child frame's pose in its parent, fixed or sampled.
#[derive(Debug, Clone, Default)]
struct Edge {
    parent: String,
    fixed: Option<RigidTransform>,
    samples: Vec<(f64, RigidTransform)>,
}

/// The transform tree of `/tf` and `/tf_static`: each frame's parent and its pose in it.
#[derive(Debug, Clone, Default)]
pub struct TfTree {
    edges: BTreeMap<String, Edge>,
}

/// A sample this far outside an edge's samples is still taken (the nearest one), seconds: a
/// joint-state publisher at 10 Hz leaves the first image of a recording up to this much early.
const EDGE_SLACK_S: f64 = 0.1;

impl TfTree {
    /// `parent_from_child` at `stamp_s` (a static one holds for every stamp). The caller
    /// refuses a child with a second parent.
    fn insert(&mut self, parent: &str, child: &str, stamp_s: f64, t: RigidTransform, fixed: bool) {
        let edge = self.edges.entry(child.to_owned()).or_default();
        edge.parent = parent.to_owned();
        if fixed {
            edge.fixed = Some(t);
        } else {
            edge.samples.push((stamp_s, t));
        }
    }

    fn parent_of(&self, child: &str) -> Option<&str> {
        self.edges.get(child).map(|e| e.parent.as_str())
    }

    /// `parent_from_child` of `child`'s edge at `t_s`.
    fn edge_at(&self, child: &str, t_s: f64) -> Result<RigidTransform, TfError> {
        let edge = self
            .edges
            .get(child)
            .ok_or_else(|| TfError::UnknownFrame(child.to_owned()))?;
        if let Some(t) = edge.fixed {
            return Ok(t);
        }
        let (Some(first), Some(last)) = (edge.samples.first(), edge.samples.last()) else {
            return Err(TfError::UnknownFrame(child.to_owned()));
        };
        let out_of_range = || TfError::Extrapolation {
            parent: edge.parent.clone(),
            child: child.to_owned(),
            t_s,
            first_s: first.0,
            last_s: last.0,
        };
        if t_s < first.0 - EDGE_SLACK_S || t_s > last.0 + EDGE_SLACK_S {
            return Err(out_of_range());
        }
        if t_s <= first.0 {
            return Ok(first.1);
        }
        if t_s >= last.0 {
            return Ok(last.1);
        }
        let after = edge.samples.partition_point(|(s, _)| *s <= t_s);
        let (Some(a), Some(b)) = (edge.samples.get(after - 1), edge.samples.get(after)) else {
            return Err(out_of_range());
        };
        let w = if b.0 > a.0 {
            (t_s - a.0) / (b.0 - a.0)
        } else {
            0.0
        };
        Ok(interpolate(&a.1, &b.1, w))
    }

    /// The chain from `frame` up to its root: the frames and `root_from_frame` at `t_s`.
    fn to_root(&self, frame: &str, t_s: f64) -> Result<(String, RigidTransform), TfError> {
        let mut root_from = RigidTransform::IDENTITY;
        let mut at = frame.to_owned();
        // A tree of n edges has chains of at most n (a cycle would loop: bounded).
        for _ in 0..=self.edges.len() {
            let Some(parent) = self.parent_of(&at).map(str::to_owned) else {
                return Ok((at, root_from));
            };
            root_from = self.edge_at(&at, t_s)?.compose(&root_from);
            at = parent;
        }
        Err(TfError::NotConnected(frame.to_owned(), at))
    }

    /// `base_from_target` at `t_s`, as tf2's `lookupTransform(base, target, t)`.
    ///
    /// # Errors
    /// A frame no transform names, two frames in different trees, a stamp outside a dynamic
    /// edge's samples.
    pub fn lookup(&self, base: &str, target: &str, t_s: f64) -> Result<RigidTransform, TfError> {
        let known =
            |f: &str| self.edges.contains_key(f) || self.edges.values().any(|e| e.parent == f);
        for f in [base, target] {
            if !known(f) {
                return Err(TfError::UnknownFrame(f.to_owned()));
            }
        }
        let (root_b, root_from_base) = self.to_root(base, t_s)?;
        let (root_t, root_from_target) = self.to_root(target, t_s)?;
        if root_b != root_t {
            return Err(TfError::NotConnected(base.to_owned(), target.to_owned()));
        }
        Ok(root_from_base.inverse().compose(&root_from_target))
    }

    /// Whether `base_from_target` stays within `still_m` and `still_deg` of its pose at `t_s`
    /// over `t_s ± window_s` (the robot stood still for the image).
    pub fn still(
        &self,
        base: &str,
        target: &str,
        t_s: f64,
        window_s: f64,
        still_m: f64,
        still_deg: f64,
    ) -> Result<bool, TfError> {
        let at = self.lookup(base, target, t_s)?;
        for dt in [-window_s, -0.5 * window_s, 0.5 * window_s, window_s] {
            let Ok(other) = self.lookup(base, target, t_s + dt) else {
                return Ok(false);
            };
            let (m, deg) = difference(&at, &other);
            if m > still_m || deg > still_deg {
                return Ok(false);
            }
        }
        Ok(true)
    }
}

/// The distance between two poses' origins (metres) and the angle between their rotations
/// (degrees).
pub fn difference(a: &RigidTransform, b: &RigidTransform) -> (f64, f64) {
    let d = (Vector3::from(a.translation_m) - Vector3::from(b.translation_m)).norm();
    let angle = quaternion(a).angle_to(&quaternion(b)).to_degrees();
    (d, angle)
}

fn quaternion(t: &RigidTransform) -> UnitQuaternion<f64> {
    let [r0, r1, r2] = t.rotation;
    let m = nalgebra::Matrix3::from_rows(&[r0.into(), r1.into(), r2.into()]);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m))
}

fn interpolate(a: &RigidTransform, b: &RigidTransform, w: f64) -> RigidTransform {
    let q = quaternion(a).slerp(&quaternion(b), w);
    let ta = Vector3::from(a.translation_m);
    let tb = Vector3::from(b.translation_m);
    let t = ta + (tb - ta) * w;
    RigidTransform::from_translation_quaternion([t.x, t.y, t.z], [q.i, q.j, q.k, q.w])
}

/// `geometry_msgs/msg/TransformStamped`.
#[derive(Debug, Deserialize)]
pub(crate) struct TransformStamped {
    pub(crate) header: Header,
    #[serde(deserialize_with = "cdr_string")]
    pub(crate) child_frame_id: String,
    pub(crate) transform: Transform,
}

#[derive(Debug, Deserialize)]
pub(crate) struct Transform {
    translation: Xyz,
    rotation: mcap_in::Quaternion,
}

/// `tf2_msgs/msg/TFMessage`.
#[derive(Debug, Deserialize)]
pub(crate) struct TfMessage {
    pub(crate) transforms: Vec<TransformStamped>,
}

/// `sensor_msgs/msg/Image`.
#[derive(Debug, Deserialize)]
struct RawImage {
    header: Header,
    height: u32,
    width: u32,
    #[serde(deserialize_with = "cdr_string")]
    encoding: String,
    #[allow(dead_code)]
    is_bigendian: u8,
    step: u32,
    data: Vec<u8>,
}

/// `sensor_msgs/msg/CompressedImage`.
#[derive(Debug, Deserialize)]
pub(crate) struct CompressedImage {
    pub(crate) header: Header,
    #[serde(deserialize_with = "cdr_string")]
    pub(crate) format: String,
    pub(crate) data: Vec<u8>,
}

const IMAGE: &str = "sensor_msgs/msg/Image";
pub(crate) const COMPRESSED: &str = "sensor_msgs/msg/CompressedImage";
pub(crate) const TF: &str = "tf2_msgs/msg/TFMessage";

/// The grey image of a raw `sensor_msgs/msg/Image`.
fn raw_gray(m: &RawImage) -> Result<Vec<u8>, String> {
    let channels = match m.encoding.as_str() {
        "mono8" => 1,
        "rgb8" | "bgr8" => 3,
        "rgba8" | "bgra8" => 4,
        other => {
            return Err(format!(
                "encoding {other:?}: deskrange reads mono8, rgb8, bgr8, rgba8 and bgra8"
            ));
        }
    };
    let (w, h, step) = (m.width as usize, m.height as usize, m.step as usize);
    if step < w * channels || m.data.len() < step * h {
        return Err(format!(
            "{w}×{h} {} with step {step} needs {} bytes, the message has {}",
            m.encoding,
            step * h,
            m.data.len()
        ));
    }
    let bgr = m.encoding.starts_with("bgr");
    let mut gray = Vec::with_capacity(w * h);
    for row in m.data.chunks(step).take(h) {
        for px in row.chunks(channels).take(w) {
            gray.push(match px {
                [v] => *v,
                [a, g, b, ..] => {
                    let (r, b) = if bgr { (*b, *a) } else { (*a, *b) };
                    let y = 0.299 * f64::from(r) + 0.587 * f64::from(*g) + 0.114 * f64::from(b);
                    y.round().clamp(0.0, 255.0) as u8
                }
                _ => 0,
            });
        }
    }
    Ok(gray)
}

/// The image topic's frames (`None`: the recording's one image topic) and the transform tree of
/// the recording at `path`, and the topic read.
///
/// # Errors
/// [`BagError`]: the file, a message that does not decode (named by topic and number), no image
/// on `image_topic` or not one image topic to choose (the file's image topics named), a frame
/// with two parents.
pub fn read_bag(
    path: &Path,
    image_topic: Option<&str>,
) -> Result<(String, Vec<BagImage>, TfTree), BagError> {
    let bytes = std::fs::read(path).map_err(|source| BagError::Read {
        path: path.to_owned(),
        source,
    })?;
    let topic = match image_topic {
        Some(t) => t.to_owned(),
        None => {
            let mut topics = std::collections::BTreeSet::new();
            mcap_in::each_message(&bytes, path, |m| {
                if matches!(m.schema, IMAGE | COMPRESSED) {
                    topics.insert(m.topic.to_owned());
                }
                Ok(())
            })?;
            match topics.len() {
                1 => topics.into_iter().next().unwrap_or_default(),
                _ => {
                    return Err(BagError::NoImages {
                        path: path.to_owned(),
                        topic: "(not given: the recording has not exactly one image topic;                                 give --image-topic)"
                            .to_owned(),
                        found: topics.into_iter().collect::<Vec<_>>().join(", "),
                    });
                }
            }
        }
    };
    let image_topic = topic.as_str();
    let mut images = Vec::new();
    let mut tree = TfTree::default();
    let mut image_topics = std::collections::BTreeSet::new();
    let mut tf_count: BTreeMap<String, usize> = BTreeMap::new();
    let mut failure: Option<BagError> = None;
    let decode = |topic: &str, index: usize, message: String| BagError::Decode {
        path: path.to_owned(),
        topic: topic.to_owned(),
        index,
        message,
    };
    mcap_in::each_message(&bytes, path, |m: McapMessage<'_>| {
        if failure.is_some() || m.encoding != "cdr" {
            return Ok(());
        }
        match m.schema {
            IMAGE | COMPRESSED => {
                image_topics.insert(m.topic.to_owned());
                if m.topic != image_topic {
                    return Ok(());
                }
                let index = images.len();
                match decode_image(m.schema, m.data) {
                    Ok((stamp_s, width_px, height_px, gray)) => images.push(BagImage {
                        stamp_s,
                        index,
                        width_px,
                        height_px,
                        gray,
                    }),
                    Err(e) => failure = Some(decode(m.topic, index, e)),
                }
            }
            TF => {
                let index = tf_count.entry(m.topic.to_owned()).or_default();
                let fixed = m.topic.ends_with("tf_static");
                match cdr::deserialize::<TfMessage>(m.data) {
                    Ok(tf) => {
                        for t in tf.transforms {
                            let parent = t.header.frame_id.trim_start_matches('/');
                            let child = t.child_frame_id.trim_start_matches('/');
                            if let Some(first) = tree.parent_of(child).filter(|p| *p != parent) {
                                failure = Some(BagError::TwoParents {
                                    path: path.to_owned(),
                                    child: child.to_owned(),
                                    first: first.to_owned(),
                                    second: parent.to_owned(),
                                });
                                return Ok(());
                            }
                            match transform_of(&t.transform) {
                                Some(pose) => tree.insert(
                                    parent,
                                    child,
                                    t.header.stamp.seconds(),
                                    pose,
                                    fixed,
                                ),
                                None => {
                                    failure = Some(decode(
                                        m.topic,
                                        *index,
                                        format!(
                                            "the transform {parent} -> {child} is not finite or \
                                             its quaternion is not of unit length"
                                        ),
                                    ));
                                    return Ok(());
                                }
                            }
                        }
                    }
                    Err(e) => failure = Some(decode(m.topic, *index, e.to_string())),
                }
                *index += 1;
            }
            _ => {}
        }
        Ok(())
    })?;
    if let Some(e) = failure {
        return Err(e);
    }
    if images.is_empty() {
        return Err(BagError::NoImages {
            path: path.to_owned(),
            topic: image_topic.to_owned(),
            found: image_topics.into_iter().collect::<Vec<_>>().join(", "),
        });
    }
    for edge in tree.edges.values_mut() {
        edge.samples.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    Ok((topic, images, tree))
}

/// An image message's stamp, size and grey pixels.
fn decode_image(schema: &str, data: &[u8]) -> Result<(f64, u32, u32, Vec<u8>), String> {
    if schema == IMAGE {
        let m: RawImage = cdr::deserialize(data).map_err(|e| e.to_string())?;
        let gray = raw_gray(&m)?;
        Ok((m.header.stamp.seconds(), m.width, m.height, gray))
    } else {
        let m: CompressedImage = cdr::deserialize(data).map_err(|e| e.to_string())?;
        let img = image::load_from_memory(&m.data)
            .map_err(|e| format!("the compressed image does not decode: {e}"))?
            .to_luma8();
        let (w, h) = img.dimensions();
        Ok((m.header.stamp.seconds(), w, h, img.into_raw()))
    }
}

/// A message's transform, if finite with a unit quaternion (within 1e-3).
pub(crate) fn transform_of(t: &Transform) -> Option<RigidTransform> {
    let (p, q) = (&t.translation, &t.rotation);
    let values = [p.x, p.y, p.z, q.x, q.y, q.z, q.w];
    let norm = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt();
    if !values.iter().all(|v| v.is_finite()) || (norm - 1.0).abs() > 1e-3 {
        return None;
    }
    Some(RigidTransform::from_translation_quaternion(
        [p.x, p.y, p.z],
        [q.x, q.y, q.z, q.w],
    ))
}

#[cfg(test)]
#[path = "bag_tests.rs"]
mod tests;
