//! Intrinsics in the formats other tools read and write: ROS `camera_info` YAML (ROS 1
//! `camera_calibration_parsers` layout and ROS 2 message dumps, `plumb_bob`), OpenCV FileStorage
//! YAML (`!!opencv-matrix`), and JSON (a deskrange profile as JSON, or its `camera` object).

use std::fmt::Write as _;

use serde_json::Value;

use crate::solver::ProfileError;
use crate::solver::profile::{CameraSection, Profile};

/// Why intrinsics could not be imported or a profile exported; `what`/`key` name the entry.
#[derive(Debug, thiserror::Error)]
pub enum IntrinsicsError {
    /// A value that is not a finite number.
    #[error("{what} must be a finite number, got {got}")]
    NotANumber {
        /// The entry (`camera_matrix.data[3]`).
        what: String,
        /// The value found, as YAML sees it.
        got: String,
    },
    /// A value that is not a list.
    #[error("{what} must be a list of numbers")]
    NotAList {
        /// The entry.
        what: String,
    },
    /// A matrix mapping without `data`.
    #[error("{what} has no data")]
    NoData {
        /// The entry.
        what: String,
    },
    /// `rows × cols` is not the number of values in `data`.
    #[error("{what} says {rows}×{cols} but holds {len} numbers")]
    MatrixSize {
        /// The entry.
        what: String,
        /// `rows`.
        rows: f64,
        /// `cols`.
        cols: f64,
        /// Values in `data`.
        len: usize,
    },
    /// A value that is neither a list nor a `{rows, cols, data}` mapping.
    #[error("{what} must be a matrix")]
    NotAMatrix {
        /// The entry.
        what: String,
    },
    /// An image size that is not a positive whole number.
    #[error("{key} must be a positive whole number of pixels, got {value}")]
    ImageSize {
        /// The key (`image_width`).
        key: String,
        /// Its value.
        value: f64,
    },
    /// More than 5 distortion coefficients, and the extra ones are not zero.
    #[error(
        "{what} has {count} coefficients with non-zero terms beyond k3: deskrange uses the 5-term plumb_bob model (k1 k2 p1 p2 k3)"
    )]
    DistortionTerms {
        /// The key.
        what: String,
        /// How many coefficients.
        count: usize,
    },
    /// 1 to 3 distortion coefficients.
    #[error("{what} must have 4 or 5 coefficients (k1 k2 p1 p2 [k3]), got {count}")]
    DistortionCount {
        /// The key.
        what: String,
        /// How many coefficients.
        count: usize,
    },
    /// A camera matrix without 9 values.
    #[error("{what} must have 9 numbers (3×3), got {len}")]
    CameraMatrixSize {
        /// The key.
        what: String,
        /// How many values.
        len: usize,
    },
    /// A camera matrix with skew or a last row other than `0 0 1`.
    #[error("{what} must be [fx 0 cx; 0 fy cy; 0 0 1] (no skew), got {k:?}")]
    CameraMatrixForm {
        /// The key.
        what: String,
        /// Its values, row-major.
        k: Vec<f64>,
    },
    /// Text starting with `{` that is not JSON.
    #[error("the JSON is malformed")]
    JsonSyntax(#[source] serde_json::Error),
    /// JSON without a deskrange camera object.
    #[error(
        "the JSON has no valid deskrange camera object (width_px, height_px, fx_px, fy_px, cx_px, cy_px, distortion)"
    )]
    JsonCamera(#[source] serde_json::Error),
    /// Text that is not YAML.
    #[error("the YAML is malformed")]
    YamlSyntax(#[source] serde_saphyr::Error),
    /// YAML that is not a mapping.
    #[error("the file is not a YAML mapping of camera parameters")]
    NotAMapping,
    /// A distortion model other than `plumb_bob` / `rational_polynomial`.
    #[error("{key} \"{model}\" is not supported: deskrange uses plumb_bob (k1 k2 p1 p2 k3)")]
    DistortionModel {
        /// The key (`distortion_model`).
        key: String,
        /// The model named.
        model: String,
    },
    /// No camera matrix under any of its names.
    #[error("no camera_matrix (or K / k) in the file")]
    NoCameraMatrix,
    /// No image size in the file and none to fall back on.
    #[error(
        "no image_width / image_height in the file, and the profile has no [camera] size to keep"
    )]
    NoImageSize,
    /// A ROS or OpenCV export of a profile without intrinsics.
    #[error("the profile has no [camera] intrinsics to export")]
    NoCamera,
    /// The profile could not be written as TOML.
    #[error(transparent)]
    Toml(#[from] ProfileError),
    /// The profile could not be written as JSON.
    #[error(transparent)]
    Json(serde_json::Error),
}

/// The export formats of `deskrange profile export`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ExportFormat {
    /// The profile itself, TOML.
    Toml,
    /// ROS `camera_info` YAML (ROS 1 calibration file layout, `plumb_bob`).
    Ros,
    /// OpenCV FileStorage YAML.
    Opencv,
    /// The whole profile as JSON.
    Json,
}

/// Which format an imported file was in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImportedFormat {
    /// ROS `camera_info` YAML.
    Ros,
    /// OpenCV FileStorage YAML.
    Opencv,
    /// JSON.
    Json,
}

/// How YAML is read: errors as one line (`unclosed bracket '[' at line 1, column 16`) rather than
/// a source snippet, and `.inf` / `.nan` kept as text so that [`number`] refuses them naming the
/// entry, as it refuses `abc`.
fn yaml_options() -> serde_saphyr::Options {
    let mut options = serde_saphyr::Options::default();
    options.with_snippet = false;
    options.non_finite_float_policy = serde_saphyr::NonFiniteFloatPolicy::AsString;
    options
}

fn number(value: &Value, what: &str) -> Result<f64, IntrinsicsError> {
    let n = match value {
        Value::Number(n) => n.as_f64(),
        Value::String(s) => s.trim().parse::<f64>().ok(),
        _ => None,
    };
    match n {
        Some(v) if v.is_finite() => Ok(v),
        _ => Err(IntrinsicsError::NotANumber {
            what: what.to_owned(),
            got: format!("{value:?}"),
        }),
    }
}

fn numbers(value: &Value, what: &str) -> Result<Vec<f64>, IntrinsicsError> {
    let Value::Array(items) = value else {
        return Err(IntrinsicsError::NotAList {
            what: what.to_owned(),
        });
    };
    items
        .iter()
        .enumerate()
        .map(|(i, v)| number(v, &format!("{what}[{i}]")))
        .collect()
}

fn get<'a>(map: &'a Value, keys: &[&str]) -> Option<(&'a Value, String)> {
    keys.iter()
        .find_map(|k| map.get(*k).map(|v| (v, (*k).to_owned())))
}

/// A matrix node: `{rows, cols, data}` (ROS 1, OpenCV) or a bare list (ROS 2 `k`, `d`).
fn matrix(value: &Value, what: &str) -> Result<Vec<f64>, IntrinsicsError> {
    match value {
        Value::Array(_) => numbers(value, what),
        Value::Object(_) => {
            let data = value.get("data").ok_or_else(|| IntrinsicsError::NoData {
                what: what.to_owned(),
            })?;
            let data = numbers(data, &format!("{what}.data"))?;
            if let (Some(r), Some(c)) = (value.get("rows"), value.get("cols")) {
                let (r, c) = (number(r, "rows")?, number(c, "cols")?);
                if (r * c) as usize != data.len() {
                    return Err(IntrinsicsError::MatrixSize {
                        what: what.to_owned(),
                        rows: r,
                        cols: c,
                        len: data.len(),
                    });
                }
            }
            Ok(data)
        }
        _ => Err(IntrinsicsError::NotAMatrix {
            what: what.to_owned(),
        }),
    }
}

fn size(doc: &Value, keys: &[&str]) -> Result<Option<u32>, IntrinsicsError> {
    let Some((v, key)) = get(doc, keys) else {
        return Ok(None);
    };
    let n = number(v, &key)?;
    if n < 1.0 || n.fract() != 0.0 || n > f64::from(u32::MAX) {
        return Err(IntrinsicsError::ImageSize { key, value: n });
    }
    Ok(Some(n as u32))
}

fn distortion_list(coefficients: &[f64], what: &str) -> Result<Vec<f64>, IntrinsicsError> {
    match coefficients.len() {
        0 => Ok(vec![0.0; 5]),
        4 | 5 => Ok(coefficients.to_vec()),
        n if n > 5 => {
            if coefficients.iter().skip(5).all(|c| *c == 0.0) {
                Ok(coefficients.iter().take(5).copied().collect())
            } else {
                Err(IntrinsicsError::DistortionTerms {
                    what: what.to_owned(),
                    count: n,
                })
            }
        }
        n => Err(IntrinsicsError::DistortionCount {
            what: what.to_owned(),
            count: n,
        }),
    }
}

fn camera_from_k(
    k: &[f64],
    distortion: Vec<f64>,
    size: (u32, u32),
    what: &str,
) -> Result<CameraSection, IntrinsicsError> {
    let [fx, s, cx, z0, fy, cy, z1, z2, one] =
        <[f64; 9]>::try_from(k).map_err(|_| IntrinsicsError::CameraMatrixSize {
            what: what.to_owned(),
            len: k.len(),
        })?;
    if s != 0.0 || z0 != 0.0 || z1 != 0.0 || z2 != 0.0 || (one - 1.0).abs() > 1e-12 {
        return Err(IntrinsicsError::CameraMatrixForm {
            what: what.to_owned(),
            k: k.to_vec(),
        });
    }
    Ok(CameraSection {
        width_px: size.0,
        height_px: size.1,
        fx_px: fx,
        fy_px: fy,
        cx_px: cx,
        cy_px: cy,
        distortion: Some(distortion),
        calibration: None,
        frame_id: None,
    })
}

/// Read intrinsics from ROS or OpenCV YAML, or from JSON (a profile or its `camera` object).
/// `fallback_size` supplies the image size when the file has none.
///
/// # Errors
/// A message naming the key that is missing or wrong.
pub fn import_intrinsics(
    text: &str,
    fallback_size: Option<(u32, u32)>,
) -> Result<(CameraSection, ImportedFormat), IntrinsicsError> {
    let trimmed = text.trim_start();
    if trimmed.starts_with('{') {
        let value: serde_json::Value =
            serde_json::from_str(text).map_err(IntrinsicsError::JsonSyntax)?;
        let camera = value.get("camera").unwrap_or(&value);
        let camera: CameraSection =
            serde_json::from_value(camera.clone()).map_err(IntrinsicsError::JsonCamera)?;
        return Ok((camera, ImportedFormat::Json));
    }
    // OpenCV writes `%YAML:1.0`, which YAML 1.1/1.2 parsers refuse: drop directive lines.
    let is_opencv = trimmed.starts_with("%YAML") || text.contains("!!opencv-matrix");
    let body: String = text
        .lines()
        .filter(|l| !l.starts_with('%'))
        .map(|l| format!("{l}\n"))
        .collect();
    // Tags (`!!opencv-matrix`) are dropped: the matrix is read as the mapping it tags.
    let doc: Value = serde_saphyr::from_str_with_options(&body, yaml_options())
        .map_err(IntrinsicsError::YamlSyntax)?;
    if !doc.is_object() {
        return Err(IntrinsicsError::NotAMapping);
    }
    let format = if is_opencv {
        ImportedFormat::Opencv
    } else {
        ImportedFormat::Ros
    };
    if let Some((model, key)) = get(&doc, &["distortion_model"]) {
        let model = model.as_str().unwrap_or_default();
        if !(model == "plumb_bob" || model == "rational_polynomial") {
            return Err(IntrinsicsError::DistortionModel {
                key,
                model: model.to_owned(),
            });
        }
    }
    let (k_node, k_key) = get(&doc, &["camera_matrix", "cameraMatrix", "K", "k"])
        .ok_or(IntrinsicsError::NoCameraMatrix)?;
    let k = matrix(k_node, &k_key)?;
    let d = match get(
        &doc,
        &[
            "distortion_coefficients",
            "distCoeffs",
            "dist_coeffs",
            "D",
            "d",
        ],
    ) {
        Some((node, key)) => distortion_list(&matrix(node, &key)?, &key)?,
        None => vec![0.0; 5],
    };
    let width = size(&doc, &["image_width", "width", "imageWidth"])?;
    let height = size(&doc, &["image_height", "height", "imageHeight"])?;
    let size = match (width, height, fallback_size) {
        (Some(w), Some(h), _) => (w, h),
        (_, _, Some(fallback)) => fallback,
        _ => return Err(IntrinsicsError::NoImageSize),
    };
    Ok((camera_from_k(&k, d, size, &k_key)?, format))
}

fn list(values: &[f64]) -> String {
    let items: Vec<String> = values.iter().map(|v| format!("{v:?}")).collect();
    format!("[{}]", items.join(", "))
}

fn camera_of(profile: &Profile) -> Result<&CameraSection, IntrinsicsError> {
    profile.camera.as_ref().ok_or(IntrinsicsError::NoCamera)
}

fn k_and_d(c: &CameraSection) -> ([f64; 9], Vec<f64>) {
    let k = [c.fx_px, 0.0, c.cx_px, 0.0, c.fy_px, c.cy_px, 0.0, 0.0, 1.0];
    let mut d = c.distortion.clone().unwrap_or_else(|| vec![0.0; 5]);
    d.resize(5, 0.0);
    (k, d)
}

/// Write a profile in one of the export formats.
///
/// # Errors
/// ROS and OpenCV need `[camera]`.
pub fn export_profile(profile: &Profile, format: ExportFormat) -> Result<String, IntrinsicsError> {
    match format {
        ExportFormat::Toml => Ok(profile.to_toml_string()?),
        ExportFormat::Json => {
            Ok(serde_json::to_string_pretty(profile).map_err(IntrinsicsError::Json)? + "\n")
        }
        ExportFormat::Ros => {
            let c = camera_of(profile)?;
            let (k, d) = k_and_d(c);
            let p = [
                c.fx_px, 0.0, c.cx_px, 0.0, 0.0, c.fy_px, c.cy_px, 0.0, 0.0, 0.0, 1.0, 0.0,
            ];
            let name = profile.name.as_deref().unwrap_or("camera");
            let mut out = String::new();
            let _ = write!(
                out,
                "image_width: {}\nimage_height: {}\ncamera_name: {}\n\
                 camera_matrix:\n  rows: 3\n  cols: 3\n  data: {}\n\
                 distortion_model: plumb_bob\n\
                 distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: {}\n\
                 rectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]\n\
                 projection_matrix:\n  rows: 3\n  cols: 4\n  data: {}\n",
                c.width_px,
                c.height_px,
                serde_json::to_string(name).map_err(IntrinsicsError::Json)?,
                list(&k),
                list(&d),
                list(&p)
            );
            Ok(out)
        }
        ExportFormat::Opencv => {
            let c = camera_of(profile)?;
            let (k, d) = k_and_d(c);
            let mut out = String::new();
            let _ = write!(
                out,
                "%YAML:1.0\n---\nimage_width: {}\nimage_height: {}\n\
                 camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: {}\n\
                 distortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: {}\n",
                c.width_px,
                c.height_px,
                list(&k),
                list(&d)
            );
            Ok(out)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ROS: &str = "image_width: 640\nimage_height: 480\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [600.0, 0.0, 320.0, 0.0, 601.0, 240.0, 0.0, 0.0, 1.0]\ndistortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0.1, -0.2, 0.0, 0.0, 0.05]\n";

    #[test]
    fn the_opencv_tag_and_directive_are_read_past() {
        let text = "%YAML:1.0\n---\nimage_width: 1280\nimage_height: 720\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 9.1e+02, 0., 6.4e+02, 0., 9.2e+02, 3.6e+02, 0., 0., 1. ]\n";
        let (camera, format) = import_intrinsics(text, None).unwrap();
        assert_eq!(format, ImportedFormat::Opencv);
        assert_eq!((camera.width_px, camera.height_px), (1280, 720));
        assert_eq!(
            (camera.fx_px, camera.fy_px, camera.cy_px),
            (910.0, 920.0, 360.0)
        );
        assert_eq!(camera.distortion, Some(vec![0.0; 5]));
    }

    #[test]
    fn a_ros_export_reads_back_the_same() {
        let (camera, format) = import_intrinsics(ROS, None).unwrap();
        assert_eq!(format, ImportedFormat::Ros);
        assert_eq!(camera.distortion, Some(vec![0.1, -0.2, 0.0, 0.0, 0.05]));
        let profile = Profile {
            camera: Some(camera.clone()),
            ..Profile::default()
        };
        for format in [ExportFormat::Ros, ExportFormat::Opencv] {
            let text = export_profile(&profile, format).unwrap();
            assert_eq!(import_intrinsics(&text, None).unwrap().0, camera, "{text}");
        }
    }

    #[test]
    fn non_finite_numbers_are_refused_naming_the_entry() {
        for bad in [".inf", "-.inf", ".nan", "1e400", "abc"] {
            let text = ROS.replace("[0.1,", &format!("[{bad},"));
            let err = import_intrinsics(&text, None).unwrap_err();
            assert!(
                err.to_string()
                    .contains("distortion_coefficients.data[0] must be a finite number"),
                "{bad}: {err}"
            );
        }
    }

    #[test]
    fn malformed_yaml_says_where() {
        let err = import_intrinsics("camera_matrix: [\n", None).unwrap_err();
        assert!(matches!(err, IntrinsicsError::YamlSyntax(_)), "{err}");
        let source = std::error::Error::source(&err).map(ToString::to_string);
        assert!(
            source.as_deref().is_some_and(|s| s.contains("line 1")),
            "{source:?}"
        );
        assert!(matches!(
            import_intrinsics("- 1\n- 2\n", None),
            Err(IntrinsicsError::NotAMapping)
        ));
    }
}
