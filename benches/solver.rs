//! The solver per detection (goal: ≤ 74 ns, ≥ 1000× the paper's 73.7 µs DC-ATM).
#![allow(
    missing_docs,
    clippy::expect_used,
    clippy::unwrap_used,
    clippy::indexing_slicing
)]

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use deskrange::solver::{Detection, Profile, Solver, Support};

const PROFILE: &str = include_str!("../assets/demo/profile.toml");

fn detections(n: usize, support: Option<Support>) -> Vec<Detection> {
    (0..n)
        .map(|i| {
            let f = i as f64 / n as f64;
            let (u, v) = (200.0 + 800.0 * f, 420.0 + 300.0 * f);
            Detection {
                track_id: Some((i % 16) as u64),
                bbox_xyxy_px: [u, v - 60.0, u + 70.0, v],
                support,
            }
        })
        .collect()
}

fn solver(distortion: &str) -> Solver {
    let text = PROFILE.replace("distortion = [0.0, 0.0, 0.0, 0.0, 0.0]", distortion);
    let (_, cal) = Profile::load_str(&text).expect("bench profile");
    Solver::new(cal)
}

fn bench(c: &mut Criterion) {
    let n = 1024;
    let mut group = c.benchmark_group("solve_per_detection");
    group.throughput(Throughput::Elements(n as u64));
    for (name, distortion, support) in [
        (
            "desk_hinted",
            "distortion = [0.0, 0.0, 0.0, 0.0, 0.0]",
            Some(Support::Desk),
        ),
        (
            "auto_desk_or_air",
            "distortion = [0.0, 0.0, 0.0, 0.0, 0.0]",
            None,
        ),
        (
            "desk_hinted_distorted",
            "distortion = [-0.12, 0.013, 0.0002, -0.0008, 0.0]",
            Some(Support::Desk),
        ),
        (
            "auto_distorted",
            "distortion = [-0.12, 0.013, 0.0002, -0.0008, 0.0]",
            None,
        ),
    ] {
        let dets = detections(n, support);
        let mut s = solver(distortion);
        group.bench_function(name, |b| {
            b.iter(|| {
                let mut acc = 0.0;
                for d in &dets {
                    if let Ok(sol) = s.solve(black_box(d)) {
                        acc += sol.depth.depth_m;
                    }
                }
                black_box(acc)
            });
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
