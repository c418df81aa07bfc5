//! deskrange: the 3D position of objects on and above a table from one RGB camera and a marker of
//! known width (the method of Sect. 3 of the seed paper, with its Eq. 11 erratum corrected).
//!
//! The centre is the pure [`solver`] (no UI, no I/O, no threads); around it, one module per
//! concern, each depending only inward on `solver`:
//!
//! - `detect`: detectors (YOLO ONNX, palm, workspace background model, external boxes), the
//!   false-hit filter and the tracker.
//! - `eval`: accuracy against real RGB-D frames (`deskrange eval rgbd`).
//! - `live`: live sources (MJPEG over HTTP) on their own threads, newest frame only, and results
//!   out to robots (TCP/UDP JSON lines).
//! - `formats`: detections JSONL in, results JSONL out, the streaming solve.
//! - `session`: profiles on disk, atomic writes.
//! - `intrinsics_io`: ROS camera_info / OpenCV YAML / JSON intrinsics.
//! - `synth`: the synthetic workspace generator.
//! - `cli`: the command line.
//! - `rerun_log`: everything sent to a Rerun viewer or `.rrd` file (the one module calling the SDK).
//! - `source`: frame sources behind one trait, decoded on a worker thread.
//! - `ui`: the desktop app.
//! - `error_chain`: a typed error and its causes on one line, for errors shown as text.

pub mod solver;

#[cfg(feature = "cli")]
pub mod cli;
#[cfg(feature = "cli")]
pub mod detect;
#[cfg(feature = "cli")]
pub mod error_chain;
#[cfg(feature = "cli")]
pub mod eval;
#[cfg(feature = "cli")]
pub mod formats;
#[cfg(feature = "cli")]
pub mod intrinsics_io;
#[cfg(feature = "cli")]
pub mod live;
#[cfg(feature = "cli")]
pub mod plot;
#[cfg(feature = "cli")]
pub mod rerun_log;
#[cfg(feature = "cli")]
pub mod session;
#[cfg(feature = "cli")]
pub mod source;
#[cfg(feature = "cli")]
pub mod synth;
#[cfg(feature = "gui")]
pub mod ui;
