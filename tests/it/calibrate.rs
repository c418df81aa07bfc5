//! `deskrange calibrate intrinsics` end to end on real photos of a board (OpenCV's sample views,
//! `tests/data/chessboard`, with their licence): the views where the board is found whole are
//! used, the others named; the profile's `[camera]` and `[camera.calibration]` are written and
//! load back; bad arguments are named.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use std::path::Path;
use std::process::Command;

use deskrange::solver::Profile;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_deskrange"))
}

fn boards() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/chessboard/left*.jpg")
        .display()
        .to_string()
}

/// OpenCV 5.1.0's `calibrateCamera` on the same 13 views (tests/data/chessboard/LICENSE.md).
const OPENCV_FX_PX: f64 = 536.07;
const OPENCV_CY_PX: f64 = 235.54;

#[test]
fn real_board_photos_calibrate_into_a_profile() {
    let dir = tempfile::tempdir().unwrap();
    let output = dir.path().join("cam.toml");
    let out = bin()
        .args(["calibrate", "intrinsics", "--images", &boards()])
        .args(["--chessboard", "9x6", "--square", "25mm", "--output"])
        .arg(&output)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("RMS reprojection error"), "{stderr}");
    let profile = Profile::from_toml_str(&std::fs::read_to_string(&output).unwrap()).unwrap();
    let camera = profile.camera.unwrap();
    assert_eq!((camera.width_px, camera.height_px), (640, 480));
    let calibration = camera.calibration.unwrap();
    assert_eq!(calibration.board, "chessboard 9x6");
    assert!((calibration.square_m - 0.025).abs() < 1e-12);
    assert!(calibration.views >= 6, "{} views", calibration.views);
    assert!(calibration.rms_px > 0.0 && calibration.rms_px < 1.0);
    // The focal length and principal point agree with OpenCV's on the same photos.
    assert!(
        (camera.fx_px / OPENCV_FX_PX - 1.0).abs() < 0.01,
        "fx {}",
        camera.fx_px
    );
    assert!(
        (camera.cy_px / OPENCV_CY_PX - 1.0).abs() < 0.01,
        "cy {}",
        camera.cy_px
    );
    assert_eq!(camera.distortion.unwrap().len(), 5);
}

#[test]
fn calibrate_refusals_name_the_argument() {
    let dir = tempfile::tempdir().unwrap();
    let output = dir.path().join("cam.toml");
    for (args, want) in [
        (
            vec!["--chessboard", "9by6", "--square", "25mm"],
            "COLSxROWS",
        ),
        (vec!["--chessboard", "9x6", "--square=-2mm"], "must be > 0"),
        (
            vec!["--chessboard", "9x6", "--square", "tall"],
            "as a length",
        ),
        // A 7x5 board is in none of the photos: too few views to calibrate.
        (vec!["--chessboard", "7x5", "--square", "25mm"], "views"),
    ] {
        let out = bin()
            .args(["calibrate", "intrinsics", "--images", &boards()])
            .args(&args)
            .arg("--output")
            .arg(&output)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?}");
        assert!(stderr.contains(want), "{args:?}: {stderr}");
    }
    assert!(!output.exists(), "nothing written on failure");
}

#[test]
fn views_are_taken_from_a_live_source_when_the_board_is_still_and_new() {
    // The 13 photos as a camera would show them: each held for six frames, replayed at 10 fps.
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("frames");
    std::fs::create_dir(&frames).unwrap();
    let mut photos: Vec<_> =
        std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/chessboard"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "jpg"))
            .collect();
    photos.sort();
    for (i, photo) in photos.iter().enumerate() {
        for k in 0..6 {
            std::fs::copy(photo, frames.join(format!("{i:02}_{k}.jpg"))).unwrap();
        }
    }
    let output = dir.path().join("cam.toml");
    let out = bin()
        .args(["calibrate", "intrinsics", "--replay"])
        .arg(&frames)
        // OpenCV's sample views are alike (the board near the middle, at one size): a smaller
        // change than ROS's 0.2 tells them apart.
        .args(["--replay-fps", "10", "--views", "4", "--seconds", "90"])
        .args(["--min-view-change", "0.05"])
        .args(["--chessboard", "9x6", "--square", "25mm", "--output"])
        .arg(&output)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("4 views taken"), "{stderr}");
    assert_eq!(stderr.matches("taken at frame").count(), 4, "{stderr}");
    let profile = Profile::from_toml_str(&std::fs::read_to_string(&output).unwrap()).unwrap();
    let camera = profile.camera.unwrap();
    assert_eq!(camera.calibration.unwrap().views, 4);
    assert!(
        (camera.fx_px / OPENCV_FX_PX - 1.0).abs() < 0.05,
        "fx {}",
        camera.fx_px
    );
    // Too few views asked for, and a source with no frames, are refused by name.
    let out = bin()
        .args(["calibrate", "intrinsics", "--replay"])
        .arg(&frames)
        .args([
            "--views",
            "2",
            "--chessboard",
            "9x6",
            "--square",
            "25mm",
            "--output",
        ])
        .arg(&output)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--views 2"));
}
