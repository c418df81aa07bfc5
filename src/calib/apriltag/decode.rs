//! Reading a refined quadrilateral's cells and matching the code.
//!
//! Tag coordinates run from (−1, −1) at the black square's first corner to (1, 1) at its third
//! (the candidate's own order, clockwise on screen); cell `(x, y)` of the `w`-cell black square
//! has its centre at `(2(x + ½)/w − 1, 2(y + ½)/w − 1)`, and the white margin is the ring of
//! cells at −1 and `w`. Black and white levels are planes fitted over the border ring and the
//! margin, so an unevenly lit tag reads as well as an even one.

#![allow(
    clippy::indexing_slicing,
    reason = "cell and corner indices are bounded by the family's width and 4"
)]

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

use super::refine::{Edges, Lens, bilinear};
use super::{GrayView, Spec, TagOptions};
use crate::solver::Intrinsics;

/// A decoded tag.
pub(super) struct Code {
    pub id: u32,
    pub hamming: u32,
    /// AprilTag's order: bottom-left, bottom-right, top-right, top-left of the printed tag.
    pub corners_px: [[f64; 2]; 4],
    pub contrast: f64,
}

/// Tag coordinates of the candidate's corners, in its order.
const QUAD_TAG: [[f64; 2]; 4] = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]];
/// AprilTag's corner order in the tag's own (upright) coordinates.
const APRILTAG_ORDER: [[f64; 2]; 4] = [[-1.0, 1.0], [1.0, 1.0], [1.0, -1.0], [-1.0, -1.0]];

/// Ideal pixels from tag coordinates, through four correspondences.
fn homography(ideal: &[[f64; 2]; 4]) -> Option<Matrix3<f64>> {
    let mut a = SMatrix::<f64, 8, 8>::zeros();
    let mut b = SVector::<f64, 8>::zeros();
    for (k, (t, p)) in QUAD_TAG.iter().zip(ideal).enumerate() {
        let (x, y, u, v) = (t[0], t[1], p[0], p[1]);
        let r = 2 * k;
        a.row_mut(r)
            .copy_from_slice(&[x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y]);
        a.row_mut(r + 1)
            .copy_from_slice(&[0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y]);
        b[r] = u;
        b[r + 1] = v;
    }
    let h = a.lu().solve(&b)?;
    Some(Matrix3::new(
        h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], 1.0,
    ))
}

fn project(h: &Matrix3<f64>, t: [f64; 2]) -> Option<[f64; 2]> {
    let p = h * Vector3::new(t[0], t[1], 1.0);
    (p.z.abs() > 1e-12).then(|| [p.x / p.z, p.y / p.z])
}

/// A plane `a + b·x + c·y` fitted to `(x, y, value)` samples.
fn fit_plane(samples: &[(f64, f64, f64)]) -> Option<Vector3<f64>> {
    let mut m = Matrix3::<f64>::zeros();
    let mut r = Vector3::<f64>::zeros();
    for &(x, y, v) in samples {
        let f = Vector3::new(1.0, x, y);
        m += f * f.transpose();
        r += f * v;
    }
    m.lu().solve(&r)
}

fn plane_at(p: &Vector3<f64>, x: f64, y: f64) -> f64 {
    p[0] + p[1] * x + p[2] * y
}

/// Rotate tag coordinates by 90° on screen: `(x, y) → (−y, x)`.
fn rotate(t: [f64; 2], quarter_turns: usize) -> [f64; 2] {
    (0..quarter_turns).fold(t, |t, _| [-t[1], t[0]])
}

/// The candidate's cells read against the family: the best id within `max_hamming` bits.
pub(super) fn decode(
    image: GrayView<'_>,
    edges: &Edges,
    spec: &Spec,
    max_hamming: u32,
    options: &TagOptions,
    lens: Option<&Intrinsics>,
) -> Option<Code> {
    let lens = Lens(lens);
    let h = homography(&edges.ideal_px)?;
    let w = spec.width_at_border;
    let wf = w as f64;
    let centre = |c: isize| 2.0 * (c as f64 + 0.5) / wf - 1.0;
    // Five samples per cell (its centre and four points a quarter cell away).
    let q = 0.5 / wf;
    let cell_value = |x: f64, y: f64| -> Option<f64> {
        let mut sum = 0.0;
        for (dx, dy) in [(0.0, 0.0), (q, 0.0), (-q, 0.0), (0.0, q), (0.0, -q)] {
            sum += bilinear(image, lens.raw(project(&h, [x + dx, y + dy])?))?;
        }
        Some(sum / 5.0)
    };
    let wi = isize::try_from(w).ok()?;
    let (mut black, mut white) = (Vec::new(), Vec::new());
    for cy in -1..=wi {
        for cx in -1..=wi {
            let outer = cx == -1 || cy == -1 || cx == wi || cy == wi;
            let border = !outer && (cx == 0 || cy == 0 || cx == wi - 1 || cy == wi - 1);
            if !(outer || border) {
                continue;
            }
            let (x, y) = (centre(cx), centre(cy));
            let v = cell_value(x, y)?;
            if outer {
                white.push((x, y, v));
            } else {
                black.push((x, y, v));
            }
        }
    }
    let mean = |s: &[(f64, f64, f64)]| s.iter().map(|t| t.2).sum::<f64>() / s.len() as f64;
    let contrast = mean(&white) - mean(&black);
    if !(contrast >= options.min_contrast) {
        return None;
    }
    let (black_plane, white_plane) = (fit_plane(&black)?, fit_plane(&white)?);
    let threshold =
        |x: f64, y: f64| 0.5 * (plane_at(&black_plane, x, y) + plane_at(&white_plane, x, y));
    // The border and the margin must read as such (a few cells may be lost to blur or glare).
    let wrong = black.iter().filter(|s| s.2 > threshold(s.0, s.1)).count()
        + white.iter().filter(|s| s.2 <= threshold(s.0, s.1)).count();
    if wrong > (black.len() + white.len()) / 16 {
        return None;
    }
    let mut grid = vec![vec![false; w]; w];
    for (cy, row) in grid.iter_mut().enumerate().take(w - 1).skip(1) {
        for (cx, cell) in row.iter_mut().enumerate().take(w - 1).skip(1) {
            let (x, y) = (centre(cx as isize), centre(cy as isize));
            *cell = cell_value(x, y)? > threshold(x, y);
        }
    }
    // Try the four ways the printed tag may sit in the candidate's frame.
    let mut best: Option<(u32, u32, usize)> = None; // (hamming, id, quarter turns)
    for turns in 0..4 {
        let mut code = 0u64;
        for (&bx, &by) in spec.bit_x.iter().zip(spec.bit_y) {
            let t = rotate([centre(isize::from(bx)), centre(isize::from(by))], turns);
            // Back from coordinates to the cell index (exact: centres are k/w steps).
            let (cx, cy) = (
                ((t[0] + 1.0) * wf / 2.0 - 0.5).round(),
                ((t[1] + 1.0) * wf / 2.0 - 0.5).round(),
            );
            let bit = grid
                .get(cy as usize)
                .and_then(|r| r.get(cx as usize))
                .copied()
                .unwrap_or(false);
            code = (code << 1) | u64::from(bit);
        }
        for (id, &c) in spec.codes.iter().enumerate() {
            let d = (c ^ code).count_ones();
            if d <= max_hamming && best.is_none_or(|b| d < b.0) {
                best = Some((d, u32::try_from(id).ok()?, turns));
            }
        }
    }
    let (hamming, id, turns) = best?;
    // Where each of AprilTag's corners sits among the candidate's.
    let mut corners_px = [[0.0; 2]; 4];
    for (out, t) in corners_px.iter_mut().zip(APRILTAG_ORDER) {
        let r = rotate(t, turns);
        let k = QUAD_TAG
            .iter()
            .position(|c| (c[0] - r[0]).abs() < 0.5 && (c[1] - r[1]).abs() < 0.5)?;
        *out = edges.corners_px[k];
    }
    Some(Code {
        id,
        hamming,
        corners_px,
        contrast,
    })
}
