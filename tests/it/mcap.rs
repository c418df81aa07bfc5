//! MCAP recordings read back by an independent reader: the `mcap` Python package with
//! `mcap-ros2-support` (tests/it/read_mcap.py), which decodes every message from the schemas in
//! the file; every position compared with `deskrange solve`'s results.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::float_cmp
)]

use crate::helpers::{demo, root};
use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

/// The Python that has `mcap` and `mcap-ros2-support`: `DESKRANGE_MCAP_PYTHON`, else the venv
/// `.ci/run` makes.
fn python() -> PathBuf {
    let p = std::env::var_os("DESKRANGE_MCAP_PYTHON").map_or_else(
        || {
            PathBuf::from(std::env::var_os("HOME").unwrap_or_default())
                .join(".cache/deskrange/py/mcap/bin/python3")
        },
        PathBuf::from,
    );
    assert!(
        p.is_file(),
        "{} is missing: python3 -m venv ~/.cache/deskrange/py/mcap && ~/.cache/deskrange/py/mcap/bin/pip install mcap mcap-ros2-support (or set DESKRANGE_MCAP_PYTHON)",
        p.display()
    );
    p
}

/// Every message of `file` as the independent reader decodes it, and its summary line.
pub(crate) fn read_back(file: &Path, linear: bool) -> (Vec<Value>, Value) {
    let mut cmd = Command::new(python());
    cmd.arg(root().join("tests/it/read_mcap.py")).arg(file);
    if linear {
        cmd.arg("--no-summary");
    }
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "the reader failed on {}: {}",
        file.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let mut lines: Vec<Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let summary = lines.pop().unwrap()["summary"].clone();
    (lines, summary)
}

#[test]
#[ignore = "needs python3 with mcap and mcap-ros2-support (pip install mcap mcap-ros2-support)"]
fn solve_records_every_frame_as_ros2_messages_an_independent_reader_decodes() {
    let dir = tempfile::tempdir().unwrap();
    let mcap = dir.path().join("demo.mcap");
    let results = dir.path().join("results.jsonl");
    // The demo's 12 frames and a 13th in which nothing was seen.
    let detections = dir.path().join("detections.jsonl");
    let mut text = std::fs::read_to_string(demo("detections.jsonl")).unwrap();
    text.push_str("{\"frame\": 12, \"time_s\": 1.3, \"detections\": []}\n");
    std::fs::write(&detections, text).unwrap();
    crate::helpers::run_ok(
        Command::new(env!("CARGO_BIN_EXE_deskrange"))
            .args(["solve", "--profile", &demo("profile.toml")])
            .arg("--detections")
            .arg(&detections)
            .arg("--output")
            .arg(&results)
            .arg("--mcap")
            .arg(&mcap),
    );
    let (messages, summary) = read_back(&mcap, false);
    assert_eq!(summary["profile"], "ros2");
    assert_eq!(summary["has_summary"], true);
    assert_eq!(
        summary["channels"],
        serde_json::json!([
            "/deskrange/camera_info",
            "/deskrange/detections",
            "/deskrange/handover",
            "/deskrange/hands",
            "/deskrange/motion_end",
            "/tf_static"
        ])
    );
    for m in &messages {
        assert_eq!(m["encoding"], "ros2msg");
        assert_eq!(m["message_encoding"], "cdr");
        assert_eq!(m["log_time"], m["publish_time"]);
    }
    // One array per frame, in order, stamped with the frame's time; the empty frame's array is
    // there and empty (a heartbeat).
    let mut arrays: Vec<&Value> = messages
        .iter()
        .filter(|m| m["topic"] == "/deskrange/detections")
        .collect();
    assert_eq!(arrays.len(), 13);
    let empty = arrays.pop().unwrap();
    assert_eq!(empty["detections"], serde_json::json!([]));
    assert_eq!(empty["log_time"].as_u64(), Some(1_300_000_000));
    let rows: Vec<Value> = crate::helpers::read_jsonl(&results);
    let mut compared = 0;
    for (frame, array) in arrays.iter().enumerate() {
        assert_eq!(array["frame_id"], "deskrange_world");
        let frame_rows: Vec<&Value> = rows
            .iter()
            .filter(|r| r["frame"].as_u64() == Some(frame as u64) && r["status"] == "ok")
            .collect();
        let time_s = frame_rows[0]["time_s"].as_f64().unwrap();
        let want_ns = (time_s * 1e9).round() as u64;
        assert_eq!(
            array["log_time"].as_u64().unwrap(),
            want_ns,
            "frame {frame}"
        );
        let detections = array["detections"].as_array().unwrap();
        assert_eq!(detections.len(), frame_rows.len(), "frame {frame}");
        for (d, r) in detections.iter().zip(&frame_rows) {
            assert_eq!(d["id"], r["track_id"].as_u64().unwrap().to_string());
            assert_eq!(d["class_id"], r["label"]);
            assert_eq!(d["orientation_w"], 1.0);
            let p = r["point_in_world_m"].as_array().unwrap();
            for k in 0..3 {
                assert_eq!(d["position"][k].as_f64(), p[k].as_f64(), "frame {frame}");
                assert_eq!(d["bbox_center"][k].as_f64(), p[k].as_f64());
            }
            // The covariance: the point's 3×3 (symmetric, positive on the diagonal, its
            // largest variance at least σ_depth²) and −1 (unknown) for the rotation.
            let c: Vec<f64> = d["covariance"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            assert_eq!(c.len(), 36);
            let sigma = r["sigma_depth_m"].as_f64().unwrap();
            let trace = c[0] + c[7] + c[14];
            assert!(trace >= sigma * sigma * (1.0 - 1e-9), "{trace} vs {sigma}");
            for i in 0..3 {
                assert!(c[i * 6 + i] > 0.0);
                for j in 0..3 {
                    assert!((c[i * 6 + j] - c[j * 6 + i]).abs() < 1e-15);
                }
            }
            for k in 3..6 {
                assert_eq!(c[k * 6 + k], -1.0);
            }
            compared += 1;
        }
    }
    assert_eq!(
        compared,
        rows.iter().filter(|r| r["status"] == "ok").count()
    );
    assert!(compared >= 40, "{compared}");
    // The camera and its pose, once.
    let info: Vec<&Value> = messages
        .iter()
        .filter(|m| m["topic"] == "/deskrange/camera_info")
        .collect();
    assert_eq!(info.len(), 1);
    assert_eq!(info[0]["distortion_model"], "plumb_bob");
    assert_eq!(info[0]["frame_id"], "deskrange_camera_optical");
    assert_eq!(info[0]["k"][0].as_f64(), Some(900.0));
    let tf: Vec<&Value> = messages
        .iter()
        .filter(|m| m["topic"] == "/tf_static")
        .collect();
    assert_eq!(tf.len(), 1);
    assert_eq!(tf[0]["parent"], "deskrange_world");
    assert_eq!(tf[0]["child"], "deskrange_camera_optical");
    // The demo camera is 0.6 m above the table.
    assert!((tf[0]["translation"][2].as_f64().unwrap() - 0.6).abs() < 1e-9);
    let q: Vec<f64> = (0..4)
        .map(|k| tf[0]["rotation"][k].as_f64().unwrap())
        .collect();
    assert!((q.iter().map(|v| v * v).sum::<f64>() - 1.0).abs() < 1e-12);
}

/// `deskrange live` on the demo replayed as a camera (workspace detector), recording MCAP and
/// results; it runs until signalled.
fn spawn_live(dir: &Path) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_deskrange"))
        .args(["live", "--replay", &demo(""), "--replay-fps", "15"])
        .args(["--profile", &demo("profile.toml")])
        .args(["--backend", "workspace", "--no-hands", "--background"])
        .arg(root().join("assets/demo/background/empty.png"))
        .arg("--mcap")
        .arg(dir.join("live.mcap"))
        .arg("--output")
        .arg(dir.join("results.jsonl"))
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap()
}

/// Wait until the results file has at least `n` frames' lines (four objects each).
fn wait_for_results(dir: &Path, child: &mut std::process::Child, n: usize) {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    loop {
        let lines = std::fs::read_to_string(dir.join("results.jsonl"))
            .map(|t| t.lines().count())
            .unwrap_or(0);
        if lines >= 4 * n {
            return;
        }
        assert!(
            child.try_wait().unwrap().is_none(),
            "deskrange live ended early"
        );
        assert!(
            std::time::Instant::now() < deadline,
            "only {lines} result lines after 120 s"
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
}

fn signal(child: &std::process::Child, name: &str) {
    let ok = Command::new("kill")
        .args([&format!("-{name}"), &child.id().to_string()])
        .status()
        .unwrap();
    assert!(ok.success());
}

#[test]
#[ignore = "needs python3 with mcap and mcap-ros2-support (pip install mcap mcap-ros2-support)"]
fn ctrl_c_and_sigterm_end_a_live_run_with_its_summary_and_finished_files() {
    for name in ["INT", "TERM"] {
        let dir = tempfile::tempdir().unwrap();
        let mut child = spawn_live(dir.path());
        wait_for_results(dir.path(), &mut child, 5);
        signal(&child, name);
        let out = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "SIG{name}: {stderr}");
        assert!(
            stderr.contains("interrupted: finishing the outputs"),
            "{stderr}"
        );
        let processed: u64 = stderr
            .lines()
            .find_map(|l| {
                l.split(" frames processed")
                    .next()
                    .filter(|_| l.contains(" frames processed"))
            })
            .and_then(|n| n.trim().parse().ok())
            .unwrap_or_else(|| panic!("no summary: {stderr}"));
        assert!(processed >= 5, "{stderr}");
        assert!(
            stderr.contains(&format!(": {processed} frames recorded")),
            "{stderr}"
        );
        // The recording is whole: its summary and index, one array per processed frame.
        let (messages, summary) = read_back(&dir.path().join("live.mcap"), false);
        assert_eq!(summary["has_summary"], true, "SIG{name}");
        let arrays = messages
            .iter()
            .filter(|m| m["topic"] == "/deskrange/detections")
            .count();
        assert_eq!(arrays as u64, processed, "SIG{name}");
        // Live stamps are the wall clock (UTC since the epoch) at each frame's capture: within
        // the minutes this test ran, increasing.
        let now_ns = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos() as u64;
        let mut last = 0;
        for m in messages
            .iter()
            .filter(|m| m["topic"] == "/deskrange/detections")
        {
            let t = m["log_time"].as_u64().unwrap();
            assert!(
                t >= last && t <= now_ns && now_ns - t < 600_000_000_000,
                "{t} vs {now_ns}"
            );
            last = t;
        }
        // The results file ends on a whole line.
        let text = std::fs::read_to_string(dir.path().join("results.jsonl")).unwrap();
        assert!(text.ends_with('\n'));
        for line in text.lines() {
            serde_json::from_str::<Value>(line).unwrap();
        }
    }
}

#[test]
#[ignore = "needs python3 with mcap and mcap-ros2-support (pip install mcap mcap-ros2-support)"]
fn a_live_recording_killed_with_sigkill_is_readable_up_to_its_last_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let mut child = spawn_live(dir.path());
    // Past the first chunk (finished at least every second).
    wait_for_results(dir.path(), &mut child, 5);
    std::thread::sleep(std::time::Duration::from_millis(2500));
    signal(&child, "KILL");
    child.wait().unwrap();
    let (messages, summary) = read_back(&dir.path().join("live.mcap"), true);
    assert_eq!(summary["profile"], "ros2");
    let arrays: Vec<&Value> = messages
        .iter()
        .filter(|m| m["topic"] == "/deskrange/detections")
        .collect();
    assert!(!arrays.is_empty(), "{messages:?}");
    // Every message that was read is whole: frames in order, four objects each.
    let mut last = 0;
    for a in &arrays {
        let t = a["log_time"].as_u64().unwrap();
        assert!(t >= last);
        last = t;
        assert_eq!(a["detections"].as_array().unwrap().len(), 4, "{a}");
    }
}

/// `detect` on the demo frames with the demo profile into `dir/detect.mcap` (cell `bench2`).
fn detect_to_mcap(dir: &Path, extra: &[&str]) -> PathBuf {
    let mcap = dir.join("detect.mcap");
    crate::helpers::run_ok(
        Command::new(env!("CARGO_BIN_EXE_deskrange"))
            .args(["detect", "--images", &demo("")])
            .args(["--backend", "workspace", "--no-hands", "--background"])
            .arg(root().join("assets/demo/background/empty.png"))
            .args(["--profile", &demo("profile.toml"), "--frame-rate", "10"])
            .arg("--output")
            .arg(dir.join("dets.jsonl"))
            .arg("--mcap")
            .arg(&mcap)
            .args(["--cell", "bench2"])
            .args(extra),
    );
    mcap
}

#[test]
#[ignore = "needs python3 with mcap and mcap-ros2-support (pip install mcap mcap-ros2-support)"]
fn detect_with_a_profile_records_the_solved_boxes() {
    let dir = tempfile::tempdir().unwrap();
    let mcap = detect_to_mcap(dir.path(), &[]);
    let (messages, summary) = read_back(&mcap, false);
    assert_eq!(
        summary["channels"],
        serde_json::json!([
            "/bench2/camera_info",
            "/bench2/detections",
            "/bench2/handover",
            "/bench2/hands",
            "/bench2/motion_end",
            "/tf_static"
        ])
    );
    let arrays: Vec<&Value> = messages
        .iter()
        .filter(|m| m["topic"] == "/bench2/detections")
        .collect();
    assert_eq!(arrays.len(), 12);
    for (i, a) in arrays.iter().enumerate() {
        // --frame-rate 10: frame i at i/10 s.
        assert_eq!(a["log_time"].as_u64(), Some(i as u64 * 100_000_000));
        let d = a["detections"].as_array().unwrap();
        assert_eq!(d.len(), 4, "frame {i}: {a}");
        for det in d {
            let z = det["position"][2].as_f64().unwrap();
            assert!(z.abs() < 0.5, "frame {i}: {det}");
        }
    }
}

#[test]
#[ignore = "needs python3 with mcap and mcap-ros2-support (pip install mcap mcap-ros2-support)"]
fn mcap_images_records_every_frame_as_a_compressed_jpeg() {
    let dir = tempfile::tempdir().unwrap();
    let mcap = detect_to_mcap(dir.path(), &["--mcap-images"]);
    let (messages, summary) = read_back(&mcap, false);
    assert_eq!(
        summary["channels"],
        serde_json::json!([
            "/bench2/camera_info",
            "/bench2/detections",
            "/bench2/handover",
            "/bench2/hands",
            "/bench2/image_raw/compressed",
            "/bench2/motion_end",
            "/tf_static"
        ])
    );
    let (w, h) = image::image_dimensions(demo("frame_0000.png")).unwrap();
    let images: Vec<&Value> = messages
        .iter()
        .filter(|m| m["topic"] == "/bench2/image_raw/compressed")
        .collect();
    let arrays: Vec<&Value> = messages
        .iter()
        .filter(|m| m["topic"] == "/bench2/detections")
        .collect();
    assert_eq!(images.len(), 12);
    for (i, (img, array)) in images.iter().zip(&arrays).enumerate() {
        assert_eq!(img["schema"], "sensor_msgs/msg/CompressedImage");
        assert_eq!(img["format"], "jpeg");
        assert_eq!(img["frame_id"], "deskrange_camera_optical");
        assert_eq!(img["jpeg_size"], serde_json::json!([w, h]), "frame {i}");
        // Stamped like the frame's detections.
        assert_eq!(img["log_time"], array["log_time"], "frame {i}");
        assert_eq!(img["stamp"], array["stamp"], "frame {i}");
    }
    // The recording without images is the same apart from them.
    let plain_dir = dir.path().join("plain");
    std::fs::create_dir(&plain_dir).unwrap();
    let plain = detect_to_mcap(&plain_dir, &[]);
    let (plain_messages, _) = read_back(&plain, false);
    assert_eq!(plain_messages.len() + 12, messages.len());
}

#[test]
fn mcap_images_is_refused_where_there_are_no_frames() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_deskrange"))
        .args(["solve", "--profile", &demo("profile.toml")])
        .args(["--detections", &demo("detections.jsonl")])
        .arg("--output")
        .arg(dir.path().join("r.jsonl"))
        .arg("--mcap")
        .arg(dir.path().join("s.mcap"))
        .arg("--mcap-images")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--mcap-images") && err.contains("solve"),
        "{err}"
    );
    assert!(!dir.path().join("s.mcap").exists(), "nothing half-written");
    // And it needs --mcap.
    let out = Command::new(env!("CARGO_BIN_EXE_deskrange"))
        .args(["detect", "--images", &demo(""), "--mcap-images"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--mcap"));
}
