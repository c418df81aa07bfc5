//! Sheet calibration and the tilt/roll estimate against an independent look-at camera: exact
//! recovery without noise (1e-9), honest error bars with click noise, and the health check.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::float_cmp,
    missing_docs
)]

use crate::common;

use common::TestCamera;
use deskrange::solver::camera::{Distortion, Intrinsics};
use deskrange::solver::sheet::{
    MarkerGeometry, estimate_tilt_roll, marker_residuals, plane_from_sheet,
};
use deskrange::synth::rng::Rng;

fn intrinsics(c: &TestCamera) -> Intrinsics {
    Intrinsics {
        width_px: c.width_px,
        height_px: c.height_px,
        fx_px: c.fx,
        fy_px: c.fy,
        cx_px: c.cx,
        cy_px: c.cy,
        distortion: Distortion::from_array(c.dist),
    }
}

/// An A4 sheet on the table `x0` ahead of the world origin, `y0` to the left, rotated by `yaw`
/// about the vertical: its corners near-left, near-right, far-right, far-left in the image.
fn sheet_corners(c: &TestCamera, x0: f64, y0: f64, yaw_deg: f64) -> [[f64; 2]; 4] {
    let (s, co) = yaw_deg.to_radians().sin_cos();
    // In world: x forward, y left; the near edge runs to the right (−y).
    let local = [[0.0, 0.0], [0.297, 0.0], [0.297, 0.210], [0.0, 0.210]];
    local.map(|[a, b]| {
        // a along the near edge (to the right = −y), b away from the camera (+x).
        let (dx, dy) = (b, -a);
        let p = [x0 + co * dx - s * dy, y0 + s * dx + co * dy, 0.0];
        c.project(p)
    })
}

fn cameras() -> Vec<TestCamera> {
    vec![
        TestCamera::simple(0.6, 35.0),
        TestCamera::simple(0.45, 22.0).rolled(8.0),
        TestCamera::new(
            (640, 480),
            (610.0, 615.0, 322.0, 236.0),
            [-0.12, 0.05, 0.001, -0.0005, 0.0],
            0.75,
            48.0,
            0.0,
        )
        .rolled(-15.0),
        TestCamera::new(
            (1280, 720),
            (900.0, 900.0, 640.0, 360.0),
            [0.0; 5],
            0.55,
            40.0,
            0.2,
        )
        .rolled(179.0),
    ]
}

#[test]
fn a_sheet_gives_h_tilt_and_roll_exactly() {
    for c in cameras() {
        let k = intrinsics(&c);
        for (x0, y0, yaw) in [(0.9, 0.15, 0.0), (0.7, -0.1, 25.0), (1.1, 0.05, -40.0)] {
            let corners = sheet_corners(&c, x0 + c.offset_m, y0, yaw);
            let p = plane_from_sheet(&k, corners, 0.297, 0.210).unwrap();
            assert!(
                (p.camera_height_m - c.height_m).abs() < 1e-9,
                "{c:?}: H {}",
                p.camera_height_m
            );
            assert!(
                (p.tilt_rad.to_degrees() - c.tilt_deg).abs() < 1e-7,
                "θ {}",
                p.tilt_rad.to_degrees()
            );
            let droll = (p.roll_rad.to_degrees() - c.roll_deg + 540.0).rem_euclid(360.0) - 180.0;
            assert!(
                droll.abs() < 1e-7,
                "φ {} vs {}",
                p.roll_rad.to_degrees(),
                c.roll_deg
            );
            assert!(p.rms_px < 1e-7);
        }
    }
}

#[test]
fn with_click_noise_the_refinement_beats_the_dlt_and_the_error_bars_hold() {
    let c = TestCamera::simple(0.6, 35.0).rolled(6.0);
    let k = intrinsics(&c);
    let clean = sheet_corners(&c, 0.95, 0.1, 10.0);
    let mut rng = Rng::new(11);
    let sigma_px = 0.3;
    let (mut errs_h, mut errs_t, mut sig_h, mut sig_t) = (Vec::new(), Vec::new(), 0.0, 0.0);
    let (mut dlt, mut lm) = (0.0, 0.0);
    for _ in 0..300 {
        let noisy =
            clean.map(|[u, v]| [u + sigma_px * rng.gaussian(), v + sigma_px * rng.gaussian()]);
        let p = plane_from_sheet(&k, noisy, 0.297, 0.210).unwrap();
        errs_h.push(p.camera_height_m - c.height_m);
        errs_t.push(p.tilt_rad.to_degrees() - c.tilt_deg);
        sig_h = p.sigma_per_px[0] * sigma_px;
        sig_t = p.sigma_per_px[1].to_degrees() * sigma_px;
        dlt += p.dlt_rms_px;
        lm += p.rms_px;
    }
    let sd = |e: &[f64]| (e.iter().map(|v| v * v).sum::<f64>() / e.len() as f64).sqrt();
    assert!(lm <= dlt, "LM {lm} vs DLT {dlt}");
    // The first-order σ matches the Monte-Carlo spread within 30 %.
    for (mc, first) in [(sd(&errs_h), sig_h), (sd(&errs_t), sig_t)] {
        assert!(
            (mc / first - 1.0).abs() < 0.3,
            "Monte Carlo {mc} vs first order {first}"
        );
    }
}

#[test]
fn bad_sheets_are_refused() {
    let c = TestCamera::simple(0.6, 35.0);
    let k = intrinsics(&c);
    let corners = sheet_corners(&c, 0.9, 0.0, 0.0);
    assert!(
        plane_from_sheet(&k, corners, 0.0, 0.21)
            .unwrap_err()
            .to_string()
            .contains("sheet.width_m")
    );
    let line = [
        [100.0, 500.0],
        [200.0, 500.0],
        [300.0, 500.0],
        [400.0, 500.0],
    ];
    assert!(plane_from_sheet(&k, line, 0.297, 0.21).is_err());
}

fn marker_of(c: &TestCamera, w: f64, l_prime: f64) -> MarkerGeometry {
    // The marker's bottom edge: across the camera's heading at world x = L′, centred at y = 0.
    let left = c.project_ideal([l_prime, 0.5 * w, 0.0]);
    let right = c.project_ideal([l_prime, -0.5 * w, 0.0]);
    MarkerGeometry {
        ends_px: [left, right],
        width_m: w,
        forward_m: l_prime - c.offset_m,
        camera_height_m: c.height_m,
    }
}

#[test]
fn tilt_and_roll_are_estimated_from_the_marker() {
    for c in cameras().into_iter().take(3) {
        let k = intrinsics(&c);
        let m = marker_of(&c, 0.10, 0.9 + c.offset_m);
        let (t, r, res) = estimate_tilt_roll(&k, &m, 30f64.to_radians(), None).unwrap();
        assert!(
            (t.to_degrees() - c.tilt_deg).abs() < 1e-6,
            "θ {} vs {}",
            t.to_degrees(),
            c.tilt_deg
        );
        assert!(
            (r.to_degrees() - c.roll_deg).abs() < 1e-6,
            "φ {} vs {}",
            r.to_degrees(),
            c.roll_deg
        );
        assert!(res.width_m.abs() < 1e-9 && res.distance_m.abs() < 1e-9);
        // θ alone with the roll fixed at its true value.
        let (t1, _, _) =
            estimate_tilt_roll(&k, &m, 20f64.to_radians(), Some(c.roll_deg.to_radians())).unwrap();
        assert!((t1.to_degrees() - c.tilt_deg).abs() < 1e-6);
    }
}

#[test]
fn the_health_check_sees_a_wrong_tilt() {
    let c = TestCamera::simple(0.6, 35.0);
    let k = intrinsics(&c);
    let m = marker_of(&c, 0.10, 1.0);
    let good = marker_residuals(&k, &m, 35f64.to_radians(), 0.0).unwrap();
    assert!(good.width_m.abs() < 1e-9 && good.distance_m.abs() < 1e-9 && good.skew_m.abs() < 1e-9);
    // 1° of tilt error: the marker's implied distance is off by about 4 %.
    let bad = marker_residuals(&k, &m, 36f64.to_radians(), 0.0).unwrap();
    let rel = bad.distance_m.abs() / m.forward_m;
    assert!(rel > 0.02 && rel < 0.08, "{rel}");
    // A roll not in the profile shows as skew.
    let rolled = TestCamera::simple(0.6, 35.0).rolled(8.0);
    let m = marker_of(&rolled, 0.10, 1.0);
    let r = marker_residuals(&k, &m, 35f64.to_radians(), 0.0).unwrap();
    assert!(r.skew_m.abs() > 0.005, "{r:?}");
}

fn bin() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_deskrange"))
}

#[test]
fn cli_sheet_writes_h_tilt_roll_and_check_reports_health() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().unwrap();
    let profile = dir.path().join("p.toml");
    std::fs::copy(root.join("assets/demo/profile.toml"), &profile).unwrap();
    // The demo's marker agrees with its θ: no warning, estimate = 35°.
    let out = bin()
        .args(["profile", "check"])
        .arg(&profile)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        text.contains("θ = 35.000°") && !text.contains("WARNING"),
        "{text}"
    );
    // A4 on the demo table, seen through the demo camera.
    let scene = deskrange::synth::Scene::demo().unwrap();
    let cam = scene.camera().unwrap();
    let corners = cam.sheet_corners_px(0.80, 0.297, 0.21).unwrap();
    let args: Vec<String> = corners.iter().map(|[u, v]| format!("{u},{v}")).collect();
    // Start from a wrong θ and H: the sheet fixes them.
    let text = std::fs::read_to_string(&profile).unwrap();
    let text = text
        .replace("camera_tilt_deg = 35.0", "camera_tilt_deg = 37.0")
        .replace("camera_height_m = 0.6", "camera_height_m = 0.58");
    std::fs::write(&profile, text).unwrap();
    let out = bin()
        .args(["profile", "check"])
        .arg(&profile)
        .output()
        .unwrap();
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("WARNING"),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    let out = bin()
        .args(["profile", "sheet", "--profile"])
        .arg(&profile)
        .arg("--corners")
        .args(&args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let p = deskrange::session::read_profile(&profile).unwrap();
    let ws = p.workspace.unwrap();
    assert!(
        (ws.camera_height_m - 0.6).abs() < 1e-6,
        "{}",
        ws.camera_height_m
    );
    assert!((ws.camera_tilt_deg - 35.0).abs() < 1e-5);
    assert!(ws.camera_roll_deg.unwrap().abs() < 1e-5);
    assert_eq!(ws.model, Some(deskrange::solver::DistanceModel::Plane));
    assert!(p.uncertainty.unwrap().camera_tilt_deg > 0.0);
    let out = bin()
        .args(["profile", "sheet", "--profile"])
        .arg(&profile)
        .args(["--size", "0x1", "--corners"])
        .args(&args)
        .output()
        .unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("must be > 0"));
}

/// The demo camera's `[camera]` section and an A4 sheet's corners on its table.
fn demo_sheet_profile(extra: &str) -> String {
    let scene = deskrange::synth::Scene::demo().unwrap();
    let cam = scene.camera().unwrap();
    let corners = cam.sheet_corners_px(0.80, 0.297, 0.21).unwrap();
    let c = &scene.camera;
    format!(
        "schema = \"deskrange/profile@1\"\n[camera]\nwidth_px = {}\nheight_px = {}\nfx_px = {}\nfy_px = {}\ncx_px = {}\ncy_px = {}\n[sheet]\nwidth_m = 0.297\ndepth_m = 0.210\ncorners_px = {:?}\n{extra}",
        c.width_px, c.height_px, c.fx_px, c.fy_px, c.cx_px, c.cy_px, corners
    )
}

#[test]
fn a_profile_with_a_sheet_needs_no_workspace_and_no_marker() {
    let text = demo_sheet_profile("");
    let (_, cal) = deskrange::solver::Profile::load_str(&text).unwrap();
    assert!((cal.camera_height_m() - 0.6).abs() < 1e-9);
    assert!((cal.tilt_rad().to_degrees() - 35.0).abs() < 1e-7);
    assert!(cal.roll_rad().abs() < 1e-9);
    assert_eq!(cal.model(), deskrange::solver::DistanceModel::Plane);
    // The near edge stands in for the marker: W = 0.297 m at 0.80 m.
    assert!((cal.marker_width_m().unwrap() - 0.297).abs() < 1e-12);
    assert!(
        (cal.marker_distance_m().unwrap() - 0.80).abs() < 1e-9,
        "{:?}",
        cal.marker_distance_m()
    );
    // The demo's detections solved with it: the truth, to 1e-9.
    let truth: Vec<deskrange::synth::TruthRecord> = include_str!("../../assets/demo/truth.jsonl")
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let frames = deskrange::formats::read_frames(
        include_str!("../../assets/demo/detections.jsonl").as_bytes(),
    )
    .unwrap();
    let outcomes = deskrange::formats::solve_frames(&cal, &frames);
    for (o, t) in outcomes.iter().flatten().zip(&truth) {
        let s = o.as_ref().unwrap();
        if t.support == deskrange::formats::SupportRecord::Desk {
            assert!(
                (s.depth.depth_m - t.depth_m).abs() < 1e-9 * t.depth_m,
                "{} vs {}",
                s.depth.depth_m,
                t.depth_m
            );
        }
    }
    // With click noise in [uncertainty], σ of H, θ, φ follow from the corners.
    let (_, noisy) = deskrange::solver::Profile::load_str(&demo_sheet_profile(
        "[uncertainty]\nclick_px = 0.5\n",
    ))
    .unwrap();
    assert!(noisy.uncertainty().camera_tilt_deg > 0.0 && noisy.uncertainty().camera_height_m > 0.0);
}

#[test]
fn bad_sheets_in_a_profile_name_the_field() {
    let no_camera = "schema = \"deskrange/profile@1\"\n[sheet]\nwidth_m = 0.297\ndepth_m = 0.21\ncorners_px = [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0], [7.0, 8.0]]\n";
    let e = deskrange::solver::Profile::load_str(no_camera)
        .unwrap_err()
        .to_string();
    assert!(e.contains("sheet") && e.contains("[camera]"), "{e}");
    let text = demo_sheet_profile("").replace("width_m = 0.297", "width_m = -1.0");
    let e = deskrange::solver::Profile::load_str(&text)
        .unwrap_err()
        .to_string();
    assert!(e.contains("sheet.width_m"), "{e}");
    let line = demo_sheet_profile("");
    let start = line.find("corners_px = ").unwrap();
    let end = line[start..].find('\n').unwrap() + start;
    let text = format!(
        "{}corners_px = [[100.0, 500.0], [200.0, 500.0], [300.0, 500.0], [400.0, 500.0]]{}",
        &line[..start],
        &line[end..]
    );
    let e = deskrange::solver::Profile::load_str(&text)
        .unwrap_err()
        .to_string();
    assert!(e.contains("sheet.corners_px"), "{e}");
}
