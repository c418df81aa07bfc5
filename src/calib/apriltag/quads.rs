//! Candidate quadrilaterals: a tile min/max adaptive threshold, 4-connected dark components,
//! and the largest quadrilateral inside each component's convex hull.

use super::{GrayView, TagOptions};

/// Tile side of the threshold, pixels (AprilTag's 4).
const TILE_PX: usize = 4;
/// Smallest share of its hull's area the quadrilateral must cover.
const MIN_HULL_FILL: f64 = 0.88;

/// A quadrilateral in raw pixels, clockwise on screen (x right, y down).
pub(super) type Quad = [[f64; 2]; 4];

/// Pixel classes of the threshold.
const DARK: u8 = 0;
const LIGHT: u8 = 1;
const FLAT: u8 = 2;

/// Dark/light/flat per pixel: dark below the midpoint of the min and max over the 3x3 tiles
/// around it, flat where those differ by less than the contrast asked for.
fn threshold(image: GrayView<'_>, min_contrast: f64) -> Vec<u8> {
    let (w, h) = (image.width, image.height);
    let (tw, th) = (w.div_ceil(TILE_PX), h.div_ceil(TILE_PX));
    let mut lo = vec![255u8; tw * th];
    let mut hi = vec![0u8; tw * th];
    for (y, row) in image.data.chunks_exact(w).enumerate() {
        let t_row = (y / TILE_PX) * tw;
        for (x, &v) in row.iter().enumerate() {
            let t = t_row + x / TILE_PX;
            if let (Some(l), Some(u)) = (lo.get_mut(t), hi.get_mut(t)) {
                *l = (*l).min(v);
                *u = (*u).max(v);
            }
        }
    }
    // 3x3 tile neighbourhood.
    let mut lo3 = vec![255u8; tw * th];
    let mut hi3 = vec![0u8; tw * th];
    for ty in 0..th {
        for tx in 0..tw {
            let (mut l, mut u) = (255u8, 0u8);
            for ny in ty.saturating_sub(1)..(ty + 2).min(th) {
                for nx in tx.saturating_sub(1)..(tx + 2).min(tw) {
                    if let (Some(&a), Some(&b)) = (lo.get(ny * tw + nx), hi.get(ny * tw + nx)) {
                        l = l.min(a);
                        u = u.max(b);
                    }
                }
            }
            if let (Some(a), Some(b)) = (lo3.get_mut(ty * tw + tx), hi3.get_mut(ty * tw + tx)) {
                *a = l;
                *b = u;
            }
        }
    }
    let mut class = vec![FLAT; w * h];
    for (y, (row, out)) in image
        .data
        .chunks_exact(w)
        .zip(class.chunks_exact_mut(w))
        .enumerate()
    {
        let t_row = (y / TILE_PX) * tw;
        for (x, (&v, c)) in row.iter().zip(out.iter_mut()).enumerate() {
            let t = t_row + x / TILE_PX;
            let (Some(&l), Some(&u)) = (lo3.get(t), hi3.get(t)) else {
                continue;
            };
            if f64::from(u) - f64::from(l) < min_contrast {
                continue;
            }
            let mid = (u16::from(l) + u16::from(u)) / 2;
            *c = if u16::from(v) > mid { LIGHT } else { DARK };
        }
    }
    class
}

/// Union-find root with path halving.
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

/// The boundaries between each dark 4-connected component and each light one it touches (the
/// dark pixels on them), large enough to be a tag's border. Pairing by the light component
/// keeps a tag's black square apart from a mid-grey table that thresholds dark around its white
/// margin, as AprilTag's black/white component pairs do.
fn dark_light_boundaries(
    image: GrayView<'_>,
    class: &[u8],
    min_side_px: f64,
) -> Vec<Vec<[f64; 2]>> {
    let (w, h) = (image.width, image.height);
    let n = w * h;
    let Ok(n_u32) = u32::try_from(n) else {
        return Vec::new();
    };
    let Ok(w_u32) = u32::try_from(w) else {
        return Vec::new();
    };
    let mut parent: Vec<u32> = (0..n_u32).collect();
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let c = class.get(i).copied().unwrap_or(FLAT);
            if c == FLAT {
                continue;
            }
            let iu = u32::try_from(i).unwrap_or(0);
            if x > 0 && class.get(i - 1) == Some(&c) {
                union(&mut parent, iu, iu - 1);
            }
            if y > 0 && class.get(i - w) == Some(&c) {
                union(&mut parent, iu, iu - w_u32);
            }
        }
    }
    let mut index = std::collections::HashMap::<(u32, u32), usize>::new();
    let mut boxes: Vec<[usize; 4]> = Vec::new();
    let mut points: Vec<Vec<[f64; 2]>> = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if class.get(i) != Some(&DARK) {
                continue;
            }
            let mut light = [None; 4];
            for (slot, (ok, j)) in light.iter_mut().zip([
                (x > 0, i.wrapping_sub(1)),
                (x + 1 < w, i + 1),
                (y > 0, i.wrapping_sub(w)),
                (y + 1 < h, i + w),
            ]) {
                if ok && class.get(j) == Some(&LIGHT) {
                    *slot = u32::try_from(j).ok();
                }
            }
            if light.iter().all(Option::is_none) {
                continue;
            }
            let dark = root(&mut parent, u32::try_from(i).unwrap_or(0));
            let mut seen: [Option<u32>; 4] = [None; 4];
            for (k, j) in light.into_iter().enumerate() {
                let Some(j) = j else { continue };
                let lr = root(&mut parent, j);
                if seen.iter().take(k).any(|s| *s == Some(lr)) {
                    continue;
                }
                if let Some(s) = seen.get_mut(k) {
                    *s = Some(lr);
                }
                let slot = *index.entry((dark, lr)).or_insert_with(|| {
                    boxes.push([x, y, x, y]);
                    points.push(Vec::new());
                    boxes.len() - 1
                });
                if let (Some(b), Some(p)) = (boxes.get_mut(slot), points.get_mut(slot)) {
                    *b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
                    p.push([x as f64, y as f64]);
                }
            }
        }
    }
    boxes
        .into_iter()
        .zip(points)
        .filter(|(b, p)| {
            let side = ((b[2] - b[0]).min(b[3] - b[1]) + 1) as f64;
            side >= 0.5 * min_side_px && p.len() >= 16
        })
        .map(|(_, p)| p)
        .collect()
}

fn cross(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// Convex hull (Andrew's monotone chain), clockwise on screen (positive shoelace with y down).
fn convex_hull(mut p: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in iter {
            while hull.len() >= start + 2 {
                let (Some(&a), Some(&b)) = (hull.get(hull.len() - 2), hull.last()) else {
                    break;
                };
                if cross(a, b, q) <= 0.0 {
                    hull.pop();
                } else {
                    break;
                }
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

#[allow(
    clippy::indexing_slicing,
    reason = "indices modulo the polygon's length"
)]
/// Twice the signed area (positive = clockwise on screen).
fn shoelace(poly: &[[f64; 2]]) -> f64 {
    let n = poly.len();
    (0..n)
        .map(|i| {
            let (a, b) = (poly[i], poly[(i + 1) % n]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum()
}

/// The largest quadrilateral on the hull's vertices: a diameter's two ends, the farthest vertex
/// on each side, then each corner moved along the hull while the area grows.
#[allow(
    clippy::indexing_slicing,
    reason = "indices are taken modulo the hull's length"
)]
fn largest_quad(hull: &[[f64; 2]]) -> Option<[usize; 4]> {
    let n = hull.len();
    if n < 4 {
        return None;
    }
    let d2 = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2);
    let (mut a, mut c, mut best) = (0, 0, -1.0);
    for i in 0..n {
        for j in (i + 1)..n {
            let d = d2(hull[i], hull[j]);
            if d > best {
                (a, c, best) = (i, j, d);
            }
        }
    }
    let farthest = |from: usize, to: usize| {
        let mut k = (from + 1) % n;
        let (mut arg, mut val) = (k, -1.0);
        while k != to {
            let v = cross(hull[from], hull[to], hull[k]).abs();
            if v > val {
                (arg, val) = (k, v);
            }
            k = (k + 1) % n;
        }
        arg
    };
    let b = farthest(a, c);
    let d = farthest(c, a);
    let mut q = [a, b, c, d];
    if q.iter().collect::<std::collections::HashSet<_>>().len() < 4 {
        return None;
    }
    let area = |q: &[usize; 4]| shoelace(&q.map(|i| hull[i])).abs();
    for _ in 0..3 {
        let mut moved = false;
        for k in 0..4 {
            let (prev, next) = (q[(k + 3) % 4], q[(k + 1) % 4]);
            let mut i = (prev + 1) % n;
            while i != next {
                let mut t = q;
                t[k] = i;
                if area(&t) > area(&q) + 1e-9 {
                    q = t;
                    moved = true;
                }
                i = (i + 1) % n;
            }
        }
        if !moved {
            break;
        }
    }
    Some(q)
}

/// Quadrilaterals worth decoding, clockwise on screen.
pub(super) fn candidate_quads(image: GrayView<'_>, options: &TagOptions) -> Vec<Quad> {
    let class = threshold(image, options.min_contrast);
    let mut out = Vec::new();
    for boundary in dark_light_boundaries(image, &class, options.min_side_px) {
        let hull = convex_hull(boundary);
        let Some(q) = largest_quad(&hull) else {
            continue;
        };
        let quad = q.map(|i| hull.get(i).copied().unwrap_or([0.0, 0.0]));
        let (hull_area, quad_area) = (shoelace(&hull).abs(), shoelace(&quad).abs());
        if quad_area < MIN_HULL_FILL * hull_area {
            continue;
        }
        #[allow(clippy::indexing_slicing, reason = "k < 4 on a [_; 4]")]
        let sides = (0..4).map(|k| {
            let (a, b) = (quad[k], quad[(k + 1) % 4]);
            (a[0] - b[0]).hypot(a[1] - b[1])
        });
        // The hull runs through dark pixel centres, half a pixel inside the true edge.
        if sides.fold(f64::INFINITY, f64::min) + 1.0 < options.min_side_px {
            continue;
        }
        #[allow(clippy::indexing_slicing, reason = "constant indices on a [_; 4]")]
        let quad = if shoelace(&quad) < 0.0 {
            [quad[0], quad[3], quad[2], quad[1]]
        } else {
            quad
        };
        out.push(quad);
    }
    out
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::indexing_slicing)]
mod tests {
    use super::*;

    #[test]
    fn hull_of_a_square_with_inner_points_is_its_corners_clockwise() {
        let mut p = vec![[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]];
        p.extend([[5.0, 5.0], [2.0, 7.0], [5.0, 0.0]]);
        let hull = convex_hull(p);
        assert_eq!(hull.len(), 4, "{hull:?}");
        assert!(shoelace(&hull) > 0.0);
        let q = largest_quad(&hull).unwrap();
        assert!((shoelace(&q.map(|i| hull[i])).abs() - 200.0).abs() < 1e-9);
    }
}
