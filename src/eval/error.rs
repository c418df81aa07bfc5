//! Why a frame could not be evaluated, or a plot not written: one variant per reason, naming the
//! folder and the file.

use std::path::PathBuf;

/// An evaluation error. Each message names the folder or file and ends with the cause and the
/// causes under it, joined by `": "` (the way `anyhow` prints a chain with `{:#}`), so that
/// printing it once says everything.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A folder of frames could not be listed.
    #[error("reading {}: {}", .dir.display(), causes(.cause))]
    ListDir {
        /// The folder.
        dir: PathBuf,
        /// What the file system said.
        cause: std::io::Error,
    },
    /// No frame folder (one holding `depth.png` and `camera.json`) under the folder.
    #[error("{}: no frame folders with depth.png and camera.json", .dir.display())]
    NoFrames {
        /// The folder.
        dir: PathBuf,
    },
    /// A frame's file could not be read.
    #[error("reading {}/{file}: {}", .dir.display(), causes(.cause))]
    Read {
        /// The frame's folder.
        dir: PathBuf,
        /// The file in it.
        file: &'static str,
        /// What the file system said.
        cause: std::io::Error,
    },
    /// A frame's `camera.json` is not the expected JSON.
    #[error("{}/camera.json: {}", .dir.display(), causes(.cause))]
    Camera {
        /// The frame's folder.
        dir: PathBuf,
        /// What the JSON parser said (it names the field, line and column).
        cause: serde_json::Error,
    },
    /// A frame's `depth.png` could not be read or decoded.
    #[error("reading {}/depth.png: {}", .dir.display(), causes(.cause))]
    Depth {
        /// The frame's folder.
        dir: PathBuf,
        /// What the image decoder said.
        cause: image::ImageError,
    },
    /// A frame's `color.png` could not be read or decoded.
    #[error("reading {}/color.png: {}", .dir.display(), causes(.cause))]
    Color {
        /// The frame's folder.
        dir: PathBuf,
        /// What the image decoder said.
        cause: image::ImageError,
    },
    /// `depth.png` and `camera.json` disagree on the image size.
    #[error(
        "{}: depth.png is {}×{}, camera.json says {}×{}",
        .dir.display(), .depth_px[0], .depth_px[1], .camera_px[0], .camera_px[1]
    )]
    SizeMismatch {
        /// The frame's folder.
        dir: PathBuf,
        /// `depth.png`'s width and height, pixels.
        depth_px: [u32; 2],
        /// `camera.json`'s `width_px` and `height_px`.
        camera_px: [u32; 2],
    },
    /// No flat surface large enough for a table in the depth.
    #[error("{}: no table plane in the depth", .dir.display())]
    NoTable {
        /// The frame's folder.
        dir: PathBuf,
    },
    /// No table in the lower middle of the image to put the virtual marker on.
    #[error(
        "{}: no table in the lower middle of the image for the virtual marker",
        .dir.display()
    )]
    NoMarkerSpot {
        /// The frame's folder.
        dir: PathBuf,
    },
    /// The virtual marker's ends fall outside the image.
    #[error("{}: the virtual marker falls outside the image", .dir.display())]
    MarkerOutside {
        /// The frame's folder.
        dir: PathBuf,
    },
    /// A plot could not be drawn or encoded as PNG.
    #[error("drawing {file}: {}", causes(.cause))]
    DrawPlot {
        /// The plot's file name.
        file: &'static str,
        /// What the plotting said.
        cause: crate::plot::PlotError,
    },
    /// A plot could not be written (the cause names the file: the temporary file or the rename).
    #[error("{}", causes(.cause.as_ref()))]
    WritePlot {
        /// The plot's path.
        path: PathBuf,
        /// The atomic write's error.
        cause: Box<dyn std::error::Error + Send + Sync>,
    },
}

/// `error` and each of its sources, joined by `": "`.
fn causes(error: &(dyn std::error::Error + 'static)) -> String {
    let mut out = error.to_string();
    let mut next = error.source();
    while let Some(e) = next {
        out.push_str(": ");
        out.push_str(&e.to_string());
        next = e.source();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_the_file_and_carry_the_causes() {
        let e = EvalError::Read {
            dir: PathBuf::from("frames/000000"),
            file: "camera.json",
            cause: std::io::Error::new(std::io::ErrorKind::NotFound, "gone"),
        };
        assert_eq!(e.to_string(), "reading frames/000000/camera.json: gone");
        let nested: anyhow::Error =
            anyhow::anyhow!("disk full").context("writing plots/error_vs_row.png");
        let e = EvalError::WritePlot {
            path: PathBuf::from("plots/error_vs_row.png"),
            cause: nested.into(),
        };
        assert_eq!(
            e.to_string(),
            "writing plots/error_vs_row.png: disk full",
            "as anyhow printed it with {{:#}}"
        );
    }
}
