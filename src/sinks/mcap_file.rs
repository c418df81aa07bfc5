//! MCAP recordings of what deskrange sends robots: profile `ros2`, `ros2msg` schemas, `cdr`
//! messages on `/<cell>/detections` (`vision_msgs/msg/Detection3DArray`, one per frame, empty ones
//! included), `/<cell>/camera_info` (`sensor_msgs/msg/CameraInfo`) and `/tf_static`
//! (`tf2_msgs/msg/TFMessage`), and with images `/<cell>/image_raw/compressed`
//! (`sensor_msgs/msg/CompressedImage`, JPEG); log time = publish time = the frame's capture time (live: the
//! wall clock, UTC since the Unix epoch, when the frame was decoded; offline: `time_s`).
//!
//! The file is chunked (zstd). A live recording finishes its chunk at least every second, so a
//! process killed mid-run leaves every message up to the last finished chunk readable; a
//! recording finished normally also has its summary and index (seekable, `mcap info`).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::pipeline::{FrameOut, Sink};
use crate::sinks::ros2::{
    CameraInfo, CellGeometry, CompressedImage, Detection3DArray, PointStamped, RosMessage,
    TfMessage, Time, frame_stamp_s,
};
use crate::source::Frame;

/// A `cdr` channel on `topic` for messages of type `M`, with its `ros2msg` schema.
fn channel<M: RosMessage>(
    writer: &mut mcap::Writer<BufWriter<File>>,
    topic: &str,
) -> Result<u16, mcap::McapError> {
    let schema_id = writer.add_schema(M::TYPE_NAME, "ros2msg", M::schema().as_bytes())?;
    writer.add_channel(schema_id, topic, "cdr", &BTreeMap::new())
}

/// Why a recording failed.
#[derive(Debug, thiserror::Error)]
pub enum McapError {
    /// The file cannot be created.
    #[error("{path}: cannot create the MCAP file: {source}")]
    Create {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The MCAP writer failed (disk full, a closed file).
    #[error("{path}: MCAP: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: mcap::McapError,
    },
    /// A message could not be encoded.
    #[error("{path}: {source}")]
    Encode {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: crate::sinks::ros2::EncodeError,
    },
    /// A frame could not be encoded as a JPEG.
    #[error("{path}: frame {frame}: cannot encode it as a JPEG: {source}")]
    Jpeg {
        /// The file.
        path: PathBuf,
        /// The frame.
        frame: u64,
        /// Why.
        #[source]
        source: image::ImageError,
    },
    /// The recording was already finished.
    #[error("{0}: the MCAP recording is already finished")]
    Finished(PathBuf),
}

/// The topics under a cell's name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topics {
    /// `/<cell>/detections`.
    pub detections: String,
    /// `/<cell>/camera_info`.
    pub camera_info: String,
    /// `/tf_static`.
    pub tf_static: String,
    /// `/<cell>/motion_end` (PointStamped, with `--smooth`).
    pub motion_end: String,
    /// `/<cell>/hands` (Detection3DArray: grasp points, what each hand holds).
    pub hands: String,
    /// `/<cell>/handover` (PointStamped: where to take an object being handed over).
    pub handover: String,
    /// `/<cell>/image_raw/compressed` (CompressedImage, with `--mcap-images`).
    pub image: String,
}

impl Topics {
    /// The topics of cell `cell` (default `deskrange`).
    pub fn for_cell(cell: &str) -> Self {
        Self {
            detections: format!("/{cell}/detections"),
            camera_info: format!("/{cell}/camera_info"),
            tf_static: "/tf_static".to_owned(),
            motion_end: format!("/{cell}/motion_end"),
            hands: format!("/{cell}/hands"),
            handover: format!("/{cell}/handover"),
            image: format!("/{cell}/image_raw/compressed"),
        }
    }
}

struct Channels {
    /// Only with images.
    image: Option<u16>,
    motion_end: u16,
    hands: u16,
    handover: u16,
    detections: u16,
    camera_info: u16,
    tf_static: u16,
}

/// Every frame's messages into an MCAP file.
pub struct McapSink {
    path: PathBuf,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    channels: Channels,
    geometry: Option<CellGeometry>,
    hands_gate: crate::sinks::ros2::HandsGate,
    statics_written: bool,
    /// Live: finish the chunk at least this often.
    flush_every: Option<Duration>,
    last_flush: Instant,
    sequence: u32,
    frames: u64,
}

impl std::fmt::Debug for McapSink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapSink")
            .field("path", &self.path)
            .field("frames", &self.frames)
            .finish_non_exhaustive()
    }
}

impl McapSink {
    /// Create `path` for cell `cell`. `geometry` (from the profile) gives the covariances,
    /// `camera_info` and `/tf_static`; without it the detections arrays carry no positions.
    /// `live`: finish a chunk at least every second (readable after a crash). `images`: also
    /// every frame's pixels, as a JPEG `CompressedImage` (frames given without pixels get none).
    ///
    /// # Errors
    /// The file cannot be created or its header written.
    pub fn create(
        path: &Path,
        cell: &str,
        geometry: Option<CellGeometry>,
        live: bool,
        images: bool,
    ) -> Result<Self, McapError> {
        let file = File::create(path).map_err(|source| McapError::Create {
            path: path.to_owned(),
            source,
        })?;
        let werr = |source| McapError::Write {
            path: path.to_owned(),
            source,
        };
        let mut writer = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("deskrange ", env!("CARGO_PKG_VERSION")))
            .chunk_size(Some(if live { 64 * 1024 } else { 1024 * 1024 }))
            .create(BufWriter::new(file))
            .map_err(werr)?;
        let topics = Topics::for_cell(cell);
        let w = &mut writer;
        let image = if images {
            Some(channel::<CompressedImage>(w, &topics.image).map_err(werr)?)
        } else {
            None
        };
        let channels = Channels {
            image,
            detections: channel::<Detection3DArray>(w, &topics.detections).map_err(werr)?,
            camera_info: channel::<CameraInfo>(w, &topics.camera_info).map_err(werr)?,
            tf_static: channel::<TfMessage>(w, &topics.tf_static).map_err(werr)?,
            motion_end: channel::<PointStamped>(w, &topics.motion_end).map_err(werr)?,
            hands: channel::<Detection3DArray>(w, &topics.hands).map_err(werr)?,
            handover: channel::<PointStamped>(w, &topics.handover).map_err(werr)?,
        };
        Ok(Self {
            path: path.to_owned(),
            writer: Some(writer),
            channels,
            geometry,
            hands_gate: crate::sinks::ros2::HandsGate::default(),
            statics_written: false,
            flush_every: live.then_some(Duration::from_secs(1)),
            last_flush: Instant::now(),
            sequence: 0,
            frames: 0,
        })
    }

    fn write<M: RosMessage>(
        &mut self,
        channel_id: u16,
        stamp_s: f64,
        message: &M,
    ) -> Result<(), McapError> {
        let data = message.to_cdr().map_err(|source| McapError::Encode {
            path: self.path.clone(),
            source,
        })?;
        let Some(writer) = self.writer.as_mut() else {
            return Err(McapError::Finished(self.path.clone()));
        };
        let t_ns = Time::from_unix_s(stamp_s).as_unix_ns();
        self.sequence = self.sequence.wrapping_add(1);
        writer
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id,
                    sequence: self.sequence,
                    log_time: t_ns,
                    publish_time: t_ns,
                },
                &data,
            )
            .map_err(|source| McapError::Write {
                path: self.path.clone(),
                source,
            })
    }

    /// Record one frame (the statics before the first one), and its pixels when the recording
    /// takes images and `image` is given.
    ///
    /// # Errors
    /// The file cannot be written, or the image encoded.
    pub fn record(&mut self, out: &FrameOut, image: Option<&Frame>) -> Result<(), McapError> {
        let stamp_s = out
            .capture_time_unix_s
            .unwrap_or_else(|| frame_stamp_s(&out.record));
        if !self.statics_written {
            if let Some(g) = self.geometry.clone() {
                self.write(self.channels.tf_static, stamp_s, &g.tf_static(stamp_s))?;
                if let Some(info) = g.camera_info(stamp_s) {
                    self.write(self.channels.camera_info, stamp_s, &info)?;
                }
            }
            self.statics_written = true;
        }
        let array = match &self.geometry {
            Some(g) => g.detections(stamp_s, &out.results),
            None => crate::sinks::ros2::Detection3DArray {
                header: crate::sinks::ros2::Header {
                    stamp: Time::from_unix_s(stamp_s),
                    frame_id: crate::sinks::ros2::WORLD_FRAME_ID.to_owned(),
                },
                detections: Vec::new(),
            },
        };
        if let (Some(channel), Some(frame)) = (self.channels.image, image) {
            let message = crate::sinks::ros2::CompressedImage::jpeg(
                stamp_s,
                crate::sinks::ros2::camera_frame_of(self.geometry.as_ref()),
                frame,
            )
            .map_err(|source| McapError::Jpeg {
                path: self.path.clone(),
                frame: self.frames,
                source,
            })?;
            self.write(channel, stamp_s, &message)?;
        }
        self.write(self.channels.detections, stamp_s, &array)?;
        for end in crate::sinks::ros2::motion_ends(
            stamp_s,
            crate::sinks::ros2::frame_id_of(self.geometry.as_ref()),
            &out.results,
        ) {
            let t = end.header.stamp.as_unix_s();
            self.write(self.channels.motion_end, t, &end)?;
        }
        if let Some(hands) = self
            .hands_gate
            .array(self.geometry.as_ref(), stamp_s, &out.results)
        {
            self.write(self.channels.hands, stamp_s, &hands)?;
        }
        for handover in crate::sinks::ros2::handovers(
            stamp_s,
            crate::sinks::ros2::frame_id_of(self.geometry.as_ref()),
            &out.results,
        ) {
            self.write(self.channels.handover, stamp_s, &handover)?;
        }
        self.frames += 1;
        if let Some(every) = self.flush_every
            && self.last_flush.elapsed() >= every
        {
            self.last_flush = Instant::now();
            if let Some(w) = self.writer.as_mut() {
                w.flush().map_err(|source| McapError::Write {
                    path: self.path.clone(),
                    source,
                })?;
            }
        }
        Ok(())
    }

    /// Write the summary and the index and close the file; the frames recorded.
    ///
    /// # Errors
    /// The file cannot be finished.
    pub fn close(&mut self) -> Result<u64, McapError> {
        let Some(mut writer) = self.writer.take() else {
            return Ok(self.frames);
        };
        writer.finish().map_err(|source| McapError::Write {
            path: self.path.clone(),
            source,
        })?;
        Ok(self.frames)
    }
}

impl Sink for McapSink {
    fn name(&self) -> String {
        format!("MCAP {}", self.path.display())
    }

    fn frame(
        &mut self,
        out: &FrameOut,
        image: Option<&Arc<Frame>>,
    ) -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
        Ok(self.record(out, image.map(AsRef::as_ref))?)
    }

    fn finish(&mut self) -> Result<Option<String>, Box<dyn std::error::Error + Send + Sync>> {
        let frames = self.close()?;
        Ok(Some(format!(
            "MCAP {}: {frames} frames recorded",
            self.path.display()
        )))
    }
}

impl Drop for McapSink {
    /// A recording dropped without [`McapSink::close`] (an error path) still gets its summary.
    fn drop(&mut self) {
        let _ = self.close();
    }
}
