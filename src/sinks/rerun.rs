//! Every frame into Rerun (through [`crate::rerun_log`], the one module that calls the SDK).

use std::sync::Arc;

use crate::pipeline::{FrameOut, Sink};
use crate::source::Frame;

/// Every frame into a Rerun recording or viewer, on the logger's own thread.
pub struct RerunSink {
    logger: Option<crate::rerun_log::RerunLogger>,
    /// Live: never wait for the logger (a full queue drops the frame, counted); offline: wait.
    live: bool,
}

impl RerunSink {
    /// Log through `logger`; `live` drops frames rather than wait.
    pub fn new(logger: crate::rerun_log::RerunLogger, live: bool) -> Self {
        Self {
            logger: Some(logger),
            live,
        }
    }

    /// The logger, to change the scene (a new profile).
    pub fn logger(&self) -> Option<&crate::rerun_log::RerunLogger> {
        self.logger.as_ref()
    }
}

impl Sink for RerunSink {
    fn name(&self) -> String {
        "rerun".to_owned()
    }

    fn frame(
        &mut self,
        out: &FrameOut,
        image: Option<&Arc<Frame>>,
    ) -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
        let Some(logger) = &self.logger else {
            return Ok(());
        };
        let log = crate::rerun_log::FrameLog {
            frame: out.record.frame,
            time_s: out.record.time_s,
            capture_time_unix_s: out.capture_time_unix_s.or(out.record.capture_time_unix_s),
            image: image.cloned(),
            detections: out.record.detections.clone(),
            results: out.results.clone(),
        };
        if self.live {
            logger.try_log(log);
        } else {
            logger.log(log)?;
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<Option<String>, Box<dyn std::error::Error + Send + Sync>> {
        let Some(logger) = self.logger.take() else {
            return Ok(None);
        };
        let target = logger.target().clone();
        let counts = logger.finish()?;
        Ok(Some(format!(
            "Rerun ({target}): {} frames logged, {} dropped (queue full)",
            counts.logged, counts.dropped
        )))
    }
}
