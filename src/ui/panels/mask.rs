//! *View › Difference mask*: the workspace detector's foreground over the image (strong pixels
//! red, weak pixels grown from them yellow), the fragments it found (thin) and the objects they
//! were merged into (thick), so an operator can see why a box is what it is.
//!
//! The mask is recomputed only when the frame, the empty workspace or the workspace options change
//! (the threshold slider), by the same detector the pipeline runs (one frame, ~10 ms at 1280×800
//! in release).

use egui::{Color32, Stroke, StrokeKind};

use crate::detect::Detector;
use crate::detect::boxes::PixelsRef;
use crate::detect::workspace::{WorkspaceDetector, WorkspaceOptions};
use crate::ui::{App, theme};

/// Strong foreground.
const STRONG: Color32 = Color32::from_rgba_premultiplied(110, 0, 0, 110);
/// Weak foreground kept by hysteresis.
const WEAK: Color32 = Color32::from_rgba_premultiplied(100, 90, 0, 100);
/// Fragment boxes.
const FRAGMENT: Color32 = Color32::from_rgb(255, 200, 0);
/// Merged object boxes.
const OBJECT: Color32 = Color32::from_rgb(255, 60, 60);

/// What the overlay last computed, and for what.
#[derive(Default)]
pub struct MaskView {
    key: Option<MaskKey>,
    texture: Option<egui::TextureHandle>,
    fragments: Vec<[f64; 4]>,
    objects: Vec<[f64; 4]>,
    error: Option<String>,
}

impl std::fmt::Debug for MaskView {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MaskView")
            .field("fragments", &self.fragments.len())
            .field("objects", &self.objects.len())
            .field("error", &self.error)
            .finish_non_exhaustive()
    }
}

#[derive(Debug, Clone, PartialEq)]
struct MaskKey {
    frame: (usize, Option<u64>),
    background: usize,
    options: WorkspaceOptions,
}

/// The mask, fragments and merged objects of the frame on screen, or why there are none.
pub fn mask_overlay_ui(painter: &egui::Painter, app: &mut App) {
    let (Some(frame), Some(background)) = (
        app.work.playback.shown.clone(),
        app.work.detector.background.clone(),
    ) else {
        hint(
            painter,
            app,
            "difference mask: capture the empty workspace first",
        );
        return;
    };
    let key = MaskKey {
        frame: (frame.index, app.work.playback.shown_seq),
        background: std::sync::Arc::as_ptr(&background) as usize,
        options: app.state.detect.workspace.options.clone(),
    };
    let view = &mut app.work.detector.mask_view;
    if view.key.as_ref() != Some(&key) {
        let options = key.options.clone();
        view.key = Some(key);
        let bg = PixelsRef::rgba(background.width_px, background.height_px, &background.rgba);
        let image = PixelsRef::rgba(frame.width_px, frame.height_px, &frame.rgba);
        match WorkspaceDetector::new(&bg, options)
            .map_err(|e| e.to_string())
            .and_then(|mut d| {
                let boxes = d.detect(0, &image).map_err(|e| e.to_string())?;
                Ok((d, boxes))
            }) {
            Ok((mut d, boxes)) => {
                view.error = None;
                view.objects = boxes.iter().map(|b| b.bbox_xyxy_px).collect();
                view.fragments = d.fragments();
                let size = [frame.width_px as usize, frame.height_px as usize];
                let pixels = d
                    .mask()
                    .iter()
                    .zip(d.strong_mask())
                    .map(|(&m, &s)| match (m, s) {
                        (0, _) => Color32::TRANSPARENT,
                        (_, 0) => WEAK,
                        _ => STRONG,
                    })
                    .collect();
                let image = egui::ColorImage::new(size, pixels);
                let options = egui::TextureOptions::NEAREST;
                match &mut view.texture {
                    Some(t) => t.set(image, options),
                    None => {
                        view.texture = Some(painter.ctx().load_texture("mask", image, options));
                    }
                }
            }
            Err(e) => {
                view.error = Some(e);
                view.texture = None;
            }
        }
    }
    let view = &app.work.detector.mask_view;
    if let Some(e) = &view.error {
        hint(painter, app, &format!("difference mask: {e}"));
        return;
    }
    if let Some(t) = &view.texture {
        painter.image(
            t.id(),
            app.work.view.image_rect(),
            egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)),
            Color32::WHITE,
        );
    }
    let v = &app.work.view;
    for (boxes, width, color) in [
        (&view.fragments, 1.0, FRAGMENT),
        (&view.objects, theme::BOX_STROKE_WIDTH + 1.0, OBJECT),
    ] {
        for [x0, y0, x1, y1] in boxes {
            let rect = egui::Rect::from_min_max(
                v.screen_from_image([*x0, *y0]),
                v.screen_from_image([*x1, *y1]),
            );
            painter.rect_stroke(rect, 0.0, Stroke::new(width, color), StrokeKind::Middle);
        }
    }
}

fn hint(painter: &egui::Painter, app: &App, text: &str) {
    painter.text(
        app.work.view.rect.left_top() + egui::vec2(8.0, 8.0),
        egui::Align2::LEFT_TOP,
        text,
        egui::FontId::proportional(theme::HINT_FONT_SIZE),
        theme::HINT,
    );
}
