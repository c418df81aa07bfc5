//! A frame's JPEG made off the pipeline's thread, for the outputs that send frames as
//! `sensor_msgs/msg/CompressedImage` while the pipeline goes on: one frame in hand and one
//! waiting at most; a frame offered while both are taken is skipped and counted (a viewer wants
//! the newest frame, not a queue), and the robot's messages never wait for an encoder.

use std::sync::Arc;
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};

use crate::sinks::ros2::CompressedImage;
use crate::source::Frame;

/// What the worker gives back: the message, or why the frame did not encode.
pub type Encoded = Result<CompressedImage, image::ImageError>;

/// The encoding thread and its two queues.
#[derive(Debug)]
pub struct JpegWorker {
    frames: Option<SyncSender<(f64, Arc<Frame>)>>,
    encoded: Receiver<Encoded>,
    thread: Option<std::thread::JoinHandle<()>>,
    skipped: u64,
}

impl JpegWorker {
    /// Start the thread (named `name`); the images are in camera frame `frame_id`.
    ///
    /// # Errors
    /// The thread could not be started.
    pub fn start(name: &str, frame_id: &str) -> std::io::Result<Self> {
        let frame_id = frame_id.to_owned();
        let (frames, inbox) = sync_channel::<(f64, Arc<Frame>)>(1);
        // Two frames at most are ever in flight, so the worker never blocks on this one.
        let (outbox, encoded) = sync_channel::<Encoded>(4);
        let thread = std::thread::Builder::new()
            .name(name.to_owned())
            .spawn(move || {
                for (stamp_s, frame) in inbox {
                    if outbox
                        .send(CompressedImage::jpeg(stamp_s, &frame_id, &frame))
                        .is_err()
                    {
                        return;
                    }
                }
            })?;
        Ok(Self {
            frames: Some(frames),
            encoded,
            thread: Some(thread),
            skipped: 0,
        })
    }

    /// Hand `frame` (captured at `stamp_s`) over; `false`, and counted, when the worker is still
    /// busy with the frames before it.
    pub fn offer(&mut self, stamp_s: f64, frame: &Arc<Frame>) -> bool {
        let sent = self.frames.as_ref().is_some_and(|tx| {
            match tx.try_send((stamp_s, Arc::clone(frame))) {
                Ok(()) => true,
                Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => false,
            }
        });
        self.skipped += u64::from(!sent);
        sent
    }

    /// The frames encoded since the last call.
    pub fn ready(&self) -> Vec<Encoded> {
        self.encoded.try_iter().collect()
    }

    /// Frames skipped so far (the worker was busy).
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// Stop after the frames already handed over; those not taken yet.
    pub fn finish(&mut self) -> Vec<Encoded> {
        self.frames = None;
        let rest: Vec<Encoded> = self.encoded.iter().collect();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        rest
    }
}

impl Drop for JpegWorker {
    fn drop(&mut self) {
        let _ = self.finish();
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    fn frame(shade: u8) -> Arc<Frame> {
        let pixels = image::RgbImage::from_pixel(32, 24, image::Rgb([shade, 40, 200]));
        Arc::new(Frame::from_image(
            0,
            &image::DynamicImage::ImageRgb8(pixels),
        ))
    }

    /// Every frame offered is either encoded (in order, with its stamp) or counted as skipped;
    /// `finish` gives back the ones still on their way.
    #[test]
    fn every_frame_is_encoded_in_order_or_counted_as_skipped() {
        let mut w = JpegWorker::start("jpeg-test", "cam_t").unwrap();
        let mut encoded = Vec::new();
        let mut offered = 0;
        for k in 0..50u8 {
            offered += usize::from(w.offer(f64::from(k), &frame(k * 5)));
            encoded.extend(w.ready());
        }
        encoded.extend(w.finish());
        assert_eq!(encoded.len(), offered);
        assert_eq!(offered as u64 + w.skipped(), 50);
        assert!(offered >= 1);
        let stamps: Vec<i32> = encoded
            .iter()
            .map(|e| e.as_ref().unwrap().header.stamp.sec)
            .collect();
        assert!(stamps.windows(2).all(|p| p[0] < p[1]), "{stamps:?}");
        for e in &encoded {
            let m = e.as_ref().unwrap();
            assert_eq!(m.format, "jpeg");
            assert_eq!(m.header.frame_id, "cam_t");
            let shade = u8::try_from(m.header.stamp.sec).unwrap() * 5;
            let px = image::load_from_memory(&m.data).unwrap().to_rgb8();
            assert_eq!(px.dimensions(), (32, 24));
            assert!(px.get_pixel(10, 10)[0].abs_diff(shade) < 8);
        }
        // After finish, nothing more is taken.
        assert!(!w.offer(99.0, &frame(0)));
    }
}
