//! The robot-facing ROS 2 topics over Zenoh, as rmw_zenoh publishes them (see
//! [`super::rmw_zenoh`], [`super::zenoh_pub`]): per frame a `vision_msgs/msg/Detection3DArray` on
//! `/<cell>/detections` (empty ones included: a heartbeat, and a frame the robot knows was seen),
//! and, latched (transient local, depth 1, answered from the publisher's cache to late joiners as
//! rmw_zenoh does), `sensor_msgs/msg/CameraInfo` on `/<cell>/camera_info` and
//! `tf2_msgs/msg/TFMessage` on `/tf_static`, sent before the first frame with its stamp; with
//! `--smooth`, `geometry_msgs/msg/PointStamped` on `/<cell>/motion_end` per moving track — the
//! same messages as the MCAP recording (`McapSink`). With [`ZenohSink::with_images`], each frame
//! also as a JPEG `sensor_msgs/msg/CompressedImage` on `/<cell>/image_raw/compressed` (what
//! `image_transport`'s compressed transport publishes), encoded only while someone subscribes,
//! on a thread of its own ([`super::jpeg_worker`]): a frame's image goes out after a later
//! frame's results, and a frame that finds the encoder busy is skipped (counted).
//!
//! Each sample's attachment carries the wall clock at publish as its source timestamp, so a
//! subscriber reads deskrange's latency (capture → leaving deskrange) as that minus the
//! header's stamp.

use std::sync::Arc;

use crate::pipeline::{FrameOut, Sink};
use crate::sinks::ros2::{
    CellGeometry, Detection3DArray, EncodeError, Header, RosMessage, Time, WORLD_FRAME_ID,
    frame_stamp_s,
};
use crate::source::Frame;

use super::rmw_zenoh::{Qos, validate_topic};
use super::type_hash::{
    CAMERA_INFO, COMPRESSED_IMAGE, DETECTION_3D_ARRAY, POINT_STAMPED, RosType, TF_MESSAGE,
};
use super::zenoh_pub::{TopicHandle, ZenohConfig, ZenohError, ZenohPublisher, now_unix_ns};

/// Why the Zenoh output failed.
#[derive(Debug, thiserror::Error)]
pub enum ZenohSinkError {
    /// Zenoh (session, declaration, publication).
    #[error(transparent)]
    Zenoh(#[from] ZenohError),
    /// A message could not be encoded.
    #[error("Zenoh output: {0}")]
    Encode(#[from] EncodeError),
    /// A frame could not be encoded as a JPEG.
    #[error("Zenoh output: /{cell}/image_raw/compressed: {source}")]
    Image {
        /// The cell.
        cell: String,
        /// What the encoder said.
        #[source]
        source: image::ImageError,
    },
}

/// The node name of cell `cell` when none is given: `deskrange_<cell>`, anything outside
/// `[A-Za-z0-9_]` written `_`.
pub fn default_node_name(cell: &str) -> String {
    let cleaned: String = cell
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    format!("deskrange_{cleaned}")
}

/// Every frame's messages to ROS 2 over Zenoh.
pub struct ZenohSink {
    publisher: ZenohPublisher,
    detections: TopicHandle,
    camera_info: TopicHandle,
    tf_static: TopicHandle,
    motion_end: TopicHandle,
    hands: TopicHandle,
    handover: TopicHandle,
    /// `/<cell>/image_raw/compressed` and its encoder, when asked for.
    image: Option<(TopicHandle, super::jpeg_worker::JpegWorker)>,
    images: u64,
    hands_gate: crate::sinks::ros2::HandsGate,
    geometry: Option<CellGeometry>,
    statics_sent: bool,
    frames: u64,
    cell: String,
}

impl std::fmt::Debug for ZenohSink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ZenohSink")
            .field("cell", &self.cell)
            .field("frames", &self.frames)
            .finish_non_exhaustive()
    }
}

impl ZenohSink {
    /// Join Zenoh (`config`: the router to connect to, the domain, the node) and declare cell
    /// `cell`'s three publishers. `geometry` (from the profile) gives the covariances,
    /// `camera_info` and `/tf_static`; without it the arrays carry no positions and no statics
    /// are sent.
    ///
    /// # Errors
    /// A cell name that makes no valid ROS topic; a session or publisher Zenoh refuses.
    pub fn open(
        config: ZenohConfig,
        cell: &str,
        geometry: Option<CellGeometry>,
    ) -> Result<Self, ZenohSinkError> {
        let detections_topic = format!("/{cell}/detections");
        let camera_info_topic = format!("/{cell}/camera_info");
        validate_topic(&detections_topic).map_err(ZenohError::from)?;
        let mut publisher = ZenohPublisher::open(config)?;
        let mut declare = |topic: &str, t: RosType, qos: Qos| {
            publisher.declare_with_qos(topic, t.dds_type_name, t.type_hash, qos)
        };
        let detections = declare(&detections_topic, DETECTION_3D_ARRAY, Qos::STREAM)?;
        let camera_info = declare(&camera_info_topic, CAMERA_INFO, Qos::LATCHED)?;
        let tf_static = declare("/tf_static", TF_MESSAGE, Qos::LATCHED)?;
        let motion_end = declare(&format!("/{cell}/motion_end"), POINT_STAMPED, Qos::STREAM)?;
        let hands = declare(&format!("/{cell}/hands"), DETECTION_3D_ARRAY, Qos::STREAM)?;
        let handover = declare(&format!("/{cell}/handover"), POINT_STAMPED, Qos::STREAM)?;
        Ok(Self {
            publisher,
            detections,
            camera_info,
            tf_static,
            motion_end,
            hands,
            handover,
            image: None,
            images: 0,
            hands_gate: crate::sinks::ros2::HandsGate::default(),
            geometry,
            statics_sent: false,
            frames: 0,
            cell: cell.to_owned(),
        })
    }

    /// Also publish each frame's pixels on `/<cell>/image_raw/compressed` (JPEG, best effort as
    /// a camera driver's), encoded (off the pipeline's thread) only for frames that find a
    /// subscriber there.
    ///
    /// # Errors
    /// Zenoh refusing the publisher; the encoding thread could not start.
    pub fn with_images(mut self) -> Result<Self, ZenohSinkError> {
        let topic = format!("/{}/image_raw/compressed", self.cell);
        let handle = self.publisher.declare_with_qos(
            &topic,
            COMPRESSED_IMAGE.dds_type_name,
            COMPRESSED_IMAGE.type_hash,
            Qos::STREAM,
        )?;
        let camera_frame = crate::sinks::ros2::camera_frame_of(self.geometry.as_ref());
        let worker = super::jpeg_worker::JpegWorker::start("zenoh-jpeg", camera_frame).map_err(
            |source| ZenohSinkError::Image {
                cell: self.cell.clone(),
                source: image::ImageError::IoError(source),
            },
        )?;
        self.image = Some((handle, worker));
        Ok(self)
    }

    /// Publish the images the encoder has made (or say why one did not encode).
    fn send_images(
        &mut self,
        encoded: Vec<super::jpeg_worker::Encoded>,
    ) -> Result<(), ZenohSinkError> {
        let Some((handle, _)) = &self.image else {
            return Ok(());
        };
        for e in encoded {
            let message = e.map_err(|source| ZenohSinkError::Image {
                cell: self.cell.clone(),
                source,
            })?;
            self.send(handle, &message)?;
            self.images += 1;
        }
        Ok(())
    }

    /// The data key expressions (detections, camera_info, tf_static), for messages and tests.
    pub fn key_exprs(&self) -> [&str; 3] {
        [
            self.detections.key_expr(),
            self.camera_info.key_expr(),
            self.tf_static.key_expr(),
        ]
    }

    /// Whether a subscriber of `/<cell>/detections` is there now (a test waits for one before
    /// its first frame; a live run does not wait, as a ROS publisher does not).
    ///
    /// # Errors
    /// A closed sink, or Zenoh failing to answer.
    pub fn has_subscribers(&self) -> Result<bool, ZenohSinkError> {
        Ok(self.publisher.has_subscribers(&self.detections)?)
    }

    fn send<M: RosMessage>(&self, handle: &TopicHandle, message: &M) -> Result<(), ZenohSinkError> {
        let cdr = message.to_cdr()?;
        self.publisher.publish(handle, &cdr, now_unix_ns())?;
        Ok(())
    }

    /// Publish one frame (the statics before the first one); with [`Self::with_images`], `image`
    /// after the frame's results.
    ///
    /// # Errors
    /// A message that cannot be encoded, or Zenoh refusing a sample.
    pub fn publish_frame(
        &mut self,
        out: &FrameOut,
        image: Option<&Arc<Frame>>,
    ) -> Result<(), ZenohSinkError> {
        let stamp_s = out
            .capture_time_unix_s
            .unwrap_or_else(|| frame_stamp_s(&out.record));
        if !self.statics_sent {
            if let Some(g) = &self.geometry {
                self.send(&self.tf_static, &g.tf_static(stamp_s))?;
                if let Some(info) = g.camera_info(stamp_s) {
                    self.send(&self.camera_info, &info)?;
                }
            }
            self.statics_sent = true;
        }
        let array = match &self.geometry {
            Some(g) => g.detections(stamp_s, &out.results),
            None => Detection3DArray {
                header: Header {
                    stamp: Time::from_unix_s(stamp_s),
                    frame_id: WORLD_FRAME_ID.to_owned(),
                },
                detections: Vec::new(),
            },
        };
        self.send(&self.detections, &array)?;
        for end in crate::sinks::ros2::motion_ends(
            stamp_s,
            crate::sinks::ros2::frame_id_of(self.geometry.as_ref()),
            &out.results,
        ) {
            self.send(&self.motion_end, &end)?;
        }
        if let Some(hands) = self
            .hands_gate
            .array(self.geometry.as_ref(), stamp_s, &out.results)
        {
            self.send(&self.hands, &hands)?;
        }
        for handover in crate::sinks::ros2::handovers(
            stamp_s,
            crate::sinks::ros2::frame_id_of(self.geometry.as_ref()),
            &out.results,
        ) {
            self.send(&self.handover, &handover)?;
        }
        self.frames += 1;
        // After the results: the robot's messages never wait for a JPEG.
        if let Some((handle, worker)) = &mut self.image {
            let ready = worker.ready();
            if let Some(frame) = image
                && self.publisher.has_subscribers(handle)?
            {
                worker.offer(stamp_s, frame);
            }
            self.send_images(ready)?;
        }
        Ok(())
    }

    /// The frames whose image went out, and those skipped because the encoder was busy (with
    /// [`Self::with_images`]).
    pub fn images_published(&self) -> (u64, u64) {
        (
            self.images,
            self.image.as_ref().map_or(0, |(_, w)| w.skipped()),
        )
    }

    /// Undeclare everything (ROS sees the node and topics go) and close the session; the
    /// frames published.
    ///
    /// # Errors
    /// The session could not be closed.
    pub fn close(&mut self) -> Result<u64, ZenohSinkError> {
        if let Some((_, worker)) = &mut self.image {
            let rest = worker.finish();
            self.send_images(rest)?;
        }
        self.publisher.close()?;
        Ok(self.frames)
    }
}

impl Sink for ZenohSink {
    fn name(&self) -> String {
        format!("Zenoh /{}", self.cell)
    }

    fn frame(
        &mut self,
        out: &FrameOut,
        image: Option<&Arc<Frame>>,
    ) -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
        Ok(self.publish_frame(out, image)?)
    }

    fn finish(&mut self) -> Result<Option<String>, Box<dyn std::error::Error + Send + Sync>> {
        let frames = self.close()?;
        let images = if self.image.is_some() {
            let (sent, skipped) = self.images_published();
            format!(", {sent} images ({skipped} skipped, the encoder busy)")
        } else {
            String::new()
        };
        Ok(Some(format!(
            "Zenoh /{}: {frames} frames published{images}",
            self.cell
        )))
    }
}

#[cfg(test)]
mod tests;
