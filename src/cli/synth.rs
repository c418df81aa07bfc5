//! `deskrange synth`: render a synthetic workspace.

use std::fs;
use std::path::PathBuf;

use anyhow::{Context as _, Result, bail};
use clap::Args;

use super::progress_bar;
use crate::synth::{self, Noise, Scene};

/// `deskrange synth`.
#[derive(Debug, Args)]
pub struct SynthArgs {
    /// The scene (TOML, `deskrange/scene@1`); the embedded demo scene when absent.
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Output folder (created); a scene with `[[view]]`s writes one sub-folder per camera.
    #[arg(long)]
    pub out: PathBuf,
    /// Write `support` hints into the detections.
    #[arg(long)]
    pub hints: bool,
    /// σ of the marker clicks, pixels.
    #[arg(long, default_value_t = 0.0)]
    pub click_noise_px: f64,
    /// σ of each box edge, pixels.
    #[arg(long, default_value_t = 0.0)]
    pub box_noise_px: f64,
    /// Seed of the noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Skip the PNG frames.
    #[arg(long)]
    pub no_images: bool,
}

/// `deskrange synth`.
pub(super) fn run(args: &SynthArgs) -> Result<()> {
    let scene = match &args.scene {
        Some(path) => Scene::from_toml_str(
            &fs::read_to_string(path)
                .with_context(|| format!("reading scene {}", path.display()))?,
        )
        .with_context(|| format!("scene {}", path.display()))?,
        None => Scene::demo()?,
    };
    for (name, v) in [
        ("--click-noise-px", args.click_noise_px),
        ("--box-noise-px", args.box_noise_px),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            bail!("{name} must be a finite number >= 0, got {v}");
        }
    }
    let noise = Noise {
        click_px: args.click_noise_px,
        box_px: args.box_noise_px,
        seed: args.seed,
    };
    let views = scene.views.len().max(1);
    let frames = scene.frame_count();
    let bar = progress_bar((frames * views) as u64, "rendering");
    let out = synth::views::write_views(
        &scene,
        &noise,
        args.hints,
        !args.no_images,
        &args.out,
        |view, done, _| {
            bar.set_position((view * frames + done) as u64);
        },
    )?;
    bar.finish_and_clear();
    for (name, synth) in &out {
        eprintln!(
            "wrote {} frames, {} detections to {}",
            synth.frames.len(),
            synth.truth.len(),
            args.out.join(name).display()
        );
    }
    Ok(())
}
