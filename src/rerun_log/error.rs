//! Why a Rerun log could not be opened, fed or finished.

use super::sdk as rerun;
use std::path::PathBuf;

/// Why a Rerun log could not be opened, fed or finished.
#[derive(Debug, thiserror::Error)]
pub enum RerunError {
    /// A user's blueprint file cannot be used.
    #[error("{}: not a Rerun blueprint: {reason}", path.display())]
    Blueprint {
        /// The `.rbl` file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// The viewer could not be started.
    #[error(
        "starting the Rerun viewer: {error} (it is the `rerun` program from `pip install rerun-sdk==0.36.3`; is it on PATH?)"
    )]
    Spawn {
        /// The SDK's error.
        error: rerun::RecordingStreamError,
    },
    /// No viewer at the address, or a malformed address.
    #[error("connecting to the Rerun viewer at {url}: {error}")]
    Connect {
        /// The address.
        url: String,
        /// The SDK's error.
        error: rerun::RecordingStreamError,
    },
    /// The folder of the `.rrd` file cannot be created.
    #[error("creating {}", path.display())]
    CreateDir {
        /// The folder.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The `.rrd` file cannot be created.
    #[error("creating the Rerun file {}: {error}", path.display())]
    CreateFile {
        /// The file.
        path: PathBuf,
        /// The SDK's error.
        error: rerun::sink::FileSinkError,
    },
    /// The recording for the file could not start.
    #[error("starting the Rerun recording: {error}")]
    Recording {
        /// The SDK's error.
        error: rerun::RecordingStreamError,
    },
    /// The logging thread did not start.
    #[error("starting the Rerun logging thread")]
    Thread(#[source] std::io::Error),
    /// A frame logged after the logger was closed.
    #[error("the Rerun logger is closed")]
    Closed,
    /// A frame logged after the logging thread ended (its error comes from `finish`).
    #[error("the Rerun logging thread has stopped")]
    Stopped,
    /// The logging thread panicked.
    #[error("the Rerun logging thread panicked")]
    Panicked,
    /// The SDK refused something logged.
    #[error(transparent)]
    Log(#[from] rerun::RecordingStreamError),
    /// The destination could not be flushed.
    #[error("flushing the Rerun log: {error}")]
    Flush {
        /// The SDK's error.
        error: rerun::sink::SinkFlushError,
    },
    /// A frame whose results do not match its detections one to one.
    #[error("frame {frame}: {detections} detections but {results} results")]
    FrameMismatch {
        /// The frame.
        frame: u64,
        /// Its detections.
        detections: usize,
        /// Its results.
        results: usize,
    },
    /// A frame that cannot be encoded as JPEG.
    #[error("encoding a frame as JPEG for Rerun")]
    Jpeg(#[source] image::ImageError),
    /// FFmpeg, the H.264 encoder, cannot be started or fed.
    #[error("the H.264 encoder (ffmpeg with libx264; or --rerun-images jpeg)")]
    Ffmpeg(#[source] std::io::Error),
    /// A frame of another size than the video stream's first.
    #[error("a {}x{} frame in a {}x{} video stream (--rerun-images jpeg logs mixed sizes)", got[0], got[1], expected[0], expected[1])]
    VideoSize {
        /// The stream's size.
        expected: [u32; 2],
        /// The frame's.
        got: [u32; 2],
    },
}
