//! The workspace detector on real table textures (issue 17): scenes of real objects cut out of the
//! RGB-D frames in ../shared by their height above the table, laid on bare table of other frames;
//! and, without ../shared, low-contrast objects painted into the synthetic renderer's empty table.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::float_cmp,
    missing_docs
)]

use deskrange::detect::Detector;
use deskrange::detect::boxes::PixelsRef;
use deskrange::detect::workspace::{WorkspaceDetector, WorkspaceOptions};
use deskrange::eval;
use deskrange::synth::{Scene, render};

use crate::common;

fn iou(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    let ix = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let iy = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let area = |r: &[f64; 4]| (r[2] - r[0]) * (r[3] - r[1]);
    ix * iy / (area(a) + area(b) - ix * iy)
}

/// The demo's empty table, and the same with an object painted at `[x0, y0, x1, y1]` (inclusive
/// pixels): its body the table's colour plus `body`, a label band across its middle the table's
/// colour plus `label`, and a contact shadow (the table at 55 %) in the 6 rows below it.
fn painted(
    body: [i16; 3],
    label: [i16; 3],
    rect: [u32; 4],
) -> (image::RgbImage, image::RgbImage, [f64; 4]) {
    let scene = Scene::demo().unwrap();
    let background = render::render_empty(&scene, &scene.camera().unwrap());
    let mut frame = background.clone();
    let [x0, y0, x1, y1] = rect;
    let band = (y0 + (y1 - y0) / 3, y0 + (y1 - y0) / 2);
    let add =
        |p: [u8; 3], d: [i16; 3]| [0, 1, 2].map(|k| (i16::from(p[k]) + d[k]).clamp(0, 255) as u8);
    for y in y0..=y1 + 6 {
        for x in x0..=x1 {
            let p = frame.get_pixel_mut(x, y);
            p.0 = if y > y1 {
                p.0.map(|c| (f64::from(c) * 0.55).round() as u8)
            } else if (band.0..=band.1).contains(&y) {
                add(p.0, label)
            } else {
                add(p.0, body)
            };
        }
    }
    let truth = [
        f64::from(x0) - 0.5,
        f64::from(y0) - 0.5,
        f64::from(x1) + 0.5,
        f64::from(y1) + 0.5,
    ];
    (background, frame, truth)
}

/// A cup barely lighter than the table (+18 grey levels, under the strong threshold) with a
/// printed label: the legacy detector finds the label only; hysteresis grows it into the cup.
#[test]
fn a_low_contrast_object_is_found_whole_from_its_label() {
    let (background, frame, truth) = painted([18, 18, 18], [-90, -60, -20], [560, 480, 660, 620]);
    let detect = |options: WorkspaceOptions| {
        let mut d = WorkspaceDetector::new(&PixelsRef::rgb(&background), options).unwrap();
        d.detect(0, &PixelsRef::rgb(&frame)).unwrap()
    };
    let boxes = detect(WorkspaceOptions::default());
    assert_eq!(boxes.len(), 1, "{boxes:?}");
    let b = &boxes[0];
    assert!(iou(&b.bbox_xyxy_px, &truth) > 0.95, "{b:?} vs {truth:?}");
    assert!(
        (b.bbox_xyxy_px[3] - truth[3]).abs() <= 1.0,
        "the shadow stays out: {b:?}"
    );
    let legacy = detect(WorkspaceOptions::legacy());
    let best = legacy
        .iter()
        .map(|b| iou(&b.bbox_xyxy_px, &truth))
        .fold(0.0, f64::max);
    assert!(
        best < 0.5,
        "the legacy detector saw only the label: {legacy:?}"
    );
}

/// Fragments of one object split by a 4-row band the colour of the table (under the merge gap)
/// are one box.
#[test]
fn fragments_split_by_a_table_coloured_band_are_merged() {
    let (background, mut frame, truth) = painted([60, 40, 10], [60, 40, 10], [300, 420, 380, 600]);
    for y in 500..504 {
        for x in 300..=380 {
            frame.put_pixel(x, y, *background.get_pixel(x, y));
        }
    }
    let mut d =
        WorkspaceDetector::new(&PixelsRef::rgb(&background), WorkspaceOptions::default()).unwrap();
    let boxes = d.detect(0, &PixelsRef::rgb(&frame)).unwrap();
    assert_eq!(boxes.len(), 1, "{boxes:?}");
    assert!(iou(&boxes[0].bbox_xyxy_px, &truth) > 0.95, "{boxes:?}");
    assert!(d.fragments().len() >= 2, "two fragments merged");
    let mut legacy =
        WorkspaceDetector::new(&PixelsRef::rgb(&background), WorkspaceOptions::legacy()).unwrap();
    assert_eq!(legacy.detect(0, &PixelsRef::rgb(&frame)).unwrap().len(), 2);
}

/// An object barely off the table's colour is reported whole with a low score (its pixels mostly
/// weak); one exactly the table's colour is not invented.
#[test]
fn an_object_the_colour_of_the_table_is_reported_with_a_low_score_or_not_at_all() {
    let (background, frame, _) = painted([18, 18, 18], [-90, -60, -20], [560, 480, 660, 620]);
    let mut d =
        WorkspaceDetector::new(&PixelsRef::rgb(&background), WorkspaceOptions::default()).unwrap();
    let boxes = d.detect(0, &PixelsRef::rgb(&frame)).unwrap();
    assert_eq!(boxes.len(), 1, "{boxes:?}");
    assert!(boxes[0].score < 0.6, "{boxes:?}");
    let (background, frame, _) = painted([60, 40, 10], [60, 40, 10], [560, 480, 660, 620]);
    let mut d =
        WorkspaceDetector::new(&PixelsRef::rgb(&background), WorkspaceOptions::default()).unwrap();
    let clear = d.detect(0, &PixelsRef::rgb(&frame)).unwrap();
    assert!(clear.len() == 1 && clear[0].score > 0.9, "{clear:?}");
    let (background, frame, _) = painted([0, 0, 0], [0, 0, 0], [560, 480, 660, 620]);
    let mut d =
        WorkspaceDetector::new(&PixelsRef::rgb(&background), WorkspaceOptions::default()).unwrap();
    assert!(d.detect(0, &PixelsRef::rgb(&frame)).unwrap().is_empty());
}

/// The figure of issue 17 on the project's own scenes: ≥ 97 % of ≥ 125 objects in ≥ 45 scenes
/// whole (one box, IoU ≥ 0.8, bottom within 3 px), no false box over 2 % of the image.
#[test]
#[ignore = "needs the real RGB-D frames in ../shared/data/rgbd"]
fn real_objects_on_real_tables_come_out_whole() {
    let dir = common::rgbd_dir();
    let frames: Vec<eval::RealFrame> = eval::find_frames(&dir)
        .unwrap()
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let name = f.strip_prefix(&dir).unwrap().display().to_string();
            eval::load_real_frame(f, &name, 1 + i as u64).unwrap()
        })
        .collect();
    assert_eq!(frames.len(), 15);
    let scenes = eval::build_scenes(&frames, &eval::SceneOptions::default());
    let figure = eval::eval_real_texture(&scenes, &WorkspaceOptions::default(), "default");
    let legacy = eval::eval_real_texture(&scenes, &WorkspaceOptions::legacy(), "legacy");
    let md = eval::real_texture_markdown(&[figure.clone(), legacy.clone()]);
    assert!(figure.scenes >= 45 && figure.objects >= 125, "{md}");
    // Measured: 98.5 % whole (132 of 134) against the legacy detector's 76.1 %
    // (docs/accuracy.md; seeds 2 and 3: 99.2 %). The goal is 97 %.
    assert!(figure.whole_percent >= 97.0, "{md}");
    assert!(figure.whole_percent >= legacy.whole_percent + 3.0, "{md}");
    assert!(figure.largest_false_box_percent <= 2.0, "{md}");
    // The truth is the pasted mask: its box bottom is its lowest row.
    for s in &scenes {
        for o in &s.objects {
            assert_eq!(o.bbox_xyxy_px[3], f64::from(o.lowest_row_px) + 0.5);
            assert_eq!(o.area_px, o.pixels.len());
        }
    }
}
