//! The solver against an independent synthetic ground truth (tests/common): exact cases to ~1e-9,
//! distorted cases to a stated tolerance, proptest sweeps over H, θ, K and positions across the
//! whole image, the desk → air → desk sequence, and the erratum of Eq. 11.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::float_cmp,
    clippy::needless_range_loop
)]

use crate::common;

use common::{TestCamera, det, rel};
use deskrange::solver::{Detection, Profile, Solver, Support};
use proptest::prelude::*;

fn solver_for(cam: &TestCamera, marker: (f64, f64, f64), extra: &str) -> Solver {
    let text = cam.profile_toml(marker.0, marker.1, marker.2, extra);
    let (_, cal) = Profile::load_str(&text).unwrap_or_else(|e| panic!("{e}\n{text}"));
    Solver::new(cal)
}

/// A marker in front of the camera, centred in the image where possible.
fn marker_for(cam: &TestCamera) -> Option<(f64, f64, f64)> {
    let p = cam.table_point_at_ideal([cam.cx, cam.cy + 0.3 * f64::from(cam.height_px) / 2.0])?;
    let w = 0.08;
    let (l, r) = cam.marker_clicks(p[0], 0.0, w);
    (cam.in_image(l, 2.0) && cam.in_image(r, 2.0)).then_some((p[0], 0.0, w))
}

#[test]
fn eq7_is_exact_for_table_points_all_over_the_image() {
    let cam = TestCamera::new(
        (1280, 720),
        (1100.0, 1093.0, 655.0, 351.0),
        [0.0; 5],
        0.72,
        38.0,
        0.25,
    );
    let marker = marker_for(&cam).unwrap();
    let mut solver = solver_for(&cam, marker, "");
    let mut checked = 0;
    for iu in 0..=16 {
        for iv in 0..=16 {
            let px = [
                20.0 + f64::from(iu) * (1240.0 / 16.0),
                20.0 + f64::from(iv) * (680.0 / 16.0),
            ];
            let Some(p) = cam.table_point_at_ideal(px) else {
                continue;
            };
            if cam.depth(p) > 20.0 {
                continue; // near the horizon the truth itself is ill-conditioned
            }
            let bbox = [px[0] - 15.0, px[1] - 30.0, px[0] + 15.0, px[1]];
            let s = solver
                .solve(&det(1000 + checked, bbox, Some(Support::Desk)))
                .unwrap();
            assert!(
                rel(s.depth.depth_m, cam.depth(p)) < 1e-9,
                "at {px:?}: {} vs {}",
                s.depth.depth_m,
                cam.depth(p)
            );
            let pos = s.position.unwrap();
            for i in 0..3 {
                assert!(
                    (pos.point_in_world_m[i] - p[i]).abs() < 1e-9 * (1.0 + cam.depth(p)),
                    "world at {px:?}"
                );
            }
            let pc = cam.to_camera(p);
            for i in 0..3 {
                assert!((pos.point_in_camera_m[i] - pc[i]).abs() < 1e-9 * (1.0 + cam.depth(p)));
            }
            assert!(rel(pos.range_m, common::norm(pc)) < 1e-9);
            checked += 1;
        }
    }
    assert!(checked > 150, "only {checked} table points in view");
}

#[test]
fn eq11_corrected_is_exact_and_the_printed_form_is_not() {
    let cam = TestCamera::simple(0.65, 40.0);
    let marker = marker_for(&cam).unwrap();
    let mut solver = solver_for(&cam, marker, "");
    let desk_p = [0.85, 0.12, 0.0];
    let air_p = [0.70, 0.05, 0.22];
    let w = 0.07;
    let desk_box = cam.rod_box(desk_p, w, 25.0);
    let air_box = cam.rod_box(air_p, w, 25.0);
    let desk = solver.solve(&det(7, desk_box, None)).unwrap();
    assert_eq!(desk.support, Support::Desk);
    assert!(rel(desk.depth.depth_m, cam.depth(desk_p)) < 1e-9);
    let air = solver.solve(&det(7, air_box, None)).unwrap();
    assert_eq!(
        air.support,
        Support::Air,
        "a 22 cm lift must be seen as in the air"
    );
    assert!(
        rel(air.depth.depth_m, cam.depth(air_p)) < 1e-9,
        "{} vs {}",
        air.depth.depth_m,
        cam.depth(air_p)
    );
    let pos = air.position.unwrap();
    for i in 0..3 {
        assert!(
            (pos.point_in_world_m[i] - air_p[i]).abs() < 1e-9,
            "{:?} vs {air_p:?}",
            pos.point_in_world_m
        );
    }
    // The paper's printed Eq. 11 (D_desk · Δu_air / Δu_desk) places the closer object farther away.
    let du_desk = desk_box[2] - desk_box[0];
    let du_air = air_box[2] - air_box[0];
    let printed = desk.depth.depth_m * du_air / du_desk;
    assert!(
        printed > desk.depth.depth_m,
        "the printed form moves a closer object away"
    );
    assert!(
        rel(printed, cam.depth(air_p)) > 0.2,
        "the printed form must be far off: {printed}"
    );
}

#[test]
fn desk_air_desk_sequence_decides_support_and_refreshes_the_reference() {
    let cam = TestCamera::simple(0.6, 35.0);
    let marker = marker_for(&cam).unwrap();
    let mut solver = solver_for(&cam, marker, "");
    let w = 0.08;
    // (x, y, lift): on the desk, slid along the desk, lifted, carried, put down elsewhere, lifted.
    let path = [
        [0.80, 0.10, 0.0],
        [0.75, 0.05, 0.0],
        [0.75, 0.05, 0.06],
        [0.70, 0.02, 0.15],
        [0.62, 0.00, 0.25],
        [0.60, -0.05, 0.0],
        [0.60, -0.05, 0.0],
        [0.60, -0.05, 0.10],
    ];
    for (i, p) in path.iter().enumerate() {
        let s = solver
            .solve(&det(3, cam.rod_box(*p, w, 20.0), None))
            .unwrap();
        let expected = if p[2] > 0.0 {
            Support::Air
        } else {
            Support::Desk
        };
        assert_eq!(s.support, expected, "step {i} at {p:?}");
        assert!(
            rel(s.depth.depth_m, cam.depth(*p)) < 1e-9,
            "step {i}: {} vs {}",
            s.depth.depth_m,
            cam.depth(*p)
        );
    }
    let reference = solver.desk_reference(3).unwrap();
    assert!(rel(reference.depth().depth_m, cam.depth([0.60, -0.05, 0.0])) < 1e-9);
}

#[test]
fn support_hints_are_honoured() {
    let cam = TestCamera::simple(0.6, 35.0);
    let marker = marker_for(&cam).unwrap();
    let mut solver = solver_for(&cam, marker, "");
    let p = [0.8, 0.0, 0.0];
    let b = cam.rod_box(p, 0.05, 10.0);
    // An "air" hint without a desk reference is an error, not a guess.
    let e = solver.solve(&det(1, b, Some(Support::Air))).unwrap_err();
    assert!(e.to_string().contains("no desk reference"), "{e}");
    assert!(e.to_string().contains("track 1"), "{e}");
    solver.solve(&det(1, b, Some(Support::Desk))).unwrap();
    // Hinted "air" on the same box: width ratio 1, so the desk depth again, labelled air.
    let s = solver.solve(&det(1, b, Some(Support::Air))).unwrap();
    assert_eq!(s.support, Support::Air);
    assert!(rel(s.depth.depth_m, cam.depth(p)) < 1e-12);
    // A "desk" hint for a lifted object is obeyed (Eq. 7 on its box bottom).
    let lifted = cam.rod_box([0.8, 0.0, 0.1], 0.05, 10.0);
    let s = solver.solve(&det(1, lifted, Some(Support::Desk))).unwrap();
    assert_eq!(s.support, Support::Desk);
    // An untracked in-air detection has no reference either.
    let e = solver
        .solve(&Detection {
            track_id: None,
            bbox_xyxy_px: b,
            support: Some(Support::Air),
        })
        .unwrap_err();
    assert!(e.to_string().contains("track none"), "{e}");
}

#[test]
fn box_bottom_above_the_horizon_is_an_error_and_the_solver_goes_on() {
    let cam = TestCamera::simple(0.6, 20.0);
    let marker = marker_for(&cam).unwrap();
    let mut solver = solver_for(&cam, marker, "");
    // The horizon row of a zero-roll camera: v = cy − fy·tan θ.
    let horizon_v = cam.cy - cam.fy * cam.tilt_deg.to_radians().tan();
    for v in [horizon_v, horizon_v - 40.0] {
        let e = solver
            .solve(&det(1, [600.0, v - 30.0, 660.0, v], None))
            .unwrap_err();
        assert!(e.to_string().contains("above the table horizon"), "{e}");
    }
    let ok = solver
        .solve(&det(
            2,
            [600.0, horizon_v + 100.0, 660.0, horizon_v + 140.0],
            None,
        ))
        .unwrap();
    assert!(ok.depth.depth_m.is_finite() && ok.depth.depth_m > 0.0);
}

#[test]
fn bad_boxes_are_per_detection_errors() {
    let cam = TestCamera::simple(0.6, 35.0);
    let marker = marker_for(&cam).unwrap();
    let mut solver = solver_for(&cam, marker, "");
    for bbox in [
        [600.0, 500.0, 600.0, 520.0],
        [620.0, 500.0, 600.0, 520.0],
        [600.0, 530.0, 620.0, 520.0],
        [f64::NAN, 500.0, 620.0, 520.0],
        [600.0, 500.0, f64::INFINITY, 520.0],
    ] {
        let e = solver.solve(&det(1, bbox, None)).unwrap_err();
        assert!(e.to_string().contains("bbox_xyxy_px"), "{bbox:?}: {e}");
    }
}

#[test]
fn explicit_world_from_camera_is_used_for_world_points() {
    let cam = TestCamera::simple(0.7, 30.0);
    let marker = marker_for(&cam).unwrap();
    // A world frame rotated by 90° about z and shifted: robot base frame, say.
    // robot_from_camera = robot_from_world · world_from_camera.
    let (c, s) = (0.0_f64, 1.0_f64);
    let shift = [0.3, -0.2, 0.75];
    let wc = |r: usize, k: usize| -> f64 {
        let axes = [cam.right, cam.down, cam.forward];
        axes[k][r]
    };
    let rz = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]];
    let mut m = [0.0; 16];
    for r in 0..3 {
        for k in 0..3 {
            m[r * 4 + k] = (0..3).map(|j| rz[r][j] * wc(j, k)).sum();
        }
        m[r * 4 + 3] = (0..3).map(|j| rz[r][j] * cam.centre[j]).sum::<f64>() + shift[r];
    }
    m[15] = 1.0;
    let extra = format!("\n[world_from_camera]\nmatrix = {m:?}\n");
    let mut solver = solver_for(&cam, marker, &extra);
    let p = [0.9, -0.15, 0.0];
    let s = solver
        .solve(&det(1, cam.rod_box(p, 0.05, 10.0), None))
        .unwrap();
    let expected = [
        rz[0][0] * p[0] + rz[0][1] * p[1] + shift[0],
        rz[1][0] * p[0] + rz[1][1] * p[1] + shift[1],
        p[2] + shift[2],
    ];
    let got = s.position.unwrap().point_in_world_m;
    for i in 0..3 {
        assert!(
            (got[i] - expected[i]).abs() < 1e-9,
            "{got:?} vs {expected:?}"
        );
    }
}

#[test]
fn without_intrinsics_distances_still_work_but_no_points() {
    let cam = TestCamera::simple(0.6, 35.0);
    let marker = marker_for(&cam).unwrap();
    let with_k = cam.profile_toml(marker.0, marker.1, marker.2, "");
    // Drop the [camera] section: square pixels, no distortion, so fx/fy = 1 as assumed.
    let start = with_k.find("[camera]").unwrap();
    let end = with_k.find("[workspace]").unwrap();
    let without_k = format!("{}{}", &with_k[..start], &with_k[end..]);
    let (_, cal) = Profile::load_str(&without_k).unwrap();
    let mut solver = Solver::new(cal);
    let p = [0.9, 0.2, 0.0];
    let s = solver
        .solve(&det(1, cam.rod_box(p, 0.05, 10.0), None))
        .unwrap();
    assert!(rel(s.depth.depth_m, cam.depth(p)) < 1e-9);
    assert!(s.position.is_none());
}

#[test]
fn with_distortion_exact_contact_points_are_exact_and_boxes_within_tolerance() {
    let dist = [-0.28, 0.09, 0.0012, -0.0008, -0.012];
    let cam = TestCamera::new(
        (1280, 800),
        (983.0, 992.0, 623.7, 402.6),
        dist,
        0.88,
        43.0,
        0.29,
    );
    let marker = marker_for(&cam).unwrap();
    let mut solver = solver_for(&cam, marker, "");
    let mut n = 0;
    for &(x, y) in &[
        (0.9, 0.0),
        (1.1, 0.35),
        (1.3, -0.5),
        (0.75, 0.2),
        (1.6, 0.7),
    ] {
        let p = [x, y, 0.0];
        let contact = cam.project(p);
        if !cam.in_image(contact, 30.0) {
            continue;
        }
        // A box whose bottom-centre is exactly the distorted projection of the table point.
        let bbox = [
            contact[0] - 20.0,
            contact[1] - 40.0,
            contact[0] + 20.0,
            contact[1],
        ];
        let s = solver
            .solve(&det(100 + n, bbox, Some(Support::Desk)))
            .unwrap();
        assert!(
            rel(s.depth.depth_m, cam.depth(p)) < 1e-9,
            "{p:?}: {} vs {}",
            s.depth.depth_m,
            cam.depth(p)
        );
        let w = s.position.unwrap().point_in_world_m;
        for i in 0..3 {
            assert!((w[i] - p[i]).abs() < 1e-8, "{w:?} vs {p:?}");
        }
        // The rod's box from distorted end points: the bottom row is the mean of two distorted
        // rows, so agreement is to the distortion's curvature over the rod (stated: 1e-3).
        let rod = cam.rod_box(p, 0.06, 15.0);
        let s = solver
            .solve(&det(200 + n, rod, Some(Support::Desk)))
            .unwrap();
        assert!(
            rel(s.depth.depth_m, cam.depth(p)) < 1e-3,
            "rod at {p:?}: {}",
            rel(s.depth.depth_m, cam.depth(p))
        );
        n += 1;
    }
    assert!(n >= 3);
}

#[test]
fn worked_vectors_match_truth() {
    let dir = common::vectors_dir();
    for (case, tolerance) in [("case1", 1e-9), ("case2", 1e-9), ("case3", 3e-3)] {
        let case_dir = dir.join(case);
        let text = std::fs::read_to_string(case_dir.join("profile.toml")).unwrap();
        let (_, cal) = Profile::load_str(&text).unwrap();
        let mut solver = Solver::new(cal);
        let dets = std::fs::read_to_string(case_dir.join("detections.jsonl")).unwrap();
        let truth = std::fs::read_to_string(case_dir.join("truth.jsonl")).unwrap();
        let mut truth_lines = truth.lines();
        for line in dets.lines() {
            let frame: serde_json::Value = serde_json::from_str(line).unwrap();
            for d in frame["detections"].as_array().unwrap() {
                let bbox: Vec<f64> = d["bbox_xyxy_px"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_f64().unwrap())
                    .collect();
                let support = d.get("support").and_then(|s| s.as_str()).map(|s| {
                    if s == "air" {
                        Support::Air
                    } else {
                        Support::Desk
                    }
                });
                let s = solver
                    .solve(&Detection {
                        track_id: d["track_id"].as_u64(),
                        bbox_xyxy_px: [bbox[0], bbox[1], bbox[2], bbox[3]],
                        support,
                    })
                    .unwrap();
                let t: serde_json::Value =
                    serde_json::from_str(truth_lines.next().unwrap()).unwrap();
                assert_eq!(
                    s.support.as_str(),
                    t["support"].as_str().unwrap(),
                    "{case} frame {}",
                    frame["frame"]
                );
                let depth = t["depth_m"].as_f64().unwrap();
                assert!(
                    rel(s.depth.depth_m, depth) < tolerance,
                    "{case}: {} vs {depth}",
                    s.depth.depth_m
                );
                let pos = s.position.unwrap();
                for (key, got) in [
                    ("point_in_camera_m", pos.point_in_camera_m),
                    ("point_in_world_m", pos.point_in_world_m),
                ] {
                    let want: Vec<f64> = t[key]
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|v| v.as_f64().unwrap())
                        .collect();
                    for i in 0..3 {
                        assert!(
                            (got[i] - want[i]).abs() < tolerance * depth.max(1.0) * 2.0,
                            "{case} {key}: {got:?} vs {want:?}"
                        );
                    }
                }
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    /// Eq. 7 + Eq. 12 exact over H, θ, K and positions across the whole image.
    #[test]
    fn sweep_on_desk_exact(
        h in 0.3_f64..1.5,
        tilt in 10.0_f64..70.0,
        fx in 400.0_f64..2000.0,
        aspect in 0.95_f64..1.05,
        cx_off in -40.0_f64..40.0,
        cy_off in -40.0_f64..40.0,
        offset in -0.3_f64..0.5,
        fu in 0.02_f64..0.98,
        fv in 0.02_f64..0.98,
    ) {
        let (w, hh) = (1280_u32, 800_u32);
        let cam = TestCamera::new((w, hh), (fx, fx * aspect, 639.5 + cx_off, 399.5 + cy_off), [0.0; 5], h, tilt, offset);
        let marker = marker_for(&cam); prop_assume!(marker.is_some()); let marker = marker.unwrap();
        let px = [fu * f64::from(w - 1), fv * f64::from(hh - 1)];
        let p = cam.table_point_at_ideal(px); prop_assume!(p.is_some()); let p = p.unwrap();
        prop_assume!(cam.depth(p) < 15.0 * h);
        let mut solver = solver_for(&cam, marker, "");
        let s = solver.solve(&det(1, [px[0] - 5.0, px[1] - 9.0, px[0] + 5.0, px[1]], None)).unwrap();
        prop_assert!(rel(s.depth.depth_m, cam.depth(p)) < 1e-9, "{} vs {}", s.depth.depth_m, cam.depth(p));
        let wp = s.position.unwrap().point_in_world_m;
        for i in 0..3 {
            prop_assert!((wp[i] - p[i]).abs() < 1e-9 * (1.0 + cam.depth(p)));
        }
        prop_assert!(s.depth.sigma_depth_m.is_finite() && s.depth.sigma_depth_m > 0.0);
    }

    /// Desk → air → desk, anywhere in view: exact depths, correct supports for lifts ≥ 10 cm.
    #[test]
    fn sweep_desk_air_desk(
        h in 0.4_f64..1.5,
        tilt in 15.0_f64..65.0,
        fx in 600.0_f64..1600.0,
        fu in 0.15_f64..0.85,
        fv in 0.45_f64..0.95,
        lift_frac in 0.15_f64..0.6,
        obj_w in 0.04_f64..0.15,
    ) {
        let cam = TestCamera::new((1280, 800), (fx, fx, 639.5, 399.5), [0.0; 5], h, tilt, 0.0);
        let marker = marker_for(&cam); prop_assume!(marker.is_some()); let marker = marker.unwrap();
        let p = cam.table_point_at_ideal([fu * 1279.0, fv * 799.0]); prop_assume!(p.is_some()); let p = p.unwrap();
        let lift = (lift_frac * h).max(0.1);
        let air = [p[0], p[1], lift];
        let boxes = [cam.rod_box(p, obj_w, 12.0), cam.rod_box(air, obj_w, 12.0), cam.rod_box(p, obj_w, 12.0)];
        for b in &boxes {
            prop_assume!(cam.in_image([b[0], b[1]], 1.0) && cam.in_image([b[2], b[3]], 1.0));
        }
        // Below ~40 px of width, 1 px box noise makes the width ratio too uncertain to call a
        // lift (the threshold grows with it, by design): use support hints there.
        prop_assume!(boxes[0][2] - boxes[0][0] >= 40.0);
        let mut solver = solver_for(&cam, marker, "");
        for (b, (truth, support)) in boxes.iter().zip([(p, Support::Desk), (air, Support::Air), (p, Support::Desk)]) {
            let s = solver.solve(&det(9, *b, None)).unwrap();
            prop_assert_eq!(s.support, support);
            prop_assert!(rel(s.depth.depth_m, cam.depth(truth)) < 1e-9);
        }
    }

    /// The Brown–Conrady inverse converges to < 1e-9 px on ordinary lenses over the whole image.
    #[test]
    fn undistortion_round_trip(
        k1 in -0.35_f64..0.2,
        k2 in -0.1_f64..0.15,
        p1 in -0.002_f64..0.002,
        p2 in -0.002_f64..0.002,
        k3 in -0.02_f64..0.02,
        fu in 0.0_f64..1.0,
        fv in 0.0_f64..1.0,
    ) {
        let k = deskrange::solver::Intrinsics {
            width_px: 1280, height_px: 800, fx_px: 1000.0, fy_px: 1004.0, cx_px: 640.0, cy_px: 400.0,
            distortion: deskrange::solver::Distortion { k1, k2, p1, p2, k3 },
        };
        // An ideal pixel inside the image, distorted, then undistorted again.
        let ideal = [fu * 1279.0, fv * 799.0];
        let raw = k.distort_pixel(ideal);
        let back = k.undistort_pixel(raw).unwrap();
        let again = k.distort_pixel(back.pixel_px);
        prop_assert!((again[0] - raw[0]).abs() < 1e-9 && (again[1] - raw[1]).abs() < 1e-9, "{raw:?} -> {again:?}");
        prop_assert!((back.pixel_px[0] - ideal[0]).abs() < 1e-6 && (back.pixel_px[1] - ideal[1]).abs() < 1e-6);
    }
}
