//! `deskrange demo`: the embedded workspace solved on the command line against its ground truth.

use std::fmt::Write as _;

use anyhow::{Context as _, Result};

use super::write_text;
use crate::formats::{self, ResultRecord, Status};
use crate::solver::{Profile, Solver};
use crate::synth::TruthRecord;

/// The embedded demo: `assets/demo/{profile.toml, detections.jsonl, truth.jsonl}`.
pub const DEMO_PROFILE: &str = include_str!("../../assets/demo/profile.toml");
/// The demo's detections.
pub const DEMO_DETECTIONS: &str = include_str!("../../assets/demo/detections.jsonl");
/// The demo's ground truth.
pub const DEMO_TRUTH: &str = include_str!("../../assets/demo/truth.jsonl");

/// `deskrange demo`.
pub(super) fn run() -> Result<()> {
    let (_, calibration) = Profile::load_str(DEMO_PROFILE).context("the embedded demo profile")?;
    let mut solver = Solver::new(calibration);
    let mut results = Vec::new();
    formats::solve_stream(
        &mut solver,
        DEMO_DETECTIONS.as_bytes(),
        &mut results,
        |_| {},
    )?;
    let truth: Vec<TruthRecord> = DEMO_TRUTH
        .lines()
        .map(serde_json::from_str)
        .collect::<Result<_, _>>()
        .context("the embedded demo truth")?;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "deskrange demo: the embedded synthetic workspace (assets/demo), solved from its"
    );
    let _ = writeln!(
        out,
        "profile and detections alone, against the scene's ground truth."
    );
    let _ = writeln!(
        out,
        "(`deskrange` alone opens the same workspace in the desktop app.)\n"
    );
    let _ = writeln!(
        out,
        "{:>5} {:>5} {:<7} {:<5} {:>9} {:>8} {:>9} {:>10}  point_in_world_m",
        "frame", "track", "label", "where", "depth_m", "±σ_mm", "truth_m", "error_mm"
    );
    for (line, t) in results
        .split(|b| *b == b'\n')
        .filter(|l| !l.is_empty())
        .zip(&truth)
    {
        let r: ResultRecord = serde_json::from_slice(line)?;
        if r.status == Status::Error {
            let _ = writeln!(
                out,
                "{:>5} {:>5?} error: {}",
                r.frame,
                r.track_id,
                r.error.unwrap_or_default()
            );
            continue;
        }
        let depth = r.depth_m.unwrap_or(f64::NAN);
        let support = r.support.map_or("?", |s| {
            if s == formats::SupportRecord::Desk {
                "desk"
            } else {
                "air"
            }
        });
        let p = r.point_in_world_m.unwrap_or_default();
        let _ = writeln!(
            out,
            "{:>5} {:>5} {:<7} {:<5} {:>9.4} {:>8.1} {:>9.4} {:>10.6}  [{:.3}, {:.3}, {:.3}]",
            r.frame,
            r.track_id.unwrap_or_default(),
            r.label.as_deref().unwrap_or(""),
            support,
            depth,
            1000.0 * r.sigma_depth_m.unwrap_or_default(),
            t.depth_m,
            1000.0 * (depth - t.depth_m),
            p[0],
            p[1],
            p[2]
        );
    }
    let _ = writeln!(
        out,
        "\nNext: `deskrange solve --profile assets/demo/profile.toml --detections assets/demo/detections.jsonl`"
    );
    write_text(None, &out)
}
