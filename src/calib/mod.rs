//! Setting a cell up from nothing: the camera's intrinsics from views of a chessboard
//! ([`chessboard`] finds the corners, [`intrinsics`] runs Zhang's initialisation and
//! Levenberg–Marquardt); the table from a printed AprilTag ([`apriltag`] finds it, its corners
//! go to `[tag]` in the profile).
//!
//! Pure image processing and linear algebra (nalgebra): the CLI (`deskrange calibrate`) and the
//! app feed them decoded frames and write what they find into the profile.

pub mod apriltag;
pub mod chessboard;
pub mod intrinsics;
