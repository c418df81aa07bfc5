//! The app's *Robot outputs*: the frames it shows, solved, go to a robot connected over TCP (one
//! JSON line per frame) and into an MCAP recording that is finished when the outputs stop, read
//! back by the independent reader.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::float_cmp
)]

use std::io::{BufRead as _, BufReader};
use std::net::TcpStream;
use std::path::Path;
use std::time::{Duration, Instant};

use crate::app::{calibrate_demo, harness, harness_sized, wait_for_frame};

use deskrange::ui::robots::RobotForm;
use deskrange::ui::{App, AppArgs, Command, State};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable as _;
use serde_json::Value;

/// Step the app until `done` or 10 s.
fn step_until(h: &mut Harness<'_, App>, what: &str, done: impl Fn(&App) -> bool) {
    let start = Instant::now();
    while !done(h.state()) {
        assert!(start.elapsed() < Duration::from_secs(10), "never: {what}");
        h.step();
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// The demo calibrated by hand, outputs started with `mcap` and a TCP server on a free port, a
/// robot connected, frames 1–3 stepped through; the robot's lines, and the depths the app showed
/// per frame.
/// Each shown frame's number and its detections' depths.
type Shown = Vec<(u64, Vec<f64>)>;

fn run_outputs(mcap: &Path) -> (Harness<'static, App>, Vec<Value>, Shown) {
    let state = State {
        robots: RobotForm {
            cell: "bench".to_owned(),
            mcap: true,
            mcap_path: mcap.display().to_string(),
            tcp: true,
            tcp_address: "127.0.0.1:0".to_owned(),
            ..RobotForm::default()
        },
        ..State::default()
    };
    let mut h = harness(AppArgs::default(), state);
    calibrate_demo(&mut h);
    h.state_mut().start_robots();
    step_until(&mut h, "the outputs opened", |a| {
        a.work
            .robots
            .as_ref()
            .and_then(deskrange::ui::robots::RobotRun::opened)
            .is_some()
    });
    let opened = h.state().work.robots.as_ref().unwrap().opened().unwrap();
    let addr = opened
        .iter()
        .find_map(|n| n.strip_prefix("JSON lines on tcp://"))
        .expect("the TCP server's address")
        .to_owned();
    let robot = TcpStream::connect(&addr).unwrap();
    robot
        .set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    // The server registers the client on its accept thread.
    std::thread::sleep(Duration::from_millis(200));
    let mut shown = Vec::new();
    for i in 1..=3 {
        h.state_mut().run_command(Command::GoTo(i));
        wait_for_frame(&mut h, i);
        h.run_steps(2);
        let (record, outcomes) = h.state().current_detections().unwrap();
        let depths = outcomes
            .unwrap()
            .iter()
            .map(|o| o.as_ref().unwrap().depth.depth_m)
            .collect();
        shown.push((record.frame, depths));
    }
    let mut reader = BufReader::new(robot);
    let mut lines: Vec<Value> = Vec::new();
    while lines
        .last()
        .is_none_or(|l| l["frame"].as_u64() != Some(shown[2].0))
    {
        let mut line = String::new();
        reader.read_line(&mut line).expect("a line per frame");
        lines.push(serde_json::from_str(&line).unwrap());
    }
    h.state_mut().stop_robots();
    step_until(&mut h, "the outputs finished", |a| a.work.robots.is_none());
    (h, lines, shown)
}

#[test]
fn the_app_sends_what_it_shows_to_a_robot_and_finishes_its_recording() {
    let dir = tempfile::tempdir().unwrap();
    let mcap = dir.path().join("app.mcap");
    let (h, lines, shown) = run_outputs(&mcap);
    for (frame, depths) in &shown {
        let line = lines
            .iter()
            .find(|l| l["frame"].as_u64() == Some(*frame))
            .unwrap_or_else(|| panic!("no line for frame {frame}: {lines:?}"));
        assert_eq!(line["frame_id"], "deskrange_world");
        let got: Vec<f64> = line["detections"]
            .as_array()
            .unwrap()
            .iter()
            .map(|d| d["depth_m"].as_f64().unwrap())
            .collect();
        assert_eq!(&got, depths, "frame {frame}");
    }
    let messages: Vec<&str> = h
        .state()
        .messages()
        .iter()
        .map(|m| m.text.as_str())
        .collect();
    assert!(
        messages.iter().any(|m| m.contains("frames recorded")),
        "{messages:?}"
    );
    // Finished: the file ends with MCAP's magic (footer written), as it starts.
    let bytes = std::fs::read(&mcap).unwrap();
    let magic = b"\x89MCAP0\r\n";
    assert!(bytes.starts_with(magic) && bytes.ends_with(magic));
}

#[test]
#[ignore = "needs python3 with mcap and mcap-ros2-support (pip install mcap mcap-ros2-support)"]
fn the_apps_recording_reads_back_with_the_positions_it_sent() {
    let dir = tempfile::tempdir().unwrap();
    let mcap = dir.path().join("app.mcap");
    let (_h, lines, _) = run_outputs(&mcap);
    let (messages, summary) = crate::mcap::read_back(&mcap, false);
    assert!(summary["has_summary"].as_bool().unwrap());
    let arrays: Vec<&Value> = messages
        .iter()
        .filter(|m| m["topic"] == "/bench/detections")
        .collect();
    // Every line the robot got is one array in the file, with the same points (World, metres).
    for line in &lines {
        let t = line["time_s"].as_f64().unwrap();
        let array = arrays
            .iter()
            .find(|a| (a["log_time"].as_f64().unwrap() * 1e-9 - t).abs() < 1e-6)
            .unwrap_or_else(|| panic!("no array at {t} s"));
        let points: Vec<[f64; 3]> = line["detections"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|d| serde_json::from_value(d["point_in_world_m"].clone()).ok())
            .collect();
        let positions = array["detections"].as_array().unwrap();
        assert_eq!(positions.len(), points.len(), "{array}");
        for (p, d) in points.iter().zip(positions) {
            for k in 0..3 {
                let got = d["position"][k].as_f64().unwrap();
                assert!((got - p[k]).abs() < 1e-9, "{got} vs {}", p[k]);
            }
        }
    }
}

/// *Robot: register it*: a touch table pasted in (the CLI's CSV: the tag's corners and two points
/// above the table, touched by a robot turned 120° and 0.42 m off), *Fit* lists each point's
/// residual, *Apply* puts `[robot]` into the profile with the frame typed, and the evaluated
/// calibration has it; a table with a bad line says which.
#[test]
fn the_robot_is_registered_in_the_app_from_touched_points() {
    // Tall enough for the side panel's last sections.
    let mut h = harness_sized(
        AppArgs::default(),
        State::default(),
        egui::vec2(1400.0, 3200.0),
    );
    calibrate_demo(&mut h);
    use crate::robot::{WORLD, apply, pose};
    let mut csv = deskrange::ui::robot_register::touch_header();
    csv.push('\n');
    for w in WORLD {
        let r = apply(&pose(), w);
        csv.push_str(&format!(
            "{},{},{},{},{},{}\n",
            w[0], w[1], w[2], r[0], r[1], r[2]
        ));
    }
    h.get_by_label("Robot: register it (touch points, gripper tag)")
        .click();
    h.run_steps(3);
    h.get_by_label_contains("no [robot]");
    h.state_mut().work.robot_register.csv = "world_x_m,world_y_m\n".to_owned();
    h.get_by_label("Fit").click();
    h.run_steps(3);
    h.get_by_label_contains("the touch table line 1: the header must be exactly");
    h.state_mut().work.robot_register.csv = csv;
    h.state_mut().work.robot_register.frame = "ur5_base".to_owned();
    h.run_steps(2);
    h.get_by_label("Fit").click();
    h.run_steps(3);
    assert!(
        matches!(h.state().work.robot_register.fit, Some(Ok(_))),
        "{:?}",
        h.state().work.robot_register.fit
    );
    h.get_by_label_contains("RMS residual 0.000 mm over 6 points");
    h.get_by_label("Apply [robot] to the profile").click();
    h.run_steps(5);
    h.get_by_label_contains("[robot] frame ur5_base");
    let cal = h.state().work.eval.calibration.as_ref().unwrap().clone();
    let robot = cal.robot().unwrap();
    assert_eq!(robot.frame, "ur5_base");
    let p = robot.robot_from_world.transform_point([0.85, 0.05, 0.0]);
    let want = apply(&pose(), [0.85, 0.05, 0.0]);
    assert!(
        p.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-9),
        "{p:?}"
    );
    h.get_by_label("Remove [robot]").click();
    h.run_steps(5);
    assert!(
        h.state()
            .work
            .eval
            .calibration
            .as_ref()
            .unwrap()
            .robot()
            .is_none()
    );
}

/// With `[robot]`, *View › Table grid* also draws the robot base's axes where the registration
/// puts them: a base 0.8 m ahead of the demo camera's foot, its axes from its origin's pixel;
/// without `[robot]`, none.
#[test]
fn the_robot_base_axes_are_drawn_where_the_registration_puts_them() {
    use deskrange::solver::Profile;
    use deskrange::ui::table_grid::{ROBOT_AXIS_M, pixel_of, robot_axes_polylines};
    let text = std::fs::read_to_string(crate::helpers::demo("profile.toml")).unwrap();
    let plain = Profile::from_toml_str(&text).unwrap().validate().unwrap();
    assert!(robot_axes_polylines(&plain).is_empty());
    // robot_from_world: the base 0.8 m ahead (World x), turned 90°.
    let robot = "\n[robot]\nrobot_from_world = [0.0, 1.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.8, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]\n";
    let cal = Profile::from_toml_str(&format!("{text}{robot}"))
        .unwrap()
        .validate()
        .unwrap();
    let axes = robot_axes_polylines(&cal);
    let drawn: std::collections::BTreeSet<usize> = axes.iter().map(|(a, _)| *a).collect();
    assert_eq!(drawn, [0, 1, 2].into(), "{axes:?}");
    let origin = pixel_of(&cal, [0.0; 3]).unwrap();
    for (axis, line) in &axes {
        let first = line[0];
        assert!(
            (first[0] - origin[0]).abs() < 1e-9 && (first[1] - origin[1]).abs() < 1e-9,
            "axis {axis} starts at {first:?}, the origin is at {origin:?}"
        );
        let mut tip = [0.0; 3];
        tip[*axis] = ROBOT_AXIS_M;
        let end = pixel_of(&cal, tip).unwrap();
        let last = line[line.len() - 1];
        assert!((last[0] - end[0]).abs() < 1e-9 && (last[1] - end[1]).abs() < 1e-9);
    }
}

/// With `[robot]`, the table grid (the app's overlay and Rerun's `world/table`) reads in the
/// robot's coordinates: every line is one of constant robot x or y, a multiple of 10 cm, on the
/// table; a robot turned 30° against the World turns the grid with it.
#[test]
fn with_a_robot_the_table_grid_is_the_robots() {
    use deskrange::solver::Profile;
    let text = std::fs::read_to_string(crate::helpers::demo("profile.toml")).unwrap();
    let (s, c) = 30f64.to_radians().sin_cos();
    let robot = format!(
        "\n[robot]\nrobot_from_world = [{c}, {s}, 0.0, -0.25, {}, {c}, 0.0, 0.43, 0.0, 0.0, 1.0, -0.05, 0.0, 0.0, 0.0, 1.0]\n",
        -s
    );
    let cal = Profile::from_toml_str(&format!("{text}{robot}"))
        .unwrap()
        .validate()
        .unwrap();
    let scene = deskrange::rerun_log::Scene::from_calibration(&cal);
    let lines = &scene.table_grid_m;
    let (mut along_x, mut along_y) = (0, 0);
    for [a, b] in lines {
        // On the table: robot z = −0.05 (the table World's z = 0).
        assert!(
            (a[2] + 0.05).abs() < 1e-9 && (b[2] + 0.05).abs() < 1e-9,
            "{a:?} {b:?}"
        );
        let on_step = |v: f64| ((v / 0.1) - (v / 0.1).round()).abs() < 1e-9;
        if (a[0] - b[0]).abs() < 1e-9 && on_step(a[0]) {
            along_y += 1;
        } else if (a[1] - b[1]).abs() < 1e-9 && on_step(a[1]) {
            along_x += 1;
        } else {
            panic!("a line of neither constant robot x nor y: {a:?} {b:?}");
        }
    }
    assert!(along_x >= 4 && along_y >= 4, "{along_x} {along_y}");
    assert!(!deskrange::ui::table_grid::grid_polylines(&cal).is_empty());
}

/// *Robot outputs › Fused view*: the app joins a real Zenoh router, takes cells a's and b's
/// `/<cell>/detections` (published here as two `deskrange live` cells publish them) and fuses
/// them; what it draws on this camera's image lands where the demo camera sees each point — b's
/// object at the demo marker's centre (0.9 m ahead on the table) on the marker's clicked pixels
/// (639.5, 378.92) — a's, b's and the fused one each marked.
#[test]
fn the_fused_view_draws_the_other_cells_objects_where_this_camera_sees_them() {
    use deskrange::fuse::output::detections_array;
    use deskrange::fuse::{FusedFrame, FusedObject, Gaussian};
    use deskrange::sinks::ros2::RosMessage as _;
    use deskrange::sinks::zenoh_pub::now_unix_ns;
    use deskrange::ui::fused_view::projected;
    let (_router, endpoint) = crate::helpers::zenoh_router();
    let state = State {
        robots: RobotForm {
            zenoh_connect: endpoint.clone(),
            fused_cells: "a, b".to_owned(),
            ..RobotForm::default()
        },
        ..State::default()
    };
    let mut h = harness(AppArgs::default(), state);
    calibrate_demo(&mut h);
    h.state_mut().start_fused_view();
    assert!(h.state().work.fused_view.is_some());
    let cells: Vec<_> = ["a", "b"]
        .into_iter()
        .map(|cell| {
            let (p, mut topics) = crate::helpers::cell_publisher(&endpoint, cell, &["detections"]);
            (cell, p, topics.remove(0))
        })
        .collect();
    // The marker's centre, seen by both cells a few millimetres apart.
    let frame = |cell: &str, k: u64| FusedFrame {
        frame: k,
        stamp_s: 1_765_000_000.0 + k as f64 / 30.0,
        cells: vec![cell.to_owned()],
        objects: vec![FusedObject {
            track_id: if cell == "a" { 7 } else { 3 },
            label: "cup".to_owned(),
            position: Gaussian {
                mean_m: if cell == "a" {
                    [0.905, 0.0, 0.0]
                } else {
                    [0.9, 0.0, 0.0]
                },
                covariance_m2: [[1e-4, 0.0, 0.0], [0.0, 1e-4, 0.0], [0.0, 0.0, 1e-4]],
            },
            cells: vec![cell.to_owned()],
        }],
    };
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut k = 0;
    let marks = loop {
        for (cell, p, topic) in &cells {
            let bytes = detections_array(&frame(cell, k), None).to_cdr().unwrap();
            p.publish(topic, &bytes, now_unix_ns()).unwrap();
        }
        k += 1;
        std::thread::sleep(Duration::from_millis(33));
        h.step();
        let marks = h.state().work.fused_view.as_ref().unwrap().marks();
        let whose = |cell: Option<&str>| marks.iter().any(|m| m.cell.as_deref() == cell);
        let both = marks
            .iter()
            .any(|m| m.cell.is_none() && m.label.ends_with("(a+b)"));
        if whose(Some("a")) && whose(Some("b")) && both {
            break marks;
        }
        assert!(
            Instant::now() < deadline,
            "never a's, b's and one fused from both: {marks:?}"
        );
    };
    let (line, error) = h.state().work.fused_view.as_ref().unwrap().status();
    assert!(error.is_none(), "{error:?}");
    assert!(line.contains("1 fused objects"), "{line}");
    let cal = h.state().work.eval.calibration.as_ref().unwrap().clone();
    let drawn = projected(&cal, &marks);
    assert_eq!(drawn.len(), 3, "{drawn:?}");
    let b = drawn
        .iter()
        .find(|(_, m)| m.cell.as_deref() == Some("b"))
        .unwrap();
    assert!(
        (b.0[0] - 639.5).abs() < 0.05 && (b.0[1] - 378.92).abs() < 0.05,
        "{:?}",
        b.0
    );
    assert_eq!(b.1.label, "b: cup #3");
    let fused = drawn.iter().find(|(_, m)| m.cell.is_none()).unwrap();
    assert!(fused.1.label.ends_with("(a+b)"), "{}", fused.1.label);
    // Stopping closes the session: the button's state goes back.
    h.state_mut().work.fused_view = None;
    h.step();
}
