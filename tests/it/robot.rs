//! `deskrange calibrate robot --touch` end to end: touched points written as the CSV of the file
//! contract give back the robot pose they were made with, the profile gains `[robot]`, and a solve
//! with it reports every point (raw and filtered) in the robot's frame; bad files and degenerate
//! points are refused with the line, the column or the reason.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use std::path::Path;
use std::process::{Command, Output};

use serde_json::Value;

use crate::helpers::{demo, run_ok};
use deskrange::solver::Profile;

const HEADER: &str = "world_x_m,world_y_m,world_z_m,robot_x_m,robot_y_m,robot_z_m";

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_deskrange"))
}

/// A robot base turned by 120° about the table's up axis, 0.42 m ahead and 5 cm below the table
/// top: `robot_from_world`, row-major.
pub(crate) fn pose() -> [f64; 16] {
    let (s, c) = 120f64.to_radians().sin_cos();
    [
        c, -s, 0.0, 0.42, //
        s, c, 0.0, -0.10, //
        0.0, 0.0, 1.0, -0.05, //
        0.0, 0.0, 0.0, 1.0,
    ]
}

pub(crate) fn apply(m: &[f64], p: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| m[4 * i] * p[0] + m[4 * i + 1] * p[1] + m[4 * i + 2] * p[2] + m[4 * i + 3])
}

/// World points an operator might touch: a tag's corners on the table, and two points above it.
pub(crate) const WORLD: [[f64; 3]; 6] = [
    [0.85, 0.05, 0.0],
    [0.85, -0.05, 0.0],
    [0.95, -0.05, 0.0],
    [0.95, 0.05, 0.0],
    [0.70, 0.20, 0.12],
    [1.10, -0.25, 0.30],
];

fn touch_csv(world: &[[f64; 3]]) -> String {
    let mut text = format!("{HEADER}\n");
    for w in world {
        let r = apply(&pose(), *w);
        text.push_str(&format!(
            "{},{},{},{},{},{}\n",
            w[0], w[1], w[2], r[0], r[1], r[2]
        ));
    }
    text
}

fn calibrate(dir: &Path, csv: &str, extra: &[&str]) -> Output {
    let touch = dir.join("points.csv");
    std::fs::write(&touch, csv).unwrap();
    bin()
        .args(["calibrate", "robot", "--touch"])
        .arg(&touch)
        .args(["--profile", &demo("profile.toml"), "--output"])
        .arg(dir.join("robot.toml"))
        .args(extra)
        .output()
        .unwrap()
}

fn solve(profile: &str) -> Vec<Value> {
    let out = run_ok(bin().args([
        "solve",
        "--profile",
        profile,
        "--detections",
        &demo("detections.jsonl"),
        "--smooth",
    ]));
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn point(row: &Value, key: &str) -> Option<[f64; 3]> {
    let a = row.get(key)?.as_array()?;
    Some([0, 1, 2].map(|i| a[i].as_f64().unwrap()))
}

#[test]
fn touched_points_give_the_robot_pose_and_a_solve_in_its_frame() {
    let dir = tempfile::tempdir().unwrap();
    let out = calibrate(
        dir.path(),
        &touch_csv(&WORLD),
        &["--robot-frame", "ur5_base"],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("point   6 (line   7)"), "{stderr}");
    assert!(stderr.contains("RMS residual"), "{stderr}");
    // Only the profile is left in the folder (written by temp file + rename).
    let mut names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["points.csv", "robot.toml"]);

    let written = dir.path().join("robot.toml");
    let profile = Profile::from_toml_str(&std::fs::read_to_string(&written).unwrap()).unwrap();
    let robot = profile.robot.clone().unwrap();
    assert_eq!(robot.frame, "ur5_base");
    for (got, want) in robot.robot_from_world.iter().zip(pose()) {
        assert!((got - want).abs() < 1e-9, "{:?}", robot.robot_from_world);
    }
    assert!(robot.residual_m.unwrap() < 1e-9);
    // The rest of the profile is the one given.
    let demo_profile =
        Profile::from_toml_str(&std::fs::read_to_string(demo("profile.toml")).unwrap()).unwrap();
    assert_eq!(
        Profile {
            robot: None,
            ..profile
        },
        demo_profile
    );

    // Every point of a solve, raw and filtered, is robot_from_world · the World point.
    let in_world = solve(&demo("profile.toml"));
    let in_robot = solve(written.to_str().unwrap());
    assert_eq!(in_world.len(), in_robot.len());
    let mut filtered = 0;
    for (w, r) in in_world.iter().zip(&in_robot) {
        assert_eq!(w.get("depth_m"), r.get("depth_m"));
        for (key, tolerance) in [
            ("point_in_world_m", 1e-9),
            ("filtered_point_in_world_m", 1e-7),
        ] {
            let (Some(pw), Some(pr)) = (point(w, key), point(r, key)) else {
                assert_eq!(point(w, key).is_some(), point(r, key).is_some(), "{key}");
                continue;
            };
            filtered += usize::from(key.starts_with("filtered"));
            let expected = apply(&pose(), pw);
            for (a, b) in pr.iter().zip(expected) {
                assert!((a - b).abs() < tolerance, "{key}: {pr:?} vs {expected:?}");
            }
        }
    }
    assert!(filtered > 0, "the smoothed points were checked too");
}

#[test]
fn the_frame_defaults_to_base_link_and_noise_shows_in_the_residuals() {
    let dir = tempfile::tempdir().unwrap();
    // 2 mm off on point 3's robot x: the largest residual.
    let mut csv = touch_csv(&WORLD);
    let lines: Vec<String> = csv.lines().map(str::to_owned).collect();
    let mut fields: Vec<f64> = lines[3].split(',').map(|f| f.parse().unwrap()).collect();
    fields[3] += 0.002;
    let bad = fields
        .iter()
        .map(f64::to_string)
        .collect::<Vec<_>>()
        .join(",");
    csv = lines
        .iter()
        .enumerate()
        .map(|(i, l)| if i == 3 { bad.clone() } else { l.clone() })
        .collect::<Vec<_>>()
        .join("\n");
    let out = calibrate(dir.path(), &csv, &[]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("largest") && stderr.contains("at point 3 (line 4)"),
        "{stderr}"
    );
    let profile =
        Profile::from_toml_str(&std::fs::read_to_string(dir.path().join("robot.toml")).unwrap())
            .unwrap();
    let robot = profile.robot.unwrap();
    assert_eq!(robot.frame, "base_link");
    let rms = robot.residual_m.unwrap();
    assert!(rms > 1e-4 && rms < 0.002, "{rms}");
}

#[test]
fn bad_touch_files_and_degenerate_points_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let refused = |csv: &str| {
        let out = calibrate(dir.path(), csv, &[]);
        assert!(!out.status.success());
        assert!(!dir.path().join("robot.toml").exists());
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let e = refused("x,y,z,a,b,c\n1,2,3,4,5,6\n");
    assert!(
        e.contains("line 1: the header must be exactly world_x_m,"),
        "{e}"
    );
    let e = refused(&format!("{HEADER}\n1,2,3,4,5,6\n1,2,3,4,5\n"));
    assert!(e.contains("line 3: must have 6"), "{e}");
    let e = refused(&format!("{HEADER}\n1,2,3,4,5,6\n1,2,3,4,x,6\n"));
    assert!(
        e.contains("line 3, column robot_y_m: must be a finite number"),
        "{e}"
    );
    let e = refused(&touch_csv(&WORLD[..2]));
    assert!(e.contains("at least 3"), "{e}");
    let e = refused(&touch_csv(&[WORLD[0], WORLD[1], WORLD[0], WORLD[2]]));
    assert!(e.contains("point 3 repeats point 1"), "{e}");
    let line: Vec<[f64; 3]> = (0..4)
        .map(|i| [0.8 + 0.1 * f64::from(i), 0.0, 0.0])
        .collect();
    let e = refused(&touch_csv(&line));
    assert!(e.contains("collinear"), "{e}");
}

/// With `[robot]`, the ROS 2 outputs name the robot's base frame: the detections' `frame_id` and
/// `/tf_static`'s parent in the MCAP recording (read back by the independent Python reader),
/// and the TCP/JSON lines' `frame_id` (`live --serve-tcp`; its lines carry the same
/// `frame_id` as `CellGeometry::frame_id`).
#[test]
#[ignore = "needs python3 with mcap and mcap-ros2-support (pip install mcap mcap-ros2-support)"]
fn with_a_robot_the_recording_names_its_base_frame() {
    let dir = tempfile::tempdir().unwrap();
    let out = calibrate(
        dir.path(),
        &touch_csv(&WORLD),
        &["--robot-frame", "ur5_base"],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mcap = dir.path().join("run.mcap");
    run_ok(
        bin()
            .args(["solve", "--profile"])
            .arg(dir.path().join("robot.toml"))
            .args(["--detections", &demo("detections.jsonl"), "--mcap"])
            .arg(&mcap)
            .args(["--output", "/dev/null"]),
    );
    let (messages, _) = crate::mcap::read_back(&mcap, false);
    let arrays: Vec<&Value> = messages
        .iter()
        .filter(|m| m["topic"] == "/deskrange/detections")
        .collect();
    assert!(!arrays.is_empty());
    for a in arrays {
        assert_eq!(a["frame_id"], "ur5_base", "{a}");
    }
    let tf = messages
        .iter()
        .find(|m| m["topic"] == "/tf_static")
        .expect("/tf_static");
    assert_eq!(tf["parent"], "ur5_base", "{tf}");
    assert_eq!(tf["child"], "deskrange_camera_optical", "{tf}");
}

/// `tools/compare-opencv-touch.py`: OpenCV's Umeyama fit (`estimateAffine3D`, force_rotation, a
/// free scale) on the same touch files as `calibrate robot --touch`, eight points spread over
/// the table and above it, the robot's coordinates off by up to ±0.5 mm (a 1 mm repeatability
/// band): both against the true pose over the workspace, ten files. deskrange's rigid fit is at
/// least as near the truth, and every residual is under 1 mm.
#[test]
#[ignore = "needs OpenCV's Python package (DESKRANGE_CV_PYTHON; .ci/run installs it)"]
fn touch_points_fit_at_least_as_well_as_opencvs_umeyama() {
    let python = std::env::var("DESKRANGE_CV_PYTHON").unwrap_or_else(|_| {
        format!(
            "{}/.cache/deskrange/py/cv/bin/python3",
            std::env::var("HOME").unwrap()
        )
    });
    let script = crate::helpers::root().join("tools/compare-opencv-touch.py");
    let world: [[f64; 3]; 8] = [
        [0.85, 0.05, 0.0],
        [0.85, -0.05, 0.0],
        [0.95, -0.05, 0.0],
        [0.95, 0.05, 0.0],
        [0.60, 0.30, 0.0],
        [1.20, -0.35, 0.0],
        [0.70, 0.20, 0.12],
        [1.10, -0.25, 0.30],
    ];
    // The error of a fit over the workspace: RMS distance from the truth at a grid of points.
    let grid: Vec<[f64; 3]> = (0..5)
        .flat_map(|i| {
            (0..5).flat_map(move |j| {
                (0..3).map(move |k| {
                    [
                        0.5 + 0.2 * f64::from(i),
                        -0.4 + 0.2 * f64::from(j),
                        0.15 * f64::from(k),
                    ]
                })
            })
        })
        .collect();
    let error = |m: &[f64]| {
        (grid
            .iter()
            .map(|p| {
                let (a, b) = (apply(m, *p), apply(&pose(), *p));
                (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>()
            })
            .sum::<f64>()
            / grid.len() as f64)
            .sqrt()
    };
    let (mut ours_sq, mut theirs_sq) = (0.0, 0.0);
    let mut state = 0x1234_5678_9abc_def1u64;
    let mut uniform = move || {
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        ((state.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64) / (1u64 << 53) as f64
    };
    for trial in 0..10 {
        let dir = tempfile::tempdir().unwrap();
        let mut text = format!("{HEADER}\n");
        for w in &world {
            let r = apply(&pose(), *w);
            let r = r.map(|v| v + 0.001 * (uniform() - 0.5));
            text.push_str(&format!(
                "{},{},{},{},{},{}\n",
                w[0], w[1], w[2], r[0], r[1], r[2]
            ));
        }
        let out = calibrate(dir.path(), &text, &[]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{stderr}");
        let largest_mm: f64 = stderr
            .lines()
            .find_map(|l| l.split("; largest ").nth(1))
            .and_then(|s| s.split(" mm").next())
            .unwrap()
            .trim()
            .parse()
            .unwrap();
        assert!(largest_mm <= 1.0, "trial {trial}: {stderr}");
        let profile = Profile::from_toml_str(
            &std::fs::read_to_string(dir.path().join("robot.toml")).unwrap(),
        )
        .unwrap();
        let ours = profile.robot.unwrap().robot_from_world;
        let peer = Command::new(&python)
            .arg(&script)
            .arg(dir.path().join("points.csv"))
            .output()
            .unwrap();
        assert!(
            peer.status.success(),
            "{}",
            String::from_utf8_lossy(&peer.stderr)
        );
        let theirs: Value = serde_json::from_slice(&peer.stdout).unwrap();
        let theirs: Vec<f64> = theirs["robot_from_world"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let (e_ours, e_theirs) = (error(&ours), error(&theirs));
        eprintln!(
            "trial {trial}: deskrange {:.3} mm, OpenCV {:.3} mm over the workspace; largest residual {largest_mm:.3} mm",
            e_ours * 1e3,
            e_theirs * 1e3
        );
        ours_sq += e_ours * e_ours;
        theirs_sq += e_theirs * e_theirs;
    }
    assert!(
        ours_sq <= theirs_sq,
        "deskrange {:.3} mm vs OpenCV {:.3} mm (RMS over ten files)",
        (ours_sq / 10.0).sqrt() * 1e3,
        (theirs_sq / 10.0).sqrt() * 1e3
    );
}
