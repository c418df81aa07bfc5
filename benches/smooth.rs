//! Filter + motion-end prediction per track per frame.
#![allow(missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use deskrange::solver::smooth::{SmoothConfig, Smoother};
use std::hint::black_box;

/// A still 0.5 s, a 0.4 m reach over 1 s (curved by 5 cm), still 0.5 s, at 30 fps, with a fixed
/// pseudo-noise of ~1 mm lateral / ~8 mm depth.
type Frame = (f64, [f64; 3], [[f64; 3]; 3], bool);

fn sequence() -> Vec<Frame> {
    let mut out = Vec::new();
    let mut state = 0x1234_5678_9abc_def1_u64;
    let mut noise = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    for i in 0..60 {
        let t = f64::from(i) / 30.0;
        let tau = ((t - 0.5) / 1.0).clamp(0.0, 1.0);
        let s = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau);
        let p = [
            0.6 + 0.4 * s + 0.027 * noise(),
            0.1 + 0.003 * noise(),
            0.05 * 4.0 * s * (1.0 - s) + 0.016 * noise(),
        ];
        let c = [
            [6.0e-5, 0.0, -3.0e-5],
            [0.0, 1.0e-6, 0.0],
            [-3.0e-5, 0.0, 2.2e-5],
        ];
        out.push((t, p, c, tau > 0.0 && tau < 1.0));
    }
    out
}

fn bench(c: &mut Criterion) {
    let seq = sequence();
    let frames = seq.len();
    let mut group = c.benchmark_group("smoother");
    type Variant = (&'static str, fn(&mut SmoothConfig));
    let variants: [Variant; 3] = [
        ("filter+motion_end", |_| {}),
        ("filter+motion_end straight model only", |c| {
            c.motion.curvature_prior_m = 0.0;
        }),
        // A start speed no object reaches: the predictor never fits.
        ("filter_only", |c| c.motion.start_speed_m_s = f64::INFINITY),
    ];
    for (name, tweak) in variants {
        let mut config = SmoothConfig::default();
        tweak(&mut config);
        group.bench_function(format!("{name} ({frames} frames)"), |b| {
            b.iter(|| {
                let mut sm = Smoother::new(config);
                for &(t, p, cov, air) in &seq {
                    black_box(sm.update(1, t, p, cov, air).ok());
                }
            });
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
