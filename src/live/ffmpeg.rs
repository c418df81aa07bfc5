//! Live input through the system's FFmpeg: V4L2 cameras (`/dev/videoN`) and network streams
//! (RTSP, HTTP, anything `ffmpeg -i` reads), decoded to raw RGBA on a pipe on the source's own
//! thread, newest frame only, reconnecting with back-off through [`super::Live`].

use std::io::Read as _;
use std::path::Path;
use std::process::{Command, Stdio};

use super::{Live, LiveError, Sink};
use crate::source::Frame;

/// A camera mode that cannot be asked for: a pixel format or a frame size, as typed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CameraModeError {
    /// A pixel format not in [`CAMERA_FORMATS`].
    #[error("camera pixel format {format:?}: expected one of {}", CAMERA_FORMATS.join(", "))]
    Format {
        /// The format as given.
        format: String,
    },
    /// A size without an `x`.
    #[error("camera size \"{text}\" must be WIDTHxHEIGHT, e.g. 1280x720")]
    Size {
        /// The size as given.
        text: String,
    },
    /// A width or height that is not a whole number in 16..=16384.
    #[error("camera size \"{text}\": {value} must be a whole number of pixels in 16..=16384")]
    SizeValue {
        /// The size as given.
        text: String,
        /// The part that is wrong.
        value: String,
    },
}

/// Why a camera or stream could not be read through FFmpeg (reported by the source's status,
/// then retried).
#[derive(Debug, thiserror::Error)]
pub enum FfmpegError {
    /// A `/dev/videoN` that does not exist.
    #[error("no camera at {input}")]
    NoCamera {
        /// The device.
        input: String,
    },
    /// `ffprobe` did not run.
    #[error("running ffprobe (install FFmpeg: apt-get install ffmpeg)")]
    Ffprobe(#[source] std::io::Error),
    /// `ffprobe` could not open the input.
    #[error("{input}: cannot open it: {stderr}")]
    CannotOpen {
        /// The device or URL.
        input: String,
        /// What `ffprobe` printed.
        stderr: String,
    },
    /// `ffmpeg` did not run.
    #[error("running ffmpeg")]
    Ffmpeg(#[source] std::io::Error),
    /// `ffmpeg` started without a pipe to read from.
    #[error("ffmpeg's output pipe is missing")]
    NoPipe,
    /// Reading `ffmpeg`'s pipe failed.
    #[error("reading ffmpeg's frames")]
    Read(#[source] std::io::Error),
    /// `ffmpeg` ended with an error.
    #[error("{input}: {stderr}")]
    Failed {
        /// The device or URL.
        input: String,
        /// What `ffmpeg` printed.
        stderr: String,
    },
}

/// Whether `input` names a V4L2 device.
fn is_device(input: &str) -> bool {
    input.starts_with("/dev/video")
}

/// The V4L2 capture devices present, `"/dev/videoN  card name"` (metadata nodes left out).
pub fn list_cameras() -> Vec<String> {
    super::v4l2::capture_devices()
        .0
        .iter()
        .map(|c| format!("{}  {}", c.path.display(), c.card))
        .collect()
}

/// The V4L2 pixel formats a camera can be asked for (FFmpeg's `-input_format` names).
pub const CAMERA_FORMATS: &[&str] = &[
    "mjpeg", "yuyv422", "nv12", "yuv420p", "h264", "rgb24", "gray",
];

/// How a V4L2 camera is opened: its frame size and pixel format (the camera's own when `None`).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct CameraMode {
    /// Frame size, pixels.
    pub size: Option<[u32; 2]>,
    /// Pixel format, one of [`CAMERA_FORMATS`].
    pub format: Option<String>,
}

impl CameraMode {
    /// A mode with a checked format.
    ///
    /// # Errors
    /// A format not in [`CAMERA_FORMATS`], named with the list.
    pub fn new(size: Option<[u32; 2]>, format: Option<&str>) -> Result<Self, CameraModeError> {
        let format = match format.map(str::trim).filter(|f| !f.is_empty()) {
            Some(f) if CAMERA_FORMATS.contains(&f) => Some(f.to_owned()),
            Some(f) => {
                return Err(CameraModeError::Format {
                    format: f.to_owned(),
                });
            }
            None => None,
        };
        Ok(Self { size, format })
    }

    fn v4l2_args(&self, cmd: &mut Command) {
        cmd.args(["-f", "v4l2"]);
        if let Some(f) = &self.format {
            cmd.args(["-input_format", f]);
        }
        if let Some([w, h]) = self.size {
            cmd.args(["-video_size", &format!("{w}x{h}")]);
        }
    }
}

/// `WIDTHxHEIGHT`, each in 16..=16384.
///
/// # Errors
/// The text is not `WIDTHxHEIGHT` or a number is out of range, naming the text.
pub fn parse_camera_size(s: &str) -> Result<[u32; 2], CameraModeError> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| CameraModeError::Size { text: s.to_owned() })?;
    let parse = |v: &str| match v.trim().parse::<u32>() {
        Ok(n) if (16..=16384).contains(&n) => Ok(n),
        _ => Err(CameraModeError::SizeValue {
            text: s.to_owned(),
            value: v.to_owned(),
        }),
    };
    Ok([parse(w)?, parse(h)?])
}

fn input_args(cmd: &mut Command, input: &str, mode: &CameraMode) {
    if is_device(input) {
        mode.v4l2_args(cmd);
    } else if input.starts_with("rtsp://") {
        cmd.args(["-rtsp_transport", "tcp"]);
    }
    cmd.args(["-i", input]);
}

/// The stream's frame size.
fn probe(input: &str, mode: &CameraMode) -> Result<[u32; 2], FfmpegError> {
    if is_device(input) && !Path::new(input).exists() {
        return Err(FfmpegError::NoCamera {
            input: input.to_owned(),
        });
    }
    let mut cmd = Command::new("ffprobe");
    cmd.args([
        "-v",
        "error",
        "-select_streams",
        "v:0",
        "-show_entries",
        "stream=width,height",
        "-of",
        "csv=p=0",
    ]);
    if is_device(input) {
        mode.v4l2_args(&mut cmd);
    }
    let out = cmd.arg(input).output().map_err(FfmpegError::Ffprobe)?;
    let text = String::from_utf8_lossy(&out.stdout);
    let dims: Vec<u32> = text
        .trim()
        .split(',')
        .filter_map(|v| v.trim().parse().ok())
        .collect();
    match dims[..] {
        [w, h] if out.status.success() && w > 0 && h > 0 => Ok([w, h]),
        _ => Err(FfmpegError::CannotOpen {
            input: input.to_owned(),
            stderr: String::from_utf8_lossy(&out.stderr).trim().to_owned(),
        }),
    }
}

fn session(input: &str, mode: &CameraMode, sink: &Sink) -> Result<(), FfmpegError> {
    let [w, h] = probe(input, mode)?;
    let mut cmd = Command::new("ffmpeg");
    cmd.args(["-v", "error", "-nostdin"]);
    input_args(&mut cmd, input, mode);
    cmd.args(["-map", "0:v:0", "-f", "rawvideo", "-pix_fmt", "rgba", "-"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let mut child = cmd.spawn().map_err(FfmpegError::Ffmpeg)?;
    let Some(mut out) = child.stdout.take() else {
        let _ = child.kill();
        let _ = child.wait();
        return Err(FfmpegError::NoPipe);
    };
    let len = w as usize * h as usize * 4;
    let result = loop {
        if sink.stopped() {
            break Ok(());
        }
        let mut rgba = vec![0u8; len];
        match out.read_exact(&mut rgba) {
            Ok(()) => sink.deliver(Frame {
                index: 0,
                width_px: w,
                height_px: h,
                rgba,
            }),
            Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => break Ok(()),
            Err(e) => break Err(FfmpegError::Read(e)),
        }
    };
    let _ = child.kill();
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = e.read_to_string(&mut err);
    }
    let _ = child.wait();
    match (result, err.trim()) {
        (Ok(()), "") => Ok(()),
        (Ok(()), e) if !sink.stopped() => Err(FfmpegError::Failed {
            input: input.to_owned(),
            stderr: e.to_owned(),
        }),
        (r, _) => r,
    }
}

/// Start reading a camera (`/dev/videoN`, in `mode`) or a stream URL (`mode` unused).
///
/// # Errors
/// The thread could not start (a missing camera or a dead URL is reported by the source's
/// status and retried).
pub fn open(input: &str, mode: &CameraMode) -> Result<Live, LiveError> {
    let name = input.to_owned();
    let mode = mode.clone();
    let what = if is_device(input) { "camera" } else { "stream" };
    Live::spawn(format!("{what} {input}"), move |sink| {
        session(&name, &mode, sink)
    })
}
