//! Setting a cell up from nothing: the camera's intrinsics from views of a chessboard
//! ([`chessboard`] finds the corners, [`intrinsics`] runs Zhang's initialisation and
//! Levenberg–Marquardt); the table from a printed AprilTag ([`apriltag`] finds it, its corners
//! go to `[tag]` in the profile).
//!
//! Pure image processing and linear algebra (nalgebra): the CLI (`deskrange calibrate`) and the
//! app feed them decoded frames and write what they find into the profile.

pub mod apriltag;
#[cfg(feature = "cli")]
pub mod bag;
pub mod chessboard;
pub mod intrinsics;
pub mod views;

use crate::solver::profile::{CameraCalibrationSection, CameraSection};

/// The profile's `[camera]` and `[camera.calibration]` from a fit over `views` views of `board`
/// in `[width, height]` px images (what `calibrate intrinsics` and the app's *Calibrate camera*
/// write).
pub fn camera_section(
    fit: &intrinsics::IntrinsicsFit,
    board: &intrinsics::Board,
    [width_px, height_px]: [u32; 2],
    views: usize,
) -> CameraSection {
    let s = &fit.sigma;
    CameraSection {
        width_px,
        height_px,
        fx_px: fit.fx_px,
        fy_px: fit.fy_px,
        cx_px: fit.cx_px,
        cy_px: fit.cy_px,
        distortion: Some(fit.distortion.to_vec()),
        calibration: Some(CameraCalibrationSection {
            rms_px: fit.rms_px,
            views: u32::try_from(views).unwrap_or(u32::MAX),
            board: format!("chessboard {}x{}", board.cols, board.rows),
            square_m: board.square_m,
            sigma_px: Some([s.fx_px, s.fy_px, s.cx_px, s.cy_px]),
            sigma_distortion: Some(s.distortion),
        }),
        frame_id: None,
    }
}

/// A board's inner corners typed as `COLSxROWS` (`9x6`), each at least 2.
///
/// # Errors
/// What was expected, with the text.
pub fn parse_board(text: &str) -> Result<[usize; 2], String> {
    let (c, r) = text
        .split_once(['x', 'X', '×'])
        .ok_or_else(|| format!("\"{text}\": give the inner corners as COLSxROWS, e.g. 9x6"))?;
    let n = |s: &str| s.trim().parse::<usize>().ok().filter(|v| *v >= 2);
    match (n(c), n(r)) {
        (Some(c), Some(r)) => Ok([c, r]),
        _ => Err(format!(
            "\"{text}\": both counts must be whole numbers ≥ 2 (inner corners, e.g. 9x6)"
        )),
    }
}
