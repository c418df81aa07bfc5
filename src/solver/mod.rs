//! The pure geometry core of deskrange.
//!
//! Everything here takes plain data and returns plain data or a typed error: no UI, no Rerun, no
//! threads, no files. Frames, units and formulas follow `docs/geometry.md` (the project's copy of
//! the file contract) and the seed paper's Sect. 3:
//!
//! - [`camera`]: the pinhole camera with OpenCV Brown–Conrady distortion and its iterative inverse.
//! - [`profile`]: the calibration profile (`deskrange/profile@1`) as read from and written to TOML.
//!   Its types depend on nothing else here.
//! - [`transform`]: rigid transforms and the file contract's default World frame.
//! - [`validate`]: the rules of each profile section, each refusal naming its field.
//! - [`calibration`]: Profile → Calibration (`Profile::validate`): a validated profile with every
//!   derived quantity precomputed, Eq. 13 (L from L′) among them.
//! - [`plane`]: the formulas on a calibration: a box measured in the undistorted image, Eq. 7
//!   (on-desk distance) or the table plane, Eq. 11 corrected (in-air distance), Eq. 12 (pixel → 3D).
//! - [`uncertainty`]: the first-order σ of each distance.
//! - [`sheet`]: the table plane from K and a sheet's four corners (homography + Levenberg–Marquardt),
//!   the tilt/roll estimate from the marker, and the marker-against-plane health check.
//! - [`paper`]: the named paper sizes for sheet calibration and the parser of a typed size.
//! - [`health`]: the health check of a calibration (the marker against the typed θ, φ, and the
//!   estimate from the marker).
//! - [`smooth`]: a constant-velocity Kalman filter per track in the World frame (`--smooth`), and
//!   [`motion_end`]: where and when a moving object's current reach will end (minimum jerk).
//! - [`hand_size`]: a hand's distance from its landmarks (the model's metric hand against its
//!   image), with no desk reference.
//! - [`handover`]: which tracked object each hand holds, the hand's grasp point in 3D, and when a
//!   held object is ready to be handed over to the robot.
//! - [`robot`]: touch-point registration — the rigid `robot_from_world` (Kabsch, no scale) from
//!   points known in the World frame and touched by the robot, with each point's residual.
//! - [`triangulate`]: a point seen by two or more calibrated cameras (DLT, then refined by
//!   reprojection error), the two-view truth of `deskrange eval multiview`.
//! - [`track`]: the per-track desk/air state and the stateful [`track::Solver`] that turns one
//!   detection box into one result.

pub mod calibration;
pub mod camera;
pub mod error;
pub mod hand_eye;
pub mod hand_size;
pub mod handover;
pub mod health;
pub mod motion_end;
pub mod paper;
pub mod plane;
pub mod profile;
pub mod robot;
pub mod sheet;
pub mod smooth;
pub mod tags;
pub mod track;
pub mod transform;
pub mod triangulate;
pub mod uncertainty;
pub mod validate;
pub mod vec3;

pub use calibration::Calibration;
pub use camera::{Distortion, Intrinsics, UndistortedPixel};
pub use error::{DetectionError, ProfileError};
pub use profile::{DistanceModel, PROFILE_SCHEMA, Profile};
pub use track::{Detection, Solution, Solver, Support};
