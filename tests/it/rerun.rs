//! The Rerun log read back from real `.rrd` files (re_log_encoding's decoder): the 3D points
//! equal the solver's results, the camera equals the profile's, drops are counted instead of
//! blocking, bad destinations are named.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::float_cmp,
    clippy::needless_range_loop,
    missing_docs
)]

use crate::helpers::demo;
use std::collections::HashMap;
use std::io::BufReader;
use std::path::Path;
use std::process::Command;
use std::sync::Arc;

use deskrange::rerun_log::sdk as rerun;
use deskrange::rerun_log::{FrameLog, ImageMode, RerunLogger, RerunTarget};
use rerun::log::{Chunk, LogMsg};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_deskrange"))
}

/// Run `deskrange ARGS --rerun save=RRD`, which must succeed; its standard error.
fn run_logging(rrd: &Path, args: &[&str]) -> String {
    let out = bin()
        .args(args)
        .arg("--rerun")
        .arg(format!("save={}", rrd.display()))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{args:?}: {stderr}");
    stderr
}

/// `deskrange solve` on the demo's profile and detections, results to `results`, logged to `rrd`
/// with `extra` arguments; its stderr.
fn solve_demo(rrd: &Path, results: &Path, extra: &[&str]) -> String {
    let (profile, detections) = (demo("profile.toml"), demo("detections.jsonl"));
    let results = results.display().to_string();
    let mut args = vec![
        "solve",
        "--profile",
        &profile,
        "--detections",
        &detections,
        "--output",
        &results,
    ];
    args.extend_from_slice(extra);
    run_logging(rrd, &args)
}

/// Every data chunk of an `.rrd` file.
pub(crate) fn chunks(path: &Path) -> Vec<Chunk> {
    let file = std::fs::File::open(path).unwrap();
    let decoder = re_log_encoding::DecoderApp::decode_eager(BufReader::new(file)).unwrap();
    decoder
        .filter_map(|m| match m.unwrap() {
            LogMsg::ArrowMsg(_, arrow) => Some(Chunk::from_arrow_msg(&arrow).unwrap()),
            _ => None,
        })
        .collect()
}

/// Every encoded image (`EncodedImage`'s blob) logged at `entity` (e.g. `/world/camera/image`).
pub(crate) fn encoded_images(chunks: &[Chunk], entity: &str) -> Vec<Vec<u8>> {
    chunks
        .iter()
        .filter(|c| c.entity_path().to_string() == entity)
        .flat_map(|c| {
            c.iter_component::<rerun::components::Blob>(
                rerun::EncodedImage::descriptor_blob().component,
            )
            .flat_map(|b| b.iter().map(|blob| blob.0.to_vec()).collect::<Vec<_>>())
            .collect::<Vec<_>>()
        })
        .collect()
}

/// The rows of one component: `entity → [(frame, or None when static; the row's values)]`.
pub(crate) type Rows<C> = HashMap<String, Vec<(Option<i64>, Vec<C>)>>;

/// The rows of one component in every chunk.
pub(crate) fn rows<C: rerun::Component + Clone>(
    chunks: &[Chunk],
    component: rerun::ComponentIdentifier,
) -> Rows<C> {
    let mut out: Rows<C> = HashMap::new();
    for c in chunks {
        let entity = c.entity_path().to_string();
        let entity = entity.trim_start_matches('/').to_owned();
        let frames: Vec<Option<i64>> = c
            .iter_component_indices("frame".into(), component)
            .map(|(t, _)| (!c.is_static()).then(|| t.as_i64()))
            .collect();
        for (frame, values) in frames.into_iter().zip(c.iter_component::<C>(component)) {
            out.entry(entity.clone())
                .or_default()
                .push((frame, values.to_vec()));
        }
    }
    out
}

fn results(path: &Path) -> Vec<serde_json::Value> {
    crate::helpers::read_jsonl(path)
}

#[test]
fn smoothed_tracks_are_logged_beside_the_raw_ones() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("smooth.rrd");
    let out_jsonl = dir.path().join("results.jsonl");
    solve_demo(&rrd, &out_jsonl, &["--smooth", "--frame-rate", "30"]);
    let chunks = chunks(&rrd);
    let points = rows::<rerun::components::Position3D>(
        &chunks,
        rerun::Points3D::descriptor_positions().component,
    );
    let scalars =
        rows::<rerun::components::Scalar>(&chunks, rerun::Scalars::descriptor_scalars().component);
    let mut checked = 0;
    for r in results(&out_jsonl) {
        let (Some(id), Some(p)) = (
            r["track_id"].as_u64(),
            r["filtered_point_in_world_m"].as_array(),
        ) else {
            continue;
        };
        let frame = r["frame"].as_i64().unwrap();
        let logged = &points[&format!("world/objects/{id}/filtered")];
        let (_, values) = logged.iter().find(|(f, _)| *f == Some(frame)).unwrap();
        for k in 0..3 {
            let want = p[k].as_f64().unwrap();
            let got = f64::from(values[0].0[k]);
            assert!(
                (got - want).abs() <= 1e-6,
                "track {id} frame {frame}: {got} vs {want}"
            );
        }
        // The filtered depth series sits beside the raw one, within a few σ of it.
        let series = &scalars[&format!("plots/depth_m/{id}/filtered")];
        let (_, depth) = series.iter().find(|(f, _)| *f == Some(frame)).unwrap();
        let raw = r["depth_m"].as_f64().unwrap();
        assert!(
            (depth[0].0.0 - raw).abs() < 0.05,
            "{} vs {raw}",
            depth[0].0.0
        );
        checked += 1;
    }
    assert!(checked >= 40, "only {checked} filtered points");
    let strips = rows::<rerun::components::LineStrip3D>(
        &chunks,
        rerun::LineStrips3D::descriptor_strips().component,
    );
    assert!(
        strips.keys().any(|k| k.ends_with("/filtered/trajectory")),
        "no filtered trajectory"
    );
    // The carried cup's predicted end, with its σ circle, while it moves; its rows carry the σ.
    let ends: Vec<serde_json::Value> = results(&out_jsonl)
        .into_iter()
        .filter(|r| r.get("motion_end_in_world_m").is_some())
        .collect();
    assert!(!ends.is_empty(), "no predicted end in the demo");
    for r in &ends {
        let s = r["sigma_motion_end_m"].as_f64().unwrap();
        let t = r["sigma_motion_end_time_s"].as_f64().unwrap();
        assert!(s > 0.0 && s.is_finite() && t > 0.0 && t.is_finite(), "{r}");
    }
    assert!(strips.keys().any(|k| k.ends_with("/motion_end/sigma")));
}

#[test]
fn solve_log_holds_the_solvers_points_and_the_profiles_camera() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("solve.rrd");
    let out_jsonl = dir.path().join("results.jsonl");
    let stderr = solve_demo(&rrd, &out_jsonl, &[]);
    assert!(stderr.contains("12 frames logged, 0 dropped"), "{stderr}");
    let chunks = chunks(&rrd);
    let rows_read = results(&out_jsonl);

    // Each object's point, at its frame, is the solver's point_in_world_m (f32 in the log).
    let points = rows::<rerun::components::Position3D>(
        &chunks,
        rerun::Points3D::descriptor_positions().component,
    );
    let mut checked = 0;
    for r in &rows_read {
        let (Some(id), Some(p)) = (r["track_id"].as_u64(), r["point_in_world_m"].as_array()) else {
            continue;
        };
        let frame = r["frame"].as_i64().unwrap();
        let logged = &points[&format!("world/objects/{id}")];
        let (_, values) = logged.iter().find(|(f, _)| *f == Some(frame)).unwrap();
        assert_eq!(values.len(), 1);
        for k in 0..3 {
            let want = p[k].as_f64().unwrap();
            let got = f64::from(values[0].0[k]);
            assert!(
                (got - want).abs() <= 1e-6 * want.abs().max(1.0),
                "track {id} frame {frame}: {got} vs {want}"
            );
        }
        checked += 1;
    }
    assert!(checked >= 40, "only {checked} points checked");
    // One point per track per frame, no more.
    let logged: usize = points
        .iter()
        .filter(|(e, _)| e.starts_with("world/objects/") && *e != "world/objects/untracked")
        .map(|(_, v)| v.len())
        .sum();
    assert_eq!(logged, checked);

    // The depth series equal depth_m.
    let scalars =
        rows::<rerun::components::Scalar>(&chunks, rerun::Scalars::descriptor_scalars().component);
    for r in rows_read.iter().filter(|r| r["status"] == "ok") {
        let id = r["track_id"].as_u64().unwrap();
        let frame = r["frame"].as_i64().unwrap();
        let series = &scalars[&format!("plots/depth_m/{id}")];
        let (_, v) = series.iter().find(|(f, _)| *f == Some(frame)).unwrap();
        assert_eq!(v[0].0.0, r["depth_m"].as_f64().unwrap());
    }

    // The camera: world_from_camera of the profile (H = 0.6 m, θ = 35°, X = 0, no roll) by the
    // file contract's formula, and K.
    let (h, th) = (0.6f64, 35f64.to_radians());
    let translations = rows::<rerun::components::Translation3D>(
        &chunks,
        rerun::Transform3D::descriptor_translation().component,
    );
    let t = &translations["world/camera"];
    assert_eq!(t.len(), 1);
    assert_eq!(t[0].0, None, "the camera is static");
    assert_eq!(t[0].1[0].0.0, [0.0, 0.0, h as f32]);
    let mats = rows::<rerun::components::TransformMat3x3>(
        &chunks,
        rerun::Transform3D::descriptor_mat3x3().component,
    );
    let m = mats["world/camera"][0].1[0].0.0;
    // Columns: the camera's x, y, z axes in the world.
    let want = [
        0.0,
        -1.0,
        0.0, //
        -th.sin(),
        0.0,
        -th.cos(), //
        th.cos(),
        0.0,
        -th.sin(),
    ];
    for k in 0..9 {
        assert!(
            (f64::from(m[k]) - want[k]).abs() < 1e-6,
            "mat3x3[{k}] {} vs {}",
            m[k],
            want[k]
        );
    }
    let k = rows::<rerun::components::PinholeProjection>(
        &chunks,
        rerun::Pinhole::descriptor_image_from_camera().component,
    );
    let k = k["world/camera"][0].1[0].0.0;
    assert_eq!(k, [900.0, 0.0, 0.0, 0.0, 900.0, 0.0, 639.5, 399.5, 1.0]);

    // Boxes: as many per frame as detections, the label with the distance.
    let labels =
        rows::<rerun::components::Text>(&chunks, rerun::Boxes2D::descriptor_labels().component);
    let boxes = &labels["world/camera/image/detections"];
    assert_eq!(boxes.len(), 12);
    let first = boxes.iter().find(|(f, _)| *f == Some(0)).unwrap();
    assert_eq!(first.1.len(), 4);
    // Short labels in the view, the full text as the boxes' description (hover, selection).
    assert!(
        first
            .1
            .iter()
            .any(|t| t.as_str().starts_with("#3 ") && t.as_str().ends_with(" m")),
        "{:?}",
        first.1
    );
    let described = rows::<rerun::components::Text>(&chunks, "description".into());
    let first = described["world/camera/image/detections"]
        .iter()
        .find(|(f, _)| *f == Some(0))
        .unwrap();
    assert!(
        first
            .1
            .iter()
            .any(|t| t.as_str().starts_with("cup #3 ") && t.as_str().ends_with("(desk)")),
        "{:?}",
        first.1
    );
    // The marker and the table grid are there, logged once as statics.
    let strips = rows::<rerun::components::LineStrip3D>(
        &chunks,
        rerun::LineStrips3D::descriptor_strips().component,
    );
    for path in ["world/table", "world/marker"] {
        let logged = strips
            .get(path)
            .unwrap_or_else(|| panic!("{path} is not in the recording"));
        assert_eq!(logged.len(), 1, "{path}: {} rows", logged.len());
        assert!(logged[0].0.is_none(), "{path} is not static");
    }
    assert!(strips["world/table"][0].1.len() > 10);
    let marker = &strips["world/marker"][0].1[0].0;
    // The marker lies on the table, 0.1 m wide.
    assert!(marker.iter().all(|p| p.z().abs() < 1e-6));
    let w =
        ((marker[0].x() - marker[1].x()).powi(2) + (marker[0].y() - marker[1].y()).powi(2)).sqrt();
    assert!((w - 0.1).abs() < 1e-4, "marker width {w}");
}

/// `detect` on the demo frames (workspace backend) into `rrd`, with `extra` arguments.
/// With `[robot]` the recording's world is the robot's base frame: its axes at the origin
/// (`world/robot_base`, labelled with the frame's name), the table World frame's axes where
/// `robot_from_world` puts them (`world/table/axes`), and the objects' points in the robot's frame.
#[test]
fn with_a_robot_the_base_and_the_table_frame_are_drawn() {
    let dir = tempfile::tempdir().unwrap();
    let (s, c) = 120f64.to_radians().sin_cos();
    let robot_from_world = [
        c, -s, 0.0, 0.42, s, c, 0.0, -0.10, 0.0, 0.0, 1.0, -0.05, 0.0, 0.0, 0.0, 1.0,
    ];
    let profile = dir.path().join("robot.toml");
    let text = std::fs::read_to_string(demo("profile.toml")).unwrap();
    std::fs::write(
        &profile,
        format!("{text}\n[robot]\nframe = \"ur5_base\"\nrobot_from_world = {robot_from_world:?}\n"),
    )
    .unwrap();
    let rrd = dir.path().join("robot.rrd");
    run_logging(
        &rrd,
        &[
            "solve",
            "--profile",
            profile.to_str().unwrap(),
            "--detections",
            &demo("detections.jsonl"),
            "--output",
            dir.path().join("r.jsonl").to_str().unwrap(),
        ],
    );
    let logged = chunks(&rrd);
    let vectors = rows::<rerun::components::Vector3D>(
        &logged,
        rerun::Arrows3D::descriptor_vectors().component,
    );
    let origins = rows::<rerun::components::Position3D>(
        &logged,
        rerun::Arrows3D::descriptor_origins().component,
    );
    let labels =
        rows::<rerun::components::Text>(&logged, rerun::Arrows3D::descriptor_labels().component);
    let base = &vectors["world/robot_base"];
    assert_eq!(base.len(), 1);
    assert!(base[0].0.is_none(), "static");
    let v: Vec<[f32; 3]> = base[0].1.iter().map(|v| v.0.0).collect();
    assert_eq!(v, [[0.15, 0.0, 0.0], [0.0, 0.15, 0.0], [0.0, 0.0, 0.15]]);
    assert_eq!(labels["world/robot_base"][0].1[0].as_str(), "ur5_base x");
    // The table frame: at robot_from_world's translation, its x axis turned 120° about z.
    let table = &vectors["world/table/axes"][0].1;
    let x = table[0].0.0;
    assert!(
        (f64::from(x[0]) - 0.1 * c).abs() < 1e-6 && (f64::from(x[1]) - 0.1 * s).abs() < 1e-6,
        "{x:?}"
    );
    assert_eq!(table[2].0.0, [0.0, 0.0, 0.1]);
    let o = origins["world/table/axes"][0].1[0].0;
    assert_eq!([o.x(), o.y(), o.z()], [0.42, -0.10, -0.05]);
    // Without [robot] neither is logged (the demo's recording).
    let plain = dir.path().join("plain.rrd");
    solve_demo(&plain, &dir.path().join("p.jsonl"), &[]);
    let vectors = rows::<rerun::components::Vector3D>(
        &chunks(&plain),
        rerun::Arrows3D::descriptor_vectors().component,
    );
    assert!(!vectors.contains_key("world/robot_base") && !vectors.contains_key("world/table/axes"));
}

fn detect_demo(dir: &Path, rrd: &Path, extra: &[&str]) {
    let out_jsonl = dir.join("d.jsonl").display().to_string();
    let mut args = vec![
        "detect",
        "--images",
        "",
        "--backend",
        "workspace",
        "--no-hands",
        "--background",
        "",
        "--output",
        &out_jsonl,
    ];
    let (images, background) = (demo(""), demo("background/empty.png"));
    args[2] = &images;
    args[7] = &background;
    args.extend_from_slice(extra);
    run_logging(rrd, &args);
}

#[test]
fn detect_logs_jpeg_frames_with_boxes() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("detect.rrd");
    let profile = demo("profile.toml");
    detect_demo(
        dir.path(),
        &rrd,
        &["--profile", &profile, "--rerun-images", "jpeg"],
    );
    let chunks = chunks(&rrd);
    let blobs =
        rows::<rerun::components::Blob>(&chunks, rerun::EncodedImage::descriptor_blob().component);
    let images = &blobs["world/camera/image"];
    assert_eq!(images.len(), 12);
    let jpeg = image::load_from_memory(&images[0].1[0].0).unwrap();
    assert_eq!((jpeg.width(), jpeg.height()), (1280, 800));
    let pts = rows::<rerun::components::Position3D>(
        &chunks,
        rerun::Points3D::descriptor_positions().component,
    );
    assert!(pts.keys().any(|k| k.starts_with("world/objects/")));
}

#[test]
#[ignore = "needs ffmpeg with libx264 on PATH"]
fn h264_keeps_every_frame_as_a_decodable_video_stream() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("video.rrd");
    detect_demo(dir.path(), &rrd, &["--rerun-images", "h264"]);
    let chunks = chunks(&rrd);
    let samples = rows::<rerun::components::VideoSample>(
        &chunks,
        rerun::VideoStream::descriptor_sample().component,
    );
    let mut samples = samples["world/camera/image"].clone();
    samples.sort_by_key(|(frame, _)| *frame);
    // One sample per frame, at that frame, each an Annex B access unit; the first a keyframe
    // with its SPS (NAL type 7) and IDR slice (type 5).
    let frames: Vec<Option<i64>> = samples.iter().map(|(f, _)| *f).collect();
    assert_eq!(frames, (0..12).map(Some).collect::<Vec<_>>());
    let nal_types = |b: &[u8]| -> Vec<u8> {
        b.windows(4)
            .filter(|w| w[..3] == [0, 0, 1])
            .map(|w| w[3] & 0x1F)
            .collect()
    };
    let first = &samples[0].1[0].0.0;
    assert!(nal_types(first).contains(&7) && nal_types(first).contains(&5));
    let codecs = rows::<rerun::components::VideoCodec>(
        &chunks,
        rerun::VideoStream::descriptor_codec().component,
    );
    assert_eq!(
        codecs["world/camera/image"][0].1,
        vec![rerun::components::VideoCodec::H264]
    );
    // FFmpeg decodes the samples back into the 12 frames, close to the originals.
    let stream = dir.path().join("frames.h264");
    let bytes: Vec<u8> = samples
        .iter()
        .flat_map(|(_, v)| v[0].0.0.to_vec())
        .collect();
    std::fs::write(&stream, &bytes).unwrap();
    let decoded = crate::helpers::run_ok(
        Command::new("ffmpeg")
            .args(["-hide_banner", "-loglevel", "error", "-f", "h264", "-i"])
            .arg(&stream)
            .args(["-f", "rawvideo", "-pix_fmt", "rgb24", "pipe:1"]),
    );
    let frame_bytes = 1280 * 800 * 3;
    assert_eq!(decoded.stdout.len(), 12 * frame_bytes);
    for i in 0..12 {
        let original = image::open(demo(&format!("frame_{i:04}.png")))
            .unwrap()
            .to_rgb8();
        let got = &decoded.stdout[i * frame_bytes..(i + 1) * frame_bytes];
        let mse: f64 = original
            .as_raw()
            .iter()
            .zip(got)
            .map(|(a, b)| (f64::from(*a) - f64::from(*b)).powi(2))
            .sum::<f64>()
            / frame_bytes as f64;
        let psnr = 10.0 * (255.0f64.powi(2) / mse.max(1e-9)).log10();
        assert!(psnr > 30.0, "frame {i}: PSNR {psnr:.1} dB");
    }
}

fn frame(w: u32, h: u32, index: usize) -> Arc<deskrange::source::Frame> {
    Arc::new(deskrange::source::Frame {
        index,
        width_px: w,
        height_px: h,
        rgba: vec![(index % 251) as u8; (w * h * 4) as usize],
    })
}

#[test]
fn a_full_queue_drops_and_counts_instead_of_waiting() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("drops.rrd");
    let logger =
        RerunLogger::start_with(&RerunTarget::Save(rrd.clone()), ImageMode::Jpeg, 1, true).unwrap();
    let mut accepted = 0;
    for i in 0..60 {
        if logger.try_log(FrameLog {
            frame: i,
            time_s: Some(i as f64 / 30.0),
            capture_time_unix_s: None,
            image: Some(frame(1280, 800, i as usize)),
            detections: Vec::new(),
            results: Vec::new(),
        }) {
            accepted += 1;
        }
    }
    let counts = logger.finish().unwrap();
    assert_eq!(counts.logged, accepted);
    assert_eq!(counts.logged + counts.dropped, 60);
    assert!(
        counts.dropped > 0,
        "JPEG encoding 60 HD frames cannot keep up with a loop"
    );
    let blobs = rows::<rerun::components::Blob>(
        &chunks(&rrd),
        rerun::EncodedImage::descriptor_blob().component,
    );
    assert_eq!(blobs["world/camera/image"].len() as u64, counts.logged);
}

#[test]
fn raw_images_are_exact() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("raw.rrd");
    let logger = RerunLogger::start(&RerunTarget::Save(rrd.clone()), ImageMode::Raw).unwrap();
    let f = frame(64, 48, 7);
    logger
        .log(FrameLog {
            frame: 3,
            time_s: None,
            capture_time_unix_s: None,
            image: Some(Arc::clone(&f)),
            detections: Vec::new(),
            results: Vec::new(),
        })
        .unwrap();
    logger.finish().unwrap();
    let buffers = rows::<rerun::components::ImageBuffer>(
        &chunks(&rrd),
        rerun::Image::descriptor_buffer().component,
    );
    let (at, b) = &buffers["world/camera/image"][0];
    assert_eq!(*at, Some(3));
    let bytes: &[u8] = &b[0].0.0;
    assert_eq!(bytes, f.rgba.as_slice());
}

#[test]
fn destinations_parse_and_bad_ones_are_named() {
    assert_eq!("spawn".parse::<RerunTarget>(), Ok(RerunTarget::Spawn));
    assert_eq!(
        "connect".parse::<RerunTarget>(),
        Ok(RerunTarget::Connect(
            deskrange::rerun_log::DEFAULT_URL.to_owned()
        ))
    );
    assert_eq!(
        "connect=rerun+http://10.0.0.2:9876/proxy".parse::<RerunTarget>(),
        Ok(RerunTarget::Connect(
            "rerun+http://10.0.0.2:9876/proxy".to_owned()
        ))
    );
    assert_eq!(
        "save=a.rrd".parse::<RerunTarget>(),
        Ok(RerunTarget::Save("a.rrd".into()))
    );
    for bad in ["", "save", "save=", "spawn=x", "viewer"] {
        let e = bad.parse::<RerunTarget>().unwrap_err();
        assert!(e.contains("expected spawn, connect"), "{bad:?}: {e}");
    }
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("not-a-dir");
    std::fs::write(&file, "x").unwrap();
    let e = RerunLogger::start(&RerunTarget::Save(file.join("x.rrd")), ImageMode::Off).unwrap_err();
    assert!(format!("{e:#}").contains("not-a-dir"), "{e:#}");
    let e =
        RerunLogger::start(&RerunTarget::Connect("not a url".into()), ImageMode::Off).unwrap_err();
    assert!(format!("{e:#}").contains("not a url"), "{e:#}");
    // The CLI names the flag's problem.
    let out = bin()
        .args([
            "solve",
            "--profile",
            "p",
            "--detections",
            "d",
            "--rerun",
            "viewer",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("expected spawn, connect"));
}

#[test]
fn live_replay_logs_to_rerun_without_blocking() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("live.rrd");
    let unix_ns = || {
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos() as i64
    };
    let started_ns = unix_ns();
    let stderr = run_logging(
        &rrd,
        &[
            "live",
            "--replay",
            &demo(""),
            "--replay-fps",
            "30",
            "--frames",
            "20",
            "--profile",
            &demo("profile.toml"),
            "--background",
            &demo("background/empty.png"),
            "--no-hands",
        ],
    );
    assert!(stderr.contains("20 frames processed"), "{stderr}");
    // The summary's latency percentiles, from decode to the last output.
    let line = stderr
        .lines()
        .find(|l| l.starts_with("latency from decode to the last output: p50 "))
        .unwrap_or_else(|| panic!("no latency line: {stderr}"));
    let ms: Vec<f64> = line
        .split_whitespace()
        .filter_map(|w| w.parse::<f64>().ok())
        .collect();
    assert!(ms.len() >= 3 && ms[0] > 0.0 && ms[1] >= ms[0], "{line}");
    assert!(line.ends_with("over 20 frames"), "{line}");
    let c = chunks(&rrd);
    let labels = rows::<rerun::components::Text>(&c, rerun::Boxes2D::descriptor_labels().component);
    let logged = labels["world/camera/image/detections"].len();
    // Frames are logged or dropped (counted), never waited for.
    assert!(logged > 0 && logged <= 20, "{logged}");
    assert!(
        stderr.contains(&format!("{logged} frames logged")),
        "{stderr}"
    );
    // Every logged frame is on the wall-clock timeline too, at its capture time: within the run,
    // in frame order.
    let ended_ns = unix_ns();
    let component = rerun::Boxes2D::descriptor_labels().component;
    let mut stamps: Vec<(i64, i64)> = c
        .iter()
        .filter(|c| {
            c.entity_path()
                .to_string()
                .ends_with("world/camera/image/detections")
        })
        .flat_map(|c| {
            let frames: Vec<i64> = c
                .iter_component_indices("frame".into(), component)
                .map(|(t, _)| t.as_i64())
                .collect();
            let times: Vec<i64> = c
                .iter_component_indices(deskrange::rerun_log::CAPTURE_TIMELINE.into(), component)
                .map(|(t, _)| t.as_i64())
                .collect();
            assert_eq!(frames.len(), times.len(), "a frame without a capture time");
            frames.into_iter().zip(times).collect::<Vec<_>>()
        })
        .collect();
    assert_eq!(stamps.len(), logged);
    stamps.sort_unstable();
    for w in stamps.windows(2) {
        assert!(w[0].1 < w[1].1, "capture times out of order: {w:?}");
    }
    for (frame, t) in &stamps {
        assert!(
            (started_ns..=ended_ns).contains(t),
            "frame {frame}: {t} not within the run {started_ns}..{ended_ns}"
        );
    }
}

/// The class identifiers of the views in the blueprint stores of an `.rrd` file (`3D`, `2D`,
/// `TimeSeries`, `TextLog`, …), read back by Rerun's own decoder.
fn blueprint_views(path: &Path) -> Vec<String> {
    view_paths(&blueprint_chunks(path))
        .into_iter()
        .map(|(_, class)| class)
        .collect()
}

/// The names and space origins of the views in the blueprint stores of an `.rrd` file.
pub(crate) fn blueprint_view_names(path: &Path) -> Vec<(String, String)> {
    use rerun::components::Name;
    let chunks = blueprint_chunks(path);
    let mut names = HashMap::new();
    let mut origins = HashMap::new();
    for chunk in &chunks {
        let entity = chunk.entity_path().to_string();
        for batch in chunk.iter_component::<Name>("ViewBlueprint:display_name".into()) {
            names.extend(batch.iter().map(|n| (entity.clone(), n.to_string())));
        }
        for batch in chunk.iter_component::<rerun::blueprint::components::ViewOrigin>(
            "ViewBlueprint:space_origin".into(),
        ) {
            origins.extend(batch.iter().map(|o| (entity.clone(), o.0.to_string())));
        }
    }
    names
        .into_iter()
        .map(|(entity, name)| {
            let origin = origins.get(&entity).cloned().unwrap_or_default();
            (name, origin)
        })
        .collect()
}

/// The chunks of the blueprint stores of an `.rrd` file.
fn blueprint_chunks(path: &Path) -> Vec<Chunk> {
    let file = std::fs::File::open(path).unwrap();
    let decoder = re_log_encoding::DecoderApp::decode_eager(BufReader::new(file)).unwrap();
    decoder
        .filter_map(|msg| match msg.unwrap() {
            LogMsg::ArrowMsg(store, arrow) if store.kind() == rerun::StoreKind::Blueprint => {
                Some(Chunk::from_arrow_msg(&arrow).unwrap())
            }
            _ => None,
        })
        .collect()
}

/// Each view of a blueprint: its entity path (`/view/<id>`) and class identifier.
fn view_paths(chunks: &[Chunk]) -> Vec<(String, String)> {
    use rerun::blueprint::components::ViewClass;
    let mut views = Vec::new();
    for chunk in chunks {
        for batch in chunk.iter_component::<ViewClass>("ViewBlueprint:class_identifier".into()) {
            views.extend(
                batch
                    .iter()
                    .map(|v| (chunk.entity_path().to_string(), v.0.to_string())),
            );
        }
    }
    views
}

/// Every recording starts with deskrange's layout: one 3D view, one 2D view, exactly one
/// time-series view (and the event log), with events and short labels in the data.
#[test]
fn recordings_carry_the_cell_layout_and_events() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("solve.rrd");
    solve_demo(&rrd, &dir.path().join("results.jsonl"), &[]);
    let mut views = blueprint_views(&rrd);
    views.sort();
    assert_eq!(views, ["2D", "3D", "TextLog", "TimeSeries"], "{views:?}");
    let chunks = chunks(&rrd);
    let events = rows::<rerun::components::Text>(&chunks, "TextLog:text".into());
    let texts: Vec<String> = events
        .get("events")
        .into_iter()
        .flatten()
        .flat_map(|(_, v)| v.iter().map(|t| t.0.to_string()))
        .collect();
    assert!(
        texts.iter().any(|t| t.contains("appeared")),
        "no track events: {texts:?}"
    );
    let labels = rows::<rerun::components::Text>(&chunks, "Boxes2D:labels".into());
    let boxes = labels.get("world/camera/image/detections").unwrap();
    let (_, first) = boxes.iter().find(|(_, v)| !v.is_empty()).unwrap();
    let label = first[0].0.to_string();
    assert!(label.starts_with('#') && label.ends_with(" m"), "{label}");
    let described = rows::<rerun::components::Text>(&chunks, "description".into());
    assert!(described.contains_key("world/camera/image/detections"));
    // The depth plot's legend is off (it covered the plot), set on that view; the series carry
    // the track's name for hovering.
    let blueprint = blueprint_chunks(&rrd);
    let (series_view, _) = view_paths(&blueprint)
        .into_iter()
        .find(|(_, class)| class == "TimeSeries")
        .unwrap();
    let legend: Vec<bool> = blueprint
        .iter()
        .filter(|c| c.entity_path().to_string() == format!("{series_view}/PlotLegend"))
        .flat_map(|c| {
            c.iter_component::<rerun::components::Visible>("PlotLegend:visible".into())
                .flat_map(|b| b.iter().map(|v| v.0.0).collect::<Vec<_>>())
                .collect::<Vec<_>>()
        })
        .collect();
    assert_eq!(legend, [false], "{series_view}");
    let names = rows::<rerun::components::Name>(&chunks, "SeriesLines:names".into());
    let depth_series: Vec<&String> = names
        .keys()
        .filter(|k| k.starts_with("plots/depth_m/") && k.matches('/').count() == 2)
        .collect();
    assert!(!depth_series.is_empty(), "{:?}", names.keys());
    for entity in depth_series {
        let id = entity.rsplit('/').next().unwrap();
        let (frame, name) = &names[entity][0];
        assert_eq!(frame, &None, "{entity}: static");
        assert_eq!(name[0].0.as_str(), format!("#{id}"), "{entity}");
        let band = &names[&format!("{entity}/plus_2_sigma")][0].1[0];
        assert_eq!(band.0.as_str(), format!("#{id} +2σ"));
    }
}

/// `--rerun-blueprint` sends the user's own layout instead.
#[test]
fn a_users_blueprint_replaces_the_default() {
    let dir = tempfile::tempdir().unwrap();
    // A blueprint file of the user's: here, made with the SDK as the viewer saves one.
    let rbl = dir.path().join("mine.rbl");
    let rec = rerun::RecordingStreamBuilder::new("deskrange")
        .save(&rbl)
        .unwrap();
    rerun::blueprint::Blueprint::new(rerun::blueprint::Spatial2DView::new("only the image"))
        .send(&rec, rerun::blueprint::BlueprintActivation::default())
        .unwrap();
    rec.flush_blocking().unwrap();
    drop(rec);
    let rrd = dir.path().join("solve.rrd");
    solve_demo(
        &rrd,
        &dir.path().join("results.jsonl"),
        &["--rerun-blueprint", &rbl.display().to_string()],
    );
    assert_eq!(blueprint_views(&rrd), ["2D"]);
    // A file that is not a blueprint is named.
    std::fs::write(dir.path().join("bad.rbl"), b"not a blueprint").unwrap();
    let out = bin()
        .args(["solve", "--profile", &demo("profile.toml"), "--detections"])
        .arg(demo("detections.jsonl"))
        .arg("--rerun")
        .arg(format!("save={}", dir.path().join("x.rrd").display()))
        .arg("--rerun-blueprint")
        .arg(dir.path().join("bad.rbl"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("bad.rbl"), "{stderr}");
}
