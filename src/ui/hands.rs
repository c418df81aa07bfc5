//! Hands on the image: each `hand` box's skeleton (the landmark model's 21 keypoints), its grasp
//! point, and what the hand does — open, closed, holding a track, *handover ready* (the
//! [`crate::solver::handover`] rules, run over the open sequence or on each live frame).

use egui::{Painter, Stroke};

use crate::detect::hand_landmarks::landmark::CONNECTIONS;
use crate::formats::{FrameRecord, HandResultRecord, ResultRecord};
use crate::solver::Solver;
use crate::ui::{App, theme};

/// Every frame's hand states, in detection order (`None`: not a hand with landmarks).
pub type HandStates = Vec<Vec<Option<HandResultRecord>>>;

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
                .into_iter()
                .map(|r| r.hand)
                .collect()
        })
        .collect()
}

/// What the label under a hand says.
pub fn hand_text(open: bool, state: Option<&HandResultRecord>) -> String {
    match state {
        Some(s) if s.handover_ready => format!(
            "handover ready (#{})",
            s.holding_track_id.map_or("—".to_owned(), |t| t.to_string())
        ),
        Some(HandResultRecord {
            holding_track_id: Some(t),
            ..
        }) => format!("holding #{t}"),
        _ if open => "open".to_owned(),
        _ => "closed".to_owned(),
    }
}

/// Draw the hands of the frame on screen: skeletons, grasp points, states.
pub(crate) fn hands_overlay_ui(painter: &Painter, app: &App, record: &FrameRecord) {
    let states: Option<Vec<Option<HandResultRecord>>> = match &app.work.live {
        Some(run) => Some(rows_hands(&run.rows)),
        None => app
            .current_record_index()
            .and_then(|i| app.work.hand_states.get(i))
            .cloned(),
    };
    let v = &app.work.view;
    let bone = Stroke::new(theme::THIN_STROKE_WIDTH * 2.0, theme::HAND);
    for (i, d) in record.detections.iter().enumerate() {
        let Some(hand) = &d.hand else { continue };
        let state = states
            .as_ref()
            .and_then(|s| s.get(i))
            .and_then(Option::as_ref);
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

/// Put a frame's hand states (from [`hand_states`]) on its result rows, and on each held object's
/// row the hand holding it, as `solve` writes them.
pub fn merge_hand_states(
    rows: &mut [ResultRecord],
    record: &FrameRecord,
    states: &[Option<HandResultRecord>],
) {
    if rows.len() != record.detections.len() {
        return;
    }
    for (row, state) in rows.iter_mut().zip(states) {
        row.hand.clone_from(state);
    }
    for (d, state) in record.detections.iter().zip(states) {
        let (Some(hand_id), Some(held)) =
            (d.track_id, state.as_ref().and_then(|s| s.holding_track_id))
        else {
            continue;
        };
        for (od, row) in record.detections.iter().zip(rows.iter_mut()) {
            if od.track_id == Some(held) && !od.is_hand() {
                row.held_by_track_id = Some(hand_id);
            }
        }
    }
}

/// The hand states of one frame's rows.
fn rows_hands(rows: &[ResultRecord]) -> Vec<Option<HandResultRecord>> {
    rows.iter().map(|r| r.hand.clone()).collect()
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
