//! A plane needs no marker (the second-round contract): `model = "plane"` with H, θ, φ alone, a
//! `[world_from_camera]` alone, or a `[tag]`'s four corners — each solving on-desk and in-air
//! detections exactly against the independent test camera, without W, L′ or `[marker]`.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use crate::common;

use common::{TestCamera, det, rel};
use deskrange::solver::{DistanceModel, Profile, Solver, Support};

/// The independent test camera, rolled, with or without lens distortion.
fn camera(roll_deg: f64, distorted: bool) -> TestCamera {
    TestCamera::bench(distorted).rolled(roll_deg)
}

/// On-desk boxes at many table points read back their true depth, and a lifted one its own.
fn assert_exact(cam: &TestCamera, text: &str) {
    let (_, cal) = Profile::load_str(text).unwrap_or_else(|e| panic!("{e}\n{text}"));
    assert_eq!(cal.model(), DistanceModel::Plane);
    assert!(cal.marker().is_none(), "no marker was given");
    let mut solver = Solver::new(cal);
    for (i, (x, y)) in [(0.7, 0.0), (0.9, 0.15), (1.1, -0.2), (0.8, 0.3)]
        .into_iter()
        .enumerate()
    {
        let p = [x, y, 0.0];
        let b = cam.rod_box(p, 0.02, 30.0);
        let s = solver
            .solve(&det(i as u64, b, Some(Support::Desk)))
            .unwrap();
        // The rod's box bottom is at its centre's row: the contact point is the rod's middle.
        let want = cam.depth(p);
        assert!(
            rel(s.depth.depth_m, want) < 1e-9,
            "{} vs {want}",
            s.depth.depth_m
        );
    }
    // A track seen on the desk, then lifted 10 cm: Eq. 11 from the desk reference alone.
    let p = [0.85, 0.05, 0.0];
    let desk = cam.rod_box(p, 0.08, 40.0);
    solver.solve(&det(9, desk, Some(Support::Desk))).unwrap();
    let lifted = [0.85, 0.05, 0.10];
    let air = cam.rod_box(lifted, 0.08, 40.0);
    let s = solver.solve(&det(9, air, Some(Support::Air))).unwrap();
    assert!(rel(s.depth.depth_m, cam.depth(lifted)) < 1e-9);
}

#[test]
fn h_theta_phi_alone_make_a_plane_profile() {
    for roll in [0.0, 7.5, -12.0] {
        let cam = camera(roll, false);
        let text = format!(
            "{}[workspace]\ncamera_height_m = {:?}\ncamera_tilt_deg = {:?}\ncamera_roll_deg = {:?}\nmodel = \"plane\"\n",
            cam.camera_toml(),
            cam.height_m,
            cam.tilt_deg,
            roll
        );
        assert_exact(&cam, &text);
    }
}

#[test]
fn world_from_camera_alone_makes_a_plane_profile() {
    let cam = camera(9.0, false);
    // A robot's world: the test camera's frame, shifted and turned about the vertical.
    let (s, c) = 0.4_f64.sin_cos();
    let turn = |v: [f64; 3]| [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]];
    let columns = [turn(cam.right), turn(cam.down), turn(cam.forward)];
    let t = turn(cam.centre);
    let t = [t[0] + 0.3, t[1] - 0.2, t[2]];
    let m: Vec<f64> = (0..3)
        .flat_map(|i| [columns[0][i], columns[1][i], columns[2][i], t[i]])
        .chain([0.0, 0.0, 0.0, 1.0])
        .collect();
    let text = format!("{}[world_from_camera]\nmatrix = {m:?}\n", cam.camera_toml());
    assert_exact(&cam, &text);
    let (_, cal) = Profile::load_str(&text).unwrap();
    assert!((cal.camera_height_m() - cam.height_m).abs() < 1e-12);
    assert!((cal.tilt_rad().to_degrees() - cam.tilt_deg).abs() < 1e-9);
    assert!((cal.roll_rad().to_degrees() - 9.0).abs() < 1e-9);
    // Points come out in the robot's world.
    let p = [0.9, 0.1, 0.0];
    let mut solver = Solver::new(cal);
    let sol = solver
        .solve(&det(1, cam.rod_box(p, 0.02, 30.0), Some(Support::Desk)))
        .unwrap();
    let want = turn(p);
    let got = sol.position.unwrap().point_in_world_m;
    for k in 0..3 {
        assert!(
            (got[k] - (want[k] + [0.3, -0.2, 0.0][k])).abs() < 1e-9,
            "{got:?}"
        );
    }
}

/// The four corners of a square tag of side `size` centred at `(x, y)` on the table, turned by
/// `yaw` about the vertical, in AprilTag's order (bottom-left, bottom-right, top-right,
/// top-left of the printed tag; counter-clockwise on screen for a tag facing up).
fn tag_corners(cam: &TestCamera, x: f64, y: f64, size: f64, yaw: f64) -> [[f64; 2]; 4] {
    let (s, c) = yaw.sin_cos();
    let h = 0.5 * size;
    // Tag frame: its x to the camera's right (−Y world), its y away from the camera (+X).
    let local = [[-h, -h], [h, -h], [h, h], [-h, h]];
    local.map(|[u, v]| {
        let (u, v) = (c * u - s * v, s * u + c * v);
        cam.project([x + v, y - u, 0.0])
    })
}

#[test]
fn a_tag_alone_gives_the_plane_exactly_and_an_automatic_marker() {
    for (roll, yaw) in [(0.0, 0.0), (6.0, 0.7), (-10.0, 2.2), (3.0, -1.9)] {
        let cam = camera(roll, true);
        let c = tag_corners(&cam, 0.8, 0.05, 0.1, yaw);
        let text = format!(
            "{}[tag]\nfamily = \"tag36h11\"\nid = 17\nsize_m = 0.1\ncorners_px = {c:?}\n",
            cam.camera_toml()
        );
        let (_, cal) = Profile::load_str(&text).unwrap_or_else(|e| panic!("{e}\n{text}"));
        assert!(
            (cal.camera_height_m() - cam.height_m).abs() < 1e-6,
            "H {}",
            cal.camera_height_m()
        );
        assert!((cal.tilt_rad().to_degrees() - cam.tilt_deg).abs() < 1e-6);
        assert!((cal.roll_rad().to_degrees() - roll).abs() < 1e-6);
        // The near edge is a marker too (Eq. 7 gets one without a click).
        assert!(cal.marker().is_some() && cal.marker_width_m() == Some(0.1));
    }
}

#[test]
fn tag_and_plane_refusals_name_the_field() {
    let cam = camera(0.0, true);
    let c = tag_corners(&cam, 0.8, 0.0, 0.1, 0.0);
    let base = cam.camera_toml();
    let cases = [
        (
            format!("{base}[tag]\nfamily = \"tag99h1\"\nsize_m = 0.1\ncorners_px = {c:?}\n"),
            "tag.family",
        ),
        (
            format!("{base}[tag]\nfamily = \"tag36h11\"\nsize_m = -0.1\ncorners_px = {c:?}\n"),
            "tag.size_m",
        ),
        (
            format!(
                "{base}[tag]\nfamily = \"tag36h11\"\nsize_m = 0.1\ncorners_px = {c:?}\n[sheet]\nwidth_m = 0.297\ndepth_m = 0.21\ncorners_px = {c:?}\n"
            ),
            "tag must be absent",
        ),
        (
            format!(
                "{base}[workspace]\ncamera_height_m = 0.6\ncamera_tilt_deg = 35.0\nmodel = \"marker\"\n"
            ),
            "workspace.marker_width_m",
        ),
        (
            format!(
                "{base}[workspace]\ncamera_height_m = 0.6\ncamera_tilt_deg = 35.0\nmarker_width_m = 0.1\nmodel = \"plane\"\n"
            ),
            "workspace.marker_distance_m",
        ),
        (
            "schema = \"deskrange/profile@1\"\n[workspace]\ncamera_height_m = 0.6\ncamera_tilt_deg = 35.0\nmodel = \"plane\"\n".to_owned(),
            "without [camera]",
        ),
    ];
    for (text, want) in cases {
        let e = Profile::load_str(&text).unwrap_err().to_string();
        assert!(e.contains(want), "{want}: {e}");
    }
}
