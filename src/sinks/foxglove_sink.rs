//! Foxglove live (`live --foxglove [ADDR]`, the app's *Robot outputs*): the `foxglove` crate's
//! WebSocket server with the ROS 2 topics of the MCAP recording — `/<cell>/detections`,
//! `/<cell>/camera_info`, `/tf_static`, `/<cell>/motion_end` and the camera image
//! `/<cell>/image_raw/compressed`, all CDR with their `ros2msg` schemas — and a
//! `foxglove.SceneUpdate` on `/<cell>/scene` (protobuf) drawing the table plane, the camera and the
//! objects, so the Foxglove app shows the cell live. Each server has a context of its own, so
//! several cells (or tests) can serve side by side.

use std::net::SocketAddr;
use std::sync::Arc;

use foxglove::schemas::{
    ArrowPrimitive, Color, CubePrimitive, Pose, Quaternion, SceneEntity, SceneUpdate,
    SpherePrimitive, TextPrimitive, Timestamp, Vector3,
};
use foxglove::{Channel, ChannelBuilder, Context, PartialMetadata, RawChannel, Schema};

use crate::formats::{ResultRecord, Status};
use crate::pipeline::{FrameOut, Sink};
use crate::sinks::ros2::{
    CameraInfo, CellGeometry, CompressedImage, Detection3DArray, PointStamped, RosMessage,
    TfMessage, Time, WORLD_FRAME_ID, frame_stamp_s, motion_ends,
};
use crate::source::Frame;

/// Foxglove's default WebSocket address.
pub const DEFAULT_ADDRESS: &str = "127.0.0.1:8765";
/// The table drawn in the scene: a square this wide, from the camera's foot forwards, metres.
const TABLE_SIDE_M: f64 = 1.2;

/// Messages queued per client (the crate's default is 1024): a client that stops reading loses
/// its oldest ones, never holds up the pipeline, and holds at most this many — with camera
/// images (~150 kB each at 1280×800) about 6 MB a frame's worth of topics times ~40 frames, not
/// 1024 images.
pub const BACKLOG_MESSAGES: usize = 256;

/// A message a Foxglove client sends this server, parsed as the server parses it before acting
/// on it (`binary`: a binary WebSocket frame, else a text one): `Err` is the server's refusal.
/// The entry point `fuzz/` fuzzes the client input with.
///
/// # Errors
/// The message is not one of the protocol's client messages.
pub fn parse_client_message(bytes: &[u8], binary: bool) -> Result<(), String> {
    use foxglove::ws_protocol::client::ClientMessage;
    let parsed = if binary {
        ClientMessage::parse_binary(bytes)
    } else {
        ClientMessage::parse_json(std::str::from_utf8(bytes).map_err(|e| e.to_string())?)
    };
    parsed.map(|_| ()).map_err(|e| e.to_string())
}

/// Why the Foxglove output failed.
#[derive(Debug, thiserror::Error)]
pub enum FoxgloveSinkError {
    /// The server or a channel could not be made.
    #[error("Foxglove WebSocket server on {addr}: {source}")]
    Server {
        /// Where it was to listen.
        addr: SocketAddr,
        /// Why.
        #[source]
        source: foxglove::FoxgloveError,
    },
    /// A message could not be encoded.
    #[error(transparent)]
    Encode(#[from] crate::sinks::ros2::EncodeError),
}

/// The Foxglove live output of one cell.
pub struct FoxgloveSink {
    handle: Option<foxglove::WebSocketServerHandle>,
    address: SocketAddr,
    detections: Arc<RawChannel>,
    camera_info: Arc<RawChannel>,
    tf_static: Arc<RawChannel>,
    motion_end: Arc<RawChannel>,
    hands: Arc<RawChannel>,
    handover: Arc<RawChannel>,
    hands_gate: crate::sinks::ros2::HandsGate,
    image: Arc<RawChannel>,
    scene: Channel<SceneUpdate>,
    geometry: Option<CellGeometry>,
    frames: u64,
    // Kept alive with the channels.
    _context: Arc<Context>,
}

impl std::fmt::Debug for FoxgloveSink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FoxgloveSink")
            .field("address", &self.address)
            .field("frames", &self.frames)
            .finish_non_exhaustive()
    }
}

fn ros_channel<M: RosMessage>(
    ctx: &Arc<Context>,
    topic: &str,
) -> Result<Arc<RawChannel>, foxglove::FoxgloveError> {
    ChannelBuilder::new(topic)
        .context(ctx)
        .message_encoding("cdr")
        .schema(Schema::new(
            M::TYPE_NAME,
            "ros2msg",
            M::schema().into_bytes(),
        ))
        .build_raw()
}

fn unix_ns(stamp_s: f64) -> u64 {
    Time::from_unix_s(stamp_s).as_unix_ns()
}

fn timestamp(stamp_s: f64) -> Timestamp {
    let t = Time::from_unix_s(stamp_s);
    Timestamp::new(u32::try_from(t.sec).unwrap_or(0), t.nanosec)
}

fn v3([x, y, z]: [f64; 3]) -> Vector3 {
    Vector3 { x, y, z }
}

fn colour(r: f64, g: f64, b: f64, a: f64) -> Color {
    Color { r, g, b, a }
}

fn pose(position: [f64; 3], q: [f64; 4]) -> Pose {
    Pose {
        position: Some(v3(position)),
        orientation: Some(Quaternion {
            x: q[0],
            y: q[1],
            z: q[2],
            w: q[3],
        }),
    }
}

/// The rotation taking +x onto the unit vector `d` (the shortest arc), as x, y, z, w.
fn x_onto(d: [f64; 3]) -> [f64; 4] {
    let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    if !(n > 0.0) {
        return [0.0, 0.0, 0.0, 1.0];
    }
    let d = [d[0] / n, d[1] / n, d[2] / n];
    // q = (x × d, 1 + x·d), normalised; opposite: a half turn about z.
    let (cx, cy, cz, w) = (0.0, -d[2], d[1], 1.0 + d[0]);
    let m = (cx * cx + cy * cy + cz * cz + w * w).sqrt();
    if m < 1e-9 {
        return [0.0, 0.0, 1.0, 0.0];
    }
    [cx / m, cy / m, cz / m, w / m]
}

/// The scene of one frame: the table, the camera, and a sphere and label per solved object.
pub fn scene_update(
    geometry: &CellGeometry,
    stamp_s: f64,
    results: &[ResultRecord],
) -> SceneUpdate {
    let t = Some(timestamp(stamp_s));
    let c = geometry.camera_in_world_m();
    let r = geometry.world_from_camera_rotation();
    let frame_id = geometry.frame_id().to_owned();
    let table = SceneEntity {
        timestamp: t,
        frame_id: frame_id.clone(),
        id: "table".to_owned(),
        cubes: vec![CubePrimitive {
            pose: Some(pose(
                [c[0] + 0.5 * TABLE_SIDE_M, c[1], -0.001],
                [0.0, 0.0, 0.0, 1.0],
            )),
            size: Some(v3([TABLE_SIDE_M, TABLE_SIDE_M, 0.002])),
            color: Some(colour(0.75, 0.6, 0.4, 0.5)),
        }],
        ..SceneEntity::default()
    };
    // The optical axis is the camera's z: the third column of world_from_camera's rotation.
    let axis = [r[0][2], r[1][2], r[2][2]];
    let camera = SceneEntity {
        timestamp: t,
        frame_id: frame_id.clone(),
        id: "camera".to_owned(),
        arrows: vec![ArrowPrimitive {
            pose: Some(pose(c, x_onto(axis))),
            shaft_length: 0.15,
            shaft_diameter: 0.02,
            head_length: 0.05,
            head_diameter: 0.05,
            color: Some(colour(0.9, 0.9, 0.9, 1.0)),
        }],
        ..SceneEntity::default()
    };
    let mut objects = SceneEntity {
        timestamp: t,
        frame_id,
        id: "objects".to_owned(),
        ..SceneEntity::default()
    };
    for row in results.iter().filter(|r| r.status == Status::Ok) {
        let Some(p) = row
            .point_in_world_m
            .filter(|p| p.iter().all(|v| v.is_finite()))
        else {
            continue;
        };
        let who = row.track_id.map_or_else(
            || row.label.clone().unwrap_or_default(),
            |id| format!("#{id}"),
        );
        objects.spheres.push(SpherePrimitive {
            pose: Some(pose(p, [0.0, 0.0, 0.0, 1.0])),
            size: Some(v3([0.03, 0.03, 0.03])),
            color: Some(colour(0.25, 0.8, 0.45, 1.0)),
        });
        objects.texts.push(TextPrimitive {
            pose: Some(pose([p[0], p[1], p[2] + 0.04], [0.0, 0.0, 0.0, 1.0])),
            billboard: true,
            font_size: 14.0,
            scale_invariant: true,
            color: Some(colour(1.0, 1.0, 1.0, 1.0)),
            text: match row.depth_m {
                Some(d) => format!("{who} {d:.2} m"),
                None => who,
            },
        });
    }
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![table, camera, objects],
    }
}

impl FoxgloveSink {
    /// Serve cell `cell` on `addr` (port 0 picks one). `geometry` (from the profile) gives the
    /// positions' covariance, `camera_info`, `/tf_static` and the scene.
    ///
    /// # Errors
    /// The port cannot be bound, or a channel cannot be made.
    pub fn start(
        addr: SocketAddr,
        cell: &str,
        geometry: Option<CellGeometry>,
    ) -> Result<Self, FoxgloveSinkError> {
        let ctx = Context::new();
        let err = |source| FoxgloveSinkError::Server { addr, source };
        let detections =
            ros_channel::<Detection3DArray>(&ctx, &format!("/{cell}/detections")).map_err(err)?;
        let camera_info =
            ros_channel::<CameraInfo>(&ctx, &format!("/{cell}/camera_info")).map_err(err)?;
        let tf_static = ros_channel::<TfMessage>(&ctx, "/tf_static").map_err(err)?;
        let motion_end =
            ros_channel::<PointStamped>(&ctx, &format!("/{cell}/motion_end")).map_err(err)?;
        let hands =
            ros_channel::<Detection3DArray>(&ctx, &format!("/{cell}/hands")).map_err(err)?;
        let handover =
            ros_channel::<PointStamped>(&ctx, &format!("/{cell}/handover")).map_err(err)?;
        let image = ros_channel::<CompressedImage>(&ctx, &format!("/{cell}/image_raw/compressed"))
            .map_err(err)?;
        let scene = ChannelBuilder::new(format!("/{cell}/scene"))
            .context(&ctx)
            .build::<SceneUpdate>();
        let handle = foxglove::WebSocketServer::new()
            .name(format!("deskrange {cell}"))
            .message_backlog_size(BACKLOG_MESSAGES)
            .bind(addr.ip().to_string(), addr.port())
            .context(&ctx)
            .start_blocking()
            .map_err(err)?;
        let address = SocketAddr::new(addr.ip(), handle.port());
        Ok(Self {
            handle: Some(handle),
            address,
            detections,
            camera_info,
            tf_static,
            motion_end,
            hands,
            handover,
            hands_gate: crate::sinks::ros2::HandsGate::default(),
            image,
            scene,
            geometry,
            frames: 0,
            _context: ctx,
        })
    }

    /// Where it listens (the port bound when 0 was asked for).
    pub fn address(&self) -> SocketAddr {
        self.address
    }

    /// Clients connected now.
    pub fn client_count(&self) -> usize {
        self.handle
            .as_ref()
            .map_or(0, foxglove::WebSocketServerHandle::client_count)
    }

    fn send<M: RosMessage>(
        channel: &RawChannel,
        stamp_s: f64,
        message: &M,
    ) -> Result<(), FoxgloveSinkError> {
        let data = message.to_cdr()?;
        channel.log_with_meta(
            &data,
            PartialMetadata {
                log_time: Some(unix_ns(stamp_s)),
            },
        );
        Ok(())
    }

    /// Publish one frame.
    ///
    /// # Errors
    /// A message could not be encoded.
    pub fn publish(
        &mut self,
        out: &FrameOut,
        image: Option<&Frame>,
    ) -> Result<(), FoxgloveSinkError> {
        let stamp_s = out
            .capture_time_unix_s
            .unwrap_or_else(|| frame_stamp_s(&out.record));
        let meta = PartialMetadata {
            log_time: Some(unix_ns(stamp_s)),
        };
        match &self.geometry {
            Some(g) => {
                // No latching over WebSocket: the statics go out with every frame, so a client that
                // connects late has them at once.
                Self::send(&self.tf_static, stamp_s, &g.tf_static(stamp_s))?;
                if let Some(info) = g.camera_info(stamp_s) {
                    Self::send(&self.camera_info, stamp_s, &info)?;
                }
                Self::send(
                    &self.detections,
                    stamp_s,
                    &g.detections(stamp_s, &out.results),
                )?;
                self.scene
                    .log_with_meta(&scene_update(g, stamp_s, &out.results), meta);
            }
            None => Self::send(
                &self.detections,
                stamp_s,
                &Detection3DArray {
                    header: crate::sinks::ros2::Header {
                        stamp: Time::from_unix_s(stamp_s),
                        frame_id: WORLD_FRAME_ID.to_owned(),
                    },
                    detections: Vec::new(),
                },
            )?,
        }
        for end in motion_ends(
            stamp_s,
            crate::sinks::ros2::frame_id_of(self.geometry.as_ref()),
            &out.results,
        ) {
            Self::send(&self.motion_end, end.header.stamp.as_unix_s(), &end)?;
        }
        if let Some(hands) = self
            .hands_gate
            .array(self.geometry.as_ref(), stamp_s, &out.results)
        {
            Self::send(&self.hands, stamp_s, &hands)?;
        }
        for handover in crate::sinks::ros2::handovers(
            stamp_s,
            crate::sinks::ros2::frame_id_of(self.geometry.as_ref()),
            &out.results,
        ) {
            Self::send(&self.handover, stamp_s, &handover)?;
        }
        // The JPEG only when someone is watching: it costs the pipeline ~10 ms a frame.
        if let Some(frame) = image
            && self.client_count() > 0
            && let Ok(message) = CompressedImage::jpeg(
                stamp_s,
                crate::sinks::ros2::camera_frame_of(self.geometry.as_ref()),
                frame,
            )
        {
            Self::send(&self.image, stamp_s, &message)?;
        }
        self.frames += 1;
        Ok(())
    }

    /// Stop the server; the frames published.
    pub fn close(&mut self) -> u64 {
        if let Some(h) = self.handle.take() {
            h.stop().wait_blocking();
        }
        self.frames
    }
}

impl Sink for FoxgloveSink {
    fn name(&self) -> String {
        format!("Foxglove ws://{}", self.address)
    }

    fn frame(
        &mut self,
        out: &FrameOut,
        image: Option<&Arc<Frame>>,
    ) -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
        Ok(self.publish(out, image.map(AsRef::as_ref))?)
    }

    fn finish(&mut self) -> Result<Option<String>, Box<dyn std::error::Error + Send + Sync>> {
        let frames = self.close();
        Ok(Some(format!(
            "Foxglove ws://{}: {frames} frames published",
            self.address
        )))
    }
}

impl Drop for FoxgloveSink {
    fn drop(&mut self) {
        self.close();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_arrow_turns_x_onto_the_axis() {
        for d in [
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.3, -0.2, -0.9],
            [-1.0, 0.0, 0.0],
        ] {
            let [x, y, z, w] = x_onto(d);
            // Rotate +x by q: the first column of its matrix.
            let rx = [
                1.0 - 2.0 * (y * y + z * z),
                2.0 * (x * y + z * w),
                2.0 * (x * z - y * w),
            ];
            let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            for k in 0..3 {
                assert!((rx[k] - d[k] / n).abs() < 1e-12, "{d:?}: {rx:?}");
            }
        }
    }
}
