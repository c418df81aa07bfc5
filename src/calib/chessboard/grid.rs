//! Grid growing: a 2x2 seed extended a row or column at a time, every new corner checked
//! against its edges, its step and the four squares around it.

use super::candidates::{CIRCLE_RADIUS_PX, Index, MIN_AMPLITUDE};
use super::plane::Plane;

/// Smallest light−dark difference of the four squares around an inner corner, as a fraction
/// of the corner's own circle amplitude.
const MIN_CELL_CONTRAST: f64 = 0.15;
/// Largest angle between a grid line and a corner's own edge direction, degrees.
const EDGE_TOLERANCE_DEG: f64 = 25.0;
/// Range of the ratio of a new grid step to the previous one along the same line.
const STEP_RATIO: (f64, f64) = (0.5, 2.0);
/// Smallest contrast of a seed's neighbour, as a fraction of the seed corner's.
const NEIGHBOUR_MIN_AMP_RATIO: f64 = 0.4;

fn angle_diff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::TAU);
    d.min(std::f64::consts::TAU - d)
}

pub(super) fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

pub(super) fn norm(a: [f64; 2]) -> f64 {
    a[0].hypot(a[1])
}

/// A growing grid of candidate indices, `rows[j][i]`.
pub(super) struct Grid {
    pub(super) rows: Vec<Vec<usize>>,
    /// Colour (true = light) of the cell whose top-left corner is `rows[0][0]`.
    pub(super) light00: bool,
}

pub(super) struct Grower<'c> {
    pub(super) g: &'c Plane,
    pub(super) idx: Index<'c>,
    pub(super) max_side: usize,
}

impl Grower<'_> {
    pub(super) fn pos(&self, i: usize) -> [f64; 2] {
        self.idx.cands.get(i).map_or([f64::NAN; 2], |c| c.pos)
    }

    /// Position of grid corner `(i, j)`, extrapolated linearly by whole steps outside the grid.
    fn grid_pos(&self, rows: &[Vec<usize>], i: isize, j: isize) -> [f64; 2] {
        let (w, h) = (rows.first().map_or(0, Vec::len), rows.len());
        let axis = |k: isize, n: usize| -> (usize, usize, f64) {
            let last = n.saturating_sub(1) as isize;
            if k < 0 {
                (0, 1, -k as f64)
            } else if k > last {
                (n.saturating_sub(1), n.saturating_sub(2), (k - last) as f64)
            } else {
                (k as usize, k as usize, 0.0)
            }
        };
        let (ia, ib, ti) = axis(i, w);
        let (ja, jb, tj) = axis(j, h);
        let p = |ii: usize, jj: usize| {
            rows.get(jj)
                .and_then(|r| r.get(ii))
                .map_or([f64::NAN; 2], |c| self.pos(*c))
        };
        // Linear extrapolation p_a + t (p_a − p_b) along each axis.
        let along_i = |jj: usize| {
            let (a, b) = (p(ia, jj), p(ib, jj));
            [a[0] + ti * (a[0] - b[0]), a[1] + ti * (a[1] - b[1])]
        };
        let (a, b) = (along_i(ja), along_i(jb));
        [a[0] + tj * (a[0] - b[0]), a[1] + tj * (a[1] - b[1])]
    }

    /// Whether grid corner `(i, j)` is an inner corner of the board: the four squares around
    /// it (centres from the grid, extrapolated past its edge) alternate in colour as
    /// `light00` says, every light one brighter than every dark one by a clear margin. A
    /// junction on the board's printed border fails this: the squares beyond it are margin.
    fn corner_ok(&self, rows: &[Vec<usize>], light00: bool, i: usize, j: usize) -> bool {
        let (ii, jj) = (i as isize, j as isize);
        let Some(&c) = rows.get(j).and_then(|r| r.get(i)) else {
            return false;
        };
        let amp = self.idx.cands.get(c).map_or(0.0, |k| k.amp);
        let (mut lo_light, mut hi_dark) = (f64::MAX, f64::MIN);
        for (di, dj) in [(-1_isize, -1_isize), (1, -1), (-1, 1), (1, 1)] {
            let q = [
                self.grid_pos(rows, ii, jj),
                self.grid_pos(rows, ii + di, jj),
                self.grid_pos(rows, ii, jj + dj),
                self.grid_pos(rows, ii + di, jj + dj),
            ];
            let centre = [
                q.iter().map(|p| p[0]).sum::<f64>() / 4.0,
                q.iter().map(|p| p[1]).sum::<f64>() / 4.0,
            ];
            if !centre[0].is_finite() || !centre[1].is_finite() {
                return false;
            }
            // Mean over the square's middle: its centre (half the weight) and four points 30 % of
            // the way to its corners, clear of the edges' blur.
            let level = q
                .iter()
                .map(|p| {
                    self.g.sample(
                        centre[0] + 0.3 * (p[0] - centre[0]),
                        centre[1] + 0.3 * (p[1] - centre[1]),
                    )
                })
                .sum::<f64>()
                / 8.0
                + 0.5 * self.g.sample(centre[0], centre[1]);
            let (ci, cj) = (ii + di.min(0), jj + dj.min(0));
            if light00 ^ ((ci + cj).rem_euclid(2) == 1) {
                lo_light = lo_light.min(level);
            } else {
                hi_dark = hi_dark.max(level);
            }
        }
        lo_light - hi_dark > (MIN_CELL_CONTRAST * amp).max(MIN_AMPLITUDE)
    }

    /// Whether candidate `c` has an edge pointing at `to`.
    fn has_edge_towards(&self, c: usize, to: [f64; 2]) -> bool {
        let p = self.pos(c);
        let theta = (to[1] - p[1]).atan2(to[0] - p[0]);
        self.idx.cands.get(c).is_some_and(|k| {
            k.dirs
                .iter()
                .any(|a| angle_diff(*a, theta) < EDGE_TOLERANCE_DEG.to_radians())
        })
    }

    /// The nearest candidate along direction `theta` whose own edges include the way back.
    fn along(&self, from: usize, theta: f64) -> Option<usize> {
        let p = self.pos(from);
        let tol = 20f64.to_radians();
        // A neighbouring corner of the board has about the same contrast; this skips noise
        // junctions inside the squares.
        let min_amp = NEIGHBOUR_MIN_AMP_RATIO * self.idx.cands.get(from).map_or(0.0, |c| c.amp);
        self.idx
            .cands
            .iter()
            .enumerate()
            .filter(|(i, c)| {
                let d = sub(c.pos, p);
                let r = norm(d);
                *i != from
                    && c.amp > min_amp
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

    pub(super) fn seed(&self, c: usize) -> Option<Grid> {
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
            let rows = vec![vec![c, a], vec![b, d]];
            let sides_ok = self.has_edge_towards(d, pa)
                && self.has_edge_towards(d, pb)
                && self.has_edge_towards(a, pc)
                && self.has_edge_towards(b, pc);
            if !sides_ok || !(0..4).all(|k| self.corner_ok(&rows, light, k % 2, k / 2)) {
                continue;
            }
            return Some(Grid {
                rows,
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
            let step = norm(sub(self.pos(f), p1)) / norm(sub(p1, p0));
            let straight = step > STEP_RATIO.0 && step < STEP_RATIO.1;
            if !(straight && self.has_edge_towards(f, p1)) {
                return false;
            }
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
        let mut rows = grid.rows.clone();
        for (row, n) in rows.iter_mut().zip(new) {
            row.push(n);
        }
        let h = rows.len();
        if !(0..h).all(|j| {
            self.corner_ok(&rows, grid.light00, w, j)
                && self.corner_ok(&rows, grid.light00, w - 1, j)
        }) {
            return false;
        }
        grid.rows = rows;
        true
    }
}

pub(super) fn transpose(grid: &mut Grid) {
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
pub(super) fn grow(gr: &Grower<'_>, mut grid: Grid) -> Grid {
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
