//! Live sources: each runs on its own thread and hands over only the newest frame (a slower
//! consumer drops frames, counted, instead of queueing them); a source that dies is reported,
//! retried with back-off, and never takes the process down.
//!
//! - [`mjpeg`]: MJPEG over HTTP (`multipart/x-mixed-replace`), the usual robot/IP-camera stream.
//! - [`ffmpeg`]: V4L2 cameras and network streams (RTSP, HTTP) through the system's FFmpeg.
//! - [`robot`]: results out to robot controllers, JSON lines over loopback TCP or UDP.

pub mod ffmpeg;
pub mod http;
pub mod mjpeg;
pub mod results_tls;
pub mod robot;
pub mod v4l2;

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, PoisonError};
use std::time::{Duration, Instant};

use crate::error_chain::ErrorChain;
use crate::source::{Frame, SourceError};

/// Why a live source could not start (a source that starts and then fails reports it in its
/// [`LiveStatus`] instead).
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// The source's thread did not start.
    #[error("starting the thread of {describe}")]
    Thread {
        /// The source ([`Live::describe`]).
        describe: String,
        /// The spawn error.
        #[source]
        source: std::io::Error,
    },
    /// A malformed MJPEG URL.
    #[error(transparent)]
    Mjpeg(#[from] mjpeg::MjpegError),
    /// A replay rate outside (0, 1000] frames/s.
    #[error("replay rate {fps} frames/s: must be in (0, 1000]")]
    ReplayRate {
        /// The rate asked for.
        fps: f64,
    },
    /// A replay input that cannot be opened.
    #[error(transparent)]
    Source(#[from] SourceError),
    /// A replay input without a known frame count.
    #[error("{input}: the replay needs a source with a known length")]
    ReplayLength {
        /// The input.
        input: String,
    },
    /// A replay input none of whose frames decodes.
    #[error("{input}: no readable frame to replay")]
    ReplayEmpty {
        /// The input.
        input: String,
    },
}

/// A frame from a live source.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveFrame {
    /// Sequence number from the source's start (gaps are dropped frames).
    pub seq: u64,
    /// Seconds since the source started, when the frame arrived.
    pub time_s: f64,
    /// When it was decoded.
    pub decoded_at: Instant,
    /// The pixels.
    pub frame: Arc<Frame>,
}

/// What a live source is doing.
#[derive(Debug, Clone, PartialEq)]
pub enum LiveStatus {
    /// Connecting for the first time.
    Connecting,
    /// Delivering frames.
    Streaming,
    /// Lost: the error, and the retry it waits for.
    Retrying {
        /// Why it was lost.
        error: String,
        /// Retry number (1 = first).
        attempt: u32,
        /// Wait before it.
        wait: Duration,
    },
    /// Stopped by the user.
    Stopped,
}

/// Counters of a live source.
#[derive(Debug, Default)]
pub struct LiveStats {
    /// Frames decoded.
    pub frames: AtomicU64,
    /// Frames overwritten before anyone took them.
    pub dropped: AtomicU64,
    /// Corrupt frames skipped.
    pub corrupt: AtomicU64,
    /// Reconnections.
    pub reconnects: AtomicU64,
}

/// The newest-frame hand-over between a source thread and its consumer.
#[derive(Debug, Default)]
struct Slot {
    frame: Mutex<Option<LiveFrame>>,
    ready: Condvar,
    /// Notified when the consumer takes a frame (a consumer-paced replay waits on it).
    taken: Condvar,
}

/// A running live source.
#[derive(Debug, Clone)]
pub struct Live {
    slot: Arc<Slot>,
    status: Arc<Mutex<LiveStatus>>,
    stop: Arc<AtomicBool>,
    /// Counters.
    pub stats: Arc<LiveStats>,
    /// What it reads ("mjpeg http://127.0.0.1:8080/stream").
    pub describe: String,
}

/// What a source thread gets to deliver frames and check for stop.
#[derive(Debug, Clone)]
pub struct Sink {
    live: Live,
    started: Instant,
    seq: Arc<AtomicU64>,
}

impl Sink {
    /// Hand over a frame (replacing an unread one, which counts as dropped).
    pub fn deliver(&self, frame: Frame) {
        let seq = self.seq.fetch_add(1, Ordering::Relaxed);
        let now = Instant::now();
        let f = LiveFrame {
            seq,
            time_s: now.duration_since(self.started).as_secs_f64(),
            decoded_at: now,
            frame: Arc::new(frame),
        };
        let mut slot = self
            .live
            .slot
            .frame
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        if slot.replace(f).is_some() {
            self.live.stats.dropped.fetch_add(1, Ordering::Relaxed);
        }
        self.live.stats.frames.fetch_add(1, Ordering::Relaxed);
        drop(slot);
        self.live.slot.ready.notify_all();
        self.live.set_status(LiveStatus::Streaming);
    }

    /// Count a corrupt frame (skipped).
    pub fn corrupt(&self) {
        self.live.stats.corrupt.fetch_add(1, Ordering::Relaxed);
    }

    /// Wait until the consumer has taken the frame delivered last (or asked to stop).
    pub fn wait_taken(&self) {
        let guard = self
            .live
            .slot
            .frame
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        let _guard = self
            .live
            .slot
            .taken
            .wait_while(guard, |f| f.is_some() && !self.stopped())
            .unwrap_or_else(PoisonError::into_inner);
    }

    /// Whether the consumer asked to stop.
    pub fn stopped(&self) -> bool {
        self.live.stop.load(Ordering::Relaxed)
    }
}

/// Back-off between retries: 0.2 s doubling to 5 s.
pub fn backoff(attempt: u32) -> Duration {
    Duration::from_millis((200u64 << attempt.saturating_sub(1).min(5)).min(5000))
}

impl Live {
    /// Run `session` on a thread until stopped: each call connects and streams until an error;
    /// errors are reported (with their causes) and retried with [`backoff`].
    ///
    /// # Errors
    /// The thread could not start.
    pub fn spawn<E: std::error::Error + 'static>(
        describe: String,
        mut session: impl FnMut(&Sink) -> Result<(), E> + Send + 'static,
    ) -> Result<Self, LiveError> {
        let live = Self {
            slot: Arc::default(),
            status: Arc::new(Mutex::new(LiveStatus::Connecting)),
            stop: Arc::default(),
            stats: Arc::default(),
            describe,
        };
        let sink = Sink {
            live: live.clone(),
            started: Instant::now(),
            seq: Arc::default(),
        };
        std::thread::Builder::new()
            .name("deskrange-live".to_owned())
            .spawn(move || {
                let mut attempt = 0;
                while !sink.stopped() {
                    let result = session(&sink);
                    if sink.stopped() {
                        break;
                    }
                    attempt += 1;
                    let error = match result {
                        Ok(()) => "the stream ended".to_owned(),
                        Err(e) => ErrorChain(&e).to_string(),
                    };
                    let wait = backoff(attempt);
                    sink.live.set_status(LiveStatus::Retrying {
                        error,
                        attempt,
                        wait,
                    });
                    sink.live.stats.reconnects.fetch_add(1, Ordering::Relaxed);
                    // Sleep in small steps so a stop is honoured quickly.
                    let until = Instant::now() + wait;
                    while Instant::now() < until && !sink.stopped() {
                        std::thread::sleep(Duration::from_millis(20));
                    }
                    if matches!(sink.live.status(), LiveStatus::Streaming) {
                        attempt = 0;
                    }
                }
                sink.live.set_status(LiveStatus::Stopped);
                sink.live.slot.ready.notify_all();
            })
            .map_err(|source| LiveError::Thread {
                describe: live.describe.clone(),
                source,
            })?;
        Ok(live)
    }

    fn set_status(&self, s: LiveStatus) {
        let mut status = self.status.lock().unwrap_or_else(PoisonError::into_inner);
        if matches!(s, LiveStatus::Streaming) && matches!(*status, LiveStatus::Streaming) {
            return;
        }
        *status = s;
    }

    /// What the source is doing now.
    pub fn status(&self) -> LiveStatus {
        self.status
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }

    /// Take the newest frame, if one arrived since the last take.
    pub fn take(&self) -> Option<LiveFrame> {
        let frame = self
            .slot
            .frame
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .take();
        self.slot.taken.notify_all();
        frame
    }

    /// Wait up to `timeout` for a frame.
    pub fn wait(&self, timeout: Duration) -> Option<LiveFrame> {
        let guard = self
            .slot
            .frame
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        let (mut guard, _) = self
            .slot
            .ready
            .wait_timeout_while(guard, timeout, |f| {
                f.is_none() && !self.stop.load(Ordering::Relaxed)
            })
            .unwrap_or_else(PoisonError::into_inner);
        let frame = guard.take();
        drop(guard);
        self.slot.taken.notify_all();
        frame
    }

    /// Ask the thread to stop (it ends after its current read).
    pub fn stop(&self) {
        self.stop.store(true, Ordering::Relaxed);
        // Under the lock, so a source thread between its check and its wait cannot miss it.
        let guard = self
            .slot
            .frame
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        drop(guard);
        self.slot.ready.notify_all();
        self.slot.taken.notify_all();
    }
}

/// How a replay hands its frames over.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Pacing {
    /// On the source's clock, like a camera: a frame the consumer has not taken when the next is
    /// due is dropped (newest frame only).
    #[default]
    Clock,
    /// At most at the rate, and each frame only once the consumer took the one before: every
    /// frame is processed however fast the machine is (`ros2 bag play` without real time; tests).
    Consumer,
}

/// Replay images, a folder, a glob or a video as a live source at `fps`, looping: every frame is
/// decoded once and kept (so the replay measures the pipeline, not the disk), then delivered on
/// the source's clock like a camera — the soak test and offline rehearsals of a live setup — or,
/// with [`Pacing::Consumer`], as fast as the consumer takes them up to `fps`.
///
/// # Errors
/// The input cannot be opened or has no readable frame.
pub fn replay(input: &str, fps: f64, pacing: Pacing) -> Result<Live, LiveError> {
    if !(fps.is_finite() && fps > 0.0 && fps <= 1000.0) {
        return Err(LiveError::ReplayRate { fps });
    }
    let mut source = crate::source::video::open_frames(input)?;
    let n = source
        .frame_count()
        .ok_or_else(|| LiveError::ReplayLength {
            input: input.to_owned(),
        })?;
    let mut frames = Vec::with_capacity(n);
    let mut unreadable = 0u64;
    for i in 0..n {
        match source.read(i) {
            Ok(f) => frames.push(f),
            Err(_) => unreadable += 1,
        }
    }
    if frames.is_empty() {
        return Err(LiveError::ReplayEmpty {
            input: input.to_owned(),
        });
    }
    let period = Duration::from_secs_f64(1.0 / fps);
    let live = Live::spawn(
        format!(
            "replay of {input} ({} frames) at {fps} fps{}",
            frames.len(),
            if pacing == Pacing::Consumer {
                ", paced by the consumer"
            } else {
                ""
            }
        ),
        move |sink| {
            let mut start = Instant::now();
            for k in 0u64.. {
                if pacing == Pacing::Consumer && k > 0 {
                    sink.wait_taken();
                    // The clock restarts from the hand-over, so a slow consumer is not followed
                    // by a burst of overdue frames.
                    let taken = Instant::now();
                    let due = start + period.mul_f64((k - 1) as f64);
                    if taken > due {
                        start += taken - due;
                    }
                }
                if sink.stopped() {
                    return Ok(());
                }
                let due = start + period.mul_f64(k as f64);
                let now = Instant::now();
                if due > now {
                    std::thread::sleep(due - now);
                }
                let i = (k % frames.len() as u64) as usize;
                if let Some(f) = frames.get(i) {
                    sink.deliver(f.clone());
                }
            }
            Ok::<(), std::convert::Infallible>(())
        },
    )?;
    live.stats.corrupt.fetch_add(unreadable, Ordering::Relaxed);
    Ok(live)
}

/// What a live source reads, as the command line and the app name it.
#[derive(Debug, Clone, PartialEq)]
pub enum LiveInput {
    /// MJPEG over HTTP (`multipart/x-mixed-replace`).
    Mjpeg(String),
    /// A V4L2 camera (`/dev/video0`, in a frame size and pixel format) or anything FFmpeg reads
    /// (`rtsp://…`).
    Stream(String, ffmpeg::CameraMode),
    /// Images, a folder, a glob or a video replayed at a rate (frames per second), looping.
    Replay(String, f64, Pacing),
}

impl LiveInput {
    /// Start reading.
    ///
    /// # Errors
    /// A malformed URL, an unreadable replay input; a camera or server that is not there is
    /// reported by the source's status and retried instead.
    pub fn open(&self) -> Result<Live, LiveError> {
        match self {
            Self::Mjpeg(url) => mjpeg::open(url),
            Self::Stream(input, mode) => ffmpeg::open(input, mode),
            Self::Replay(input, fps, pacing) => replay(input, *fps, *pacing),
        }
    }
}

impl std::fmt::Display for LiveInput {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Mjpeg(u) => write!(f, "MJPEG {u}"),
            Self::Stream(i, _) => write!(f, "stream {i}"),
            Self::Replay(i, fps, Pacing::Clock) => write!(f, "replay {i} at {fps} fps"),
            Self::Replay(i, fps, Pacing::Consumer) => {
                write!(f, "replay {i} at up to {fps} fps, paced by the consumer")
            }
        }
    }
}
