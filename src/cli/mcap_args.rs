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
    /// Also record each frame's image as `sensor_msgs/msg/CompressedImage` (JPEG) on
    /// `/<cell>/image_raw/compressed` (`detect` and `live`: the commands that read frames).
    #[arg(long, requires = "mcap")]
    pub mcap_images: bool,
    /// The cell's name: the topics are `/<cell>/…`.
    #[arg(long, default_value = "deskrange")]
    pub cell: String,
}

impl McapArgs {
    /// `--mcap-images` refused for a command that has no frames (`solve` reads detections only).
    ///
    /// # Errors
    /// `--mcap-images` given to `command`.
    pub fn refuse_images(&self, command: &str) -> Result<()> {
        if self.mcap_images {
            anyhow::bail!(
                "--mcap-images: `{command}` reads detections, not frames, so it has no images to record (use `detect` or `live`)"
            );
        }
        Ok(())
    }

    /// The recording, when `--mcap` was given; `geometry` (from the profile) gives the positions'
    /// covariance, `camera_info` and `/tf_static`. `live`: a chunk finished at least every second.
    ///
    /// # Errors
    /// The file cannot be created.
    pub fn start(&self, geometry: Option<CellGeometry>, live: bool) -> Result<Option<McapSink>> {
        let Some(path) = &self.mcap else {
            return Ok(None);
        };
        let sink = McapSink::create(path, &self.cell, geometry, live, self.mcap_images)?;
        eprintln!("recording MCAP to {}", path.display());
        Ok(Some(sink))
    }
}
