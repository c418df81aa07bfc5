//! `deskrange calibrate intrinsics --stream/--mjpeg/--replay`: views of a chessboard taken from a
//! live source by themselves, as ROS `camera_calibration` takes them: a view is kept when the
//! board is found whole, has held still since the previous frame, and differs enough from every
//! view kept so far in where it sits, how large it is and how it is tilted.

use std::time::{Duration, Instant};

use anyhow::{Result, bail};

use crate::calib::chessboard::{GrayView, find_chessboard};
use crate::live::LiveInput;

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
fn mean_motion_px(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    if a.len() != b.len() || a.is_empty() {
        return f64::INFINITY;
    }
    a.iter()
        .zip(b)
        .map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1]))
        .sum::<f64>()
        / a.len() as f64
}

fn distance(p: &[f64; 4], q: &[f64; 4]) -> f64 {
    p.iter()
        .zip(q)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// The views taken from a live source.
#[derive(Debug, Default)]
pub struct LiveViews {
    /// Each kept view's corners.
    pub views: Vec<Vec<[f64; 2]>>,
    /// Their names (`view 3 (frame 212)`).
    pub names: Vec<String>,
    /// The frame size.
    pub size: Option<[u32; 2]>,
}

/// Take `wanted` views from `input` (or as many as came within `timeout`), showing progress.
///
/// # Errors
/// The source cannot be opened, or it changes frame size.
pub fn capture(
    input: &LiveInput,
    [cols, rows]: [usize; 2],
    wanted: usize,
    min_change: f64,
    timeout: Duration,
) -> Result<LiveViews> {
    let live = input.open()?;
    eprintln!(
        "taking {wanted} views of the {cols}x{rows} board from {input}: hold it still in a new place, size or tilt each time"
    );
    let bar = super::progress_bar(wanted as u64, "views taken");
    let started = Instant::now();
    let mut out = LiveViews::default();
    let mut kept: Vec<[f64; 4]> = Vec::new();
    let mut previous: Option<Vec<[f64; 2]>> = None;
    while out.views.len() < wanted && started.elapsed() < timeout {
        let Some(frame) = live.wait(Duration::from_millis(200)) else {
            continue;
        };
        let f = &frame.frame;
        let wh = [f.width_px, f.height_px];
        if let Some(first) = out.size
            && first != wh
        {
            live.stop();
            bail!(
                "frame {} is {}×{} px, the first {}×{}: the camera changed mode",
                frame.seq,
                wh[0],
                wh[1],
                first[0],
                first[1]
            );
        }
        out.size = Some(wh);
        let gray = f.gray();
        let Ok(view) = GrayView::new(wh[0] as usize, wh[1] as usize, &gray) else {
            continue;
        };
        let Ok(corners) = find_chessboard(view, cols, rows) else {
            previous = None;
            continue;
        };
        let still = previous
            .as_ref()
            .is_some_and(|p| mean_motion_px(p, &corners) < STILL_PX);
        let params = view_params(&corners, cols, rows, wh);
        let new = kept.iter().all(|k| distance(k, &params) >= min_change);
        if still && new {
            kept.push(params);
            out.names.push(format!(
                "view {} (frame {})",
                out.views.len() + 1,
                frame.seq
            ));
            out.views.push(corners.clone());
            bar.set_position(out.views.len() as u64);
            bar.suspend(|| {
                eprintln!(
                    "view {} taken at frame {}: x {:.2}, y {:.2}, size {:.2}, skew {:.2}",
                    out.views.len(),
                    frame.seq,
                    params[0],
                    params[1],
                    params[2],
                    params[3]
                );
            });
        }
        previous = Some(corners);
    }
    live.stop();
    bar.finish_and_clear();
    if out.views.len() < wanted {
        eprintln!(
            "{} of {wanted} views taken in {:.0} s",
            out.views.len(),
            timeout.as_secs_f64()
        );
    }
    Ok(out)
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
