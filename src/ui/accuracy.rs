//! Beyond the paper in the app: the marker-against-plane health check with the tilt (and roll)
//! estimate, sheet calibration by clicking a sheet's four corners, and *Find the tag*: a printed
//! AprilTag found in the frame on screen, its corners fed to the same sheet machinery (a tag is
//! a square sheet).

use egui::{Color32, Ui};

use crate::solver::DistanceModel;
use crate::solver::health::health_check;
use crate::solver::paper::{A4, PAPER_SIZES, parse_paper_size};
use crate::solver::sheet::{
    HEALTH_WARN_PERCENT, PlaneError, SheetPlane, plane_from_sheet, sheet_axes_in_camera,
};

/// Why the clicked sheet gives no plane.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SheetError {
    /// The plane needs intrinsics the profile does not have yet.
    #[error("the sheet needs the camera's intrinsics: complete [camera] (3. Camera intrinsics)")]
    NoIntrinsics,
    /// The corners give no plane below the camera.
    #[error(transparent)]
    Plane(#[from] PlaneError),
    /// The tags found give no common plane.
    #[error(transparent)]
    Tags(#[from] crate::solver::tags::TagsError),
}

/// Why *Find the tag* found nothing to use.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TagError {
    /// The tag's size as typed is not a length.
    #[error("tag size: {message}")]
    Size {
        /// What the length parser said.
        message: String,
    },
    /// A tag size that is not positive.
    #[error("tag size must be > 0, got {size_m} m")]
    SizeNotPositive {
        /// The size read, metres.
        size_m: f64,
    },
    /// No frame on screen to look at.
    #[error("open a frame with the tag first")]
    NoFrame,
    /// No tag in the frame on screen.
    #[error("no tag36h11 tag found in this frame (the whole tag and its white margin must show)")]
    NotFound,
    /// No tag in a frame the live finder looked at.
    #[error("no tag36h11 tag in {frame}; keeping the last corners")]
    NotFoundIn {
        /// The frame (`frame 12`, `live frame 40`).
        frame: String,
    },
}

/// Why a typed tape measure gives no error.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TapeError {
    /// The text is not a length.
    #[error("{message}")]
    Unreadable {
        /// What the length parser said.
        message: String,
    },
    /// A distance that is not positive.
    #[error("must be > 0")]
    NotPositive,
}

/// Corner names in clicking order.
pub const CORNERS: [&str; 4] = ["near-left", "near-right", "far-right", "far-left"];

/// The sheet being calibrated.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SheetState {
    /// Corners clicked so far (raw pixels), in [`CORNERS`] order.
    pub corners_px: Vec<[f64; 2]>,
    /// Picking: the next click places corner `corners_px.len()`.
    pub picking: bool,
    /// Near edge and side, metres.
    pub size_m: Option<(f64, f64)>,
    /// Custom size as typed ("0.30 x 0.20").
    pub custom: String,
    /// The tag's black square as typed ("10cm"; empty: 10 cm).
    pub tag_size: String,
    /// What the last *Find the tag* found.
    pub tag_message: Option<Result<String, TagError>>,
    /// With several tags found: all of them (each of the typed size), fitted together; the
    /// corners above are then the biggest's (drawn).
    pub tags: Vec<super::tag_live::TagSeen>,
}

impl SheetState {
    /// The size in use (A4 by default).
    pub fn size(&self) -> (f64, f64) {
        self.size_m.unwrap_or(A4.size_m())
    }

    /// A click on the image while picking.
    pub fn click(&mut self, at: [f64; 2]) {
        self.tags.clear();
        if self.corners_px.len() >= 4 {
            self.corners_px.clear();
        }
        self.corners_px.push(at);
        self.picking = self.corners_px.len() < 4;
    }
}

/// The intrinsics of the profile as typed, valid or not the rest of it.
pub(super) fn form_intrinsics(app: &super::App) -> Option<crate::solver::Intrinsics> {
    app.work
        .eval
        .profile
        .camera
        .as_ref()
        .and_then(|c| c.intrinsics().ok())
}

fn fit(app: &super::App) -> Option<Result<SheetPlane, SheetError>> {
    let s = &app.work.sheet;
    let corners: [[f64; 2]; 4] = s.corners_px.clone().try_into().ok()?;
    // The sheet needs only the intrinsics: it gives the plane a half-finished profile lacks (a
    // first set-up, or a re-marking that cleared H).
    let Some(k) = form_intrinsics(app) else {
        return Some(Err(SheetError::NoIntrinsics));
    };
    if s.tags.len() >= 2 {
        let size_m = s.size().0;
        let tags: Vec<crate::solver::tags::TagOnTable> = s
            .tags
            .iter()
            .map(|t| crate::solver::tags::TagOnTable {
                id: t.id,
                size_m,
                corners_px: t.corners_px,
            })
            .collect();
        return Some(
            crate::solver::tags::plane_from_tags(&k, &tags)
                .map(|fit| fit.plane)
                .map_err(SheetError::from),
        );
    }
    let (w, d) = s.size();
    Some(plane_from_sheet(&k, corners, w, d).map_err(SheetError::from))
}

/// The health check, the estimate and sheet calibration.
pub fn accuracy_section_ui(ui: &mut Ui, app: &mut super::App) {
    ui.separator();
    egui::CollapsingHeader::new("Check: the marker against the plane")
        .show(ui, |ui| check_ui(ui, app));
    egui::CollapsingHeader::new("Sheet calibration (no tape measure)").show(ui, |ui| {
        tag_ui(ui, app);
        ui.separator();
        sheet_ui(ui, app);
    });
}

fn check_ui(ui: &mut Ui, app: &mut super::App) {
    let mut use_estimate: Option<(f64, Option<f64>)> = None;
    match &app.work.eval.calibration {
        Ok(cal) => match health_check(cal, !app.work.estimate_roll) {
            Ok(check) => {
                if let (Some(r), Some(percent)) = (check.residuals, check.distance_percent()) {
                    let limit = HEALTH_WARN_PERCENT;
                    let colour = if check.warns() {
                        ui.visuals().error_fg_color
                    } else {
                        Color32::from_rgb(80, 170, 90)
                    };
                    ui.colored_label(
                        colour,
                        format!(
                            "marker vs plane: {percent:.2} % of its distance (limit {limit} %), width {:+.1} mm, skew {:+.1} mm{}",
                            1e3 * r.width_m,
                            1e3 * r.skew_m,
                            if check.warns() {
                                " - above the limit: re-measure θ or use the estimate"
                            } else {
                                ""
                            }
                        ),
                    );
                }
                let free_roll = app.work.estimate_roll;
                match &check.estimate {
                    Ok((t, r, _)) => {
                        ui.label(format!(
                            "estimated θ = {:.2}° (typed {:.2}°){}{}",
                            t.to_degrees(),
                            check.tilt_rad.to_degrees(),
                            if free_roll {
                                format!(
                                    ", φ = {:.2}° (typed {:.2}°)",
                                    r.to_degrees(),
                                    check.roll_rad.to_degrees()
                                )
                            } else {
                                String::new()
                            },
                            check
                                .estimate_shift_percent()
                                .map_or_else(String::new, |p| format!(
                                    "; using it moves distances at the marker by {p:+.2} %"
                                ))
                        ));
                        ui.horizontal(|ui| {
                            if ui.button("Use the estimate").clicked() {
                                use_estimate =
                                    Some((t.to_degrees(), free_roll.then_some(r.to_degrees())));
                            }
                            ui.checkbox(&mut app.work.estimate_roll, "estimate the roll too");
                        });
                    }
                    Err(e) => {
                        ui.label(format!("no estimate: {e}"));
                    }
                }
            }
            Err(_) => {
                ui.label("needs [camera] intrinsics and the marker's two clicked ends");
            }
        },
        Err(_) => {
            ui.label("complete the profile first");
        }
    }
    if let Some((tilt, roll)) = use_estimate {
        app.work.form.camera_tilt = format!("{tilt:.4}");
        if let Some(r) = roll {
            app.work.form.camera_roll = format!("{r:.4}");
        }
    }
}

/// *Find the tag*: a tag36h11 tag in the frame on screen becomes a square sheet of its size, its
/// near edge first; the sheet's H, θ, φ ± σ and *Apply* below then take it to the profile.
fn tag_ui(ui: &mut Ui, app: &mut super::App) {
    ui.horizontal(|ui| {
        ui.label("printed AprilTag (tag36h11), black square");
        ui.add(
            egui::TextEdit::singleline(&mut app.work.sheet.tag_size)
                .hint_text("10cm")
                .desired_width(60.0),
        );
        if ui.button("Find the tag").clicked() {
            app.work.sheet.tag_message = Some(find_tag(app));
        }
    });
    ui.checkbox(
        &mut app.work.tag_finder.live,
        "Keep finding it on each new frame (live)",
    )
    .on_hover_text("the tag detector on a worker thread, on the newest frame each time it is free");
    match &app.work.sheet.tag_message {
        Some(Ok(m)) => {
            ui.label(m);
        }
        Some(Err(e)) => {
            ui.colored_label(ui.visuals().error_fg_color, e.to_string());
        }
        None => {}
    }
}

fn find_tag(app: &mut super::App) -> Result<String, TagError> {
    tag_size_m(app)?;
    let frame = app.work.playback.shown.clone().ok_or(TagError::NoFrame)?;
    let lens = form_intrinsics(app);
    let tags = super::tag_live::find_all_in(&frame, lens.as_ref());
    match tags.as_slice() {
        [] => Err(TagError::NotFound),
        [tag] => use_tag(app, tag),
        many => use_tags(app, many),
    }
}

/// Several tags found, each of the size typed: the plane from all of them together (the corners
/// drawn are the biggest's).
fn use_tags(app: &mut super::App, tags: &[super::tag_live::TagSeen]) -> Result<String, TagError> {
    let size_m = tag_size_m(app)?;
    let Some(biggest) = tags
        .iter()
        .max_by(|a, b| a.max_side_px.total_cmp(&b.max_side_px))
    else {
        return Err(TagError::NotFound);
    };
    use_tag(app, biggest)?;
    app.work.sheet.tags = tags.to_vec();
    let ids: Vec<String> = tags.iter().map(|t| t.id.to_string()).collect();
    Ok(format!(
        "{} tags (ids {}) found, each {:.1} cm: their common plane is below{}",
        tags.len(),
        ids.join(", "),
        100.0 * size_m,
        if form_intrinsics(app).is_none() {
            " (no intrinsics yet: complete [camera] for the plane)"
        } else {
            ""
        }
    ))
}

/// The tag's size as typed (empty: 10 cm).
fn tag_size_m(app: &super::App) -> Result<f64, TagError> {
    let text = app.work.sheet.tag_size.trim();
    let size_m = crate::solver::paper::parse_length_m(if text.is_empty() { "10cm" } else { text })
        .map_err(|message| TagError::Size { message })?;
    if !(size_m > 0.0) {
        return Err(TagError::SizeNotPositive { size_m });
    }
    Ok(size_m)
}

/// A tag found becomes the sheet: its corners near edge first, its size as typed.
pub(super) fn use_tag(
    app: &mut super::App,
    tag: &super::tag_live::TagSeen,
) -> Result<String, TagError> {
    let size_m = tag_size_m(app)?;
    let lens = form_intrinsics(app);
    let corners = crate::solver::sheet::near_edge_first(tag.corners_px);
    let sheet = &mut app.work.sheet;
    sheet.tags.clear();
    sheet.corners_px = corners.to_vec();
    sheet.picking = false;
    sheet.size_m = Some((size_m, size_m));
    Ok(format!(
        "tag id {} found, {:.0} px wide{}: its plane is below",
        tag.id,
        tag.max_side_px,
        if lens.is_none() {
            " (no intrinsics yet: complete [camera] for the plane)"
        } else {
            ""
        }
    ))
}

fn sheet_ui(ui: &mut Ui, app: &mut super::App) {
    let sheet = &mut app.work.sheet;
    let (w, d) = sheet.size();
    egui::ComboBox::from_label("sheet")
        .selected_text(
            PAPER_SIZES
                .iter()
                .find(|p| p.size_m() == (w, d))
                .map_or_else(|| format!("custom {w} × {d} m"), |p| p.label.to_owned()),
        )
        .show_ui(ui, |ui| {
            for p in PAPER_SIZES {
                if ui.selectable_label(p.size_m() == (w, d), p.label).clicked() {
                    sheet.size_m = Some(p.size_m());
                }
            }
        });
    ui.horizontal(|ui| {
        ui.label("custom (near × side, m)");
        if ui
            .add(
                egui::TextEdit::singleline(&mut sheet.custom)
                    .hint_text("0.30 x 0.20")
                    .desired_width(90.0),
            )
            .changed()
            && let Ok(size) = parse_paper_size(&sheet.custom)
        {
            sheet.size_m = Some(size);
        }
    });
    ui.horizontal(|ui| {
        if ui.button("Pick sheet corners").clicked() {
            sheet.corners_px.clear();
            sheet.tags.clear();
            sheet.picking = true;
        }
        if ui.button("Clear corners").clicked() {
            sheet.corners_px.clear();
            sheet.tags.clear();
            sheet.picking = false;
        }
    });
    if sheet.picking {
        let next = CORNERS.get(sheet.corners_px.len()).copied().unwrap_or("");
        ui.label(format!("click the sheet's {next} corner"));
    }
    for (name, c) in CORNERS.iter().zip(&sheet.corners_px) {
        ui.label(format!("{name}: ({:.1}, {:.1}) px", c[0], c[1]));
    }
    let click = app
        .work
        .eval
        .profile
        .uncertainty
        .map(|u| u.click_px)
        .filter(|v| *v > 0.0)
        .unwrap_or(0.5);
    match fit(app) {
        Some(Ok(p)) => {
            ui.label(format!(
                "H = {:.4} ± {:.4} m, θ = {:.2} ± {:.2}°, φ = {:.2} ± {:.2}° (corner σ {click} px), reprojection {:.2} px",
                p.camera_height_m,
                p.sigma_per_px[0] * click,
                p.tilt_rad.to_degrees(),
                p.sigma_per_px[1].to_degrees() * click,
                p.roll_rad.to_degrees(),
                p.sigma_per_px[2].to_degrees() * click,
                p.rms_px
            ));
            if ui.button("Apply to the profile (plane model)").clicked() {
                let f = &mut app.work.form;
                f.camera_height = super::form::format_length_m(p.camera_height_m);
                f.camera_tilt = format!("{:.4}", p.tilt_rad.to_degrees());
                f.camera_roll = format!("{:.4}", p.roll_rad.to_degrees());
                f.model = Some(DistanceModel::Plane);
                // Without the marker's clicks W and L′ have nothing to measure (and a profile
                // that has them needs its [marker]): the plane stands alone.
                if f.marker_left_px.is_none()
                    && f.marker_right_px.is_none()
                    && f.marker_direct.is_none()
                    && !(f.marker_width.trim().is_empty() && f.marker_distance.trim().is_empty())
                {
                    f.marker_width.clear();
                    f.marker_distance.clear();
                    app.message(
                        super::Level::Info,
                        "no marker clicked: W and L' cleared, the plane model needs neither",
                    );
                }
            }
        }
        Some(Err(e)) => {
            ui.colored_label(ui.visuals().error_fg_color, e.to_string());
        }
        None => {}
    }
}

/// The fitted sheet's or tag's axes on the image, as OpenCV's `drawFrameAxes` draws them (x red
/// along the near edge, y green along the side, z blue up, each half the near edge long).
fn sheet_axes_ui(painter: &egui::Painter, app: &super::App) {
    let Some(Ok(plane)) = fit(app) else {
        return;
    };
    let (Some(k), Ok(corners)) = (
        form_intrinsics(app),
        <[[f64; 2]; 4]>::try_from(app.work.sheet.corners_px.clone()),
    ) else {
        return;
    };
    let length_m = 0.5 * app.work.sheet.size().0;
    let Some(axes) = sheet_axes_in_camera(&k, corners, &plane, length_m) else {
        return;
    };
    let [centre, tips @ ..] = axes.map(|p| k.project_to_raw_px(p));
    let Some(centre) = centre else {
        return;
    };
    let from = app.work.view.screen_from_image(centre);
    let colours = [
        Color32::from_rgb(230, 50, 50),
        Color32::from_rgb(50, 200, 70),
        Color32::from_rgb(60, 110, 255),
    ];
    for (tip, colour) in tips.iter().zip(colours) {
        if let Some(tip) = tip {
            let to = app.work.view.screen_from_image(*tip);
            painter.line_segment([from, to], egui::Stroke::new(2.5, colour));
        }
    }
}

/// The clicked sheet corners on the image, and the axes of the plane they give.
pub fn sheet_overlay_ui(painter: &egui::Painter, app: &super::App) {
    sheet_axes_ui(painter, app);
    let pts: Vec<egui::Pos2> = app
        .work
        .sheet
        .corners_px
        .iter()
        .map(|p| app.work.view.screen_from_image(*p))
        .collect();
    let colour = Color32::from_rgb(60, 200, 230);
    for (i, p) in pts.iter().enumerate() {
        painter.circle_stroke(*p, 5.0, egui::Stroke::new(1.5, colour));
        if let Some(q) = pts
            .get(i + 1)
            .or(if pts.len() == 4 { pts.first() } else { None })
        {
            painter.line_segment([*p, *q], egui::Stroke::new(1.5, colour));
        }
        painter.text(
            *p + egui::vec2(6.0, -6.0),
            egui::Align2::LEFT_BOTTOM,
            CORNERS.get(i).copied().unwrap_or(""),
            egui::FontId::proportional(12.0),
            colour,
        );
    }
}

/// What the tape-error plot puts on its x axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TapeAxis {
    /// Image column of the contact point.
    Column,
    /// Image row of the contact point.
    Row,
    /// The solved distance.
    Distance,
}

/// The distance a tape measure from the camera gives: the range (with intrinsics) or the depth.
fn solved_distance(s: &crate::solver::Solution) -> f64 {
    s.position.map_or(s.depth.depth_m, |p| p.range_m)
}

/// The relative error of a solution against a typed tape measure (`None`: nothing typed).
pub fn tape_error(text: &str, s: &crate::solver::Solution) -> Option<Result<f64, TapeError>> {
    if text.trim().is_empty() {
        return None;
    }
    Some(match super::form::parse_length_m(text) {
        Ok(m) if m > 0.0 => Ok((solved_distance(s) - m) / m),
        Ok(_) => Err(TapeError::NotPositive),
        Err(message) => Err(TapeError::Unreadable { message }),
    })
}

/// Every detection with a tape measure: (contact pixel, solved distance, relative error).
pub fn tape_points(app: &super::App) -> Vec<([f64; 2], f64, f64)> {
    let mut out = Vec::new();
    for (record, outcomes) in app.work.detections.iter().zip(&app.work.outcomes) {
        for (i, (d, o)) in record.detections.iter().zip(outcomes).enumerate() {
            let (Some(text), Ok(s)) = (app.work.measured.get(&(record.frame, i)), o) else {
                continue;
            };
            if let Some(Ok(e)) = tape_error(text, s) {
                let b = d.bbox_xyxy_px;
                out.push(([0.5 * (b[0] + b[2]), b[3]], solved_distance(s), e));
            }
        }
    }
    out
}

/// The errors against the typed tape measures over all frames, plotted against image position or
/// distance (egui_plot).
pub fn tape_errors_ui(ui: &mut Ui, app: &mut super::App) {
    let points = tape_points(app);
    egui::CollapsingHeader::new(format!("Errors against the tape measure ({} detections)", points.len()))
        .default_open(true)
        .show(ui, |ui| {
            if points.is_empty() {
                ui.weak("Type tape-measured distances in the table's \"tape m\" column to see the errors here.");
                return;
            }
            let errors: Vec<f64> = points.iter().map(|p| 100.0 * p.2.abs()).collect();
            let mut sorted = errors.clone();
            sorted.sort_by(f64::total_cmp);
            let median = sorted.get(sorted.len() / 2).copied().unwrap_or(f64::NAN);
            let worst = sorted.last().copied().unwrap_or(f64::NAN);
            ui.label(format!("|error|: median {median:.2} %, worst {worst:.2} %"));
            ui.horizontal(|ui| {
                ui.label("against");
                ui.selectable_value(&mut app.work.tape_axis, TapeAxis::Column, "image column u");
                ui.selectable_value(&mut app.work.tape_axis, TapeAxis::Row, "image row v");
                ui.selectable_value(&mut app.work.tape_axis, TapeAxis::Distance, "distance");
            });
            let axis = app.work.tape_axis;
            let series: Vec<[f64; 2]> = points
                .iter()
                .map(|(px, dist, e)| {
                    let x = match axis {
                        TapeAxis::Column => px[0],
                        TapeAxis::Row => px[1],
                        TapeAxis::Distance => *dist,
                    };
                    [x, 100.0 * e]
                })
                .collect();
            egui_plot::Plot::new("tape-errors")
                .height(200.0)
                .x_axis_label(match axis {
                    TapeAxis::Column => "u (px)",
                    TapeAxis::Row => "v (px)",
                    TapeAxis::Distance => "distance (m)",
                })
                .y_axis_label("error (%)")
                .show(ui, |plot| {
                    plot.points(egui_plot::Points::new("detections", series).radius(3.0));
                });
        });
}
