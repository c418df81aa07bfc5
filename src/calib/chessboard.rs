//! Chessboard inner-corner detection in 8-bit grayscale images.
//!
//! Pipeline: Gaussian blur → Hessian saddle response `s = Ixy² − Ixx·Iyy` → non-maximum
//! suppression → a circle test keeping X-junctions (four light/dark sectors) and their four edge
//! directions → grid growing from a 2x2 seed with quadratic extrapolation to the next row or
//! column, each new cell checked for the black/white alternation → the whole grid must be
//! exactly `cols x rows` → sub-pixel refinement by OpenCV's `cornerSubPix` iteration.
//!
//! Image coordinates are raw pixels, x right, y down, with the centre of pixel (0, 0) at
//! (0.0, 0.0) (OpenCV's convention).

/// Blur applied before the saddle response, pixels.
const BLUR_SIGMA_PX: f64 = 1.5;
/// Radius of the circle test, pixels.
const CIRCLE_RADIUS_PX: f64 = 4.5;
/// Samples on the test circle.
const CIRCLE_SAMPLES: usize = 32;
/// Smallest light/dark amplitude on the circle (grey levels).
const MIN_AMPLITUDE: f64 = 8.0;
/// Smallest saddle response kept (grey levels² / px⁴).
const MIN_RESPONSE: f32 = 0.05;
/// Seeds tried before giving up.
const MAX_SEEDS: usize = 60;
/// Bucket size of the candidate lookup grid, pixels.
const BUCKET_PX: f64 = 16.0;

/// A borrowed 8-bit grayscale image, row-major, `data.len() == width * height`.
#[derive(Clone, Copy, Debug)]
pub struct GrayView<'a> {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// Grey levels, row-major.
    pub data: &'a [u8],
}

impl<'a> GrayView<'a> {
    /// Wraps `data` as a `width x height` image.
    ///
    /// # Errors
    /// [`ChessboardError::BadImage`] when `data.len() != width * height` or a side is zero.
    pub fn new(width: usize, height: usize, data: &'a [u8]) -> Result<Self, ChessboardError> {
        if width == 0 || height == 0 || width.checked_mul(height) != Some(data.len()) {
            return Err(ChessboardError::BadImage {
                width,
                height,
                len: data.len(),
            });
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }
}

/// Why [`find_chessboard`] failed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ChessboardError {
    /// The image buffer does not match its size.
    #[error("bad image: {width} x {height} px with {len} bytes")]
    BadImage {
        /// Width, px.
        width: usize,
        /// Height, px.
        height: usize,
        /// Bytes in `data`.
        len: usize,
    },
    /// The board needs at least 2 inner corners each way.
    #[error("bad board size: {cols} x {rows} inner corners (at least 2 x 2)")]
    BadBoard {
        /// Inner corners along a row.
        cols: usize,
        /// Inner corners along a column.
        rows: usize,
    },
    /// The whole board was not found; `found` is the largest grid seen.
    #[error(
        "chessboard not found: largest grid {found_cols} x {found_rows} ({found} corners), expected {expected}"
    )]
    NotFound {
        /// Corners in the largest grid seen.
        found: usize,
        /// Its columns.
        found_cols: usize,
        /// Its rows.
        found_rows: usize,
        /// `cols * rows`.
        expected: usize,
    },
}

/// Float image with clamped (border-replicating) access.
struct Plane {
    w: usize,
    h: usize,
    d: Vec<f32>,
}

impl Plane {
    fn from_view(img: GrayView<'_>) -> Self {
        Self {
            w: img.width,
            h: img.height,
            d: img.data.iter().map(|v| f32::from(*v)).collect(),
        }
    }

    fn row(&self, y: usize) -> &[f32] {
        self.d.get(y * self.w..(y + 1) * self.w).unwrap_or(&[])
    }

    fn at(&self, x: usize, y: usize) -> f32 {
        self.d.get(y * self.w + x).copied().unwrap_or(0.0)
    }

    /// Bilinear sample at (x, y), borders replicated (as `getRectSubPix`).
    fn sample(&self, x: f64, y: f64) -> f64 {
        let xc = x.clamp(0.0, (self.w - 1) as f64);
        let yc = y.clamp(0.0, (self.h - 1) as f64);
        let (x0, y0) = (xc.floor() as usize, yc.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(self.w - 1), (y0 + 1).min(self.h - 1));
        let (ax, ay) = (xc - x0 as f64, yc - y0 as f64);
        let top = f64::from(self.at(x0, y0)) * (1.0 - ax) + f64::from(self.at(x1, y0)) * ax;
        let bot = f64::from(self.at(x0, y1)) * (1.0 - ax) + f64::from(self.at(x1, y1)) * ax;
        top * (1.0 - ay) + bot * ay
    }

    /// Separable Gaussian blur with replicated borders.
    fn blurred(&self, sigma: f64) -> Self {
        let r = (3.0 * sigma).ceil() as usize;
        let kern: Vec<f32> = {
            let k: Vec<f64> = (0..=2 * r)
                .map(|i| (-((i as f64 - r as f64).powi(2)) / (2.0 * sigma * sigma)).exp())
                .collect();
            let s: f64 = k.iter().sum();
            k.iter().map(|v| (v / s) as f32).collect()
        };
        let mut tmp = vec![0.0_f32; self.d.len()];
        for (y, out) in tmp.chunks_exact_mut(self.w).enumerate() {
            for (i, k) in kern.iter().enumerate() {
                let yy = (y + i).saturating_sub(r).min(self.h - 1);
                out.iter_mut()
                    .zip(self.row(yy))
                    .for_each(|(o, s)| *o += k * s);
            }
        }
        let mut out = vec![0.0_f32; self.d.len()];
        let mut pad = vec![0.0_f32; self.w + 2 * r];
        for (src, dst) in tmp.chunks_exact(self.w).zip(out.chunks_exact_mut(self.w)) {
            let first = src.first().copied().unwrap_or(0.0);
            let last = src.last().copied().unwrap_or(0.0);
            for (i, p) in pad.iter_mut().enumerate() {
                *p = if i < r {
                    first
                } else {
                    src.get(i - r).copied().unwrap_or(last)
                };
            }
            for (win, o) in pad.windows(2 * r + 1).zip(dst.iter_mut()) {
                *o = win.iter().zip(&kern).map(|(a, b)| a * b).sum();
            }
        }
        Self {
            w: self.w,
            h: self.h,
            d: out,
        }
    }
}

/// An X-junction candidate.
#[derive(Clone, Debug)]
struct Candidate {
    pos: [f64; 2],
    /// Angles (rad, ascending in [0, 2π)) of the four light/dark edges leaving the junction.
    dirs: [f64; 4],
    /// Light/dark amplitude on the circle, grey levels.
    amp: f64,
    score: f64,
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
fn candidates(g: &Plane) -> Vec<Candidate> {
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
struct Index<'c> {
    cands: &'c [Candidate],
    nx: usize,
    ny: usize,
    buckets: Vec<Vec<usize>>,
}

impl<'c> Index<'c> {
    fn new(cands: &'c [Candidate], w: usize, h: usize) -> Self {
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
    fn nearest(&self, p: [f64; 2], radius: f64, skip: impl Fn(usize) -> bool) -> Option<usize> {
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

fn angle_diff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::TAU);
    d.min(std::f64::consts::TAU - d)
}

fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

fn norm(a: [f64; 2]) -> f64 {
    a[0].hypot(a[1])
}

/// A growing grid of candidate indices, `rows[j][i]`.
struct Grid {
    rows: Vec<Vec<usize>>,
    /// Colour (true = light) of the cell whose top-left corner is `rows[0][0]`.
    light00: bool,
}

struct Grower<'c> {
    g: &'c Plane,
    idx: Index<'c>,
    max_side: usize,
}

impl Grower<'_> {
    fn pos(&self, i: usize) -> [f64; 2] {
        self.idx.cands.get(i).map_or([f64::NAN; 2], |c| c.pos)
    }

    /// The nearest candidate along direction `theta` whose own edges include the way back.
    fn along(&self, from: usize, theta: f64) -> Option<usize> {
        let p = self.pos(from);
        let tol = 20f64.to_radians();
        self.idx
            .cands
            .iter()
            .enumerate()
            .filter(|(i, c)| {
                let d = sub(c.pos, p);
                let r = norm(d);
                *i != from
                    && r > CIRCLE_RADIUS_PX * 1.5
                    && angle_diff(d[1].atan2(d[0]), theta) < tol
                    && c.dirs.iter().any(|a| {
                        angle_diff(*a, theta + std::f64::consts::PI) < tol + 5f64.to_radians()
                    })
            })
            .min_by(|a, b| norm(sub(a.1.pos, p)).total_cmp(&norm(sub(b.1.pos, p))))
            .map(|(i, _)| i)
    }

    /// Colour of the cell spanned by four corners: `Some(true)` light, `None` unclear.
    fn cell_light(&self, q: [usize; 4]) -> Option<bool> {
        let ps = q.map(|i| self.pos(i));
        let c = [
            ps.iter().map(|p| p[0]).sum::<f64>() / 4.0,
            ps.iter().map(|p| p[1]).sum::<f64>() / 4.0,
        ];
        let corner_level = ps.iter().map(|p| self.g.sample(p[0], p[1])).sum::<f64>() / 4.0;
        let amp = q
            .iter()
            .filter_map(|i| self.idx.cands.get(*i))
            .map(|c| c.amp)
            .sum::<f64>()
            / 4.0;
        let diff = self.g.sample(c[0], c[1]) - corner_level;
        (diff.abs() > 0.1 * amp).then_some(diff > 0.0)
    }

    fn seed(&self, c: usize) -> Option<Grid> {
        let cand = self.idx.cands.get(c)?;
        for k in 0..4 {
            let (ta, tb) = (
                cand.dirs.get(k).copied()?,
                cand.dirs.get((k + 1) % 4).copied()?,
            );
            let (Some(a), Some(b)) = (self.along(c, ta), self.along(c, tb)) else {
                continue;
            };
            let (pc, pa, pb) = (self.pos(c), self.pos(a), self.pos(b));
            let (la, lb) = (norm(sub(pa, pc)), norm(sub(pb, pc)));
            if a == b || la / lb > 3.0 || lb / la > 3.0 {
                continue;
            }
            let pred = [pa[0] + pb[0] - pc[0], pa[1] + pb[1] - pc[1]];
            let Some(d) = self
                .idx
                .nearest(pred, 0.3 * la.min(lb), |i| i == a || i == b || i == c)
            else {
                continue;
            };
            let Some(light) = self.cell_light([c, a, b, d]) else {
                continue;
            };
            return Some(Grid {
                rows: vec![vec![c, a], vec![b, d]],
                light00: light,
            });
        }
        None
    }

    /// Extends the grid by one column on the right (after transposes/flips by the caller).
    fn extend_right(&self, grid: &mut Grid) -> bool {
        let w = grid.rows.first().map_or(0, Vec::len);
        if w >= self.max_side {
            return false;
        }
        let used: Vec<usize> = grid.rows.iter().flatten().copied().collect();
        let mut new = Vec::with_capacity(grid.rows.len());
        for row in &grid.rows {
            let (Some(&i1), Some(&i0)) = (row.get(w - 1), row.get(w - 2)) else {
                return false;
            };
            let (p1, p0) = (self.pos(i1), self.pos(i0));
            let lin = [2.0 * p1[0] - p0[0], 2.0 * p1[1] - p0[1]];
            let radius = 0.4 * norm(sub(p1, p0));
            let skip = |i: usize| used.contains(&i) || new.contains(&i);
            let quad = row.get(w.wrapping_sub(3)).map(|i| {
                let pm = self.pos(*i);
                [
                    3.0 * p1[0] - 3.0 * p0[0] + pm[0],
                    3.0 * p1[1] - 3.0 * p0[1] + pm[1],
                ]
            });
            let found = quad
                .and_then(|q| self.idx.nearest(q, radius, skip))
                .or_else(|| self.idx.nearest(lin, radius, skip));
            let Some(f) = found else { return false };
            new.push(f);
        }
        // Cells between the last column and the new one must alternate.
        for (j, pair) in grid.rows.windows(2).enumerate() {
            let (Some(a), Some(b)) = (pair.first(), pair.get(1)) else {
                return false;
            };
            let (Some(&na), Some(&nb)) = (new.get(j), new.get(j + 1)) else {
                return false;
            };
            let (Some(&a1), Some(&b1)) = (a.get(w - 1), b.get(w - 1)) else {
                return false;
            };
            let expect = grid.light00 ^ ((w - 1 + j) % 2 == 1);
            if self.cell_light([a1, na, b1, nb]) != Some(expect) {
                return false;
            }
        }
        for (row, n) in grid.rows.iter_mut().zip(new) {
            row.push(n);
        }
        true
    }
}

fn transpose(grid: &mut Grid) {
    let w = grid.rows.first().map_or(0, Vec::len);
    grid.rows = (0..w)
        .map(|i| grid.rows.iter().filter_map(|r| r.get(i).copied()).collect())
        .collect();
}

fn flip_cols(grid: &mut Grid) {
    let w = grid.rows.first().map_or(0, Vec::len);
    for r in &mut grid.rows {
        r.reverse();
    }
    // The cell at (0,0) is now the one that was at (w-2, 0).
    grid.light00 ^= w % 2 == 1;
}

/// Grows a seed grid in all four directions until no side can be extended.
fn grow(gr: &Grower<'_>, mut grid: Grid) -> Grid {
    loop {
        let mut progress = false;
        for side in 0..4 {
            // Bring the side to the right, extend, bring it back.
            match side {
                1 => flip_cols(&mut grid),
                2 => transpose(&mut grid),
                3 => {
                    transpose(&mut grid);
                    flip_cols(&mut grid);
                }
                _ => {}
            }
            progress |= gr.extend_right(&mut grid);
            match side {
                1 => flip_cols(&mut grid),
                2 => transpose(&mut grid),
                3 => {
                    flip_cols(&mut grid);
                    transpose(&mut grid);
                }
                _ => {}
            }
        }
        if !progress {
            return grid;
        }
    }
}

/// OpenCV's `cornerSubPix` on one corner: the point where the image gradients in a
/// `(2·half_window + 1)²` window are orthogonal to the lines to it, iterated until the step is
/// below `eps_px` or `max_iter` iterations. Returns the initial point if it moves more than the
/// window.
fn corner_subpix(
    img: &Plane,
    start: [f64; 2],
    half_window: usize,
    max_iter: usize,
    eps_px: f64,
) -> [f64; 2] {
    let hw = half_window as isize;
    let side = 2 * half_window + 1;
    let hwf = half_window as f64;
    let mask: Vec<f64> = (0..side * side)
        .map(|k| {
            let (y, x) = ((k / side) as f64 - hwf, (k % side) as f64 - hwf);
            (-(x * x) / (hwf * hwf)).exp() * (-(y * y) / (hwf * hwf)).exp()
        })
        .collect();
    let mut c = start;
    let mut patch = vec![0.0_f64; (side + 2) * (side + 2)];
    for _ in 0..max_iter {
        for (k, p) in patch.iter_mut().enumerate() {
            let (y, x) = (
                (k / (side + 2)) as f64 - hwf - 1.0,
                (k % (side + 2)) as f64 - hwf - 1.0,
            );
            *p = img.sample(c[0] + x, c[1] + y);
        }
        let at = |x: isize, y: isize| {
            patch
                .get(((y + hw + 1) as usize) * (side + 2) + (x + hw + 1) as usize)
                .copied()
                .unwrap_or(0.0)
        };
        let (mut a, mut b, mut cc, mut bb1, mut bb2) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for (k, m) in mask.iter().enumerate() {
            let (y, x) = ((k / side) as isize - hw, (k % side) as isize - hw);
            let gx = at(x + 1, y) - at(x - 1, y);
            let gy = at(x, y + 1) - at(x, y - 1);
            let (gxx, gxy, gyy) = (gx * gx * m, gx * gy * m, gy * gy * m);
            a += gxx;
            b += gxy;
            cc += gyy;
            bb1 += gxx * x as f64 + gxy * y as f64;
            bb2 += gxy * x as f64 + gyy * y as f64;
        }
        let det = a * cc - b * b;
        if det.abs() <= f64::EPSILON * f64::EPSILON {
            break;
        }
        let s = 1.0 / det;
        let n = [
            c[0] + cc * s * bb1 - b * s * bb2,
            c[1] - b * s * bb1 + a * s * bb2,
        ];
        let err = (n[0] - c[0]).powi(2) + (n[1] - c[1]).powi(2);
        c = n;
        if c[0] < 0.0
            || c[0] >= img.w as f64
            || c[1] < 0.0
            || c[1] >= img.h as f64
            || err <= eps_px * eps_px
        {
            break;
        }
    }
    if (c[0] - start[0]).abs() > hwf
        || (c[1] - start[1]).abs() > hwf
        || !c[0].is_finite()
        || !c[1].is_finite()
    {
        return start;
    }
    c
}

/// Finds the `cols x rows` inner corners of a chessboard.
///
/// Returns `cols * rows` sub-pixel corners (pixels, centre of pixel (0,0) at (0.0, 0.0)) row by
/// row along the board: consecutive corners step along a row of `cols` corners. The board frame
/// is right-handed with the image (cross product of the row and column directions positive,
/// x right y down), and of the two remaining orders the one whose first corner is nearer the
/// image's top-left corner is returned.
///
/// # Errors
/// [`ChessboardError::BadImage`], [`ChessboardError::BadBoard`], and
/// [`ChessboardError::NotFound`] whenever the complete grid is not found (never a partial result).
pub fn find_chessboard(
    img: GrayView<'_>,
    cols: usize,
    rows: usize,
) -> Result<Vec<[f64; 2]>, ChessboardError> {
    let img = GrayView::new(img.width, img.height, img.data)?;
    if cols < 2 || rows < 2 {
        return Err(ChessboardError::BadBoard { cols, rows });
    }
    let expected = cols * rows;
    let raw = Plane::from_view(img);
    let g = raw.blurred(BLUR_SIGMA_PX);
    let cands = candidates(&g);
    let gr = Grower {
        g: &g,
        idx: Index::new(&cands, g.w, g.h),
        max_side: cols.max(rows) + 1,
    };
    let mut tried = vec![false; cands.len()];
    let mut best = (0, 0, 0);
    let mut seeds = 0;
    for c in 0..cands.len() {
        if tried.get(c).copied().unwrap_or(true) {
            continue;
        }
        seeds += 1;
        if seeds > MAX_SEEDS {
            break;
        }
        let Some(seed) = gr.seed(c) else { continue };
        let mut grid = grow(&gr, seed);
        let (gw, gh) = (grid.rows.first().map_or(0, Vec::len), grid.rows.len());
        for i in grid.rows.iter().flatten() {
            if let Some(t) = tried.get_mut(*i) {
                *t = true;
            }
        }
        if gw * gh > best.0 {
            best = (gw * gh, gw, gh);
        }
        if (gw, gh) == (rows, cols) && (gw, gh) != (cols, rows) {
            transpose(&mut grid);
        } else if (gw, gh) != (cols, rows) {
            continue;
        }
        return Ok(order_and_refine(&raw, &gr, &grid, cols, rows));
    }
    Err(ChessboardError::NotFound {
        found: best.0,
        found_cols: best.1,
        found_rows: best.2,
        expected,
    })
}

fn order_and_refine(
    raw: &Plane,
    gr: &Grower<'_>,
    grid: &Grid,
    cols: usize,
    rows: usize,
) -> Vec<[f64; 2]> {
    let mut pts: Vec<Vec<[f64; 2]>> = grid
        .rows
        .iter()
        .map(|r| r.iter().map(|i| gr.pos(*i)).collect())
        .collect();
    let corner = |pts: &Vec<Vec<[f64; 2]>>, i: usize, j: usize| {
        pts.get(j)
            .and_then(|r| r.get(i))
            .copied()
            .unwrap_or([0.0; 2])
    };
    let o = corner(&pts, 0, 0);
    let a = sub(corner(&pts, cols - 1, 0), o);
    let b = sub(corner(&pts, 0, rows - 1), o);
    if a[0] * b[1] - a[1] * b[0] < 0.0 {
        pts.reverse();
    }
    let first = corner(&pts, 0, 0);
    let last = corner(&pts, cols - 1, rows - 1);
    if norm(last) < norm(first) {
        pts.reverse();
        for r in &mut pts {
            r.reverse();
        }
    }
    let mut out = Vec::with_capacity(cols * rows);
    for j in 0..rows {
        for i in 0..cols {
            let p = corner(&pts, i, j);
            // Window: about 0.4 of the distance to the nearest grid neighbour, at most 11 px.
            let d = [(1_isize, 0_isize), (-1, 0), (0, 1), (0, -1)]
                .iter()
                .filter_map(|(di, dj)| {
                    let (ii, jj) = (i.checked_add_signed(*di)?, j.checked_add_signed(*dj)?);
                    (ii < cols && jj < rows).then(|| norm(sub(corner(&pts, ii, jj), p)))
                })
                .fold(f64::MAX, f64::min);
            let hw = ((0.4 * d).floor() as usize).clamp(2, 11);
            out.push(corner_subpix(raw, p, hw, 40, 0.001));
        }
    }
    out
}

/// OpenCV-style `cornerSubPix` on corners found elsewhere (e.g. to refine with a fixed window).
#[must_use]
pub fn refine_corners(
    img: GrayView<'_>,
    corners: &[[f64; 2]],
    half_window: usize,
) -> Vec<[f64; 2]> {
    let Ok(img) = GrayView::new(img.width, img.height, img.data) else {
        return corners.to_vec();
    };
    let raw = Plane::from_view(img);
    corners
        .iter()
        .map(|c| corner_subpix(&raw, *c, half_window.max(1), 30, 0.001))
        .collect()
}

#[cfg(test)]
#[allow(clippy::cast_lossless)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Vector3};

    /// Pinhole camera with OpenCV's Brown–Conrady distortion.
    #[derive(Clone, Copy)]
    struct Cam {
        f: [f64; 2],
        c: [f64; 2],
        d: [f64; 5],
    }

    impl Cam {
        fn distort(&self, x: f64, y: f64) -> [f64; 2] {
            let [k1, k2, p1, p2, k3] = self.d;
            let r2 = x * x + y * y;
            let rad = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
            let xd = x * rad + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
            let yd = y * rad + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
            [self.f[0] * xd + self.c[0], self.f[1] * yd + self.c[1]]
        }

        fn undistort(&self, u: f64, v: f64) -> [f64; 2] {
            let [k1, k2, p1, p2, k3] = self.d;
            let (xd, yd) = ((u - self.c[0]) / self.f[0], (v - self.c[1]) / self.f[1]);
            let (mut x, mut y) = (xd, yd);
            for _ in 0..20 {
                let r2 = x * x + y * y;
                let rad = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
                x = (xd - 2.0 * p1 * x * y - p2 * (r2 + 2.0 * x * x)) / rad;
                y = (yd - p1 * (r2 + 2.0 * y * y) - 2.0 * p2 * x * y) / rad;
            }
            [x, y]
        }
    }

    /// A board (square side 1 unit, inner corner (i, j) at (i, j)) seen by a camera.
    struct Scene {
        cam: Cam,
        camera_from_board: Rotation3<f64>,
        t: Vector3<f64>,
        cols: usize,
        rows: usize,
        /// Board x range painted with a grey occluder, if any.
        occluder_x: Option<(f64, f64)>,
        /// Gaussian PSF, pixels. "Clean" renders use 1.2 px: cornerSubPix's gradient
        /// orthogonality is biased by up to ~0.08 px on aliased (unblurred) box-filtered edges.
        blur_px: f64,
        gradient: f64,
        noise: f64,
        w: usize,
        h: usize,
    }

    impl Scene {
        fn new(cols: usize, rows: usize, rot: [f64; 3], dist: f64) -> Self {
            let cam = Cam {
                f: [520.0, 520.0],
                c: [321.3, 238.7],
                d: [0.0; 5],
            };
            let camera_from_board = Rotation3::new(Vector3::from(rot));
            let centre = Vector3::new((cols as f64 - 1.0) / 2.0, (rows as f64 - 1.0) / 2.0, 0.0);
            let t = Vector3::new(0.0, 0.0, dist) - camera_from_board * centre;
            Scene {
                cam,
                camera_from_board,
                t,
                cols,
                rows,
                occluder_x: None,
                blur_px: 1.2,
                gradient: 1.0,
                noise: 0.0,
                w: 640,
                h: 480,
            }
        }

        fn value(&self, u: f64, v: f64) -> f64 {
            let [x, y] = self.cam.undistort(u, v);
            let rt = self.camera_from_board.inverse();
            let o = rt * (-self.t);
            let d = rt * Vector3::new(x, y, 1.0);
            let s = -o.z / d.z;
            if !(s > 0.0) {
                return 110.0;
            }
            let (bx, by) = (o.x + s * d.x, o.y + s * d.y);
            if let Some((a, b)) = self.occluder_x
                && bx > a
                && bx < b
                && by > -1.8
                && by < self.rows as f64 + 0.8
            {
                return 90.0;
            }
            let (cw, ch) = (self.cols as f64, self.rows as f64);
            if bx >= -1.0 && bx < cw && by >= -1.0 && by < ch {
                let (a, b) = (bx.floor() as i64, by.floor() as i64);
                return if (a + b).rem_euclid(2) == 0 {
                    25.0
                } else {
                    215.0
                };
            }
            if bx >= -1.7 && bx < cw + 0.7 && by >= -1.7 && by < ch + 0.7 {
                215.0
            } else {
                110.0
            }
        }

        fn render(&self) -> Vec<u8> {
            let (w, h) = (self.w, self.h);
            let corners: Vec<f64> = (0..=h)
                .flat_map(|j| (0..=w).map(move |i| (i, j)))
                .map(|(i, j)| self.value(i as f64 - 0.5, j as f64 - 0.5))
                .collect();
            let ss = 8;
            let mut img = vec![0.0_f64; w * h];
            for j in 0..h {
                for i in 0..w {
                    let c = [
                        corners[j * (w + 1) + i],
                        corners[j * (w + 1) + i + 1],
                        corners[(j + 1) * (w + 1) + i],
                        corners[(j + 1) * (w + 1) + i + 1],
                    ];
                    img[j * w + i] = if c.iter().all(|v| (v - c[0]).abs() < 1e-9) {
                        c[0]
                    } else {
                        // N-rooks pattern: every sample has its own x and y offset, so an axis-aligned
                        // edge's position is resolved to 1/ss² px (a regular grid gives only 1/ss).
                        let n = ss * ss;
                        let s: f64 = (0..n)
                            .map(|k| {
                                self.value(
                                    i as f64 - 0.5 + (k as f64 + 0.5) / n as f64,
                                    j as f64 - 0.5 + (((k * 29) % n) as f64 + 0.5) / n as f64,
                                )
                            })
                            .sum();
                        s / n as f64
                    };
                }
            }
            if self.blur_px > 0.0 {
                let p = Plane {
                    w,
                    h,
                    d: img.iter().map(|v| *v as f32).collect(),
                }
                .blurred(self.blur_px);
                img = p.d.iter().map(|v| f64::from(*v)).collect();
            }
            let mut rng = 0x9E37_79B9_7F4A_7C15_u64;
            let mut uniform = move || {
                rng ^= rng >> 12;
                rng ^= rng << 25;
                rng ^= rng >> 27;
                (rng.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
            };
            img.iter()
                .enumerate()
                .map(|(k, v)| {
                    let x = (k % w) as f64 / w as f64;
                    let gain = 1.0 / self.gradient + (1.0 - 1.0 / self.gradient) * x;
                    let n = self.noise
                        * (-2.0 * uniform().max(1e-300).ln()).sqrt()
                        * (std::f64::consts::TAU * uniform()).cos();
                    (v * gain + n).round().clamp(0.0, 255.0) as u8
                })
                .collect()
        }

        fn truth(&self) -> Vec<[f64; 2]> {
            (0..self.rows)
                .flat_map(|j| (0..self.cols).map(move |i| (i, j)))
                .map(|(i, j)| {
                    let p = self.camera_from_board * Vector3::new(i as f64, j as f64, 0.0) + self.t;
                    self.cam.distort(p.x / p.z, p.y / p.z)
                })
                .collect()
        }

        fn detect(&self) -> Result<Vec<[f64; 2]>, ChessboardError> {
            let img = self.render();
            find_chessboard(
                GrayView::new(self.w, self.h, &img).unwrap(),
                self.cols,
                self.rows,
            )
        }
    }

    fn max_err(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(b)
            .map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1]))
            .fold(0.0, f64::max)
    }

    #[test]
    fn clean_render_within_005_px() {
        for (rot, dist) in [
            ([0.25, -0.3, 0.1], 13.0),
            ([-0.4, 0.2, -0.15], 12.0),
            ([0.0, 0.0, 0.05], 15.0),
        ] {
            let sc = Scene::new(9, 6, rot, dist);
            let got = sc.detect().unwrap();
            let e = max_err(&got, &sc.truth());
            assert!(e < 0.05, "rot {rot:?}: max error {e} px");
        }
    }

    #[test]
    fn barrel_distortion_found() {
        let mut sc = Scene::new(9, 6, [0.2, -0.25, 0.05], 8.6);
        sc.cam.d = [-0.3, 0.08, 0.0, 0.0, 0.0];
        let truth = sc.truth();
        let extreme = truth
            .iter()
            .map(|p| ((p[0] - 320.0).powi(2) + (p[1] - 240.0).powi(2)).sqrt())
            .fold(0.0, f64::max);
        assert!(
            extreme > 250.0,
            "board should reach the image corners ({extreme})"
        );
        let got = sc.detect().unwrap();
        let e = max_err(&got, &truth);
        assert!(e < 0.15, "max error {e} px");
    }

    #[test]
    fn blur_gradient_noise_found() {
        let mut sc = Scene::new(9, 6, [0.3, 0.35, -0.1], 12.5);
        sc.blur_px = 1.5;
        let e = max_err(&sc.detect().unwrap(), &sc.truth());
        assert!(e < 0.08, "blur: max error {e} px");
        sc.gradient = 3.0;
        sc.noise = 4.0;
        let e = max_err(&sc.detect().unwrap(), &sc.truth());
        assert!(e < 0.2, "blur+gradient+noise: max error {e} px");
    }

    #[test]
    fn rotated_boards_keep_a_consistent_order() {
        // Board turned 180 degrees and 90 degrees (rows along the image x axis).
        for rz in [std::f64::consts::PI, std::f64::consts::FRAC_PI_2, -1.2] {
            let sc = Scene::new(9, 6, [0.15, -0.2, rz], 13.0);
            let got = sc.detect().unwrap();
            assert_eq!(got.len(), 54);
            let (a, b) = (sub(got[8], got[0]), sub(got[45], got[0]));
            assert!(a[0] * b[1] - a[1] * b[0] > 0.0, "handedness");
            assert!(
                norm(got[0]) <= norm(got[53]),
                "first corner nearest the top-left"
            );
            let truth = sc.truth();
            // The same corners as the truth, in the truth's order or turned 180 degrees.
            let rev: Vec<[f64; 2]> = truth.iter().rev().copied().collect();
            let e = max_err(&got, &truth).min(max_err(&got, &rev));
            assert!(e < 0.05, "rz {rz}: max error {e} px");
        }
    }

    #[test]
    fn occluded_border_still_found() {
        let mut sc = Scene::new(9, 6, [0.1, 0.3, 0.0], 12.5);
        sc.occluder_x = Some((8.6, 11.0));
        let e = max_err(&sc.detect().unwrap(), &sc.truth());
        assert!(e < 0.05, "max error {e} px");
    }

    #[test]
    fn occluded_corner_column_not_found() {
        let mut sc = Scene::new(9, 6, [0.1, 0.3, 0.0], 12.5);
        sc.occluder_x = Some((7.5, 8.5));
        let err = sc.detect().unwrap_err();
        assert!(
            matches!(err, ChessboardError::NotFound { expected: 54, found, .. } if found < 54),
            "{err:?}"
        );
    }

    #[test]
    fn board_cut_by_image_edge_not_found() {
        let mut sc = Scene::new(9, 6, [0.1, -0.1, 0.0], 11.0);
        sc.t.x += 4.3;
        assert!(
            sc.truth().iter().any(|p| p[0] > 640.0),
            "last column outside"
        );
        let err = sc.detect().unwrap_err();
        assert!(matches!(err, ChessboardError::NotFound { .. }), "{err:?}");
    }

    #[test]
    fn blank_and_bad_inputs() {
        let data = vec![128_u8; 64 * 48];
        let img = GrayView::new(64, 48, &data).unwrap();
        assert_eq!(
            find_chessboard(img, 9, 6),
            Err(ChessboardError::NotFound {
                found: 0,
                found_cols: 0,
                found_rows: 0,
                expected: 54
            })
        );
        assert_eq!(
            GrayView::new(64, 47, &data).unwrap_err(),
            ChessboardError::BadImage {
                width: 64,
                height: 47,
                len: 3072
            }
        );
        let bad = GrayView {
            width: 10,
            height: 10,
            data: &data,
        };
        assert!(matches!(
            find_chessboard(bad, 9, 6),
            Err(ChessboardError::BadImage { .. })
        ));
        assert_eq!(
            find_chessboard(img, 1, 6),
            Err(ChessboardError::BadBoard { cols: 1, rows: 6 })
        );
    }

    #[test]
    fn wrong_board_size_is_not_found() {
        let sc = Scene::new(9, 6, [0.2, -0.1, 0.0], 13.0);
        let img = sc.render();
        let v = GrayView::new(640, 480, &img).unwrap();
        assert!(find_chessboard(v, 9, 6).is_ok());
        assert!(matches!(
            find_chessboard(v, 8, 6),
            Err(ChessboardError::NotFound { found: 54, .. })
        ));
        assert!(matches!(
            find_chessboard(v, 10, 6),
            Err(ChessboardError::NotFound { .. })
        ));
    }

    #[test]
    fn subpix_converges_on_a_rendered_corner() {
        let sc = Scene::new(9, 6, [0.2, 0.1, 0.3], 12.0);
        let img = sc.render();
        let truth = sc.truth();
        let start: Vec<[f64; 2]> = truth.iter().map(|p| [p[0] + 1.3, p[1] - 0.8]).collect();
        let view = GrayView::new(640, 480, &img).unwrap();
        let got = refine_corners(view, &start, 8);
        // Converges to the same point from 1.5 px away, and that point is near the truth.
        assert!(max_err(&got, &refine_corners(view, &truth, 8)) < 0.01);
        assert!(max_err(&got, &truth) < 0.08, "{}", max_err(&got, &truth));
    }
}
