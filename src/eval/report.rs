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
/// `out`, each with its title, axis names and units and a legend of the methods; returns the
/// Markdown that shows them.
///
/// # Errors
/// [`EvalError::DrawPlot`] or [`EvalError::WritePlot`], naming the file.
pub fn write_plots(
    out: &Path,
    samples: &[Vec<[f64; 4]>],
    size_px: [f64; 2],
) -> Result<String, EvalError> {
    use crate::plot::{Axes, PALETTE, Series, scatter_png};
    let mut md = String::from(
        "\nSigned relative depth error of each method, in per cent, clipped to ±10 % for display \
         (points beyond lie on the border).\n\n",
    );
    let max_depth = samples.iter().flatten().map(|s| s[2]).fold(0.0, f64::max);
    let plots: [(&str, &str, &str, usize, [f64; 2]); 3] = [
        (
            "error_vs_row.png",
            "image row",
            "image row v (px)",
            1,
            [0.0, size_px[1]],
        ),
        (
            "error_vs_column.png",
            "image column",
            "image column u (px)",
            0,
            [0.0, size_px[0]],
        ),
        (
            "error_vs_distance.png",
            "sensor depth",
            "sensor depth (m)",
            2,
            [0.0, (max_depth * 10.0).ceil() / 10.0],
        ),
    ];
    for (file, against, x_label, axis, x_range) in plots {
        let series: Vec<Series> = samples
            .iter()
            .zip(METHODS)
            .enumerate()
            .map(|(i, (v, m))| Series {
                label: format!("{m} (n = {})", v.len()),
                rgb: PALETTE.get(i).copied().unwrap_or([0, 0, 0]),
                points: v
                    .iter()
                    .map(|s| [s.get(axis).copied().unwrap_or(f64::NAN), 100.0 * s[3]])
                    .collect(),
            })
            .collect();
        let axes = Axes {
            title: format!("Signed depth error against {against}"),
            x_label: x_label.to_owned(),
            y_label: "signed depth error (%), clipped to ±10".to_owned(),
            x_range,
            y_range: [-10.0, 10.0],
        };
        let bytes = scatter_png(&series, &axes, 960, 640)
            .map_err(|cause| EvalError::DrawPlot { file, cause })?;
        let path = out.join(file);
        crate::session::write_atomic(&path, &bytes).map_err(|cause| EvalError::WritePlot {
            path,
            cause: cause.into(),
        })?;
        md.push_str(&format!(
            "![signed depth error against {against}]({file})\n\n*Signed depth error (%) against \
             {x_label}.*\n\n"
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn write_plots_writes_three_labelled_pngs_and_their_markdown() {
        let dir = tempfile::tempdir().unwrap();
        // [u px, v px, sensor depth m, signed relative error] per method; the last never ran.
        let samples: Vec<Vec<[f64; 4]>> = vec![
            vec![[10.0, 400.0, 0.8, 0.01], [600.0, 300.0, 1.2, -0.2]],
            vec![[320.0, 240.0, 1.0, 0.03]],
            vec![[100.0, 450.0, 0.6, -0.005]],
            Vec::new(),
        ];
        let md = write_plots(dir.path(), &samples, [640.0, 480.0]).unwrap();
        for file in [
            "error_vs_row.png",
            "error_vs_column.png",
            "error_vs_distance.png",
        ] {
            let img = image::open(dir.path().join(file)).unwrap().to_rgb8();
            assert_eq!(img.dimensions(), (960, 640), "{file}");
            assert!(md.contains(&format!("]({file})")), "{md}");
        }
        assert!(md.contains("against sensor depth (m)"), "{md}");
    }

    #[test]
    fn write_plots_with_no_samples_still_draws() {
        let dir = tempfile::tempdir().unwrap();
        let samples = vec![Vec::new(); METHODS.len()];
        write_plots(dir.path(), &samples, [640.0, 480.0]).unwrap();
        assert!(dir.path().join("error_vs_distance.png").is_file());
    }

    #[test]
    fn a_bad_size_names_the_plot() {
        let dir = tempfile::tempdir().unwrap();
        let e = write_plots(dir.path(), &[], [f64::NAN, 480.0]).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("drawing error_vs_column.png: x_range"),
            "{e}"
        );
    }
}
