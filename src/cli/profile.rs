//! `deskrange profile …`: validate, check, calibrate from a sheet, import intrinsics, export.

use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result};
use clap::Subcommand;

use super::args::parse_pair;
use super::write_text;
use crate::intrinsics_io::{self, ExportFormat};
use crate::session;
use crate::solver::health::health_check;
use crate::solver::paper::{PaperSizeError, parse_paper_size};
use crate::solver::sheet::HEALTH_WARN_PERCENT;

/// `deskrange profile …`.
#[derive(Debug, Subcommand)]
pub enum ProfileCommand {
    /// Validate a profile and print what the solver derives from it.
    Validate {
        /// The profile.
        profile: PathBuf,
    },
    /// Put intrinsics from a ROS camera_info YAML, an OpenCV YAML or JSON into a profile.
    ImportIntrinsics {
        /// The intrinsics file.
        file: PathBuf,
        /// The profile to update (its other sections are kept).
        #[arg(long)]
        profile: PathBuf,
        /// Write the updated profile here instead of over `--profile`.
        #[arg(long)]
        output: Option<PathBuf>,
    },
    /// Calibrate the table plane from a sheet of known size lying on it: its four clicked corners
    /// (raw pixels: near-left, near-right, far-right, far-left) and the profile's intrinsics give H,
    /// θ and φ, written into `[workspace]` (with `model = "plane"`) and their σ into
    /// `[uncertainty]`.
    Sheet {
        /// The profile to update (needs `[camera]`).
        #[arg(long)]
        profile: PathBuf,
        /// The corners `u,v u,v u,v u,v` (near-left, near-right, far-right, far-left).
        #[arg(long, num_args = 4, value_parser = parse_pair)]
        corners: Vec<[f64; 2]>,
        /// Sheet size: `a4` (0.297 × 0.210 m, long edge near), `a4-portrait`, `letter`,
        /// `letter-portrait`, or `WIDTHxDEPTH` in metres (the near edge first).
        #[arg(long, default_value = "a4")]
        size: String,
        /// σ of each corner click, pixels (default: the profile's `uncertainty.click_px`, else 0.5).
        #[arg(long)]
        click_px: Option<f64>,
        /// Write the updated profile here instead of over `--profile`.
        #[arg(long)]
        output: Option<PathBuf>,
    },
    /// Estimate the tilt θ (and roll φ) from the clicked marker with K, H, W and L′, and report
    /// how far the typed θ and φ disagree with the marker (the health check).
    Check {
        /// The profile (needs `[camera]` and the marker's two ends).
        profile: PathBuf,
        /// Keep the roll at the profile's value and estimate θ alone.
        #[arg(long)]
        fixed_roll: bool,
    },
    /// Write a profile (or its intrinsics) in another format.
    Export {
        /// The profile.
        #[arg(long)]
        profile: PathBuf,
        /// The format.
        #[arg(long, value_enum)]
        format: ExportFormat,
        /// Output file; standard output when absent.
        #[arg(long)]
        output: Option<PathBuf>,
    },
}

/// `deskrange profile …`.
pub(super) fn run(cmd: ProfileCommand) -> Result<()> {
    match cmd {
        ProfileCommand::Sheet {
            profile,
            corners,
            size,
            click_px,
            output,
        } => sheet(&profile, &corners, &size, click_px, output.as_deref()),
        ProfileCommand::Check {
            profile,
            fixed_roll,
        } => check(&profile, fixed_roll),
        ProfileCommand::Validate { profile } => {
            let (_, cal) = session::load_profile(&profile)?;
            let mut out = String::new();
            let _ = writeln!(out, "{}: valid", profile.display());
            match (cal.marker(), cal.l_m()) {
                (Some(m), Some(l_m)) => {
                    let _ = writeln!(out, "  L (Eq. 13)            {l_m:.4} m");
                    let _ = writeln!(
                        out,
                        "  marker Δu_mark        {:.3} px (undistorted)",
                        m.width_px
                    );
                    let _ = writeln!(
                        out,
                        "  marker v_mark         {:.3} px (undistorted)",
                        m.bottom_v_px
                    );
                    let _ = writeln!(
                        out,
                        "  marker depth L·cos θ  {:.4} m",
                        l_m * cal.tilt_rad().cos()
                    );
                }
                _ => {
                    let _ = writeln!(
                        out,
                        "  marker                none (the plane model needs none)"
                    );
                }
            }
            let _ = match cal.intrinsics() {
                Some(k) => writeln!(
                    out,
                    "  intrinsics            {}×{} px, fx {} fy {}, distortion {:?}",
                    k.width_px,
                    k.height_px,
                    k.fx_px,
                    k.fy_px,
                    k.distortion.to_array()
                ),
                None => writeln!(
                    out,
                    "  intrinsics            none (distances only, no 3D points)"
                ),
            };
            write_text(None, &out)
        }
        ProfileCommand::ImportIntrinsics {
            file,
            profile,
            output,
        } => {
            let mut p = session::read_profile(&profile)?;
            let text = fs::read_to_string(&file)
                .with_context(|| format!("reading intrinsics {}", file.display()))?;
            let fallback = p.camera.as_ref().map(|c| (c.width_px, c.height_px));
            let (camera, format) = intrinsics_io::import_intrinsics(&text, fallback)
                .with_context(|| format!("importing intrinsics from {}", file.display()))?;
            p.set_camera(camera);
            // The profile must stay loadable with the new intrinsics (the marker is undistorted
            // with them).
            p.validate().with_context(|| {
                format!("{} with these intrinsics is refused", profile.display())
            })?;
            let target = output.as_deref().unwrap_or(&profile);
            session::save_profile(target, &p)?;
            eprintln!(
                "imported {format:?} intrinsics from {} into {}",
                file.display(),
                target.display()
            );
            Ok(())
        }
        ProfileCommand::Export {
            profile,
            format,
            output,
        } => {
            let p = session::read_profile(&profile)?;
            let text = intrinsics_io::export_profile(&p, format)
                .with_context(|| format!("exporting {}", profile.display()))?;
            write_text(output.as_deref(), &text)
        }
    }
}

/// `deskrange profile sheet`.
fn sheet(
    path: &Path,
    corners: &[[f64; 2]],
    size: &str,
    click_px: Option<f64>,
    output: Option<&Path>,
) -> Result<()> {
    use crate::solver::DistanceModel;
    let (mut profile, cal) = session::load_profile(path)?;
    let k = *cal
        .intrinsics()
        .context("sheet calibration needs [camera] intrinsics")?;
    let corners: [[f64; 2]; 4] = corners
        .try_into()
        .map_err(|_| anyhow::anyhow!("--corners: give exactly four u,v pairs"))?;
    let (width, depth) = sheet_size(size)?;
    let plane = crate::solver::sheet::plane_from_sheet(&k, corners, width, depth)
        .context("sheet calibration")?;
    let click = click_px
        .or_else(|| profile.uncertainty.map(|u| u.click_px).filter(|v| *v > 0.0))
        .unwrap_or(0.5);
    let ws = profile
        .workspace
        .as_mut()
        .context("the profile needs [workspace] (W and L′ are kept for the health check)")?;
    ws.camera_height_m = plane.camera_height_m;
    ws.camera_tilt_deg = plane.tilt_rad.to_degrees();
    ws.camera_roll_deg = Some(plane.roll_rad.to_degrees());
    ws.model = Some(DistanceModel::Plane);
    let u = profile.uncertainty.get_or_insert_with(Default::default);
    u.camera_height_m = plane.sigma_per_px[0] * click;
    u.camera_tilt_deg = plane.sigma_per_px[1].to_degrees() * click;
    u.camera_roll_deg = plane.sigma_per_px[2].to_degrees() * click;
    u.click_px = click;
    // Refuse to write what would not load.
    crate::solver::Calibration::from_profile(&profile).context("the updated profile")?;
    let target = output.unwrap_or(path);
    session::save_profile(target, &profile)?;
    eprintln!(
        "sheet {width} × {depth} m: H = {:.4} ± {:.4} m, θ = {:.3} ± {:.3}°, φ = {:.3} ± {:.3}° (corner σ {click} px); reprojection RMS {:.3} px (DLT alone {:.3} px); wrote {}",
        plane.camera_height_m,
        plane.sigma_per_px[0] * click,
        plane.tilt_rad.to_degrees(),
        plane.sigma_per_px[1].to_degrees() * click,
        plane.roll_rad.to_degrees(),
        plane.sigma_per_px[2].to_degrees() * click,
        plane.rms_px,
        plane.dlt_rms_px,
        target.display()
    );
    Ok(())
}

/// `--size`: a paper name or `WIDTHxDEPTH`, metres.
fn sheet_size(text: &str) -> Result<(f64, f64)> {
    parse_paper_size(text).map_err(|e| match e {
        PaperSizeError::Unknown { .. } => anyhow::anyhow!("--size {e}"),
        _ => anyhow::Error::new(e).context("--size"),
    })
}

/// `deskrange profile check`: the marker against the typed θ, φ, and the estimate from it.
fn check(path: &Path, fixed_roll: bool) -> Result<()> {
    let (_, cal) = session::load_profile(path)?;
    let check = health_check(&cal, fixed_roll)?;
    let (tilt, roll) = (check.tilt_rad, check.roll_rad);
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{}: typed θ = {:.3}°, φ = {:.3}°",
        path.display(),
        tilt.to_degrees(),
        roll.to_degrees()
    );
    let (Some(now), Some(percent), Some(shift)) = (
        check.residuals,
        check.distance_percent(),
        check.estimate_shift_percent(),
    ) else {
        anyhow::bail!("a marker end lies above the horizon at the typed θ, φ");
    };
    let _ = writeln!(
        out,
        "health: with the typed θ, φ the plane puts the marker at {:+.1} mm ({percent:.2} %) from L′ − X_camera, its width off by {:+.1} mm, skewed by {:+.1} mm",
        1e3 * now.distance_m,
        1e3 * now.width_m,
        1e3 * now.skew_m
    );
    match &check.estimate {
        Ok((t, r, res)) => {
            let _ = writeln!(
                out,
                "estimate: θ = {:.3}° ({:+.3}° from typed), φ = {:.3}° ({:+.3}°); residual width {:+.2} mm",
                t.to_degrees(),
                (t - tilt).to_degrees(),
                r.to_degrees(),
                (r - roll).to_degrees(),
                1e3 * res.width_m
            );
            // The implied distance change at the marker: the plane depth there, both ways.
            let _ = writeln!(
                out,
                "         using it would move distances at the marker by about {shift:+.2} %"
            );
        }
        Err(e) => {
            let _ = writeln!(out, "estimate: {e}");
        }
    }
    if check.warns() {
        let _ = writeln!(
            out,
            "WARNING: the marker and the typed tilt/roll disagree by {percent:.2} % (limit {HEALTH_WARN_PERCENT} %): re-measure θ or use the estimate"
        );
    }
    write_text(None, &out)
}
