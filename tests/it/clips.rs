//! Test clips made with FFmpeg (`apt-get install ffmpeg`): its test pattern, any codec.
#![allow(dead_code, missing_docs, clippy::expect_used, clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

/// Runs `ffmpeg -v error -y ARGS`, asserting success (its stderr in the message).
pub fn ffmpeg(args: &[&str]) {
    let out = Command::new("ffmpeg")
        .args(["-v", "error", "-y"])
        .args(args)
        .output()
        .expect("ffmpeg on PATH (apt-get install ffmpeg)");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `dir/name`: `seconds` of FFmpeg's `testsrc2` pattern at `size` ("320x240"), 10 frames/s,
/// encoded with `codec` (e.g. `["-c:v", "mjpeg"]`).
pub fn testsrc(dir: &Path, name: &str, size: &str, seconds: u32, codec: &[&str]) -> PathBuf {
    let path = dir.join(name);
    let source = format!("testsrc2=size={size}:rate=10");
    let seconds = seconds.to_string();
    let mut args = vec!["-f", "lavfi", "-i", &source, "-t", &seconds];
    args.extend_from_slice(codec);
    args.push(path.to_str().unwrap());
    ffmpeg(&args);
    path
}

/// `dir/demo.mkv`: the 12 frames of the embedded demo (`assets/demo`), lossless FFV1 at 30 fps.
pub fn demo_video(dir: &Path) -> PathBuf {
    let video = dir.join("demo.mkv");
    let pattern = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/demo/frame_%04d.png");
    ffmpeg(&[
        "-framerate",
        "30",
        "-i",
        pattern.to_str().unwrap(),
        "-c:v",
        "ffv1",
        video.to_str().unwrap(),
    ]);
    video
}
