//! `--rerun` and `--rerun-images`, shared by `gui`, `solve`, `detect` and `live`.

use anyhow::Result;
use clap::Args;

use crate::rerun_log::{ImageMode, RerunLogger, RerunTarget};

/// `--rerun` and `--rerun-images`, shared by `gui`, `solve`, `detect` and `live`.
#[derive(Debug, Args, Default, Clone)]
pub struct RerunArgs {
    /// Log to Rerun: `spawn` (start the `rerun` viewer from `pip install rerun-sdk==0.36.3`),
    /// `connect` or `connect=URL` (a running viewer, default rerun+http://127.0.0.1:9876/proxy),
    /// or `save=PATH.rrd`.
    #[arg(long, value_name = "spawn|connect[=URL]|save=PATH")]
    pub rerun: Option<RerunTarget>,
    /// How frames go to Rerun.
    #[arg(long, value_enum, default_value = "jpeg")]
    pub rerun_images: ImageMode,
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
        let logger = if live {
            RerunLogger::start_live(target, self.rerun_images)?
        } else {
            RerunLogger::start(target, self.rerun_images)?
        };
        eprintln!("logging to Rerun: {target}");
        Ok(Some(logger))
    }
}
