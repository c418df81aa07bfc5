//! The Foxglove live output read by a WebSocket client of its own (tungstenite, speaking the
//! `foxglove.sdk.v1` protocol: advertise → subscribe → binary message frames), decoding the
//! detections' CDR with test-local types from the advertised schema's layout: every frame arrives,
//! empty ones included, with the positions the solver gave; the scene carries the table, the
//! camera and one sphere per object; `live --foxglove` serves the same.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::float_cmp
)]

use crate::helpers::root;
use std::net::TcpStream;
use std::time::{Duration, Instant};

use deskrange::pipeline::{FrameOut, Sink as _};
use deskrange::sinks::FoxgloveSink;
use deskrange::sinks::ros2::CellGeometry;
use serde::Deserialize;
use serde_json::Value;
use tungstenite::client::IntoClientRequest as _;
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

// Detection3DArray as its `ros2msg` schema lays it out in CDR (test-local, not the writer's).
#[derive(Debug, Deserialize)]
struct Stamp {
    _sec: i32,
    _nanosec: u32,
}
#[derive(Debug, Deserialize)]
struct Header {
    _stamp: Stamp,
    frame_id: String,
}
#[derive(Debug, Deserialize)]
struct Xyz {
    x: f64,
    y: f64,
    z: f64,
}
#[derive(Debug, Deserialize)]
struct Quat {
    _x: f64,
    _y: f64,
    _z: f64,
    _w: f64,
}
#[derive(Debug, Deserialize)]
struct Pose {
    position: Xyz,
    _orientation: Quat,
}
/// `float64[36]`: 36 doubles, no length.
#[derive(Debug)]
struct Cov;
impl<'de> Deserialize<'de> for Cov {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = Cov;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("36 doubles")
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut s: A) -> Result<Cov, A::Error> {
                for _ in 0..36 {
                    let _: f64 = s
                        .next_element()?
                        .ok_or_else(|| serde::de::Error::custom("short covariance"))?;
                }
                Ok(Cov)
            }
        }
        d.deserialize_tuple(36, V)
    }
}
#[derive(Debug, Deserialize)]
struct Hypothesis {
    class_id: String,
    _score: f64,
}
#[derive(Debug, Deserialize)]
struct HypothesisWithPose {
    _hypothesis: Hypothesis,
    pose: PoseWithCov,
}
#[derive(Debug, Deserialize)]
struct PoseWithCov {
    pose: Pose,
    _covariance: Cov,
}
#[derive(Debug, Deserialize)]
struct Box3 {
    _center: Pose,
    _size: Xyz,
}
#[derive(Debug, Deserialize)]
struct Detection {
    _header: Header,
    results: Vec<HypothesisWithPose>,
    _bbox: Box3,
    _id: String,
}
#[derive(Debug, Deserialize)]
struct DetectionArray {
    header: Header,
    detections: Vec<Detection>,
}

pub(crate) type Client = WebSocket<MaybeTlsStream<TcpStream>>;

pub(crate) fn connect(addr: std::net::SocketAddr) -> Client {
    let mut request = format!("ws://{addr}").into_client_request().unwrap();
    request
        .headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let (ws, _) = tungstenite::connect(request).unwrap();
    if let MaybeTlsStream::Plain(s) = ws.get_ref() {
        s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    }
    ws
}

/// Read until the server has advertised `topics`; their channel ids and schema names.
pub(crate) fn advertised(ws: &mut Client, topics: &[&str]) -> Vec<(u64, String)> {
    let mut seen: Vec<Value> = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let found: Option<Vec<(u64, String)>> = topics
            .iter()
            .map(|t| {
                seen.iter().find(|c| c["topic"] == *t).map(|c| {
                    (
                        c["id"].as_u64().unwrap(),
                        c["schemaName"].as_str().unwrap().to_owned(),
                    )
                })
            })
            .collect();
        if let Some(f) = found {
            return f;
        }
        assert!(
            Instant::now() < deadline,
            "not advertised: {topics:?} in {seen:?}"
        );
        if let Message::Text(t) = ws.read().unwrap() {
            let v: Value = serde_json::from_str(&t).unwrap();
            if v["op"] == "advertise" {
                seen.extend(v["channels"].as_array().unwrap().iter().cloned());
            }
        }
    }
}

/// The next binary message frame: its subscription id and payload.
pub(crate) fn next_message(ws: &mut Client) -> (u32, Vec<u8>) {
    loop {
        if let Message::Binary(b) = ws.read().unwrap() {
            // Opcode 1 (message data), u32 subscription id, u64 log time, the payload.
            if b.first() == Some(&1) {
                let id = u32::from_le_bytes(b[1..5].try_into().unwrap());
                return (id, b[13..].to_vec());
            }
        }
    }
}

/// The demo's frames solved with its profile: each frame's output.
pub(crate) fn demo_frames() -> (CellGeometry, Vec<FrameOut>) {
    let text = std::fs::read_to_string(root().join("assets/demo/profile.toml")).unwrap();
    let cal = deskrange::solver::Profile::from_toml_str(&text)
        .unwrap()
        .validate()
        .unwrap();
    let frames = deskrange::formats::read_frames(std::io::BufReader::new(
        std::fs::File::open(root().join("assets/demo/detections.jsonl")).unwrap(),
    ))
    .unwrap();
    let mut solver = deskrange::solver::Solver::new(cal.clone());
    let outs = frames
        .iter()
        .map(|f| FrameOut {
            record: f.clone(),
            results: deskrange::formats::solve_record(&mut solver, f),
            detect_time: Duration::ZERO,
            latency: None,
            capture_time_unix_s: Some(1_765_000_000.0 + f.frame as f64 / 30.0),
        })
        .collect();
    (CellGeometry::from_calibration(&cal), outs)
}

#[test]
fn a_websocket_client_subscribes_and_decodes_every_frame() {
    let (geometry, mut outs) = demo_frames();
    // One frame with nothing in it: its empty array arrives too.
    let mut empty = outs[0].clone();
    empty.record.frame = 99;
    empty.record.detections.clear();
    empty.results.clear();
    outs.push(empty);
    let mut sink =
        FoxgloveSink::start("127.0.0.1:0".parse().unwrap(), "bench", Some(geometry)).unwrap();
    let mut ws = connect(sink.address());
    let channels = advertised(
        &mut ws,
        &["/bench/detections", "/bench/scene", "/tf_static"],
    );
    assert_eq!(channels[0].1, "vision_msgs/msg/Detection3DArray");
    assert_eq!(channels[1].1, "foxglove.SceneUpdate");
    assert_eq!(channels[2].1, "tf2_msgs/msg/TFMessage");
    let subscribe = serde_json::json!({
        "op": "subscribe",
        "subscriptions": [
            {"id": 1, "channelId": channels[0].0},
            {"id": 2, "channelId": channels[1].0},
        ],
    });
    ws.send(Message::Text(subscribe.to_string().into()))
        .unwrap();
    // The server takes the subscription on its own task: wait until a probe frame arrives.
    let start = Instant::now();
    let probe = outs[0].clone();
    loop {
        sink.frame(&probe, None).unwrap();
        if let Some(MaybeTlsStream::Plain(s)) = Some(ws.get_ref()) {
            s.set_read_timeout(Some(Duration::from_millis(200)))
                .unwrap();
        }
        match ws.read() {
            Ok(Message::Binary(b)) if b.first() == Some(&1) => break,
            _ => assert!(start.elapsed() < Duration::from_secs(10), "no message"),
        }
    }
    if let MaybeTlsStream::Plain(s) = ws.get_ref() {
        s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    }
    // Drain what the probes sent, then the real run.
    std::thread::sleep(Duration::from_millis(300));
    for out in &outs {
        sink.frame(out, None).unwrap();
    }
    let mut arrays = Vec::new();
    let mut scenes = 0;
    let wanted = outs.len();
    let mut got_all_after_probe = false;
    while arrays.len() < wanted + 64 {
        let (sub, payload) = next_message(&mut ws);
        match sub {
            1 => {
                let a: DetectionArray = cdr::deserialize(&payload).unwrap();
                arrays.push(a);
            }
            2 => scenes += 1,
            other => panic!("subscription {other}"),
        }
        // The run's last frame is the empty one.
        if arrays
            .last()
            .is_some_and(|a: &DetectionArray| a.detections.is_empty())
            && arrays.len() >= wanted
        {
            got_all_after_probe = true;
            break;
        }
    }
    assert!(got_all_after_probe, "the empty frame never arrived");
    // The last `wanted` arrays are the run's frames, in order.
    let run = &arrays[arrays.len() - wanted..];
    for (a, out) in run.iter().zip(&outs) {
        assert_eq!(a.header.frame_id, "deskrange_world");
        let points: Vec<[f64; 3]> = out
            .results
            .iter()
            .filter(|r| r.status == deskrange::formats::Status::Ok)
            .filter_map(|r| r.point_in_world_m)
            .collect();
        assert_eq!(
            a.detections.len(),
            points.len(),
            "frame {}",
            out.record.frame
        );
        for (d, p) in a.detections.iter().zip(&points) {
            let got = &d.results[0].pose.pose.position;
            assert!(
                (got.x - p[0]).abs() < 1e-12
                    && (got.y - p[1]).abs() < 1e-12
                    && (got.z - p[2]).abs() < 1e-12,
                "{got:?} vs {p:?}"
            );
            assert!(!d.results[0]._hypothesis.class_id.is_empty());
        }
    }
    assert!(scenes >= wanted - 1, "{scenes} scenes");
    let summary = sink.finish().unwrap().unwrap();
    assert!(summary.contains("frames published"), "{summary}");
}

#[test]
fn the_scene_has_the_table_the_camera_and_each_object() {
    let (geometry, outs) = demo_frames();
    let out = &outs[0];
    let scene = deskrange::sinks::foxglove_sink::scene_update(&geometry, 1.0, &out.results);
    let ids: Vec<&str> = scene.entities.iter().map(|e| e.id.as_str()).collect();
    assert_eq!(ids, ["table", "camera", "objects"]);
    let solved = out
        .results
        .iter()
        .filter(|r| r.status == deskrange::formats::Status::Ok && r.point_in_world_m.is_some())
        .count();
    assert_eq!(scene.entities[2].spheres.len(), solved);
    assert!(solved > 0);
    // The camera's arrow sits at the camera.
    let c = geometry.camera_in_world_m();
    let p = scene.entities[1].arrows[0].pose.unwrap().position.unwrap();
    assert!((p.x - c[0]).abs() < 1e-12 && (p.z - c[2]).abs() < 1e-12);
}

#[test]
fn live_serves_foxglove_on_the_address_given() {
    let dir = tempfile::tempdir().unwrap();
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let demo = |n: &str| root().join("assets/demo").join(n).display().to_string();
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_deskrange"))
        .args([
            "live",
            "--replay",
            &demo(""),
            "--replay-fps",
            "10",
            "--seconds",
            "30",
        ])
        .args(["--profile", &demo("profile.toml"), "--background"])
        .arg(demo("background/empty.png"))
        .args(["--no-hands", "--cell", "bench3", "--foxglove"])
        .arg(format!("127.0.0.1:{port}"))
        .stderr(std::process::Stdio::piped())
        .current_dir(dir.path())
        .spawn()
        .unwrap();
    let addr: std::net::SocketAddr = format!("127.0.0.1:{port}").parse().unwrap();
    let start = Instant::now();
    let mut ws = loop {
        if let Ok(s) = TcpStream::connect(addr) {
            drop(s);
            break connect(addr);
        }
        assert!(start.elapsed() < Duration::from_secs(30), "never listened");
        std::thread::sleep(Duration::from_millis(100));
    };
    let channels = advertised(
        &mut ws,
        &["/bench3/detections", "/bench3/image_raw/compressed"],
    );
    let subscribe = serde_json::json!({
        "op": "subscribe",
        "subscriptions": [{"id": 7, "channelId": channels[1].0}],
    });
    ws.send(Message::Text(subscribe.to_string().into()))
        .unwrap();
    let (sub, payload) = next_message(&mut ws);
    assert_eq!(sub, 7);
    // A CompressedImage: header, "jpeg", then the JPEG's bytes (its SOI marker inside).
    assert!(payload.windows(4).any(|w| w == b"jpeg"));
    assert!(payload.windows(2).any(|w| w == [0xFF, 0xD8]));
    let _ = child.kill();
    let _ = child.wait();
}
