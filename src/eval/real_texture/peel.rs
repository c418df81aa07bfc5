//! Peeling the table that the depth's silhouette adds at an object's edges off its cut-out mask.

use image::RgbImage;

use super::mask::{components, dilate, erode};

/// Border layers of a cut-out's mask peeled at most (at 640 px across).
pub(super) const PEEL_LAYERS: usize = 10;
/// Half side of the window whose table pixels give a border pixel its local table colour, pixels.
pub(super) const PEEL_WINDOW_PX: usize = 6;
/// A border pixel within this (largest channel difference) of its local table colour is table.
pub(super) const PEEL_LOCAL_MAX: i32 = 18;
/// ... or within this of the table ring's median colour (where no table lies near it).
pub(super) const PEEL_RING_MAX: i32 = 20;

/// ... or darker than it by a factor of at least this, with its chromaticity (r/(r+g+b),
/// g/(r+g+b)) within [`PEEL_SHADE_CHROMA_MAX`]: the table in the object's own shadow.
pub(super) const PEEL_SHADE_MIN: f64 = 0.45;
/// See [`PEEL_SHADE_MIN`].
pub(super) const PEEL_SHADE_CHROMA_MAX: f64 = 0.02;

/// What the fringe peeling of one cut-out looks at.
pub(super) struct Fringe<'a> {
    pub(super) image: &'a RgbImage,
    /// Everything above the table (the objects, closed).
    pub(super) closed: &'a [bool],
    /// The table's surface, grown by 4 px.
    pub(super) table_near: &'a [bool],
    /// The crop's top-left corner in the frame, pixels.
    pub(super) origin: [usize; 2],
    /// The crop's width and height, pixels.
    pub(super) size: [usize; 2],
    /// The median colour of the table ringing the object.
    pub(super) table_rgb: [u8; 3],
}

/// Peel the table the depth's silhouette adds at an object's edges off its `mask` (crop-sized):
/// layer by layer (at most [`PEEL_LAYERS`]), a border pixel goes when its colour is that of the
/// table next to it — the mean of the bare-table pixels (outside anything above the table, or
/// peeled already) within [`PEEL_WINDOW_PX`] — or, with no table near, the ring's median; or that
/// colour in shadow ([`PEEL_SHADE_MIN`]). A lit table's colour drifts across the frame, so the
/// local colour peels what a single median leaves (the "ears" of table at a cup's top corners).
/// Then an opening (1 px at 640 px across) takes the spurs left, and what the peeling cut off the
/// object (an island under a tenth of the largest part) goes too.
pub(super) fn peel_fringe(mask: &mut [bool], f: &Fringe<'_>) {
    let (iw, ih) = (f.image.width() as usize, f.image.height() as usize);
    let [cw, ch] = f.size;
    let [ox, oy] = f.origin;
    let r = PEEL_WINDOW_PX;
    // A padded window of the frame: the crop grown by `r` (clamped to the image).
    let (px0, py0) = (ox.saturating_sub(r), oy.saturating_sub(r));
    let (px1, py1) = ((ox + cw + r).min(iw), (oy + ch + r).min(ih));
    let (pw, ph) = (px1 - px0, py1 - py0);
    let rgb_at = |x: usize, y: usize| {
        f.image
            .get_pixel_checked(x as u32, y as u32)
            .map_or([0i32; 3], |p| p.0.map(i32::from))
    };
    let in_crop = |x: usize, y: usize| {
        (x >= ox && y >= oy && x < ox + cw && y < oy + ch).then(|| (y - oy) * cw + x - ox)
    };
    // Reference pixels: bare table outside the object (and, as the peeling goes, what it peeled).
    let mut reference: Vec<bool> = (0..pw * ph)
        .map(|j| {
            let (x, y) = (px0 + j % pw, py0 + j / pw);
            let i = y * iw + x;
            let object = in_crop(x, y).is_some_and(|k| mask.get(k).copied().unwrap_or(false));
            !object
                && !f.closed.get(i).copied().unwrap_or(true)
                && f.table_near.get(i).copied().unwrap_or(false)
        })
        .collect();
    let layers = (PEEL_LAYERS as f64 * iw as f64 / 640.0).round().max(1.0) as usize;
    let table = f.table_rgb.map(i32::from);
    for _ in 0..layers {
        let on = |mask: &[bool], x: i64, y: i64| {
            x >= 0
                && y >= 0
                && (x as usize) < cw
                && (y as usize) < ch
                && mask
                    .get(y as usize * cw + x as usize)
                    .copied()
                    .unwrap_or(false)
        };
        let peel: Vec<usize> = (0..cw * ch)
            .filter(|&j| {
                let (x, y) = ((j % cw) as i64, (j / cw) as i64);
                let border = on(mask, x, y)
                    && [(-1, 0), (1, 0), (0, -1), (0, 1)]
                        .iter()
                        .any(|&(dx, dy)| !on(mask, x + dx, y + dy));
                if !border {
                    return false;
                }
                let (fx, fy) = (ox + j % cw, oy + j / cw);
                let p = rgb_at(fx, fy);
                let (mut sum, mut n) = ([0i64; 3], 0i64);
                for yy in fy.saturating_sub(r).max(py0)..(fy + r + 1).min(py1) {
                    for xx in fx.saturating_sub(r).max(px0)..(fx + r + 1).min(px1) {
                        if reference
                            .get((yy - py0) * pw + xx - px0)
                            .copied()
                            .unwrap_or(false)
                        {
                            let q = rgb_at(xx, yy);
                            for (s, v) in sum.iter_mut().zip(q) {
                                *s += i64::from(v);
                            }
                            n += 1;
                        }
                    }
                }
                let close =
                    |c: [i32; 3], max: i32| p.iter().zip(&c).all(|(&a, &b)| (a - b).abs() < max);
                // The table in the object's own shadow: darker, its chromaticity kept.
                let shaded = |c: [i32; 3]| {
                    let (ps, cs) = (p.iter().sum::<i32>(), c.iter().sum::<i32>());
                    let chroma = |v: i32, s: i32| f64::from(v) / f64::from(s.max(1));
                    let ratio = f64::from(ps) / f64::from(cs.max(1));
                    (PEEL_SHADE_MIN..1.0).contains(&ratio)
                        && p.iter().zip(&c).take(2).all(|(&a, &b)| {
                            (chroma(a, ps) - chroma(b, cs)).abs() <= PEEL_SHADE_CHROMA_MAX
                        })
                };
                let c = if n >= 4 {
                    sum.map(|s| (s / n) as i32)
                } else {
                    table
                };
                close(
                    c,
                    if n >= 4 {
                        PEEL_LOCAL_MAX
                    } else {
                        PEEL_RING_MAX
                    },
                ) || shaded(c)
            })
            .collect();
        if peel.is_empty() {
            break;
        }
        for j in peel {
            if let Some(m) = mask.get_mut(j) {
                *m = false;
            }
            let (x, y) = (ox + j % cw - px0, oy + j / cw - py0);
            if let Some(rf) = reference.get_mut(y * pw + x) {
                *rf = true;
            }
        }
    }
    // Spurs one or two pixels wide that the peeling left (a thin wedge of shaded table at a
    // base's corners).
    let open_r = (iw as f64 / 640.0).round().max(1.0) as usize;
    let opened = dilate(&erode(mask, cw, ch, open_r), cw, ch, open_r);
    for (m, o) in mask.iter_mut().zip(opened) {
        *m &= o;
    }
    // Islands the peeling cut off.
    let parts = components(mask, cw, ch);
    let largest = parts.iter().map(|p| p.pixels.len()).max().unwrap_or(0);
    for part in parts.iter().filter(|p| p.pixels.len() * 10 < largest) {
        for &j in &part.pixels {
            if let Some(m) = mask.get_mut(j) {
                *m = false;
            }
        }
    }
}
