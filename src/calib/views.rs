//! Which views of a chessboard to calibrate from, as ROS `camera_calibration` chooses them: a view
//! is taken when the board is found whole, has held still since the previous detection, and
//! differs enough from every view taken in where it sits, how large it is and how it is tilted
//! ([`view_params`]). Shared by `calibrate intrinsics --stream` and the app's *Calibrate camera*.

/// Mean corner movement between two frames under which the board counts as still, pixels.
pub const STILL_PX: f64 = 1.0;
/// Distance in (x, y, size, skew) a new view must keep from every kept one by default (ROS's 0.2).
pub const NEW_VIEW_DISTANCE: f64 = 0.2;

/// Where a board view sits, as ROS `camera_calibration` measures it, each in [0, 1]: the corners'
/// mean x and y over the image, the board's apparent size (√ of its outer quadrilateral's area
/// over the image's), and its skew (how far the angle at its first corner is from 90°).
pub fn view_params(corners: &[[f64; 2]], cols: usize, rows: usize, size: [u32; 2]) -> [f64; 4] {
    let [w, h] = size.map(f64::from);
    let n = corners.len().max(1) as f64;
    let mean_x = corners.iter().map(|c| c[0]).sum::<f64>() / n;
    let mean_y = corners.iter().map(|c| c[1]).sum::<f64>() / n;
    let at = |i: usize| corners.get(i).copied().unwrap_or([0.0, 0.0]);
    let (a, b, c, d) = (
        at(0),
        at(cols - 1),
        at(cols * rows - 1),
        at(cols * (rows - 1)),
    );
    // The shoelace area of the outer corners' quadrilateral.
    let area = 0.5
        * [(a, b), (b, c), (c, d), (d, a)]
            .iter()
            .map(|(p, q)| p[0] * q[1] - q[0] * p[1])
            .sum::<f64>()
            .abs();
    let (u, v) = ([b[0] - a[0], b[1] - a[1]], [d[0] - a[0], d[1] - a[1]]);
    let angle = (u[0] * v[1] - u[1] * v[0])
        .atan2(u[0] * v[0] + u[1] * v[1])
        .abs();
    let skew = (2.0 * (std::f64::consts::FRAC_PI_2 - angle).abs() / std::f64::consts::PI).min(1.0);
    [
        (mean_x / w).clamp(0.0, 1.0),
        (mean_y / h).clamp(0.0, 1.0),
        (area / (w * h)).sqrt().min(1.0),
        skew,
    ]
}

/// Mean distance between two corner sets of the same board, pixels (∞ when they differ in size).
pub fn mean_motion_px(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    if a.len() != b.len() || a.is_empty() {
        return f64::INFINITY;
    }
    a.iter()
        .zip(b)
        .map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1]))
        .sum::<f64>()
        / a.len() as f64
}

/// Distance between two views' (x, y, size, skew).
pub fn distance(p: &[f64; 4], q: &[f64; 4]) -> f64 {
    p.iter()
        .zip(q)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// The views taken so far and the last detection: feed it every detection, in order.
#[derive(Debug, Clone, Default)]
pub struct ViewChooser {
    /// Each taken view's (x, y, size, skew).
    pub taken: Vec<[f64; 4]>,
    previous: Option<Vec<[f64; 2]>>,
}

impl ViewChooser {
    /// A frame without the board (the next one cannot count as still).
    pub fn missed(&mut self) {
        self.previous = None;
    }

    /// A detection: `Some(params)` when it is to be taken (`still_anyway`: the image is known not
    /// to move, e.g. a paused frame). `min_change`: the distance it must keep from every view.
    pub fn offer(
        &mut self,
        corners: &[[f64; 2]],
        board: [usize; 2],
        size: [u32; 2],
        min_change: f64,
        still_anyway: bool,
    ) -> Option<[f64; 4]> {
        let still = still_anyway
            || self
                .previous
                .as_ref()
                .is_some_and(|p| mean_motion_px(p, corners) < STILL_PX);
        self.previous = Some(corners.to_vec());
        let params = view_params(corners, board[0], board[1], size);
        let new = self
            .taken
            .iter()
            .all(|k| distance(k, &params) >= min_change);
        (still && new).then(|| {
            self.taken.push(params);
            params
        })
    }

    /// Forget taken view `i` (dropped by the operator).
    pub fn drop_view(&mut self, i: usize) {
        if i < self.taken.len() {
            self.taken.remove(i);
        }
    }

    /// How much of each of (x, y, size, skew) the taken views span (max − min), as ROS's bars.
    pub fn coverage(&self) -> [f64; 4] {
        let mut out = [0.0; 4];
        for (k, o) in out.iter_mut().enumerate() {
            let vals = self.taken.iter().filter_map(|p| p.get(k).copied());
            let (lo, hi) = vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            });
            *o = if hi >= lo { hi - lo } else { 0.0 };
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `cols × rows` grid, `pitch` apart, from `origin`, its columns turned by `angle`.
    fn grid(origin: [f64; 2], pitch: f64, shear: f64) -> Vec<[f64; 2]> {
        let mut out = Vec::new();
        for r in 0..6 {
            for c in 0..9 {
                let (c, r) = (f64::from(c), f64::from(r));
                out.push([origin[0] + pitch * (c + shear * r), origin[1] + pitch * r]);
            }
        }
        out
    }

    #[test]
    fn view_params_read_place_size_and_skew() {
        let size = [640, 480];
        let centre = view_params(&grid([220.0, 190.0], 25.0, 0.0), 9, 6, size);
        // Corners' mean at (320, 252.5); 200×125 px of 640×480: size √(25000/307200).
        assert!((centre[0] - 0.5).abs() < 1e-12);
        assert!((centre[1] - 252.5 / 480.0).abs() < 1e-12);
        assert!((centre[2] - (25_000.0f64 / 307_200.0).sqrt()).abs() < 1e-12);
        assert!(centre[3].abs() < 1e-12, "a square grid has no skew");
        // Sheared by 45°: skew 0.5.
        let sheared = view_params(&grid([100.0, 100.0], 20.0, 1.0), 9, 6, size);
        assert!((sheared[3] - 0.5).abs() < 1e-9, "{}", sheared[3]);
        // Moved to a corner of the image: far from the centred view.
        let corner = view_params(&grid([10.0, 10.0], 25.0, 0.0), 9, 6, size);
        assert!(distance(&centre, &corner) > NEW_VIEW_DISTANCE);
        // Moved by a few pixels: the same view.
        let nudged = view_params(&grid([224.0, 192.0], 25.0, 0.0), 9, 6, size);
        assert!(distance(&centre, &nudged) < NEW_VIEW_DISTANCE);
        assert!(
            mean_motion_px(&grid([0.0, 0.0], 25.0, 0.0), &grid([0.5, 0.0], 25.0, 0.0)) < STILL_PX
        );
    }
}
