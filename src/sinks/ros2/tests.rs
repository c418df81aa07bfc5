//! The messages' fields, stamps and encoding against what ROS 2 writes.

#![allow(clippy::unwrap_used, clippy::indexing_slicing, clippy::float_cmp)]
use super::*;
use crate::formats::{ResultRecord, Status};

#[test]
fn motion_ends_are_stamped_at_the_predicted_end() {
    let row = |end: Option<([f64; 3], f64)>, status: Status| ResultRecord {
        frame: 3,
        time_s: Some(10.0),
        track_id: Some(2),
        label: None,
        score: None,
        status,
        support: None,
        depth_m: None,
        range_m: None,
        point_in_camera_m: None,
        point_in_world_m: Some([0.5, 0.0, 0.0]),
        sigma_depth_m: None,
        object_point_in_world_m: None,
        object_depth_m: None,
        sigma_object_depth_m: None,
        capture_time_unix_s: None,
        filtered_point_in_world_m: None,
        velocity_in_world_m_s: None,
        sigma_filtered_m: None,
        motion_end_in_world_m: end.map(|e| e.0),
        motion_end_time_s: end.map(|e| e.1),
        sigma_motion_end_m: None,
        sigma_motion_end_time_s: None,
        hand: None,
        held_by_track_id: None,
        error: None,
    };
    let rows = [
        row(Some(([0.7, 0.1, 0.2], 10.4)), Status::Ok),
        row(None, Status::Ok),
        row(Some(([1.0, 1.0, 1.0], 11.0)), Status::Error),
    ];
    let ends = motion_ends(1_765_000_000.0, WORLD_FRAME_ID, &rows);
    assert_eq!(ends.len(), 1, "only ok rows with a predicted end");
    let e = &ends[0];
    assert_eq!(e.header.frame_id, WORLD_FRAME_ID);
    assert_eq!(
        (e.header.stamp.sec, e.header.stamp.nanosec),
        (1_765_000_000, 400_000_000)
    );
    assert_eq!((e.point.x, e.point.y, e.point.z), (0.7, 0.1, 0.2));
    assert!(PointStamped::schema().contains("MSG: geometry_msgs/Point"));
}

#[test]
fn time_splits_seconds_and_nanoseconds() {
    let t = Time::from_unix_s(1_765_000_000.25);
    assert_eq!((t.sec, t.nanosec), (1_765_000_000, 250_000_000));
    assert_eq!(t.as_unix_ns(), 1_765_000_000_250_000_000);
    assert_eq!(Time::from_unix_s(f64::NAN), Time::default());
    let before = Time::from_unix_s(-0.5);
    assert_eq!((before.sec, before.nanosec), (-1, 500_000_000));
}

/// The byte layout ROS 2 puts on the wire for a Header (CDR rules written out by hand).
#[test]
fn a_header_is_encoded_as_ros2_does() {
    let h = Header {
        stamp: Time { sec: 1, nanosec: 2 },
        frame_id: "ab".to_owned(),
    };
    #[derive(Serialize)]
    struct Wrapper(Header);
    impl RosMessage for Wrapper {
        const TYPE_NAME: &'static str = "std_msgs/msg/Header";
        fn schema() -> String {
            String::new()
        }
    }
    let bytes = Wrapper(h).to_cdr().unwrap();
    assert_eq!(
        bytes,
        [
            0, 1, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 3, 0, 0, 0, b'a', b'b', 0
        ]
    );
}

/// After a string of odd length, a float64 is aligned to 8 bytes of the payload (the
/// encapsulation header not counted).
#[test]
fn doubles_are_aligned_within_the_payload() {
    let h = ObjectHypothesis {
        class_id: "cup".to_owned(),
        score: 0.5,
    };
    #[derive(Serialize)]
    struct Wrapper(ObjectHypothesis);
    impl RosMessage for Wrapper {
        const TYPE_NAME: &'static str = "vision_msgs/msg/ObjectHypothesis";
        fn schema() -> String {
            String::new()
        }
    }
    let bytes = Wrapper(h).to_cdr().unwrap();
    // header 4 | len 4 | "cup\0" 4 | (payload offset 8: aligned) score 8
    assert_eq!(bytes.len(), 4 + 4 + 4 + 8);
    assert_eq!(&bytes[12..], 0.5f64.to_le_bytes());
}

#[test]
fn quaternions_round_trip_rotations() {
    let (s, c) = 0.3f64.sin_cos();
    // About z, then a 180° turn about x (the trace-negative branches).
    for m in [
        [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]],
        [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]],
        [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]],
        [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]],
    ] {
        let q = quaternion_from_rotation(m);
        let (x, y, z, w) = (q.x, q.y, q.z, q.w);
        let back = [
            [
                1.0 - 2.0 * (y * y + z * z),
                2.0 * (x * y - z * w),
                2.0 * (x * z + y * w),
            ],
            [
                2.0 * (x * y + z * w),
                1.0 - 2.0 * (x * x + z * z),
                2.0 * (y * z - x * w),
            ],
            [
                2.0 * (x * z - y * w),
                2.0 * (y * z + x * w),
                1.0 - 2.0 * (x * x + y * y),
            ],
        ];
        for i in 0..3 {
            for j in 0..3 {
                assert!((back[i][j] - m[i][j]).abs() < 1e-12, "{m:?} -> {q:?}");
            }
        }
    }
}

#[test]
fn schemas_name_every_dependency_once() {
    let s = Detection3DArray::schema();
    assert!(s.starts_with("std_msgs/Header header\n"));
    for dep in [
        "MSG: std_msgs/Header\n",
        "MSG: builtin_interfaces/Time\n",
        "MSG: vision_msgs/Detection3D\n",
        "MSG: geometry_msgs/PoseWithCovariance\n",
        "MSG: geometry_msgs/Vector3\n",
    ] {
        assert_eq!(s.matches(dep).count(), 1, "{dep}");
    }
}

/// `[camera] frame_id` names the camera's frame in `/tf_static`, `camera_info` and the images
/// (the default `deskrange_camera_optical` otherwise); a name tf2 would refuse is refused,
/// naming the field.
#[test]
fn the_profile_names_the_cameras_frame() {
    const DEMO: &str = include_str!("../../../assets/demo/profile.toml");
    let (_, demo) = crate::solver::Profile::load_str(DEMO).unwrap();
    let g = CellGeometry::from_calibration(&demo);
    assert_eq!(g.camera_frame_id(), CAMERA_FRAME_ID);
    assert_eq!(camera_frame_of(None), CAMERA_FRAME_ID);
    let named = DEMO.replacen(
        "[camera]\n",
        "[camera]\nframe_id = \"a_camera_optical\"\n",
        1,
    );
    assert_ne!(named, DEMO, "the demo profile has a [camera]");
    let (profile, cal) = crate::solver::Profile::load_str(&named).unwrap();
    let g = CellGeometry::from_calibration(&cal);
    assert_eq!(camera_frame_of(Some(&g)), "a_camera_optical");
    let tf = g.tf_static(1.0);
    assert_eq!(tf.transforms[0].child_frame_id, "a_camera_optical");
    assert_eq!(tf.transforms[0].header.frame_id, WORLD_FRAME_ID);
    assert_eq!(
        g.camera_info(1.0).unwrap().header.frame_id,
        "a_camera_optical"
    );
    // Written back as it was read.
    assert!(
        profile
            .to_toml_string()
            .unwrap()
            .contains("frame_id = \"a_camera_optical\"")
    );
    // New intrinsics (a calibration, an import) keep the name.
    let mut recalibrated = profile.clone();
    let mut camera = profile.camera.clone().unwrap();
    camera.frame_id = None;
    camera.fx_px += 1.0;
    recalibrated.set_camera(camera);
    let kept = recalibrated.camera.unwrap();
    assert_eq!(kept.frame_id.as_deref(), Some("a_camera_optical"));
    assert_eq!(kept.fx_px, profile.camera.as_ref().unwrap().fx_px + 1.0);
    for bad in ["", "a camera", "/a_camera_optical"] {
        let text = DEMO.replacen(
            "[camera]\n",
            &format!("[camera]\nframe_id = \"{bad}\"\n"),
            1,
        );
        let err = crate::solver::Profile::load_str(&text)
            .unwrap_err()
            .to_string();
        assert!(err.contains("camera.frame_id"), "{bad:?}: {err}");
    }
}
