//! A cell's clock offset from the motion itself (offline, where no Zenoh timestamps exist): the
//! shift of its stamps that puts its moving objects where a reference cell sees them at that
//! time. Cameras calibrated to one tag see a moving object at one world position at one instant;
//! with the cell's clock off by δ, its readings lag or lead the reference's along the motion.
//!
//! For a candidate δ, each of the cell's readings (stamp t) is compared with the reference's
//! position at t + δ, linearly interpolated between the two reference frames around it (each
//! side's nearest reading of the same label); the cost is the mean distance, each capped at
//! [`CAP_M`] (a reading the reference has no counterpart for weighs the cap, not more). δ is
//! searched over ±`max_s` on a 5 ms grid, then on a 0.5 ms grid around the best. Static objects
//! say nothing about δ: the estimate is kept only when every δ at least [`CONTRAST_AWAY_S`] from
//! the best costs [`MIN_CONTRAST`] times more (plus 2 mm) — else the motion does not fix it.

use super::CellFrame;

/// A reading farther than this from the reference's (metres) counts this much.
pub const CAP_M: f64 = 0.2;
/// Two reference frames farther apart than this (seconds) are not interpolated between.
pub const MAX_GAP_S: f64 = 0.25;
/// How far from the best δ (seconds) the cost must have risen for the estimate to count.
pub const CONTRAST_AWAY_S: f64 = 0.1;
/// By this factor (plus 2 mm).
pub const MIN_CONTRAST: f64 = 1.2;
/// The fewest readings compared at the best δ.
pub const MIN_MATCHED: usize = 20;

/// What the motion says about one cell's clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ClockEstimate {
    /// Add `offset_s` to the cell's stamps to put them on the reference's clock.
    Offset {
        /// Seconds.
        offset_s: f64,
        /// The mean capped distance at the best δ, metres.
        cost_m: f64,
        /// The lowest cost at least [`CONTRAST_AWAY_S`] from it, metres.
        away_cost_m: f64,
        /// Readings compared.
        matched: usize,
    },
    /// The objects did not move enough (or too few readings overlap) to tell.
    Unobservable {
        /// The best δ found, seconds (not used).
        best_s: f64,
        /// Readings compared there.
        matched: usize,
    },
}

/// Mean capped distance of `cell`'s readings, shifted by `delta_s`, from the reference's, and
/// how many readings had a reference on both sides.
fn cost(reference: &[CellFrame], cell: &[CellFrame], delta_s: f64) -> (f64, usize) {
    let (mut sum, mut n, mut matched) = (0.0, 0usize, 0usize);
    for f in cell {
        let t = f.stamp_s + delta_s;
        let after = reference.partition_point(|r| r.stamp_s < t);
        let (Some(a), Some(b)) = (
            after.checked_sub(1).and_then(|i| reference.get(i)),
            reference.get(after),
        ) else {
            continue;
        };
        let gap = b.stamp_s - a.stamp_s;
        if !(gap <= MAX_GAP_S) {
            continue;
        }
        let w = if gap > 0.0 {
            ((t - a.stamp_s) / gap).clamp(0.0, 1.0)
        } else {
            0.0
        };
        for o in &f.observations {
            let nearest = |frame: &CellFrame| {
                frame
                    .observations
                    .iter()
                    .filter(|r| r.label == o.label)
                    .map(|r| r.position.mean_m)
                    .min_by(|p, q| {
                        dist(*p, o.position.mean_m).total_cmp(&dist(*q, o.position.mean_m))
                    })
            };
            n += 1;
            let d = match (nearest(a), nearest(b)) {
                (Some(pa), Some(pb)) => {
                    matched += 1;
                    let p = [
                        pa[0] + w * (pb[0] - pa[0]),
                        pa[1] + w * (pb[1] - pa[1]),
                        pa[2] + w * (pb[2] - pa[2]),
                    ];
                    dist(p, o.position.mean_m).min(CAP_M)
                }
                _ => CAP_M,
            };
            sum += d;
        }
    }
    (
        if n == 0 {
            f64::INFINITY
        } else {
            sum / n as f64
        },
        matched,
    )
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// The offset of `cell`'s clock against `reference`'s, both in stamp order, searched within
/// ±`max_s` seconds.
pub fn estimate_offset(reference: &[CellFrame], cell: &[CellFrame], max_s: f64) -> ClockEstimate {
    let steps = (max_s / 0.005).round().max(1.0) as i64;
    let grid: Vec<(f64, f64, usize)> = (-steps..=steps)
        .map(|k| {
            let d = k as f64 * 0.005;
            let (c, m) = cost(reference, cell, d);
            (d, c, m)
        })
        .collect();
    let Some(&(coarse, _, _)) = grid.iter().min_by(|a, b| a.1.total_cmp(&b.1)) else {
        return ClockEstimate::Unobservable {
            best_s: 0.0,
            matched: 0,
        };
    };
    let (best_s, cost_m, matched) = (-10..=10)
        .map(|k| {
            let d = coarse + f64::from(k) * 0.0005;
            let (c, m) = cost(reference, cell, d);
            (d, c, m)
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap_or((coarse, f64::INFINITY, 0));
    let away_cost_m = grid
        .iter()
        .filter(|(d, _, _)| (d - best_s).abs() >= CONTRAST_AWAY_S)
        .map(|(_, c, _)| *c)
        .fold(f64::INFINITY, f64::min);
    let observable = matched >= MIN_MATCHED
        && cost_m.is_finite()
        && away_cost_m >= MIN_CONTRAST * cost_m + 0.002;
    if observable {
        ClockEstimate::Offset {
            offset_s: best_s,
            cost_m,
            away_cost_m,
            matched,
        }
    } else {
        ClockEstimate::Unobservable { best_s, matched }
    }
}

/// One cell's clock against ours: the least `receipt − publish` (ns) over its last samples —
/// the offset plus the network's least delay — by which its stamps are moved onto our clock.
#[derive(Debug, Default)]
pub struct ClockOffset {
    recent: std::collections::VecDeque<i64>,
}

impl ClockOffset {
    /// Add one sample's `receipt − publish`; the offset, seconds.
    pub fn update(&mut self, delta_ns: i64) -> f64 {
        self.recent.push_back(delta_ns);
        if self.recent.len() > 300 {
            self.recent.pop_front();
        }
        self.offset_s()
    }

    /// The offset, seconds (0 before any sample).
    pub fn offset_s(&self) -> f64 {
        self.recent.iter().min().map_or(0.0, |&d| d as f64 * 1e-9)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::fuse::{CellObservation, Gaussian};

    /// A cup going round a circle (period 4 s) and a box at rest, seen by one cell at 30 fps,
    /// its stamps `shift_s` late, with a fixed ±5 mm pattern of noise; or the box alone.
    fn cell(name: &str, shift_s: f64, moving: bool) -> Vec<CellFrame> {
        (0..150)
            .map(|i| {
                let t = f64::from(i) / 30.0;
                // A fixed pseudo-random ±5 mm (a hash of the frame and the cell).
                let h = (f64::from(i + 1) * (12.9898 + 3.1 * name.len() as f64)).sin() * 43_758.545;
                let wobble = 0.01 * (h.rem_euclid(1.0) - 0.5);
                let mut observations = vec![CellObservation {
                    cell_track_id: "1".to_owned(),
                    label: "box".to_owned(),
                    position: Gaussian {
                        mean_m: [0.35 + wobble, -0.25, 0.04],
                        covariance_m2: [[1e-4, 0.0, 0.0], [0.0, 1e-4, 0.0], [0.0, 0.0, 1e-4]],
                    },
                }];
                if moving {
                    let a = std::f64::consts::FRAC_PI_2 * t;
                    observations.push(CellObservation {
                        cell_track_id: "2".to_owned(),
                        label: "cup".to_owned(),
                        position: Gaussian {
                            mean_m: [0.2 * a.cos() + wobble, 0.2 * a.sin(), 0.05],
                            covariance_m2: [[1e-4, 0.0, 0.0], [0.0, 1e-4, 0.0], [0.0, 0.0, 1e-4]],
                        },
                    });
                }
                CellFrame {
                    cell: name.to_owned(),
                    stamp_s: 1000.0 + t + shift_s,
                    observations,
                }
            })
            .collect()
    }

    #[test]
    fn a_late_clock_is_found_from_the_motion() {
        let reference = cell("a", 0.0, true);
        for shift in [0.35, -0.8, 0.0, 0.0123] {
            let est = estimate_offset(&reference, &cell("bb", shift, true), 2.0);
            let ClockEstimate::Offset {
                offset_s, matched, ..
            } = est
            else {
                panic!("{shift}: {est:?}");
            };
            assert!((offset_s + shift).abs() < 0.005, "{shift}: {est:?}");
            assert!(matched >= 100, "{est:?}");
        }
    }

    #[test]
    fn objects_at_rest_say_nothing_about_the_clock() {
        let est = estimate_offset(&cell("a", 0.0, false), &cell("bb", 0.5, false), 2.0);
        assert!(matches!(est, ClockEstimate::Unobservable { .. }), "{est:?}");
        // No overlap in time at all.
        let est = estimate_offset(&cell("a", 0.0, true), &cell("bb", 30.0, true), 2.0);
        assert!(matches!(est, ClockEstimate::Unobservable { .. }), "{est:?}");
    }
}
