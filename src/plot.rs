//! A small raster scatter plot (PNG) for the evaluation reports: axes, ticks labelled with a
//! built-in 3×5 digit font, one colour per series. Titles and legends go in the Markdown beside it.

use image::{Rgb, RgbImage};

/// One series: points `(x, y)` and a colour.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Colour.
    pub rgb: [u8; 3],
    /// Points.
    pub points: Vec<[f64; 2]>,
}

/// Series colours, in order.
pub const PALETTE: [[u8; 3]; 6] = [
    [214, 39, 40],
    [255, 127, 14],
    [31, 119, 180],
    [44, 160, 44],
    [148, 103, 189],
    [140, 86, 75],
];

const GLYPHS: &[(char, [u8; 5])] = &[
    ('0', [0b111, 0b101, 0b101, 0b101, 0b111]),
    ('1', [0b010, 0b110, 0b010, 0b010, 0b111]),
    ('2', [0b111, 0b001, 0b111, 0b100, 0b111]),
    ('3', [0b111, 0b001, 0b111, 0b001, 0b111]),
    ('4', [0b101, 0b101, 0b111, 0b001, 0b001]),
    ('5', [0b111, 0b100, 0b111, 0b001, 0b111]),
    ('6', [0b111, 0b100, 0b111, 0b101, 0b111]),
    ('7', [0b111, 0b001, 0b010, 0b010, 0b010]),
    ('8', [0b111, 0b101, 0b111, 0b101, 0b111]),
    ('9', [0b111, 0b101, 0b111, 0b001, 0b111]),
    ('-', [0b000, 0b000, 0b111, 0b000, 0b000]),
    ('.', [0b000, 0b000, 0b000, 0b000, 0b010]),
];

fn put(img: &mut RgbImage, x: i64, y: i64, rgb: [u8; 3]) {
    if x >= 0 && y >= 0 && x < i64::from(img.width()) && y < i64::from(img.height()) {
        img.put_pixel(x as u32, y as u32, Rgb(rgb));
    }
}

fn text(img: &mut RgbImage, x: i64, y: i64, s: &str, rgb: [u8; 3]) {
    let scale = 2;
    for (i, ch) in s.chars().enumerate() {
        let Some((_, rows)) = GLYPHS.iter().find(|(c, _)| *c == ch) else {
            continue;
        };
        for (r, bits) in rows.iter().enumerate() {
            for c in 0..3 {
                if bits & (0b100 >> c) != 0 {
                    for dy in 0..scale {
                        for dx in 0..scale {
                            put(
                                img,
                                x + (i as i64 * 4 + c) * scale + dx,
                                y + r as i64 * scale + dy,
                                rgb,
                            );
                        }
                    }
                }
            }
        }
    }
}

fn nice_step(span: f64) -> f64 {
    let raw = span / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag)
}

fn label(v: f64, step: f64) -> String {
    let decimals = if step >= 1.0 {
        0
    } else {
        (-step.log10().floor()) as usize
    };
    format!("{v:.decimals$}")
}

/// A `width × height` scatter plot of `series` over `x_range × y_range` (points outside are
/// drawn on the border), with a zero line.
pub fn scatter(
    series: &[Series],
    x_range: [f64; 2],
    y_range: [f64; 2],
    width: u32,
    height: u32,
) -> RgbImage {
    let mut img = RgbImage::from_pixel(width, height, Rgb([255, 255, 255]));
    let (left, right, top, bottom) = (60i64, 12i64, 12i64, 36i64);
    let (pw, ph) = (
        i64::from(width) - left - right,
        i64::from(height) - top - bottom,
    );
    let span = |r: [f64; 2]| if r[1] > r[0] { r[1] - r[0] } else { 1.0 };
    let to_x =
        |x: f64| left + (((x - x_range[0]) / span(x_range)).clamp(0.0, 1.0) * pw as f64) as i64;
    let to_y =
        |y: f64| top + ph - (((y - y_range[0]) / span(y_range)).clamp(0.0, 1.0) * ph as f64) as i64;
    let grey = [200, 200, 200];
    let dark = [60, 60, 60];
    // Grid and ticks.
    let xs = nice_step(span(x_range));
    let mut t = (x_range[0] / xs).ceil() * xs;
    while t <= x_range[1] + 1e-9 {
        let x = to_x(t);
        for y in top..top + ph {
            put(&mut img, x, y, grey);
        }
        let s = label(t, xs);
        text(&mut img, x - 4 * s.len() as i64, top + ph + 8, &s, dark);
        t += xs;
    }
    let ys = nice_step(span(y_range));
    let mut t = (y_range[0] / ys).ceil() * ys;
    while t <= y_range[1] + 1e-9 {
        let y = to_y(t);
        for x in left..left + pw {
            put(&mut img, x, y, if t.abs() < 1e-12 { dark } else { grey });
        }
        let s = label(t, ys);
        text(&mut img, left - 8 - 8 * s.len() as i64, y - 5, &s, dark);
        t += ys;
    }
    // Frame.
    for x in left..=left + pw {
        put(&mut img, x, top, dark);
        put(&mut img, x, top + ph, dark);
    }
    for y in top..=top + ph {
        put(&mut img, left, y, dark);
        put(&mut img, left + pw, y, dark);
    }
    for s in series {
        for p in &s.points {
            if !(p[0].is_finite() && p[1].is_finite()) {
                continue;
            }
            let (x, y) = (to_x(p[0]), to_y(p[1]));
            put(&mut img, x, y, s.rgb);
            put(&mut img, x + 1, y, s.rgb);
        }
    }
    img
}

#[cfg(test)]
mod tests {
    #![allow(clippy::float_cmp)]
    use super::*;

    #[test]
    fn points_land_where_they_should() {
        let s = Series {
            rgb: [255, 0, 0],
            points: vec![[0.0, 0.0], [10.0, 5.0]],
        };
        let img = scatter(&[s], [0.0, 10.0], [0.0, 5.0], 200, 120);
        // (0, 0) is the bottom-left corner of the plot area, (10, 5) the top-right.
        assert_eq!(img.get_pixel(61, 120 - 36).0, [255, 0, 0]);
        assert_eq!(img.get_pixel(200 - 12, 12).0, [255, 0, 0]);
        assert_eq!(nice_step(10.0), 2.0);
        assert_eq!(label(2.5, 0.5), "2.5");
    }
}
