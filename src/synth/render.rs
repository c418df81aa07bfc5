//! Rendering a scene frame: one ray per pixel through the (distorted) camera, hitting the table,
//! the marker and the cards.

use image::RgbImage;

use super::{Scene, SceneCamera};

fn shade(rgb: [u8; 3], factor: f64) -> [u8; 3] {
    rgb.map(|c| (f64::from(c) * factor).round().clamp(0.0, 255.0) as u8)
}

/// Render frame `frame` of `scene` (pixel centres at integer coordinates, one ray each).
pub fn render_frame(scene: &Scene, camera: &SceneCamera, frame: usize) -> RgbImage {
    let k = &camera.intrinsics;
    let r = camera.world_from_camera.rotation;
    let c = camera.world_from_camera.translation_m;
    let style = &scene.render;
    let marker = &scene.marker;
    // Cards far to near, so nearer ones paint over farther ones.
    let mut cards: Vec<([f64; 5], [u8; 3])> = (0..scene.objects.len())
        .filter_map(|i| {
            let card = scene.card_in_camera(camera, i, frame)?;
            let rgb = scene.objects.get(i)?.rgb;
            (card[4] > 0.0).then_some((card, rgb))
        })
        .collect();
    cards.sort_by(|a, b| b.0[4].total_cmp(&a.0[4]));
    // The ideal (undistorted) normalised point of a raw pixel position.
    let ideal = |raw: [f64; 2]| {
        let xd = (raw[0] - k.cx_px) / k.fx_px;
        let yd = (raw[1] - k.cy_px) / k.fy_px;
        if k.distortion.is_zero() {
            Some((xd, yd))
        } else {
            k.distortion.undistort(xd, yd).map(|(p, _)| p)
        }
    };
    // Where a normalised ray meets the table: in the view's own frame (its marker is there) and
    // in the shared World (the table, its grid and the tag are there).
    let world_from_view = scene.world_from_view.map(|pose| pose.transform());
    let table_hit = |x: f64, y: f64| -> Option<([f64; 2], [f64; 2])> {
        let ray = [
            r[0][0] * x + r[0][1] * y + r[0][2],
            r[1][0] * x + r[1][1] * y + r[1][2],
            r[2][0] * x + r[2][1] * y + r[2][2],
        ];
        if !(ray[2] < 0.0) {
            return None;
        }
        let t = -c[2] / ray[2];
        let (px, py) = (c[0] + t * ray[0], c[1] + t * ray[1]);
        let [tx, ty, _] = world_from_view
            .as_ref()
            .map_or([px, py, 0.0], |w| w.transform_point([px, py, 0.0]));
        Some(([px, py], [tx, ty]))
    };
    let table_point = |x: f64, y: f64| table_hit(x, y).map(|(_, world)| world);
    let tag = scene
        .tag
        .as_ref()
        .and_then(|t| t.pattern().ok().map(|p| (t, p)));
    let mut image = RgbImage::new(k.width_px, k.height_px);
    for (u, v, pixel) in image.enumerate_pixels_mut() {
        let raw = [f64::from(u), f64::from(v)];
        let Some((x, y)) = ideal(raw) else {
            pixel.0 = [0, 0, 0];
            continue;
        };
        // The background: wall, table, marker.
        let mut rgb = shade(
            style.wall_rgb,
            1.0 - 0.15 * (f64::from(v) / f64::from(k.height_px)),
        );
        if let Some(([px, py], [tx, ty])) = table_hit(x, y) {
            let on_table = tx >= style.table_x_m[0]
                && tx <= style.table_x_m[1]
                && ty >= style.table_y_m[0]
                && ty <= style.table_y_m[1];
            if on_table {
                rgb = style.table_rgb;
                if style.grid_m > 0.0 {
                    let near_line = |q: f64| {
                        let f = (q / style.grid_m).rem_euclid(1.0);
                        !(0.01..=0.99).contains(&f)
                    };
                    if near_line(tx) || near_line(ty) {
                        rgb = shade(rgb, 0.93);
                    }
                }
                let on_marker = px >= marker.distance_m
                    && px <= marker.distance_m + marker.depth_m
                    && (py - marker.lateral_m).abs() <= 0.5 * marker.width_m;
                if on_marker {
                    rgb = style.marker_rgb;
                }
                // Area-sampled only near the tag (its margin, and a pixel's footprint beyond).
                if let Some((t, pattern)) = &tag
                    && tx.abs().max(ty.abs()) <= t.outer_half_m() + 0.02
                    && let Some(shade) = tag_shade(t, pattern, raw, rgb, &ideal, &table_point)
                {
                    rgb = shade;
                }
            }
        }
        // The cards: each is the rectangle [xl, xr] × [yt, yb] at depth z in the camera frame.
        for ([xl, xr, yt, yb, z], card_rgb) in &cards {
            let (cx, cy) = (x * z, y * z);
            if cx >= *xl && cx <= *xr && cy >= *yt && cy <= *yb {
                let border = 0.004;
                let edge =
                    cx - xl < border || xr - cx < border || cy - yt < border || yb - cy < border;
                rgb = if edge {
                    shade(*card_rgb, 0.6)
                } else {
                    *card_rgb
                };
            }
        }
        pixel.0 = rgb;
    }
    image
}

/// Ink and paper of the printed tag.
const TAG_BLACK: f64 = 30.0;
const TAG_WHITE: f64 = 235.0;
/// Samples across a pixel on the tag (area sampling: its edges are where they are to a fraction
/// of a pixel, as a camera's are).
const TAG_SAMPLES: usize = 4;

/// Pixel `raw` with the tag drawn over `under` (the table's colour there), area-sampled; `None`
/// where no part of the pixel is on the tag.
fn tag_shade(
    tag: &super::SceneTag,
    pattern: &[Vec<bool>],
    raw: [f64; 2],
    under: [u8; 3],
    ideal: &impl Fn([f64; 2]) -> Option<(f64, f64)>,
    table_point: &impl Fn(f64, f64) -> Option<[f64; 2]>,
) -> Option<[u8; 3]> {
    let mut sum = [0.0f64; 3];
    let mut on_tag = false;
    for sy in 0..TAG_SAMPLES {
        for sx in 0..TAG_SAMPLES {
            let sub = [
                raw[0] - 0.5 + (sx as f64 + 0.5) / TAG_SAMPLES as f64,
                raw[1] - 0.5 + (sy as f64 + 0.5) / TAG_SAMPLES as f64,
            ];
            let shade = ideal(sub)
                .and_then(|(x, y)| table_point(x, y))
                .and_then(|[x, y]| tag.shade_at(pattern, x, y));
            let rgb = match shade {
                Some(white) => {
                    on_tag = true;
                    [if white { TAG_WHITE } else { TAG_BLACK }; 3]
                }
                None => under.map(f64::from),
            };
            for (s, c) in sum.iter_mut().zip(rgb) {
                *s += c;
            }
        }
    }
    let n = (TAG_SAMPLES * TAG_SAMPLES) as f64;
    on_tag.then(|| sum.map(|s| (s / n).round().clamp(0.0, 255.0) as u8))
}

/// The empty workspace (the scene without its objects): what an operator captures for the
/// background-model detector.
pub fn render_empty(scene: &Scene, camera: &SceneCamera) -> RgbImage {
    let empty = Scene {
        objects: Vec::new(),
        ..scene.clone()
    };
    render_frame(&empty, camera, 0)
}
