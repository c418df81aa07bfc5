//! Boxes associated over frames: IoU cost, optimal (Hungarian) assignment per label, and a short
//! memory so an object missed for a few frames keeps its `track_id` — the in-air distance needs
//! the same object's desk width.

use super::boxes::{BoxDetection, iou};

/// Association settings.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackerOptions {
    /// Smallest IoU between a track's last box and a detection for them to be matched.
    pub iou_min: f64,
    /// Frames a track survives without a detection.
    pub max_missed: u32,
    /// Below `iou_min`, a detection may still continue a track when its centre is within this
    /// many of the track's box diagonals of the predicted centre (fast motion, low frame rates);
    /// such matches rank after every IoU match.
    pub max_jump_diagonals: f64,
}

impl Default for TrackerOptions {
    fn default() -> Self {
        Self {
            iou_min: 0.2,
            max_missed: 15,
            max_jump_diagonals: 1.0,
        }
    }
}

#[derive(Debug, Clone)]
struct Track {
    id: u64,
    label: String,
    bbox: [f64; 4],
    /// Per-frame motion of the box edges, for the prediction over missed frames.
    velocity: [f64; 4],
    missed: u32,
}

impl Track {
    fn predicted(&self) -> [f64; 4] {
        let k = f64::from(self.missed + 1);
        let mut out = self.bbox;
        for (o, v) in out.iter_mut().zip(self.velocity) {
            *o += k * v;
        }
        out
    }
}

/// The tracker's state.
#[derive(Debug, Clone, Default)]
pub struct Tracker {
    options: TrackerOptions,
    tracks: Vec<Track>,
    next_id: u64,
}

impl Tracker {
    /// A tracker whose first track is 1.
    pub fn new(options: TrackerOptions) -> Self {
        Self {
            options,
            tracks: Vec::new(),
            next_id: 1,
        }
    }

    /// Tracks alive now (including those missed for a few frames).
    pub fn live_tracks(&self) -> usize {
        self.tracks.len()
    }

    /// Assign a `track_id` to each detection of the next frame (same order as `detections`).
    pub fn update(&mut self, detections: &[BoxDetection]) -> Vec<u64> {
        let mut ids: Vec<Option<u64>> = vec![None; detections.len()];
        let mut matched_track = vec![false; self.tracks.len()];
        let mut labels: Vec<&str> = detections.iter().map(|d| d.label.as_str()).collect();
        labels.sort_unstable();
        labels.dedup();
        for label in labels {
            let dets: Vec<usize> = (0..detections.len())
                .filter(|&i| detections.get(i).is_some_and(|d| d.label == label))
                .collect();
            let tracks: Vec<usize> = (0..self.tracks.len())
                .filter(|&t| self.tracks.get(t).is_some_and(|tr| tr.label == label))
                .collect();
            if tracks.is_empty() {
                continue;
            }
            // Cost 1 − IoU against the predicted box; pairs below the gate cost more than any
            // real match so the assignment prefers leaving them unmatched.
            let cost: Vec<Vec<f64>> = dets
                .iter()
                .map(|&d| {
                    tracks
                        .iter()
                        .map(|&t| {
                            let (Some(det), Some(tr)) = (detections.get(d), self.tracks.get(t))
                            else {
                                return 2.0;
                            };
                            let predicted = tr.predicted();
                            let overlap = iou(&det.bbox_xyxy_px, &predicted)
                                .max(iou(&det.bbox_xyxy_px, &tr.bbox));
                            if overlap >= self.options.iou_min {
                                return 1.0 - overlap;
                            }
                            let centre = |b: &[f64; 4]| [0.5 * (b[0] + b[2]), 0.5 * (b[1] + b[3])];
                            let (a, b) = (centre(&det.bbox_xyxy_px), centre(&predicted));
                            let diagonal = (tr.bbox[2] - tr.bbox[0]).hypot(tr.bbox[3] - tr.bbox[1]);
                            let jump = (a[0] - b[0]).hypot(a[1] - b[1]) / diagonal.max(1.0);
                            if jump <= self.options.max_jump_diagonals {
                                1.0 + 0.49 * jump / self.options.max_jump_diagonals.max(1e-9)
                            } else {
                                2.0
                            }
                        })
                        .collect()
                })
                .collect();
            for (row, col) in hungarian(&cost).into_iter().enumerate() {
                let (Some(col), Some(&d)) = (col, dets.get(row)) else {
                    continue;
                };
                if cost
                    .get(row)
                    .and_then(|r| r.get(col))
                    .copied()
                    .unwrap_or(2.0)
                    >= 1.5
                {
                    continue;
                }
                let Some(&t) = tracks.get(col) else { continue };
                if let (Some(track), Some(det), Some(slot), Some(m)) = (
                    self.tracks.get_mut(t),
                    detections.get(d),
                    ids.get_mut(d),
                    matched_track.get_mut(t),
                ) {
                    let steps = f64::from(track.missed + 1);
                    for ((v, new), old) in track
                        .velocity
                        .iter_mut()
                        .zip(det.bbox_xyxy_px)
                        .zip(track.bbox)
                    {
                        *v = (new - old) / steps;
                    }
                    track.bbox = det.bbox_xyxy_px;
                    track.missed = 0;
                    *slot = Some(track.id);
                    *m = true;
                }
            }
        }
        // Unmatched tracks age; unmatched detections start tracks.
        for (track, matched) in self.tracks.iter_mut().zip(&matched_track) {
            if !matched {
                track.missed += 1;
            }
        }
        let max_missed = self.options.max_missed;
        self.tracks.retain(|t| t.missed <= max_missed);
        detections
            .iter()
            .zip(ids)
            .map(|(det, id)| {
                id.unwrap_or_else(|| {
                    let id = self.next_id;
                    self.next_id += 1;
                    self.tracks.push(Track {
                        id,
                        label: det.label.clone(),
                        bbox: det.bbox_xyxy_px,
                        velocity: [0.0; 4],
                        missed: 0,
                    });
                    id
                })
            })
            .collect()
    }
}

/// Minimum-cost assignment of rows to columns (Kuhn–Munkres with potentials, O(n²m)) for a
/// rectangular matrix; returns the column of each row, `None` for rows left over when there are
/// more rows than columns.
pub fn hungarian(cost: &[Vec<f64>]) -> Vec<Option<usize>> {
    let rows = cost.len();
    let cols = cost.first().map_or(0, Vec::len);
    if rows == 0 || cols == 0 {
        return vec![None; rows];
    }
    // Work with n ≤ m by transposing when needed.
    let transpose = rows > cols;
    let (n, m) = if transpose {
        (cols, rows)
    } else {
        (rows, cols)
    };
    let at = |i: usize, j: usize| -> f64 {
        let (r, c) = if transpose { (j, i) } else { (i, j) };
        cost.get(r)
            .and_then(|row| row.get(c))
            .copied()
            .unwrap_or(f64::INFINITY)
    };
    // 1-based arrays as in the classic formulation; p[j] = row matched to column j.
    let mut u = vec![0.0; n + 1];
    let mut v = vec![0.0; m + 1];
    let mut p = vec![0usize; m + 1];
    let mut way = vec![0usize; m + 1];
    for i in 1..=n {
        if let Some(slot) = p.get_mut(0) {
            *slot = i;
        }
        let mut j0 = 0usize;
        let mut minv = vec![f64::INFINITY; m + 1];
        let mut used = vec![false; m + 1];
        loop {
            if let Some(slot) = used.get_mut(j0) {
                *slot = true;
            }
            let i0 = p.get(j0).copied().unwrap_or(0);
            let mut delta = f64::INFINITY;
            let mut j1 = 0usize;
            for j in 1..=m {
                if used.get(j).copied().unwrap_or(true) {
                    continue;
                }
                let cur = at(i0 - 1, j - 1)
                    - u.get(i0).copied().unwrap_or(0.0)
                    - v.get(j).copied().unwrap_or(0.0);
                if let (Some(mv), Some(w)) = (minv.get_mut(j), way.get_mut(j))
                    && cur < *mv
                {
                    *mv = cur;
                    *w = j0;
                }
                let mv = minv.get(j).copied().unwrap_or(f64::INFINITY);
                if mv < delta {
                    delta = mv;
                    j1 = j;
                }
            }
            if !delta.is_finite() {
                break;
            }
            for j in 0..=m {
                if used.get(j).copied().unwrap_or(false) {
                    let row = p.get(j).copied().unwrap_or(0);
                    if let Some(x) = u.get_mut(row) {
                        *x += delta;
                    }
                    if let Some(x) = v.get_mut(j) {
                        *x -= delta;
                    }
                } else if let Some(x) = minv.get_mut(j) {
                    *x -= delta;
                }
            }
            j0 = j1;
            if p.get(j0).copied().unwrap_or(0) == 0 {
                break;
            }
        }
        loop {
            let j1 = way.get(j0).copied().unwrap_or(0);
            let row = p.get(j1).copied().unwrap_or(0);
            if let Some(slot) = p.get_mut(j0) {
                *slot = row;
            }
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    // Column j (1-based) holds row p[j].
    let mut row_to_col = vec![None; n];
    for j in 1..=m {
        let i = p.get(j).copied().unwrap_or(0);
        if i > 0
            && let Some(slot) = row_to_col.get_mut(i - 1)
        {
            *slot = Some(j - 1);
        }
    }
    if transpose {
        let mut out = vec![None; rows];
        for (c, r) in row_to_col.iter().enumerate() {
            if let Some(r) = r
                && let Some(slot) = out.get_mut(*r)
            {
                *slot = Some(c);
            }
        }
        out
    } else {
        row_to_col
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute_force(cost: &[Vec<f64>]) -> f64 {
        // All permutations of columns for square matrices up to 6.
        fn go(cost: &[Vec<f64>], row: usize, used: &mut Vec<bool>) -> f64 {
            if row == cost.len() {
                return 0.0;
            }
            let mut best = f64::INFINITY;
            for c in 0..used.len() {
                if !used[c] {
                    used[c] = true;
                    best = best.min(cost[row][c] + go(cost, row + 1, used));
                    used[c] = false;
                }
            }
            best
        }
        go(cost, 0, &mut vec![false; cost[0].len()])
    }

    #[test]
    fn hungarian_is_optimal_on_random_matrices() {
        let mut seed = 7u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 33) as f64 / f64::from(1u32 << 31)
        };
        for n in 1..=6 {
            for _ in 0..20 {
                let cost: Vec<Vec<f64>> =
                    (0..n).map(|_| (0..n).map(|_| next()).collect()).collect();
                let a = hungarian(&cost);
                let total: f64 = a
                    .iter()
                    .enumerate()
                    .map(|(r, c)| cost[r][c.expect("square: every row assigned")])
                    .sum();
                assert!((total - brute_force(&cost)).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn hungarian_handles_rectangles() {
        let wide = vec![vec![5.0, 1.0, 9.0], vec![1.0, 8.0, 9.0]];
        assert_eq!(hungarian(&wide), vec![Some(1), Some(0)]);
        let tall = vec![vec![5.0], vec![1.0], vec![3.0]];
        assert_eq!(hungarian(&tall), vec![None, Some(0), None]);
        assert!(hungarian(&[]).is_empty());
    }
}
