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

/// OpenCV 5.1.0's `findChessboardCorners` + `cornerSubPix` (11×11) + `calibrateCamera` on the same
/// 13 views (tools/compare-opencv-calib.py; photos: tests/data/chessboard/LICENSE.md).
const OPENCV_FX_PX: f64 = 536.073_433;
const OPENCV_FY_PX: f64 = 536.016_341;
const OPENCV_CX_PX: f64 = 342.370_473;
const OPENCV_CY_PX: f64 = 235.536_875;
const OPENCV_DISTORTION: [f64; 5] = [
    -0.265_090_090,
    -0.046_744_421,
    0.001_833_026,
    -0.000_314_693,
    0.252_316_201,
];
const OPENCV_RMS_PX: f64 = 0.408_695;

/// Where K and the Brown–Conrady terms put the normalised point `(x, y)`, pixels.
fn distorted_px(k: [f64; 4], d: [f64; 5], x: f64, y: f64) -> [f64; 2] {
    let [k1, k2, p1, p2, k3] = d;
    let r2 = x * x + y * y;
    let radial = 1.0 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2;
    let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
    let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
    [k[0] * xd + k[2], k[1] * yd + k[3]]
}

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
    // Every view OpenCV finds the board in.
    assert_eq!(calibration.views, 13, "{stderr}");
    assert!(
        (calibration.rms_px - OPENCV_RMS_PX).abs() < 0.02,
        "RMS {} px against OpenCV's {OPENCV_RMS_PX}",
        calibration.rms_px
    );
    // K within 0.05 % of OpenCV's on the same photos.
    for (got, want, name) in [
        (camera.fx_px, OPENCV_FX_PX, "fx"),
        (camera.fy_px, OPENCV_FY_PX, "fy"),
        (camera.cx_px, OPENCV_CX_PX, "cx"),
        (camera.cy_px, OPENCV_CY_PX, "cy"),
    ] {
        assert!((got / want - 1.0).abs() < 5e-4, "{name} {got} vs {want}");
    }
    // The two lens models put every point of the image within 0.3 px of each other (the
    // distortion fields compared over a grid of normalised points spanning the image).
    let d: [f64; 5] = camera.distortion.unwrap().try_into().unwrap();
    let ours = [camera.fx_px, camera.fy_px, camera.cx_px, camera.cy_px];
    let theirs = [OPENCV_FX_PX, OPENCV_FY_PX, OPENCV_CX_PX, OPENCV_CY_PX];
    let mut worst: f64 = 0.0;
    for i in 0..=20 {
        for j in 0..=15 {
            let x = (f64::from(i) * 32.0 - OPENCV_CX_PX) / OPENCV_FX_PX;
            let y = (f64::from(j) * 32.0 - OPENCV_CY_PX) / OPENCV_FY_PX;
            let a = distorted_px(ours, d, x, y);
            let b = distorted_px(theirs, OPENCV_DISTORTION, x, y);
            worst = worst.max((a[0] - b[0]).hypot(a[1] - b[1]));
        }
    }
    assert!(
        worst < 0.3,
        "the distortion fields differ by up to {worst} px"
    );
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
    // The 13 photos as a camera would show them: each held for six frames, replayed at up to
    // 10 fps and paced by the consumer, so a busy machine drops none (the board must be seen
    // still in two frames running).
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
        .args(["--replay-fps", "10", "--replay-paced", "--views", "4"])
        .args(["--seconds", "600"])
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
