//! The fuzz targets, shared by the proptest harness (`tests/fuzz.rs`) and the long-run driver
//! (`src/bin/fuzz_drive.rs`): each takes arbitrary bytes and must return — `Ok`, or `Err` with a
//! parser's message — never panic or hang. `Err(Violation…)` marks a broken invariant (a NaN out
//! of the solver, a non-finite box out of a reader), which counts as a crash.
#![allow(dead_code)]

/// A broken invariant (as opposed to a refused input).
pub const VIOLATION: &str = "VIOLATION: ";

/// One target: its name, its seed inputs and the entry point.
pub struct Target {
    /// Short name (file names of saved inputs start with it).
    pub name: &'static str,
    /// Real inputs the mutations start from.
    pub seeds: &'static [&'static [u8]],
    /// The entry point: `Err` is a refused input, or a [`VIOLATION`].
    pub run: fn(&[u8]) -> Result<(), String>,
}

// The seeds (fuzz/seeds/<target>/, libFuzzer's starting corpus; the profile and detections are
// copies of the demo's).
pub const PROFILE: &str = include_str!("../../assets/demo/profile.toml");
pub const DETECTIONS: &str = include_str!("../../assets/demo/detections.jsonl");
pub const ROS: &str = include_str!("../../fuzz/seeds/ros_camera_info/camera_info.yaml");
pub const OPENCV: &str = include_str!("../../fuzz/seeds/opencv_yaml/opencv.yml");
pub const MOT: &str = include_str!("../../fuzz/seeds/mot/det.txt");
pub const YOLO: &str = include_str!("../../fuzz/seeds/yolo_txt/labels.txt");
/// Two detections of track 1 (see `solver`): on the desk, then lifted (its box wider).
/// `[598.5, 300.5, 686, 430.5]` on the desk, then `[590, 250, 694, 380]` in the air.
pub const SOLVER_SEED: &[u8] = include_bytes!("../../fuzz/seeds/solver/desk-then-air");

fn text(bytes: &[u8]) -> std::borrow::Cow<'_, str> {
    String::from_utf8_lossy(bytes)
}

fn finite_boxes(frames: &[deskrange::formats::FrameRecord], what: &str) -> Result<(), String> {
    for f in frames {
        for d in &f.detections {
            if !d.bbox_xyxy_px.iter().all(|v| v.is_finite()) {
                return Err(format!(
                    "{VIOLATION}{what} returned a non-finite box {:?}",
                    d.bbox_xyxy_px
                ));
            }
        }
    }
    Ok(())
}

fn profile(bytes: &[u8]) -> Result<(), String> {
    match deskrange::solver::Profile::load_str(&text(bytes)) {
        Ok((_, cal)) => {
            // A profile that loads gives a usable calibration: finite derived values.
            if !(cal.l_m().is_none_or(f64::is_finite) && cal.camera_height_m().is_finite()) {
                return Err(format!(
                    "{VIOLATION}a loaded profile has a non-finite L or H"
                ));
            }
            Ok(())
        }
        Err(e) => Err(e.to_string()),
    }
}

fn detections_jsonl(bytes: &[u8]) -> Result<(), String> {
    let t = text(bytes);
    let frames = deskrange::formats::read_frames(t.as_bytes()).map_err(|e| format!("{e:#}"))?;
    finite_boxes(&frames, "the JSONL reader")
}

fn mot(bytes: &[u8]) -> Result<(), String> {
    let frames =
        deskrange::detect::external::read_mot(bytes, "det.txt").map_err(|e| format!("{e:#}"))?;
    finite_boxes(&frames, "the MOT reader")
}

fn yolo_txt(bytes: &[u8]) -> Result<(), String> {
    let ctx = deskrange::detect::external::YoloTxtContext {
        image_wh: [1280, 800],
        names: vec!["cup".to_owned(), "hand".to_owned()],
    };
    let d = deskrange::detect::external::parse_yolo_txt(&text(bytes), "labels.txt", &ctx)
        .map_err(|e| format!("{e:#}"))?;
    finite_boxes(
        &[deskrange::formats::FrameRecord {
            frame: 0,
            time_s: None,
            capture_time_unix_s: None,
            detections: d,
        }],
        "the YOLO txt reader",
    )
}

/// The YAML (serde-saphyr) and JSON importers: intrinsics that are imported are finite.
fn intrinsics(bytes: &[u8], fallback_size: Option<(u32, u32)>) -> Result<(), String> {
    let (camera, _) = deskrange::intrinsics_io::import_intrinsics(&text(bytes), fallback_size)
        .map_err(|e| format!("{e:#}"))?;
    let k = [camera.fx_px, camera.fy_px, camera.cx_px, camera.cy_px];
    let d = camera.distortion.iter().flatten();
    if !k.iter().chain(d).all(|v| v.is_finite()) {
        return Err(format!(
            "{VIOLATION}the importer returned non-finite intrinsics {camera:?}"
        ));
    }
    Ok(())
}

fn ros_camera_info(bytes: &[u8]) -> Result<(), String> {
    intrinsics(bytes, None)
}

fn opencv_yaml(bytes: &[u8]) -> Result<(), String> {
    intrinsics(bytes, Some((640, 480)))
}

thread_local! {
    static CALIBRATION: deskrange::solver::Calibration = match deskrange::solver::Profile::load_str(PROFILE) {
        Ok((_, cal)) => cal,
        Err(e) => panic!("the demo profile: {e}"),
    };
}

/// Bytes per detection of the solver target: four `f64` (a box) and a byte for the desk/air hint
/// and the track.
const DETECTION_BYTES: usize = 33;

/// A sequence of up to eight detections, on a fresh solver (so a saved input replays alone):
/// each 33 bytes, four little-endian `f64` and a byte whose low bits give the hint (none, desk,
/// air) and the track (1 or 2).
fn solver(bytes: &[u8]) -> Result<(), String> {
    let mut solver = CALIBRATION.with(|c| deskrange::solver::Solver::new(c.clone()));
    let mut last = Ok(());
    for chunk in bytes.chunks(DETECTION_BYTES).take(8) {
        let mut b = [0.0f64; 4];
        for (k, v) in b.iter_mut().enumerate() {
            let mut raw = [0u8; 8];
            for (j, r) in raw.iter_mut().enumerate() {
                *r = chunk.get(8 * k + j).copied().unwrap_or(0);
            }
            *v = f64::from_le_bytes(raw);
        }
        let flags = chunk.get(32).copied().unwrap_or(0);
        let support = match flags % 3 {
            0 => None,
            1 => Some(deskrange::solver::Support::Desk),
            _ => Some(deskrange::solver::Support::Air),
        };
        let det = deskrange::solver::Detection {
            track_id: Some(1 + u64::from((flags >> 2) & 1)),
            bbox_xyxy_px: b,
            support,
        };
        last = match solver.solve(&det) {
            Ok(sol) => {
                if !(sol.depth.depth_m.is_finite()
                    && sol.depth.depth_m > 0.0
                    && sol.depth.sigma_depth_m.is_finite())
                {
                    return Err(format!(
                        "{VIOLATION}the solver returned depth {} ± {} for {b:?}",
                        sol.depth.depth_m, sol.depth.sigma_depth_m
                    ));
                }
                if let Some(p) = sol.position
                    && !(p
                        .point_in_world_m
                        .iter()
                        .chain(&p.point_in_camera_m)
                        .all(|v| v.is_finite())
                        && p.range_m.is_finite())
                {
                    return Err(format!(
                        "{VIOLATION}the solver returned a non-finite point {:?} (depth {} m) for {b:?}",
                        p.point_in_camera_m, sol.depth.depth_m
                    ));
                }
                Ok(())
            }
            Err(e) => Err(e.to_string()),
        };
    }
    last
}

// --- The parsers facing the network: seeds in fuzz/seeds/<target>/ ---

macro_rules! seed {
    ($target:literal, $name:literal) => {
        include_bytes!(concat!("../../fuzz/seeds/", $target, "/", $name))
    };
}

/// The `--serve-tcp` token this target's server expects.
pub const TOKEN: &str = "s3cret-token";

fn mjpeg_stream(bytes: &[u8]) -> Result<(), String> {
    let mut parts = 0usize;
    let mut total = 0usize;
    let r = deskrange::live::mjpeg::read_response(bytes, false, &mut |jpeg| {
        parts += 1;
        total += jpeg.len();
        true
    });
    // Every part's bytes came from the input.
    if total > bytes.len() {
        return Err(format!(
            "{VIOLATION}{parts} parts of {total} bytes out of {} input bytes",
            bytes.len()
        ));
    }
    match r {
        // The closing boundary: a stream that ended as it should.
        Ok(()) | Err(deskrange::live::mjpeg::MjpegError::Ended) => Ok(()),
        Err(e) => Err(e.to_string()),
    }
}

fn http_chunked(bytes: &[u8]) -> Result<(), String> {
    use std::io::Read as _;
    let Some((&kind, rest)) = bytes.split_first() else {
        return Err("empty".to_owned());
    };
    if kind % 2 == 1 {
        let t = text(rest);
        let _ = deskrange::live::http::percent_decode(&t);
        return deskrange::live::mjpeg::parse_url(&format!("http://{t}"))
            .map(|_| ())
            .map_err(|e| e.to_string());
    }
    let mut body = Vec::new();
    let read = deskrange::live::http::ChunkedReader::new(rest).read_to_end(&mut body);
    if body.len() > rest.len() {
        return Err(format!(
            "{VIOLATION}a chunked body of {} bytes out of {}",
            body.len(),
            rest.len()
        ));
    }
    read.map(|_| ()).map_err(|e| e.to_string())
}

fn foxglove_client(bytes: &[u8]) -> Result<(), String> {
    let Some((&kind, rest)) = bytes.split_first() else {
        return Err("empty".to_owned());
    };
    deskrange::sinks::foxglove_sink::parse_client_message(rest, kind % 2 == 1)
}

fn tcp_token(bytes: &[u8]) -> Result<(), String> {
    let verdict = deskrange::live::robot::check_token(bytes, TOKEN);
    // Admitted only when the first line is the token (line ends trimmed).
    let first = bytes.split(|&b| b == b'\n').next().unwrap_or_default();
    let line = first
        .iter()
        .rposition(|&b| b != b'\r')
        .map_or(&[][..], |i| first.get(..=i).unwrap_or_default());
    if verdict.is_ok() != (line == TOKEN.as_bytes()) {
        return Err(format!(
            "{VIOLATION}check_token said {verdict:?} for a first line {:?}",
            text(line)
        ));
    }
    verdict.map_err(str::to_owned)
}

fn valid_frames<'a>(
    frames: impl IntoIterator<Item = &'a deskrange::fuse::CellFrame>,
    what: &str,
) -> Result<(), String> {
    for f in frames {
        if !f.stamp_s.is_finite() {
            return Err(format!("{VIOLATION}{what} gave a stamp {}", f.stamp_s));
        }
        if let Some(o) = f.observations.iter().find(|o| !o.position.is_valid()) {
            return Err(format!(
                "{VIOLATION}{what} let through a position {:?}",
                o.position
            ));
        }
    }
    Ok(())
}

fn zenoh_payload(bytes: &[u8]) -> Result<(), String> {
    let n = usize::from(u16::from_le_bytes([
        bytes.first().copied().unwrap_or(0),
        bytes.get(1).copied().unwrap_or(0),
    ]));
    let rest = bytes.get(2..).unwrap_or_default();
    let (attachment, payload) = rest.split_at(n.min(rest.len()));
    let _ = deskrange::sinks::rmw_zenoh::attachment_source_timestamp_ns(attachment);
    let frame = deskrange::fuse::mcap_in::decode_detections("a", payload)?;
    valid_frames([&frame], "the Detection3DArray decoder")
}

fn fuse_mcap(bytes: &[u8]) -> Result<(), String> {
    let path = std::path::Path::new("cell.mcap");
    // The cameras `fuse --rerun` draws, read from the same bytes: every K it keeps positive and
    // finite, every pose finite.
    if let Ok((cameras, _)) = deskrange::fuse::cameras::cameras_of_recording(bytes, path, true) {
        for c in &cameras {
            if let Some(k) = &c.pinhole {
                let v = [k.fx_px, k.fy_px, k.cx_px, k.cy_px];
                if !(v.iter().all(|x| x.is_finite()) && k.fx_px > 0.0 && k.fy_px > 0.0) {
                    return Err(format!("{VIOLATION}the cameras reader kept a K {k:?}"));
                }
            }
            if let Some(t) = &c.world_from_camera {
                let finite = t.translation_m.iter().all(|x| x.is_finite())
                    && t.rotation.iter().flatten().all(|x| x.is_finite());
                if !finite {
                    return Err(format!("{VIOLATION}the cameras reader kept a pose {t:?}"));
                }
            }
        }
    }
    let frames =
        deskrange::fuse::mcap_in::frames_of_recording(bytes, path).map_err(|e| e.to_string())?;
    valid_frames(&frames, "the MCAP reader of `fuse`")
}

/// Run target `name` on `data` as the coverage-guided fuzzer does (`fuzz/`): a refused input
/// returns, a broken invariant panics (a crash to libFuzzer), as does an unknown name.
pub fn check(name: &str, data: &[u8]) {
    let Some(target) = TARGETS.iter().find(|t| t.name == name) else {
        panic!("no fuzz target {name}");
    };
    if let Err(e) = (target.run)(data)
        && e.starts_with(VIOLATION)
    {
        panic!("{e}");
    }
}

/// Every target.
pub const TARGETS: &[Target] = &[
    Target {
        name: "profile",
        seeds: &[PROFILE.as_bytes()],
        run: profile,
    },
    Target {
        name: "detections_jsonl",
        seeds: &[DETECTIONS.as_bytes()],
        run: detections_jsonl,
    },
    Target {
        name: "mot",
        seeds: &[MOT.as_bytes()],
        run: mot,
    },
    Target {
        name: "yolo_txt",
        seeds: &[YOLO.as_bytes()],
        run: yolo_txt,
    },
    Target {
        name: "ros_camera_info",
        seeds: &[ROS.as_bytes()],
        run: ros_camera_info,
    },
    Target {
        name: "opencv_yaml",
        seeds: &[OPENCV.as_bytes()],
        run: opencv_yaml,
    },
    Target {
        name: "solver",
        seeds: &[SOLVER_SEED],
        run: solver,
    },
    Target {
        name: "mjpeg_stream",
        // An MJPEG server's response: a Content-Length part, a part found by its end marker,
        // the closing boundary; the same chunked.
        seeds: &[
            seed!("mjpeg_stream", "multipart"),
            seed!("mjpeg_stream", "multipart-chunked"),
        ],
        run: mjpeg_stream,
    },
    Target {
        name: "http_chunked",
        // First byte even: a chunked body; odd: a URL's `user:pass@host:port/path`.
        seeds: &[
            seed!("http_chunked", "chunked"),
            seed!("http_chunked", "url"),
        ],
        run: http_chunked,
    },
    Target {
        name: "foxglove_client",
        // First byte even: a JSON text message, odd: a binary one.
        seeds: &[
            seed!("foxglove_client", "subscribe"),
            seed!("foxglove_client", "advertise"),
            seed!("foxglove_client", "message-data"),
        ],
        run: foxglove_client,
    },
    Target {
        name: "tcp_token",
        seeds: &[seed!("tcp_token", "token-line")],
        run: tcp_token,
    },
    Target {
        name: "zenoh_payload",
        // 2 bytes (the attachment's length, little-endian), rmw_zenoh's attachment, the CDR of
        // a `/a/detections` Detection3DArray.
        seeds: &[seed!("zenoh_payload", "detections-with-attachment")],
        run: zenoh_payload,
    },
    Target {
        name: "fuse_mcap",
        // The demo's 12 frames through `deskrange solve --mcap --cell a`.
        seeds: &[seed!("fuse_mcap", "demo-cell.mcap")],
        run: fuse_mcap,
    },
];
