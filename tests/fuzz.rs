//! Parser and solver fuzzing on the stable toolchain (cargo fuzz needs nightly, which this machine
//! does not have): proptest generates inputs — byte-level mutations of real files (the seed corpus:
//! the demo's profile and detections, a ROS camera_info, an OpenCV YAML, MOT lines) and arbitrary
//! strings and floats — and every entry point must return `Ok` or an `Err`, never panic or hang.
//!
//! `cargo test --test fuzz` runs 2 000 cases per target; `tools/fuzz.sh` runs them for longer
//! (`PROPTEST_CASES`). A failing input is shrunk by proptest and kept in
//! `tests/fuzz.proptest-regressions`, replayed on every later run.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    missing_docs
)]

use proptest::prelude::*;

const PROFILE: &str = include_str!("../assets/demo/profile.toml");
const DETECTIONS: &str = include_str!("../assets/demo/detections.jsonl");
const ROS: &str = "image_width: 640\nimage_height: 480\ncamera_name: cam\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [600.0, 0.0, 320.0, 0.0, 600.0, 240.0, 0.0, 0.0, 1.0]\ndistortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [-0.1, 0.01, 0.0, 0.0, 0.0]\n";
const OPENCV: &str = "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 600., 0., 320., 0., 600., 240., 0., 0., 1. ]\ndistortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.1, 0.01, 0., 0., 0. ]\n";
const MOT: &str = "1,-1,598.5,300.2,83.0,120.0,0.9,-1,-1,-1\n1,2,100,100,10,10,0.5,-1,-1,-1\n2,2,101,100,10,10,0.5,-1,-1,-1\n";

fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2000)
}

/// A seed with a few random byte edits (replace, insert, delete), as a string (lossy).
fn mutated(seed: &'static str) -> impl Strategy<Value = String> {
    let len = seed.len().max(1);
    proptest::collection::vec((0..len, 0u8..=255, 0u8..3), 0..12).prop_map(move |edits| {
        let mut bytes = seed.as_bytes().to_vec();
        for (at, b, kind) in edits {
            let at = at.min(bytes.len());
            match kind {
                0 if at < bytes.len() => bytes[at] = b,
                1 => bytes.insert(at, b),
                _ if at < bytes.len() => {
                    bytes.remove(at);
                }
                _ => {}
            }
        }
        String::from_utf8_lossy(&bytes).into_owned()
    })
}

fn any_text(seed: &'static str) -> impl Strategy<Value = String> {
    prop_oneof![4 => mutated(seed), 1 => ".{0,200}".prop_map(|s: String| s)]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

    #[test]
    fn profile_loader(text in any_text(PROFILE)) {
        let _ = deskrange::solver::Profile::load_str(&text);
    }

    #[test]
    fn detections_jsonl(text in any_text(DETECTIONS)) {
        let _ = deskrange::formats::read_frames(text.as_bytes());
        for (i, line) in text.lines().enumerate() {
            let _ = deskrange::formats::parse_frame_line(line, i as u64 + 1);
        }
    }

    #[test]
    fn mot_reader(text in any_text(MOT)) {
        let _ = deskrange::detect::external::read_mot(text.as_bytes(), "det.txt");
    }

    #[test]
    fn ros_and_opencv_importers(ros in any_text(ROS), cv in any_text(OPENCV)) {
        let _ = deskrange::intrinsics_io::import_intrinsics(&ros, None);
        let _ = deskrange::intrinsics_io::import_intrinsics(&cv, Some((640, 480)));
    }

    #[test]
    fn solver_on_arbitrary_floats(b in proptest::array::uniform4(prop_oneof![any::<f64>(), -5000.0..5000.0f64]), hint in 0u8..3) {
        let (_, cal) = deskrange::solver::Profile::load_str(PROFILE).unwrap();
        let mut solver = deskrange::solver::Solver::new(cal);
        let support = match hint {
            0 => None,
            1 => Some(deskrange::solver::Support::Desk),
            _ => Some(deskrange::solver::Support::Air),
        };
        let det = deskrange::solver::Detection { track_id: Some(1), bbox_xyxy_px: b, support };
        if let Ok(s) = solver.solve(&det) {
            // What comes out is finite: no NaN ever leaves the solver.
            prop_assert!(s.depth.depth_m.is_finite() && s.depth.depth_m > 0.0);
            prop_assert!(s.depth.sigma_depth_m.is_finite());
        }
    }
}
