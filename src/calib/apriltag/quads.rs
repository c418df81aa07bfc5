//! Candidate quadrilaterals: the largest quadrilateral inside the convex hull of each
//! dark/light boundary the segmentation gives, at full resolution or on the image decimated 2×.

use super::segment::{self, Plane};
use super::{GrayView, TagOptions};

/// Smallest share of its hull's area the quadrilateral must cover.
const MIN_HULL_FILL: f64 = 0.88;

/// A quadrilateral in raw pixels, clockwise on screen (x right, y down).
pub(super) type Quad = [[f64; 2]; 4];

fn cross(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// Convex hull (Andrew's monotone chain), clockwise on screen (positive shoelace with y down).
fn convex_hull(mut p: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    // Row-major order (the boundaries come in it, so the sort only checks).
    p.sort_by(|a, b| a[1].total_cmp(&b[1]).then(a[0].total_cmp(&b[0])));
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

/// Quadrilaterals worth decoding, clockwise on screen, in full-resolution raw pixels. With
/// `decimate`, segmented on the image halved each way (corners good to a pixel or two, which
/// the refinement at full resolution absorbs).
pub(super) fn candidate_quads(
    image: GrayView<'_>,
    options: &TagOptions,
    decimate: bool,
) -> Vec<Quad> {
    let half: Plane;
    let (data, width, scale) = if decimate {
        half = segment::decimate2(image.data, image.width, image.height);
        (half.data.as_slice(), half.width, 2.0)
    } else {
        (image.data, image.width, 1.0)
    };
    let boundaries = segment::dark_light_boundaries(
        data,
        width,
        options.min_contrast,
        0.5 * options.min_side_px / scale,
    );
    // A segmented pixel's centre in full-resolution pixels.
    let offset = 0.5 * (scale - 1.0);
    let mut out = Vec::new();
    for boundary in boundaries {
        let hull = convex_hull(boundary);
        let Some(q) = largest_quad(&hull) else {
            continue;
        };
        let quad = q.map(|i| hull.get(i).copied().unwrap_or([0.0, 0.0]));
        let (hull_area, quad_area) = (shoelace(&hull).abs(), shoelace(&quad).abs());
        if quad_area < MIN_HULL_FILL * hull_area {
            continue;
        }
        let quad = quad.map(|p| [scale * p[0] + offset, scale * p[1] + offset]);
        #[allow(clippy::indexing_slicing, reason = "k < 4 on a [_; 4]")]
        let sides = (0..4).map(|k| {
            let (a, b) = (quad[k], quad[(k + 1) % 4]);
            (a[0] - b[0]).hypot(a[1] - b[1])
        });
        // The hull runs through dark pixel centres, half a segmented pixel inside the true edge.
        if sides.fold(f64::INFINITY, f64::min) + scale < options.min_side_px {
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
