//! `deskrange fuse`: many cameras' objects in one world. Each cell (one camera, one `deskrange
//! live`, all calibrated to the same tag: `[tag] world = "tag"`) sends its Detection3DArray; the
//! fuser matches the frames by their capture stamps, associates the cells' objects across cameras
//! by 3D distance gated by their covariances (Mahalanobis, labels alike), fuses each object by
//! inverse-covariance weighting and keeps one fused track per object with its own id — one that
//! survives an object seen by one camera only (the others occluded) and the cells' own ids
//! changing.
//!
//! This module is pure: [`Fuser::push`] takes one cell's frame and, on the frames of the fastest
//! cell, gives a fused frame. The inputs (`mcap_in`: recordings; `zenoh_in`: live) and the outputs
//! are the CLI's (`cli/fuse.rs`), through this one code path.

#[cfg(feature = "cli")]
pub mod cameras;
pub mod clock;
mod gaussian;
pub mod hands;
#[cfg(feature = "cli")]
pub mod live_cameras;
#[cfg(feature = "cli")]
pub mod live_in;
#[cfg(feature = "cli")]
pub mod mcap_in;
#[cfg(feature = "cli")]
pub mod output;

use std::collections::{BTreeMap, VecDeque};

pub use gaussian::{Gaussian, chi2_3dof_99};

/// One object one cell reports in one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct CellObservation {
    /// The cell's own track id (`Detection3D.id`), empty when untracked.
    pub cell_track_id: String,
    /// The class.
    pub label: String,
    /// Where, in the shared World (or robot) frame, with its 3×3 covariance, m².
    pub position: Gaussian,
}

/// One cell's frame.
#[derive(Debug, Clone, PartialEq)]
pub struct CellFrame {
    /// The cell's name (its topics' prefix).
    pub cell: String,
    /// The capture stamp, seconds (UTC since the Unix epoch where the cell knows it).
    pub stamp_s: f64,
    /// Its objects (an empty frame is a heartbeat: the cell saw nothing).
    pub observations: Vec<CellObservation>,
}

/// Settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FuseConfig {
    /// A cell whose newest frame is older than this (seconds, on the stamps' clock) is left out
    /// of a fused frame, and comes back with its next frame.
    pub cell_timeout_s: f64,
    /// A fused track unseen by every cell for longer than this (seconds) is dropped.
    pub track_memory_s: f64,
    /// The fastest an object may move (m/s): a track's covariance grows by this × the time since
    /// it was seen, squared, before it is gated against new observations.
    pub max_speed_m_s: f64,
    /// The Mahalanobis gate, squared (χ² with 3 degrees of freedom; 11.34 = 99 %).
    pub gate_chi2: f64,
    /// The window over which each cell's frame rate is counted, seconds.
    pub rate_window_s: f64,
    /// How far apart two cameras' points of one object may be beyond their covariances (m):
    /// each camera reports the part it sees (the contact point is the front edge of the
    /// footprint as *it* sees it), so two cameras on either side of an 8 cm cup report points
    /// up to its width apart. Added (squared, on each axis) to the association gate only, not to
    /// the fused covariance.
    pub object_extent_m: f64,
}

impl Default for FuseConfig {
    fn default() -> Self {
        Self {
            cell_timeout_s: 0.5,
            track_memory_s: 1.0,
            max_speed_m_s: 1.5,
            gate_chi2: chi2_3dof_99(),
            rate_window_s: 2.0,
            object_extent_m: 0.05,
        }
    }
}

/// One fused object.
#[derive(Debug, Clone, PartialEq)]
pub struct FusedObject {
    /// The fused track's id (not any cell's).
    pub track_id: u64,
    /// The class.
    pub label: String,
    /// The fused position and its covariance.
    pub position: Gaussian,
    /// The cells that saw it in this frame, by name.
    pub cells: Vec<String>,
}

/// One fused frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FusedFrame {
    /// Fused frame number, from 0.
    pub frame: u64,
    /// The stamp of the cell frame that paced it, seconds.
    pub stamp_s: f64,
    /// The cells that took part (fresh within [`FuseConfig::cell_timeout_s`]).
    pub cells: Vec<String>,
    /// The objects.
    pub objects: Vec<FusedObject>,
}

#[derive(Debug, Clone)]
struct Track {
    id: u64,
    label: String,
    position: Gaussian,
    /// Its velocity from the fused positions (an average of the last few), m/s: an observation
    /// taken `dt` before the fused frame is moved forward by it.
    velocity_m_s: [f64; 3],
    /// The cells its last fused position came from: the velocity is measured only between
    /// positions from the same cells (another camera joining moves the fused point by its own
    /// error, which is no motion).
    last_cells: Vec<String>,
    last_seen_s: f64,
    /// The cells' track ids last associated with it.
    cell_ids: BTreeMap<String, String>,
}

/// The fuser's state.
#[derive(Debug, Clone)]
pub struct Fuser {
    config: FuseConfig,
    latest: BTreeMap<String, CellFrame>,
    stamps: BTreeMap<String, VecDeque<f64>>,
    tracks: Vec<Track>,
    next_id: u64,
    frame: u64,
    newest_s: f64,
    pace: Option<String>,
}

impl Fuser {
    /// No cell seen yet.
    pub fn new(config: FuseConfig) -> Self {
        Self::with_first_id(config, 1)
    }

    /// A fuser whose track ids start at `first_id` (the hands' fuser: ids apart from the
    /// objects').
    pub fn with_first_id(config: FuseConfig, first_id: u64) -> Self {
        Self {
            config,
            latest: BTreeMap::new(),
            stamps: BTreeMap::new(),
            tracks: Vec::new(),
            next_id: first_id,
            frame: 0,
            newest_s: f64::NEG_INFINITY,
            pace: None,
        }
    }

    /// The settings.
    pub fn config(&self) -> &FuseConfig {
        &self.config
    }

    /// The cells' own track ids last associated with fused track `track_id`, by cell.
    pub fn cell_ids(&self, track_id: u64) -> Option<&BTreeMap<String, String>> {
        self.tracks
            .iter()
            .find(|t| t.id == track_id)
            .map(|t| &t.cell_ids)
    }

    /// The fused track cell `cell`'s track `cell_track_id` was last associated with.
    pub fn track_of(&self, cell: &str, cell_track_id: &str) -> Option<u64> {
        self.tracks
            .iter()
            .find(|t| t.cell_ids.get(cell).is_some_and(|id| id == cell_track_id))
            .map(|t| t.id)
    }

    /// The cell whose frames pace the fused stream: the fastest (most frames in the last
    /// [`FuseConfig::rate_window_s`]). It keeps the pace until it falls silent for
    /// [`FuseConfig::cell_timeout_s`] or another cell sends a quarter more frames (cells at the
    /// same rate do not take turns).
    pub fn pace_cell(&self) -> Option<&str> {
        self.pace.as_deref()
    }

    fn update_pace(&mut self) {
        let count = |c: &str| self.stamps.get(c).map_or(0, VecDeque::len);
        let fastest = self
            .stamps
            .iter()
            .max_by(|a, b| a.1.len().cmp(&b.1.len()).then_with(|| b.0.cmp(a.0)))
            .map(|(c, _)| c.clone());
        let stale = self.pace.as_ref().is_none_or(|p| {
            self.latest
                .get(p)
                .is_none_or(|f| self.newest_s - f.stamp_s > self.config.cell_timeout_s)
        });
        if let Some(f) = fastest {
            let current = self.pace.as_deref().map_or(0, count);
            if stale || 4 * count(&f) > 5 * current + 4 {
                self.pace = Some(f);
            }
        }
    }

    /// Take one cell's frame (in stamp order across cells, as a merged stream gives them); on a
    /// frame of the pace cell, the fused frame. A frame older than one already fused for its cell
    /// (a reordered or repeated message) is ignored.
    pub fn push(&mut self, frame: CellFrame) -> Option<FusedFrame> {
        self.push_all(vec![frame])
    }

    /// Take frames of several cells captured together (a recording's frames with one stamp):
    /// all of them are in the fused frame that the pace cell's among them gives.
    pub fn push_all(&mut self, frames: Vec<CellFrame>) -> Option<FusedFrame> {
        let mut taken = Vec::new();
        for frame in frames {
            self.take(frame, &mut taken);
        }
        self.update_pace();
        let pace = self.pace.as_deref()?;
        let stamp_s = taken
            .iter()
            .filter(|(c, _)| c == pace)
            .map(|(_, t)| *t)
            .reduce(f64::max)?;
        Some(self.fuse_at(stamp_s))
    }

    /// Store one frame, and note its cell and stamp in `taken` (unless it is stale, repeated
    /// or not finite).
    fn take(&mut self, frame: CellFrame, taken: &mut Vec<(String, f64)>) {
        if !frame.stamp_s.is_finite() {
            return;
        }
        if let Some(prev) = self.latest.get(&frame.cell)
            && frame.stamp_s <= prev.stamp_s
        {
            return;
        }
        self.newest_s = self.newest_s.max(frame.stamp_s);
        let window = self.config.rate_window_s;
        let newest = self.newest_s;
        let stamps = self.stamps.entry(frame.cell.clone()).or_default();
        stamps.push_back(frame.stamp_s);
        for s in self.stamps.values_mut() {
            while s.front().is_some_and(|&t| t < newest - window) {
                s.pop_front();
            }
        }
        let cell = frame.cell.clone();
        let stamp_s = frame.stamp_s;
        self.latest.insert(cell.clone(), frame);
        taken.push((cell, stamp_s));
    }

    /// The fused frame at `t_s` from each cell's newest frame.
    fn fuse_at(&mut self, t_s: f64) -> FusedFrame {
        let timeout = self.config.cell_timeout_s;
        let fresh: Vec<&CellFrame> = self
            .latest
            .values()
            .filter(|f| (t_s - f.stamp_s).abs() <= timeout)
            .collect();
        let cells: Vec<String> = fresh.iter().map(|f| f.cell.clone()).collect();
        // Every observation, with its cell and how long before this frame it was taken.
        let obs: Vec<Obs> = fresh
            .iter()
            .flat_map(|f| {
                f.observations
                    .iter()
                    .filter(|o| o.position.is_valid())
                    .map(|o| Obs {
                        cell: f.cell.clone(),
                        age_s: t_s - f.stamp_s,
                        o: o.clone(),
                    })
            })
            .collect();
        self.tracks
            .retain(|t| t_s - t.last_seen_s <= self.config.track_memory_s);
        let assigned = self.associate(&obs, t_s);
        // Fuse each track's observations; new tracks for the rest, grouped across cells.
        let mut objects = Vec::new();
        let mut by_track: BTreeMap<usize, Vec<&Obs>> = BTreeMap::new();
        let mut free: Vec<&Obs> = Vec::new();
        for (ob, a) in obs.iter().zip(&assigned) {
            match a {
                Some(t) => by_track.entry(*t).or_default().push(ob),
                None => free.push(ob),
            }
        }
        for group in self.group_new(&free) {
            let Some(first) = group.first() else {
                continue;
            };
            let id = self.next_id;
            self.next_id += 1;
            self.tracks.push(Track {
                id,
                label: first.o.label.clone(),
                position: first.o.position,
                velocity_m_s: [0.0; 3],
                last_cells: Vec::new(),
                last_seen_s: t_s,
                cell_ids: BTreeMap::new(),
            });
            by_track.insert(self.tracks.len() - 1, group);
        }
        for (t, members) in by_track {
            let Some(track) = self.tracks.get_mut(t) else {
                continue;
            };
            let parts: Vec<Gaussian> = members
                .iter()
                .map(|m| moved(&m.o.position, track.velocity_m_s, m.age_s))
                .collect();
            let Some(fused) = Gaussian::fuse(&parts) else {
                continue;
            };
            let mut seen_by = Vec::new();
            for m in &members {
                if !m.o.cell_track_id.is_empty() {
                    track
                        .cell_ids
                        .insert(m.cell.clone(), m.o.cell_track_id.clone());
                }
                seen_by.push(m.cell.clone());
            }
            seen_by.sort();
            seen_by.dedup();
            let dt = t_s - track.last_seen_s;
            if seen_by != track.last_cells {
                track.velocity_m_s = track.velocity_m_s.map(|v| 0.5 * v);
            } else if dt > 0.0 {
                let mut v = track.velocity_m_s;
                for ((v, now), before) in v.iter_mut().zip(fused.mean_m).zip(track.position.mean_m)
                {
                    *v = 0.7 * *v + 0.3 * (now - before) / dt;
                }
                track.velocity_m_s = v;
            }
            track.last_cells.clone_from(&seen_by);
            track.position = fused;
            track.last_seen_s = t_s;
            objects.push(FusedObject {
                track_id: track.id,
                label: track.label.clone(),
                position: fused,
                cells: seen_by,
            });
        }
        objects.sort_by_key(|o| o.track_id);
        let frame = self.frame;
        self.frame += 1;
        FusedFrame {
            frame,
            stamp_s: t_s,
            cells,
            objects,
        }
    }

    /// Each observation's track: first by the cell's own track id where it was associated
    /// before (and still gates), then by the smallest Mahalanobis distance within the gate (one
    /// observation per cell per track, labels alike).
    fn associate(&self, obs: &[Obs], t_s: f64) -> Vec<Option<usize>> {
        let mut out: Vec<Option<usize>> = vec![None; obs.len()];
        let mut taken: Vec<(usize, String)> = Vec::new();
        let predicted: Vec<Gaussian> = self
            .tracks
            .iter()
            .map(|t| {
                let grow = self.config.max_speed_m_s * (t_s - t.last_seen_s).max(0.0);
                t.position
                    .inflated(grow * grow + self.config.object_extent_m.powi(2))
            })
            .collect();
        let gates = |ob: &Obs, t: usize| -> Option<f64> {
            let track = self.tracks.get(t)?;
            if track.label != ob.o.label {
                return None;
            }
            let at_frame = moved(&ob.o.position, track.velocity_m_s, ob.age_s);
            let d2 = predicted.get(t)?.mahalanobis2(&at_frame)?;
            (d2 <= self.config.gate_chi2).then_some(d2)
        };
        // The cells' own ids.
        for (ob, slot) in obs.iter().zip(out.iter_mut()) {
            if ob.o.cell_track_id.is_empty() {
                continue;
            }
            let known = self
                .tracks
                .iter()
                .position(|t| t.cell_ids.get(&ob.cell) == Some(&ob.o.cell_track_id));
            if let Some(t) = known
                && gates(ob, t).is_some()
                && !taken.contains(&(t, ob.cell.clone()))
            {
                *slot = Some(t);
                taken.push((t, ob.cell.clone()));
            }
        }
        // The rest, nearest pairs first.
        let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
        for (i, (ob, slot)) in obs.iter().zip(&out).enumerate() {
            if slot.is_some() {
                continue;
            }
            for t in 0..self.tracks.len() {
                if let Some(d2) = gates(ob, t) {
                    pairs.push((d2, i, t));
                }
            }
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (_, i, t) in pairs {
            let (Some(ob), Some(slot)) = (obs.get(i), out.get_mut(i)) else {
                continue;
            };
            if slot.is_none() && !taken.contains(&(t, ob.cell.clone())) {
                *slot = Some(t);
                taken.push((t, ob.cell.clone()));
            }
        }
        out
    }

    /// The unassigned observations grouped into new objects: pairs from different cells within
    /// the gate of each other, nearest first, each group one observation per cell.
    fn group_new<'a>(&self, free: &[&'a Obs]) -> Vec<Vec<&'a Obs>> {
        let extent = self.config.object_extent_m.powi(2);
        let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
        for (i, a) in free.iter().enumerate() {
            for (j, b) in free.iter().enumerate().skip(i + 1) {
                if a.cell == b.cell || a.o.label != b.o.label {
                    continue;
                }
                if let Some(d2) = a.o.position.inflated(extent).mahalanobis2(&b.o.position)
                    && d2 <= self.config.gate_chi2
                {
                    pairs.push((d2, i, j));
                }
            }
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        // Each free observation's group, by index into `groups`.
        let mut group_of: Vec<Option<usize>> = vec![None; free.len()];
        let mut groups: Vec<Vec<usize>> = Vec::new();
        let cell = |k: usize| free.get(k).map(|o| o.cell.as_str());
        for (_, i, j) in pairs {
            let (gi, gj) = (
                group_of.get(i).copied().flatten(),
                group_of.get(j).copied().flatten(),
            );
            match (gi, gj) {
                (None, None) => {
                    groups.push(vec![i, j]);
                    let g = groups.len() - 1;
                    for k in [i, j] {
                        if let Some(slot) = group_of.get_mut(k) {
                            *slot = Some(g);
                        }
                    }
                }
                (Some(g), None) | (None, Some(g)) => {
                    let k = if gi.is_some() { j } else { i };
                    let Some(members) = groups.get_mut(g) else {
                        continue;
                    };
                    if !members.iter().any(|&m| cell(m) == cell(k)) {
                        members.push(k);
                        if let Some(slot) = group_of.get_mut(k) {
                            *slot = Some(g);
                        }
                    }
                }
                (Some(_), Some(_)) => {}
            }
        }
        for (k, g) in group_of.iter().enumerate() {
            if g.is_none() {
                groups.push(vec![k]);
            }
        }
        groups
            .into_iter()
            .map(|g| g.into_iter().filter_map(|k| free.get(k).copied()).collect())
            .collect()
    }
}

/// One observation of a fused frame: its cell, how long before the frame it was taken.
#[derive(Debug, Clone)]
struct Obs {
    cell: String,
    age_s: f64,
    o: CellObservation,
}

/// An observation taken `age_s` before the fused frame, moved forward by the track's velocity;
/// its covariance grows by half that motion, squared, for the velocity's own error.
fn moved(g: &Gaussian, velocity_m_s: [f64; 3], age_s: f64) -> Gaussian {
    let shift = velocity_m_s.map(|v| v * age_s);
    let len2: f64 = shift.iter().map(|v| v * v).sum();
    let mut out = g.inflated(0.25 * len2);
    for (m, s) in out.mean_m.iter_mut().zip(shift) {
        *m += s;
    }
    out
}

#[cfg(test)]
mod tests;
