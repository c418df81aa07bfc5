//! Video files through FFmpeg: `ffmpeg -f lavfi -i testsrc2` clips, frame-exact seeking, the
//! decoder drained to the last frame, truncated and fake files, and `deskrange detect` on a video.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    missing_docs
)]

use std::path::Path;
use std::process::Command;

use crate::clips;

use deskrange::source::FrameSource;
use deskrange::source::video::{VideoFile, open_frames};

fn testsrc(dir: &Path, name: &str, codec: &[&str]) -> std::path::PathBuf {
    clips::testsrc(dir, name, "320x240", 2, codec)
}

#[test]
#[ignore = "needs ffmpeg on PATH (apt-get install ffmpeg)"]
fn every_frame_is_read_and_seeking_is_frame_exact() {
    let dir = tempfile::tempdir().unwrap();
    for (name, codec) in [
        ("clip.mp4", &["-pix_fmt", "yuv420p"][..]),
        ("clip.mkv", &["-c:v", "ffv1"][..]),
        ("clip.avi", &["-c:v", "mjpeg"][..]),
    ] {
        let path = testsrc(dir.path(), name, codec);
        let mut v = VideoFile::open(&path).unwrap();
        assert_eq!(v.frame_count(), Some(20), "{name}");
        assert!((v.fps() - 10.0).abs() < 1e-9);
        assert!(
            v.describe().contains("320 × 240, 20 frames"),
            "{}",
            v.describe()
        );
        // Sequentially, to the very last frame (the decoder is drained).
        let frames: Vec<_> = (0..20).map(|i| v.read(i).unwrap()).collect();
        assert!(frames.iter().all(|f| f.rgba.len() == 320 * 240 * 4));
        assert_ne!(frames[0].rgba, frames[19].rgba);
        // Jumps land on exactly the same frames.
        for i in [15, 3, 19, 0, 7] {
            assert!(
                v.read(i).unwrap().rgba == frames[i].rgba,
                "{name}: frame {i} after a seek"
            );
        }
        assert!(v.read(20).unwrap_err().to_string().contains("past the end"));
        // A second reader for the detector thread.
        let mut c = v.try_clone().unwrap();
        assert!(c.read(5).unwrap().rgba == frames[5].rgba);
    }
}

#[test]
#[ignore = "needs ffmpeg on PATH (apt-get install ffmpeg)"]
fn truncated_and_fake_videos_fail_with_the_file_named() {
    let dir = tempfile::tempdir().unwrap();
    let path = testsrc(dir.path(), "full.avi", &["-c:v", "mjpeg"]);
    let bytes = std::fs::read(&path).unwrap();
    let cut = dir.path().join("cut.avi");
    std::fs::write(&cut, &bytes[..bytes.len() * 6 / 10]).unwrap();
    match VideoFile::open(&cut) {
        Ok(mut v) => {
            let n = v.frame_count().unwrap();
            assert!((5..20).contains(&n), "{n} frames");
            for i in 0..n {
                if let Err(e) = v.read(i) {
                    let text = e.to_string();
                    assert!(
                        text.contains("cut.avi") && text.contains("truncated"),
                        "{text}"
                    );
                }
            }
        }
        Err(e) => assert!(format!("{e:#}").contains("cut.avi"), "{e:#}"),
    }
    let fake = dir.path().join("fake.mp4");
    std::fs::write(&fake, b"definitely not a video").unwrap();
    let Err(e) = open_frames(fake.to_str().unwrap()) else {
        panic!("a fake video opened");
    };
    assert!(format!("{e:#}").contains("fake.mp4"), "{e:#}");
}

#[test]
#[ignore = "needs ffmpeg on PATH (apt-get install ffmpeg)"]
fn cli_detect_reads_a_video() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().unwrap();
    let video = clips::demo_video(dir.path());
    let out = Command::new(env!("CARGO_BIN_EXE_deskrange"))
        .args(["detect", "--images"])
        .arg(&video)
        .args(["--backend", "workspace", "--no-hands", "--background"])
        .arg(root.join("assets/demo/background/empty.png"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("12 frames, 48 boxes"), "{stderr}");
}
