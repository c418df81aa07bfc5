//! Live sources against a loopback MJPEG server written here (it stops mid-stream and comes
//! back, sends a corrupt part, outpaces a slow consumer), results out over TCP and UDP, and
//! `deskrange live` end to end.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::float_cmp,
    missing_docs
)]

use std::io::{BufRead, BufReader, Write};
use std::net::{TcpListener, TcpStream, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use crate::clips;

use deskrange::live::{LiveStatus, mjpeg, robot};

fn jpeg_of(img: &image::RgbImage) -> Vec<u8> {
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 92)
        .encode_image(img)
        .unwrap();
    out
}

/// What one connection of the test server sends.
#[derive(Clone)]
enum Plan {
    /// `n` frames, `Content-Length` on every other one, then cut mid-frame.
    FramesThenCut(usize),
    /// A corrupt part, then frames until the client goes away.
    CorruptThenForever,
}

/// A loopback MJPEG server: connection `i` follows `plans[i]` (the last plan repeats).
fn serve(frames: Vec<Vec<u8>>, plans: Vec<Plan>, interval: Duration) -> (String, Arc<AtomicBool>) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}/stream", listener.local_addr().unwrap());
    let done = Arc::new(AtomicBool::new(false));
    let stop = done.clone();
    std::thread::spawn(move || {
        for (i, conn) in listener.incoming().enumerate() {
            if stop.load(Ordering::Relaxed) {
                break;
            }
            let Ok(mut s) = conn else { continue };
            let mut req = BufReader::new(s.try_clone().unwrap());
            let mut line = String::new();
            while req.read_line(&mut line).unwrap_or(0) > 2 {
                line.clear();
            }
            let _ = write!(
                s,
                "HTTP/1.1 200 OK\r\nContent-Type: multipart/x-mixed-replace; boundary=frame\r\n\r\n"
            );
            let plan = plans.get(i).or(plans.last()).cloned().unwrap();
            let part = |s: &mut TcpStream, k: usize, with_len: bool| -> std::io::Result<()> {
                let j = &frames[k % frames.len()];
                if with_len {
                    write!(
                        s,
                        "--frame\r\nContent-Type: image/jpeg\r\nContent-Length: {}\r\n\r\n",
                        j.len()
                    )?;
                } else {
                    write!(s, "--frame\r\nContent-Type: image/jpeg\r\n\r\n")?;
                }
                s.write_all(j)?;
                s.write_all(b"\r\n")
            };
            match plan {
                Plan::FramesThenCut(n) => {
                    for k in 0..n {
                        if part(&mut s, k, k % 2 == 0).is_err() {
                            break;
                        }
                        std::thread::sleep(interval);
                    }
                    // Half a frame, then the cable is pulled.
                    let j = &frames[0];
                    let _ = write!(s, "--frame\r\nContent-Length: {}\r\n\r\n", j.len());
                    let _ = s.write_all(&j[..j.len() / 2]);
                }
                Plan::CorruptThenForever => {
                    let _ = write!(s, "--frame\r\nContent-Length: 10\r\n\r\nnot a jpeg\r\n");
                    for k in 0.. {
                        if stop.load(Ordering::Relaxed) || part(&mut s, k, true).is_err() {
                            break;
                        }
                        std::thread::sleep(interval);
                    }
                }
            }
        }
    });
    (url, done)
}

fn demo_frames() -> Vec<Vec<u8>> {
    (0..3)
        .map(|i| {
            jpeg_of(
                &image::load_from_memory(deskrange::ui::demo::FRAMES[i])
                    .unwrap()
                    .to_rgb8(),
            )
        })
        .collect()
}

#[test]
fn a_stream_that_dies_is_retried_and_comes_back() {
    let (url, done) = serve(
        demo_frames(),
        vec![Plan::FramesThenCut(5), Plan::CorruptThenForever],
        Duration::from_millis(20),
    );
    let live = mjpeg::open(&url).unwrap();
    let mut got = 0;
    let mut saw_retry = false;
    let deadline = Instant::now() + Duration::from_secs(20);
    while Instant::now() < deadline && (got < 12 || !saw_retry) {
        if let LiveStatus::Retrying { .. } = live.status() {
            saw_retry = true;
        }
        if let Some(f) = live.wait(Duration::from_millis(50)) {
            assert_eq!((f.frame.width_px, f.frame.height_px), (1280, 800));
            got += 1;
        }
    }
    assert!(saw_retry, "the cut was reported");
    assert!(got >= 12, "frames from both connections: {got}");
    assert!(live.stats.reconnects.load(Ordering::Relaxed) >= 1);
    assert_eq!(
        live.stats.corrupt.load(Ordering::Relaxed),
        1,
        "the corrupt part is skipped and counted"
    );
    assert_eq!(live.status(), LiveStatus::Streaming);
    live.stop();
    done.store(true, Ordering::Relaxed);
}

#[test]
fn a_slow_consumer_gets_the_newest_frame_and_drops_are_counted() {
    let (url, done) = serve(
        demo_frames(),
        vec![Plan::CorruptThenForever],
        Duration::from_millis(5),
    );
    let live = mjpeg::open(&url).unwrap();
    let first = live.wait(Duration::from_secs(10)).expect("a first frame");
    std::thread::sleep(Duration::from_millis(500));
    let later = live.wait(Duration::from_secs(5)).expect("a later frame");
    assert!(
        later.seq > first.seq + 1,
        "{} then {}",
        first.seq,
        later.seq
    );
    assert!(live.stats.dropped.load(Ordering::Relaxed) >= 1);
    live.stop();
    done.store(true, Ordering::Relaxed);
}

#[test]
fn a_server_that_is_not_there_is_reported_not_fatal() {
    // A port nobody listens on.
    let port = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let live = mjpeg::open(&format!("http://127.0.0.1:{port}/")).unwrap();
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        if let LiveStatus::Retrying { error, .. } = live.status() {
            assert!(error.contains("connecting to 127.0.0.1"), "{error}");
            break;
        }
        assert!(Instant::now() < deadline, "no retry reported");
        std::thread::sleep(Duration::from_millis(20));
    }
    live.stop();
    assert!(mjpeg::open("https://example.invalid/").is_err());
}

fn sample_results() -> Vec<deskrange::formats::ResultRecord> {
    let text = std::process::Command::new(env!("CARGO_BIN_EXE_deskrange"))
        .args([
            "solve",
            "--profile",
            "assets/demo/profile.toml",
            "--detections",
            "assets/demo/detections.jsonl",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap()
        .stdout;
    String::from_utf8(text)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn frame_line(frame: u64, rows: &[deskrange::formats::ResultRecord]) -> robot::FrameLine {
    robot::FrameLine {
        frame,
        time_s: Some(frame as f64 / 30.0),
        capture_time_unix_s: Some(1_765_000_000.0 + frame as f64 / 30.0),
        frame_id: "deskrange_world".to_owned(),
        detections: rows.to_vec(),
    }
}

#[test]
fn frame_lines_reach_tcp_clients_and_udp_receivers() {
    let results = sample_results();
    let stats = robot::OutputStats::default();
    let tcp = robot::ResultOutput::tcp("127.0.0.1:0".parse().unwrap()).unwrap();
    let robot::ResultOutput::Tcp { address, .. } = &tcp else {
        unreachable!()
    };
    let client = TcpStream::connect(address).unwrap();
    let deadline = Instant::now() + Duration::from_secs(5);
    while tcp.client_count() == 0 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(10));
    }
    // Frame 0 with four rows, frame 1 with none (a heartbeat).
    let sent = [frame_line(0, &results[..4]), frame_line(1, &[])];
    for line in &sent {
        tcp.send_frame(line, &stats).unwrap();
    }
    let mut lines = BufReader::new(client).lines();
    for want in &sent {
        let got: robot::FrameLine = serde_json::from_str(&lines.next().unwrap().unwrap()).unwrap();
        assert_eq!(&got, want);
    }
    let rx = UdpSocket::bind("127.0.0.1:0").unwrap();
    rx.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let udp = robot::ResultOutput::udp(rx.local_addr().unwrap()).unwrap();
    let line = frame_line(2, &results[4..6]);
    udp.send_frame(&line, &stats).unwrap();
    let mut buf = [0u8; 65536];
    let n = rx.recv(&mut buf).unwrap();
    let got: robot::FrameLine =
        serde_json::from_str(std::str::from_utf8(&buf[..n]).unwrap().trim()).unwrap();
    assert_eq!(got, line);
    assert_eq!(stats.lines.load(Ordering::Relaxed), 3);
}

/// A client that never reads is dropped once its queue is full, while a client that reads gets
/// every line: the slow one never holds up the sender (it has its own writer thread).
#[test]
fn a_client_that_stops_reading_is_dropped_and_the_others_get_every_line() {
    let stats = robot::OutputStats::default();
    let tcp = robot::ResultOutput::tcp("127.0.0.1:0".parse().unwrap()).unwrap();
    let robot::ResultOutput::Tcp { address, .. } = &tcp else {
        unreachable!()
    };
    let stalled = TcpStream::connect(address).unwrap();
    let reader = TcpStream::connect(address).unwrap();
    let deadline = Instant::now() + Duration::from_secs(5);
    while tcp.client_count() < 2 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(10));
    }
    assert_eq!(tcp.client_count(), 2);
    // It reads exactly what is sent (the server keeps its clients' queues while it runs, so
    // there is no end of stream to wait for).
    let count = std::thread::spawn(move || {
        BufReader::new(reader)
            .lines()
            .take(4000)
            .map_while(Result::ok)
            .count()
    });
    // 4000 lines of 4 kB (16 MB): more than the stalled client's socket buffers and queue
    // hold; paced so that the reading client keeps up.
    let line = format!("{}\n", "x".repeat(4 * 1024));
    for _ in 0..4000 {
        tcp.send_line(&line, &stats);
        std::thread::sleep(Duration::from_micros(100));
    }
    assert_eq!(
        stats.dropped_clients.load(Ordering::Relaxed),
        1,
        "the stalled client"
    );
    assert_eq!(tcp.client_count(), 1);
    drop(tcp);
    assert_eq!(
        count.join().unwrap(),
        4000,
        "the reading client got every line"
    );
    drop(stalled);
}

#[test]
fn cli_live_detects_and_solves_a_stream() {
    let (url, done) = serve(
        demo_frames(),
        vec![Plan::CorruptThenForever],
        Duration::from_millis(30),
    );
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("results.jsonl");
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_deskrange"))
        .args(["live", "--mjpeg", &url, "--profile"])
        .arg(root.join("assets/demo/profile.toml"))
        .args(["--backend", "workspace", "--no-hands", "--background"])
        .arg(root.join("assets/demo/background/empty.png"))
        .args(["--frames", "6", "--output"])
        .arg(&out)
        .output()
        .unwrap();
    done.store(true, Ordering::Relaxed);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    assert!(
        stderr.contains("6 frames processed") && stderr.contains("1 corrupt"),
        "{stderr}"
    );
    let results: Vec<deskrange::formats::ResultRecord> = crate::helpers::read_jsonl(&out);
    // Four objects per frame, all solved, on-desk distances within 3 % of the demo's truth range.
    assert!(results.len() >= 24, "{}", results.len());
    assert!(
        results
            .iter()
            .all(|r| r.status == deskrange::formats::Status::Ok)
    );
    let depths: Vec<f64> = results.iter().map(|r| r.depth_m.unwrap()).collect();
    assert!(depths.iter().all(|d| (0.4..2.0).contains(d)), "{depths:?}");
}

/// A loopback HTTP server that serves `body` to every GET (a "network stream" FFmpeg reads).
fn serve_file(body: Vec<u8>) -> String {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}/clip.mkv", listener.local_addr().unwrap());
    std::thread::spawn(move || {
        for conn in listener.incoming() {
            let Ok(mut s) = conn else { continue };
            let body = body.clone();
            std::thread::spawn(move || {
                let mut req = BufReader::new(s.try_clone().unwrap());
                let mut line = String::new();
                while req.read_line(&mut line).unwrap_or(0) > 2 {
                    line.clear();
                }
                let _ = write!(
                    s,
                    "HTTP/1.1 200 OK\r\nContent-Type: video/x-matroska\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
                    body.len()
                );
                let _ = s.write_all(&body);
            });
        }
    });
    url
}

#[test]
#[ignore = "needs ffmpeg on PATH (apt-get install ffmpeg)"]
fn an_ffmpeg_stream_delivers_frames_and_reconnects_when_it_ends() {
    let dir = tempfile::tempdir().unwrap();
    let clip = clips::testsrc(dir.path(), "clip.mkv", "160x120", 1, &["-c:v", "ffv1"]);
    let url = serve_file(std::fs::read(&clip).unwrap());
    let live = deskrange::live::ffmpeg::open(&url, &deskrange::live::ffmpeg::CameraMode::default())
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut got = 0;
    while Instant::now() < deadline
        && (got < 15 || live.stats.reconnects.load(Ordering::Relaxed) == 0)
    {
        if let Some(f) = live.wait(Duration::from_millis(50)) {
            assert_eq!((f.frame.width_px, f.frame.height_px), (160, 120));
            got += 1;
        }
    }
    assert!(
        live.stats.reconnects.load(Ordering::Relaxed) >= 1,
        "the end of the stream is a reconnect"
    );
    assert!(got >= 15, "{got} frames");
    live.stop();
}

#[test]
fn a_camera_that_is_not_there_says_so() {
    let mode = deskrange::live::ffmpeg::CameraMode::new(Some([640, 480]), Some("mjpeg")).unwrap();
    let live = deskrange::live::ffmpeg::open("/dev/video97", &mode).unwrap();
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        if let LiveStatus::Retrying { error, .. } = live.status() {
            assert!(error.contains("no camera at /dev/video97"), "{error}");
            break;
        }
        assert!(Instant::now() < deadline, "no error reported");
        std::thread::sleep(Duration::from_millis(20));
    }
    live.stop();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_deskrange"))
        .arg("cameras")
        .output()
        .unwrap();
    assert!(out.status.success());
    // A pixel format the camera cannot be asked for is refused naming the choices.
    let e = deskrange::live::ffmpeg::CameraMode::new(None, Some("bgr0")).unwrap_err();
    assert!(
        e.to_string()
            .contains("\"bgr0\": expected one of mjpeg, yuyv422"),
        "{e}"
    );
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_deskrange"))
        .args([
            "live",
            "--stream",
            "/dev/video97",
            "--camera-format",
            "bgr0",
            "--profile",
            "p",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("expected one of mjpeg"));
}

#[test]
fn a_replay_loops_on_its_own_clock() {
    let demo = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/demo");
    let t0 = Instant::now();
    let live = deskrange::live::replay(demo, 100.0, deskrange::live::Pacing::Clock).unwrap();
    assert!(live.describe.contains("12 frames"), "{}", live.describe);
    let started = Instant::now();
    let mut seqs = Vec::new();
    while started.elapsed() < Duration::from_millis(400) {
        if let Some(f) = live.wait(Duration::from_millis(50)) {
            assert_eq!((f.frame.width_px, f.frame.height_px), (1280, 800));
            seqs.push(f.seq);
        }
    }
    live.stop();
    // 100 fps for 0.4 s: past the 12 frames, so it looped; delivered in order.
    assert!(seqs.len() > 12, "{} frames", seqs.len());
    assert!(seqs.windows(2).all(|w| w[0] < w[1]));
    let delivered = live.stats.frames.load(Ordering::Relaxed);
    // Never ahead of its clock: one frame per 10 ms since it started (read after the count).
    let allowed = (t0.elapsed().as_secs_f64() * 100.0).floor() as u64 + 1;
    assert!(
        delivered <= allowed,
        "{delivered} frames, the clock allows {allowed}"
    );
    for bad in [0.0, -1.0, f64::NAN, 5000.0] {
        let e = deskrange::live::replay(demo, bad, deskrange::live::Pacing::Clock).unwrap_err();
        assert!(e.to_string().contains("replay rate"), "{e}");
    }
    let e = deskrange::live::replay("/nonexistent/frames", 30.0, deskrange::live::Pacing::Clock)
        .unwrap_err();
    assert!(format!("{e:#}").contains("/nonexistent/frames"), "{e:#}");
}

#[test]
fn a_consumer_paced_replay_drops_nothing_for_a_slow_consumer() {
    let demo = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/demo");
    // 1000 fps offered, a consumer taking one frame per 20 ms: on the clock nearly all would be
    // dropped; paced by the consumer none is, and every frame comes in order.
    let live = deskrange::live::replay(demo, 1000.0, deskrange::live::Pacing::Consumer).unwrap();
    assert!(
        live.describe.contains("paced by the consumer"),
        "{}",
        live.describe
    );
    let mut seqs = Vec::new();
    while seqs.len() < 30 {
        if let Some(f) = live.wait(Duration::from_secs(10)) {
            seqs.push(f.seq);
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    live.stop();
    assert_eq!(seqs, (0..30).collect::<Vec<u64>>());
    assert_eq!(live.stats.dropped.load(Ordering::Relaxed), 0);
    // Stopping wakes a source waiting for its frame to be taken: the thread ends.
    let deadline = Instant::now() + Duration::from_secs(10);
    while !matches!(live.status(), deskrange::live::LiveStatus::Stopped) {
        assert!(Instant::now() < deadline, "the replay did not stop");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// `deskrange live --zenoh-connect`: a real Zenoh router (in this process, as `rmw_zenohd` is
/// one), a plain Zenoh subscriber of it, and the live run publishing one Detection3DArray per
/// processed frame on rmw_zenoh's key for `/<cell>/detections`, plus the latched statics.
#[test]
fn cli_live_publishes_ros2_topics_over_zenoh() {
    use zenoh::Wait as _;
    let (router, endpoint) = crate::helpers::zenoh_router();
    let received = std::sync::Arc::new(std::sync::Mutex::new(Vec::<(String, Vec<u8>)>::new()));
    let sink = received.clone();
    let _sub = router
        .declare_subscriber("**")
        .callback(move |s| {
            sink.lock().unwrap().push((
                s.key_expr().as_str().to_owned(),
                s.payload().to_bytes().to_vec(),
            ));
        })
        .wait()
        .unwrap();

    let (url, done) = serve(
        demo_frames(),
        vec![Plan::CorruptThenForever],
        Duration::from_millis(30),
    );
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_deskrange"))
        .args(["live", "--mjpeg", &url, "--profile"])
        .arg(root.join("assets/demo/profile.toml"))
        .args(["--backend", "workspace", "--no-hands", "--background"])
        .arg(root.join("assets/demo/background/empty.png"))
        .args([
            "--frames",
            "6",
            "--cell",
            "lab1",
            "--zenoh-connect",
            &endpoint,
        ])
        .output()
        .unwrap();
    done.store(true, Ordering::Relaxed);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    assert!(stderr.contains("over Zenoh (router"), "{stderr}");
    // Samples already sent may still be in flight when the process ends: wait for them (this
    // fails only if they never come).
    let deadline = Instant::now() + Duration::from_secs(10);
    let count = |what: &str| {
        received
            .lock()
            .unwrap()
            .iter()
            .filter(|(k, _)| k.contains(what))
            .count()
    };
    while count("lab1/detections") < 6 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    let got = received.lock().unwrap().clone();
    let detections: Vec<&(String, Vec<u8>)> = got
        .iter()
        .filter(|(k, _)| k.contains("lab1/detections"))
        .collect();
    assert_eq!(
        detections.len(),
        6,
        "{:?}",
        got.iter().map(|g| &g.0).collect::<Vec<_>>()
    );
    let (key, bytes) = detections[0];
    // rmw_zenoh: <domain>/<topic>/<type>/<hash>, the domain 0 by default.
    assert!(
        key.starts_with("0/lab1/detections/vision_msgs::msg::dds_::Detection3DArray_/RIHS01_"),
        "{key}"
    );
    // CDR: 4-byte encapsulation, stamp (i32, u32), frame_id, then the detections' count.
    let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
    assert_eq!(&bytes[..2], &[0, 1], "little-endian CDR");
    let sec = u32_at(4);
    assert!(
        sec > 1_600_000_000,
        "stamped with the capture time since the epoch: {sec}"
    );
    let len = u32_at(12) as usize;
    assert_eq!(&bytes[16..16 + len - 1], b"deskrange_world");
    let count_at = (16 + len).div_ceil(4) * 4;
    assert_eq!(u32_at(count_at), 4, "the demo's four objects");
    assert!(
        got.iter().any(|(k, _)| k.contains("lab1/camera_info")),
        "camera_info sent"
    );
    assert!(
        got.iter().any(|(k, _)| k.contains("tf_static")),
        "/tf_static sent"
    );
}

/// An MJPEG camera that wants Basic credentials and sends its stream `chunked`: refused without
/// them (401 named), then streamed with `http://user:pass@…`.
#[test]
fn mjpeg_with_credentials_and_chunked_transfer() {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let frames = demo_frames();
    let done = Arc::new(AtomicBool::new(false));
    let stop = done.clone();
    std::thread::spawn(move || {
        for conn in listener.incoming() {
            if stop.load(Ordering::Relaxed) {
                break;
            }
            let Ok(mut s) = conn else { continue };
            let frames = frames.clone();
            let stop = stop.clone();
            std::thread::spawn(move || {
                let mut req = BufReader::new(s.try_clone().unwrap());
                let (mut line, mut authorised) = (String::new(), false);
                while req.read_line(&mut line).unwrap_or(0) > 2 {
                    // "user:p@ss" in base64.
                    authorised |= line.trim() == "Authorization: Basic dXNlcjpwQHNz";
                    line.clear();
                }
                if !authorised {
                    let _ = write!(
                        s,
                        "HTTP/1.1 401 Unauthorized\r\nWWW-Authenticate: Basic realm=\"cam\"\r\n\r\n"
                    );
                    return;
                }
                let _ = write!(
                    s,
                    "HTTP/1.1 200 OK\r\nTransfer-Encoding: chunked\r\nContent-Type: multipart/x-mixed-replace; boundary=b\r\n\r\n"
                );
                for k in 0.. {
                    if stop.load(Ordering::Relaxed) {
                        break;
                    }
                    let j = &frames[k % frames.len()];
                    let mut part = format!(
                        "--b\r\nContent-Type: image/jpeg\r\nContent-Length: {}\r\n\r\n",
                        j.len()
                    )
                    .into_bytes();
                    part.extend_from_slice(j);
                    part.extend_from_slice(b"\r\n");
                    // Each part in two chunks, split mid-JPEG.
                    let half = part.len() / 2;
                    for piece in [&part[..half], &part[half..]] {
                        if write!(s, "{:x}\r\n", piece.len()).is_err()
                            || s.write_all(piece).is_err()
                            || s.write_all(b"\r\n").is_err()
                        {
                            return;
                        }
                    }
                    std::thread::sleep(Duration::from_millis(20));
                }
            });
        }
    });
    let live = mjpeg::open(&format!("http://127.0.0.1:{port}/")).unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut refused = String::new();
    while Instant::now() < deadline && refused.is_empty() {
        if let LiveStatus::Retrying { error, .. } = live.status() {
            refused = error;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    live.stop();
    assert!(refused.contains("401 Unauthorized"), "{refused:?}");
    let live = mjpeg::open(&format!("http://user:p%40ss@127.0.0.1:{port}/")).unwrap();
    let mut got = 0;
    while Instant::now() < deadline + Duration::from_secs(10) && got < 5 {
        if let Some(f) = live.wait(Duration::from_millis(100)) {
            assert_eq!((f.frame.width_px, f.frame.height_px), (1280, 800));
            got += 1;
        }
    }
    let corrupt = live.stats.corrupt.load(Ordering::Relaxed);
    live.stop();
    done.store(true, Ordering::Relaxed);
    assert!(got >= 5, "frames through credentials and chunks: {got}");
    assert_eq!(corrupt, 0);
}

/// `live --serve-tcp` with 200 clients connected, 20 of which never read: the run ends as asked,
/// and every reading client gets every frame's line, in order, from the frame it connected at to
/// the last one (no gaps). The cap on a non-reading client's backlog is
/// `a_client_that_stops_reading_is_dropped_and_the_others_get_every_line`; the latency with and
/// without the clients is measured in docs/benchmarks.md (not asserted: no timing in tests).
#[test]
#[ignore = "200 client threads and a 100-frame live run (about a minute in a debug build); CI runs it"]
fn two_hundred_tcp_clients_twenty_never_reading_each_reader_gets_every_frame() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut live = crate::helpers::spawn_announcing(
        std::process::Command::new(env!("CARGO_BIN_EXE_deskrange"))
            .args(["live", "--replay"])
            .arg(root.join("assets/demo"))
            .args(["--replay-fps", "30", "--profile"])
            .arg(root.join("assets/demo/profile.toml"))
            .args(["--backend", "workspace", "--no-hands", "--background"])
            .arg(root.join("assets/demo/background/empty.png"))
            .args(["--serve-tcp", "0", "--frames", "100"]),
        "serving results on tcp://",
    );
    let address = live
        .announced
        .recv_timeout(Duration::from_secs(60))
        .unwrap();
    assert!(
        address.starts_with("127.0.0.1:"),
        "a port alone binds loopback: {address}"
    );
    let mut readers = Vec::new();
    let mut idle = Vec::new();
    for i in 0..200 {
        let s = TcpStream::connect(&address).unwrap();
        if i % 10 == 0 {
            idle.push(s);
            continue;
        }
        readers.push(std::thread::spawn(move || {
            BufReader::new(s)
                .lines()
                .map_while(Result::ok)
                .map(|l| {
                    serde_json::from_str::<serde_json::Value>(&l).unwrap()["frame"]
                        .as_u64()
                        .unwrap()
                })
                .collect::<Vec<u64>>()
        }));
    }
    let status = live.child.wait().unwrap();
    let log = live.stderr.join().unwrap();
    assert!(status.success(), "{log}");
    assert!(log.contains("100 frames processed"), "{log}");
    let got: Vec<Vec<u64>> = readers.into_iter().map(|r| r.join().unwrap()).collect();
    // The frames processed, in order (source frame numbers: frames dropped at the source leave
    // gaps): every reader has the same tail of them, from the frame it connected at.
    let all = got.iter().max_by_key(|f| f.len()).unwrap().clone();
    assert!(all.len() >= 95, "{} lines: {log}", all.len());
    assert!(all.windows(2).all(|w| w[1] > w[0]), "in order: {all:?}");
    for frames in &got {
        assert!(
            frames.len() >= 50,
            "a reader got {} lines: {log}",
            frames.len()
        );
        assert_eq!(frames[..], all[all.len() - frames.len()..], "none missing");
    }
    drop(idle);
}
