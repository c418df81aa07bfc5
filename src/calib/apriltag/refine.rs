//! Sub-pixel edges of a candidate quadrilateral.
//!
//! Along each edge, profiles across it are sampled (bilinear) and the edge located in each by
//! the area integral of the normalised black-to-white step — exact for an area-sampled step,
//! and unbiased under symmetric blur once the window is centred on the edge, which a second pass
//! does. The points are straightened through the lens when it is known, a line is fitted to each
//! edge (total least squares, outliers dropped once), and the corners are where the lines meet.

#![allow(
    clippy::indexing_slicing,
    reason = "corner indices are taken modulo 4 on [_; 4] arrays"
)]

use super::{GrayView, TagOptions};
use crate::solver::Intrinsics;

/// Profile step, pixels.
const STEP_PX: f64 = 0.25;
/// Refinement passes (the first recentres the windows, the later ones measure).
pub(super) const PASSES: usize = 3;

/// A quadrilateral refined to sub-pixel.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Edges {
    /// Corners in raw pixels, in the candidate's order (clockwise on screen).
    pub corners_px: [[f64; 2]; 4],
    /// The same corners undistorted (equal to the raw ones without a lens).
    pub ideal_px: [[f64; 2]; 4],
    /// RMS distance of the edge points from their lines, pixels.
    pub rms_px: f64,
    /// Smallest share of an edge's samples that showed the step.
    pub coverage: f64,
}

impl Edges {
    fn sides(&self) -> impl Iterator<Item = f64> + '_ {
        (0..4).map(|k| dist(self.ideal_px[k], self.ideal_px[(k + 1) % 4]))
    }
    /// Shortest side, pixels.
    pub fn min_side_px(&self) -> f64 {
        self.sides().fold(f64::INFINITY, f64::min)
    }
    /// Longest side, pixels.
    pub fn max_side_px(&self) -> f64 {
        self.sides().fold(0.0, f64::max)
    }
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Bilinear grey level at a sub-pixel position; `None` outside the image.
pub(super) fn bilinear(image: GrayView<'_>, p: [f64; 2]) -> Option<f64> {
    let (x, y) = (p[0], p[1]);
    let (wmax, hmax) = ((image.width - 1) as f64, (image.height - 1) as f64);
    if !(x >= 0.0 && y >= 0.0 && x <= wmax && y <= hmax) {
        return None;
    }
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let (xi, yi) = (x0 as usize, y0 as usize);
    let at = |xx: usize, yy: usize| {
        let (xx, yy) = (xx.min(image.width - 1), yy.min(image.height - 1));
        image.data.get(yy * image.width + xx).map(|&v| f64::from(v))
    };
    let (a, b, c, d) = (
        at(xi, yi)?,
        at(xi + 1, yi)?,
        at(xi, yi + 1)?,
        at(xi + 1, yi + 1)?,
    );
    Some((a * (1.0 - fx) + b * fx) * (1.0 - fy) + (c * (1.0 - fx) + d * fx) * fy)
}

/// The lens mapping between raw and ideal pixels (identity without one).
#[derive(Clone, Copy)]
pub(super) struct Lens<'a>(pub Option<&'a Intrinsics>);

impl Lens<'_> {
    pub fn ideal(self, raw: [f64; 2]) -> Option<[f64; 2]> {
        match self.0 {
            Some(k) => k.undistort_pixel(raw).ok().map(|u| u.pixel_px),
            None => Some(raw),
        }
    }
    pub fn raw(self, ideal: [f64; 2]) -> [f64; 2] {
        match self.0 {
            Some(k) => k.distort_pixel(ideal),
            None => ideal,
        }
    }
}

/// A fitted line: a point on it and its unit direction.
struct Line {
    point: [f64; 2],
    dir: [f64; 2],
}

/// Total-least-squares line through `pts`, with the RMS residual.
fn fit_line(pts: &[[f64; 2]]) -> Option<(Line, f64)> {
    let n = pts.len() as f64;
    if pts.len() < 3 {
        return None;
    }
    let (mx, my) = pts
        .iter()
        .fold((0.0, 0.0), |(x, y), p| (x + p[0], y + p[1]));
    let (mx, my) = (mx / n, my / n);
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in pts {
        let (dx, dy) = (p[0] - mx, p[1] - my);
        sxx += dx * dx;
        sxy += dx * dy;
        syy += dy * dy;
    }
    // Direction of the largest eigenvalue of [[sxx, sxy], [sxy, syy]].
    let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let dir = [angle.cos(), angle.sin()];
    let normal = [-dir[1], dir[0]];
    let ss: f64 = pts
        .iter()
        .map(|p| ((p[0] - mx) * normal[0] + (p[1] - my) * normal[1]).powi(2))
        .sum();
    Some((
        Line {
            point: [mx, my],
            dir,
        },
        (ss / n).sqrt(),
    ))
}

fn residual(line: &Line, p: [f64; 2]) -> f64 {
    let normal = [-line.dir[1], line.dir[0]];
    ((p[0] - line.point[0]) * normal[0] + (p[1] - line.point[1]) * normal[1]).abs()
}

fn intersect(a: &Line, b: &Line) -> Option<[f64; 2]> {
    let den = a.dir[0] * b.dir[1] - a.dir[1] * b.dir[0];
    if den.abs() < 1e-6 {
        return None;
    }
    let (dx, dy) = (b.point[0] - a.point[0], b.point[1] - a.point[1]);
    let s = (dx * b.dir[1] - dy * b.dir[0]) / den;
    Some([a.point[0] + s * a.dir[0], a.point[1] + s * a.dir[1]])
}

/// The edge's position along one profile: `p + e·n` with `e` from the area of the normalised
/// step. `None` where the profile leaves the image or shows no step.
fn locate(
    image: GrayView<'_>,
    p: [f64; 2],
    n: [f64; 2],
    r: f64,
    min_step: f64,
) -> Option<[f64; 2]> {
    let steps = (2.0 * r / STEP_PX).round() as usize;
    let mut prof = Vec::with_capacity(steps + 1);
    for i in 0..=steps {
        let s = -r + i as f64 * STEP_PX;
        prof.push(bilinear(image, [p[0] + s * n[0], p[1] + s * n[1]])?);
    }
    let (first, last) = (prof.first()?, prof.last()?);
    let (inside, outside) = (
        0.5 * (first + prof.get(1)?),
        0.5 * (last + prof.get(prof.len() - 2)?),
    );
    let step = outside - inside;
    if step < min_step {
        return None;
    }
    let f = |v: f64| ((outside - v) / step).clamp(0.0, 1.0);
    let area: f64 = prof
        .windows(2)
        .map(|w| 0.5 * (f(w[0]) + f(w[1])) * STEP_PX)
        .sum();
    let e = -r + area;
    Some([p[0] + e * n[0], p[1] + e * n[1]])
}

/// Refines `quad` (raw pixels, clockwise on screen) in `passes` passes; `None` when an edge is
/// not seen whole enough, or the corners run away from the candidate.
pub(super) fn refine_quad(
    image: GrayView<'_>,
    quad: &[[f64; 2]; 4],
    cells: usize,
    passes: usize,
    options: &TagOptions,
    lens: Option<&Intrinsics>,
) -> Option<Edges> {
    let lens = Lens(lens);
    let mut ideal = [[0.0; 2]; 4];
    for (dst, src) in ideal.iter_mut().zip(quad) {
        *dst = lens.ideal(*src)?;
    }
    let start = ideal;
    let mut rms_px = 0.0;
    let mut coverage: f64 = 1.0;
    for pass in 0..passes {
        let centre = ideal
            .iter()
            .fold([0.0, 0.0], |c, p| [c[0] + p[0] / 4.0, c[1] + p[1] / 4.0]);
        let mut lines = Vec::with_capacity(4);
        let (mut ss, mut count) = (0.0, 0usize);
        coverage = 1.0;
        for k in 0..4 {
            let (a, b) = (ideal[k], ideal[(k + 1) % 4]);
            let len = dist(a, b);
            if len < 4.0 {
                return None;
            }
            let d = [(b[0] - a[0]) / len, (b[1] - a[1]) / len];
            let mut n = [d[1], -d[0]];
            let mid = [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])];
            if (centre[0] - mid[0]) * n[0] + (centre[1] - mid[1]) * n[1] > 0.0 {
                n = [-n[0], -n[1]];
            }
            // The border's width across this edge: the square's depth across it over the cells
            // (a foreshortened tag's far edge has thin cells however long the edge is).
            let (c, e) = (ideal[(k + 2) % 4], ideal[(k + 3) % 4]);
            let across = 0.5
                * (((c[0] - mid[0]) * n[0] + (c[1] - mid[1]) * n[1]).abs()
                    + ((e[0] - mid[0]) * n[0] + (e[1] - mid[1]) * n[1]).abs());
            let cell = across / cells as f64;
            let r = if pass == 0 {
                (0.5 * cell).clamp(1.0, 4.0)
            } else {
                (0.45 * cell).clamp(0.8, 3.0)
            };
            let m = ((0.76 * len).round() as usize).max(8);
            let sample = |i: usize| {
                let t = 0.12 + 0.76 * (i as f64 + 0.5) / m as f64;
                let q = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
                // Sample in the raw image across the (distorted) edge.
                let (qa, qb) = (
                    lens.raw([q[0] - 0.5 * n[0], q[1] - 0.5 * n[1]]),
                    lens.raw([q[0] + 0.5 * n[0], q[1] + 0.5 * n[1]]),
                );
                let nl = dist(qa, qb);
                if !(nl > 1e-9) {
                    return None;
                }
                let n_raw = [(qb[0] - qa[0]) / nl, (qb[1] - qa[1]) / nl];
                let p = locate(image, lens.raw(q), n_raw, r, 0.5 * options.min_contrast)?;
                lens.ideal(p)
            };
            // The coverage only falls: stop as soon as this edge cannot reach the share asked.
            let mut pts = Vec::with_capacity(m);
            let mut missed = 0;
            for i in 0..m {
                match sample(i) {
                    Some(p) => pts.push(p),
                    None => {
                        missed += 1;
                        if ((m - missed) as f64 / m as f64) < options.min_edge_coverage {
                            return None;
                        }
                    }
                }
            }
            let share = pts.len() as f64 / m as f64;
            coverage = coverage.min(share);
            let (line, rms) = fit_line(&pts)?;
            let cut = 3.0 * rms.max(0.15);
            let kept: Vec<[f64; 2]> = pts
                .into_iter()
                .filter(|p| residual(&line, *p) <= cut)
                .collect();
            let kept_share = kept.len() as f64 / m as f64;
            coverage = coverage.min(kept_share);
            if coverage < options.min_edge_coverage {
                return None;
            }
            let (line, rms) = fit_line(&kept)?;
            ss += rms * rms * kept.len() as f64;
            count += kept.len();
            lines.push(line);
        }
        if coverage < options.min_edge_coverage {
            return None;
        }
        let mut next = [[0.0; 2]; 4];
        for (k, corner) in next.iter_mut().enumerate() {
            *corner = intersect(lines.get((k + 3) % 4)?, lines.get(k)?)?;
        }
        ideal = next;
        rms_px = (ss / count.max(1) as f64).sqrt();
    }
    // Corners far from the candidate's mean the lines were fitted to something else.
    let side = (0..4)
        .map(|k| dist(ideal[k], ideal[(k + 1) % 4]))
        .fold(f64::INFINITY, f64::min);
    let limit = (3.0_f64).max(0.6 * side / cells as f64);
    if ideal
        .iter()
        .zip(&start)
        .any(|(a, b)| !(dist(*a, *b) <= limit))
    {
        return None;
    }
    Some(Edges {
        corners_px: ideal.map(|p| lens.raw(p)),
        ideal_px: ideal,
        rms_px,
        coverage,
    })
}
