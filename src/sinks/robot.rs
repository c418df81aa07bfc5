//! Results to robots as JSON lines over TCP and UDP, one line per frame.

use std::sync::Arc;

use crate::pipeline::{FrameOut, Sink};
use crate::source::Frame;

/// Results to robots: JSON lines over TCP (a server robots connect to) and UDP datagrams.
pub struct RobotSink {
    outputs: Vec<crate::live::robot::ResultOutput>,
    stats: crate::live::robot::OutputStats,
    frame_id: String,
}

impl RobotSink {
    /// Send to every output; the lines' `frame_id` is `deskrange_world`.
    pub fn new(outputs: Vec<crate::live::robot::ResultOutput>) -> Self {
        Self {
            outputs,
            stats: crate::live::robot::OutputStats::default(),
            frame_id: crate::sinks::ros2::WORLD_FRAME_ID.to_owned(),
        }
    }

    /// The lines' `frame_id`: the robot's base frame with `[robot]`
    /// ([`crate::sinks::ros2::CellGeometry::frame_id`]).
    pub fn with_frame_id(mut self, frame_id: &str) -> Self {
        frame_id.clone_into(&mut self.frame_id);
        self
    }
}

impl Sink for RobotSink {
    fn name(&self) -> String {
        "robots".to_owned()
    }

    fn frame(
        &mut self,
        out: &FrameOut,
        _image: Option<&Arc<Frame>>,
    ) -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
        let line = crate::live::robot::FrameLine::of(out, &self.frame_id);
        for o in &self.outputs {
            o.send_frame(&line, &self.stats)?;
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<Option<String>, Box<dyn std::error::Error + Send + Sync>> {
        use std::sync::atomic::Ordering;
        for o in &self.outputs {
            o.close(&self.stats);
        }
        let lost = self.stats.lost_lines.load(Ordering::Relaxed);
        Ok(Some(format!(
            "{} frame lines sent, {} slow or closed clients dropped{}",
            self.stats.lines.load(Ordering::Relaxed),
            self.stats.dropped_clients.load(Ordering::Relaxed),
            if lost > 0 {
                format!(", {lost} lines lost (the writer thread behind)")
            } else {
                String::new()
            }
        )))
    }
}
