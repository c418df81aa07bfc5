//! Video files (mp4, mkv, avi, mov, webm) through the system's FFmpeg (`ffprobe` for the stream's
//! size, rate and frame count; `ffmpeg` decoding to raw RGBA on a pipe). Sequential reads stream
//! from one decoder; a jump restarts it with an input seek, which FFmpeg makes frame-exact. The
//! decoder is drained at the end of the file (the `ffmpeg` tool flushes it), so no frame is lost.

use std::io::Read as _;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Stdio};

use super::{Frame, FrameSource, SourceError};

/// Why a video file could not be probed or decoded; each names the file where there is one.
#[derive(Debug, thiserror::Error)]
pub enum VideoError {
    /// `ffprobe` did not run.
    #[error("running ffprobe (install FFmpeg: apt-get install ffmpeg)")]
    Ffprobe(#[source] std::io::Error),
    /// `ffprobe` refused the file.
    #[error("{}: FFmpeg cannot read it: {stderr}", path.display())]
    Unreadable {
        /// The file.
        path: PathBuf,
        /// What `ffprobe` printed.
        stderr: String,
    },
    /// `ffprobe` printed something other than its JSON.
    #[error("{}: unexpected ffprobe output", path.display())]
    Probe {
        /// The file.
        path: PathBuf,
        /// The JSON error.
        #[source]
        source: serde_json::Error,
    },
    /// A file without a video stream.
    #[error("{}: no video stream", path.display())]
    NoStream {
        /// The file.
        path: PathBuf,
    },
    /// A video stream without a frame size.
    #[error("{}: the video stream has no size", path.display())]
    NoSize {
        /// The file.
        path: PathBuf,
    },
    /// A video stream without frames.
    #[error("{}: the video has no frames", path.display())]
    NoFrames {
        /// The file.
        path: PathBuf,
    },
    /// `ffmpeg` did not run.
    #[error("running ffmpeg (install FFmpeg: apt-get install ffmpeg)")]
    Ffmpeg(#[source] std::io::Error),
    /// `ffmpeg` started without a pipe to read from.
    #[error("ffmpeg's output pipe is missing")]
    NoPipe,
    /// A read without a running decoder (never: a read starts one).
    #[error("{}: no decoder", path.display())]
    NoDecoder {
        /// The file.
        path: PathBuf,
    },
    /// An index past the last frame.
    #[error("{}: frame {index} is past the end ({frames} frames)", path.display())]
    PastEnd {
        /// The file.
        path: PathBuf,
        /// The index asked for.
        index: usize,
        /// How many frames the file has.
        frames: usize,
    },
    /// A frame that did not come out of the decoder.
    #[error(
        "{}: frame {index} could not be decoded (the file may be truncated): {error}",
        path.display()
    )]
    Truncated {
        /// The file.
        path: PathBuf,
        /// The frame.
        index: usize,
        /// The read error on `ffmpeg`'s pipe.
        error: std::io::Error,
    },
}

/// File extensions opened as video.
pub const VIDEO_EXTENSIONS: &[&str] = &["mp4", "mkv", "avi", "mov", "webm", "m4v"];

/// Whether `path` looks like a video file.
pub fn is_video(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| VIDEO_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
}

struct Decoder {
    child: Child,
    out: ChildStdout,
    next: usize,
}

impl Drop for Decoder {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A video file as a sequence of frames.
pub struct VideoFile {
    path: PathBuf,
    width_px: u32,
    height_px: u32,
    frames: usize,
    fps: f64,
    decoder: Option<Decoder>,
}

impl std::fmt::Debug for VideoFile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VideoFile")
            .field("path", &self.path)
            .field("width_px", &self.width_px)
            .field("height_px", &self.height_px)
            .field("frames", &self.frames)
            .field("fps", &self.fps)
            .finish_non_exhaustive()
    }
}

#[derive(serde::Deserialize)]
struct Probe {
    #[serde(default)]
    streams: Vec<ProbeStream>,
}

#[derive(serde::Deserialize)]
struct ProbeStream {
    width: Option<u32>,
    height: Option<u32>,
    avg_frame_rate: Option<String>,
    r_frame_rate: Option<String>,
    nb_read_packets: Option<String>,
}

fn rate(text: Option<&str>) -> Option<f64> {
    let (n, d) = text?.split_once('/')?;
    let (n, d): (f64, f64) = (n.parse().ok()?, d.parse().ok()?);
    (n > 0.0 && d > 0.0).then(|| n / d)
}

impl VideoFile {
    /// Probe a video file.
    ///
    /// # Errors
    /// No `ffprobe` on PATH, a file FFmpeg cannot read, or no video stream — naming the file.
    pub fn open(path: &Path) -> Result<Self, VideoError> {
        let out = Command::new("ffprobe")
            .args([
                "-v",
                "error",
                "-select_streams",
                "v:0",
                "-count_packets",
                "-show_entries",
            ])
            .arg("stream=width,height,avg_frame_rate,r_frame_rate,nb_read_packets")
            .args(["-of", "json"])
            .arg(path)
            .output()
            .map_err(VideoError::Ffprobe)?;
        if !out.status.success() {
            return Err(VideoError::Unreadable {
                path: path.to_path_buf(),
                stderr: String::from_utf8_lossy(&out.stderr).trim().to_owned(),
            });
        }
        let probe: Probe =
            serde_json::from_slice(&out.stdout).map_err(|source| VideoError::Probe {
                path: path.to_path_buf(),
                source,
            })?;
        let Some(s) = probe.streams.first() else {
            return Err(VideoError::NoStream {
                path: path.to_path_buf(),
            });
        };
        let (Some(width_px), Some(height_px)) = (s.width, s.height) else {
            return Err(VideoError::NoSize {
                path: path.to_path_buf(),
            });
        };
        let frames: usize = s
            .nb_read_packets
            .as_deref()
            .and_then(|n| n.parse().ok())
            .filter(|n| *n > 0)
            .ok_or_else(|| VideoError::NoFrames {
                path: path.to_path_buf(),
            })?;
        let fps = rate(s.avg_frame_rate.as_deref())
            .or_else(|| rate(s.r_frame_rate.as_deref()))
            .unwrap_or(30.0);
        Ok(Self {
            path: path.to_path_buf(),
            width_px,
            height_px,
            frames,
            fps,
            decoder: None,
        })
    }

    /// Frames per second.
    pub fn fps(&self) -> f64 {
        self.fps
    }

    fn start(&mut self, index: usize) -> Result<(), VideoError> {
        let mut cmd = Command::new("ffmpeg");
        cmd.args(["-v", "error", "-nostdin"]);
        if index > 0 {
            // Half a frame early, so rounding cannot skip the wanted one.
            cmd.args([
                "-ss",
                &format!("{:.6}", (index as f64 - 0.5).max(0.0) / self.fps),
            ]);
        }
        cmd.arg("-i")
            .arg(&self.path)
            .args(["-map", "0:v:0", "-f", "rawvideo", "-pix_fmt", "rgba", "-"])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::null());
        let mut child = cmd.spawn().map_err(VideoError::Ffmpeg)?;
        let Some(out) = child.stdout.take() else {
            let _ = child.kill();
            let _ = child.wait();
            return Err(VideoError::NoPipe);
        };
        self.decoder = Some(Decoder {
            child,
            out,
            next: index,
        });
        Ok(())
    }
}

impl FrameSource for VideoFile {
    fn frame_count(&self) -> Option<usize> {
        Some(self.frames)
    }

    fn describe(&self) -> String {
        format!(
            "video {} ({} × {}, {} frames at {:.2} fps)",
            self.path.display(),
            self.width_px,
            self.height_px,
            self.frames,
            self.fps
        )
    }

    fn locator(&self, index: usize) -> Option<String> {
        Some(format!("{}#frame={index}", self.path.display()))
    }

    fn read(&mut self, index: usize) -> Result<Frame, SourceError> {
        if index >= self.frames {
            return Err(VideoError::PastEnd {
                path: self.path.clone(),
                index,
                frames: self.frames,
            }
            .into());
        }
        if self.decoder.as_ref().is_none_or(|d| d.next != index) {
            self.start(index)?;
        }
        let len = self.width_px as usize * self.height_px as usize * 4;
        let mut rgba = vec![0u8; len];
        let Some(d) = self.decoder.as_mut() else {
            return Err(VideoError::NoDecoder {
                path: self.path.clone(),
            }
            .into());
        };
        if let Err(error) = d.out.read_exact(&mut rgba) {
            self.decoder = None;
            return Err(VideoError::Truncated {
                path: self.path.clone(),
                index,
                error,
            }
            .into());
        }
        d.next += 1;
        Ok(Frame {
            index,
            width_px: self.width_px,
            height_px: self.height_px,
            rgba,
        })
    }

    fn try_clone(&self) -> Option<Box<dyn FrameSource>> {
        Some(Box::new(Self {
            path: self.path.clone(),
            width_px: self.width_px,
            height_px: self.height_px,
            frames: self.frames,
            fps: self.fps,
            decoder: None,
        }))
    }
}

/// Open a path as frames: a video file through FFmpeg, else images (a file, a folder, a glob).
///
/// # Errors
/// As [`VideoFile::open`] or [`super::ImageFiles::open`].
pub fn open_frames(spec: &str) -> Result<Box<dyn FrameSource>, SourceError> {
    let path = Path::new(spec);
    if path.is_file() && is_video(path) {
        return Ok(Box::new(VideoFile::open(path)?));
    }
    Ok(Box::new(super::ImageFiles::open(spec)?))
}
