//! One frame into the recording: boxes in the image, objects in 3D with their trajectories, each
//! track's depth (and ±2σ) in the one time-series view, and the events (a track appeared, went
//! from the desk into the air or back, was lost).
//!
//! Labels in the views are short (`#3 0.79 m`); the full text (`cup #3 0.791 m ± 4 mm (desk)`)
//! is the entity's `description`, shown on hover and selection. Colours come from the
//! [`annotation_context`]: one class per state.

use super::sdk as rerun;
use std::collections::{HashMap, HashSet, VecDeque};

use crate::formats::{DetectionRecord, ResultRecord, Status, SupportRecord};
use crate::rerun_log::blueprint::{EVENTS_ENTITY, PLOTS_ENTITY};
use crate::rerun_log::video::{FrameTimes, H264Encoder, log_codec};
use crate::rerun_log::{
    FrameLog, ImageMode, RerunError, Scene, TRAJECTORY_POINTS, f32x3, log_image,
};
use crate::solver::vec3;
use crate::source::Frame;

/// The video stream's nominal rate (its keyframe spacing): one keyframe a second at 30 fps.
const VIDEO_FPS: f64 = 30.0;

/// Class ids of the annotation context (`world`): what a box or point is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u16)]
pub enum Class {
    /// Solved, resting on the desk.
    Desk = 1,
    /// Solved, lifted.
    Air = 2,
    /// No distance (the reason is in the description).
    Error = 3,
    /// Boxes without a profile (not solved).
    Unsolved = 4,
}

/// The classes with their names and colours, logged once (static) at `world`.
pub fn annotation_context() -> rerun::AnnotationContext {
    rerun::AnnotationContext::new([
        (
            Class::Desk as u16,
            "on the desk",
            rerun::Rgba32::from_rgb(60, 200, 90),
        ),
        (
            Class::Air as u16,
            "in the air",
            rerun::Rgba32::from_rgb(255, 150, 30),
        ),
        (
            Class::Error as u16,
            "no distance",
            rerun::Rgba32::from_rgb(230, 60, 60),
        ),
        (
            Class::Unsolved as u16,
            "not solved",
            rerun::Rgba32::from_rgb(90, 160, 255),
        ),
    ])
}

fn class_of(r: &ResultRecord) -> Class {
    match (r.status, r.support) {
        (Status::Error, _) => Class::Error,
        (_, Some(SupportRecord::Air)) => Class::Air,
        _ => Class::Desk,
    }
}

/// `#3 0.79 m` (or `cup 0.79 m` untracked; `#3 ✗` without a distance).
pub fn short_label(d: &DetectionRecord, r: Option<&ResultRecord>) -> String {
    let who = match d.track_id {
        Some(id) => format!("#{id}"),
        None => d.label.clone().unwrap_or_else(|| "object".to_owned()),
    };
    match r {
        Some(r) => match (r.status, r.depth_m) {
            (Status::Ok, Some(depth)) => format!("{who} {depth:.2} m"),
            _ => format!("{who} ✗"),
        },
        None => who,
    }
}

fn description(texts: Vec<String>) -> rerun::AnyValues {
    rerun::AnyValues::default().with_component::<rerun::components::Text>("description", texts)
}

/// The filtered points and their trajectories.
const FILTERED_COLOR: rerun::Rgba32 = rerun::Rgba32::from_rgb(240, 240, 255);
/// The predicted end of a track's motion.
const MOTION_END_COLOR: rerun::Rgba32 = rerun::Rgba32::from_rgb(200, 80, 255);

/// What the logging thread remembers between frames.
#[derive(Default)]
pub(super) struct TrackState {
    trajectories: HashMap<u64, VecDeque<[f32; 3]>>,
    /// The frames' H.264 encoder (`--rerun-images h264`), from the first frame on.
    pub(super) video: Option<H264Encoder>,
    /// The smoothed points' trajectories (`--smooth`).
    filtered: HashMap<u64, VecDeque<[f32; 3]>>,
    seen_last_frame: HashSet<u64>,
    /// Each track's last support, for the desk ↔ air events.
    support: HashMap<u64, Option<SupportRecord>>,
    /// The hands' last states.
    hands: super::hands::HandLog,
    /// The tracks whose depth series have been named and coloured (static, once per track).
    styled_series: HashSet<u64>,
    /// The same for their filtered depth (`--smooth`).
    styled_filtered: HashSet<u64>,
}

/// `cup #3` (label and track id).
fn unsolved_label(d: &DetectionRecord) -> String {
    let mut s = d.label.clone().unwrap_or_else(|| "object".to_owned());
    if let Some(id) = d.track_id {
        s.push_str(&format!(" #{id}"));
    }
    s
}

/// `cup #3 0.712 m ± 4 mm (desk)`, or why it has no distance.
pub fn box_label(d: &DetectionRecord, r: &ResultRecord) -> String {
    let mut s = unsolved_label(d);
    match (r.status, r.depth_m) {
        (Status::Ok, Some(depth)) => {
            match r.sigma_depth_m {
                Some(sigma) => {
                    s.push_str(&format!(" {}", crate::formats::distance_text(depth, sigma)));
                }
                None => s.push_str(&format!(" {depth:.3} m")),
            }
            match r.support {
                Some(SupportRecord::Desk) => s.push_str(" (desk)"),
                Some(SupportRecord::Air) => s.push_str(" (air)"),
                _ => {}
            }
        }
        _ => {
            s.push_str(": ");
            s.push_str(r.error.as_deref().unwrap_or("no result"));
        }
    }
    s
}

/// One frame into the video stream (started at the first frame, at its size): the samples that
/// are ready are logged first, each at its own frame's times.
fn video_frame(
    rec: &rerun::RecordingStream,
    tracks: &mut TrackState,
    img: &Frame,
    times: FrameTimes,
) -> Result<(), RerunError> {
    let encoder = match &mut tracks.video {
        Some(v) => v,
        None => {
            let v = H264Encoder::start([img.width_px, img.height_px], VIDEO_FPS)?;
            log_codec(rec)?;
            tracks.video.insert(v)
        }
    };
    encoder.log_ready(rec)?;
    encoder.push(img, times)
}

pub(super) fn log_frame(
    rec: &rerun::RecordingStream,
    scene: Option<&Scene>,
    f: &FrameLog,
    images: ImageMode,
    tracks: &mut TrackState,
) -> Result<(), RerunError> {
    if !f.results.is_empty() && f.detections.len() != f.results.len() {
        return Err(RerunError::FrameMismatch {
            frame: f.frame,
            detections: f.detections.len(),
            results: f.results.len(),
        });
    }
    let times = FrameTimes {
        frame: i64::try_from(f.frame).unwrap_or(i64::MAX),
        time_s: f.time_s,
        capture_time_unix_s: f.capture_time_unix_s,
    };
    if images == ImageMode::H264
        && let Some(img) = &f.image
    {
        video_frame(rec, tracks, img, times)?;
    }
    times.set(rec);
    if let Some(img) = &f.image {
        log_image(rec, img, images)?;
    }
    let mins: Vec<[f32; 2]> = f
        .detections
        .iter()
        .map(|d| [d.bbox_xyxy_px[0] as f32, d.bbox_xyxy_px[1] as f32])
        .collect();
    let sizes: Vec<[f32; 2]> = f
        .detections
        .iter()
        .map(|d| {
            [
                (d.bbox_xyxy_px[2] - d.bbox_xyxy_px[0]) as f32,
                (d.bbox_xyxy_px[3] - d.bbox_xyxy_px[1]) as f32,
            ]
        })
        .collect();
    let full: Vec<String> = if f.results.is_empty() {
        f.detections.iter().map(unsolved_label).collect()
    } else {
        f.detections
            .iter()
            .zip(&f.results)
            .map(|(d, r)| box_label(d, r))
            .collect()
    };
    let labels: Vec<String> = f
        .detections
        .iter()
        .enumerate()
        .map(|(i, d)| short_label(d, f.results.get(i)))
        .collect();
    let classes: Vec<u16> = if f.results.is_empty() {
        vec![Class::Unsolved as u16; f.detections.len()]
    } else {
        f.results.iter().map(|r| class_of(r) as u16).collect()
    };
    rec.log(
        "world/camera/image/detections",
        &rerun::Boxes2D::from_mins_and_sizes(mins, sizes)
            .with_labels(labels.clone())
            .with_class_ids(classes)
            .with_show_labels(true),
    )?;
    rec.log("world/camera/image/detections", &description(full.clone()))?;
    super::hands::log_hands(rec, f, &mut tracks.hands)?;

    let mut seen = HashSet::new();
    let mut untracked = Vec::new();
    let mut untracked_labels = Vec::new();
    let mut untracked_full = Vec::new();
    for (((d, r), label), text) in f.detections.iter().zip(&f.results).zip(&labels).zip(&full) {
        let Some(p) = r
            .point_in_world_m
            .filter(|p| p.iter().all(|v| v.is_finite()))
        else {
            continue;
        };
        let Some(id) = d.track_id else {
            untracked.push(f32x3(p));
            untracked_labels.push(label.clone());
            untracked_full.push(text.clone());
            continue;
        };
        seen.insert(id);
        track_events(rec, tracks, id, r.support)?;
        let base = format!("world/objects/{id}");
        rec.log(
            base.as_str(),
            &rerun::Points3D::new([f32x3(p)])
                .with_radii([rerun::Radius::new_scene_units(0.012)])
                .with_class_ids([class_of(r) as u16])
                .with_labels([label.as_str()]),
        )?;
        rec.log(base.as_str(), &description(vec![text.clone()]))?;
        let trail = tracks.trajectories.entry(id).or_default();
        trail.push_back(f32x3(p));
        while trail.len() > TRAJECTORY_POINTS {
            trail.pop_front();
        }
        rec.log(
            format!("{base}/trajectory").as_str(),
            &rerun::LineStrips3D::new([trail.iter().copied().collect::<Vec<_>>()])
                .with_class_ids([class_of(r) as u16])
                .with_radii([rerun::Radius::new_ui_points(1.0)])
                // The class's name ("on the desk") would sit beside the point's own label.
                .with_show_labels(false),
        )?;
        if let (Some(depth), Some(sigma), Some(s)) = (r.depth_m, r.sigma_depth_m, scene)
            && depth > 0.0
            && sigma.is_finite()
        {
            let c = s.world_from_camera.translation_m;
            let along = |k: f64| vec3::add(c, vec3::scale(vec3::sub(p, c), k));
            let (near, far) = (
                along(1.0 - 2.0 * sigma / depth),
                along(1.0 + 2.0 * sigma / depth),
            );
            rec.log(
                format!("{base}/uncertainty").as_str(),
                &rerun::LineStrips3D::new([[f32x3(near), f32x3(far)]])
                    .with_colors([rerun::Color::from_unmultiplied_rgba(255, 255, 255, 160)])
                    .with_radii([rerun::Radius::new_ui_points(2.0)]),
            )?;
        }
        smoothed(rec, scene, tracks, id, &base, r)?;
        if let Some(depth) = r.depth_m {
            let series = format!("{PLOTS_ENTITY}/depth_m/{id}");
            if tracks.styled_series.insert(id) {
                style_depth_series(rec, &series, id)?;
            }
            rec.log(series.as_str(), &rerun::Scalars::new([depth]))?;
            // ±2σ as two faint lines around it: the band the reading is good to.
            if let Some(sigma) = r.sigma_depth_m.filter(|s| s.is_finite()) {
                rec.log(
                    format!("{series}/plus_2_sigma").as_str(),
                    &rerun::Scalars::new([depth + 2.0 * sigma]),
                )?;
                rec.log(
                    format!("{series}/minus_2_sigma").as_str(),
                    &rerun::Scalars::new([depth - 2.0 * sigma]),
                )?;
            }
        }
    }
    rec.log(
        "world/objects/untracked",
        &rerun::Points3D::new(untracked)
            .with_radii([rerun::Radius::new_scene_units(0.012)])
            .with_labels(untracked_labels),
    )?;
    rec.log("world/objects/untracked", &description(untracked_full))?;
    for gone in tracks.seen_last_frame.difference(&seen) {
        rec.log(
            format!("world/objects/{gone}").as_str(),
            &rerun::Clear::recursive(),
        )?;
        tracks.trajectories.remove(gone);
        tracks.filtered.remove(gone);
        tracks.support.remove(gone);
        event(
            rec,
            rerun::TextLogLevel::WARN,
            format!("track #{gone} lost"),
        )?;
    }
    tracks.seen_last_frame = seen;
    Ok(())
}

/// A track's Kalman-filtered point beside the raw one (`--smooth`): `…/filtered` with its own
/// trajectory, its depth as `plots/depth_m/<id>/filtered` next to the raw series, and the
/// predicted motion end as `…/motion_end`.
fn smoothed(
    rec: &rerun::RecordingStream,
    scene: Option<&Scene>,
    tracks: &mut TrackState,
    id: u64,
    base: &str,
    r: &ResultRecord,
) -> Result<(), RerunError> {
    let finite = |p: &[f64; 3]| p.iter().all(|v| v.is_finite());
    let Some(p) = r.filtered_point_in_world_m.filter(finite) else {
        return Ok(());
    };
    rec.log(
        format!("{base}/filtered").as_str(),
        &rerun::Points3D::new([f32x3(p)])
            .with_radii([rerun::Radius::new_scene_units(0.008)])
            .with_colors([FILTERED_COLOR]),
    )?;
    let trail = tracks.filtered.entry(id).or_default();
    trail.push_back(f32x3(p));
    while trail.len() > TRAJECTORY_POINTS {
        trail.pop_front();
    }
    rec.log(
        format!("{base}/filtered/trajectory").as_str(),
        &rerun::LineStrips3D::new([trail.iter().copied().collect::<Vec<_>>()])
            .with_colors([FILTERED_COLOR])
            .with_radii([rerun::Radius::new_ui_points(1.5)]),
    )?;
    if let Some(s) = scene {
        // The camera's z of the point.
        let [_, _, depth] = s.world_from_camera.inverse_transform_point(p);
        let series = format!("{PLOTS_ENTITY}/depth_m/{id}/filtered");
        if tracks.styled_filtered.insert(id) {
            style_series(rec, &series, format!("#{id} filtered"), id, 255, 3.0)?;
        }
        rec.log(series.as_str(), &rerun::Scalars::new([depth]))?;
    }
    match r.motion_end_in_world_m.filter(finite) {
        Some(end) => {
            rec.log(
                format!("{base}/motion_end").as_str(),
                &rerun::Points3D::new([f32x3(end)])
                    .with_radii([rerun::Radius::new_scene_units(0.015)])
                    .with_colors([MOTION_END_COLOR])
                    .with_labels([format!("#{id} stops here")]),
            )?;
            // Its 1σ circle, level with the end point.
            if let Some(s) = r.sigma_motion_end_m.filter(|s| s.is_finite() && *s > 0.0) {
                let circle: Vec<[f32; 3]> = (0..=32)
                    .map(|i| {
                        let a = f64::from(i) / 32.0 * std::f64::consts::TAU;
                        f32x3([end[0] + s * a.cos(), end[1] + s * a.sin(), end[2]])
                    })
                    .collect();
                rec.log(
                    format!("{base}/motion_end/sigma").as_str(),
                    &rerun::LineStrips3D::new([circle])
                        .with_colors([MOTION_END_COLOR])
                        .with_radii([rerun::Radius::new_ui_points(1.0)]),
                )?;
            }
        }
        None => rec.log(
            format!("{base}/motion_end").as_str(),
            &rerun::Clear::recursive(),
        )?,
    }
    Ok(())
}

fn event(rec: &rerun::RecordingStream, level: &str, text: String) -> Result<(), RerunError> {
    rec.log(EVENTS_ENTITY, &rerun::TextLog::new(text).with_level(level))?;
    Ok(())
}

/// A calibration changed (the scene was re-logged).
pub(super) fn calibration_event(rec: &rerun::RecordingStream) -> Result<(), RerunError> {
    event(
        rec,
        rerun::TextLogLevel::INFO,
        "calibration changed".to_owned(),
    )
}

fn support_text(s: Option<SupportRecord>) -> &'static str {
    match s {
        Some(SupportRecord::Desk) => "desk",
        Some(SupportRecord::Air) => "air",
        _ => "unknown",
    }
}

/// Distinct colours for the tracks' depth series (Tableau 10), by track id.
const SERIES_COLOURS: [[u8; 3]; 10] = [
    [78, 121, 167],
    [242, 142, 43],
    [225, 87, 89],
    [118, 183, 178],
    [89, 161, 79],
    [237, 201, 72],
    [176, 122, 161],
    [255, 157, 167],
    [156, 117, 95],
    [186, 176, 172],
];

/// Name and colour a track's depth series and its ±2σ band (static, once): `#3` in the track's
/// colour, the band `#3 +2σ` / `#3 −2σ` in the same colour, faint and thin, so that hovering a
/// line says whose it is.
fn style_depth_series(
    rec: &rerun::RecordingStream,
    series: &str,
    id: u64,
) -> Result<(), RerunError> {
    style_series(rec, series, format!("#{id}"), id, 255, 2.0)?;
    for (child, sign) in [("plus_2_sigma", "+"), ("minus_2_sigma", "−")] {
        let band = format!("{series}/{child}");
        style_series(rec, &band, format!("#{id} {sign}2σ"), id, 110, 1.0)?;
    }
    Ok(())
}

/// One series' static style: its `name`, track `id`'s colour at opacity `alpha`, `width` points.
fn style_series(
    rec: &rerun::RecordingStream,
    entity: &str,
    name: String,
    id: u64,
    alpha: u8,
    width: f32,
) -> Result<(), RerunError> {
    let [r, g, b] = SERIES_COLOURS
        .get((id % SERIES_COLOURS.len() as u64) as usize)
        .copied()
        .unwrap_or([128, 128, 128]);
    rec.log_static(
        entity,
        &rerun::SeriesLines::new()
            .with_names([name])
            .with_colors([rerun::Color::from_unmultiplied_rgba(r, g, b, alpha)])
            .with_widths([width]),
    )?;
    Ok(())
}

/// A new track, or a track that went from the desk into the air or back.
fn track_events(
    rec: &rerun::RecordingStream,
    tracks: &mut TrackState,
    id: u64,
    support: Option<SupportRecord>,
) -> Result<(), RerunError> {
    match tracks.support.insert(id, support) {
        None => event(
            rec,
            rerun::TextLogLevel::INFO,
            format!("track #{id} appeared ({})", support_text(support)),
        ),
        Some(before) if before != support && support.is_some() && before.is_some() => event(
            rec,
            rerun::TextLogLevel::INFO,
            format!(
                "track #{id}: {} → {}",
                support_text(before),
                support_text(support)
            ),
        ),
        Some(_) => Ok(()),
    }
}
