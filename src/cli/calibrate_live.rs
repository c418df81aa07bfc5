//! `deskrange calibrate intrinsics --stream/--mjpeg/--replay`: views of a chessboard taken from a
//! live source by themselves, as ROS `camera_calibration` takes them: a view is kept when the
//! board is found whole, has held still since the previous frame, and differs enough from every
//! view kept so far in where it sits, how large it is and how it is tilted.

use std::time::{Duration, Instant};

use anyhow::{Result, bail};

use crate::calib::chessboard::{GrayView, find_chessboard};
use crate::calib::views::ViewChooser;
use crate::live::LiveInput;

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
    let mut chooser = ViewChooser::default();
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
            chooser.missed();
            continue;
        };
        if let Some(params) = chooser.offer(&corners, [cols, rows], wh, min_change, false) {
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
