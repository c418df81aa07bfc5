//! Hands across cameras: each cell's `/<cell>/hands` (one `Detection3D` per hand: its grasp point
//! with covariance, what it does — `hand_open`, `hand_closed`, `holding`, `handover_ready` — and
//! while holding, `track:<id>` of the object in the cell's own track ids) fused as the objects
//! are, by a [`Fuser`] of their own: a hand two cameras see is one hand, with one fused id.
//!
//! A fused hand does what the most advanced of its cells says (`handover_ready` > `holding` >
//! `hand_closed` > `hand_open`: the camera that sees the grip best decides), and holds the fused
//! object that cell's held track is associated with in the objects' fuser.

use std::collections::BTreeMap;

use super::{CellFrame, FuseConfig, FusedFrame, FusedObject, Fuser};

/// The label every hand is fused under (what a hand does changes from frame to frame and from
/// camera to camera; it is carried beside).
pub const HAND_LABEL: &str = "hand";

/// The first fused hand's track id: hands are numbered apart from the objects (from 1).
pub const HAND_FIRST_ID: u64 = 1_000_001;

/// What a hand does, in the order of how far a grasp has got.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Activity {
    /// `hand_open`.
    Open,
    /// `hand_closed`.
    Closed,
    /// `holding` an object.
    Holding,
    /// `handover_ready`: holding it out, still.
    HandoverReady,
}

impl Activity {
    /// From a `/<cell>/hands` class id.
    pub fn from_class_id(class_id: &str) -> Option<Self> {
        Some(match class_id {
            "hand_open" => Self::Open,
            "hand_closed" => Self::Closed,
            "holding" => Self::Holding,
            "handover_ready" => Self::HandoverReady,
            _ => return None,
        })
    }

    /// The class id.
    pub fn class_id(self) -> &'static str {
        match self {
            Self::Open => "hand_open",
            Self::Closed => "hand_closed",
            Self::Holding => "holding",
            Self::HandoverReady => "handover_ready",
        }
    }
}

/// One cell's reading of what one hand does.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HandState {
    /// What it does.
    pub activity: Activity,
    /// The object it holds, by the cell's own track id.
    pub holds: Option<String>,
}

/// One cell's hands frame: the hands as observations (label [`HAND_LABEL`], the cell's hand
/// track ids), and each one's state by that id.
#[derive(Debug, Clone, PartialEq)]
pub struct HandsFrame {
    /// The positions.
    pub frame: CellFrame,
    /// What each hand does, by its `cell_track_id`.
    pub states: BTreeMap<String, HandState>,
}

/// One fused hand.
#[derive(Debug, Clone, PartialEq)]
pub struct FusedHand {
    /// Its fused track (label [`HAND_LABEL`]).
    pub hand: FusedObject,
    /// What it does.
    pub activity: Activity,
    /// The fused object it holds.
    pub holding_track_id: Option<u64>,
}

/// The hands' fuser.
#[derive(Debug, Clone)]
pub struct HandFuser {
    fuser: Fuser,
    /// The newest state of each (cell, hand track id).
    states: BTreeMap<(String, String), HandState>,
}

impl HandFuser {
    /// With the objects' settings.
    pub fn new(config: FuseConfig) -> Self {
        Self {
            fuser: Fuser::with_first_id(config, HAND_FIRST_ID),
            states: BTreeMap::new(),
        }
    }

    /// Take one cell's hands frame; on a frame of the hands' pace cell, the fused hands, each held
    /// object's id taken from `objects`.
    pub fn push(
        &mut self,
        hands: HandsFrame,
        objects: &Fuser,
    ) -> Option<(FusedFrame, Vec<FusedHand>)> {
        let cell = hands.frame.cell.clone();
        for (id, state) in hands.states {
            self.states.insert((cell.clone(), id), state);
        }
        let fused = self.fuser.push(hands.frame)?;
        let out = fused
            .objects
            .iter()
            .map(|h| {
                let ids = self.fuser.cell_ids(h.track_id);
                // The most advanced state among the cells that see it now.
                let best = h
                    .cells
                    .iter()
                    .filter_map(|c| {
                        let id = ids?.get(c)?;
                        Some((c, self.states.get(&(c.clone(), id.clone()))?))
                    })
                    .max_by_key(|(_, s)| s.activity);
                FusedHand {
                    hand: h.clone(),
                    activity: best.map_or(Activity::Open, |(_, s)| s.activity),
                    holding_track_id: best.and_then(|(c, s)| {
                        s.holds
                            .as_deref()
                            .and_then(|held| objects.track_of(c, held))
                    }),
                }
            })
            .collect();
        Some((fused, out))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing)]
    use super::*;
    use crate::fuse::{CellObservation, Gaussian};

    fn seen(cell: &str, id: &str, label: &str, p: [f64; 3], t: f64) -> CellFrame {
        CellFrame {
            cell: cell.to_owned(),
            stamp_s: t,
            observations: vec![CellObservation {
                cell_track_id: id.to_owned(),
                label: label.to_owned(),
                position: Gaussian {
                    mean_m: p,
                    covariance_m2: [[1e-4, 0.0, 0.0], [0.0, 1e-4, 0.0], [0.0, 0.0, 1e-4]],
                },
            }],
        }
    }

    /// Two cameras each see the cup (their own ids 7 and 3) and the hand holding it (their own
    /// hand ids 1 and 9); camera a sees it holding the cup, b only a closed hand: one fused
    /// hand, holding the one fused cup.
    #[test]
    fn a_hand_two_cameras_see_is_one_hand_holding_the_fused_object() {
        let config = FuseConfig::default();
        let mut objects = Fuser::new(config);
        let mut hands = HandFuser::new(config);
        let mut last = None;
        for k in 0..10 {
            let t = 100.0 + f64::from(k) / 30.0;
            objects.push_all(vec![
                seen("a", "7", "cup", [0.5, 0.0, 0.1], t),
                seen("b", "3", "cup", [0.51, 0.005, 0.1], t),
            ]);
            let state = |activity, holds: Option<&str>| HandState {
                activity,
                holds: holds.map(str::to_owned),
            };
            for (cell, id, p, s) in [
                (
                    "a",
                    "1",
                    [0.5, 0.02, 0.14],
                    state(Activity::Holding, Some("7")),
                ),
                (
                    "b",
                    "9",
                    [0.505, 0.025, 0.14],
                    state(Activity::Closed, None),
                ),
            ] {
                let frame = HandsFrame {
                    frame: seen(cell, id, HAND_LABEL, p, t),
                    states: BTreeMap::from([(id.to_owned(), s)]),
                };
                if let Some(out) = hands.push(frame, &objects) {
                    last = Some(out);
                }
            }
        }
        let (frame, fused) = last.unwrap();
        assert_eq!(fused.len(), 1, "{frame:?}");
        let cup = objects.track_of("b", "3").unwrap();
        assert_eq!(objects.track_of("a", "7"), Some(cup));
        assert_eq!(fused[0].activity, Activity::Holding);
        assert_eq!(fused[0].holding_track_id, Some(cup));
        assert_eq!(fused[0].hand.cells, ["a", "b"]);
        assert_eq!(fused[0].hand.track_id, HAND_FIRST_ID);
        assert_eq!(
            Activity::from_class_id("handover_ready"),
            Some(Activity::HandoverReady)
        );
        assert_eq!(Activity::from_class_id("wave"), None);
        assert!(Activity::HandoverReady > Activity::Holding && Activity::Closed > Activity::Open);
    }
}
