//! End-to-end tests through the real `deskrange` binary.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::float_cmp,
    clippy::needless_range_loop
)]

use crate::common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use common::rel;
use serde_json::Value;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_deskrange"))
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().unwrap()
}

fn ok(args: &[&str]) -> String {
    let out = run(args);
    assert!(
        out.status.success(),
        "{args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn fails(args: &[&str]) -> String {
    let out = run(args);
    assert!(!out.status.success(), "{args:?} should fail");
    String::from_utf8(out.stderr).unwrap()
}

fn vectors(case: &str) -> PathBuf {
    common::vectors_dir().join(case)
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn lines(text: &str) -> Vec<Value> {
    text.lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn assert_no_non_finite(text: &str) {
    for bad in ["NaN", "nan", "inf", "null"] {
        assert!(!text.contains(bad), "output contains {bad}: {text}");
    }
}

#[test]
fn solve_matches_the_worked_vectors_on_stdout_and_in_a_file() {
    let dir = tempfile::tempdir().unwrap();
    for (case, tolerance) in [("case1", 1e-9), ("case2", 1e-9), ("case3", 3e-3)] {
        let v = vectors(case);
        let profile = v.join("profile.toml");
        let dets = v.join("detections.jsonl");
        let stdout = ok(&["solve", "--profile", s(&profile), "--detections", s(&dets)]);
        let out_file = dir.path().join(format!("{case}.jsonl"));
        ok(&[
            "solve",
            "--profile",
            s(&profile),
            "--detections",
            s(&dets),
            "--output",
            s(&out_file),
        ]);
        let from_file = std::fs::read_to_string(&out_file).unwrap();
        assert_eq!(stdout, from_file);
        assert_no_non_finite(&stdout);
        let truth = lines(&std::fs::read_to_string(v.join("truth.jsonl")).unwrap());
        let results = lines(&stdout);
        assert_eq!(results.len(), truth.len());
        for (r, t) in results.iter().zip(&truth) {
            assert_eq!(r["status"], "ok");
            assert_eq!(r["frame"], t["frame"]);
            assert_eq!(r["track_id"], t["track_id"]);
            assert_eq!(r["support"], t["support"], "{case}");
            let d = t["depth_m"].as_f64().unwrap();
            assert!(
                rel(r["depth_m"].as_f64().unwrap(), d) < tolerance,
                "{case}: {r} vs {t}"
            );
            for key in ["point_in_camera_m", "point_in_world_m"] {
                for i in 0..3 {
                    let got = r[key][i].as_f64().unwrap();
                    let want = t[key][i].as_f64().unwrap();
                    assert!(
                        (got - want).abs() < 2.0 * tolerance * d.max(1.0),
                        "{case} {key}: {got} vs {want}"
                    );
                }
            }
            let sigma = r["sigma_depth_m"].as_f64().unwrap();
            assert!(sigma > 0.0 && sigma < 0.2 * d, "{case}: sigma {sigma}");
            let range = r["range_m"].as_f64().unwrap();
            assert!(range >= d);
        }
    }
}

#[test]
fn solve_reads_stdin() {
    let v = vectors("case1");
    let mut child = bin()
        .args([
            "solve",
            "--profile",
            s(&v.join("profile.toml")),
            "--detections",
            "-",
        ])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    {
        use std::io::Write;
        let mut stdin = child.stdin.take().unwrap();
        stdin
            .write_all(&std::fs::read(v.join("detections.jsonl")).unwrap())
            .unwrap();
    }
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success());
    assert_eq!(lines(&String::from_utf8(out.stdout).unwrap()).len(), 4);
}

#[test]
fn per_detection_errors_are_rows_and_the_run_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let dets = dir.path().join("d.jsonl");
    std::fs::write(
        &dets,
        concat!(
            "{\"frame\": 0, \"time_s\": 0.5, \"detections\": [{\"track_id\": 1, \"label\": \"cup\", \"score\": 0.9, \"bbox_xyxy_px\": [400, -700, 440, -600]}]}\n",
            "\n",
            "{\"frame\": 1, \"detections\": [{\"track_id\": 2, \"bbox_xyxy_px\": [400, 300, 440, 400], \"support\": \"air\"},\n",
        )
        .replace(",\n", "]}\n")
            + "{\"frame\": 2, \"detections\": [{\"track_id\": 3, \"bbox_xyxy_px\": [440, 300, 400, 400]}, {\"bbox_xyxy_px\": [456.27, 213.32, 529.14, 231.38]}]}\n",
    )
    .unwrap();
    let out = run(&[
        "solve",
        "--profile",
        s(&vectors("case1").join("profile.toml")),
        "--detections",
        s(&dets),
    ]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert_no_non_finite(&text);
    let rows = lines(&text);
    assert_eq!(rows.len(), 4);
    assert_eq!(rows[0]["status"], "error");
    assert!(
        rows[0]["error"]
            .as_str()
            .unwrap()
            .contains("above the table horizon"),
        "{}",
        rows[0]
    );
    assert_eq!(rows[0]["time_s"], 0.5);
    assert_eq!(rows[0]["label"], "cup");
    assert_eq!(rows[0]["score"], 0.9);
    assert!(rows[0].get("depth_m").is_none());
    assert!(
        rows[1]["error"]
            .as_str()
            .unwrap()
            .contains("no desk reference"),
        "{}",
        rows[1]
    );
    assert!(
        rows[2]["error"].as_str().unwrap().contains("x0 < x1"),
        "{}",
        rows[2]
    );
    assert_eq!(rows[3]["status"], "ok");
    assert!(rows[3].get("track_id").is_none());
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert!(
        stderr.contains("4 detections in 3 frames: 1 ok, 3 errors"),
        "{stderr}"
    );
}

#[test]
fn a_malformed_line_stops_the_run_naming_its_number() {
    let dir = tempfile::tempdir().unwrap();
    let profile = vectors("case1").join("profile.toml");
    for (body, line, part) in [
        (
            "{\"frame\": 0, \"detections\": []}\n{\"frame\": 1, \"detections\": [oops]}\n",
            2,
            "expected value",
        ),
        (
            "{\"frame\": 0, \"detections\": []}\n\n{\"frame\": 2}\n",
            3,
            "missing field `detections`",
        ),
        (
            "{\"frame\": 0, \"detections\": [{\"bbox_xyxy_px\": [1, 2, 3]}]}\n",
            1,
            "at detections[0].bbox_xyxy_px",
        ),
        (
            "{\"frame\": 0, \"detections\": [{\"bbox_xyxy_px\": [1, 2, 3, 4], \"support\": \"floor\"}]}\n",
            1,
            "at detections[0].support",
        ),
        ("{\"frame\": -1, \"detections\": []}\n", 1, "frame"),
        (
            "{\"frame\": 0, \"detections\": [{\"bbox_xyxy_px\": [1, 2, 3, 1e999]}]}\n",
            1,
            "number out of range",
        ),
    ] {
        let dets = dir.path().join("bad.jsonl");
        std::fs::write(&dets, body).unwrap();
        let stderr = fails(&["solve", "--profile", s(&profile), "--detections", s(&dets)]);
        assert!(
            stderr.contains(&format!("detections line {line} is malformed")),
            "{stderr}"
        );
        assert!(stderr.contains(part), "{part:?} not in {stderr}");
    }
}

#[test]
fn a_bad_profile_is_refused_naming_the_file_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(vectors("case1").join("profile.toml")).unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(
        &bad,
        text.replace(
            "camera_tilt_deg = 45.10214165661344",
            "camera_tilt_deg = 95.0",
        ),
    )
    .unwrap();
    let dets = vectors("case1").join("detections.jsonl");
    let stderr = fails(&["solve", "--profile", s(&bad), "--detections", s(&dets)]);
    assert!(
        stderr.contains("bad.toml")
            && stderr.contains("workspace.camera_tilt_deg must be in (0°, 90°)")
            && stderr.contains("got 95"),
        "{stderr}"
    );
    let stderr = fails(&["profile", "validate", s(&bad)]);
    assert!(stderr.contains("camera_tilt_deg"), "{stderr}");
    let stderr = fails(&[
        "solve",
        "--profile",
        s(&dir.path().join("absent.toml")),
        "--detections",
        s(&dets),
    ]);
    assert!(stderr.contains("absent.toml"), "{stderr}");
    let stdout = ok(&[
        "profile",
        "validate",
        s(&vectors("case1").join("profile.toml")),
    ]);
    assert!(
        stdout.contains("valid") && stdout.contains("L (Eq. 13)"),
        "{stdout}"
    );
}

const ROS_YAML: &str = "image_width: 640
image_height: 480
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [615.123, 0.0, 322.5, 0.0, 614.9, 241.25, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.101, -0.25, 0.0011, -0.0007, 0.05]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [615.123, 0, 322.5, 0, 0, 614.9, 241.25, 0, 0, 0, 1, 0]
";

const OPENCV_YAML: &str = "%YAML:1.0
---
calibration_time: \"Mon 01 Dec 2026\"
image_width: 1280
image_height: 720
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 9.1234e+02, 0., 6.4e+02, 0., 9.13e+02,
       3.6e+02, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -1.2e-01, 1.3e-02, 1.0e-04, -2.0e-04, 0. ]
";

const ROS2_YAML: &str = "header:
  stamp:
    sec: 0
    nanosec: 0
  frame_id: camera_color_optical_frame
height: 480
width: 640
distortion_model: plumb_bob
d: [0.0, 0.0, 0.0, 0.0, 0.0]
k: [604.0, 0.0, 320.0, 0.0, 604.5, 240.0, 0.0, 0.0, 1.0]
r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
p: [604.0, 0.0, 320.0, 0.0, 0.0, 604.5, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0]
";

fn camera_of(profile: &Path) -> toml::Value {
    let text = std::fs::read_to_string(profile).unwrap();
    let v: toml::Value = toml::from_str(&text).unwrap();
    v["camera"].clone()
}

#[test]
fn intrinsics_import_and_export_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let base = dir.path().join("p.toml");
    std::fs::copy(vectors("case1").join("profile.toml"), &base).unwrap();
    for (name, text, fx, size) in [
        ("ros.yaml", ROS_YAML, 615.123, (640, 480)),
        ("opencv.yml", OPENCV_YAML, 912.34, (1280, 720)),
        ("ros2.yaml", ROS2_YAML, 604.0, (640, 480)),
    ] {
        let src = dir.path().join(name);
        std::fs::write(&src, text).unwrap();
        let target = dir.path().join(format!("{name}.toml"));
        let stderr = String::from_utf8(
            run(&[
                "profile",
                "import-intrinsics",
                s(&src),
                "--profile",
                s(&base),
                "--output",
                s(&target),
            ])
            .stderr,
        )
        .unwrap();
        assert!(stderr.contains("imported"), "{name}: {stderr}");
        let cam = camera_of(&target);
        assert_eq!(cam["fx_px"].as_float().unwrap(), fx, "{name}");
        assert_eq!(cam["width_px"].as_integer().unwrap(), size.0);
        assert_eq!(cam["height_px"].as_integer().unwrap(), size.1);
        // The rest of the profile is kept.
        let text = std::fs::read_to_string(&target).unwrap();
        assert!(
            text.contains("camera_height_m = 0.777992302792851"),
            "{text}"
        );
        // Export in each format and import it back: the same [camera].
        for format in ["ros", "opencv", "json"] {
            let exported = dir.path().join(format!("{name}.{format}"));
            ok(&[
                "profile",
                "export",
                "--profile",
                s(&target),
                "--format",
                format,
                "--output",
                s(&exported),
            ]);
            let again = dir.path().join(format!("{name}.{format}.toml"));
            ok(&[
                "profile",
                "import-intrinsics",
                s(&exported),
                "--profile",
                s(&base),
                "--output",
                s(&again),
            ]);
            assert_eq!(camera_of(&again), cam, "{name} via {format}");
        }
    }
    // Export to stdout, TOML: the profile itself.
    let toml_out = ok(&[
        "profile",
        "export",
        "--profile",
        s(&base),
        "--format",
        "toml",
    ]);
    assert!(toml_out.starts_with("schema = \"deskrange/profile@1\""));
    let ros_out = ok(&[
        "profile",
        "export",
        "--profile",
        s(&base),
        "--format",
        "ros",
    ]);
    assert!(
        ros_out.contains("distortion_model: plumb_bob") && ros_out.contains("projection_matrix:")
    );
    let cv_out = ok(&[
        "profile",
        "export",
        "--profile",
        s(&base),
        "--format",
        "opencv",
    ]);
    assert!(cv_out.starts_with("%YAML:1.0") && cv_out.contains("!!opencv-matrix"));
    // Updating in place (no --output) keeps a valid profile.
    let src = dir.path().join("ros.yaml");
    ok(&[
        "profile",
        "import-intrinsics",
        s(&src),
        "--profile",
        s(&base),
    ]);
    assert_eq!(camera_of(&base)["fx_px"].as_float().unwrap(), 615.123);
}

#[test]
fn intrinsics_import_errors_name_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let base = dir.path().join("p.toml");
    std::fs::copy(vectors("case1").join("profile.toml"), &base).unwrap();
    for (text, part) in [
        (ROS_YAML.replace("plumb_bob", "equidistant"), "equidistant"),
        (
            ROS_YAML.replace("camera_matrix:", "camera_matrx:"),
            "no camera_matrix",
        ),
        (
            ROS_YAML.replace("615.123, 0.0, 322.5", "615.123, 0.0"),
            "camera_matrix says 3×3 but holds 8 numbers",
        ),
        (
            ROS_YAML
                .replace(
                    "data: [0.101, -0.25, 0.0011, -0.0007, 0.05]",
                    "data: [0.101, -0.25, 0.0011]",
                )
                .replace("cols: 5", "cols: 3"),
            "4 or 5 coefficients",
        ),
        (
            ROS_YAML.replace("0.101", "abc"),
            "distortion_coefficients.data[0] must be a finite number",
        ),
        (
            ROS_YAML.replace(
                "  data: [615.123, 0.0, 322.5",
                "  data: [615.123, 2.0, 322.5",
            ),
            "no skew",
        ),
        ("camera_matrix: [\n".to_owned(), "YAML is malformed"),
        (
            "{\"camera\": {\"fx_px\": 1}}".to_owned(),
            "no valid deskrange camera object",
        ),
    ] {
        let src = dir.path().join("bad.yaml");
        std::fs::write(&src, &text).unwrap();
        let stderr = fails(&[
            "profile",
            "import-intrinsics",
            s(&src),
            "--profile",
            s(&base),
        ]);
        assert!(
            stderr.contains(part) && stderr.contains("bad.yaml"),
            "{part:?} not in {stderr}"
        );
    }
    // The failed imports left the profile untouched.
    assert_eq!(
        std::fs::read_to_string(&base).unwrap(),
        std::fs::read_to_string(vectors("case1").join("profile.toml")).unwrap()
    );
    // A profile with no [camera] cannot be exported as intrinsics.
    let text = std::fs::read_to_string(&base).unwrap();
    let start = text.find("[camera]").unwrap();
    let end = text.find("[workspace]").unwrap();
    let no_k = dir.path().join("nok.toml");
    std::fs::write(&no_k, format!("{}{}", &text[..start], &text[end..])).unwrap();
    let stderr = fails(&[
        "profile",
        "export",
        "--profile",
        s(&no_k),
        "--format",
        "ros",
    ]);
    assert!(stderr.contains("no [camera]"), "{stderr}");
}

#[test]
fn synth_then_solve_reproduces_the_truth() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("scene");
    ok(&["synth", "--out", s(&out)]);
    for f in [
        "profile.toml",
        "detections.jsonl",
        "truth.jsonl",
        "frame_0000.png",
        "frame_0011.png",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let results = ok(&[
        "solve",
        "--profile",
        s(&out.join("profile.toml")),
        "--detections",
        s(&out.join("detections.jsonl")),
    ]);
    let truth = lines(&std::fs::read_to_string(out.join("truth.jsonl")).unwrap());
    let results = lines(&results);
    assert_eq!(results.len(), truth.len());
    for (r, t) in results.iter().zip(&truth) {
        assert_eq!(r["support"], t["support"], "{r} vs {t}");
        assert!(
            rel(
                r["depth_m"].as_f64().unwrap(),
                t["depth_m"].as_f64().unwrap()
            ) < 1e-9
        );
    }
    // Noise: reproducible with a seed, and the solution stays close.
    let noisy = dir.path().join("noisy");
    ok(&[
        "synth",
        "--out",
        s(&noisy),
        "--click-noise-px",
        "0.5",
        "--box-noise-px",
        "0.5",
        "--seed",
        "7",
        "--hints",
        "--no-images",
    ]);
    assert!(!noisy.join("frame_0000.png").exists());
    let dets = std::fs::read_to_string(noisy.join("detections.jsonl")).unwrap();
    assert!(dets.contains("\"support\":\"air\""));
    let noisy2 = dir.path().join("noisy2");
    ok(&[
        "synth",
        "--out",
        s(&noisy2),
        "--click-noise-px",
        "0.5",
        "--box-noise-px",
        "0.5",
        "--seed",
        "7",
        "--hints",
        "--no-images",
    ]);
    assert_eq!(
        dets,
        std::fs::read_to_string(noisy2.join("detections.jsonl")).unwrap()
    );
    let stderr = fails(&["synth", "--out", s(&noisy), "--box-noise-px=-1"]);
    assert!(
        stderr.contains("--box-noise-px must be a finite number >= 0"),
        "{stderr}"
    );
}

#[test]
fn the_demo_runs_and_matches_its_truth() {
    let stdout = ok(&["demo"]);
    assert!(stdout.contains("deskrange demo"), "{stdout}");
    // 48 detections, each within a micrometre of the truth.
    let rows: Vec<&str> = stdout
        .lines()
        .filter(|l| l.contains(" desk ") || l.contains(" air "))
        .collect();
    assert_eq!(rows.len(), 48, "{stdout}");
    for row in rows {
        let err_mm: f64 = row.split_whitespace().nth(7).unwrap().parse().unwrap();
        assert!(err_mm.abs() < 1e-3, "{row}");
    }
}
