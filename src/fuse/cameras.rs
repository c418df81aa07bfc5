//! The cells' cameras as their recordings describe them, for `fuse --rerun`'s one 3D view: each
//! cell's `/<cell>/camera_info` (its K and image size), the `/tf_static` pose of its camera in the
//! shared world (`deskrange_world` or the robot's base → `deskrange_camera_optical`) and, with
//! `--mcap-images`, its frames (`/<cell>/image_raw/compressed`).

use std::path::Path;

use serde::Deserialize;

use crate::calib::bag::{self, CompressedImage, TfMessage};
use crate::fuse::mcap_in::{self, FuseInputError, Header, McapMessage, cdr_string};
use crate::solver::transform::RigidTransform;

/// One cell's camera.
#[derive(Debug, Clone, PartialEq)]
pub struct CellCamera {
    /// The cell.
    pub cell: String,
    /// The camera's pose in the shared world (`/tf_static`), when the recording has it.
    pub world_from_camera: Option<RigidTransform>,
    /// Its pinhole: fx, fy, cx, cy (pixels) and the image's width and height.
    pub pinhole: Option<Pinhole>,
}

/// A camera's K (no distortion: the frustum only) and image size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pinhole {
    /// Focal lengths and principal point, pixels.
    pub fx_px: f64,
    /// See `fx_px`.
    pub fy_px: f64,
    /// See `fx_px`.
    pub cx_px: f64,
    /// See `fx_px`.
    pub cy_px: f64,
    /// Image width, pixels.
    pub width_px: u32,
    /// Image height, pixels.
    pub height_px: u32,
}

/// One recorded frame of a cell's camera, encoded as it was recorded (JPEG or PNG).
#[derive(Debug, Clone, PartialEq)]
pub struct CellImage {
    /// The cell.
    pub cell: String,
    /// Its capture stamp, seconds (the cell's clock).
    pub stamp_s: f64,
    /// `jpeg` or `png` (CompressedImage's `format`).
    pub format: String,
    /// The encoded bytes.
    pub data: Vec<u8>,
}

/// Cell `cell`'s frame from a `sensor_msgs/msg/CompressedImage` (CDR); `None` if it does not
/// decode.
pub fn image_of_compressed(cell: &str, cdr_bytes: &[u8]) -> Option<CellImage> {
    let image = cdr::deserialize::<CompressedImage>(cdr_bytes).ok()?;
    Some(CellImage {
        cell: cell.to_owned(),
        stamp_s: image.header.stamp.seconds(),
        format: image.format,
        data: image.data,
    })
}

/// `sensor_msgs/msg/CameraInfo`, as far as the frustum needs it (the rest of the message is left
/// unread).
#[derive(Debug, Deserialize)]
struct CameraInfo {
    #[allow(dead_code)]
    header: Header,
    height: u32,
    width: u32,
    #[allow(dead_code)]
    #[serde(deserialize_with = "cdr_string")]
    distortion_model: String,
    #[allow(dead_code)]
    d: Vec<f64>,
    k: [f64; 9],
}

const CAMERA_INFO: &str = "sensor_msgs/msg/CameraInfo";

/// The cell of a `/<cell>/<suffix>` topic.
fn cell_of(topic: &str, suffix: &str) -> Option<String> {
    let cell = topic.strip_prefix('/')?.strip_suffix(suffix)?;
    (!cell.is_empty() && !cell.contains('/')).then(|| cell.to_owned())
}

fn pinhole_of(info: &CameraInfo) -> Option<Pinhole> {
    let [fx, _, cx, _, fy, cy, ..] = info.k;
    let ok = [fx, fy, cx, cy].iter().all(|v| v.is_finite()) && fx > 0.0 && fy > 0.0;
    (ok && info.width > 0 && info.height > 0).then_some(Pinhole {
        fx_px: fx,
        fy_px: fy,
        cx_px: cx,
        cy_px: cy,
        width_px: info.width,
        height_px: info.height,
    })
}

/// The pinhole of a CDR `sensor_msgs/msg/CameraInfo`; `None` when it does not decode or its K
/// is not a camera's.
pub fn pinhole_of_camera_info(cdr_bytes: &[u8]) -> Option<Pinhole> {
    cdr::deserialize::<CameraInfo>(cdr_bytes)
        .ok()
        .as_ref()
        .and_then(pinhole_of)
}

/// The camera's pose in a CDR `tf2_msgs/msg/TFMessage` (a cell's `/tf_static`): that of
/// `deskrange_camera_optical`, or the message's one transform (a cell whose profile names its
/// camera's frame, `[camera] frame_id`, sends only that); `None` when there is neither or it does
/// not decode.
pub fn camera_pose_of_tf(cdr_bytes: &[u8]) -> Option<RigidTransform> {
    let tf = cdr::deserialize::<TfMessage>(cdr_bytes).ok()?;
    let named = tf
        .transforms
        .iter()
        .find(|t| t.child_frame_id.trim_start_matches('/') == crate::sinks::ros2::CAMERA_FRAME_ID);
    let only = match tf.transforms.as_slice() {
        [t] => Some(t),
        _ => None,
    };
    named.or(only).and_then(|t| bag::transform_of(&t.transform))
}

/// The cameras and (when `images`) the frames of the MCAP file at `path`: one camera per cell
/// with a `camera_info` topic; the `/tf_static` pose of `deskrange_camera_optical` goes to the
/// file's cell when it has one cell (a recording of several cells cannot say whose it is).
/// Messages that do not decode are skipped: the positions come from the detections, this is the
/// picture around them.
///
/// # Errors
/// [`FuseInputError`]: the file cannot be read or is damaged.
pub fn read_cameras(
    path: &Path,
    images: bool,
) -> Result<(Vec<CellCamera>, Vec<CellImage>), FuseInputError> {
    let bytes = std::fs::read(path).map_err(|source| FuseInputError::Read {
        path: path.to_owned(),
        source,
    })?;
    cameras_of_recording(&bytes, path, images)
}

/// [`read_cameras`] on the file's bytes.
///
/// # Errors
/// As [`read_cameras`].
pub fn cameras_of_recording(
    bytes: &[u8],
    path: &Path,
    images: bool,
) -> Result<(Vec<CellCamera>, Vec<CellImage>), FuseInputError> {
    let mut cameras: Vec<CellCamera> = Vec::new();
    let mut frames = Vec::new();
    let mut pose: Option<RigidTransform> = None;
    mcap_in::each_message(bytes, path, |m: McapMessage<'_>| {
        if m.encoding != "cdr" {
            return Ok(());
        }
        match m.schema {
            CAMERA_INFO => {
                let Some(cell) = cell_of(m.topic, "/camera_info") else {
                    return Ok(());
                };
                if cameras.iter().any(|c| c.cell == cell) {
                    return Ok(());
                }
                let pinhole = pinhole_of_camera_info(m.data);
                cameras.push(CellCamera {
                    cell,
                    world_from_camera: None,
                    pinhole,
                });
            }
            bag::TF if m.topic.ends_with("tf_static") => {
                pose = camera_pose_of_tf(m.data).or(pose);
            }
            bag::COMPRESSED if images => {
                let Some(cell) = cell_of(m.topic, "/image_raw/compressed") else {
                    return Ok(());
                };
                frames.extend(image_of_compressed(&cell, m.data));
            }
            _ => {}
        }
        Ok(())
    })?;
    if let [camera] = cameras.as_mut_slice() {
        camera.world_from_camera = pose;
    }
    Ok((cameras, frames))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::sinks::ros2::{CellGeometry, RosMessage as _};

    /// A cell's `/tf_static` gives its camera's pose whether the camera keeps the default frame
    /// name or the profile names it (`[camera] frame_id`): deskrange sends the one transform.
    #[test]
    fn the_cameras_pose_is_read_under_its_own_frame_name_too() {
        const DEMO: &str = include_str!("../../assets/demo/profile.toml");
        for profile in [
            DEMO.to_owned(),
            DEMO.replacen(
                "[camera]\n",
                "[camera]\nframe_id = \"b_camera_optical\"\n",
                1,
            ),
        ] {
            let (_, cal) = crate::solver::Profile::load_str(&profile).unwrap();
            let tf = CellGeometry::from_calibration(&cal).tf_static(5.0);
            let pose = camera_pose_of_tf(&tf.to_cdr().unwrap()).unwrap();
            let want = cal.world_from_camera();
            for i in 0..3 {
                assert!((pose.translation_m[i] - want.translation_m[i]).abs() < 1e-9);
            }
        }
        assert!(camera_pose_of_tf(&[0, 1, 0, 0, 9]).is_none());
    }
}
