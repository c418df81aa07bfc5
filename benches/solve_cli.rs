//! `deskrange solve` on 200 000 detections including JSON parsing and writing (goal: < 1.5 s,
//! ≥ 10× the paper per detection). The same pipeline as the binary, in memory.
#![allow(
    missing_docs,
    clippy::expect_used,
    clippy::unwrap_used,
    clippy::indexing_slicing
)]

use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use deskrange::formats::solve_stream;
use deskrange::solver::{Profile, Solver};

const PROFILE: &str = include_str!("../assets/demo/profile.toml");
const DETECTIONS: &str = include_str!("../assets/demo/detections.jsonl");

/// The demo's 12 frames × 4 detections, repeated with fresh frame numbers and track ids.
pub fn detections_200k() -> (String, usize) {
    let lines: Vec<serde_json::Value> = DETECTIONS
        .lines()
        .map(|l| serde_json::from_str(l).expect("demo line"))
        .collect();
    let mut out = String::new();
    let mut count = 0;
    let mut frame = 0_u64;
    'outer: for rep in 0_u64.. {
        for line in &lines {
            let mut v = line.clone();
            v["frame"] = frame.into();
            for d in v["detections"].as_array_mut().expect("detections") {
                let id = d["track_id"].as_u64().expect("track") + 4 * rep;
                d["track_id"] = id.into();
                count += 1;
            }
            frame += 1;
            out.push_str(&v.to_string());
            out.push('\n');
            if count >= 200_000 {
                break 'outer;
            }
        }
    }
    (out, count)
}

fn bench(c: &mut Criterion) {
    let (input, count) = detections_200k();
    let (_, cal) = Profile::load_str(PROFILE).expect("demo profile");
    let mut group = c.benchmark_group("solve_jsonl");
    group.throughput(Throughput::Elements(count as u64));
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(10));
    group.bench_function("200k_detections", |b| {
        b.iter(|| {
            let mut solver = Solver::new(cal.clone());
            let mut out = Vec::with_capacity(80 << 20);
            let summary =
                solve_stream(&mut solver, input.as_bytes(), &mut out, |_| {}).expect("solve");
            assert_eq!(summary.detections, count as u64);
            out.len()
        });
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
