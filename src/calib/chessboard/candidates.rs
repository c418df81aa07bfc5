//! X-junction candidates: Hessian saddle response, non-maximum suppression and a circle test,
//! and a bucketed lookup of them by position.

use super::plane::Plane;

/// Radius of the circle test, pixels.
pub(super) const CIRCLE_RADIUS_PX: f64 = 4.5;
/// Samples on the test circle.
const CIRCLE_SAMPLES: usize = 32;
/// Smallest light/dark amplitude on the circle (grey levels).
pub(super) const MIN_AMPLITUDE: f64 = 8.0;
/// Smallest saddle response kept (grey levels² / px⁴).
const MIN_RESPONSE: f32 = 0.05;
/// Bucket size of the candidate lookup grid, pixels.
const BUCKET_PX: f64 = 16.0;

/// An X-junction candidate.
#[derive(Clone, Debug)]
pub(super) struct Candidate {
    pub(super) pos: [f64; 2],
    /// Angles (rad, ascending in [0, 2π)) of the four light/dark edges leaving the junction.
    pub(super) dirs: [f64; 4],
    /// Light/dark amplitude on the circle, grey levels.
    pub(super) amp: f64,
    pub(super) score: f64,
}

/// Saddle response `s = Ixy² − Ixx·Iyy` (positive at saddles), zero on the border.
fn saddle_response(g: &Plane) -> Vec<f32> {
    let mut s = vec![0.0_f32; g.d.len()];
    for y in 1..g.h.saturating_sub(1) {
        let (p, c, n) = (g.row(y - 1), g.row(y), g.row(y + 1));
        let Some(out) = s.get_mut(y * g.w + 1..(y + 1) * g.w - 1) else {
            continue;
        };
        for (((pw, cw), nw), o) in p
            .windows(3)
            .zip(c.windows(3))
            .zip(n.windows(3))
            .zip(out.iter_mut())
        {
            let (&[p0, p1, p2], &[c0, c1, c2], &[n0, n1, n2]) = (pw, cw, nw) else {
                continue;
            };
            let ixx = c2 - 2.0 * c1 + c0;
            let iyy = n1 - 2.0 * c1 + p1;
            let ixy = 0.25 * (n2 - n0 - p2 + p0);
            *o = ixy * ixy - ixx * iyy;
        }
    }
    s
}

/// Circle test: four alternating sectors. Returns the edge angles and the amplitude.
fn circle_test(g: &Plane, pos: [f64; 2]) -> Option<([f64; 4], f64)> {
    let mut v = [0.0_f64; CIRCLE_SAMPLES];
    let step = std::f64::consts::TAU / CIRCLE_SAMPLES as f64;
    for (k, s) in v.iter_mut().enumerate() {
        let a = k as f64 * step;
        *s = g.sample(
            pos[0] + CIRCLE_RADIUS_PX * a.cos(),
            pos[1] + CIRCLE_RADIUS_PX * a.sin(),
        );
    }
    let (lo, hi) = v
        .iter()
        .fold((f64::MAX, f64::MIN), |(l, h), x| (l.min(*x), h.max(*x)));
    let amp = hi - lo;
    if amp < MIN_AMPLITUDE {
        return None;
    }
    let mid = 0.5 * (lo + hi);
    let centre = g.sample(pos[0], pos[1]);
    if (centre - mid).abs() > 0.3 * amp {
        return None;
    }
    let mut dirs = [0.0_f64; 4];
    let mut n = 0;
    let mut run_start = None;
    let mut min_run = usize::MAX;
    for k in 0..CIRCLE_SAMPLES {
        let a = v.get(k).copied().unwrap_or(mid);
        let b = v.get((k + 1) % CIRCLE_SAMPLES).copied().unwrap_or(mid);
        if (a > mid) != (b > mid) {
            if let Some(s) = run_start {
                min_run = min_run.min(k - s);
            }
            run_start = Some(k);
            let frac = ((mid - a) / (b - a)).clamp(0.0, 1.0);
            if let Some(d) = dirs.get_mut(n) {
                *d = (k as f64 + frac) * step;
            }
            n += 1;
        }
    }
    if n != 4 || min_run < 2 {
        return None;
    }
    // The last run wraps around the circle.
    let first = dirs.first().copied().unwrap_or(0.0);
    let last = dirs.get(3).copied().unwrap_or(0.0);
    if (first + std::f64::consts::TAU - last) / step < 1.5 {
        return None;
    }
    Some((dirs, amp))
}

/// Candidate X-junctions, strongest first.
pub(super) fn candidates(g: &Plane) -> Vec<Candidate> {
    let s = saddle_response(g);
    let (w, h) = (g.w, g.h);
    let margin = CIRCLE_RADIUS_PX.ceil() as usize + 1;
    let mut out = Vec::new();
    for y in margin..h.saturating_sub(margin) {
        for x in margin..w.saturating_sub(margin) {
            let v = s.get(y * w + x).copied().unwrap_or(0.0);
            if v < MIN_RESPONSE {
                continue;
            }
            let mut is_max = true;
            'nms: for dy in 0..5 {
                for dx in 0..5 {
                    let (xx, yy) = (x + dx - 2, y + dy - 2);
                    let o = s.get(yy * w + xx).copied().unwrap_or(0.0);
                    // Ties broken towards the first pixel in scan order.
                    if o > v || (o >= v && (yy, xx) < (y, x)) {
                        is_max = false;
                        break 'nms;
                    }
                }
            }
            if !is_max {
                continue;
            }
            let at = |xx: usize, yy: usize| f64::from(s.get(yy * w + xx).copied().unwrap_or(0.0));
            let vc = f64::from(v);
            let peak = |m: f64, p: f64| {
                let den = m - 2.0 * vc + p;
                if den < 0.0 {
                    (0.5 * (m - p) / den).clamp(-0.5, 0.5)
                } else {
                    0.0
                }
            };
            let pos = [
                x as f64 + peak(at(x - 1, y), at(x + 1, y)),
                y as f64 + peak(at(x, y - 1), at(x, y + 1)),
            ];
            if let Some((dirs, amp)) = circle_test(g, pos) {
                out.push(Candidate {
                    pos,
                    dirs,
                    amp,
                    score: vc / (amp * amp),
                });
            }
        }
    }
    out.sort_by(|a, b| b.score.total_cmp(&a.score));
    out
}

/// Bucketed lookup of candidates by position.
pub(super) struct Index<'c> {
    pub(super) cands: &'c [Candidate],
    nx: usize,
    ny: usize,
    buckets: Vec<Vec<usize>>,
}

impl<'c> Index<'c> {
    pub(super) fn new(cands: &'c [Candidate], w: usize, h: usize) -> Self {
        let nx = (w as f64 / BUCKET_PX).ceil() as usize + 1;
        let ny = (h as f64 / BUCKET_PX).ceil() as usize + 1;
        let mut buckets = vec![Vec::new(); nx * ny];
        for (i, c) in cands.iter().enumerate() {
            let (bx, by) = (
                (c.pos[0] / BUCKET_PX) as usize,
                (c.pos[1] / BUCKET_PX) as usize,
            );
            if let Some(b) = buckets.get_mut(by.min(ny - 1) * nx + bx.min(nx - 1)) {
                b.push(i);
            }
        }
        Self {
            cands,
            nx,
            ny,
            buckets,
        }
    }

    /// Nearest candidate to `p` within `radius`, skipping those `skip` rejects.
    pub(super) fn nearest(
        &self,
        p: [f64; 2],
        radius: f64,
        skip: impl Fn(usize) -> bool,
    ) -> Option<usize> {
        let lo = |v: f64| ((v - radius) / BUCKET_PX).floor().max(0.0) as usize;
        let hi =
            |v: f64, n: usize| (((v + radius) / BUCKET_PX).floor().max(0.0) as usize).min(n - 1);
        let mut best: Option<(usize, f64)> = None;
        for by in lo(p[1])..=hi(p[1], self.ny) {
            for bx in lo(p[0])..=hi(p[0], self.nx) {
                for &i in self
                    .buckets
                    .get(by * self.nx + bx)
                    .map_or(&[][..], Vec::as_slice)
                {
                    let Some(c) = self.cands.get(i) else { continue };
                    let d2 = (c.pos[0] - p[0]).powi(2) + (c.pos[1] - p[1]).powi(2);
                    if d2 <= radius * radius && best.is_none_or(|(_, b)| d2 < b) && !skip(i) {
                        best = Some((i, d2));
                    }
                }
            }
        }
        best.map(|(i, _)| i)
    }
}
