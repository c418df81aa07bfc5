//! The roll-aware plane model (`camera_roll_deg`, `model = "plane"`) against the independent
//! ground truth of tests/common: exact for rolled and upside-down cameras, while the paper's
//! Eq. 7 is not; its uncertainty against Monte-Carlo; its profile rules.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::float_cmp
)]

use crate::common;

use common::{TestCamera, det, rel};
use deskrange::solver::{DistanceModel, Profile, Solver, Support};
use proptest::prelude::*;

fn solver(cam: &TestCamera, marker: (f64, f64, f64), extra_ws: &str) -> Solver {
    let text = cam.profile_toml(marker.0, marker.1, marker.2, "");
    let text = text.replace("[marker]", &format!("{extra_ws}\n[marker]"));
    let (_, cal) = Profile::load_str(&text).unwrap_or_else(|e| panic!("{e}\n{text}"));
    Solver::new(cal)
}

fn marker_near_centre(cam: &TestCamera) -> (f64, f64, f64) {
    let p = cam.table_point_at_ideal([cam.cx, cam.cy + 100.0]).unwrap();
    (p[0], p[1], 0.08)
}

#[test]
fn the_normal_is_the_world_up_axis_seen_from_the_camera() {
    for (tilt, roll) in [(35.0, 0.0), (40.0, 12.0), (25.0, -8.0), (50.0, 179.0)] {
        let cam = TestCamera::simple(0.6, tilt).rolled(roll);
        let text = cam.profile_toml(0.9, 0.0, 0.1, "");
        let (_, cal) = Profile::load_str(&text).unwrap();
        let expected = if roll == 0.0 {
            DistanceModel::Marker
        } else {
            DistanceModel::Plane
        };
        assert_eq!(cal.model(), expected);
        // n = (up)·(right, down, forward) in camera coordinates.
        let up = [0.0, 0.0, 1.0];
        let want = [
            common::dot(up, cam.right),
            common::dot(up, cam.down),
            common::dot(up, cam.forward),
        ];
        let n = cal.normal_in_camera();
        for i in 0..3 {
            assert!(
                (n[i] - want[i]).abs() < 1e-12,
                "θ {tilt} φ {roll}: {n:?} vs {want:?}"
            );
        }
        // And the default world_from_camera carries the roll.
        let r = cal.world_from_camera().rotation;
        for (j, axis) in [cam.right, cam.down, cam.forward].iter().enumerate() {
            for i in 0..3 {
                assert!((r[i][j] - axis[i]).abs() < 1e-12);
            }
        }
    }
}

#[test]
fn rolled_cameras_the_plane_is_exact_and_eq7_is_not() {
    let cam = TestCamera::new(
        (1280, 720),
        (1100.0, 1093.0, 655.0, 351.0),
        [0.0; 5],
        0.72,
        38.0,
        0.25,
    )
    .rolled(11.0);
    let marker = marker_near_centre(&cam);
    let mut plane = solver(&cam, marker, "");
    let mut paper = solver(&cam, marker, "model = \"marker\"");
    let mut worst_paper: f64 = 0.0;
    let mut n = 0;
    for iu in 0..=12 {
        for iv in 0..=12 {
            let px = [
                30.0 + f64::from(iu) * 1220.0 / 12.0,
                30.0 + f64::from(iv) * 660.0 / 12.0,
            ];
            let Some(p) = cam.table_point_at_ideal(px) else {
                continue;
            };
            if cam.depth(p) > 10.0 {
                continue;
            }
            let b = [px[0] - 10.0, px[1] - 20.0, px[0] + 10.0, px[1]];
            let s = plane.solve(&det(1, b, Some(Support::Desk))).unwrap();
            assert!(rel(s.depth.depth_m, cam.depth(p)) < 1e-9, "{px:?}");
            let w = s.position.unwrap().point_in_world_m;
            for i in 0..3 {
                assert!((w[i] - p[i]).abs() < 1e-9 * (1.0 + cam.depth(p)));
            }
            if let Ok(e7) = paper.solve(&det(1, b, Some(Support::Desk))) {
                worst_paper = worst_paper.max(rel(e7.depth.depth_m, cam.depth(p)));
            }
            n += 1;
        }
    }
    assert!(n > 60, "{n}");
    // The paper's weakness, reproduced: at 11° of roll Eq. 7 is off by several per cent.
    assert!(worst_paper > 0.03, "Eq. 7 worst {worst_paper}");
}

#[test]
fn in_air_with_the_plane_model_is_exact() {
    let cam = TestCamera::simple(0.65, 40.0).rolled(-9.0);
    let mut s = solver(&cam, marker_near_centre(&cam), "");
    let desk = [0.85, 0.1, 0.0];
    let air = [0.7, 0.05, 0.22];
    let a = s
        .solve(&det(4, cam.rod_box(desk, 0.07, 20.0), Some(Support::Desk)))
        .unwrap();
    assert!(rel(a.depth.depth_m, cam.depth(desk)) < 1e-9);
    // A rod along world y lies at one depth, so its image (slanted by the roll) scales with
    // 1/depth: the width ratio and the bottom centre stay exact.
    let b = s
        .solve(&det(4, cam.rod_box(air, 0.07, 20.0), Some(Support::Air)))
        .unwrap();
    assert!(
        rel(b.depth.depth_m, cam.depth(air)) < 1e-9,
        "{} vs {}",
        b.depth.depth_m,
        cam.depth(air)
    );
    let w = b.position.unwrap().point_in_world_m;
    for i in 0..3 {
        assert!((w[i] - air[i]).abs() < 1e-9, "{w:?} vs {air:?}");
    }
}

#[test]
fn an_upside_down_camera_works_with_the_plane_model() {
    // θ = 15°: upright the horizon is at v = cy − fy·tan θ ≈ 158; upside down at ≈ 641.
    let cam = TestCamera::simple(0.7, 15.0).rolled(180.0);
    let marker = marker_near_centre(&cam);
    let mut s = solver(&cam, marker, "");
    for px in [[300.0, 150.0], [900.0, 100.0], [640.0, 500.0]] {
        let p = cam.table_point_at_ideal(px).unwrap();
        let r = s
            .solve(&det(
                1,
                [px[0] - 5.0, px[1] - 8.0, px[0] + 5.0, px[1]],
                Some(Support::Desk),
            ))
            .unwrap();
        assert!(rel(r.depth.depth_m, cam.depth(p)) < 1e-9, "{px:?}");
    }
    // Above the (now lower) horizon: an error, not a distance.
    let e = s
        .solve(&det(2, [600.0, 660.0, 680.0, 700.0], None))
        .unwrap_err();
    assert!(e.to_string().contains("horizon"), "{e}");
}

#[test]
fn plane_sigma_matches_monte_carlo() {
    let cam = TestCamera::simple(0.6, 35.0).rolled(8.0);
    let marker = marker_near_centre(&cam);
    let unc = "\n[uncertainty]\nbox_edge_px = 1.0\ncamera_height_m = 0.005\ncamera_tilt_deg = 0.5\ncamera_roll_deg = 1.0\n";
    let text = cam.profile_toml(marker.0, marker.1, marker.2, unc);
    let (_, cal) = Profile::load_str(&text).unwrap();
    let p = [0.7, 0.2, 0.0];
    let b = cam.rod_box(p, 0.08, 30.0);
    let reported = Solver::new(cal)
        .solve(&det(1, b, Some(Support::Desk)))
        .unwrap()
        .depth
        .sigma_depth_m;
    let mut rng = deskrange::synth::rng::Rng::new(9);
    let mut depths = Vec::new();
    for _ in 0..6000 {
        let noisy = text
            .replace(
                &format!("camera_height_m = {:?}", cam.height_m),
                &format!(
                    "camera_height_m = {:?}",
                    cam.height_m + 0.005 * rng.gaussian()
                ),
            )
            .replace(
                &format!("camera_tilt_deg = {:?}", cam.tilt_deg),
                &format!(
                    "camera_tilt_deg = {:?}",
                    cam.tilt_deg + 0.5 * rng.gaussian()
                ),
            )
            .replace(
                &format!("camera_roll_deg = {:?}", cam.roll_deg),
                &format!(
                    "camera_roll_deg = {:?}",
                    cam.roll_deg + 1.0 * rng.gaussian()
                ),
            );
        let (_, cal) = Profile::load_str(&noisy).unwrap();
        let nb = [
            b[0] + rng.gaussian(),
            b[1],
            b[2] + rng.gaussian(),
            b[3] + rng.gaussian(),
        ];
        depths.push(
            Solver::new(cal)
                .solve(&det(1, nb, Some(Support::Desk)))
                .unwrap()
                .depth
                .depth_m,
        );
    }
    let mean = depths.iter().sum::<f64>() / depths.len() as f64;
    let mc = (depths.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / (depths.len() as f64 - 1.0))
        .sqrt();
    let ratio = reported / mc;
    assert!(
        (ratio - 1.0).abs() < 0.06,
        "first-order {reported} vs Monte-Carlo {mc}"
    );
}

#[test]
fn plane_profile_rules() {
    let cam = TestCamera::simple(0.6, 35.0).rolled(5.0);
    let text = cam.profile_toml(0.9, 0.0, 0.1, "");
    for (from, to, part) in [
        (
            "camera_roll_deg = 5.0",
            "camera_roll_deg = 200.0",
            "workspace.camera_roll_deg must be in (−180°, 180°], got 200",
        ),
        (
            "camera_roll_deg = 5.0",
            "camera_roll_deg = -180.0",
            "workspace.camera_roll_deg must be in (−180°, 180°], got -180",
        ),
        (
            "camera_roll_deg = 5.0",
            "camera_roll_deg = nan",
            "workspace.camera_roll_deg must be a finite number",
        ),
        (
            "camera_roll_deg = 5.0",
            "camera_roll_deg = 5.0\nmodel = \"sphere\"",
            "sphere",
        ),
    ] {
        let e = Profile::load_str(&text.replace(from, to))
            .unwrap_err()
            .to_string();
        assert!(e.contains(part), "{part:?} not in {e}");
    }
    // The plane needs K.
    let start = text.find("[camera]").unwrap();
    let end = text.find("[workspace]").unwrap();
    let no_k = format!("{}{}", &text[..start], &text[end..]);
    let e = Profile::load_str(&no_k).unwrap_err().to_string();
    assert!(
        e.contains("workspace.model must be \"marker\" without [camera] intrinsics"),
        "{e}"
    );
    // A roll with model = "marker" is allowed (the paper's method, knowingly).
    let (_, cal) = Profile::load_str(&text.replace(
        "camera_roll_deg = 5.0",
        "camera_roll_deg = 5.0\nmodel = \"marker\"",
    ))
    .unwrap();
    assert_eq!(cal.model(), DistanceModel::Marker);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn sweep_plane_exact(
        h in 0.3_f64..1.5,
        tilt in 10.0_f64..70.0,
        roll in -30.0_f64..30.0,
        fx in 400.0_f64..2000.0,
        fu in 0.02_f64..0.98,
        fv in 0.02_f64..0.98,
    ) {
        let cam = TestCamera::new((1280, 800), (fx, fx * 1.01, 641.0, 398.0), [0.0; 5], h, tilt, 0.1).rolled(roll);
        let m = cam.table_point_at_ideal([cam.cx, cam.cy + 60.0]);
        prop_assume!(m.is_some());
        let m = m.unwrap();
        let (l, r) = cam.marker_clicks(m[0], m[1], 0.05);
        prop_assume!(cam.in_image(l, 1.0) && cam.in_image(r, 1.0));
        let px = [fu * 1279.0, fv * 799.0];
        let p = cam.table_point_at_ideal(px);
        prop_assume!(p.is_some());
        let p = p.unwrap();
        prop_assume!(cam.depth(p) < 15.0 * h);
        let mut s = solver(&cam, (m[0], m[1], 0.05), "");
        let out = s.solve(&det(1, [px[0] - 4.0, px[1] - 6.0, px[0] + 4.0, px[1]], Some(Support::Desk))).unwrap();
        prop_assert!(rel(out.depth.depth_m, cam.depth(p)) < 1e-9);
    }
}
