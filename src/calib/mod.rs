//! Setting a cell up from nothing: the camera's intrinsics from views of a chessboard
//! ([`chessboard`] finds the corners, [`intrinsics`] runs Zhang's initialisation and
//! Levenberg–Marquardt). (The table from a printed AprilTag is `[tag]` in the profile, fed with
//! the corners of any AprilTag detector.)
//!
//! Pure image processing and linear algebra (nalgebra): the CLI (`deskrange calibrate`) and the
//! app feed them decoded frames and write what they find into the profile.

pub mod chessboard;
pub mod intrinsics;
