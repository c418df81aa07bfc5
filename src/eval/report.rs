//! The reports as Markdown, and the error plots as PNG files beside them.

use std::path::Path;

use super::error::EvalError;
use super::stats::MethodStats;
use super::synth::SynthReport;
use super::{METHODS, Report};

/// A method's `median / p95` table cell, `n/a` when it never ran.
fn cell(m: &MethodStats) -> String {
    if m.samples == 0 {
        " n/a |".to_owned()
    } else {
        format!(" {:.2} / {:.2} |", m.median_percent, m.p95_percent)
    }
}

/// The Markdown table of a report.
pub fn markdown(report: &Report) -> String {
    let mut out = String::new();
    out.push_str("| frame | H m | θ° | φ° | table px | plane rms mm |");
    for m in METHODS {
        out.push_str(&format!(" {m} median / p95 % |"));
    }
    out.push('\n');
    out.push_str("|---|---|---|---|---|---|");
    for _ in METHODS {
        out.push_str("---|");
    }
    out.push('\n');
    for f in &report.frames {
        out.push_str(&format!(
            "| {} | {:.3} | {:.1} | {:.1} | {} | {:.1} |",
            f.frame, f.camera_height_m, f.tilt_deg, f.roll_deg, f.table_pixels, f.plane_rms_mm
        ));
        for m in &f.methods {
            out.push_str(&cell(m));
        }
        out.push('\n');
    }
    out.push_str("| **all frames** | | | | | |");
    for m in &report.overall {
        out.push_str(&format!(
            " **{:.2} / {:.2}** |",
            m.median_percent, m.p95_percent
        ));
    }
    out.push('\n');
    if report
        .frames
        .iter()
        .any(|f| f.methods.iter().any(|m| m.samples == 0))
    {
        out.push_str(
            "\nn/a: the method could not run on that frame in any draw (the θ estimate, which \
             takes the roll as 0 as the paper does, refuses a marker skewed by a large roll).\n",
        );
    }
    out
}

/// The three plots (signed error against image row, column and sensor depth), as PNG files in
/// `out`; returns the Markdown that shows them with a legend.
///
/// # Errors
/// [`EvalError::EncodePlot`] or [`EvalError::WritePlot`], naming the file.
pub fn write_plots(
    out: &Path,
    samples: &[Vec<[f64; 4]>],
    size_px: [f64; 2],
) -> Result<String, EvalError> {
    use crate::plot::{PALETTE, Series, scatter};
    let mut md = String::from("\n**Legend:** ");
    for (i, m) in METHODS.iter().enumerate() {
        let c = PALETTE.get(i).copied().unwrap_or([0, 0, 0]);
        md.push_str(&format!("{m}: rgb({}, {}, {}); ", c[0], c[1], c[2]));
    }
    md.push_str("signed relative depth error in per cent, clipped to ±10 % for display.\n\n");
    let max_depth = samples.iter().flatten().map(|s| s[2]).fold(0.0, f64::max);
    let axes: [(&str, &str, usize, [f64; 2]); 3] = [
        ("error_vs_row.png", "image row v (px)", 1, [0.0, size_px[1]]),
        (
            "error_vs_column.png",
            "image column u (px)",
            0,
            [0.0, size_px[0]],
        ),
        (
            "error_vs_distance.png",
            "sensor depth (m)",
            2,
            [0.0, (max_depth * 10.0).ceil() / 10.0],
        ),
    ];
    for (file, what, axis, x_range) in axes {
        let series: Vec<Series> = samples
            .iter()
            .enumerate()
            .map(|(i, v)| Series {
                rgb: PALETTE.get(i).copied().unwrap_or([0, 0, 0]),
                points: v
                    .iter()
                    .map(|s| [s.get(axis).copied().unwrap_or(0.0), 100.0 * s[3]])
                    .collect(),
            })
            .collect();
        let img = scatter(&series, x_range, [-10.0, 10.0], 900, 420);
        let mut bytes = Vec::new();
        img.write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Png,
        )
        .map_err(|cause| EvalError::EncodePlot { file, cause })?;
        let path = out.join(file);
        crate::session::write_atomic(&path, &bytes).map_err(|cause| EvalError::WritePlot {
            path,
            cause: cause.into(),
        })?;
        md.push_str(&format!(
            "![error against {what}]({file})\n\n*Error (%) against {what}.*\n\n"
        ));
    }
    Ok(md)
}

/// The Markdown of a synthetic report.
pub fn synth_markdown(r: &SynthReport) -> String {
    let mut out = String::new();
    for sweep in &r.sweeps {
        out.push_str(&format!(
            "\n**{}** (on-desk |error|, median / p95 %; n/a: the method could not run, e.g. the θ \
             estimate refuses a marker skewed by an unmodelled roll)\n\n| value |",
            sweep.parameter
        ));
        for m in METHODS {
            out.push_str(&format!(" {m} |"));
        }
        out.push_str("\n|---|");
        for _ in METHODS {
            out.push_str("---|");
        }
        out.push('\n');
        for row in &sweep.rows {
            out.push_str(&format!("| {} |", row.value));
            for m in &row.methods {
                out.push_str(&cell(m));
            }
            out.push('\n');
        }
    }
    out.push_str("\n**In the air** (corrected Eq. 11, 1 px box noise, 0.5 px clicks)\n\n| lift m | median % | p95 % | detections |\n|---|---|---|---|\n");
    for l in &r.lift {
        out.push_str(&format!(
            "| {:.2} | {:.2} | {:.2} | {} |\n",
            l.lift_m, l.median_percent, l.p95_percent, l.samples
        ));
    }
    out
}
