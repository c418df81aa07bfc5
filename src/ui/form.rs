//! The profile as the operator edits it: typed text with units (m, cm, mm; degrees), marker ends
//! from clicks, turned into a [`Profile`] and validated by the solver's own rules.

use crate::solver::profile::{CameraSection, MarkerSection, WorkspaceSection};
use crate::solver::{Calibration, PROFILE_SCHEMA, Profile, ProfileError};

/// A field the operator can fix, and why it is wrong.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldError {
    /// `section.key` (the solver's field name).
    pub field: String,
    /// The message to show next to it.
    pub message: String,
}

pub use crate::solver::paper::parse_length_m;

/// Read an angle in degrees typed as `35`, `35°` or `35 deg`.
///
/// # Errors
/// A message saying what was expected.
pub fn parse_angle_deg(text: &str) -> Result<f64, String> {
    let t = text.trim().to_ascii_lowercase();
    let number = t
        .strip_suffix('°')
        .or_else(|| t.strip_suffix("deg"))
        .unwrap_or(&t)
        .trim()
        .replace(',', ".");
    match number.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(format!(
            "cannot read \"{}\" as an angle in degrees",
            text.trim()
        )),
    }
}

fn parse_number(text: &str) -> Result<f64, String> {
    match text.trim().replace(',', ".").parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(format!("cannot read \"{}\" as a number", text.trim())),
    }
}

/// Print a length for a text field (metres, shortest exact form).
pub fn format_length_m(v: f64) -> String {
    format!("{v} m")
}

/// The camera intrinsics as typed.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct CameraForm {
    /// Whether the profile has `[camera]`.
    pub enabled: bool,
    /// Image width, px.
    pub width_px: String,
    /// Image height, px.
    pub height_px: String,
    /// fx, px.
    pub fx_px: String,
    /// fy, px.
    pub fy_px: String,
    /// cx, px.
    pub cx_px: String,
    /// cy, px.
    pub cy_px: String,
    /// k1 k2 p1 p2 k3.
    pub distortion: [String; 5],
}

/// The editable profile.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ProfileForm {
    /// Profile name.
    pub name: String,
    /// Intrinsics.
    pub camera: CameraForm,
    /// H.
    pub camera_height: String,
    /// θ.
    pub camera_tilt: String,
    /// W.
    pub marker_width: String,
    /// L'.
    pub marker_distance: String,
    /// X_camera.
    pub camera_offset: String,
    /// φ (empty: no roll, the paper's model).
    pub camera_roll: String,
    /// The on-desk model as the profile states it (`None`: the default for the roll).
    pub model: Option<crate::solver::DistanceModel>,
    /// Left end of the marker's bottom edge, raw pixels.
    pub marker_left_px: Option<[f64; 2]>,
    /// Right end, raw pixels.
    pub marker_right_px: Option<[f64; 2]>,
    /// The paper's `Pix_mark` form when the profile came with it (and no clicks replaced it).
    pub marker_direct: Option<(f64, f64)>,
    /// Sections the form does not edit, kept as loaded.
    pub passthrough: Profile,
}

/// What the form currently amounts to.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    /// The profile as it would be saved (missing values left out).
    pub profile: Profile,
    /// The calibration, or the first thing to fix.
    pub calibration: Result<Calibration, FieldError>,
}

fn field_of(e: &ProfileError) -> String {
    match e {
        ProfileError::Invalid { field, .. } => {
            if field.starts_with("derived L") {
                "workspace.marker_distance_m".to_owned()
            } else if field.starts_with("marker width in pixels") {
                "marker".to_owned()
            } else {
                field.split('[').next().unwrap_or(field).to_owned()
            }
        }
        ProfileError::MarkerForm(_) => "marker".to_owned(),
        ProfileError::MissingSection(s) => (*s).to_owned(),
        ProfileError::Syntax(_)
        | ProfileError::MissingSchema { .. }
        | ProfileError::UnknownSchema { .. } => "schema".to_owned(),
    }
}

impl ProfileForm {
    /// Fill the form from a (possibly half-finished) profile.
    pub fn from_profile(p: &Profile) -> Self {
        let mut form = Self {
            name: p.name.clone().unwrap_or_default(),
            passthrough: Profile {
                world_from_camera: p.world_from_camera.clone(),
                uncertainty: p.uncertainty,
                sheet: p.sheet,
                tag: p.tag.clone(),
                robot: p.robot.clone(),
                zenoh: p.zenoh.clone(),
                // Kept for its `[camera.calibration]`, which the form does not edit.
                camera: p.camera.clone(),
                ..Profile::default()
            },
            ..Self::default()
        };
        if let Some(c) = &p.camera {
            let d = c.distortion.clone().unwrap_or_default();
            form.camera = CameraForm {
                enabled: true,
                width_px: c.width_px.to_string(),
                height_px: c.height_px.to_string(),
                fx_px: c.fx_px.to_string(),
                fy_px: c.fy_px.to_string(),
                cx_px: c.cx_px.to_string(),
                cy_px: c.cy_px.to_string(),
                distortion: std::array::from_fn(|i| d.get(i).copied().unwrap_or(0.0).to_string()),
            };
        }
        if let Some(w) = &p.workspace {
            form.camera_height = format_length_m(w.camera_height_m);
            form.camera_tilt = w.camera_tilt_deg.to_string();
            form.marker_width = w.marker_width_m.map(format_length_m).unwrap_or_default();
            form.marker_distance = w.marker_distance_m.map(format_length_m).unwrap_or_default();
            form.camera_offset = format_length_m(w.camera_offset_m);
            form.camera_roll = w.camera_roll_deg.map(|r| r.to_string()).unwrap_or_default();
            form.model = w.model;
        }
        if let Some(m) = &p.marker {
            form.marker_left_px = m.left_px;
            form.marker_right_px = m.right_px;
            if let (Some(w), Some(v)) = (m.width_px, m.bottom_v_px) {
                form.marker_direct = Some((w, v));
            }
        }
        form
    }

    fn camera_section(&self) -> Result<Option<CameraSection>, FieldError> {
        let c = &self.camera;
        if !c.enabled {
            return Ok(None);
        }
        let err = |field: &str, message: String| FieldError {
            field: format!("camera.{field}"),
            message,
        };
        let size = |field: &str, text: &str| -> Result<u32, FieldError> {
            text.trim().parse::<u32>().map_err(|_| {
                err(
                    field,
                    format!(
                        "cannot read \"{}\" as a whole number of pixels",
                        text.trim()
                    ),
                )
            })
        };
        let num = |field: &str, text: &str| parse_number(text).map_err(|m| err(field, m));
        let mut distortion = Vec::with_capacity(5);
        for (i, d) in c.distortion.iter().enumerate() {
            distortion.push(if d.trim().is_empty() {
                0.0
            } else {
                parse_number(d).map_err(|m| err("distortion", format!("coefficient {i}: {m}")))?
            });
        }
        Ok(Some(CameraSection {
            width_px: size("width_px", &c.width_px)?,
            height_px: size("height_px", &c.height_px)?,
            fx_px: num("fx_px", &c.fx_px)?,
            fy_px: num("fy_px", &c.fy_px)?,
            cx_px: num("cx_px", &c.cx_px)?,
            cy_px: num("cy_px", &c.cy_px)?,
            distortion: Some(distortion),
            calibration: self
                .passthrough
                .camera
                .as_ref()
                .and_then(|c| c.calibration.clone()),
            frame_id: self
                .passthrough
                .camera
                .as_ref()
                .and_then(|c| c.frame_id.clone()),
        }))
    }

    fn workspace_section(&self) -> Result<WorkspaceSection, FieldError> {
        let length = |field: &str, what: &str, text: &str| -> Result<f64, FieldError> {
            let field = format!("workspace.{field}");
            if text.trim().is_empty() {
                return Err(FieldError {
                    field,
                    message: format!("type the {what} (m, cm or mm)"),
                });
            }
            parse_length_m(text).map_err(|message| FieldError { field, message })
        };
        // W and L′ may stay blank with the plane model (a plane needs no marker).
        let optional_length = |model: Option<crate::solver::DistanceModel>,
                               field: &str,
                               what: &str,
                               text: &str|
         -> Result<Option<f64>, FieldError> {
            if text.trim().is_empty() && model == Some(crate::solver::DistanceModel::Plane) {
                return Ok(None);
            }
            length(field, what, text).map(Some)
        };
        let tilt = if self.camera_tilt.trim().is_empty() {
            Err(FieldError {
                field: "workspace.camera_tilt_deg".to_owned(),
                message: "type the camera tilt below the horizon (degrees)".to_owned(),
            })
        } else {
            parse_angle_deg(&self.camera_tilt).map_err(|message| FieldError {
                field: "workspace.camera_tilt_deg".to_owned(),
                message,
            })
        };
        Ok(WorkspaceSection {
            camera_height_m: length("camera_height_m", "camera height H", &self.camera_height)?,
            camera_tilt_deg: tilt?,
            // Blank with the plane model: a plane needs no marker.
            marker_width_m: optional_length(
                self.model,
                "marker_width_m",
                "marker width W",
                &self.marker_width,
            )?,
            marker_distance_m: optional_length(
                self.model,
                "marker_distance_m",
                "marker distance L'",
                &self.marker_distance,
            )?,
            camera_offset_m: if self.camera_offset.trim().is_empty() {
                0.0
            } else {
                length("camera_offset_m", "camera offset", &self.camera_offset)?
            },
            camera_roll_deg: if self.camera_roll.trim().is_empty() {
                None
            } else {
                Some(
                    parse_angle_deg(&self.camera_roll).map_err(|message| FieldError {
                        field: "workspace.camera_roll_deg".to_owned(),
                        message,
                    })?,
                )
            },
            model: self.model,
        })
    }

    fn marker_section(&self) -> Option<MarkerSection> {
        if self.marker_left_px.is_some() || self.marker_right_px.is_some() {
            return Some(MarkerSection {
                left_px: self.marker_left_px,
                right_px: self.marker_right_px,
                ..MarkerSection::default()
            });
        }
        self.marker_direct.map(|(w, v)| MarkerSection {
            width_px: Some(w),
            bottom_v_px: Some(v),
            ..MarkerSection::default()
        })
    }

    /// The profile and its calibration (or the first field to fix).
    pub fn evaluate(&self) -> Evaluation {
        let camera = self.camera_section();
        let workspace = self.workspace_section();
        let marker = self.marker_section();
        let profile = Profile {
            schema: Some(PROFILE_SCHEMA.to_owned()),
            name: (!self.name.trim().is_empty()).then(|| self.name.trim().to_owned()),
            camera: camera.clone().ok().flatten(),
            workspace: workspace.clone().ok(),
            marker,
            world_from_camera: self.passthrough.world_from_camera.clone(),
            uncertainty: self.passthrough.uncertainty,
            sheet: self.passthrough.sheet,
            tag: self.passthrough.tag.clone(),
            robot: self.passthrough.robot.clone(),
            zenoh: self.passthrough.zenoh.clone(),
        };
        // A profile calibrated by its `[sheet]` or `[tag]` alone needs no workspace or marker
        // typed in.
        let sheet_only = (self.passthrough.sheet.is_some() || self.passthrough.tag.is_some())
            && [
                &self.camera_height,
                &self.camera_tilt,
                &self.marker_width,
                &self.marker_distance,
            ]
            .iter()
            .all(|t| t.trim().is_empty())
            && self.marker_left_px.is_none()
            && self.marker_right_px.is_none()
            && self.marker_direct.is_none();
        let calibration = (|| {
            camera?;
            if sheet_only {
                return profile.validate().map_err(|e| FieldError {
                    field: field_of(&e),
                    message: e.to_string(),
                });
            }
            let plane = workspace?.model == Some(crate::solver::DistanceModel::Plane);
            match (
                self.marker_left_px,
                self.marker_right_px,
                self.marker_direct,
            ) {
                // The plane model needs no marker (GEOMETRY.md: "a plane needs no marker"); the
                // profile's own rules decide what else it needs.
                (None, None, None) if plane => {}
                (None, None, None) => {
                    return Err(FieldError {
                        field: "marker".to_owned(),
                        message: "click the two ends of the marker's bottom edge".to_owned(),
                    });
                }
                (Some(_), None, _) | (None, Some(_), _) => {
                    return Err(FieldError {
                        field: "marker".to_owned(),
                        message: "click the other end of the marker's bottom edge".to_owned(),
                    });
                }
                _ => {}
            }
            profile.validate().map_err(|e| FieldError {
                field: field_of(&e),
                message: e.to_string(),
            })
        })();
        Evaluation {
            profile,
            calibration,
        }
    }
}

#[cfg(test)]
#[allow(clippy::float_cmp)]
mod tests {
    use super::*;

    #[test]
    fn lengths_and_angles_in_the_units_operators_type() {
        assert_eq!(parse_length_m("0.58").unwrap(), 0.58);
        assert_eq!(parse_length_m("0.58 m").unwrap(), 0.58);
        assert!((parse_length_m("58 cm").unwrap() - 0.58).abs() < 1e-15);
        assert!((parse_length_m("580mm").unwrap() - 0.58).abs() < 1e-15);
        assert!((parse_length_m("58,5 cm").unwrap() - 0.585).abs() < 1e-15);
        assert!(
            parse_length_m("tall")
                .unwrap_err()
                .contains("cannot read \"tall\"")
        );
        assert!(parse_length_m("nan").is_err());
        assert_eq!(parse_angle_deg("35°").unwrap(), 35.0);
        assert_eq!(parse_angle_deg(" 35 deg").unwrap(), 35.0);
        assert!(parse_angle_deg("steep").is_err());
    }

    #[test]
    fn a_sheet_only_profile_is_complete_in_the_form() {
        let scene = crate::synth::Scene::demo().unwrap();
        let cam = scene.camera().unwrap();
        let corners = cam.sheet_corners_px(0.80, 0.297, 0.21).unwrap();
        let p = Profile {
            schema: Some(PROFILE_SCHEMA.to_owned()),
            camera: Some(scene.camera.clone()),
            sheet: Some(crate::solver::profile::SheetSection {
                width_m: 0.297,
                depth_m: 0.21,
                corners_px: corners,
            }),
            ..Profile::default()
        };
        let e = ProfileForm::from_profile(&p).evaluate();
        let cal = e.calibration.expect("the sheet completes the profile");
        assert!((cal.camera_height_m() - 0.6).abs() < 1e-9);
        assert_eq!(e.profile.sheet, p.sheet);
    }

    #[test]
    fn the_form_round_trips_a_profile_and_names_the_field_to_fix() {
        let text = include_str!("../../assets/demo/profile.toml");
        let (profile, _) = Profile::load_str(text).unwrap();
        let form = ProfileForm::from_profile(&profile);
        let e = form.evaluate();
        assert_eq!(e.profile, profile);
        assert!(e.calibration.is_ok());
        let mut bad = form.clone();
        bad.camera_height = "-5 cm".to_owned();
        let err = bad.evaluate().calibration.unwrap_err();
        assert_eq!(err.field, "workspace.camera_height_m");
        assert!(
            err.message.contains("must be > 0, got -0.05"),
            "{}",
            err.message
        );
        let mut missing = form.clone();
        missing.marker_right_px = None;
        assert_eq!(missing.evaluate().calibration.unwrap_err().field, "marker");
        let mut empty = form;
        empty.camera_tilt = String::new();
        assert_eq!(
            empty.evaluate().calibration.unwrap_err().field,
            "workspace.camera_tilt_deg"
        );
    }
}
