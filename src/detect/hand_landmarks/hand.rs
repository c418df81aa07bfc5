//! One hand from the landmark model's outputs: landmarks mapped back to the image, grasp point,
//! open or closed.

use super::{HandOptions, HandRoi, landmark};
use crate::detect::engine::Output;

/// Which hand of the person.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Handedness {
    /// The left hand.
    Left,
    /// The right hand.
    Right,
}

/// One hand's landmarks and what follows from them.
#[derive(Debug, Clone, PartialEq)]
pub struct Hand {
    /// The 21 landmarks ([`landmark`]), image pixels (pixel centres at integers).
    pub landmarks_px: [[f64; 2]; 21],
    /// Each landmark's depth relative to the wrist, image pixels (MediaPipe's z, scaled like x;
    /// negative is nearer the camera). Rough.
    pub depth_px: [f64; 21],
    /// The model's metric 3D landmarks, metres, about the hand's centre, in the image's axes
    /// (x right, y down, z away from the camera).
    pub world_landmarks_m: [[f64; 3]; 21],
    /// Hand presence in the ROI, in `[0, 1]`.
    pub score: f64,
    /// Probability that this is the person's right hand, for a camera image that is not
    /// mirrored (MediaPipe Tasks' reading of the model's handedness output; the legacy
    /// `solutions.hands` labels the same value "Left", as it assumes mirrored selfie images).
    /// Unreliable on a fist.
    pub right_hand_score: f64,
    /// `Right` when [`Self::right_hand_score`] > 0.5.
    pub handedness: Handedness,
    /// Where a held object is: the centroid of the thumb, index and middle fingertips
    /// ([`grasp_point_px`]), image pixels.
    pub grasp_point_px: [f64; 2],
    /// The largest distance from the wrist to the four fingertips (index to little finger, not
    /// the thumb) over the palm size (wrist to the middle finger's base), measured in 3D on
    /// [`Self::world_landmarks_m`] so that a hand pointing at the camera is not foreshortened:
    /// about 2 with a finger stretched out, 0.7–1 in a fist, ~1.5 with the fingers bent at their
    /// middle joints. 0 when the palm size is 0 or not finite.
    pub openness: f64,
    /// [`Self::openness`] ≥ [`HandOptions::open_ratio_min`]: some finger is stretched out.
    pub open: bool,
    /// The crop the landmarks came from.
    pub roi: HandRoi,
}

impl Hand {
    /// As a detections file carries it.
    pub fn to_record(&self) -> crate::formats::HandRecord {
        crate::formats::HandRecord {
            grasp_point_px: self.grasp_point_px,
            open: self.open,
            landmarks_px: self.landmarks_px.to_vec(),
            world_landmarks_m: self.world_landmarks_m.to_vec(),
            openness: Some(self.openness),
            handedness: Some(
                match self.handedness {
                    Handedness::Left => "left",
                    Handedness::Right => "right",
                }
                .to_owned(),
            ),
            presence: Some(self.score),
        }
    }

    /// Its landmarks' bounding box `[x0, y0, x1, y1]`, pixels.
    pub fn landmark_bounds_px(&self) -> [f64; 4] {
        super::roi::bounds_px(self.landmarks_px.iter().copied())
    }

    /// How many of its landmarks lie in `bbox_xyxy_px`.
    pub fn landmarks_in(&self, bbox_xyxy_px: [f64; 4]) -> usize {
        let b = bbox_xyxy_px;
        self.landmarks_px
            .iter()
            .filter(|p| p[0] >= b[0] && p[0] <= b[2] && p[1] >= b[1] && p[1] <= b[3])
            .count()
    }
}

/// The hand openness of [`Hand::openness`] from 3D landmarks (any unit).
pub fn openness(landmarks: &[[f64; 3]; 21]) -> f64 {
    let d = |a: &[f64; 3], b: &[f64; 3]| {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    };
    let wrist = &landmarks[landmark::WRIST];
    let palm = d(wrist, &landmarks[landmark::MIDDLE_MCP]);
    if !(palm > 0.0 && palm.is_finite()) {
        return 0.0;
    }
    landmark::FINGERTIPS
        .iter()
        .filter_map(|&i| landmarks.get(i))
        .map(|tip| d(wrist, tip) / palm)
        .fold(0.0, f64::max)
}

/// The model's four outputs for one crop, in the converter's (TFLite's) order: image
/// landmarks (`Identity`, 63 values in input pixels), presence (`Identity_1`), handedness
/// (`Identity_2`), world landmarks (`Identity_3`, 63 values in metres).
pub(super) struct RawOutputs<'a> {
    image: &'a [f32],
    presence: f32,
    right: f32,
    world: &'a [f32],
}

pub(super) fn raw_outputs(outputs: &[Output]) -> Option<RawOutputs<'_>> {
    let of_len = |n: usize| outputs.iter().filter(move |o| o.data.len() == n);
    let (mut triples, mut singles) = (of_len(63), of_len(1));
    let (Some(image), Some(world), None) = (triples.next(), triples.next(), triples.next()) else {
        return None;
    };
    let (Some(presence), Some(right), None) = (singles.next(), singles.next(), singles.next())
    else {
        return None;
    };
    Some(RawOutputs {
        image: &image.data,
        presence: presence.data.first().copied()?,
        right: right.data.first().copied()?,
        world: &world.data,
    })
}

/// A hand from the model's outputs on the crop of `roi` (`input_px` its side in model pixels).
pub(super) fn hand_from_outputs(
    raw: &RawOutputs<'_>,
    roi: &HandRoi,
    input_px: usize,
    options: &HandOptions,
) -> Hand {
    let n = input_px as f64;
    let (sin, cos) = roi.rotation_rad.sin_cos();
    let mut landmarks_px = [[0.0; 2]; 21];
    let mut depth_px = [0.0; 21];
    let mut world_landmarks_m = [[0.0; 3]; 21];
    let xyz = |data: &[f32], i: usize| {
        data.get(3 * i..3 * i + 3).map_or([f64::NAN; 3], |v| {
            [0, 1, 2].map(|k| v.get(k).copied().map_or(f64::NAN, f64::from))
        })
    };
    for (i, ((px, z), world)) in landmarks_px
        .iter_mut()
        .zip(depth_px.iter_mut())
        .zip(world_landmarks_m.iter_mut())
        .enumerate()
    {
        let [x, y, depth] = xyz(raw.image, i);
        *px = roi.to_image([x / n, y / n]);
        *z = depth / n * roi.side_px;
        // The crop is turned by the ROI's rotation; turn the world landmarks back with it.
        let [wx, wy, wz] = xyz(raw.world, i);
        *world = [cos * wx - sin * wy, sin * wx + cos * wy, wz];
    }
    let openness = openness(&world_landmarks_m);
    let right_hand_score = f64::from(raw.right);
    Hand {
        landmarks_px,
        depth_px,
        world_landmarks_m,
        score: f64::from(raw.presence),
        right_hand_score,
        handedness: if right_hand_score > 0.5 {
            Handedness::Right
        } else {
            Handedness::Left
        },
        grasp_point_px: grasp_point_px(&landmarks_px),
        openness,
        open: openness >= options.open_ratio_min,
        roi: *roi,
    }
}

/// The grasp point: the centroid of the thumb, index and middle fingertips. A hand's grip closes
/// round what it holds between those three, so their centroid lies inside the object for a pinch
/// (where it is halfway between thumb and index) as for a hand wrapped round a cup; halfway
/// between the thumb and index tips alone lay on the cup's side, its radius from its axis, on
/// the real handover (docs/accuracy.md: 5.3 cm median from the cup's centre against 4.1 cm).
pub fn grasp_point_px(landmarks_px: &[[f64; 2]; landmark::COUNT]) -> [f64; 2] {
    let tips = [
        landmark::THUMB_TIP,
        landmark::INDEX_TIP,
        landmark::MIDDLE_TIP,
    ];
    let mut sum = [0.0; 2];
    for p in tips.iter().filter_map(|&i| landmarks_px.get(i)) {
        sum[0] += p[0];
        sum[1] += p[1];
    }
    let n = tips.len() as f64;
    [sum[0] / n, sum[1] / n]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn output(name: &str, data: Vec<f32>) -> Output {
        Output {
            name: name.to_owned(),
            shape: vec![1, data.len()],
            data,
        }
    }

    /// A hand as 3D points: wrist at the origin, middle base 1 up, fingertips `tip` up.
    fn hand_3d(tip: f64) -> [[f64; 3]; 21] {
        let mut p = [[0.0; 3]; 21];
        p[landmark::MIDDLE_MCP] = [0.0, -1.0, 0.0];
        for i in landmark::FINGERTIPS {
            p[i] = [0.1, -0.8, 0.2];
        }
        p[landmark::MIDDLE_TIP] = [0.0, -tip, 0.0];
        p
    }

    #[test]
    fn openness_is_the_farthest_fingertip_over_the_palm_size() {
        assert!((openness(&hand_3d(2.0)) - 2.0).abs() < 1e-12);
        let fist = openness(&hand_3d(0.5));
        assert!(
            (fist - (0.01f64 + 0.64 + 0.04).sqrt()).abs() < 1e-12,
            "{fist}"
        );
        // The thumb does not count.
        let mut thumb_out = hand_3d(0.5);
        thumb_out[landmark::THUMB_TIP] = [3.0, 0.0, 0.0];
        assert!((openness(&thumb_out) - fist).abs() < 1e-12);
        assert!(openness(&[[0.0; 3]; 21]).abs() < 1e-12);
    }

    #[test]
    fn outputs_map_back_through_the_roi() {
        // Landmark i at input pixel (i, 2i) of a 224 crop, world landmark i at (i, 0, 0) mm.
        let image: Vec<f32> = (0..21)
            .flat_map(|i| [i as f32, 2.0 * i as f32, 0.0])
            .collect();
        let world: Vec<f32> = (0..21).flat_map(|i| [0.001 * i as f32, 0.0, 0.0]).collect();
        let outputs = vec![
            output("Identity", image),
            output("Identity_1", vec![0.9]),
            output("Identity_2", vec![0.2]),
            output("Identity_3", world),
        ];
        let raw = raw_outputs(&outputs).unwrap();
        let roi = HandRoi {
            center_px: [300.0, 200.0],
            side_px: 448.0,
            rotation_rad: std::f64::consts::FRAC_PI_2,
        };
        let hand = hand_from_outputs(&raw, &roi, 224, &HandOptions::default());
        for (i, p) in hand.landmarks_px.iter().enumerate() {
            // Crop offset (2i − 224, 4i − 224) px, turned a quarter clockwise: (−v, u).
            let (u, v) = (2.0 * i as f64 - 224.0, 4.0 * i as f64 - 224.0);
            assert!((p[0] - (300.0 - v)).abs() < 1e-9 && (p[1] - (200.0 + u)).abs() < 1e-9);
            let w = hand.world_landmarks_m[i];
            assert!(w[0].abs() < 1e-9 && (w[1] - 0.001 * i as f64).abs() < 1e-6);
        }
        let (t, x, m) = (
            hand.landmarks_px[4],
            hand.landmarks_px[8],
            hand.landmarks_px[12],
        );
        for axis in 0..2 {
            let centroid = (t[axis] + x[axis] + m[axis]) / 3.0;
            assert!((hand.grasp_point_px[axis] - centroid).abs() < 1e-9);
        }
        assert!((hand.score - 0.9).abs() < 1e-6 && hand.handedness == Handedness::Left);
        assert!(raw_outputs(&outputs[..3]).is_none());
    }
}
