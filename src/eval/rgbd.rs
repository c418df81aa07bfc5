//! The table in an RGB-D frame: the dominant planes of the sensor's points (RANSAC, then
//! least-squares refits), and of each the largest connected surface less its border.

use crate::solver::vec3::{V3, add, cross, dot, scale, sub, unit};
use crate::synth::rng::Rng;

/// Smallest-eigenvalue eigenvector of a symmetric 3×3 matrix (Jacobi rotations).
#[allow(clippy::indexing_slicing, clippy::needless_range_loop)]
fn smallest_eigenvector(mut a: [[f64; 3]; 3]) -> V3 {
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _ in 0..50 {
        let (mut p, mut q, mut big) = (0, 1, 0.0);
        for i in 0..3 {
            for j in i + 1..3 {
                if a[i][j].abs() > big {
                    big = a[i][j].abs();
                    p = i;
                    q = j;
                }
            }
        }
        if big < 1e-18 {
            break;
        }
        let theta = 0.5 * (2.0 * a[p][q]).atan2(a[q][q] - a[p][p]);
        let (s, c) = theta.sin_cos();
        for k in 0..3 {
            let (akp, akq) = (a[k][p], a[k][q]);
            a[k][p] = c * akp - s * akq;
            a[k][q] = s * akp + c * akq;
        }
        for k in 0..3 {
            let (apk, aqk) = (a[p][k], a[q][k]);
            a[p][k] = c * apk - s * aqk;
            a[q][k] = s * apk + c * aqk;
        }
        for row in &mut v {
            let (vkp, vkq) = (row[p], row[q]);
            row[p] = c * vkp - s * vkq;
            row[q] = s * vkp + c * vkq;
        }
    }
    let i = (0..3)
        .min_by(|&x, &y| a[x][x].total_cmp(&a[y][y]))
        .unwrap_or(0);
    [v[0][i], v[1][i], v[2][i]]
}

/// A plane `n·X + h = 0` with `n` pointing at the camera (so `h > 0` is the camera's height).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// Upward unit normal, camera coordinates.
    pub normal: V3,
    /// H, metres.
    pub height_m: f64,
}

fn refit(points: &[V3]) -> Option<Plane> {
    let n = points.len() as f64;
    if points.len() < 3 {
        return None;
    }
    let c = scale(points.iter().fold([0.0; 3], |s, p| add(s, *p)), 1.0 / n);
    let mut cov = [[0.0; 3]; 3];
    for p in points {
        let d = sub(*p, c);
        for (i, row) in cov.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v += d.get(i).copied().unwrap_or(0.0) * d.get(j).copied().unwrap_or(0.0);
            }
        }
    }
    let mut normal = unit(smallest_eigenvector(cov));
    if dot(normal, c) > 0.0 {
        normal = scale(normal, -1.0);
    }
    Some(Plane {
        normal,
        height_m: -dot(normal, c),
    })
}

/// RANSAC for the dominant plane among the points `use_point` admits (1 cm threshold), then
/// least-squares refits narrowing the band; returns the plane and the final band, metres.
fn dominant_plane(
    points: &[V3],
    use_point: &dyn Fn(usize) -> bool,
    rng: &mut Rng,
) -> Option<(Plane, f64)> {
    let candidates: Vec<usize> = (0..points.len()).filter(|&i| use_point(i)).collect();
    if candidates.len() < 100 {
        return None;
    }
    let threshold = 0.01;
    let sample: Vec<usize> = candidates
        .iter()
        .copied()
        .step_by((candidates.len() / 4000).max(1))
        .collect();
    let mut best: Option<(Plane, usize)> = None;
    for _ in 0..400 {
        let pick = |rng: &mut Rng| {
            candidates
                .get((rng.next_u64() % candidates.len() as u64) as usize)
                .and_then(|&i| points.get(i))
        };
        let (a, b, c) = (pick(rng)?, pick(rng)?, pick(rng)?);
        let n = cross(sub(*b, *a), sub(*c, *a));
        if dot(n, n) < 1e-12 {
            continue;
        }
        let mut n = unit(n);
        if dot(n, *a) > 0.0 {
            n = scale(n, -1.0);
        }
        let plane = Plane {
            normal: n,
            height_m: -dot(n, *a),
        };
        let count = sample
            .iter()
            .filter(|&&i| {
                points
                    .get(i)
                    .is_some_and(|p| (dot(plane.normal, *p) + plane.height_m).abs() < threshold)
            })
            .count();
        if best.is_none_or(|(_, c)| count > c) {
            best = Some((plane, count));
        }
    }
    let (mut plane, _) = best?;
    let mut band = threshold;
    for _ in 0..4 {
        let pts: Vec<V3> = candidates
            .iter()
            .filter_map(|&i| points.get(i).copied())
            .filter(|p| (dot(plane.normal, *p) + plane.height_m).abs() < band)
            .collect();
        plane = refit(&pts)?;
        // Narrow the band to three times the inliers' RMS (never wider than 1 cm): what is left
        // is the table, not the bottom centimetre of the objects on it.
        let rms = (pts
            .iter()
            .map(|p| (dot(plane.normal, *p) + plane.height_m).powi(2))
            .sum::<f64>()
            / pts.len().max(1) as f64)
            .sqrt();
        band = (3.0 * rms).clamp(0.002, threshold);
    }
    Some((plane, band))
}

/// The table in a depth frame: `points` are the sensor's readings on a grid of `grid_w` columns
/// (row-major `cells`, each the index of its point or `None` where the sensor had none).
///
/// The three most dominant planes are found one after another (RANSAC with a 1 cm band, then
/// refits narrowing the band to 3× the inliers' RMS, each plane's 1 cm band removed before the
/// next); each plane's surface is its [`table_region`]; the table is the plane with the largest
/// surface, refitted to it. The largest connected surface rather than the most inliers: a carpet
/// seen around a low table has more points in the table's band than the cluttered table top, but
/// in pieces.
pub fn find_table(
    points: &[V3],
    cells: &[Option<usize>],
    grid_w: usize,
    rng: &mut Rng,
) -> Option<(Plane, Vec<usize>)> {
    let mut taken = vec![false; points.len()];
    let mut best: Option<(Plane, Vec<usize>)> = None;
    for _ in 0..3 {
        let free = |i: usize| !taken.get(i).copied().unwrap_or(true);
        let Some((plane, band)) = dominant_plane(points, &free, rng) else {
            break;
        };
        let distance = |p: &V3| (dot(plane.normal, *p) + plane.height_m).abs();
        let inliers: Vec<usize> = (0..points.len())
            .filter(|&i| points.get(i).is_some_and(|p| distance(p) < band))
            .collect();
        let region = table_region(cells, grid_w, &inliers);
        if region.len() >= 100 && best.as_ref().is_none_or(|(_, r)| region.len() > r.len()) {
            let surface: Vec<V3> = region
                .iter()
                .filter_map(|&i| points.get(i).copied())
                .collect();
            if let Some(fitted) = refit(&surface) {
                best = Some((fitted, region));
            }
        }
        for (i, t) in taken.iter_mut().enumerate() {
            if points.get(i).is_some_and(|p| distance(p) < 0.01) {
                *t = true;
            }
        }
    }
    best
}

/// The table itself among a plane's inliers, on a grid of `grid_w` columns (row-major `cells`, each
/// the index of its point or `None` where the sensor had no reading): the largest 4-connected
/// region of inlier cells, less every cell with a neighbour (8-neighbourhood) outside that region.
///
/// The plane's band also takes in other surfaces at the table's height (a chair's seat behind the
/// table, a shelf) and the mixed pixels along depth edges (an object's rim, the table's own edge),
/// whose readings lie between two surfaces; neither is the table, and both would be charged to the
/// methods as error.
pub fn table_region(cells: &[Option<usize>], grid_w: usize, inliers: &[usize]) -> Vec<usize> {
    if grid_w == 0 || cells.is_empty() {
        return Vec::new();
    }
    let grid_h = cells.len() / grid_w;
    let max_point = cells.iter().flatten().max().map_or(0, |m| m + 1);
    let mut is_inlier = vec![false; max_point];
    for &i in inliers {
        if let Some(f) = is_inlier.get_mut(i) {
            *f = true;
        }
    }
    let on = |c: usize| {
        cells
            .get(c)
            .copied()
            .flatten()
            .is_some_and(|i| is_inlier.get(i).copied().unwrap_or(false))
    };
    // Label the 4-connected regions, keep the largest.
    let mut label = vec![0u32; grid_w * grid_h];
    let (mut best, mut best_size, mut next) = (0u32, 0usize, 0u32);
    let mut stack = Vec::new();
    for start in 0..grid_w * grid_h {
        if !on(start) || label.get(start).copied().unwrap_or(1) != 0 {
            continue;
        }
        next += 1;
        let mut size = 0;
        stack.push(start);
        if let Some(l) = label.get_mut(start) {
            *l = next;
        }
        while let Some(c) = stack.pop() {
            size += 1;
            let (x, y) = (c % grid_w, c / grid_w);
            let neighbours = [
                (x > 0).then(|| c - 1),
                (x + 1 < grid_w).then_some(c + 1),
                (y > 0).then(|| c - grid_w),
                (y + 1 < grid_h).then_some(c + grid_w),
            ];
            for n in neighbours.into_iter().flatten() {
                if on(n) && label.get(n).copied() == Some(0) {
                    if let Some(l) = label.get_mut(n) {
                        *l = next;
                    }
                    stack.push(n);
                }
            }
        }
        if size > best_size {
            (best, best_size) = (next, size);
        }
    }
    if best == 0 {
        return Vec::new();
    }
    let inside = |x: isize, y: isize| {
        x >= 0
            && y >= 0
            && (x as usize) < grid_w
            && (y as usize) < grid_h
            && label.get(y as usize * grid_w + x as usize).copied() == Some(best)
    };
    (0..grid_w * grid_h)
        .filter(|&c| {
            let (x, y) = ((c % grid_w) as isize, (c / grid_w) as isize);
            (-1..=1).all(|dy| (-1..=1).all(|dx| inside(x + dx, y + dy)))
        })
        .filter_map(|c| cells.get(c).copied().flatten())
        .collect()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::table_region;

    /// `rows` as a grid: `#` an inlier, `.` a reading off the plane, ` ` no reading.
    fn grid(rows: &[&str]) -> (Vec<Option<usize>>, usize, Vec<usize>) {
        let w = rows.first().map_or(0, |r| r.len());
        let (mut cells, mut inliers) = (Vec::new(), Vec::new());
        for ch in rows.iter().flat_map(|r| r.chars()) {
            match ch {
                ' ' => cells.push(None),
                c => {
                    if c == '#' {
                        inliers.push(cells.len());
                    }
                    cells.push(Some(cells.len()));
                }
            }
        }
        (cells, w, inliers)
    }

    #[test]
    fn the_largest_region_less_its_border_is_kept() {
        let (cells, w, inliers) = grid(&[
            "##.......",
            "##.######",
            "...######",
            "...######",
            "...######",
            "...###  #",
        ]);
        let mut kept = table_region(&cells, w, &inliers);
        kept.sort_unstable();
        // The 2×2 patch at the top left is another surface; of the big one, only the cells whose
        // eight neighbours are all in it remain (not the image border, not beside the hole).
        let expected: Vec<usize> = [
            (2, 4),
            (2, 5),
            (2, 6),
            (2, 7),
            (3, 4),
            (3, 5),
            (3, 6),
            (3, 7),
            (4, 4),
        ]
        .iter()
        .map(|(row, col)| row * 9 + col)
        .collect();
        assert_eq!(kept, expected);
    }

    #[test]
    fn nothing_in_nothing_out() {
        assert!(table_region(&[], 0, &[]).is_empty());
        let (cells, w, _) = grid(&["...", "..."]);
        assert!(table_region(&cells, w, &[]).is_empty());
    }
}
