//! *Find the tag* on each new frame (*keep finding it*): the AprilTag detector on a worker thread,
//! one frame at a time, the newest frame on screen each time it is free (the UI never waits for
//! it). Each find updates the tag's corners as the sheet's, so the plane, its σ and the table grid
//! follow the tag while a live source runs; a frame without the tag says so and keeps the last
//! corners.

use std::sync::Arc;
use std::sync::mpsc::{Receiver, channel};

use crate::calib::apriltag::{GrayView, TagFamily, TagOptions, detect_tags};
use crate::solver::Intrinsics;
use crate::source::Frame;
use crate::ui::App;

/// A frame on screen: its index and live sequence number.
type Key = (usize, Option<u64>);

/// A tag found: its id, corners (raw pixels, AprilTag's order) and longest side.
#[derive(Debug, Clone, PartialEq)]
pub struct TagSeen {
    /// The tag's id.
    pub id: u32,
    /// Its corners, raw pixels.
    pub corners_px: [[f64; 2]; 4],
    /// Its longest side, pixels.
    pub max_side_px: f64,
}

/// The live finder's state.
#[derive(Debug, Default)]
pub struct TagFinder {
    /// *Keep finding it on each new frame*.
    pub live: bool,
    job: Option<Receiver<(Key, Option<TagSeen>)>>,
    looked_at: Option<Key>,
    /// Frames looked at, and those the tag was found in.
    pub counts: (u64, u64),
}

impl TagFinder {
    /// Whether a frame is being looked at.
    pub fn is_busy(&self) -> bool {
        self.job.is_some()
    }
}

/// The first tag36h11 tag in `frame` (with `lens`, refined on the undistorted corners).
pub fn find_in(frame: &Frame, lens: Option<&Intrinsics>) -> Option<TagSeen> {
    find_all_in(frame, lens).into_iter().next()
}

/// Every tag36h11 tag in `frame`, the detector's order (the best first).
pub fn find_all_in(frame: &Frame, lens: Option<&Intrinsics>) -> Vec<TagSeen> {
    let gray = frame.gray();
    let Ok(view) = GrayView::new(frame.width_px as usize, frame.height_px as usize, &gray) else {
        return Vec::new();
    };
    detect_tags(view, TagFamily::Tag36h11, &TagOptions::default(), lens)
        .iter()
        .map(|t| TagSeen {
            id: t.id,
            corners_px: t.corners_px,
            max_side_px: t.max_side_px,
        })
        .collect()
}

impl App {
    /// Each frame: take the finder's answer, and hand it the frame on screen when it is new.
    pub(super) fn feed_tag_finder(&mut self) {
        let answer = self
            .work
            .tag_finder
            .job
            .as_ref()
            .and_then(|rx| match rx.try_recv() {
                Ok(a) => Some(Some(a)),
                Err(std::sync::mpsc::TryRecvError::Empty) => None,
                Err(std::sync::mpsc::TryRecvError::Disconnected) => Some(None),
            });
        if let Some(answer) = answer {
            self.work.tag_finder.job = None;
            if let Some((key, seen)) = answer {
                self.take_live_tag(key, seen);
            }
        }
        let finder = &self.work.tag_finder;
        if !finder.live || finder.job.is_some() {
            return;
        }
        let (Some(key), Some(frame)) = (self.shown_key(), self.work.playback.shown.clone()) else {
            return;
        };
        if finder.looked_at == Some(key) {
            return;
        }
        let lens = super::accuracy::form_intrinsics(self);
        let (tx, rx) = channel();
        let ctx = self.ctx.clone();
        let started = std::thread::Builder::new()
            .name("deskrange-tag".to_owned())
            .spawn(move || {
                let frame: Arc<Frame> = frame;
                let _ = tx.send((key, find_in(&frame, lens.as_ref())));
                ctx.request_repaint();
            });
        if started.is_ok() {
            self.work.tag_finder.job = Some(rx);
            self.work.tag_finder.looked_at = Some(key);
        }
    }

    fn take_live_tag(&mut self, key: Key, seen: Option<TagSeen>) {
        self.work.tag_finder.counts.0 += 1;
        let frame_text = match key.1 {
            Some(seq) => format!("live frame {seq}"),
            None => format!("frame {}", key.0),
        };
        let message = match seen {
            Some(tag) => {
                self.work.tag_finder.counts.1 += 1;
                match super::accuracy::use_tag(self, &tag) {
                    Ok(m) => Ok(format!("{m} ({frame_text})")),
                    Err(e) => Err(e),
                }
            }
            None => Err(super::accuracy::TagError::NotFoundIn { frame: frame_text }),
        };
        self.work.sheet.tag_message = Some(message);
    }
}
