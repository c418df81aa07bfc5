//! Results as JSON Lines, one line per detection (the results file of `solve`, `detect`, `live`).

use std::io::Write;
use std::sync::Arc;

use crate::pipeline::{FrameOut, Sink};
use crate::source::Frame;

/// Results as JSON Lines (one line per detection) into a file or standard output, flushed
/// after every frame so a reader following the file sees whole frames.
pub struct JsonlSink {
    writer: Box<dyn Write + Send>,
    lines: u64,
}

impl JsonlSink {
    /// Write into `writer`.
    pub fn new(writer: Box<dyn Write + Send>) -> Self {
        Self { writer, lines: 0 }
    }
}

impl Sink for JsonlSink {
    fn name(&self) -> String {
        "results file".to_owned()
    }

    fn frame(
        &mut self,
        out: &FrameOut,
        _image: Option<&Arc<Frame>>,
    ) -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
        for r in &out.results {
            serde_json::to_writer(&mut self.writer, r)?;
            self.writer.write_all(b"\n")?;
            self.lines += 1;
        }
        self.writer.flush()?;
        Ok(())
    }

    fn finish(&mut self) -> Result<Option<String>, Box<dyn std::error::Error + Send + Sync>> {
        self.writer.flush()?;
        Ok(Some(format!("{} result lines written", self.lines)))
    }
}
