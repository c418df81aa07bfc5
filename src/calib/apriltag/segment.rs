//! Segmentation: an optional 2× box decimation, a tile min/max adaptive threshold, 4-connected
//! dark and light components (union-find, flattened in one pass), and the boundary between each
//! dark component and each light one it touches.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

/// Tile side of the threshold, pixels of the segmented image (AprilTag's 4).
const TILE_PX: usize = 4;
/// Fewest boundary pixels a dark/light pair needs to be kept.
const MIN_BOUNDARY_PX: usize = 16;
/// Fewest pixels a light component needs to give `MIN_BOUNDARY_PX` dark pixels on its boundary
/// (each light pixel touches at most four).
const MIN_LIGHT_PX: u32 = (MIN_BOUNDARY_PX / 4) as u32;

/// Pixel classes of the threshold.
const DARK: u8 = 0;
const LIGHT: u8 = 1;
const FLAT: u8 = 2;

/// An owned grey image, row-major.
pub(super) struct Plane {
    /// Width, pixels.
    pub width: usize,
    /// Grey levels, row-major (`width` a row).
    pub data: Vec<u8>,
}

/// The image halved each way, each pixel the mean of a 2×2 block (a last odd row or column is
/// dropped). Pixel `(x, y)` covers full-resolution pixels `2x, 2x + 1` × `2y, 2y + 1`, so its
/// centre is at `(2x + ½, 2y + ½)` there.
pub(super) fn decimate2(data: &[u8], width: usize, height: usize) -> Plane {
    let (w, h) = (width / 2, height / 2);
    let mut out = vec![0u8; w * h];
    if w > 0 {
        for (dst, pair) in out.chunks_exact_mut(w).zip(data.chunks_exact(2 * width)) {
            let (r0, r1) = pair.split_at(width);
            for ((d, a), b) in dst
                .iter_mut()
                .zip(r0.chunks_exact(2))
                .zip(r1.chunks_exact(2))
            {
                let sum: u16 = a.iter().chain(b).map(|&v| u16::from(v)).sum();
                *d = u8::try_from((sum + 2) / 4).unwrap_or(u8::MAX);
            }
        }
    }
    Plane {
        width: w,
        data: out,
    }
}

/// Min (`op` = `u8::min`) or max over each tile's 3×3 tile neighbourhood, separably.
fn spread(tiles: &[u8], tw: usize, op: fn(u8, u8) -> u8) -> Vec<u8> {
    let mut across = vec![0u8; tiles.len()];
    for (src, dst) in tiles.chunks_exact(tw).zip(across.chunks_exact_mut(tw)) {
        for (x, d) in dst.iter_mut().enumerate() {
            let window = src.get(x.saturating_sub(1)..(x + 2).min(tw)).unwrap_or(&[]);
            *d = window.iter().copied().reduce(op).unwrap_or(0);
        }
    }
    let rows: Vec<&[u8]> = across.chunks_exact(tw).collect();
    let mut out = vec![0u8; tiles.len()];
    for (y, dst) in out.chunks_exact_mut(tw).enumerate() {
        let near = rows
            .get(y.saturating_sub(1)..(y + 2).min(rows.len()))
            .unwrap_or(&[]);
        for (x, d) in dst.iter_mut().enumerate() {
            *d = near
                .iter()
                .filter_map(|r| r.get(x).copied())
                .reduce(op)
                .unwrap_or(0);
        }
    }
    out
}

/// Dark/light/flat per pixel: dark at or below the midpoint of the min and max over the 3x3
/// tiles around it, flat where those differ by less than `min_contrast`.
fn threshold(data: &[u8], w: usize, min_contrast: f64) -> Vec<u8> {
    let tw = w.div_ceil(TILE_PX);
    let bands = data.len().div_ceil((TILE_PX * w).max(1));
    let (mut lo, mut hi) = (
        Vec::with_capacity(tw * bands),
        Vec::with_capacity(tw * bands),
    );
    let (mut row_lo, mut row_hi) = (vec![0u8; w], vec![0u8; w]);
    for band in data.chunks(TILE_PX * w) {
        let mut rows = band.chunks_exact(w);
        let Some(first) = rows.next() else { continue };
        row_lo.copy_from_slice(first);
        row_hi.copy_from_slice(first);
        // Down the band column by column (vectorises), then across each tile.
        for row in rows {
            for ((l, u), &v) in row_lo.iter_mut().zip(row_hi.iter_mut()).zip(row) {
                *l = (*l).min(v);
                *u = (*u).max(v);
            }
        }
        lo.extend(
            row_lo
                .chunks(TILE_PX)
                .map(|c| c.iter().copied().min().unwrap_or(255)),
        );
        hi.extend(
            row_hi
                .chunks(TILE_PX)
                .map(|c| c.iter().copied().max().unwrap_or(0)),
        );
    }
    let (lo, hi) = (spread(&lo, tw, u8::min), spread(&hi, tw, u8::max));
    let mut class = Vec::with_capacity(data.len());
    // Per pixel of a band: its tile's midpoint, and 0xFF where the tile is flat.
    let (mut mid_row, mut flat_row) = (vec![0u8; w], vec![0u8; w]);
    for ((band, lo_row), hi_row) in data
        .chunks(TILE_PX * w)
        .zip(lo.chunks_exact(tw))
        .zip(hi.chunks_exact(tw))
    {
        for (((m, f), &l), &u) in mid_row
            .chunks_mut(TILE_PX)
            .zip(flat_row.chunks_mut(TILE_PX))
            .zip(lo_row)
            .zip(hi_row)
        {
            let mid = (u16::from(l) + u16::from(u)) / 2;
            m.fill(u8::try_from(mid).unwrap_or(u8::MAX));
            f.fill(if f64::from(u) - f64::from(l) < min_contrast {
                0xFF
            } else {
                0
            });
        }
        for row in band.chunks_exact(w) {
            class.extend(
                row.iter()
                    .zip(&mid_row)
                    .zip(&flat_row)
                    .map(|((&v, &m), &f)| (u8::from(v > m) & !f) | (FLAT & f)),
            );
        }
    }
    class
}

/// Root of `i`, halving the path on the way (every link points to a lower index).
fn root(parent: &mut [u32], mut i: u32) -> u32 {
    loop {
        let Some(&p) = parent.get(i as usize) else {
            return i;
        };
        if p == i {
            return i;
        }
        let gp = parent.get(p as usize).copied().unwrap_or(p);
        if let Some(slot) = parent.get_mut(i as usize) {
            *slot = gp;
        }
        i = gp;
    }
}

fn union(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (root(parent, a), root(parent, b));
    if ra != rb {
        let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
        if let Some(slot) = parent.get_mut(hi as usize) {
            *slot = lo;
        }
    }
}

/// Each pixel's component: labels numbered from 0 in raster order of the components' first
/// pixels (4-connected, same class), `u32::MAX` on flat pixels; and the number of labels.
fn components(class: &[u8], w: usize) -> (Vec<u32>, usize) {
    let w_u32 = u32::try_from(w).unwrap_or(u32::MAX);
    // Pushed in raster order: the unions only reach pixels already in.
    let mut parent: Vec<u32> = Vec::with_capacity(class.len());
    let flat_row = vec![FLAT; w];
    let mut up: &[u8] = &flat_row;
    let mut i = 0u32;
    for row in class.chunks_exact(w) {
        let (mut left, mut up_left, mut left_parent) = (FLAT, FLAT, 0u32);
        for (&c, &above) in row.iter().zip(up) {
            // A fresh pixel points at its left or upper neighbour's parent (an ancestor of
            // it, at a lower index), or at itself.
            let p = if c != FLAT && left == c {
                // Through the pixel up-left the two are joined already.
                if above == c && up_left != c {
                    union(&mut parent, i - 1, i - w_u32);
                }
                left_parent
            } else if c != FLAT && above == c {
                parent.get((i - w_u32) as usize).copied().unwrap_or(i)
            } else {
                i
            };
            parent.push(p);
            (left, up_left, left_parent) = (c, above, p);
            i += 1;
        }
        up = row;
    }
    // Links point to lower indices, so in one forward pass every earlier entry already holds
    // its label: a root takes the next one, any other pixel its parent's.
    let mut next = 0u32;
    for (k, &c) in class.iter().enumerate() {
        let p = parent.get(k).copied().unwrap_or(0);
        let label = if c == FLAT {
            u32::MAX
        } else if p as usize == k {
            next += 1;
            next - 1
        } else {
            parent.get(p as usize).copied().unwrap_or(u32::MAX)
        };
        if let Some(slot) = parent.get_mut(k) {
            *slot = label;
        }
    }
    (parent, next as usize)
}

/// A multiplicative hash for the (dark, light) label pairs.
#[derive(Default)]
struct PairHasher(u64);

impl Hasher for PairHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(u64::from(b));
        }
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
}

/// The boundaries between each dark 4-connected component and each light one it touches (the
/// dark pixels on them, in raster order, in the segmented image's pixels), large enough to be
/// a tag's border: at least `min_side_px` across its box each way. Pairing by the light
/// component keeps a tag's black square apart from a mid-grey table that thresholds dark around
/// its white margin, as AprilTag's black/white component pairs do.
pub(super) fn dark_light_boundaries(
    data: &[u8],
    w: usize,
    min_contrast: f64,
    min_side_px: f64,
) -> Vec<Vec<[f64; 2]>> {
    if w == 0 || u32::try_from(data.len()).is_err() {
        return Vec::new();
    }
    let class = threshold(data, w, min_contrast);
    let (label, count) = components(&class, w);
    let mut size = vec![0u32; count];
    for &l in &label {
        if let Some(s) = size.get_mut(l as usize) {
            *s += 1;
        }
    }
    let (hits, slots) = boundary_pixels(&class, &label, &size, w);
    group(&hits, slots, min_side_px)
}

/// `(slot, x, y)` of every dark pixel on a dark/light boundary, in raster order, a slot per
/// (dark, light) component pair (components too small for a tag's border left out); and the
/// number of slots.
fn boundary_pixels(
    class: &[u8],
    label: &[u32],
    size: &[u32],
    w: usize,
) -> (Vec<(u32, u32, u32)>, usize) {
    let big_enough = |l: u32, least: u32| size.get(l as usize).is_some_and(|&s| s >= least);
    let mut index: HashMap<u64, u32, BuildHasherDefault<PairHasher>> = HashMap::default();
    let mut hits: Vec<(u32, u32, u32)> = Vec::new();
    let mut last: Option<(u64, u32)> = None;
    let flat_row = vec![FLAT; w];
    let mut edge = vec![false; w];
    let rows: Vec<(&[u8], &[u32])> = class.chunks_exact(w).zip(label.chunks_exact(w)).collect();
    // The label of pixel `x` of a row where it is light.
    let light_at = |r: Option<&(&[u8], &[u32])>, x: usize| {
        let (c, l) = r?;
        (c.get(x) == Some(&LIGHT)).then(|| l.get(x).copied())?
    };
    for (y, row) in rows.iter().enumerate() {
        let above = y.checked_sub(1).and_then(|k| rows.get(k));
        let below = rows.get(y + 1);
        let (c_row, l_row) = *row;
        mark_edges(
            c_row,
            above.map_or(&flat_row, |r| r.0),
            below.map_or(&flat_row, |r| r.0),
            &mut edge,
        );
        for (x, (_, &dark)) in edge.iter().zip(l_row).enumerate().filter(|(_, (e, _))| **e) {
            if !big_enough(dark, MIN_BOUNDARY_PX as u32) {
                continue;
            }
            let lights = [
                x.checked_sub(1).and_then(|xl| light_at(Some(row), xl)),
                light_at(Some(row), x + 1),
                light_at(above, x),
                light_at(below, x),
            ];
            let mut seen = [u32::MAX; 4];
            for (k, light) in lights.into_iter().enumerate() {
                let Some(light) = light else { continue };
                if !big_enough(light, MIN_LIGHT_PX) || seen.contains(&light) {
                    continue;
                }
                if let Some(s) = seen.get_mut(k) {
                    *s = light;
                }
                let key = (u64::from(dark) << 32) | u64::from(light);
                // Runs of boundary pixels mostly share their pair: look the last one up once.
                let slot = match last {
                    Some((k, s)) if k == key => s,
                    _ => {
                        let fresh = u32::try_from(index.len()).unwrap_or(u32::MAX);
                        let s = *index.entry(key).or_insert(fresh);
                        last = Some((key, s));
                        s
                    }
                };
                if let (Ok(xu), Ok(yu)) = (u32::try_from(x), u32::try_from(y)) {
                    hits.push((slot, xu, yu));
                }
            }
        }
    }
    let slots = index.len();
    (hits, slots)
}

/// `edge[x]`: pixel `x` of `row` is dark with a light 4-neighbour (`up` and `down` the rows
/// around it, all of one width).
fn mark_edges(row: &[u8], up: &[u8], down: &[u8], edge: &mut [bool]) {
    // Branch-free, so that each pass vectorises.
    for (((e, &c), &u), &d) in edge.iter_mut().zip(row).zip(up).zip(down) {
        *e = (c == DARK) & ((u == LIGHT) | (d == LIGHT));
    }
    let next = row.get(1..).unwrap_or(&[]);
    // Light on the left.
    for (e, (&a, &b)) in edge.iter_mut().skip(1).zip(row.iter().zip(next)) {
        *e |= (a == LIGHT) & (b == DARK);
    }
    // Light on the right.
    for (e, (&a, &b)) in edge.iter_mut().zip(row.iter().zip(next)) {
        *e |= (a == DARK) & (b == LIGHT);
    }
}

/// The hits gathered per slot (raster order kept), the small ones dropped.
fn group(hits: &[(u32, u32, u32)], slots: usize, min_side_px: f64) -> Vec<Vec<[f64; 2]>> {
    // Per slot: count and box (x0, y0, x1, y1).
    let mut stats = vec![(0usize, [u32::MAX, u32::MAX, 0, 0]); slots];
    for &(slot, x, y) in hits {
        if let Some((n, b)) = stats.get_mut(slot as usize) {
            *n += 1;
            *b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
        }
    }
    let mut out_of: Vec<Option<usize>> = vec![None; slots];
    let mut out: Vec<Vec<[f64; 2]>> = Vec::new();
    for ((n, b), o) in stats.iter().zip(out_of.iter_mut()) {
        let side = f64::from((b[2].saturating_sub(b[0])).min(b[3].saturating_sub(b[1]))) + 1.0;
        if *n >= MIN_BOUNDARY_PX && side >= min_side_px {
            *o = Some(out.len());
            out.push(Vec::with_capacity(*n));
        }
    }
    for &(slot, x, y) in hits {
        if let Some(&Some(k)) = out_of.get(slot as usize)
            && let Some(p) = out.get_mut(k)
        {
            p.push([f64::from(x), f64::from(y)]);
        }
    }
    out
}
