//! Frames as an H.264 video stream (Rerun's `VideoStream`): the system's FFmpeg encodes the RGBA
//! frames with libx264 (`ultrafast`, `zerolatency`, no B-frames, a keyframe with its SPS/PPS
//! every second, an access-unit delimiter before every frame), and each access unit (Annex B, as
//! Rerun wants it) is logged as one sample at its frame's time. A 1280×800 frame is a few kB
//! instead of the ~100 kB of a JPEG, and encoding it costs a fraction of a JPEG's, so a 30 fps
//! run keeps every frame.
//!
//! The encoder runs as a child process: one thread feeds it (this one, the logging thread),
//! another reads its output and splits it into access units; samples that are ready are logged
//! before the next frame, and the rest when the recording finishes.

use super::sdk as rerun;
use std::collections::VecDeque;
use std::io::{Read as _, Write as _};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{Receiver, TryRecvError, channel};
use std::thread::JoinHandle;

use crate::rerun_log::{CAPTURE_TIMELINE, RerunError};
use crate::source::Frame;

/// The entity the frames go to (the 2D view's image, under its boxes).
const IMAGE_ENTITY: &str = "world/camera/image";

/// Whether `ffmpeg` on `PATH` can encode H.264 (libx264).
pub fn h264_available() -> bool {
    Command::new("ffmpeg")
        .args([
            "-hide_banner",
            "-loglevel",
            "error",
            "-h",
            "encoder=libx264",
        ])
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .output()
        .is_ok_and(|o| o.status.success() && String::from_utf8_lossy(&o.stdout).contains("libx264"))
}

/// The timelines of one frame, kept until its sample comes out of the encoder.
#[derive(Debug, Clone, Copy)]
pub(super) struct FrameTimes {
    /// The `frame` timeline.
    pub frame: i64,
    /// The `time` timeline, seconds.
    pub time_s: Option<f64>,
    /// The `capture_time` timeline, UTC seconds since the epoch.
    pub capture_time_unix_s: Option<f64>,
}

impl FrameTimes {
    /// Make these the recording's current times (this thread).
    pub(super) fn set(&self, rec: &rerun::RecordingStream) {
        rec.set_time_sequence("frame", self.frame);
        if let Some(t) = self.time_s.filter(|t| t.is_finite() && *t >= 0.0) {
            rec.set_time("time", std::time::Duration::from_secs_f64(t));
        }
        if let Some(t) = self
            .capture_time_unix_s
            .filter(|t| t.is_finite() && *t > 0.0)
        {
            rec.set_timestamp_secs_since_epoch(CAPTURE_TIMELINE, t);
        }
    }
}

/// An FFmpeg H.264 encoder for frames of one size.
pub(super) struct H264Encoder {
    child: Child,
    stdin: Option<ChildStdin>,
    units: Receiver<Vec<u8>>,
    reader: Option<JoinHandle<()>>,
    size: [u32; 2],
    pending: VecDeque<FrameTimes>,
}

impl std::fmt::Debug for H264Encoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("H264Encoder")
            .field("size", &self.size)
            .field("pending", &self.pending.len())
            .finish_non_exhaustive()
    }
}

/// The start of each access unit: an access-unit delimiter NAL (type 9) after its start code.
fn is_aud_at(data: &[u8], i: usize) -> bool {
    matches!(data.get(i..i + 4), Some([0, 0, 1, nal]) if nal & 0x1F == 9)
}

/// Split an Annex B stream into access units at each delimiter; what follows the last one
/// stays in `buffer` (it may not be complete yet).
pub(super) fn split_access_units(buffer: &mut Vec<u8>) -> Vec<Vec<u8>> {
    let starts: Vec<usize> = (0..buffer.len().saturating_sub(3))
        .filter(|&i| is_aud_at(buffer, i))
        // A four-byte start code (00 00 00 01) belongs to the unit it starts.
        .map(|i| {
            if i > 0 && buffer.get(i - 1) == Some(&0) {
                i - 1
            } else {
                i
            }
        })
        .collect();
    let mut units = Vec::new();
    for w in starts.windows(2) {
        if let [a, b] = *w
            && let Some(unit) = buffer.get(a..b)
        {
            units.push(unit.to_vec());
        }
    }
    if let Some(&last) = starts.last() {
        buffer.drain(..last);
    }
    units
}

impl H264Encoder {
    /// Start FFmpeg for `size` frames at about `fps` (the rate only sets the keyframe spacing and
    /// the rate control; every frame gets its own timestamp in the log).
    ///
    /// # Errors
    /// FFmpeg cannot be started.
    pub(super) fn start(size: [u32; 2], fps: f64) -> Result<Self, RerunError> {
        let fps = if fps.is_finite() && fps > 0.0 {
            fps
        } else {
            30.0
        };
        let gop = (fps.round() as u32).max(1);
        let mut child = Command::new("ffmpeg")
            .args(["-hide_banner", "-loglevel", "error", "-nostdin"])
            .args(["-f", "rawvideo", "-pix_fmt", "rgba", "-s"])
            .arg(format!("{}x{}", size[0], size[1]))
            .args(["-r", &format!("{fps}"), "-i", "pipe:0", "-an"])
            .args([
                "-c:v",
                "libx264",
                "-preset",
                "ultrafast",
                "-tune",
                "zerolatency",
            ])
            .args(["-bf", "0", "-g", &gop.to_string(), "-pix_fmt", "yuv420p"])
            .args(["-x264-params", "aud=1:repeat-headers=1"])
            .args(["-flush_packets", "1", "-f", "h264", "pipe:1"])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .map_err(RerunError::Ffmpeg)?;
        let stdin = child.stdin.take();
        let mut stdout = child
            .stdout
            .take()
            .ok_or(RerunError::Ffmpeg(std::io::Error::other("no stdout pipe")))?;
        let (tx, units) = channel();
        let reader = std::thread::Builder::new()
            .name("rerun-h264".to_owned())
            .spawn(move || {
                let mut buffer = Vec::new();
                let mut chunk = vec![0u8; 1 << 16];
                loop {
                    match stdout.read(&mut chunk) {
                        Ok(0) | Err(_) => break,
                        Ok(n) => {
                            buffer.extend_from_slice(chunk.get(..n).unwrap_or_default());
                            for unit in split_access_units(&mut buffer) {
                                if tx.send(unit).is_err() {
                                    return;
                                }
                            }
                        }
                    }
                }
                if !buffer.is_empty() {
                    let _ = tx.send(buffer);
                }
            })
            .map_err(RerunError::Thread)?;
        Ok(Self {
            child,
            stdin,
            units,
            reader: Some(reader),
            size,
            pending: VecDeque::new(),
        })
    }

    fn log_unit(&mut self, rec: &rerun::RecordingStream, unit: Vec<u8>) -> Result<(), RerunError> {
        let Some(times) = self.pending.pop_front() else {
            // More units than frames: FFmpeg's output cannot be paired; drop it.
            return Ok(());
        };
        times.set(rec);
        rec.log(
            IMAGE_ENTITY,
            &rerun::VideoStream::update_fields().with_sample(unit),
        )?;
        Ok(())
    }

    /// Log the samples that are ready (each at its own frame's times); the caller sets the
    /// current frame's times again afterwards.
    pub(super) fn log_ready(&mut self, rec: &rerun::RecordingStream) -> Result<(), RerunError> {
        loop {
            match self.units.try_recv() {
                Ok(unit) => self.log_unit(rec, unit)?,
                Err(TryRecvError::Empty | TryRecvError::Disconnected) => return Ok(()),
            }
        }
    }

    /// Hand one frame to the encoder.
    ///
    /// # Errors
    /// A frame of another size, or FFmpeg gone.
    pub(super) fn push(&mut self, frame: &Frame, times: FrameTimes) -> Result<(), RerunError> {
        if [frame.width_px, frame.height_px] != self.size {
            return Err(RerunError::VideoSize {
                expected: self.size,
                got: [frame.width_px, frame.height_px],
            });
        }
        let stdin = self.stdin.as_mut().ok_or(RerunError::Closed)?;
        stdin.write_all(&frame.rgba).map_err(RerunError::Ffmpeg)?;
        self.pending.push_back(times);
        Ok(())
    }

    /// Close the input, log every sample still to come, and wait for FFmpeg.
    ///
    /// # Errors
    /// The log refused a sample.
    pub(super) fn finish(mut self, rec: &rerun::RecordingStream) -> Result<(), RerunError> {
        drop(self.stdin.take());
        if let Some(r) = self.reader.take() {
            let _ = r.join();
        }
        while let Ok(unit) = self.units.try_recv() {
            self.log_unit(rec, unit)?;
        }
        let _ = self.child.wait();
        Ok(())
    }
}

impl Drop for H264Encoder {
    fn drop(&mut self) {
        drop(self.stdin.take());
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The static part of the stream, logged once before the first sample.
pub(super) fn log_codec(rec: &rerun::RecordingStream) -> Result<(), RerunError> {
    rec.log_static(
        IMAGE_ENTITY,
        &rerun::VideoStream::new(rerun::components::VideoCodec::H264),
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn access_units_split_at_their_delimiters() {
        let aud4 = [0u8, 0, 0, 1, 0x09, 0xF0];
        let aud3 = [0u8, 0, 1, 0x09, 0xF0];
        let sps = [0u8, 0, 0, 1, 0x67, 1, 2, 3];
        let idr = [0u8, 0, 0, 1, 0x65, 9, 9];
        let p = [0u8, 0, 1, 0x41, 7];
        let mut stream = Vec::new();
        for part in [&aud4[..], &sps, &idr, &aud3, &p, &aud4] {
            stream.extend_from_slice(part);
        }
        let units = split_access_units(&mut stream);
        assert_eq!(units.len(), 2);
        assert_eq!(units[0], [&aud4[..], &sps, &idr].concat());
        assert_eq!(units[1], [&aud3[..], &p].concat());
        // The last delimiter's unit waits for more bytes.
        assert_eq!(stream, aud4);
        // No delimiter yet: nothing splits, nothing is lost.
        let mut partial = vec![0u8, 0, 0, 1, 0x41, 1];
        assert!(split_access_units(&mut partial).is_empty());
        assert_eq!(partial.len(), 6);
    }
}
