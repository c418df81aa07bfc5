//! The workspace detector scored on [`RealScene`]s: an object is *whole* when one box covers it
//! with IoU ≥ 0.8 and that box's bottom lies within 3 px of the object's lowest row; a *false box*
//! overlaps no object (IoU < 0.3 with each, and less than half of it inside any object's box).

use std::time::Instant;

use serde::Serialize;

use super::real_texture::RealScene;
use crate::detect::Detector;
use crate::detect::boxes::{BoxDetection, PixelsRef};
use crate::detect::workspace::{WorkspaceDetector, WorkspaceOptions};

/// IoU a whole object's box reaches at least.
pub const WHOLE_IOU_MIN: f64 = 0.8;
/// Largest distance of a whole object's box bottom from its lowest row, pixels.
pub const WHOLE_BOTTOM_MAX_PX: f64 = 3.0;

/// One object's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ObjectScore {
    /// The scene.
    pub scene: String,
    /// The frame the object was cut from.
    pub source: String,
    /// The best box's IoU with the object's box (0 when no box).
    pub iou: f64,
    /// The best box's bottom minus the object's (lowest row + 0.5), pixels (signed: > 0 below).
    pub bottom_error_px: f64,
    /// Boxes overlapping the object's box.
    pub boxes: usize,
    /// Whether it came out whole.
    pub whole: bool,
}

/// The figure over all scenes for one set of options.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RealTextureFigure {
    /// What was run ("default", "legacy").
    pub detector: String,
    /// Scenes.
    pub scenes: usize,
    /// Objects laid.
    pub objects: usize,
    /// Objects whole.
    pub whole: usize,
    /// `whole / objects`, per cent.
    pub whole_percent: f64,
    /// Median and 95th percentile of |bottom error| of the best box, pixels.
    pub bottom_error_median_px: f64,
    /// See [`Self::bottom_error_median_px`].
    pub bottom_error_p95_px: f64,
    /// False boxes, all sizes.
    pub false_boxes: usize,
    /// The largest false box's area, per cent of its image.
    pub largest_false_box_percent: f64,
    /// Mean detection time per frame (`detect` only), milliseconds.
    pub ms_per_frame: f64,
    /// Mean frame size, megapixels.
    pub megapixels: f64,
    /// Every object.
    pub rows: Vec<ObjectScore>,
}

fn iou(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    let ix = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let iy = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = ix * iy;
    let area = |r: &[f64; 4]| (r[2] - r[0]).max(0.0) * (r[3] - r[1]).max(0.0);
    let union = area(a) + area(b) - inter;
    if union > 0.0 { inter / union } else { 0.0 }
}

/// Fraction of `a`'s area inside `b`.
fn inside(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    let ix = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let iy = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let area = (a[2] - a[0]).max(0.0) * (a[3] - a[1]).max(0.0);
    if area > 0.0 { ix * iy / area } else { 0.0 }
}

/// Score one scene's `boxes`: per object, and the false boxes' areas (fractions of the image).
pub fn score_scene(scene: &RealScene, boxes: &[BoxDetection]) -> (Vec<ObjectScore>, Vec<f64>) {
    let objects = scene
        .objects
        .iter()
        .map(|o| {
            let truth = o.bbox_xyxy_px;
            let best = boxes.iter().max_by(|a, b| {
                iou(&a.bbox_xyxy_px, &truth).total_cmp(&iou(&b.bbox_xyxy_px, &truth))
            });
            let (overlap, bottom) = best.map_or((0.0, f64::INFINITY), |b| {
                (
                    iou(&b.bbox_xyxy_px, &truth),
                    b.bbox_xyxy_px[3] - (f64::from(o.lowest_row_px) + 0.5),
                )
            });
            ObjectScore {
                scene: scene.name.clone(),
                source: o.source.clone(),
                iou: overlap,
                bottom_error_px: bottom,
                boxes: boxes
                    .iter()
                    .filter(|b| iou(&b.bbox_xyxy_px, &truth) > 0.0)
                    .count(),
                whole: overlap >= WHOLE_IOU_MIN && bottom.abs() <= WHOLE_BOTTOM_MAX_PX,
            }
        })
        .collect();
    let image_area = f64::from(scene.frame.width()) * f64::from(scene.frame.height());
    let false_boxes = boxes
        .iter()
        .filter(|b| {
            scene.objects.iter().all(|o| {
                iou(&b.bbox_xyxy_px, &o.bbox_xyxy_px) < 0.3
                    && inside(&b.bbox_xyxy_px, &o.bbox_xyxy_px) < 0.5
            })
        })
        .map(|b| {
            let r = b.bbox_xyxy_px;
            (r[2] - r[0]) * (r[3] - r[1]) / image_area
        })
        .collect();
    (objects, false_boxes)
}

/// Run the detector with `options` on every scene and score it.
pub fn eval_real_texture(
    scenes: &[RealScene],
    options: &WorkspaceOptions,
    detector: &str,
) -> RealTextureFigure {
    let mut rows = Vec::new();
    let mut false_areas = Vec::new();
    let (mut seconds, mut megapixels, mut timed) = (0.0, 0.0, 0usize);
    for scene in scenes {
        let Ok(mut d) = WorkspaceDetector::new(&PixelsRef::rgb(&scene.background), options.clone())
        else {
            continue;
        };
        let start = Instant::now();
        let Ok(boxes) = d.detect(0, &PixelsRef::rgb(&scene.frame)) else {
            continue;
        };
        seconds += start.elapsed().as_secs_f64();
        megapixels += f64::from(scene.frame.width()) * f64::from(scene.frame.height()) * 1e-6;
        timed += 1;
        let (objects, falses) = score_scene(scene, &boxes);
        rows.extend(objects);
        false_areas.extend(falses);
    }
    let whole = rows.iter().filter(|r| r.whole).count();
    let mut errors: Vec<f64> = rows.iter().map(|r| r.bottom_error_px.abs()).collect();
    errors.sort_by(f64::total_cmp);
    let pct = |q: f64| {
        errors
            .get(((errors.len().max(1) - 1) as f64 * q).round() as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    RealTextureFigure {
        detector: detector.to_owned(),
        scenes: timed,
        objects: rows.len(),
        whole,
        whole_percent: 100.0 * whole as f64 / rows.len().max(1) as f64,
        bottom_error_median_px: pct(0.5),
        bottom_error_p95_px: pct(0.95),
        false_boxes: false_areas.len(),
        largest_false_box_percent: 100.0 * false_areas.iter().copied().fold(0.0, f64::max),
        ms_per_frame: 1e3 * seconds / timed.max(1) as f64,
        megapixels: megapixels / timed.max(1) as f64,
        rows,
    }
}

/// The figures as a Markdown table, then the objects that did not come out whole.
pub fn real_texture_markdown(figures: &[RealTextureFigure]) -> String {
    let mut md = String::from(
        "| detector | scenes | objects | whole | bottom error median / p95 (px) | false boxes | largest false box | ms/frame (Mpx) |\n|---|---|---|---|---|---|---|---|\n",
    );
    for f in figures {
        md.push_str(&format!(
            "| {} | {} | {} | {} ({:.1} %) | {:.1} / {:.1} | {} | {:.2} % | {:.2} ({:.2}) |\n",
            f.detector,
            f.scenes,
            f.objects,
            f.whole,
            f.whole_percent,
            f.bottom_error_median_px,
            f.bottom_error_p95_px,
            f.false_boxes,
            f.largest_false_box_percent,
            f.ms_per_frame,
            f.megapixels
        ));
    }
    for f in figures {
        let missed: Vec<&ObjectScore> = f.rows.iter().filter(|r| !r.whole).collect();
        if missed.is_empty() {
            continue;
        }
        md.push_str(&format!("\nNot whole ({}):\n\n", f.detector));
        for r in missed {
            md.push_str(&format!(
                "- {} ← {}: IoU {:.2}, bottom {:+.1} px, {} boxes\n",
                r.scene, r.source, r.iou, r.bottom_error_px, r.boxes
            ));
        }
    }
    md
}
