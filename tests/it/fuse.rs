//! `deskrange fuse` live: two cells publishing their Detection3DArrays through a real Zenoh router
//! (rmw_zenoh's keys, deskrange's own publisher as `live --zenoh` uses it), the fuser in its own
//! process subscribing to both, and a plain Zenoh subscriber of the fused topic; the fused rows
//! name both cells, one fused track, the point between the two cameras' readings by their
//! covariances; cell b's clock a second ahead, found from rmw_zenoh's publish timestamps.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use deskrange::fuse::output::detections_array;
use deskrange::fuse::{FusedFrame, FusedObject, Gaussian};
use deskrange::sinks::ros2::RosMessage as _;
use deskrange::sinks::zenoh_pub::now_unix_ns;
use serde_json::Value;
use zenoh::Wait as _;

/// Cell b's clock runs this far ahead of a's (and of the fuser's).
const B_AHEAD_S: f64 = 1.0;

/// One cell's reading of a cup at (0.5, 0, 0.05): camera a sure across x, unsure along it; b the
/// other way round, its stamps on its own clock, [`B_AHEAD_S`] ahead.
fn reading(cell: &str, k: u64) -> FusedFrame {
    let (mean, cov) = if cell == "a" {
        (
            [0.52, 0.0, 0.05],
            [[4e-4, 0.0, 0.0], [0.0, 1e-6, 0.0], [0.0, 0.0, 1e-6]],
        )
    } else {
        (
            [0.5, 0.01, 0.05],
            [[1e-6, 0.0, 0.0], [0.0, 4e-4, 0.0], [0.0, 0.0, 1e-6]],
        )
    };
    FusedFrame {
        frame: k,
        stamp_s: 1_765_000_000.0 + k as f64 / 30.0 + if cell == "b" { B_AHEAD_S } else { 0.0 },
        cells: vec![cell.to_owned()],
        objects: vec![FusedObject {
            track_id: if cell == "a" { 7 } else { 3 },
            label: "cup".to_owned(),
            position: Gaussian {
                mean_m: mean,
                covariance_m2: cov,
            },
            cells: vec![cell.to_owned()],
        }],
    }
}

/// How many of `rows` name two cells.
fn seen_by_both<'a>(rows: impl IntoIterator<Item = &'a Value>) -> usize {
    rows.into_iter()
        .filter(|r| r["cells"].as_array().unwrap().len() == 2)
        .count()
}

/// The fused track ids of `rows`.
fn track_ids<'a>(rows: impl IntoIterator<Item = &'a Value>) -> std::collections::BTreeSet<u64> {
    rows.into_iter()
        .map(|r| r["track_id"].as_u64().unwrap())
        .collect()
}

#[test]
fn two_live_cells_through_a_router_are_fused_into_one_track() {
    let (_router, endpoint) = crate::helpers::zenoh_router();
    let dir = tempfile::tempdir().unwrap();
    let rows_path = dir.path().join("fused.jsonl");
    let mcap_path = dir.path().join("fused.mcap");
    // A plain subscriber of the fused topic.
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"client\"").unwrap();
    c.insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]"))
        .unwrap();
    let plain = zenoh::open(c).wait().unwrap();
    let fused_sub = plain
        .declare_subscriber("0/fused/detections/**")
        .with(zenoh::handlers::FifoChannel::default())
        .wait()
        .unwrap();
    let fused_hands_sub = plain
        .declare_subscriber("0/fused/hands/**")
        .with(zenoh::handlers::FifoChannel::default())
        .wait()
        .unwrap();
    let mut fuse = Command::new(env!("CARGO_BIN_EXE_deskrange"))
        .args([
            "fuse",
            "--zenoh-connect",
            &endpoint,
            "--cells",
            "a,b",
            "--frames",
            "40",
        ])
        .arg("--output")
        .arg(&rows_path)
        .arg("--mcap")
        .arg(&mcap_path)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let cells: Vec<_> = ["a", "b"]
        .into_iter()
        .map(|cell| {
            let (p, mut topics) =
                crate::helpers::cell_publisher(&endpoint, cell, &["detections", "hands"]);
            let hands = topics.remove(1);
            (cell, p, topics.remove(0), hands)
        })
        .collect();
    // Publish at 30 fps until the fuser has its 40 fused frames (or 30 s pass: a failure).
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut k = 0;
    while fuse.try_wait().unwrap().is_none() && Instant::now() < deadline {
        for (cell, p, h, hands) in &cells {
            let bytes = detections_array(&reading(cell, k), None).to_cdr().unwrap();
            // rmw_zenoh's attachment carries the publisher's clock: b's is ahead.
            let ahead_ns = if *cell == "b" {
                (B_AHEAD_S * 1e9) as u64
            } else {
                0
            };
            p.publish(h, &bytes, now_unix_ns() + ahead_ns).unwrap();
            // Cell a also sees the hand holding its cup (its track 7), 4 cm above it.
            if *cell == "a" {
                let mut hand = reading(cell, k);
                hand.objects[0].label = "holding".to_owned();
                hand.objects[0].track_id = 1;
                hand.objects[0].position.mean_m[2] += 0.04;
                let mut array = detections_array(&hand, None);
                let mut held = array.detections[0].results[0].clone();
                held.hypothesis.class_id = "track:7".to_owned();
                array.detections[0].results.push(held);
                p.publish(hands, &array.to_cdr().unwrap(), now_unix_ns())
                    .unwrap();
            }
        }
        k += 1;
        std::thread::sleep(Duration::from_millis(33));
    }
    let status = fuse.wait().unwrap();
    let mut stderr = String::new();
    std::io::Read::read_to_string(fuse.stderr.as_mut().unwrap(), &mut stderr).unwrap();
    assert!(status.success(), "{stderr}");
    assert!(stderr.contains("fusing took p50"), "{stderr}");
    // b's clock found a second ahead (less the network's delay), and its frames put back on the
    // fuser's: a second apart they would not be fused (more than the 0.5 s cell timeout).
    assert!(
        stderr.contains("b -0.99") || stderr.contains("b -1.00"),
        "{stderr}"
    );
    eprintln!("{stderr}");
    let (hands, rows): (Vec<Value>, Vec<Value>) = std::fs::read_to_string(&rows_path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap())
        .partition(|r| r["label"] == "hand");
    assert!(rows.len() >= 40, "{} rows: {stderr}", rows.len());
    // The hand a sees holds the one fused cup (once the objects' fuser has it: a hand that
    // arrives before the first fused frame of its object holds nothing known yet).
    assert!(!hands.is_empty(), "no fused hand: {stderr}");
    let cup = rows[0]["track_id"].as_u64().unwrap();
    let mut holding = 0;
    for h in &hands {
        assert_eq!(h["activity"], "holding", "{h}");
        match h["holding_track_id"].as_u64() {
            Some(id) => {
                assert_eq!(id, cup, "{h}");
                holding += 1;
            }
            None => assert_eq!(holding, 0, "the cup forgotten after it was known: {h}"),
        }
    }
    assert!(
        holding * 10 >= hands.len() * 9,
        "{holding} of {} hold the cup",
        hands.len()
    );
    assert!(
        fused_hands_sub
            .recv_timeout(Duration::from_secs(10))
            .is_ok()
    );
    let both: Vec<&Value> = rows
        .iter()
        .filter(|r| r["cells"].as_array().unwrap().len() == 2)
        .collect();
    assert!(
        both.len() >= 30,
        "{} of {} rows fused both cells",
        both.len(),
        rows.len()
    );
    let ids: std::collections::BTreeSet<u64> = rows
        .iter()
        .map(|r| r["track_id"].as_u64().unwrap())
        .collect();
    assert_eq!(ids.len(), 1, "{ids:?}");
    // Each axis from the camera sure of it: x from b (0.50), y from a (0.00).
    for r in both {
        let p = r["point_in_world_m"].as_array().unwrap();
        let (x, y) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
        assert!((x - 0.5).abs() < 1e-3 && y.abs() < 1e-3, "{r}");
    }
    // The fused topic reached the plain subscriber, and decodes as the cells' message does.
    let sample = fused_sub
        .recv_timeout(Duration::from_secs(5))
        .unwrap()
        .expect("a fused Detection3DArray");
    let frame =
        deskrange::fuse::mcap_in::decode_detections("fused", &sample.payload().to_bytes()).unwrap();
    assert_eq!(frame.observations.len(), 1);
    assert!(std::fs::metadata(&mcap_path).unwrap().len() > 1000);
}

/// `fuse --from-mcap … --rerun save=…`: the cells' recordings (`solve --mcap --cell`, the demo seen
/// by two cells) give a recording with each cell's objects and each fused track's point — the
/// fused rows' `point_in_world_m` — and its ±2σ ellipsoid, whose largest half size is twice the
/// root of the fused covariance's largest eigenvalue.
#[test]
fn offline_fusion_logs_the_cells_and_the_fused_tracks_to_rerun() {
    use crate::rerun::{chunks, rows};
    use deskrange::rerun_log::sdk as rerun;
    let dir = tempfile::tempdir().unwrap();
    for cell in ["a", "b"] {
        crate::helpers::run_ok(
            Command::new(env!("CARGO_BIN_EXE_deskrange"))
                .args(["solve", "--profile", &crate::helpers::demo("profile.toml")])
                .args(["--detections", &crate::helpers::demo("detections.jsonl")])
                .arg("--output")
                .arg(dir.path().join(format!("{cell}.jsonl")))
                .arg("--mcap")
                .arg(dir.path().join(format!("{cell}.mcap")))
                .args(["--cell", cell]),
        );
    }
    let rrd = dir.path().join("fused.rrd");
    let fused = dir.path().join("fused.jsonl");
    let out = crate::helpers::run_ok(
        Command::new(env!("CARGO_BIN_EXE_deskrange"))
            .args(["fuse", "--from-mcap"])
            .arg(dir.path().join("a.mcap"))
            .arg(dir.path().join("b.mcap"))
            .arg("--output")
            .arg(&fused)
            .arg("--rerun")
            .arg(format!("save={}", rrd.display())),
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("logging to Rerun: "), "{stderr}");
    let fused_rows: Vec<Value> = crate::helpers::read_jsonl(&fused);
    assert!(!fused_rows.is_empty());
    let chunks = chunks(&rrd);
    let points = rows::<rerun::components::Position3D>(
        &chunks,
        rerun::Points3D::descriptor_positions().component,
    );
    assert!(points.contains_key("world/cells/a") && points.contains_key("world/cells/b"));
    let halves = rows::<rerun::components::HalfSize3D>(
        &chunks,
        rerun::Ellipsoids3D::descriptor_half_sizes().component,
    );
    let mut checked = 0;
    for r in &fused_rows {
        let (id, frame) = (
            r["track_id"].as_u64().unwrap(),
            r["frame"].as_i64().unwrap(),
        );
        let p: Vec<f64> = r["point_in_world_m"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let logged = &points[&format!("world/fused/{id}")];
        let (_, v) = logged.iter().find(|(f, _)| *f == Some(frame)).unwrap();
        let q = v[0].0;
        for (got, want) in [q.x(), q.y(), q.z()].iter().zip(&p) {
            assert!(
                (f64::from(*got) - want).abs() < 1e-5,
                "track {id} frame {frame}"
            );
        }
        let m = crate::helpers::covariance_of(r);
        let largest = m.symmetric_eigenvalues().max();
        let (_, h) = halves[&format!("world/fused/{id}/uncertainty")]
            .iter()
            .find(|(f, _)| *f == Some(frame))
            .unwrap();
        let got = h[0].0.0.iter().copied().fold(0.0f32, f32::max);
        assert!(
            (f64::from(got) - 2.0 * largest.sqrt()).abs() < 1e-4 * largest.sqrt().max(1e-3),
            "track {id} frame {frame}: {got} vs {}",
            2.0 * largest.sqrt()
        );
        checked += 1;
    }
    assert!(checked >= 10, "{checked}");
}

/// Cell `cell`'s recording of a cup carried round a 20 cm circle (one turn in 4 s) and a box at
/// rest, 5 s at 30 fps, its stamps on a clock `late_s` behind; written as `solve --mcap` writes
/// `/<cell>/detections`.
fn circling_recording(path: &std::path::Path, cell: &str, late_s: f64) {
    recording_with_hand(path, cell, late_s, None);
}

/// As [`circling_recording`], with `/<cell>/hands` too when `hand` is given: one hand (the cell's
/// id 5) 4 cm above the cup, doing `hand.0` (a class id), holding the cell's track `hand.1`.
fn recording_with_hand(
    path: &std::path::Path,
    cell: &str,
    late_s: f64,
    hand: Option<(&str, Option<u64>)>,
) {
    use deskrange::sinks::ros2::Detection3DArray;
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .create(file)
        .unwrap();
    let schema = w
        .add_schema(
            Detection3DArray::TYPE_NAME,
            "ros2msg",
            Detection3DArray::schema().as_bytes(),
        )
        .unwrap();
    let channel = w
        .add_channel(
            schema,
            &format!("/{cell}/detections"),
            "cdr",
            &Default::default(),
        )
        .unwrap();
    let hands_channel = w
        .add_channel(
            schema,
            &format!("/{cell}/hands"),
            "cdr",
            &Default::default(),
        )
        .unwrap();
    let cov = [[2e-5, 0.0, 0.0], [0.0, 2e-5, 0.0], [0.0, 0.0, 2e-5]];
    for k in 0..150u32 {
        let t = f64::from(k) / 30.0;
        let a = std::f64::consts::FRAC_PI_2 * t;
        // Each cell's own small error, different for each.
        let e = if cell == "a" { 0.002 } else { -0.002 };
        let frame = FusedFrame {
            frame: u64::from(k),
            stamp_s: 1_765_000_000.0 + t + late_s,
            cells: vec![cell.to_owned()],
            objects: vec![
                FusedObject {
                    track_id: 1,
                    label: "cup".to_owned(),
                    position: Gaussian {
                        mean_m: [0.5 + 0.2 * a.cos() + e, 0.2 * a.sin(), 0.05],
                        covariance_m2: cov,
                    },
                    cells: vec![cell.to_owned()],
                },
                FusedObject {
                    track_id: 2,
                    label: "box".to_owned(),
                    position: Gaussian {
                        mean_m: [0.3, -0.3, 0.04 + e],
                        covariance_m2: cov,
                    },
                    cells: vec![cell.to_owned()],
                },
            ],
        };
        let array = detections_array(&frame, None);
        let ns = array.header.stamp.as_unix_ns();
        let mut write = |channel_id: u16, array: &Detection3DArray| {
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id,
                    sequence: k,
                    log_time: ns,
                    publish_time: ns,
                },
                &array.to_cdr().unwrap(),
            )
            .unwrap();
        };
        write(channel, &array);
        if let Some((activity, holds)) = hand {
            let cup = frame.objects[0].position.mean_m;
            let mut hand_frame = frame.clone();
            hand_frame.objects = vec![FusedObject {
                track_id: 5,
                label: activity.to_owned(),
                position: Gaussian {
                    mean_m: [cup[0], cup[1], cup[2] + 0.04],
                    covariance_m2: cov,
                },
                cells: vec![cell.to_owned()],
            }];
            let mut hands = detections_array(&hand_frame, None);
            if let (Some(held), Some(d)) = (holds, hands.detections.first_mut()) {
                let mut second = d.results[0].clone();
                second.hypothesis.class_id = format!("track:{held}");
                d.results.push(second);
            }
            write(hands_channel, &hands);
        }
    }
    w.finish().unwrap();
}

/// Offline, two cells each see the hand carrying the cup: cell a says it holds its track 1
/// (the cup), cell b only that it is closed. The fused rows have one hand (label `hand`, one id
/// apart from the objects') that is `holding` the one fused cup, and the fused recording carries
/// `/fused/hands` (read back by fuse's own reader).
#[test]
fn a_hand_two_cells_see_is_one_fused_hand_holding_the_fused_cup() {
    let dir = tempfile::tempdir().unwrap();
    recording_with_hand(
        &dir.path().join("a.mcap"),
        "a",
        0.0,
        Some(("holding", Some(1))),
    );
    recording_with_hand(
        &dir.path().join("b.mcap"),
        "b",
        0.0,
        Some(("hand_closed", None)),
    );
    let out = crate::helpers::run_ok(
        Command::new(env!("CARGO_BIN_EXE_deskrange"))
            .args(["fuse", "--from-mcap"])
            .arg(dir.path().join("a.mcap"))
            .arg(dir.path().join("b.mcap"))
            .arg("--output")
            .arg(dir.path().join("fused.jsonl"))
            .arg("--mcap")
            .arg(dir.path().join("fused.mcap")),
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("1 fused hands"), "{stderr}");
    let rows: Vec<Value> = crate::helpers::read_jsonl(&dir.path().join("fused.jsonl"));
    let cups: std::collections::BTreeSet<u64> = rows
        .iter()
        .filter(|r| r["label"] == "cup")
        .map(|r| r["track_id"].as_u64().unwrap())
        .collect();
    assert_eq!(cups.len(), 1, "{cups:?}");
    let hands: Vec<&Value> = rows.iter().filter(|r| r["label"] == "hand").collect();
    assert!(hands.len() >= 140, "{} hand rows: {stderr}", hands.len());
    let cup = *cups.first().unwrap();
    for h in &hands {
        assert_eq!(h["activity"], "holding", "{h}");
        assert_eq!(h["holding_track_id"].as_u64(), Some(cup), "{h}");
        assert!(h["track_id"].as_u64().unwrap() > 1_000_000, "{h}");
    }
    let two = seen_by_both(hands.iter().copied());
    assert!(
        two * 10 >= hands.len() * 9,
        "{two} of {} seen by both",
        hands.len()
    );
    let ids = track_ids(hands.iter().copied());
    assert_eq!(ids.len(), 1, "one fused hand: {ids:?}");
    // Object rows carry no hand fields.
    assert!(
        rows.iter()
            .filter(|r| r["label"] != "hand")
            .all(|r| r.get("activity").is_none())
    );
    let (_, back) =
        deskrange::fuse::mcap_in::read_recording_with_hands(&dir.path().join("fused.mcap"))
            .unwrap();
    assert_eq!(back.len(), hands.len());
    let first = &back[0];
    assert_eq!(first.frame.cell, "fused");
    let state = first.states.values().next().unwrap();
    assert_eq!(state.holds.as_deref(), Some(cup.to_string().as_str()));
}

/// Offline, cell b's clock 1.5 s behind a's (three times the cell timeout): `--clock-offsets
/// motion` (the default) finds it from the circling cup and fuses both cells into one track per
/// object; with `none` the cup the two cells see is never one object.
#[test]
fn offline_clock_offsets_are_found_from_the_motion() {
    let dir = tempfile::tempdir().unwrap();
    circling_recording(&dir.path().join("a.mcap"), "a", 0.0);
    circling_recording(&dir.path().join("b.mcap"), "b", 1.5);
    let fuse = |extra: &[&str]| {
        let out = crate::helpers::run_ok(
            Command::new(env!("CARGO_BIN_EXE_deskrange"))
                .args(["fuse", "--from-mcap"])
                .arg(dir.path().join("a.mcap"))
                .arg(dir.path().join("b.mcap"))
                .arg("--output")
                .arg(dir.path().join("fused.jsonl"))
                .args(extra),
        );
        let rows: Vec<Value> = crate::helpers::read_jsonl(&dir.path().join("fused.jsonl"));
        (String::from_utf8_lossy(&out.stderr).into_owned(), rows)
    };
    let (stderr, rows) = fuse(&[]);
    let said = stderr
        .lines()
        .find_map(|l| l.strip_prefix("clock offsets from the motion, against a: b "))
        .unwrap_or_else(|| panic!("{stderr}"));
    let offset: f64 = said.split(' ').next().unwrap().parse().unwrap();
    assert!((offset + 1.5).abs() < 0.005, "{said}");
    let both = seen_by_both(&rows);
    assert!(
        both * 10 >= rows.len() * 9,
        "{both} of {} rows fused from both cells",
        rows.len()
    );
    let ids = track_ids(&rows);
    assert_eq!(ids.len(), 2, "one fused track per object: {ids:?}");
    let (stderr, rows) = fuse(&["--clock-offsets", "none"]);
    assert!(
        !stderr.contains("clock offsets from the motion"),
        "{stderr}"
    );
    // Without: b's cup is 1.5 s behind a's on the circle (37 cm), so the two are never one object.
    assert!(
        rows.iter()
            .filter(|r| r["label"] == "cup")
            .all(|r| r["cells"].as_array().unwrap().len() == 1),
        "the cup fused across 1.5 s of clock difference"
    );
    let ids: std::collections::BTreeSet<u64> = rows
        .iter()
        .map(|r| r["track_id"].as_u64().unwrap())
        .collect();
    assert!(ids.len() >= 3, "the cup is two tracks: {ids:?}");
}

/// `fuse --from-mcap … --rerun`: each cell's camera is a frustum in the one 3D view — its
/// `/tf_static` pose (the demo profile's camera: 0.6 m above the table's origin) and its
/// `camera_info` K — and, recorded with `--mcap-images`, its frames are its image, each at its
/// frame's time; the layout has one image view per cell.
#[test]
fn offline_fusion_shows_every_cells_camera_and_its_frames_in_rerun() {
    use crate::rerun::{chunks, rows};
    use deskrange::rerun_log::sdk as rerun;
    let dir = tempfile::tempdir().unwrap();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    for (cell, images) in [("a", true), ("b", false)] {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_deskrange"));
        cmd.args(["detect", "--images", &crate::helpers::demo("")])
            .args(["--backend", "workspace", "--no-hands", "--background"])
            .arg(root.join("assets/demo/background/empty.png"))
            .args(["--profile", &crate::helpers::demo("profile.toml")])
            .args(["--frame-rate", "10", "--output"])
            .arg(dir.path().join(format!("{cell}.jsonl")))
            .arg("--mcap")
            .arg(dir.path().join(format!("{cell}.mcap")))
            .args(["--cell", cell]);
        if images {
            cmd.arg("--mcap-images");
        }
        crate::helpers::run_ok(&mut cmd);
    }
    let rrd = dir.path().join("fused.rrd");
    let out = crate::helpers::run_ok(
        Command::new(env!("CARGO_BIN_EXE_deskrange"))
            .args(["fuse", "--from-mcap"])
            .arg(dir.path().join("a.mcap"))
            .arg(dir.path().join("b.mcap"))
            .args(["--output", "/dev/null", "--rerun"])
            .arg(format!("save={}", rrd.display())),
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("2 of 2 cameras placed") && stderr.contains("12 recorded frames"),
        "{stderr}"
    );
    let chunks = chunks(&rrd);
    let translations = rows::<rerun::components::Translation3D>(
        &chunks,
        rerun::Transform3D::descriptor_translation().component,
    );
    let k = rows::<rerun::components::PinholeProjection>(
        &chunks,
        rerun::Pinhole::descriptor_image_from_camera().component,
    );
    for cell in ["a", "b"] {
        let path = format!("world/cells/{cell}/camera");
        let t = &translations[&path];
        assert_eq!(t[0].0, None, "static");
        for (got, want) in t[0].1[0].0.0.iter().zip([0.0f32, 0.0, 0.6]) {
            assert!((got - want).abs() < 1e-6, "{cell}: {:?}", t[0].1[0].0.0);
        }
        let want = [900.0f32, 0.0, 0.0, 0.0, 900.0, 0.0, 639.5, 399.5, 1.0];
        let got = k[&path][0].1[0].0.0;
        assert!(
            got.iter().zip(want).all(|(g, w)| (g - w).abs() < 1e-4),
            "{cell}: {got:?}"
        );
    }
    // The frames are on the `time` timeline (a cell's frame has no fused frame number).
    let images_of = |cell: &str| {
        crate::rerun::encoded_images(&chunks, &format!("/world/cells/{cell}/camera/image"))
    };
    let a = images_of("a");
    assert_eq!(a.len(), 12, "one image per frame");
    assert!(a.iter().all(|jpeg| jpeg.starts_with(&[0xff, 0xd8])), "JPEG");
    assert!(images_of("b").is_empty());
    // The layout: the 3D world and one image view per cell, on that cell's camera.
    let views = crate::rerun::blueprint_view_names(&rrd);
    for (name, origin) in [
        ("World (every camera, fused)", "/world"),
        ("Camera a", "/world/cells/a/camera"),
        ("Camera b", "/world/cells/b/camera"),
    ] {
        assert!(
            views.iter().any(|(n, o)| n == name && o == origin),
            "{name} at {origin}: {views:?}"
        );
    }
}
