//! AprilTag detection on a 1280×800 frame (one tag36h11 tag, 90 px wide, on a textured table),
//! with and without the lens, and a 640×480 frame. Figures in docs/benchmarks.md.

#![allow(
    missing_docs,
    clippy::unwrap_used,
    clippy::indexing_slicing,
    clippy::cast_lossless
)]

use criterion::{Criterion, criterion_group, criterion_main};
use deskrange::calib::apriltag::{GrayView, TagFamily, TagOptions, detect_tags};
use deskrange::solver::Intrinsics;
use deskrange::solver::camera::Distortion;

/// A frame with tag `id` seen through a homography (4x4 supersampled), on a textured table.
fn frame(width: usize, height: usize, centre: [f64; 2], half_px: f64) -> Vec<u8> {
    let grid = TagFamily::Tag36h11.pattern(17).unwrap();
    let w = grid.len() as f64;
    let (s, c) = 0.3_f64.sin_cos();
    let mut img = vec![0u8; width * height];
    for y in 0..height {
        for x in 0..width {
            let table = 120.0 + 25.0 * ((x as f64) * 0.13).sin() * ((y as f64) * 0.07).cos();
            let mut sum = 0.0;
            for k in 0..16 {
                let px = x as f64 - 0.375 + 0.25 * (k % 4) as f64 - centre[0];
                let py = y as f64 - 0.375 + 0.25 * (k / 4) as f64 - centre[1];
                // Foreshortened 0.6 along y, rotated.
                let u = (c * px + s * py) / half_px;
                let v = (-s * px + c * py) / (0.6 * half_px);
                let (cx, cy) = (((u + 1.0) / 2.0 * w).floor(), ((v + 1.0) / 2.0 * w).floor());
                sum += if cx < -1.0 || cy < -1.0 || cx > w || cy > w {
                    table
                } else if cx < 0.0
                    || cy < 0.0
                    || cx >= w
                    || cy >= w
                    || grid[cy as usize][cx as usize]
                {
                    215.0
                } else {
                    30.0
                };
            }
            img[y * width + x] = (sum / 16.0) as u8;
        }
    }
    img
}

fn bench(c: &mut Criterion) {
    let big = frame(1280, 800, [700.0, 500.0], 45.0);
    let small = frame(640, 480, [300.0, 300.0], 30.0);
    let lens = Intrinsics {
        width_px: 1280,
        height_px: 800,
        fx_px: 910.0,
        fy_px: 905.0,
        cx_px: 641.0,
        cy_px: 398.0,
        distortion: Distortion::from_array([-0.12, 0.03, 0.0005, -0.0003, 0.0]),
    };
    let options = TagOptions::default();
    let view = GrayView::new(1280, 800, &big).unwrap();
    assert_eq!(
        detect_tags(view, TagFamily::Tag36h11, &options, None).len(),
        1
    );
    c.bench_function("tag36h11 1280x800", |b| {
        b.iter(|| detect_tags(view, TagFamily::Tag36h11, &options, None));
    });
    c.bench_function("tag36h11 1280x800 with lens", |b| {
        b.iter(|| detect_tags(view, TagFamily::Tag36h11, &options, Some(&lens)));
    });
    let view = GrayView::new(640, 480, &small).unwrap();
    assert_eq!(
        detect_tags(view, TagFamily::Tag36h11, &options, None).len(),
        1
    );
    c.bench_function("tag36h11 640x480", |b| {
        b.iter(|| detect_tags(view, TagFamily::Tag36h11, &options, None));
    });
    std::fs::create_dir_all("target/bench-frames").ok();
    std::fs::write("target/bench-frames/tag_1280x800.gray", &big).ok();
}

criterion_group!(benches, bench);
criterion_main!(benches);
