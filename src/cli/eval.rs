//! `deskrange eval …`: accuracy against real RGB-D frames and on synthetic sweeps.

use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result, bail};
use clap::Subcommand;

use super::{progress_bar, write_text};
use crate::session;
use crate::synth::Scene;

/// `deskrange eval …`.
#[derive(Debug, Subcommand)]
pub enum EvalCommand {
    /// On-desk distance error against real RGB-D frames (`<frame>/{depth.png, camera.json}`), for
    /// the paper's method, the paper's with estimated tilt, the plane model and sheet calibration.
    Rgbd {
        /// A folder of frame folders (or of source folders of frame folders).
        dir: PathBuf,
        /// Write `report.md` and `report.json` here (created); the Markdown goes to stdout too.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Perturbation draws per frame.
        #[arg(long, default_value_t = 10)]
        draws: usize,
        /// Seed of the perturbations.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// The workspace detector on real table textures: objects cut out of real RGB-D frames by
    /// their height above the table, laid with a contact shadow on bare table of other frames
    /// (whose own image is the empty workspace); the default settings (or `--detect-settings`'
    /// `[workspace]`) against the legacy detector in the same run.
    RealTexture {
        /// A folder of frame folders (`<frame>/{color.png, depth.png, camera.json}`).
        dir: PathBuf,
        /// Scenes to build.
        #[arg(long, default_value_t = 48)]
        scenes: usize,
        /// Seed of the placements.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// A detect.toml whose `[workspace]` options are scored (default: the built-in ones).
        #[arg(long)]
        detect_settings: Option<PathBuf>,
        /// Write `real-texture.md`, `real-texture.json` and each scene's background and frame
        /// (PNG) here (created).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Every method's error on `deskrange synth` scenes against H, θ, roll, click noise and lens
    /// distortion, and the in-air method against lift height (1 px box noise).
    Synth {
        /// The base scene (default: the embedded demo).
        #[arg(long)]
        scene: Option<PathBuf>,
        /// Write `synth-report.md` and `synth-report.json` here (created).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Noise draws per point.
        #[arg(long, default_value_t = 5)]
        draws: usize,
        /// Seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
}

/// `deskrange eval …`.
pub(super) fn run(cmd: EvalCommand) -> Result<()> {
    match cmd {
        EvalCommand::Rgbd {
            dir,
            out,
            draws,
            seed,
        } => rgbd(&dir, out.as_deref(), draws, seed),
        EvalCommand::Synth {
            scene,
            out,
            draws,
            seed,
        } => synth(scene.as_deref(), out.as_deref(), draws, seed),
        EvalCommand::RealTexture {
            dir,
            scenes,
            seed,
            detect_settings,
            out,
        } => real_texture(
            &dir,
            scenes,
            seed,
            detect_settings.as_deref(),
            out.as_deref(),
        ),
    }
}

/// `deskrange eval synth`.
fn synth(scene: Option<&Path>, out: Option<&Path>, draws: usize, seed: u64) -> Result<()> {
    if draws == 0 {
        bail!("--draws must be at least 1");
    }
    let base = match scene {
        Some(p) => Scene::from_toml_str(
            &fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
        )
        .with_context(|| p.display().to_string())?,
        None => Scene::demo()?,
    };
    let bar = progress_bar(1, "sweeping");
    let report = crate::eval::eval_synth(&base, draws, seed, |done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    });
    bar.finish_and_clear();
    let md = crate::eval::synth_markdown(&report);
    if let Some(out) = out {
        fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
        session::write_atomic(&out.join("synth-report.md"), md.as_bytes())?;
        session::write_atomic(
            &out.join("synth-report.json"),
            serde_json::to_string_pretty(&report)?.as_bytes(),
        )?;
    }
    write_text(None, &md)
}

/// `deskrange eval real-texture`.
fn real_texture(
    dir: &Path,
    scenes: usize,
    seed: u64,
    detect_settings: Option<&Path>,
    out: Option<&Path>,
) -> Result<()> {
    use crate::detect::workspace::WorkspaceOptions;
    use crate::eval;
    if scenes == 0 {
        bail!("--scenes must be at least 1");
    }
    let options = match detect_settings {
        Some(p) => crate::detect::DetectSettings::load(p)?.workspace.options,
        None => WorkspaceOptions::default(),
    };
    let mut frames = Vec::new();
    for (i, f) in eval::find_frames(dir)?.iter().enumerate() {
        let name = f.strip_prefix(dir).unwrap_or(f).display().to_string();
        match eval::load_real_frame(f, &name, seed.wrapping_add(i as u64)) {
            Ok(frame) => frames.push(frame),
            Err(e) => eprintln!("skipping {name}: {e:#}"),
        }
    }
    let cutouts: usize = frames.iter().map(|f| f.cutouts.len()).sum();
    let built = eval::build_scenes(
        &frames,
        &eval::SceneOptions {
            scenes,
            seed,
            ..eval::SceneOptions::default()
        },
    );
    if built.is_empty() {
        bail!(
            "no scene could be built from {} ({cutouts} cut-outs)",
            dir.display()
        );
    }
    let figures = [
        eval::eval_real_texture(&built, &options, "this build"),
        eval::eval_real_texture(&built, &WorkspaceOptions::legacy(), "legacy"),
    ];
    let md = format!(
        "{} frames, {cutouts} cut-outs, seed {seed}\n\n{}",
        frames.len(),
        eval::real_texture_markdown(&figures)
    );
    if let Some(out) = out {
        fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
        for (i, s) in built.iter().enumerate() {
            for (what, image) in [("background", &s.background), ("frame", &s.frame)] {
                let path = out.join(format!("scene-{i:03}-{what}.png"));
                image
                    .save(&path)
                    .with_context(|| format!("writing {}", path.display()))?;
            }
        }
        session::write_atomic(&out.join("real-texture.md"), md.as_bytes())?;
        session::write_atomic(
            &out.join("real-texture.json"),
            serde_json::to_string_pretty(&figures)?.as_bytes(),
        )?;
    }
    write_text(None, &md)
}

/// `deskrange eval rgbd`.
fn rgbd(dir: &Path, out: Option<&Path>, draws: usize, seed: u64) -> Result<()> {
    use crate::eval;
    if draws == 0 {
        bail!("--draws must be at least 1");
    }
    let frames = eval::find_frames(dir)?;
    let bar = progress_bar(frames.len() as u64, "evaluating");
    let mut reports = Vec::new();
    let mut pooled: Vec<Vec<f64>> = vec![Vec::new(); eval::METHODS.len()];
    let mut plotted: Vec<Vec<[f64; 4]>> = vec![Vec::new(); eval::METHODS.len()];
    let mut size_px = [0.0f64; 2];
    let mut failed = vec![0usize; eval::METHODS.len()];
    for (i, f) in frames.iter().enumerate() {
        bar.set_position(i as u64);
        let name = f.strip_prefix(dir).unwrap_or(f).display().to_string();
        let name = if name.is_empty() {
            f.display().to_string()
        } else {
            name
        };
        match eval::eval_frame(f, &name, draws, seed.wrapping_add(i as u64)) {
            Ok((report, (errors, samples))) => {
                for (p, s) in plotted.iter_mut().zip(samples) {
                    p.extend(s);
                }
                if let Ok(text) = fs::read_to_string(f.join("camera.json"))
                    && let Ok(c) = serde_json::from_str::<eval::FrameCamera>(&text)
                {
                    size_px = [
                        size_px[0].max(f64::from(c.width_px)),
                        size_px[1].max(f64::from(c.height_px)),
                    ];
                }
                for ((p, e), (fl, m)) in pooled
                    .iter_mut()
                    .zip(errors)
                    .zip(failed.iter_mut().zip(&report.methods))
                {
                    p.extend(e);
                    *fl += m.failed;
                }
                reports.push(report);
            }
            Err(e) => bar.suspend(|| eprintln!("skipping {name}: {e:#}")),
        }
    }
    bar.finish_and_clear();
    if reports.is_empty() {
        bail!("no frame could be evaluated");
    }
    let overall = pooled
        .into_iter()
        .zip(failed)
        .zip(eval::METHODS)
        .map(|((e, f), m)| {
            let mut e = e;
            e.sort_by(f64::total_cmp);
            let pct = |q: f64| {
                e.get(((e.len().max(1) - 1) as f64 * q).round() as usize)
                    .map_or(f64::NAN, |v| 100.0 * v)
            };
            eval::MethodStats {
                method: m.to_owned(),
                median_percent: pct(0.5),
                p95_percent: pct(0.95),
                samples: e.len(),
                failed: f,
            }
        })
        .collect();
    let report = eval::Report {
        frames: reports,
        overall,
        draws,
        seed,
    };
    let mut md = eval::markdown(&report);
    if let Some(out) = out {
        fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
        md.push_str(&eval::write_plots(out, &plotted, size_px)?);
        session::write_atomic(&out.join("report.md"), md.as_bytes())?;
        session::write_atomic(
            &out.join("report.json"),
            serde_json::to_string_pretty(&report)?.as_bytes(),
        )?;
    }
    write_text(None, &md)
}
