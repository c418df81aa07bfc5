//! The Zenoh output against a real router and subscribers that share no code with it: a plain
//! Zenoh session decoding the CDR by hand here, and (ignored by default: it needs the
//! `eclipse-zenoh` and `rosbags` Python packages) tools/zenoh_sub.py.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::float_cmp
)]
use std::time::Duration;

use zenoh::Wait as _;
use zenoh_ext::AdvancedSubscriberBuilderExt as _;

use super::super::rmw_zenoh::InvalidName;
use super::*;
use crate::formats::{FrameRecord, ResultRecord, Status};
use crate::sinks::ros2::CAMERA_FRAME_ID;
use crate::solver::{Calibration, Profile};

/// The project's demo profile (camera 0.6 m high, tilted 35°, with intrinsics).
const PROFILE: &str = include_str!("../../../assets/demo/profile.toml");
const CELL: &str = "cell_t";
const FRAMES: u64 = 30;
/// Whole seconds, so that every stamp `T0_S + k/4` is exact in f64 and in ROS time.
const T0_S: f64 = 1_765_000_000.0;

#[test]
fn node_names_are_valid_ros_names() {
    assert_eq!(default_node_name("cell-1"), "deskrange_cell_1");
    assert_eq!(default_node_name("deskrange"), "deskrange_deskrange");
}

#[test]
fn a_cell_name_that_makes_no_topic_is_refused_before_any_session() {
    let config = ZenohConfig::new("n", vec!["tcp/127.0.0.1:1".to_owned()]);
    let err = ZenohSink::open(config, "a b", None).unwrap_err();
    assert!(matches!(
        err,
        ZenohSinkError::Zenoh(ZenohError::InvalidName(InvalidName { what: "topic", .. }))
    ));
}

/// A Zenoh router on a free loopback port, as `rmw_zenohd` is (no multicast scouting).
fn router() -> (zenoh::Session, String) {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"router\"").unwrap();
    c.insert_json5("listen/endpoints", &format!("[\"{endpoint}\"]"))
        .unwrap();
    c.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    (zenoh::open(c).wait().unwrap(), endpoint)
}

/// A plain Zenoh client of the router (no rmw_zenoh code: the subscriber side).
fn client(endpoint: &str) -> zenoh::Session {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"client\"").unwrap();
    c.insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]"))
        .unwrap();
    c.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    zenoh::open(c).wait().unwrap()
}

/// Poll for up to 10 s (not a timing assertion: it fails only if it never happens).
fn wait_for(mut ready: impl FnMut() -> bool) {
    for _ in 0..200 {
        if ready() {
            return;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    panic!("condition not reached in 10 s");
}

fn calibration() -> Calibration {
    Profile::load_str(PROFILE).unwrap().1
}

/// Object `i` of frame `k`: solved at a point that moves with `k` (or, `None`, an error row).
fn row(k: u64, i: u64, point_in_world_m: Option<[f64; 3]>) -> ResultRecord {
    ResultRecord {
        frame: k,
        time_s: None,
        track_id: Some(i),
        label: Some("cup".to_owned()),
        score: Some(0.75),
        status: if point_in_world_m.is_some() {
            Status::Ok
        } else {
            Status::Error
        },
        support: None,
        depth_m: Some(1.2),
        range_m: None,
        point_in_camera_m: Some([0.1, -0.05, 1.2]),
        point_in_world_m,
        sigma_depth_m: Some(0.01),
        object_point_in_world_m: None,
        object_depth_m: None,
        sigma_object_depth_m: None,
        capture_time_unix_s: None,
        filtered_point_in_world_m: None,
        velocity_in_world_m_s: None,
        sigma_filtered_m: None,
        motion_end_in_world_m: None,
        motion_end_time_s: None,
        sigma_motion_end_m: None,
        sigma_motion_end_time_s: None,
        hand: None,
        held_by_track_id: None,
        error: point_in_world_m.is_none().then(|| "no solution".to_owned()),
    }
}

fn point(k: u64, i: u64) -> [f64; 3] {
    [0.5 + 0.001 * k as f64, -0.2 + 0.05 * i as f64, 0.0]
}

/// Frame `k`: `k % 3` solved objects (every third frame an empty array), an error row on
/// every fifth (not sent), captured at `T0_S + k/4` s.
fn frame_out(k: u64) -> FrameOut {
    let mut results: Vec<ResultRecord> = (0..k % 3).map(|i| row(k, i, Some(point(k, i)))).collect();
    if k.is_multiple_of(5) {
        results.push(row(k, 9, None));
    }
    FrameOut {
        record: FrameRecord {
            frame: k,
            time_s: None,
            capture_time_unix_s: None,
            detections: Vec::new(),
        },
        results,
        detect_time: Duration::ZERO,
        latency: None,
        capture_time_unix_s: Some(T0_S + k as f64 * 0.25),
    }
}

/// A CDR reader written from the encoding rules (little-endian, alignment counted from the
/// end of the 4-byte encapsulation header), sharing nothing with the encoder.
struct Cdr<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Cdr<'a> {
    fn new(bytes: &'a [u8]) -> Self {
        assert_eq!(&bytes[..4], &[0, 1, 0, 0], "CDR little-endian header");
        Self { bytes, at: 4 }
    }
    fn take<const N: usize>(&mut self) -> [u8; N] {
        while !(self.at - 4).is_multiple_of(N) {
            self.at += 1;
        }
        let v: [u8; N] = self.bytes[self.at..self.at + N].try_into().unwrap();
        self.at += N;
        v
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn f64(&mut self) -> f64 {
        f64::from_le_bytes(self.take())
    }
    fn f64s<const N: usize>(&mut self) -> [f64; N] {
        std::array::from_fn(|_| self.f64())
    }
    fn string(&mut self) -> String {
        let n = self.u32() as usize;
        let s = &self.bytes[self.at..self.at + n];
        self.at += n;
        assert_eq!(s.last(), Some(&0), "a CDR string ends in NUL");
        String::from_utf8(s[..n - 1].to_vec()).unwrap()
    }
    /// `std_msgs/Header`: (stamp ns, frame_id).
    fn header(&mut self) -> (i64, String) {
        let sec = i32::from_le_bytes(self.take());
        let nanosec = self.u32();
        (
            i64::from(sec) * 1_000_000_000 + i64::from(nanosec),
            self.string(),
        )
    }
    fn end(&self) {
        assert_eq!(self.at, self.bytes.len(), "trailing bytes");
    }
}

/// One decoded `Detection3D`.
struct Detection {
    id: String,
    class_id: String,
    score: f64,
    position: [f64; 3],
    orientation: [f64; 4],
    covariance: [f64; 36],
    bbox: [f64; 10],
}

fn decode_detections(bytes: &[u8]) -> (i64, String, Vec<Detection>) {
    let mut c = Cdr::new(bytes);
    let (stamp_ns, frame_id) = c.header();
    let n = c.u32();
    let detections = (0..n)
        .map(|_| {
            let (inner_stamp_ns, inner_frame) = c.header();
            assert_eq!(
                (inner_stamp_ns, inner_frame.as_str()),
                (stamp_ns, &*frame_id)
            );
            assert_eq!(c.u32(), 1, "one hypothesis");
            let class_id = c.string();
            let score = c.f64();
            let position = c.f64s::<3>();
            let orientation = c.f64s::<4>();
            let covariance = c.f64s::<36>();
            let bbox = c.f64s::<10>();
            let id = c.string();
            Detection {
                id,
                class_id,
                score,
                position,
                orientation,
                covariance,
                bbox,
            }
        })
        .collect();
    c.end();
    (stamp_ns, frame_id, detections)
}

/// The attachment as rmw_zenoh lays it out: (sequence, source timestamp ns, GID).
fn attachment_of(sample: &zenoh::sample::Sample) -> (i64, i64, Vec<u8>) {
    let raw = sample.attachment().expect("an attachment").to_bytes();
    assert_eq!(
        (raw.len(), raw[16]),
        (33, 16),
        "i64, i64, LEB128 16, 16 bytes"
    );
    let seq = i64::from_le_bytes(raw[..8].try_into().unwrap());
    let stamp = i64::from_le_bytes(raw[8..16].try_into().unwrap());
    (seq, stamp, raw[17..].to_vec())
}

/// `/tf_static` as sent: one transform `deskrange_world` → `deskrange_camera_optical` whose
/// translation and rotation are the calibration's world_from_camera.
fn check_tf_static(bytes: &[u8], calibration: &Calibration, stamp_ns: i64) {
    let mut c = Cdr::new(bytes);
    assert_eq!(c.u32(), 1);
    assert_eq!(c.header(), (stamp_ns, WORLD_FRAME_ID.to_owned()));
    assert_eq!(c.string(), CAMERA_FRAME_ID);
    let t = c.f64s::<3>();
    let [x, y, z, w] = c.f64s::<4>();
    c.end();
    let pose = calibration.world_from_camera();
    assert_eq!(t, pose.translation_m);
    let r = [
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
    for (got, want) in r.iter().flatten().zip(pose.rotation.iter().flatten()) {
        assert!((got - want).abs() < 1e-12, "{r:?} vs {:?}", pose.rotation);
    }
}

/// `camera_info` as sent: the calibration's intrinsics, `plumb_bob`.
fn check_camera_info(bytes: &[u8], calibration: &Calibration, stamp_ns: i64) {
    let k = calibration
        .intrinsics()
        .expect("the demo profile has intrinsics");
    let mut c = Cdr::new(bytes);
    assert_eq!(c.header(), (stamp_ns, CAMERA_FRAME_ID.to_owned()));
    assert_eq!((c.u32(), c.u32()), (k.height_px, k.width_px));
    assert_eq!(c.string(), "plumb_bob");
    assert_eq!(c.u32(), 5);
    assert_eq!(c.f64s::<5>(), k.distortion.to_array());
    let (fx, fy, cx, cy) = (k.fx_px, k.fy_px, k.cx_px, k.cy_px);
    assert_eq!(c.f64s::<9>(), [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0]);
    assert_eq!(c.f64s::<9>(), [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    let p = [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0];
    assert_eq!(c.f64s::<12>(), p);
    assert_eq!(
        [c.u32(), c.u32(), c.u32(), c.u32(), c.u32(), c.u32()],
        [0; 6]
    );
    assert_eq!(c.take::<1>(), [0], "do_rectify false");
    c.end();
}

fn liveliness_tokens(session: &zenoh::Session) -> Vec<String> {
    let replies = session.liveliness().get("@ros2_lv/0/**").wait().unwrap();
    let mut keys = Vec::new();
    while let Ok(Some(reply)) = replies.recv_timeout(Duration::from_secs(2)) {
        if let Ok(sample) = reply.result() {
            keys.push(sample.key_expr().as_str().to_owned());
        }
    }
    keys.sort();
    keys
}

/// Through a real router to a plain Zenoh subscriber in another session: every frame's
/// array under rmw_zenoh's key, in order, with its attachment, the values sent (positions,
/// ids, covariances, stamps); the latched topics before the first frame; the node's and
/// publishers' liveliness tokens; a late subscriber querying the publishers' caches as
/// rmw_zenoh's transient-local subscriptions do gets `/tf_static` and `camera_info` again;
/// and after `finish` the tokens are gone.
#[test]
fn a_router_carries_every_topic_to_an_independent_subscriber() {
    let (_router, endpoint) = router();
    let sub = client(&endpoint);
    let fifo = zenoh::handlers::FifoChannel::default;
    let camera_info = sub
        .declare_subscriber(format!("0/{CELL}/camera_info/**"))
        .with(fifo())
        .wait()
        .unwrap();
    let tf_static = sub
        .declare_subscriber("0/tf_static/**")
        .with(fifo())
        .wait()
        .unwrap();
    let detections = sub
        .declare_subscriber(format!("0/{CELL}/detections/**"))
        .with(fifo())
        .wait()
        .unwrap();
    let cal = calibration();
    let geometry = CellGeometry::from_calibration(&cal);
    let config = ZenohConfig::new(&default_node_name(CELL), vec![endpoint.clone()]);
    let mut sink = ZenohSink::open(config, CELL, Some(geometry.clone())).unwrap();
    assert_eq!(
        sink.key_exprs(),
        [
            "0/cell_t/detections/vision_msgs::msg::dds_::Detection3DArray_/\
             RIHS01_793f5eab9595ac1c0da07873cc859db42eae51f0ee76056db8562515d830e018",
            "0/cell_t/camera_info/sensor_msgs::msg::dds_::CameraInfo_/\
             RIHS01_b3dfd68ff46c9d56c80fd3bd4ed22c7a4ddce8c8348f2f59c299e73118e7e275",
            "0/tf_static/tf2_msgs::msg::dds_::TFMessage_/\
             RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
        ]
    );
    wait_for(|| sink.has_subscribers().unwrap());
    for k in 0..FRAMES {
        Sink::frame(&mut sink, &frame_out(k), None).unwrap();
    }
    let first_stamp_ns = 1_765_000_000_000_000_000;
    let timeout = Duration::from_secs(10);
    let info = camera_info
        .recv_timeout(timeout)
        .unwrap()
        .expect("camera_info");
    check_camera_info(&info.payload().to_bytes(), &cal, first_stamp_ns);
    let tf = tf_static.recv_timeout(timeout).unwrap().expect("tf_static");
    check_tf_static(&tf.payload().to_bytes(), &cal, first_stamp_ns);
    let mut gid = None;
    for k in 0..FRAMES {
        let sample = detections.recv_timeout(timeout).unwrap().expect("a frame");
        assert_eq!(sample.key_expr().as_str(), sink.key_exprs()[0]);
        let (seq, _source_ns, this_gid) = attachment_of(&sample);
        assert_eq!(seq, i64::try_from(k).unwrap() + 1, "in order, none lost");
        assert_eq!(gid.get_or_insert(this_gid.clone()), &this_gid);
        let (stamp_ns, frame_id, found) = decode_detections(&sample.payload().to_bytes());
        assert_eq!(
            stamp_ns,
            first_stamp_ns + i64::try_from(k).unwrap() * 250_000_000
        );
        assert_eq!(frame_id, WORLD_FRAME_ID);
        assert_eq!(found.len() as u64, k % 3, "frame {k}: the ok rows only");
        for (i, d) in (0u64..).zip(&found) {
            assert_eq!(
                (d.id.as_str(), d.class_id.as_str()),
                (&*i.to_string(), "cup")
            );
            assert_eq!(d.score, 0.75);
            assert_eq!(d.position, point(k, i));
            assert_eq!(d.orientation, [0.0, 0.0, 0.0, 1.0]);
            assert_eq!(
                d.covariance,
                geometry.covariance(&row(k, i, Some(point(k, i))))
            );
            assert_eq!(
                [d.covariance[21], d.covariance[28], d.covariance[35]],
                [-1.0; 3]
            );
            assert!(d.covariance[0] > 0.0 && d.covariance[7] > 0.0 && d.covariance[14] > 0.0);
            let mut bbox = [0.0; 10];
            bbox[..3].copy_from_slice(&point(k, i));
            bbox[6] = 1.0;
            assert_eq!(d.bbox, bbox, "centre = the pose, size zero");
        }
    }
    assert!(
        detections.try_recv().unwrap().is_none(),
        "one sample per frame"
    );

    let tokens = liveliness_tokens(&sub);
    assert_eq!(tokens.len(), 7, "{tokens:?}");
    assert!(
        tokens[0].ends_with("/NN/%/%/deskrange_cell_t"),
        "{tokens:?}"
    );
    for (token, part) in tokens[1..].iter().zip([
        "/MP/%/%/deskrange_cell_t/%cell_t%detections/vision_msgs::msg::dds_::Detection3DArray_/",
        "/MP/%/%/deskrange_cell_t/%cell_t%camera_info/sensor_msgs::msg::dds_::CameraInfo_/",
        "/MP/%/%/deskrange_cell_t/%tf_static/tf2_msgs::msg::dds_::TFMessage_/",
        "/MP/%/%/deskrange_cell_t/%cell_t%motion_end/geometry_msgs::msg::dds_::PointStamped_/",
        "/MP/%/%/deskrange_cell_t/%cell_t%hands/vision_msgs::msg::dds_::Detection3DArray_/",
        "/MP/%/%/deskrange_cell_t/%cell_t%handover/geometry_msgs::msg::dds_::PointStamped_/",
    ]) {
        assert!(token.contains(part), "{token} lacks {part}");
    }

    // A late joiner, as rmw_zenoh's TRANSIENT_LOCAL subscriptions are: history from the
    // publishers' caches (detect_late_publishers).
    let late = client(&endpoint);
    let history = zenoh_ext::HistoryConfig::default().detect_late_publishers();
    let late_tf = late
        .declare_subscriber("0/tf_static/**")
        .history(history.clone())
        .with(fifo())
        .wait()
        .unwrap();
    let late_info = late
        .declare_subscriber(format!("0/{CELL}/camera_info/**"))
        .history(history)
        .with(fifo())
        .wait()
        .unwrap();
    let tf = late_tf
        .recv_timeout(timeout)
        .unwrap()
        .expect("tf_static from the cache");
    check_tf_static(&tf.payload().to_bytes(), &cal, first_stamp_ns);
    let info = late_info
        .recv_timeout(timeout)
        .unwrap()
        .expect("camera_info, cached");
    check_camera_info(&info.payload().to_bytes(), &cal, first_stamp_ns);

    let line = Sink::finish(&mut sink).unwrap();
    assert_eq!(line.as_deref(), Some("Zenoh /cell_t: 30 frames published"));
    wait_for(|| liveliness_tokens(&sub).is_empty());
}

/// The Python that has `eclipse-zenoh` and `rosbags`: `DESKRANGE_ZENOH_PYTHON`, else the venv
/// .ci/run makes (`~/.cache/deskrange/py/zenoh`).
fn zenoh_python() -> std::path::PathBuf {
    std::env::var_os("DESKRANGE_ZENOH_PYTHON").map_or_else(
        || {
            let home = std::env::var_os("HOME").unwrap_or_default();
            std::path::Path::new(&home).join(".cache/deskrange/py/zenoh/bin/python3")
        },
        std::path::PathBuf::from,
    )
}

/// The same through a real router to tools/zenoh_sub.py, a subscriber in another process and
/// language (eclipse-zenoh, rosbags' CDR decoder with the vision_msgs definitions): it must
/// report every frame in order with the values sent, the latched topics (as a transient-local
/// subscription, through zenoh-ext's advanced subscriber), and the rmw_zenoh tokens.
#[test]
#[ignore = "needs the eclipse-zenoh Python package (.ci/run installs it)"]
fn the_python_subscriber_gets_every_topic() {
    use std::io::BufRead as _;
    let python = zenoh_python();
    assert!(
        python.exists(),
        "{} is missing: python3 -m venv ~/.cache/deskrange/py/zenoh && \
         ~/.cache/deskrange/py/zenoh/bin/pip install eclipse-zenoh==1.10.2 rosbags==0.11.9 \
         (or set DESKRANGE_ZENOH_PYTHON)",
        python.display()
    );
    let (_router, endpoint) = router();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tools/zenoh_sub.py");
    let frames = FRAMES.to_string();
    let mut child = std::process::Command::new(&python)
        .args([script, "--connect", &endpoint, "--cell", CELL])
        .args(["--frames", &frames, "--timeout", "60", "--late"])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    let stdout = child.stdout.take().unwrap();
    let reader = std::thread::spawn(move || {
        for line in std::io::BufReader::new(stdout).lines() {
            let Ok(line) = line else { break };
            let value: serde_json::Value = serde_json::from_str(&line).unwrap();
            if tx.send(value).is_err() {
                break;
            }
        }
    });
    let ready = rx.recv_timeout(Duration::from_secs(60)).unwrap();
    assert_eq!(ready["ready"], true, "{ready}");
    let cal = calibration();
    let config = ZenohConfig::new(&default_node_name(CELL), vec![endpoint]);
    let mut sink =
        ZenohSink::open(config, CELL, Some(CellGeometry::from_calibration(&cal))).unwrap();
    wait_for(|| sink.has_subscribers().unwrap());
    for k in 0..FRAMES {
        Sink::frame(&mut sink, &frame_out(k), None).unwrap();
    }
    let status = child.wait().unwrap();
    reader.join().unwrap();
    let lines: Vec<serde_json::Value> = rx.try_iter().collect();
    Sink::finish(&mut sink).unwrap();
    assert!(status.success(), "zenoh_sub.py: {status}; {lines:?}");

    let first_stamp_ns = 1_765_000_000_000_000_000_i64;
    let rows: Vec<&serde_json::Value> = lines.iter().filter(|v| v["seq"].is_i64()).collect();
    let rows: Vec<&serde_json::Value> = rows.into_iter().filter(|v| v["cell"] == CELL).collect();
    assert_eq!(rows.len() as u64, FRAMES, "{lines:?}");
    for (k, r) in (0u64..).zip(&rows) {
        let k_i = i64::try_from(k).unwrap();
        assert_eq!(r["key"], sink.key_exprs()[0]);
        assert_eq!(r["seq"], k_i + 1);
        assert_eq!(r["stamp_ns"], first_stamp_ns + k_i * 250_000_000);
        assert_eq!(r["frame_id"], WORLD_FRAME_ID);
        let dets = r["detections"].as_array().unwrap();
        assert_eq!(dets.len() as u64, k % 3, "frame {k}");
        for (i, d) in (0u64..).zip(dets) {
            assert_eq!(d["id"], i.to_string());
            assert_eq!(d["class_id"], "cup");
            assert_eq!(d["score"], 0.75);
            let position: Vec<f64> = serde_json::from_value(d["position"].clone()).unwrap();
            assert_eq!(position, point(k, i));
            let cov: Vec<f64> = serde_json::from_value(d["cov_xyz_diag"].clone()).unwrap();
            assert!(cov.iter().all(|v| *v > 0.0), "{cov:?}");
        }
    }
    let info = lines
        .iter()
        .find_map(|v| v.get("camera_info"))
        .expect("camera_info");
    let k = cal.intrinsics().unwrap();
    assert_eq!(info["width"], k.width_px);
    assert_eq!(info["height"], k.height_px);
    assert_eq!(info["distortion_model"], "plumb_bob");
    assert_eq!(info["stamp_ns"], first_stamp_ns);
    assert_eq!(info["frame_id"], CAMERA_FRAME_ID);
    let kk: Vec<f64> = serde_json::from_value(info["k"].clone()).unwrap();
    assert_eq!(
        kk,
        [k.fx_px, 0.0, k.cx_px, 0.0, k.fy_px, k.cy_px, 0.0, 0.0, 1.0]
    );
    let tf = lines
        .iter()
        .find_map(|v| v.get("tf_static"))
        .expect("tf_static");
    let t = &tf["transforms"][0];
    assert_eq!(t["parent"], WORLD_FRAME_ID);
    assert_eq!(t["child"], CAMERA_FRAME_ID);
    assert_eq!(t["stamp_ns"], first_stamp_ns);
    let translation: Vec<f64> = serde_json::from_value(t["translation"].clone()).unwrap();
    assert_eq!(translation, cal.world_from_camera().translation_m);
    let tokens = lines
        .iter()
        .find_map(|v| v.get("liveliness"))
        .expect("the tokens");
    let tokens: Vec<String> = serde_json::from_value(tokens.clone()).unwrap();
    assert!(
        tokens
            .iter()
            .any(|t| t.ends_with("/NN/%/%/deskrange_cell_t")),
        "{tokens:?}"
    );
    assert!(
        tokens
            .iter()
            .any(|t| t.contains("/MP/%/%/deskrange_cell_t/%cell_t%detections/")),
        "{tokens:?}"
    );
}

/// `with_images`: no JPEG is made for a frame nobody subscribes to; once a subscriber is there,
/// each frame's pixels come as a `CompressedImage` (decoded by hand here, the JPEG by the `image`
/// crate) under its rmw_zenoh key, stamped as the frame's results — every frame sent or counted
/// as skipped (the encoder was busy), the last ones sent by `finish`.
#[test]
fn frames_go_out_as_jpegs_only_while_someone_subscribes() {
    let (_router, endpoint) = router();
    let config = ZenohConfig::new(&default_node_name(CELL), vec![endpoint.clone()]);
    let geometry = CellGeometry::from_calibration(&calibration());
    let mut sink = ZenohSink::open(config, CELL, Some(geometry))
        .unwrap()
        .with_images()
        .unwrap();
    let mut pixels = image::RgbImage::new(64, 40);
    for (x, _, p) in pixels.enumerate_pixels_mut() {
        *p = image::Rgb([if x < 32 { 250 } else { 10 }, 60, 120]);
    }
    let frame = Arc::new(Frame::from_image(
        0,
        &image::DynamicImage::ImageRgb8(pixels),
    ));
    for k in 0..3 {
        Sink::frame(&mut sink, &frame_out(k), Some(&frame)).unwrap();
    }
    assert_eq!(
        sink.images_published(),
        (0, 0),
        "no subscriber: nothing encoded"
    );
    let sub = client(&endpoint);
    let images = sub
        .declare_subscriber(format!("0/{CELL}/image_raw/compressed/**"))
        .with(zenoh::handlers::FifoChannel::default())
        .wait()
        .unwrap();
    let handle = sink.image.as_ref().unwrap().0.clone();
    wait_for(|| sink.publisher.has_subscribers(&handle).unwrap());
    for k in 3..8 {
        Sink::frame(&mut sink, &frame_out(k), Some(&frame)).unwrap();
        // A frame without pixels (a detector run on boxes) sends none.
        Sink::frame(&mut sink, &frame_out(k), None).unwrap();
    }
    let summary = Sink::finish(&mut sink).unwrap().unwrap();
    let (sent, skipped) = sink.images_published();
    assert_eq!(sent + skipped, 5, "every frame with pixels sent or counted");
    assert!(sent >= 1);
    assert!(
        summary.ends_with(&format!(
            "13 frames published, {sent} images ({skipped} skipped, the encoder busy)"
        )),
        "{summary}"
    );
    let mut last_stamp_ns = 0;
    for _ in 0..sent {
        let sample = images
            .recv_timeout(Duration::from_secs(10))
            .unwrap()
            .expect("an image");
        assert_eq!(
            sample.key_expr().as_str(),
            "0/cell_t/image_raw/compressed/sensor_msgs::msg::dds_::CompressedImage_/\
             RIHS01_15640771531571185e2efc8a100baf923961a4d15d5569652e6cb6691e8e371a"
        );
        let bytes = sample.payload().to_bytes();
        let mut c = Cdr::new(&bytes);
        let (stamp_ns, frame_id) = c.header();
        // One of frames 3..8's stamps, in order.
        let k = (stamp_ns - 1_765_000_000_000_000_000) / 250_000_000;
        assert!((3..8).contains(&k) && (stamp_ns - 1_765_000_000_000_000_000) % 250_000_000 == 0);
        assert!(stamp_ns > last_stamp_ns);
        last_stamp_ns = stamp_ns;
        assert_eq!(frame_id, CAMERA_FRAME_ID);
        assert_eq!(c.string(), "jpeg");
        let n = c.u32() as usize;
        let jpeg = &bytes[c.at..c.at + n];
        c.at += n;
        c.end();
        let decoded = image::load_from_memory(jpeg).unwrap().to_rgb8();
        assert_eq!(decoded.dimensions(), (64, 40));
        assert!(decoded.get_pixel(8, 20)[0] > 200 && decoded.get_pixel(56, 20)[0] < 60);
    }
    assert!(
        images.try_recv().unwrap().is_none(),
        "one image per frame sent"
    );
}
