//! `--mcap` and `--cell`, shared by `solve`, `detect` and `live`.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use crate::sinks::McapSink;
use crate::sinks::ros2::CellGeometry;

/// `--mcap PATH` and `--cell NAME`.
#[derive(Debug, Args, Clone)]
pub struct McapArgs {
    /// Record every frame as ROS 2 messages into this MCAP file: `/<cell>/detections`
    /// (Detection3DArray, one per frame, empty ones included), `/<cell>/camera_info`, `/tf_static`.
    #[arg(long)]
    pub mcap: Option<PathBuf>,
    /// The cell's name: the topics are `/<cell>/…`.
    #[arg(long, default_value = "deskrange")]
    pub cell: String,
}

impl McapArgs {
    /// The recording, when `--mcap` was given; `geometry` (from the profile) gives the positions'
    /// covariance, `camera_info` and `/tf_static`. `live`: a chunk finished at least every second.
    ///
    /// # Errors
    /// The file cannot be created.
    pub fn start(&self, geometry: Option<CellGeometry>, live: bool) -> Result<Option<McapSink>> {
        let Some(path) = &self.mcap else {
            return Ok(None);
        };
        let sink = McapSink::create(path, &self.cell, geometry, live)?;
        eprintln!("recording MCAP to {}", path.display());
        Ok(Some(sink))
    }
}
