//! Detector speed on this machine's CPU: the workspace background model on a 1280×800 frame
//! (goal ≤ 12 ms, beside the legacy options as baseline), the palm detector, a YOLOv8n-size model at 640×640 through ONNX Runtime
//! (goal ≤ 83 ms, the paper's GPU figure) and tract, its decoding and NMS alone (goal ≤ 5 ms), the
//! hand path tracked and detected on every frame, tracking, and the letterbox alone.
//!
//! The YOLOv8n-size model is not committed (12 MB of random weights): make it with
//! `tools/make-yolov8n-random.py` (default `~/.cache/deskrange/bench/yolov8n-random.onnx`, or
//! `DESKRANGE_BENCH_YOLO=FILE`); without it those benches are skipped with a message.
#![allow(
    missing_docs,
    clippy::expect_used,
    clippy::unwrap_used,
    clippy::indexing_slicing
)]

use std::path::PathBuf;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use deskrange::detect::boxes::{BoxDetection, Letterbox, PixelsRef};
use deskrange::detect::engine::{EngineChoice, Model, find_ort_library};
use deskrange::detect::palm::PalmDetector;
use deskrange::detect::workspace::{WorkspaceDetector, WorkspaceOptions};
use deskrange::detect::yolo::{YoloDetector, YoloOptions, detect_layout, postprocess};
use deskrange::detect::{Detector, Tracker, TrackerOptions};
use deskrange::synth::{Scene, render};

fn engines() -> Vec<(EngineChoice, &'static str)> {
    let mut e = Vec::new();
    if find_ort_library().is_ok() {
        e.push((EngineChoice::Ort, "ort"));
    } else {
        eprintln!("ONNX Runtime not found: its benches are skipped");
    }
    e.push((EngineChoice::Tract, "tract"));
    e
}

fn workspace(c: &mut Criterion) {
    let scene = Scene::demo().unwrap();
    let camera = scene.camera().unwrap();
    let background = render::render_empty(&scene, &camera);
    let frame = render::render_frame(&scene, &camera, 6);
    let mut d =
        WorkspaceDetector::new(&PixelsRef::rgb(&background), WorkspaceOptions::default()).unwrap();
    let rgba = image::DynamicImage::ImageRgb8(frame.clone()).to_rgba8();
    c.bench_function("workspace detector 1280x800 rgb", |b| {
        b.iter(|| d.detect(0, &PixelsRef::rgb(&frame)).unwrap());
    });
    // The baseline in the same run: the options of the detector before issue 17.
    let mut legacy =
        WorkspaceDetector::new(&PixelsRef::rgb(&background), WorkspaceOptions::legacy()).unwrap();
    c.bench_function("workspace detector 1280x800 rgb legacy", |b| {
        b.iter(|| legacy.detect(0, &PixelsRef::rgb(&frame)).unwrap());
    });
    c.bench_function("workspace detector 1280x800 rgba", |b| {
        b.iter(|| {
            d.detect(0, &PixelsRef::rgba(1280, 800, rgba.as_raw()))
                .unwrap()
        });
    });
    c.bench_function("letterbox 1280x800 to 640x640", |b| {
        let lb = Letterbox::fit([1280, 800], [640, 640]);
        b.iter(|| lb.tensor(&PixelsRef::rgb(&frame), [640, 640], false, 0.447));
    });
}

fn palm(c: &mut Criterion) {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let image = image::open(root.join("tests/data/hands/nocurl.jpg"))
        .unwrap()
        .to_rgb8();
    for (engine, name) in engines() {
        let mut d = PalmDetector::load(None, engine, Default::default()).unwrap();
        c.bench_function(&format!("palm detector 480x640 {name}"), |b| {
            b.iter(|| d.detect(0, &PixelsRef::rgb(&image)).unwrap());
        });
    }
}

/// Palm detector + hand landmarks for one hand in a 1280×800 frame (the photo pasted on grey), the
/// whole detection pipeline as `live` runs it (goal ≤ 30 ms on ONNX Runtime).
fn hands(c: &mut Criterion) {
    use deskrange::detect::{BackendKind, DetectSettings};
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let photo = image::open(root.join("tests/data/hands/nocurl.jpg"))
        .unwrap()
        .to_rgb8();
    let mut frame = image::RgbImage::from_pixel(1280, 800, image::Rgb([128, 128, 128]));
    image::imageops::replace(&mut frame, &photo, 400, 80);
    for (engine, name) in engines() {
        // Every frame detected (tracking off) and the tracked path: the landmark model on the
        // region the last frame's landmarks give, the palm detector every `redetect_every`
        // frames while a second hand may come (in line here, as `detect` runs it).
        for (tracking, what) in [(false, "every frame detected"), (true, "tracked")] {
            let mut settings = DetectSettings {
                backend: BackendKind::Palm,
                engine,
                ..DetectSettings::default()
            };
            settings.palm.tracking = Some(tracking);
            let mut p = settings.build_pipeline(None, None).unwrap();
            assert_eq!(p.tracks_hands(), tracking);
            let found = p.process(0, &PixelsRef::rgb(&frame)).unwrap();
            assert_eq!(found.hands.iter().flatten().count(), 1, "one hand");
            let mut group = c.benchmark_group("hands");
            group.sample_size(20);
            let mut next = 1u64;
            group.bench_function(
                format!("palm + landmarks, one hand, 1280x800, {what}, {name}"),
                |b| {
                    b.iter(|| {
                        let out = p.process(next, &PixelsRef::rgb(&frame)).unwrap();
                        next += 1;
                        out
                    });
                },
            );
            group.finish();
        }
    }
}

fn yolo(c: &mut Criterion) {
    let path = std::env::var_os("DESKRANGE_BENCH_YOLO")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(std::env::var_os("HOME").unwrap_or_default())
                .join(".cache/deskrange/bench/yolov8n-random.onnx")
        });
    if !path.is_file() {
        eprintln!(
            "{} missing: run tools/make-yolov8n-random.py to bench a YOLOv8n-size model",
            path.display()
        );
        return;
    }
    let scene = Scene::demo().unwrap();
    let frame = render::render_frame(&scene, &scene.camera().unwrap(), 0);
    for (engine, name) in engines() {
        // Random weights score everything: keep only confident boxes so NMS stays realistic.
        let options = YoloOptions {
            score_min: 0.5,
            ..YoloOptions::default()
        };
        let mut d = YoloDetector::load(&path, None, engine, options).unwrap();
        let mut group = c.benchmark_group("yolo");
        group
            .sample_size(10)
            .measurement_time(Duration::from_secs(if name == "ort" { 8 } else { 30 }));
        group.bench_function(format!("yolov8n-size 640x640 on 1280x800 {name}"), |b| {
            b.iter(|| d.detect(0, &PixelsRef::rgb(&frame)).unwrap());
        });
        group.finish();
    }
    // The YOLO path's own work after the engine: the model's real output on the frame decoded
    // at the default 0.25 threshold (random weights: thousands of candidates), back to image
    // pixels, per-class NMS.
    let engine = engines()[0].0;
    let mut model = Model::load(&path, engine, [640, 640]).unwrap();
    let lb = Letterbox::fit([1280, 800], [640, 640]);
    let outputs = model
        .run(lb.tensor(&PixelsRef::rgb(&frame), [640, 640], false, 114.0 / 255.0))
        .unwrap();
    let output = outputs
        .iter()
        .find(|o| o.squeezed_shape().len() == 2)
        .unwrap();
    let layout = detect_layout(&output.squeezed_shape(), None).unwrap();
    let o = YoloOptions::default();
    let (over, _) = postprocess(&output.data, layout, &o, &lb, [1280, 800]);
    eprintln!(
        "yolo postprocess: {over} of {} candidates over {}",
        layout.1, o.score_min
    );
    c.bench_function(
        "yolo decode + NMS, random weights' output, score 0.25",
        |b| {
            b.iter(|| postprocess(&output.data, layout, &o, &lb, [1280, 800]));
        },
    );
}

fn tracking(c: &mut Criterion) {
    // 20 objects drifting one pixel per frame.
    let boxes = |f: f64| -> Vec<BoxDetection> {
        (0..20)
            .map(|i| {
                let x = 60.0 * f64::from(i) + f;
                BoxDetection {
                    label: "object".into(),
                    score: 1.0,
                    bbox_xyxy_px: [x, 100.0, x + 40.0, 160.0],
                }
            })
            .collect()
    };
    let frames: Vec<Vec<BoxDetection>> = (0..100).map(|f| boxes(f64::from(f))).collect();
    c.bench_function("tracker 20 objects x 100 frames", |b| {
        b.iter(|| {
            let mut t = Tracker::new(TrackerOptions::default());
            for f in &frames {
                t.update(f);
            }
        });
    });
}

criterion_group!(benches, workspace, palm, hands, yolo, tracking);
criterion_main!(benches);
