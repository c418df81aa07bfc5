//! The fused frames out: JSON lines (the rows of GEOMETRY.md, "`deskrange fuse`") and the same
//! `vision_msgs/msg/Detection3DArray` the cells send, on `/<fused cell>/detections`, for MCAP and
//! Zenoh.

use serde::Serialize;

use super::hands::FusedHand;
use super::{FusedFrame, FusedObject};
use crate::sinks::ros2::{
    BoundingBox3D, Detection3D, Detection3DArray, F64Array, Header, ObjectHypothesis,
    ObjectHypothesisWithPose, Pose, PoseWithCovariance, Quaternion, Time, WORLD_FRAME_ID, Xyz,
};

/// One fused object of one fused frame, as a JSON line.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FusedRow {
    /// Fused frame number.
    pub frame: u64,
    /// Seconds since the first fused frame.
    pub time_s: f64,
    /// The capture stamp, UTC seconds since the Unix epoch, when the cells' stamps are.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub capture_time_unix_s: Option<f64>,
    /// The fused track's id.
    pub track_id: u64,
    /// The class.
    pub label: String,
    /// Always `ok` (only fused objects are written).
    pub status: &'static str,
    /// The fused point, World (or robot) metres.
    pub point_in_world_m: [f64; 3],
    /// Its covariance, row-major, m².
    pub covariance_world_m2: [f64; 9],
    /// The cells that saw it in this frame.
    pub cells: Vec<String>,
    /// A hand's (label `hand`): what it does (`hand_open`, `hand_closed`, `holding`,
    /// `handover_ready`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub activity: Option<&'static str>,
    /// A hand's: the fused object it holds.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub holding_track_id: Option<u64>,
}

/// Stamps after 2001 are taken as Unix times (a cell's capture clock); earlier ones are a
/// recording's frame clock (frame / rate) and give no `capture_time_unix_s`.
const UNIX_AFTER_S: f64 = 1.0e9;

/// The rows of one fused frame; `first_stamp_s` is the first fused frame's stamp.
pub fn rows(frame: &FusedFrame, first_stamp_s: f64) -> Vec<FusedRow> {
    frame
        .objects
        .iter()
        .map(|o| row(frame.frame, frame.stamp_s, first_stamp_s, o))
        .collect()
}

/// The rows of one fused hands frame (label `hand`, with `activity` and `holding_track_id`).
pub fn hand_rows(frame: &FusedFrame, hands: &[FusedHand], first_stamp_s: f64) -> Vec<FusedRow> {
    hands
        .iter()
        .map(|h| FusedRow {
            activity: Some(h.activity.class_id()),
            holding_track_id: h.holding_track_id,
            ..row(frame.frame, frame.stamp_s, first_stamp_s, &h.hand)
        })
        .collect()
}

fn row(frame: u64, stamp_s: f64, first_stamp_s: f64, o: &FusedObject) -> FusedRow {
    let c = o.position.covariance_m2;
    FusedRow {
        frame,
        time_s: stamp_s - first_stamp_s,
        capture_time_unix_s: (stamp_s > UNIX_AFTER_S).then_some(stamp_s),
        track_id: o.track_id,
        label: o.label.clone(),
        status: "ok",
        point_in_world_m: o.position.mean_m,
        covariance_world_m2: [
            c[0][0], c[0][1], c[0][2], c[1][0], c[1][1], c[1][2], c[2][0], c[2][1], c[2][2],
        ],
        cells: o.cells.clone(),
        activity: None,
        holding_track_id: None,
    }
}

fn detection(header: &Header, o: &FusedObject) -> Detection3D {
    let pose = Pose {
        position: o.position.mean_m.into(),
        orientation: Quaternion::default(),
    };
    let c = o.position.covariance_m2;
    // Row-major 6×6: the position's 3×3 top left, −1 (unknown) on the rotation's diagonal.
    let mut covariance = [0.0; 36];
    for (r, row6) in covariance.chunks_exact_mut(6).enumerate() {
        match c.get(r) {
            Some(row3) => row6.iter_mut().zip(row3).for_each(|(a, b)| *a = *b),
            None => {
                if let Some(d) = row6.get_mut(r) {
                    *d = -1.0;
                }
            }
        }
    }
    Detection3D {
        header: header.clone(),
        results: vec![ObjectHypothesisWithPose {
            hypothesis: ObjectHypothesis {
                class_id: o.label.clone(),
                score: 1.0,
            },
            pose: PoseWithCovariance {
                pose,
                covariance: F64Array(covariance),
            },
        }],
        bbox: BoundingBox3D {
            center: pose,
            size: Xyz::default(),
        },
        id: o.track_id.to_string(),
    }
}

/// The fused hands as the cells' `/<cell>/hands`: per hand its class (what it does) and the fused
/// point, and while holding a second result `track:<fused object id>`.
pub fn hands_array(
    frame: &FusedFrame,
    hands: &[FusedHand],
    frame_id: Option<&str>,
) -> Detection3DArray {
    let header = Header {
        stamp: Time::from_unix_s(frame.stamp_s),
        frame_id: frame_id.unwrap_or(WORLD_FRAME_ID).to_owned(),
    };
    Detection3DArray {
        detections: hands
            .iter()
            .map(|h| {
                let mut d = detection(&header, &h.hand);
                if let Some(first) = d.results.first_mut() {
                    first.hypothesis.class_id = h.activity.class_id().to_owned();
                }
                if let (Some(held), Some(first)) = (h.holding_track_id, d.results.first().cloned())
                {
                    d.results.push(ObjectHypothesisWithPose {
                        hypothesis: ObjectHypothesis {
                            class_id: format!("track:{held}"),
                            score: 1.0,
                        },
                        pose: first.pose,
                    });
                }
                d
            })
            .collect(),
        header,
    }
}

/// A fused frame as the cells' message: `frame_id` `frame_id` (the shared world's, or the
/// robot's), the fused covariance in the pose's top-left block, −1 on the rotation diagonal.
pub fn detections_array(frame: &FusedFrame, frame_id: Option<&str>) -> Detection3DArray {
    let header = Header {
        stamp: Time::from_unix_s(frame.stamp_s),
        frame_id: frame_id.unwrap_or(WORLD_FRAME_ID).to_owned(),
    };
    Detection3DArray {
        detections: frame
            .objects
            .iter()
            .map(|o| detection(&header, o))
            .collect(),
        header,
    }
}

#[cfg(test)]
mod tests {
    use super::super::{Gaussian, mcap_in::decode_detections};
    use super::*;
    use crate::sinks::ros2::RosMessage as _;

    #[test]
    fn a_fused_frame_round_trips_through_cdr_and_writes_its_rows() {
        let frame = FusedFrame {
            frame: 3,
            stamp_s: 1.7e9 + 0.25,
            cells: vec!["a".into(), "b".into()],
            objects: vec![FusedObject {
                track_id: 9,
                label: "cup".into(),
                position: Gaussian {
                    mean_m: [0.1, -0.2, 0.05],
                    covariance_m2: [[4e-4, 1e-5, 0.0], [1e-5, 2e-4, 0.0], [0.0, 0.0, 1e-4]],
                },
                cells: vec!["a".into(), "b".into()],
            }],
        };
        let bytes = detections_array(&frame, None).to_cdr().unwrap();
        let back = decode_detections("fused", &bytes).unwrap();
        assert!((back.stamp_s - frame.stamp_s).abs() < 1e-6);
        assert_eq!(back.observations.len(), 1);
        let o = &back.observations[0];
        assert_eq!((o.cell_track_id.as_str(), o.label.as_str()), ("9", "cup"));
        assert_eq!(o.position, frame.objects[0].position);
        let r = rows(&frame, 1.7e9);
        assert_eq!(r.len(), 1);
        assert!((r[0].time_s - 0.25).abs() < 1e-6);
        assert_eq!(r[0].capture_time_unix_s, Some(frame.stamp_s));
        assert!((r[0].covariance_world_m2[1] - 1e-5).abs() < 1e-20);
        let line = serde_json::to_string(&r[0]).unwrap();
        for field in [
            "\"frame\":3",
            "\"track_id\":9",
            "\"status\":\"ok\"",
            "point_in_world_m",
            "covariance_world_m2",
            "\"cells\":[\"a\",\"b\"]",
        ] {
            assert!(line.contains(field), "{field} in {line}");
        }
    }
}
