//! Everything deskrange sends to a Rerun viewer or `.rrd` file. This is the only module that calls
//! the Rerun SDK (0.36.3: `re_sdk` and `re_sdk_types`, under the `rerun` crate's names in [`sdk`]).
//!
//! Logging runs on its own thread behind a bounded queue: [`RerunLogger::try_log`] never blocks
//! (a full queue drops the frame and counts it), [`RerunLogger::log`] waits (batch runs such as
//! `deskrange solve --rerun save=…`, where no frame may be lost).
//!
//! Entity tree (timelines `frame`, a sequence, and `time`, seconds, when the frames have times):
//!
//! | entity | what |
//! |---|---|
//! | `world` | the table frame (X forward, Y left, Z up; static `ViewCoordinates` FLU) |
//! | `world/table` | the table plane as a 10 cm grid over the part the camera sees (static) |
//! | `world/marker` | the marker's bottom edge on the table (static) |
//! | `world/robot_base` | with `[robot]` (then `world` is the robot's base frame): its x, y, z axes, 15 cm (static) |
//! | `world/table/axes` | with `[robot]`: the table World frame's axes where the registration puts them, 10 cm (static) |
//! | `world/camera` | `Transform3D` = `world_from_camera`, `Pinhole` from K, RDF (static) |
//! | `world/camera/image` | the frame (JPEG, or raw RGBA) |
//! | `world` | also the `AnnotationContext`: one class id and colour per state ([`Class`]) |
//! | `world/camera/image/detections` | 2D boxes, labelled `#3 0.71 m`; `description` holds `cup #3 0.712 m ± 4 mm (desk)` |
//! | `world/camera/image/marker` | the clicked marker edge in the image (static) |
//! | `world/objects/<track_id>` | each tracked object's 3D contact point |
//! | `world/objects/<track_id>/trajectory` | its last 120 points (4 s at 30 fps) |
//! | `world/objects/<track_id>/uncertainty` | ±2σ of its depth along the viewing ray |
//! | `world/objects/untracked` | the points of detections without a track id |
//! | `plots/depth_m/<track_id>` | its depth (camera z), metres, as a time series |
//! | `plots/depth_m/<track_id>/plus_2_sigma`, `…/minus_2_sigma` | the ±2σ band around it |
//! | `events` | `TextLog`: a track appeared, went desk → air or back, was lost; calibration changed |
//!
//! Every recording starts with a blueprint ([`default_blueprint`]): a large 3D view, the camera
//! image, one time-series view and the event log; `--rerun-blueprint FILE.rbl` sends a user's.
//!
//! A track that disappears is cleared (recursively) on the next frame.

use self::sdk as rerun;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender, TrySendError};
use std::thread::JoinHandle;

use crate::formats::{DetectionRecord, ResultRecord};
use crate::solver::transform::RigidTransform;
use crate::source::Frame;

/// The Rerun application id of every recording.
pub const APPLICATION_ID: &str = "deskrange";
/// Points kept per trajectory (4 s at 30 fps).
pub const TRAJECTORY_POINTS: usize = 120;
/// Frames the logging queue holds before [`RerunLogger::try_log`] drops.
pub const DEFAULT_QUEUE_FRAMES: usize = 8;
/// The wall-clock timeline: each live frame's capture time (UTC), as a timestamp.
pub const CAPTURE_TIMELINE: &str = "capture_time";
/// JPEG quality of the image mode `jpeg` (and of MCAP's `CompressedImage`).
pub const JPEG_QUALITY: u8 = 85;

mod blueprint;
mod error;
mod frame;
pub mod fused;
pub mod fused_worker;
mod hands;
mod target;

pub use blueprint::{default_blueprint, default_layout, fused_blueprint, read_blueprint_file};
pub use error::RerunError;
pub use frame::{Class, annotation_context, box_label, short_label};
pub use target::{DEFAULT_URL, RerunTarget};

/// How frames are logged.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    clap::ValueEnum,
    serde::Serialize,
    serde::Deserialize,
)]
pub enum ImageMode {
    /// H.264 when FFmpeg with libx264 is on `PATH`, else JPEG.
    #[default]
    Auto,
    /// An H.264 video stream (Rerun's `VideoStream`) through FFmpeg: every frame kept at 30 fps.
    H264,
    /// JPEG, quality 85, encoded on the logging thread (~1/20 of the raw size).
    Jpeg,
    /// Raw RGBA (exact pixels; 4 bytes per pixel).
    Raw,
    /// No images.
    Off,
}

mod scene;
pub mod sdk;
mod video;

pub use scene::Scene;
pub use video::h264_available;

/// One frame to log: its image (optional), its detections and their results (same order).
#[derive(Debug, Clone)]
pub struct FrameLog {
    /// Frame number (the `frame` timeline).
    pub frame: u64,
    /// Frame time, seconds (the `time` timeline).
    pub time_s: Option<f64>,
    /// When the frame was taken, UTC seconds since the Unix epoch (the `capture_time` timeline,
    /// a timestamp: it lines up with a robot's logs).
    pub capture_time_unix_s: Option<f64>,
    /// The pixels.
    pub image: Option<Arc<Frame>>,
    /// The boxes.
    pub detections: Vec<DetectionRecord>,
    /// One result per box, or none when the boxes were not solved (no profile): then only the
    /// 2D boxes are logged.
    pub results: Vec<ResultRecord>,
}

/// Counters of a logger.
#[derive(Debug, Default)]
pub struct RerunStats {
    /// Frames logged.
    pub logged: AtomicU64,
    /// Frames dropped because the queue was full.
    pub dropped: AtomicU64,
}

/// A snapshot of [`RerunStats`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RerunCounts {
    /// Frames logged.
    pub logged: u64,
    /// Frames dropped.
    pub dropped: u64,
}

/// The viewer layout a recording starts with.
#[derive(Debug, Default)]
pub enum Layout {
    /// deskrange's: 3D world, camera image, one depth plot, events ([`default_blueprint`]).
    #[default]
    Default,
    /// A user's `.rbl`, read by [`read_blueprint_file`].
    User(Vec<rerun::log::LogMsg>),
}

enum Msg {
    Scene(Box<Scene>),
    Frame(Box<FrameLog>),
}

/// A Rerun recording fed from a bounded queue by its own thread.
pub struct RerunLogger {
    tx: Option<SyncSender<Msg>>,
    thread: Option<JoinHandle<Result<(), RerunError>>>,
    stats: Arc<RerunStats>,
    target: RerunTarget,
}

impl std::fmt::Debug for RerunLogger {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RerunLogger")
            .field("target", &self.target)
            .field("logged", &self.counts().logged)
            .field("dropped", &self.counts().dropped)
            .finish()
    }
}

impl RerunLogger {
    /// Open the destination and start the logging thread, for a run with an end (`solve`,
    /// `detect`): a saved `.rrd` gets Rerun's footer (an index of every chunk, for fast random
    /// access), which is built in memory as the file grows.
    ///
    /// # Errors
    /// The viewer cannot be started (no `rerun` on `PATH`), the address is malformed, or the file
    /// cannot be created — each named.
    pub fn start(target: &RerunTarget, images: ImageMode) -> Result<Self, RerunError> {
        Self::start_with(target, images, DEFAULT_QUEUE_FRAMES, true)
    }

    /// [`Self::start_with`] with a layout: deskrange's own ([`Layout::Default`]) or the user's
    /// (`--rerun-blueprint FILE.rbl`).
    ///
    /// # Errors
    /// As [`Self::start`].
    pub fn start_with_layout(
        target: &RerunTarget,
        images: ImageMode,
        queue_frames: usize,
        rrd_footer: bool,
        layout: Layout,
    ) -> Result<Self, RerunError> {
        Self::open(target, images, queue_frames, rrd_footer, layout)
    }

    /// [`Self::start`] for a run without an end (`live`, the app) with a layout, see
    /// [`Self::start_live`].
    ///
    /// # Errors
    /// As [`Self::start`].
    pub fn start_live_with_layout(
        target: &RerunTarget,
        images: ImageMode,
        layout: Layout,
    ) -> Result<Self, RerunError> {
        Self::open(target, images, DEFAULT_QUEUE_FRAMES, false, layout)
    }

    /// [`Self::start`] for a run without an end (`live`, the app): a saved `.rrd` has no footer,
    /// so memory stays flat however long it runs (the footer's index grows by every chunk,
    /// ~12 MB a minute at 30 fps; `rerun rrd optimize` adds it afterwards).
    ///
    /// # Errors
    /// As [`Self::start`].
    pub fn start_live(target: &RerunTarget, images: ImageMode) -> Result<Self, RerunError> {
        Self::start_with(target, images, DEFAULT_QUEUE_FRAMES, false)
    }

    /// [`Self::start`] with a queue of `queue_frames` frames, and a footer on saved files or not.
    ///
    /// # Errors
    /// As [`Self::start`].
    pub fn start_with(
        target: &RerunTarget,
        images: ImageMode,
        queue_frames: usize,
        rrd_footer: bool,
    ) -> Result<Self, RerunError> {
        Self::open(target, images, queue_frames, rrd_footer, Layout::Default)
    }

    fn open(
        target: &RerunTarget,
        images: ImageMode,
        queue_frames: usize,
        rrd_footer: bool,
        layout: Layout,
    ) -> Result<Self, RerunError> {
        let layout = match layout {
            Layout::Default => blueprint::default_layout()?,
            Layout::User(msgs) => msgs,
        };
        let rec = open_stream(target, rrd_footer)?;
        blueprint::send_layout(&rec, layout);
        let (tx, rx) = mpsc::sync_channel(queue_frames.max(1));
        let stats = Arc::new(RerunStats::default());
        let thread_stats = Arc::clone(&stats);
        let thread = std::thread::Builder::new()
            .name("rerun-log".to_owned())
            .spawn(move || run(&rec, &rx, images, &thread_stats))
            .map_err(RerunError::Thread)?;
        Ok(Self {
            tx: Some(tx),
            thread: Some(thread),
            stats,
            target: target.clone(),
        })
    }

    /// Where this logger writes.
    pub fn target(&self) -> &RerunTarget {
        &self.target
    }

    /// Log (or re-log, after a re-calibration) the static scene. Waits for room in the queue.
    pub fn set_scene(&self, scene: Scene) {
        if let Some(tx) = &self.tx {
            // A send fails only when the thread ended, whose error `finish` reports.
            let _ = tx.send(Msg::Scene(Box::new(scene)));
        }
    }

    /// Queue a frame without waiting; `false` (and one more drop counted) when the queue is full.
    pub fn try_log(&self, frame: FrameLog) -> bool {
        let Some(tx) = &self.tx else {
            return false;
        };
        match tx.try_send(Msg::Frame(Box::new(frame))) {
            Ok(()) => true,
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                self.stats.dropped.fetch_add(1, Ordering::Relaxed);
                false
            }
        }
    }

    /// Queue a frame, waiting for room (no frame is lost).
    ///
    /// # Errors
    /// The logging thread has stopped.
    pub fn log(&self, frame: FrameLog) -> Result<(), RerunError> {
        let tx = self.tx.as_ref().ok_or(RerunError::Closed)?;
        tx.send(Msg::Frame(Box::new(frame)))
            .map_err(|_| RerunError::Stopped)
    }

    /// Its counters, shared (they go on counting while the logger runs).
    pub fn stats(&self) -> Arc<RerunStats> {
        Arc::clone(&self.stats)
    }

    /// Frames logged and dropped so far.
    pub fn counts(&self) -> RerunCounts {
        RerunCounts {
            logged: self.stats.logged.load(Ordering::Relaxed),
            dropped: self.stats.dropped.load(Ordering::Relaxed),
        }
    }

    /// Log what is queued, flush the destination and stop.
    ///
    /// # Errors
    /// What stopped the logging thread.
    pub fn finish(mut self) -> Result<RerunCounts, RerunError> {
        self.close()?;
        Ok(self.counts())
    }

    fn close(&mut self) -> Result<(), RerunError> {
        drop(self.tx.take());
        match self.thread.take() {
            Some(t) => t.join().map_err(|_| RerunError::Panicked)?,
            None => Ok(()),
        }
    }
}

impl Drop for RerunLogger {
    fn drop(&mut self) {
        if let Err(e) = self.close() {
            eprintln!("rerun: {}", crate::error_chain::ErrorChain(&e));
        }
    }
}

/// A recording stream to `target` (a spawned viewer, a running one, or an `.rrd` file with Rerun's
/// footer or not), the one way every deskrange logger opens one.
///
/// # Errors
/// The viewer cannot be started, the address is malformed, the file cannot be created.
pub(crate) fn open_stream(
    target: &RerunTarget,
    rrd_footer: bool,
) -> Result<rerun::RecordingStream, RerunError> {
    let builder = rerun::RecordingStreamBuilder::new(APPLICATION_ID);
    Ok(match target {
        RerunTarget::Spawn => {
            let opts = rerun::SpawnOptions {
                // The viewer must not read the terminal the app was started from.
                extra_args: vec!["--bind".to_owned(), "127.0.0.1".to_owned()],
                ..Default::default()
            };
            builder
                .spawn_opts(&opts)
                .map_err(|error| RerunError::Spawn { error })?
        }
        RerunTarget::Connect(url) => {
            builder
                .connect_grpc_opts(url.clone())
                .map_err(|error| RerunError::Connect {
                    url: url.clone(),
                    error,
                })?
        }
        RerunTarget::Save(path) => {
            if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir).map_err(|source| RerunError::CreateDir {
                    path: dir.to_path_buf(),
                    source,
                })?;
            }
            let sink = rerun::sink::FileSink::with_options(
                path,
                rerun::sink::FileSinkOptions {
                    write_footer: rrd_footer,
                },
            )
            .map_err(|error| RerunError::CreateFile {
                path: path.clone(),
                error,
            })?;
            let rec = builder
                .buffered()
                .map_err(|error| RerunError::Recording { error })?;
            rec.set_sink(Box::new(sink));
            rec
        }
    })
}

fn run(
    rec: &rerun::RecordingStream,
    rx: &Receiver<Msg>,
    images: ImageMode,
    stats: &RerunStats,
) -> Result<(), RerunError> {
    let images = match images {
        ImageMode::Auto if h264_available() => ImageMode::H264,
        ImageMode::Auto => ImageMode::Jpeg,
        m => m,
    };
    rec.log_static("world", &rerun::ViewCoordinates::FLU())?;
    rec.log_static("world", &frame::annotation_context())?;
    let mut tracks = frame::TrackState::default();
    let mut scene: Option<Scene> = None;
    while let Ok(msg) = rx.recv() {
        match msg {
            // The statics are overwritten in place (no wipe), and only when they changed.
            Msg::Scene(s) if scene.as_ref() == Some(&*s) => {}
            Msg::Scene(s) => {
                log_scene(rec, &s)?;
                if scene.is_some() {
                    frame::calibration_event(rec)?;
                }
                scene = Some(*s);
            }
            Msg::Frame(f) => {
                frame::log_frame(rec, scene.as_ref(), &f, images, &mut tracks)?;
                stats.logged.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
    if let Some(v) = tracks.video.take() {
        v.finish(rec)?;
    }
    rec.flush_blocking()
        .map_err(|error| RerunError::Flush { error })?;
    Ok(())
}

/// Length of the robot base's axes (`world/robot_base`), metres.
pub const ROBOT_AXIS_M: f64 = 0.15;
/// Length of the table World frame's axes (`world/table/axes`), metres.
pub const TABLE_AXIS_M: f64 = 0.1;
/// The colours of drawn x, y, z axes (red, green, blue), here and in the app's overlay.
pub const AXIS_RGB: [[u8; 3]; 3] = [[230, 40, 40], [40, 200, 40], [40, 90, 230]];

pub(crate) fn f32x3(p: [f64; 3]) -> [f32; 3] {
    [p[0] as f32, p[1] as f32, p[2] as f32]
}

/// A camera's pose as Rerun's transform of its entity.
pub(crate) fn transform_of(t: &crate::solver::transform::RigidTransform) -> rerun::Transform3D {
    // Rerun's Mat3x3 takes columns.
    let r = t.rotation;
    let columns = [
        [r[0][0] as f32, r[1][0] as f32, r[2][0] as f32],
        [r[0][1] as f32, r[1][1] as f32, r[2][1] as f32],
        [r[0][2] as f32, r[1][2] as f32, r[2][2] as f32],
    ];
    rerun::Transform3D::from_translation_mat3x3(f32x3(t.translation_m), columns)
}

/// A camera's `Pinhole` (image plane 0.2 m out, RDF: x right, y down, z forward) from its
/// focal lengths and principal point (pixels) and its image size.
pub(crate) fn pinhole_of(f_px: [f64; 2], c_px: [f64; 2], size_px: [u32; 2]) -> rerun::Pinhole {
    rerun::Pinhole::new([
        [f_px[0] as f32, 0.0, 0.0],
        [0.0, f_px[1] as f32, 0.0],
        [c_px[0] as f32, c_px[1] as f32, 1.0],
    ])
    .with_resolution([size_px[0] as f32, size_px[1] as f32])
    .with_camera_xyz(rerun::components::ViewCoordinates::RDF)
    .with_image_plane_distance(0.2)
}

fn log_scene(rec: &rerun::RecordingStream, scene: &Scene) -> Result<(), RerunError> {
    rec.log_static("world/camera", &transform_of(&scene.world_from_camera))?;
    if let Some(k) = &scene.intrinsics {
        rec.log_static(
            "world/camera",
            &pinhole_of(
                [k.fx_px, k.fy_px],
                [k.cx_px, k.cy_px],
                [k.width_px, k.height_px],
            ),
        )?;
    }
    if let Some([a, b]) = scene.marker_raw_px {
        rec.log_static(
            "world/camera/image/marker",
            &rerun::LineStrips2D::new([[[a[0] as f32, a[1] as f32], [b[0] as f32, b[1] as f32]]])
                .with_colors([rerun::Color::from_rgb(255, 220, 0)])
                .with_labels(["marker"]),
        )?;
    }
    if let Some([a, b]) = scene.marker_world_m {
        rec.log_static(
            "world/marker",
            &rerun::LineStrips3D::new([[f32x3(a), f32x3(b)]])
                .with_colors([rerun::Color::from_rgb(255, 220, 0)])
                .with_radii([rerun::Radius::new_scene_units(0.004)])
                .with_labels(["marker"]),
        )?;
    }
    if let Some((frame, robot_from_world)) = &scene.robot {
        // The results' frame is the robot's base: its axes at the origin, and the table World
        // frame's (the tag's, or under the camera) where the registration puts it.
        let axes = |t: &RigidTransform, l: f64| {
            let turn = RigidTransform {
                rotation: t.rotation,
                translation_m: [0.0; 3],
            };
            [[l, 0.0, 0.0], [0.0, l, 0.0], [0.0, 0.0, l]].map(|e| f32x3(turn.transform_point(e)))
        };
        let rgb = AXIS_RGB.map(|[r, g, b]| rerun::Color::from_rgb(r, g, b));
        rec.log_static(
            "world/robot_base",
            &rerun::Arrows3D::from_vectors(axes(&RigidTransform::IDENTITY, ROBOT_AXIS_M))
                .with_colors(rgb)
                .with_labels([format!("{frame} x"), "y".to_owned(), "z".to_owned()]),
        )?;
        let origin = f32x3(robot_from_world.translation_m);
        rec.log_static(
            "world/table/axes",
            &rerun::Arrows3D::from_vectors(axes(robot_from_world, TABLE_AXIS_M))
                .with_origins([origin; 3])
                .with_colors(rgb)
                .with_labels(["table x".to_owned(), "y".to_owned(), "z".to_owned()]),
        )?;
    }
    if !scene.table_grid_m.is_empty() {
        rec.log_static(
            "world/table",
            &rerun::LineStrips3D::new(
                scene
                    .table_grid_m
                    .iter()
                    .map(|[a, b]| [f32x3(*a), f32x3(*b)]),
            )
            .with_colors([rerun::Color::from_rgb(120, 120, 120)])
            .with_radii([rerun::Radius::new_ui_points(0.75)]),
        )?;
    }
    Ok(())
}

pub(crate) fn log_image(
    rec: &rerun::RecordingStream,
    img: &Frame,
    mode: ImageMode,
) -> Result<(), RerunError> {
    let wh = [img.width_px, img.height_px];
    match mode {
        // The video stream is fed by `frame::log_frame`; `Auto` is resolved when logging starts.
        ImageMode::Off | ImageMode::H264 | ImageMode::Auto => Ok(()),
        ImageMode::Raw => {
            rec.log(
                "world/camera/image",
                &rerun::Image::from_rgba32(img.rgba.clone(), wh),
            )?;
            Ok(())
        }
        ImageMode::Jpeg => {
            let jpeg = img.jpeg(JPEG_QUALITY).map_err(RerunError::Jpeg)?;
            rec.log(
                "world/camera/image",
                &rerun::EncodedImage::from_file_contents(jpeg)
                    .with_media_type(rerun::MediaType::JPEG),
            )?;
            Ok(())
        }
    }
}
