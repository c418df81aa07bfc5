//! Hand tracking by landmarks, MediaPipe Hands' rule: each hand's landmarks in frame *t* give its
//! region in frame *t + 1* ([`HandRoi::from_landmarks`]), where only the landmark model runs; the
//! palm detector runs on the first frame, on a frame where a tracked hand was lost (its presence
//! fell below the threshold), and every [`TrackingOptions::redetect_every`] frames while fewer
//! than [`TrackingOptions::max_hands`] hands are tracked (a new hand may have come in).
//!
//! MediaPipe runs its palm detector on every frame with fewer than `max_num_hands` hands; with
//! one hand in view of a two-hand tracker that is every frame. Here a new or returning hand is
//! found within `redetect_every` frames (3: 0.1 s at 30 fps) at a third of the detector's cost.
//!
//! This module holds the bookkeeping; [`crate::detect::Pipeline`] runs the models.

use super::{Hand, HandRoi};

/// `[palm] tracking`, `redetect_every`, `max_hands`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TrackingOptions {
    /// Track hands by their landmarks (off: the palm detector on every frame).
    pub enabled: bool,
    /// While fewer than `max_hands` are tracked, the palm detector runs every this many frames.
    pub redetect_every: u32,
    /// How many hands may be tracked at once.
    pub max_hands: usize,
}

impl Default for TrackingOptions {
    fn default() -> Self {
        Self {
            enabled: true,
            redetect_every: 3,
            max_hands: 2,
        }
    }
}

/// The tracked hands' regions for the next frame.
#[derive(Debug, Clone, Default)]
pub struct HandTracks {
    options: TrackingOptions,
    rois: Vec<HandRoi>,
    frames_since_palms: u32,
    started: bool,
}

/// Two hands are one when their landmarks lie on average within this share of the larger hand's
/// size (its landmarks' bounding box, longer side) of each other.
const SAME_HAND_SHARE: f64 = 0.3;

/// The longer side of the landmarks' bounding box, pixels.
pub fn hand_size_px(hand: &Hand) -> f64 {
    let [x0, y0, x1, y1] = hand.landmark_bounds_px();
    (x1 - x0).max(y1 - y0)
}

/// Whether `a` and `b` are the same hand: their landmarks a mean `SAME_HAND_SHARE` of a hand
/// size or less apart.
pub fn same_hand(a: &Hand, b: &Hand) -> bool {
    let mean = a
        .landmarks_px
        .iter()
        .zip(&b.landmarks_px)
        .map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1]))
        .sum::<f64>()
        / a.landmarks_px.len() as f64;
    let size = hand_size_px(a).max(hand_size_px(b));
    mean.is_finite() && size > 0.0 && mean <= SAME_HAND_SHARE * size
}

/// `hands` with each hand that is the same as an earlier, more present one left out.
pub fn distinct(mut hands: Vec<Hand>) -> Vec<Hand> {
    hands.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut out: Vec<Hand> = Vec::with_capacity(hands.len());
    for h in hands {
        if !out.iter().any(|o| same_hand(o, &h)) {
            out.push(h);
        }
    }
    out
}

impl HandTracks {
    /// No hands yet.
    pub fn new(options: TrackingOptions) -> Self {
        Self {
            options,
            ..Self::default()
        }
    }

    /// The settings.
    pub fn options(&self) -> &TrackingOptions {
        &self.options
    }

    /// The regions the landmark model should read this frame (none with tracking off).
    pub fn rois(&self) -> &[HandRoi] {
        if self.options.enabled {
            &self.rois
        } else {
            &[]
        }
    }

    /// Whether the palm detector runs this frame, `kept` of the [`Self::rois`] having given a
    /// hand: with tracking off, on the first frame, when a tracked hand was lost, when none is
    /// tracked, and every [`TrackingOptions::redetect_every`] frames while there is room for
    /// another.
    pub fn palms_needed(&self, kept: usize) -> bool {
        let o = &self.options;
        !o.enabled
            || !self.started
            || kept == 0
            || kept < self.rois.len()
            || (kept < o.max_hands && self.frames_since_palms + 1 >= o.redetect_every.max(1))
    }

    /// After a frame: `hands` (tracked and new, [`distinct`]) give the next frame's regions.
    pub fn update(&mut self, hands: &[Hand], palms_ran: bool) {
        self.started = true;
        self.frames_since_palms = if palms_ran {
            0
        } else {
            self.frames_since_palms.saturating_add(1)
        };
        self.rois = hands
            .iter()
            .take(self.options.max_hands.max(1))
            .filter_map(|h| HandRoi::from_landmarks(&h.landmarks_px))
            .collect();
    }

    /// Forget every hand (a new source, a jump in the frames).
    pub fn reset(&mut self) {
        *self = Self::new(self.options);
    }
}

#[cfg(test)]
mod tests {
    use super::super::Handedness;
    use super::*;

    fn hand_at(x: f64, y: f64, size: f64, score: f64) -> Hand {
        let mut landmarks_px = [[x, y]; 21];
        for (i, p) in landmarks_px.iter_mut().enumerate().skip(1) {
            let finger = (i - 1) / 4;
            let joint = (i - 1) % 4;
            *p = [
                x + size * (0.25 * finger as f64 - 0.5),
                y - size * (0.5 + 0.125 * joint as f64),
            ];
        }
        Hand {
            landmarks_px,
            depth_px: [0.0; 21],
            world_landmarks_m: [[0.0; 3]; 21],
            score,
            right_hand_score: 0.9,
            handedness: Handedness::Right,
            grasp_point_px: [x, y - size],
            openness: 2.0,
            open: true,
            roi: HandRoi::from_landmarks(&landmarks_px).unwrap(),
        }
    }

    #[test]
    fn the_palm_detector_runs_first_on_a_loss_and_every_few_frames_with_room() {
        let mut t = HandTracks::new(TrackingOptions::default());
        assert!(t.palms_needed(0), "first frame");
        let one = [hand_at(100.0, 200.0, 80.0, 0.9)];
        t.update(&one, true);
        assert_eq!(t.rois().len(), 1);
        // One hand of two: the detector on every third frame (0, 3, 6, …).
        for frame in 1..3 {
            assert!(!t.palms_needed(1), "frame {frame}");
            t.update(&one, false);
        }
        assert!(t.palms_needed(1), "frame 3");
        t.update(&one, true);
        // The hand lost: at once.
        assert!(t.palms_needed(0));
        // Two hands: never, until one is lost.
        let two = [
            hand_at(100.0, 200.0, 80.0, 0.9),
            hand_at(400.0, 200.0, 80.0, 0.8),
        ];
        t.update(&two, true);
        for _ in 0..10 {
            assert!(!t.palms_needed(2));
            t.update(&two, false);
        }
        assert!(t.palms_needed(1), "one of two lost");
        // Off: always; and no regions.
        let mut off = HandTracks::new(TrackingOptions {
            enabled: false,
            ..TrackingOptions::default()
        });
        off.update(&two, true);
        assert!(off.palms_needed(2) && off.rois().is_empty());
        t.reset();
        assert!(t.palms_needed(0) && t.rois().is_empty());
    }

    #[test]
    fn a_hand_found_twice_is_one_and_the_more_present_is_kept() {
        let a = hand_at(100.0, 200.0, 80.0, 0.7);
        let a_again = hand_at(108.0, 195.0, 84.0, 0.9);
        let b = hand_at(190.0, 200.0, 80.0, 0.8);
        assert!(same_hand(&a, &a_again));
        assert!(!same_hand(&a, &b), "two hands side by side, a hand apart");
        let kept = distinct(vec![a, b.clone(), a_again.clone()]);
        assert_eq!(kept.len(), 2);
        assert_eq!(kept[0], a_again);
        assert_eq!(kept[1], b);
        // At most max_hands regions.
        let mut t = HandTracks::new(TrackingOptions {
            max_hands: 1,
            ..TrackingOptions::default()
        });
        t.update(&kept, true);
        assert_eq!(t.rois().len(), 1);
    }
}
