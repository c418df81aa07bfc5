//! `deskrange eval rgbd` on a synthetic depth frame whose plane is known (an independent look-at
//! camera renders the table's depth in millimetres), and on the real frames in ../shared.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::float_cmp,
    missing_docs
)]

use crate::common;

use common::TestCamera;

/// A 640×480 depth frame of a bare table seen by `c`, with a box standing on it (to be rejected by
/// the plane fit), written as `<dir>/{depth.png, camera.json}`.
fn write_frame(dir: &std::path::Path, c: &TestCamera) {
    std::fs::create_dir_all(dir).unwrap();
    let mut depth = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(c.width_px, c.height_px);
    for (u, v, p) in depth.enumerate_pixels_mut() {
        let px = [f64::from(u), f64::from(v)];
        if (280..360).contains(&u) && (150..230).contains(&v) {
            // A box top 12 cm nearer than the table behind it.
            if let Some(w) = c.table_point_at_ideal(px) {
                p.0[0] = ((c.depth(w) - 0.12) * 1000.0).round() as u16;
            }
            continue;
        }
        p.0[0] = c
            .table_point_at_ideal(px)
            .map_or(0, |w| (c.depth(w) * 1000.0).round() as u16);
    }
    depth.save(dir.join("depth.png")).unwrap();
    std::fs::write(
        dir.join("camera.json"),
        format!(
            r#"{{"width_px": {}, "height_px": {}, "fx_px": {}, "fy_px": {}, "cx_px": {}, "cy_px": {}, "depth_unit_m": 0.001, "intrinsics": "synthetic"}}"#,
            c.width_px, c.height_px, c.fx, c.fy, c.cx, c.cy
        ),
    )
    .unwrap();
}

/// A 640×480 camera 0.6 m above the table, tilted 40°, rolled `roll_deg`.
fn camera_rolled(roll_deg: f64) -> TestCamera {
    TestCamera::new(
        (640, 480),
        (600.0, 600.0, 319.5, 239.5),
        [0.0; 5],
        0.6,
        40.0,
        0.0,
    )
    .rolled(roll_deg)
}

#[test]
fn a_known_plane_is_recovered_and_the_methods_rank_as_they_should() {
    let dir = tempfile::tempdir().unwrap();
    let c = camera_rolled(10.0);
    write_frame(&dir.path().join("synthetic/000000"), &c);
    let (report, _) = deskrange::eval::eval_frame(
        &dir.path().join("synthetic/000000"),
        "synthetic/000000",
        4,
        3,
    )
    .unwrap();
    assert!(
        (report.camera_height_m - 0.6).abs() < 2e-3,
        "H {}",
        report.camera_height_m
    );
    assert!(
        (report.tilt_deg - 40.0).abs() < 0.2,
        "θ {}",
        report.tilt_deg
    );
    assert!(
        (report.roll_deg - 10.0).abs() < 0.2,
        "φ {}",
        report.roll_deg
    );
    let m = |name: &str| {
        report
            .methods
            .iter()
            .find(|s| s.method.starts_with(name))
            .unwrap()
            .clone()
    };
    // Millimetre quantisation only: the plane model is exact to ~0.1 %.
    assert!(
        m("plane").median_percent < 0.1 && m("plane").p95_percent < 0.2,
        "{:?}",
        m("plane")
    );
    assert!(m("sheet").median_percent < 0.5, "{:?}", m("sheet"));
    // The paper's method ignores the 10° roll: several per cent off.
    assert!(
        m("paper (measured").median_percent > 1.0,
        "{:?}",
        m("paper (measured")
    );
}

/// A low table seen with the floor on both sides: the floor has more points than the table (two
/// strips), but in two pieces; a patch at the table's height beyond the floor (a chair's seat), and
/// a ring of mixed pixels around the table's edge, halfway between the table and the floor.
#[test]
fn the_table_is_the_largest_flat_surface_not_the_plane_with_most_points() {
    let dir = tempfile::tempdir().unwrap();
    let c = camera_rolled(4.0);
    let frame = dir.path().join("synthetic/floor");
    std::fs::create_dir_all(&frame).unwrap();
    // The floor lies 0.45 m below the table: along any ray its depth is (H + 0.45) / H times the
    // table's.
    let floor = (0.6 + 0.45) / 0.6;
    let mut depth = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(640, 480);
    for (u, v, p) in depth.enumerate_pixels_mut() {
        let Some(w) = c.table_point_at_ideal([f64::from(u), f64::from(v)]) else {
            continue;
        };
        let table_mm = c.depth(w) * 1000.0;
        let mm = match u {
            // The table, and its edge: two columns of mixed readings each side.
            200..=439 => table_mm,
            198..=199 | 440..=441 => 0.5 * (table_mm + floor * table_mm),
            // The gap where the table's edge hides everything (no reading).
            190..=197 | 442..=449 => 0.0,
            // A seat at the table's height, in the floor's left strip.
            20..=90 if v < 100 => table_mm,
            _ => floor * table_mm,
        };
        p.0[0] = mm.round() as u16;
    }
    depth.save(frame.join("depth.png")).unwrap();
    std::fs::write(
        frame.join("camera.json"),
        r#"{"width_px": 640, "height_px": 480, "fx_px": 600.0, "fy_px": 600.0, "cx_px": 319.5, "cy_px": 239.5, "depth_unit_m": 0.001, "intrinsics": "synthetic"}"#,
    )
    .unwrap();
    let (report, _) = deskrange::eval::eval_frame(&frame, "synthetic/floor", 2, 5).unwrap();
    // The table's height, not the floor's (1.05 m).
    assert!(
        (report.camera_height_m - 0.6).abs() < 2e-3,
        "H {}",
        report.camera_height_m
    );
    assert!((report.roll_deg - 4.0).abs() < 0.2, "φ {}", report.roll_deg);
    // Neither the seat nor the mixed pixels are charged to the plane model.
    let plane = report
        .methods
        .iter()
        .find(|m| m.method.starts_with("plane"))
        .unwrap();
    assert!(
        plane.median_percent < 0.1 && plane.p95_percent < 0.2,
        "{plane:?}"
    );
    assert!(report.plane_rms_mm < 0.5, "{}", report.plane_rms_mm);
}

#[test]
#[ignore = "needs the real RGB-D frames in ../shared/data/rgbd (the project's shared folder)"]
fn the_cli_writes_markdown_and_json_for_the_real_frames() {
    let data = common::rgbd_dir();
    let out = tempfile::tempdir().unwrap();
    crate::helpers::run_ok(
        std::process::Command::new(env!("CARGO_BIN_EXE_deskrange"))
            .args(["eval", "rgbd"])
            .arg(data.join("ucn"))
            .args(["--draws", "2", "--out"])
            .arg(out.path()),
    );
    let md = std::fs::read_to_string(out.path().join("report.md")).unwrap();
    assert!(
        md.contains("| 000000 |") && md.contains("**all frames**"),
        "{md}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.path().join("report.json")).unwrap())
            .unwrap();
    let frames = json["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 9);
    // The goals on the real frames: the plane model with the true roll, median ≤ 0.5 % and p95 ≤
    // 1.5 % on every frame; sheet calibration median ≤ 0.75 %, p95 ≤ 2 %. Every camera here is
    // within 0.7 m of its table (000005 and 000006 look down at a low table on a carpet, 0.95 m and
    // 1.15 m above the floor: the floor is not the table).
    for f in frames {
        assert!(f["camera_height_m"].as_f64().unwrap() < 0.75, "{f}");
        let by = |name: &str| {
            f["methods"]
                .as_array()
                .unwrap()
                .iter()
                .find(|m| m["method"].as_str().unwrap().starts_with(name))
                .unwrap()
                .clone()
        };
        assert!(
            by("plane")["median_percent"].as_f64().unwrap() <= 0.5,
            "{f}"
        );
        assert!(by("plane")["p95_percent"].as_f64().unwrap() <= 1.5, "{f}");
        assert!(
            by("sheet")["median_percent"].as_f64().unwrap() <= 0.75,
            "{f}"
        );
        assert!(by("sheet")["p95_percent"].as_f64().unwrap() <= 2.0, "{f}");
    }
}

#[test]
fn synthetic_sweeps_show_the_paper_failing_with_roll_and_the_air_goal_met() {
    let scene = deskrange::synth::Scene::demo().unwrap();
    let r = deskrange::eval::eval_synth(&scene, 2, 5, |_, _| {});
    let roll = r
        .sweeps
        .iter()
        .find(|s| s.parameter.starts_with("roll"))
        .unwrap();
    let median = |row: &deskrange::eval::SweepRow, m: &str| {
        row.methods
            .iter()
            .find(|s| s.method.starts_with(m))
            .unwrap()
            .median_percent
    };
    for row in &roll.rows {
        assert!(median(row, "plane") < 0.5, "{row:?}");
        assert!(median(row, "sheet") < 0.75, "{row:?}");
    }
    // Eq. 7 ignores the roll: fine at 0°, several per cent at 10°.
    assert!(median(&roll.rows[0], "paper (measured") < 0.5);
    assert!(median(&roll.rows[2], "paper (measured") > 3.0);
    // Every sweep point ran (the demo scene stays in view).
    for s in &r.sweeps {
        for row in &s.rows {
            assert!(
                row.methods.iter().any(|m| m.samples > 0),
                "{}: {row:?}",
                s.parameter
            );
        }
    }
    // In the air with 1 px box noise: median ≤ 3 %.
    for l in &r.lift {
        assert!(l.samples > 0 && l.median_percent <= 3.0, "{l:?}");
    }
    let md = deskrange::eval::synth_markdown(&r);
    assert!(md.contains("**In the air**") && md.contains("roll φ"));
}
