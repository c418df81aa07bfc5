//! `solve --smooth` end to end: a still box with 1 px of edge noise comes out steadier than the
//! raw points (the filter's own goals are the unit tests of `solver::smooth`), and the rows carry
//! the contract's fields only when asked.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use crate::helpers::demo;
use std::path::Path;
use std::process::Command;

/// 120 frames at 30 fps of one still box, each edge jittered by up to ±1 px (a fixed sequence).
fn still_box_detections() -> String {
    let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut noise = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state % 2001) as f64 / 1000.0 - 1.0
    };
    let mut out = String::new();
    for frame in 0..120 {
        let b = [
            600.0 + noise(),
            420.0 + noise(),
            680.0 + noise(),
            500.0 + noise(),
        ];
        out.push_str(&format!(
            "{{\"frame\":{frame},\"time_s\":{:?},\"detections\":[{{\"track_id\":1,\"bbox_xyxy_px\":{b:?}}}]}}\n",
            f64::from(frame) / 30.0
        ));
    }
    out
}

fn solve(dir: &Path, detections: &str, smooth: bool) -> Vec<serde_json::Value> {
    let input = dir.join("dets.jsonl");
    std::fs::write(&input, detections).unwrap();
    let output = dir.join(if smooth { "smooth.jsonl" } else { "raw.jsonl" });
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_deskrange"));
    cmd.args(["solve", "--profile", &demo("profile.toml"), "--detections"])
        .arg(&input)
        .arg("--output")
        .arg(&output);
    if smooth {
        cmd.arg("--smooth");
    }
    crate::helpers::run_ok(&mut cmd);
    crate::helpers::read_jsonl(&output)
}

fn std_m(points: &[[f64; 3]]) -> f64 {
    let n = points.len() as f64;
    let mean: Vec<f64> = (0..3)
        .map(|k| points.iter().map(|p| p[k]).sum::<f64>() / n)
        .collect();
    (points
        .iter()
        .map(|p| (0..3).map(|k| (p[k] - mean[k]).powi(2)).sum::<f64>())
        .sum::<f64>()
        / n)
        .sqrt()
}

fn point(row: &serde_json::Value, key: &str) -> [f64; 3] {
    let v = row[key]
        .as_array()
        .unwrap_or_else(|| panic!("no {key} in {row}"));
    [0, 1, 2].map(|k| v[k].as_f64().unwrap())
}

#[test]
fn smooth_rows_are_steadier_than_raw_ones_and_carry_the_fields() {
    let dir = tempfile::tempdir().unwrap();
    let dets = still_box_detections();
    let raw_rows = solve(dir.path(), &dets, false);
    assert!(
        raw_rows
            .iter()
            .all(|r| r.get("filtered_point_in_world_m").is_none())
    );
    let rows = solve(dir.path(), &dets, true);
    assert_eq!(rows.len(), 120);
    // After a second of settling, compare the spread of the raw and the filtered points.
    let tail = &rows[30..];
    let raw: Vec<[f64; 3]> = tail.iter().map(|r| point(r, "point_in_world_m")).collect();
    let filtered: Vec<[f64; 3]> = tail
        .iter()
        .map(|r| point(r, "filtered_point_in_world_m"))
        .collect();
    let (raw_std, filtered_std) = (std_m(&raw), std_m(&filtered));
    assert!(
        filtered_std < 0.3 * raw_std,
        "filtered {filtered_std} m vs raw {raw_std} m"
    );
    for r in tail {
        let v = point(r, "velocity_in_world_m_s");
        assert!(
            v.iter().all(|x| x.abs() < 0.05),
            "a still box moves at {v:?}"
        );
        let sigma = r["sigma_filtered_m"].as_f64().unwrap();
        assert!(sigma > 0.0 && sigma < 0.01, "{sigma}");
        // Still: no motion end is predicted.
        assert!(r.get("motion_end_in_world_m").is_none(), "{r}");
    }
}
