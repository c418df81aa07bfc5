//! The outputs of the frame pipeline ([`crate::pipeline::Sink`]), one file each: the results
//! file, the robots' JSON lines, Rerun, MCAP recordings; `ros2` holds the ROS 2 message types
//! and their CDR encoding that the robot-facing outputs share.

pub mod jsonl;
pub mod mcap_file;
pub mod rerun;
pub mod robot;
pub mod ros2;

pub use jsonl::JsonlSink;
pub use mcap_file::McapSink;
pub use rerun::RerunSink;
pub use robot::RobotSink;
