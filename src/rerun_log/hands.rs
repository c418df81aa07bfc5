//! Hands into the recording: each hand's skeleton and grasp point on the image
//! (`world/camera/image/hands`), its grasp point in 3D (`world/hands/<id>`, labelled with what
//! it does), and an event when a hand takes or lets go of an object or its object becomes ready
//! to be handed over.

use super::sdk as rerun;
use std::collections::{HashMap, HashSet};

use crate::detect::hand_landmarks::landmark::CONNECTIONS;
use crate::formats::{HandActivity, HandResultRecord};
use crate::rerun_log::blueprint::EVENTS_ENTITY;
use crate::rerun_log::{FrameLog, RerunError, f32x3};

/// Skeletons and grasp points.
const HAND_COLOR: rerun::Rgba32 = rerun::Rgba32::from_rgb(120, 220, 255);
/// A hand whose object is ready to be handed over.
const HANDOVER_COLOR: rerun::Rgba32 = rerun::Rgba32::from_rgb(255, 230, 40);

/// What the hands did last frame.
#[derive(Debug, Default)]
pub(super) struct HandLog {
    /// Each hand's holding track and readiness.
    last: HashMap<u64, (Option<u64>, bool)>,
    /// Whether the image had hands.
    had_skeletons: bool,
}

/// `hand #5 holding #7`, `hand #5 open`, …
fn state_text(id: Option<u64>, h: &HandResultRecord) -> String {
    let who = id.map_or_else(|| "hand".to_owned(), |id| format!("hand #{id}"));
    match h.activity() {
        HandActivity::HandoverReady(t) => format!("{who}: #{t} ready for handover"),
        HandActivity::Holding(t) => format!("{who} holding #{t}"),
        HandActivity::Open => format!("{who} open"),
        HandActivity::Closed => format!("{who} closed"),
    }
}

pub(super) fn log_hands(
    rec: &rerun::RecordingStream,
    f: &FrameLog,
    log: &mut HandLog,
) -> Result<(), RerunError> {
    let mut bones: Vec<Vec<[f32; 2]>> = Vec::new();
    let mut grasps: Vec<[f32; 2]> = Vec::new();
    let mut labels: Vec<String> = Vec::new();
    let mut colors: Vec<rerun::Rgba32> = Vec::new();
    let mut seen = HashSet::new();
    for (i, d) in f.detections.iter().enumerate() {
        let Some(hand) = &d.hand else { continue };
        let px = |p: &[f64; 2]| [p[0] as f32, p[1] as f32];
        for &(a, b) in &CONNECTIONS {
            if let (Some(pa), Some(pb)) = (hand.landmarks_px.get(a), hand.landmarks_px.get(b)) {
                bones.push(vec![px(pa), px(pb)]);
            }
        }
        let state = f.results.get(i).and_then(|r| r.hand.as_ref());
        let ready = state.is_some_and(|s| s.handover_ready);
        grasps.push(px(&hand.grasp_point_px));
        labels.push(match state {
            Some(s) => state_text(d.track_id, s),
            None => state_text(d.track_id, &HandResultRecord::detected(hand)),
        });
        colors.push(if ready { HANDOVER_COLOR } else { HAND_COLOR });
        let (Some(id), Some(s)) = (d.track_id, state) else {
            continue;
        };
        seen.insert(id);
        if let Some(p) = s
            .grasp_point_in_world_m
            .filter(|p| p.iter().all(|v| v.is_finite()))
        {
            rec.log(
                format!("world/hands/{id}").as_str(),
                &rerun::Points3D::new([f32x3(p)])
                    .with_radii([rerun::Radius::new_scene_units(0.012)])
                    .with_colors([if ready { HANDOVER_COLOR } else { HAND_COLOR }])
                    .with_labels([state_text(Some(id), s)]),
            )?;
        }
        let now = (s.holding_track_id, s.handover_ready);
        let before = log.last.insert(id, now).unwrap_or((None, false));
        if before.0 != now.0 {
            let text = match (before.0, now.0) {
                (_, Some(t)) => format!("hand #{id} took #{t}"),
                (Some(t), None) => format!("hand #{id} let go of #{t}"),
                (None, None) => continue,
            };
            event(rec, rerun::TextLogLevel::INFO, text)?;
        }
        if now.1 && !before.1 {
            event(rec, rerun::TextLogLevel::INFO, state_text(Some(id), s))?;
        }
    }
    if !bones.is_empty() {
        rec.log(
            "world/camera/image/hands",
            &rerun::LineStrips2D::new(bones)
                .with_colors([HAND_COLOR])
                .with_radii([rerun::Radius::new_ui_points(1.5)]),
        )?;
        rec.log(
            "world/camera/image/hands/grasp",
            &rerun::Points2D::new(grasps)
                .with_colors(colors)
                .with_radii([rerun::Radius::new_ui_points(5.0)])
                .with_labels(labels),
        )?;
        log.had_skeletons = true;
    } else if log.had_skeletons {
        rec.log("world/camera/image/hands", &rerun::Clear::recursive())?;
        log.had_skeletons = false;
    }
    let gone: Vec<u64> = log
        .last
        .keys()
        .filter(|id| !seen.contains(id))
        .copied()
        .collect();
    for id in gone {
        rec.log(
            format!("world/hands/{id}").as_str(),
            &rerun::Clear::recursive(),
        )?;
        log.last.remove(&id);
    }
    Ok(())
}

fn event(rec: &rerun::RecordingStream, level: &str, text: String) -> Result<(), RerunError> {
    rec.log(EVENTS_ENTITY, &rerun::TextLog::new(text).with_level(level))?;
    Ok(())
}
