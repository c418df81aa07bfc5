//! The outputs of the frame pipeline ([`crate::pipeline::Sink`]), one file each: the results
//! file, the robots' JSON lines, Rerun, MCAP recordings, Foxglove's WebSocket (`foxglove_sink`), ROS 2 topics over Zenoh (`zenoh_sink`,
//! as rmw_zenoh publishes them: `rmw_zenoh` key expressions and tokens, `type_hash` RIHS01
//! hashes, `zenoh_pub` the session; `jpeg_worker` frames encoded off the pipeline's thread); `ros2` holds the ROS 2 message types and their CDR encoding
//! that the robot-facing outputs share.

pub mod foxglove_sink;
pub mod jpeg_worker;
pub mod jsonl;
pub mod mcap_file;
pub mod rerun;
pub mod rmw_zenoh;
pub mod robot;
pub mod ros2;
pub mod type_hash;
pub mod zenoh_pub;
pub mod zenoh_sink;

pub use foxglove_sink::FoxgloveSink;
pub use jsonl::JsonlSink;
pub use mcap_file::McapSink;
pub use rerun::RerunSink;
pub use robot::RobotSink;
pub use zenoh_sink::ZenohSink;
