//! `--rerun` and `--rerun-images`, shared by `gui`, `solve`, `detect` and `live`.

use anyhow::Result;
use clap::Args;

use crate::rerun_log::{
    DEFAULT_QUEUE_FRAMES, ImageMode, Layout, RerunLogger, RerunTarget, read_blueprint_file,
};

/// `--rerun` and `--rerun-images`, shared by `gui`, `solve`, `detect` and `live`.
#[derive(Debug, Args, Default, Clone)]
pub struct RerunArgs {
    /// Log to Rerun: `spawn` (start the `rerun` viewer from `pip install rerun-sdk==0.36.3`),
    /// `connect` or `connect=URL` (a running viewer, default rerun+http://127.0.0.1:9876/proxy),
    /// or `save=PATH.rrd`.
    #[arg(long, value_name = "spawn|connect[=URL]|save=PATH")]
    pub rerun: Option<RerunTarget>,
    /// How frames go to Rerun: `auto` is an H.264 video stream when FFmpeg (with libx264) is on
    /// PATH, else JPEG; `h264`, `jpeg`, `raw`, `off`.
    #[arg(long, value_enum, default_value = "auto")]
    pub rerun_images: ImageMode,
    /// The viewer layout: a blueprint saved from the Rerun viewer (`.rbl`) instead of
    /// deskrange's own (3D world, camera image, one depth plot, events).
    #[arg(long, value_name = "FILE.rbl", requires = "rerun")]
    pub rerun_blueprint: Option<std::path::PathBuf>,
}

impl RerunArgs {
    /// The logger, when `--rerun` was given.
    ///
    /// # Errors
    /// The destination cannot be opened.
    pub fn start(&self) -> Result<Option<RerunLogger>> {
        self.start_as(false)
    }

    /// [`Self::start`], for a run without an end (`live`) when `live`.
    ///
    /// # Errors
    /// The destination cannot be opened.
    pub fn start_as(&self, live: bool) -> Result<Option<RerunLogger>> {
        let Some(target) = &self.rerun else {
            return Ok(None);
        };
        let layout = match &self.rerun_blueprint {
            Some(path) => Layout::User(read_blueprint_file(path)?),
            None => Layout::Default,
        };
        let logger = if live {
            RerunLogger::start_live_with_layout(target, self.rerun_images, layout)?
        } else {
            RerunLogger::start_with_layout(
                target,
                self.rerun_images,
                DEFAULT_QUEUE_FRAMES,
                true,
                layout,
            )?
        };
        eprintln!("logging to Rerun: {target}");
        Ok(Some(logger))
    }
}
