//! The messages that need the calibration: detections and hands with their covariance,
//! `camera_info` and `/tf_static`.

use super::messages::{
    BoundingBox3D, CameraInfo, Detection3D, Detection3DArray, F64Array, Header, ObjectHypothesis,
    ObjectHypothesisWithPose, Pose, PoseWithCovariance, Quaternion, RegionOfInterest, TfMessage,
    Time, Transform, TransformStamped, Xyz,
};
use super::{CAMERA_FRAME_ID, WORLD_FRAME_ID, hand_class_id};
use crate::formats::{ResultRecord, Status};
use crate::solver::Calibration;

/// A unit-norm quaternion (x, y, z, w) from a rotation matrix (row-major), Shepperd's method.
pub fn quaternion_from_rotation(m: [[f64; 3]; 3]) -> Quaternion {
    let [[m00, m01, m02], [m10, m11, m12], [m20, m21, m22]] = m;
    let trace = m00 + m11 + m22;
    let (x, y, z, w) = if trace > 0.0 {
        let s = 2.0 * (trace + 1.0).sqrt();
        ((m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, 0.25 * s)
    } else if m00 > m11 && m00 > m22 {
        let s = 2.0 * (1.0 + m00 - m11 - m22).sqrt();
        (0.25 * s, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s)
    } else if m11 > m22 {
        let s = 2.0 * (1.0 + m11 - m00 - m22).sqrt();
        ((m01 + m10) / s, 0.25 * s, (m12 + m21) / s, (m02 - m20) / s)
    } else {
        let s = 2.0 * (1.0 + m22 - m00 - m11).sqrt();
        ((m02 + m20) / s, (m12 + m21) / s, 0.25 * s, (m10 - m01) / s)
    };
    let n = (x * x + y * y + z * z + w * w).sqrt();
    Quaternion {
        x: x / n,
        y: y / n,
        z: z / n,
        w: w / n,
    }
}

/// What the messages need of the calibration: the camera's rotation into the World frame (for
/// the covariance), its pose (for `/tf_static`) and the intrinsics (for `camera_info`).
#[derive(Debug, Clone)]
pub struct CellGeometry {
    world_from_camera_rotation: [[f64; 3]; 3],
    camera_in_world_m: [f64; 3],
    /// fx, fy, cx, cy, width, height, k1 k2 p1 p2 k3 — when the profile has intrinsics.
    camera: Option<([f64; 4], [u32; 2], [f64; 5])>,
    /// One box edge's pixel noise, px (the lateral σ of a point).
    pixel_sigma_px: f64,
    /// The frame the positions are in: `[robot] frame` with a registered robot, else
    /// [`WORLD_FRAME_ID`].
    frame_id: String,
    /// The camera's frame: `[camera] frame_id`, else [`CAMERA_FRAME_ID`].
    camera_frame_id: String,
}

impl CellGeometry {
    /// From a validated calibration.
    pub fn from_calibration(calibration: &Calibration) -> Self {
        let t = calibration.world_from_camera();
        let camera = calibration.intrinsics().map(|k| {
            (
                [k.fx_px, k.fy_px, k.cx_px, k.cy_px],
                [k.width_px, k.height_px],
                k.distortion.to_array(),
            )
        });
        Self {
            world_from_camera_rotation: t.rotation,
            camera_in_world_m: t.translation_m,
            camera,
            pixel_sigma_px: calibration.uncertainty().box_edge_px,
            frame_id: calibration
                .robot()
                .map_or_else(|| WORLD_FRAME_ID.to_owned(), |r| r.frame.clone()),
            camera_frame_id: calibration
                .camera_frame()
                .unwrap_or(CAMERA_FRAME_ID)
                .to_owned(),
        }
    }

    /// The camera's frame (`/tf_static`'s child, `camera_info`'s and the images' `frame_id`):
    /// the profile's `[camera] frame_id`, else `deskrange_camera_optical`.
    pub fn camera_frame_id(&self) -> &str {
        &self.camera_frame_id
    }

    /// The frame the positions are in (`header.frame_id`, the `/tf_static` parent): the
    /// robot's base frame with `[robot]`, else `deskrange_world`.
    pub fn frame_id(&self) -> &str {
        &self.frame_id
    }

    /// The camera's position in the World frame, metres.
    pub fn camera_in_world_m(&self) -> [f64; 3] {
        self.camera_in_world_m
    }

    /// `world_from_camera`'s rotation (rows), the camera's axes in World coordinates as columns.
    pub fn world_from_camera_rotation(&self) -> [[f64; 3]; 3] {
        self.world_from_camera_rotation
    }

    /// `/<cell>/detections`: one frame's results (`ok` rows only, in input order), stamped
    /// `stamp_s` (seconds since the Unix epoch).
    pub fn detections(&self, stamp_s: f64, results: &[ResultRecord]) -> Detection3DArray {
        let header = Header {
            stamp: Time::from_unix_s(stamp_s),
            frame_id: self.frame_id.clone(),
        };
        let detections = results
            .iter()
            .filter(|r| r.status == Status::Ok)
            .filter_map(|r| {
                // With `--smooth`, the filtered point (and its σ) is what the robot should use.
                let p = r.filtered_point_in_world_m.or(r.point_in_world_m)?;
                let pose = Pose {
                    position: p.into(),
                    orientation: Quaternion::default(),
                };
                Some(Detection3D {
                    header: header.clone(),
                    results: vec![ObjectHypothesisWithPose {
                        hypothesis: ObjectHypothesis {
                            class_id: r.label.clone().unwrap_or_default(),
                            score: r.score.unwrap_or(1.0),
                        },
                        pose: PoseWithCovariance {
                            pose,
                            covariance: F64Array(self.covariance(r)),
                        },
                    }],
                    bbox: BoundingBox3D {
                        center: pose,
                        size: Xyz::default(),
                    },
                    id: r.track_id.map(|t| t.to_string()).unwrap_or_default(),
                })
            })
            .collect();
        Detection3DArray { header, detections }
    }

    /// `/<cell>/hands`: one `Detection3D` per hand with landmarks and a grasp point in 3D, in
    /// input order, stamped `stamp_s`. `id` = the hand's track id; `results[0]`: class
    /// [`hand_class_id`] (`hand_open`, `hand_closed`, `holding`, `handover_ready`), score = the
    /// detector's, pose = the grasp point with the hand row's covariance; while holding,
    /// `results[1]`: class `track:<id>` of the held object, score 1, pose = where to take it when
    /// ready, else the grasp point.
    pub fn hands(&self, stamp_s: f64, results: &[ResultRecord]) -> Detection3DArray {
        let header = Header {
            stamp: Time::from_unix_s(stamp_s),
            frame_id: self.frame_id.clone(),
        };
        let pose_at = |p: [f64; 3]| Pose {
            position: p.into(),
            orientation: Quaternion::default(),
        };
        let detections = results
            .iter()
            .filter_map(|r| {
                let h = r.hand.as_ref()?;
                let grasp = pose_at(h.grasp_point_in_world_m?);
                let covariance = F64Array(self.covariance(r));
                let mut hypotheses = vec![ObjectHypothesisWithPose {
                    hypothesis: ObjectHypothesis {
                        class_id: hand_class_id(h).to_owned(),
                        score: r.score.unwrap_or(1.0),
                    },
                    pose: PoseWithCovariance {
                        pose: grasp,
                        covariance,
                    },
                }];
                if let Some(held) = h.holding_track_id {
                    hypotheses.push(ObjectHypothesisWithPose {
                        hypothesis: ObjectHypothesis {
                            class_id: format!("track:{held}"),
                            score: 1.0,
                        },
                        pose: PoseWithCovariance {
                            pose: h.handover_point_in_world_m.map_or(grasp, pose_at),
                            covariance,
                        },
                    });
                }
                Some(Detection3D {
                    header: header.clone(),
                    results: hypotheses,
                    bbox: BoundingBox3D {
                        center: grasp,
                        size: Xyz::default(),
                    },
                    id: r.track_id.map(|t| t.to_string()).unwrap_or_default(),
                })
            })
            .collect();
        Detection3DArray { header, detections }
    }

    /// The 6×6 covariance of a result: the point's 3×3 in the top-left block — σ_depth along
    /// the pixel ray (the distance's uncertainty moves the point along it) and one box edge's
    /// pixel noise across it — and −1 on the rotation diagonal (unknown).
    pub fn covariance(&self, r: &ResultRecord) -> [f64; 36] {
        let mut c = [0.0; 36];
        for k in 3..6 {
            if let Some(v) = c.get_mut(k * 6 + k) {
                *v = -1.0;
            }
        }
        // A filtered point: its σ along its largest axis, on every axis (conservative).
        if let (Some(_), Some(sigma)) = (r.filtered_point_in_world_m, r.sigma_filtered_m) {
            for k in 0..3 {
                if let Some(v) = c.get_mut(k * 6 + k) {
                    *v = sigma * sigma;
                }
            }
            return c;
        }
        let (Some(p_cam), Some(depth), Some(sigma)) =
            (r.point_in_camera_m, r.depth_m, r.sigma_depth_m)
        else {
            return c;
        };
        let fx = self.camera.map_or(1000.0, |(k, _, _)| k[0]);
        let p = crate::solver::uncertainty::point_covariance_in_world_m2(
            p_cam,
            depth,
            sigma,
            &self.world_from_camera_rotation,
            fx,
            self.pixel_sigma_px,
        );
        for (i, row) in p.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                if let Some(slot) = c.get_mut(i * 6 + j) {
                    *slot = *v;
                }
            }
        }
        c
    }

    /// `/<cell>/camera_info` at `stamp_s`, when the profile has intrinsics.
    pub fn camera_info(&self, stamp_s: f64) -> Option<CameraInfo> {
        let ([fx, fy, cx, cy], [w, h], d) = self.camera?;
        Some(CameraInfo {
            header: Header {
                stamp: Time::from_unix_s(stamp_s),
                frame_id: self.camera_frame_id.clone(),
            },
            height: h,
            width: w,
            distortion_model: "plumb_bob".to_owned(),
            d: d.to_vec(),
            k: F64Array([fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0]),
            r: F64Array([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]),
            p: F64Array([fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0]),
            binning_x: 0,
            binning_y: 0,
            roi: RegionOfInterest::default(),
        })
    }

    /// `/tf_static`: `deskrange_world` (or the robot's base frame) → `deskrange_camera_optical`
    /// (or `[camera] frame_id`; world_from_camera: the output frame's).
    pub fn tf_static(&self, stamp_s: f64) -> TfMessage {
        TfMessage {
            transforms: vec![TransformStamped {
                header: Header {
                    stamp: Time::from_unix_s(stamp_s),
                    frame_id: self.frame_id.clone(),
                },
                child_frame_id: self.camera_frame_id.clone(),
                transform: Transform {
                    translation: self.camera_in_world_m.into(),
                    rotation: quaternion_from_rotation(self.world_from_camera_rotation),
                },
            }],
        }
    }
}
