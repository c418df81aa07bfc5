//! ROS 2 messages as deskrange sends them (definitions as ROS 2 Humble publishes them:
//! vision_msgs 4.x, geometry_msgs, sensor_msgs, tf2_msgs), CDR-encoded little-endian by the `cdr`
//! crate with the 4-byte encapsulation header ROS 2 puts in front, and their `ros2msg` schema
//! text (the top-level definition followed by every dependency, as rosbag2 writes it into MCAP).
//!
//! The mapping of a frame's results onto `vision_msgs/msg/Detection3DArray` is the file contract's
//! (GEOMETRY.md, "Robots: ROS 2 messages, Zenoh, MCAP").

mod cell;
mod from_results;
mod messages;
mod schema;

use serde::Serialize;

pub use cell::{CellGeometry, quaternion_from_rotation};
pub use from_results::{HandsGate, frame_stamp_s, hand_class_id, handovers, motion_ends};
pub use messages::*;

/// The World frame's id in `header.frame_id`.
pub const WORLD_FRAME_ID: &str = "deskrange_world";
/// The frame a cell's positions are in: its geometry's ([`CellGeometry::frame_id`]: the robot's
/// base frame with `[robot]`), else [`WORLD_FRAME_ID`].
pub fn frame_id_of(geometry: Option<&CellGeometry>) -> &str {
    geometry.map_or(WORLD_FRAME_ID, CellGeometry::frame_id)
}

/// The camera's optical frame (RDF) as `/tf_static` names it unless the profile names another
/// (`[camera] frame_id`).
pub const CAMERA_FRAME_ID: &str = "deskrange_camera_optical";

/// The camera frame of a cell's messages: its geometry's, else [`CAMERA_FRAME_ID`].
pub fn camera_frame_of(geometry: Option<&CellGeometry>) -> &str {
    geometry.map_or(CAMERA_FRAME_ID, CellGeometry::camera_frame_id)
}

/// A message could not be encoded.
#[derive(Debug, thiserror::Error)]
#[error("CDR encoding of {type_name}: {source}")]
pub struct EncodeError {
    /// The message type.
    pub type_name: &'static str,
    /// What the encoder said.
    #[source]
    pub source: cdr::Error,
}

/// A ROS 2 message type deskrange publishes.
pub trait RosMessage: Serialize {
    /// `pkg/msg/Type`, as ROS 2 names it on the wire and in MCAP schemas.
    const TYPE_NAME: &'static str;
    /// The `ros2msg` schema: the definition and those of every type it uses.
    fn schema() -> String;
    /// CDR, little-endian, with the encapsulation header.
    ///
    /// # Errors
    /// The encoder refused a value (never for messages built here).
    fn to_cdr(&self) -> Result<Vec<u8>, EncodeError> {
        cdr::serialize::<_, _, cdr::CdrLe>(self, cdr::Infinite).map_err(|source| EncodeError {
            type_name: Self::TYPE_NAME,
            source,
        })
    }
}

#[cfg(test)]
mod tests;
