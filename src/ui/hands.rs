//! Hands on the image: each `hand` box's skeleton (the landmark model's 21 keypoints), its grasp
//! point, and what the hand does — open, closed, holding a track, *handover ready* (the
//! [`crate::solver::handover`] rules, run over the open sequence or on each live frame).

use egui::{Painter, Stroke};

use crate::detect::hand_landmarks::landmark::CONNECTIONS;
use crate::formats::{FrameRecord, HandActivity, HandResultRecord, ResultRecord};
use crate::solver::Solver;
use crate::ui::{App, theme};

/// One row's part of the hold rules, as the results rows carry it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct HandRow {
    /// A hand row's state (`None`: not a hand with landmarks).
    pub hand: Option<HandResultRecord>,
    /// An object row: the hand holding it.
    pub held_by_track_id: Option<u64>,
}

impl HandRow {
    fn of(row: &ResultRecord) -> Self {
        Self {
            hand: row.hand.clone(),
            held_by_track_id: row.held_by_track_id,
        }
    }
}

/// Every frame's hand rows, in detection order.
pub type HandStates = Vec<Vec<HandRow>>;

/// The hold and handover rules over `frames` in order (`fps` gives the time of a frame without
/// `time_s`); empty when no frame has a hand with landmarks.
pub fn hand_states(
    calibration: &crate::solver::Calibration,
    frames: &[FrameRecord],
    fps: f64,
) -> HandStates {
    if !frames
        .iter()
        .any(|f| f.detections.iter().any(|d| d.hand.is_some()))
    {
        return Vec::new();
    }
    let mut solver = Solver::new(calibration.clone());
    frames
        .iter()
        .map(|f| {
            let mut f = f.clone();
            if f.time_s.is_none() && fps > 0.0 {
                f.time_s = Some(f.frame as f64 / fps);
            }
            crate::formats::solve_record(&mut solver, &f)
                .iter()
                .map(HandRow::of)
                .collect()
        })
        .collect()
}

/// What the label under a hand says.
pub fn hand_text(open: bool, state: Option<&HandResultRecord>) -> String {
    let activity = match state {
        Some(s) => s.activity(),
        None if open => HandActivity::Open,
        None => HandActivity::Closed,
    };
    match activity {
        HandActivity::HandoverReady(t) => format!("handover ready (#{t})"),
        HandActivity::Holding(t) => format!("holding #{t}"),
        HandActivity::Open => "open".to_owned(),
        HandActivity::Closed => "closed".to_owned(),
    }
}

/// Draw the hands of the frame on screen: skeletons, grasp points, states.
pub(crate) fn hands_overlay_ui(painter: &Painter, app: &App, record: &FrameRecord) {
    // The rows of the frame on screen: the live run's, or the open sequence's (not copied).
    let offline = app
        .current_record_index()
        .and_then(|i| app.work.hand_states.get(i));
    let state_of = |i: usize| -> Option<&HandResultRecord> {
        match &app.work.live {
            Some(run) => run.rows.get(i).and_then(|r| r.hand.as_ref()),
            None => offline.and_then(|s| s.get(i)).and_then(|r| r.hand.as_ref()),
        }
    };
    let v = &app.work.view;
    let bone = Stroke::new(theme::THIN_STROKE_WIDTH * 2.0, theme::HAND);
    for (i, d) in record.detections.iter().enumerate() {
        let Some(hand) = &d.hand else { continue };
        let state = state_of(i);
        for &(a, b) in &CONNECTIONS {
            if let (Some(pa), Some(pb)) = (hand.landmarks_px.get(a), hand.landmarks_px.get(b)) {
                painter.line_segment([v.screen_from_image(*pa), v.screen_from_image(*pb)], bone);
            }
        }
        for p in &hand.landmarks_px {
            painter.circle_filled(
                v.screen_from_image(*p),
                theme::CONTACT_RADIUS * 0.7,
                theme::HAND,
            );
        }
        let ready = state.is_some_and(|s| s.handover_ready);
        let color = if ready { theme::HANDOVER } else { theme::HAND };
        let grasp = v.screen_from_image(hand.grasp_point_px);
        painter.circle_stroke(
            grasp,
            theme::CONTACT_RADIUS * 2.0,
            Stroke::new(theme::BOX_STROKE_WIDTH, color),
        );
        painter.text(
            grasp + egui::vec2(theme::CONTACT_RADIUS * 2.5, theme::CONTACT_RADIUS * 2.5),
            egui::Align2::LEFT_TOP,
            hand_text(hand.open, state),
            egui::FontId::proportional(theme::LABEL_FONT_SIZE),
            color,
        );
    }
}

/// Put a frame's hand rows (from [`hand_states`]) on its result rows, as `solve` writes them.
pub fn merge_hand_states(rows: &mut [ResultRecord], states: &[HandRow]) {
    if rows.len() != states.len() {
        return;
    }
    for (row, state) in rows.iter_mut().zip(states) {
        row.hand.clone_from(&state.hand);
        row.held_by_track_id = state.held_by_track_id;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_label_says_the_strongest_state() {
        let mut s = HandResultRecord {
            open: false,
            grasp_point_px: [0.0; 2],
            grasp_point_in_world_m: None,
            holding_track_id: None,
            handover_ready: false,
            handover_point_in_world_m: None,
        };
        assert_eq!(hand_text(true, None), "open");
        assert_eq!(hand_text(false, Some(&s)), "closed");
        s.holding_track_id = Some(4);
        assert_eq!(hand_text(false, Some(&s)), "holding #4");
        s.handover_ready = true;
        assert_eq!(hand_text(false, Some(&s)), "handover ready (#4)");
    }
}
