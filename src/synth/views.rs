//! Synthetic scenes seen by several cameras (`[[view]]` in a scene): the same objects, in one
//! World, from 2–4 cameras at different heights, tilts and sides of the table.
//!
//! Each view is a camera with its own pose: its foot on the table at `position_m`, looking along
//! `yaw_deg`, at `camera_height_m` and `camera_tilt_deg`. It renders through the one-camera code
//! ([`Scene::view_scene`]: the objects moved into the view's own frame, x along its heading), so
//! every object is a card facing that camera — a cylinder-like object, as wide from every side.
//! Each view's profile is the one its own marker gives (Eq. 7 needs it) with `[world_from_camera]`
//! set to the view's pose in the shared World: every camera calibrated to the same tag, the tag's
//! frame being the scene's World. Its truth is in that World too, so the views' readings and the
//! truth compare directly (and `deskrange fuse` fuses them).
//!
//! An occluder (`occluder = true`, `in_views = ["a"]`) is a card drawn in its views and never
//! detected; an object it hides by half or more is left out of that view's detections and truth
//! for those frames.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{Noise, Scene, SceneMarker, SceneWorkspace, Synth, SynthError, write_dir};
use crate::solver::calibration::RigidTransform;

/// One camera of a multi-camera scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneView {
    /// Its name: the output sub-folder and the cell name `deskrange live --cell` would use.
    pub name: String,
    /// The camera's foot on the table plane: World x, y, metres.
    #[serde(default)]
    pub position_m: [f64; 2],
    /// Its heading: degrees from the World's +x towards +y.
    #[serde(default)]
    pub yaw_deg: f64,
    /// H, metres.
    pub camera_height_m: f64,
    /// θ, degrees.
    pub camera_tilt_deg: f64,
    /// φ, degrees.
    #[serde(default)]
    pub camera_roll_deg: f64,
    /// This camera's marker in its own frame (L′ ahead of it, lateral to its left); default
    /// the scene's `[marker]`.
    #[serde(default)]
    pub marker: Option<SceneMarker>,
}

/// A pose in the table's plane: a view's own frame in the shared World.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanarPose {
    /// The frame's origin, World x, y, metres.
    pub position_m: [f64; 2],
    /// The frame's x axis, degrees from the World's +x towards +y.
    pub yaw_deg: f64,
}

impl PlanarPose {
    /// `world_from_view`.
    pub fn transform(&self) -> RigidTransform {
        let (s, c) = self.yaw_deg.to_radians().sin_cos();
        RigidTransform {
            rotation: [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]],
            translation_m: [self.position_m[0], self.position_m[1], 0.0],
        }
    }

    /// A World point in the view's frame.
    pub fn view_from_world(&self, p: [f64; 3]) -> [f64; 3] {
        self.transform().inverse_transform_point(p)
    }
}

/// Whether a box at depth `z` is hidden by half or more of its area by one nearer occluder box.
pub(super) fn occluded(bbox: [f64; 4], z: f64, occluders: &[([f64; 4], f64)]) -> bool {
    let area = (bbox[2] - bbox[0]) * (bbox[3] - bbox[1]);
    occluders.iter().any(|(o, oz)| {
        let w = (bbox[2].min(o[2]) - bbox[0].max(o[0])).max(0.0);
        let h = (bbox[3].min(o[3]) - bbox[1].max(o[1])).max(0.0);
        *oz < z && area > 0.0 && w * h >= 0.5 * area
    })
}

impl Scene {
    /// The scene as view `view` sees it: its camera pose, its marker, the objects in its frame
    /// (those whose `in_views` name it or are empty), and [`Scene::world_from_view`] set.
    pub fn view_scene(&self, view: &SceneView) -> Scene {
        let pose = PlanarPose {
            position_m: view.position_m,
            yaw_deg: view.yaw_deg,
        };
        let objects = self
            .objects
            .iter()
            .filter(|o| o.in_views.is_empty() || o.in_views.contains(&view.name))
            .map(|o| {
                let mut o = o.clone();
                for p in &mut o.path {
                    *p = pose.view_from_world(*p);
                }
                o
            })
            .collect();
        Scene {
            name: Some(format!(
                "{} ({})",
                self.name.as_deref().unwrap_or("scene"),
                view.name
            )),
            workspace: SceneWorkspace {
                camera_height_m: view.camera_height_m,
                camera_tilt_deg: view.camera_tilt_deg,
                camera_offset_m: 0.0,
                camera_roll_deg: view.camera_roll_deg,
            },
            marker: view.marker.unwrap_or(self.marker),
            objects,
            views: Vec::new(),
            world_from_view: Some(pose),
            ..self.clone()
        }
    }
}

/// Why a multi-camera scene's views are not valid.
fn check_views(scene: &Scene) -> Result<(), SynthError> {
    let mut names = std::collections::BTreeSet::new();
    for view in &scene.views {
        let ok = !view.name.is_empty()
            && view
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_');
        if !ok || !names.insert(view.name.as_str()) {
            return Err(SynthError::ViewName {
                name: view.name.clone(),
            });
        }
    }
    for o in &scene.objects {
        if let Some(name) = o.in_views.iter().find(|n| !names.contains(n.as_str())) {
            return Err(SynthError::UnknownView {
                track_id: o.track_id,
                name: name.clone(),
            });
        }
    }
    Ok(())
}

/// Render every view of `scene` into `out/<view name>/` as [`write_dir`] does for one camera
/// (each view's noise seeded `noise.seed + its index`); with no `[[view]]`, the scene's one camera
/// into `out`. `on_frame(view, done, total)` reports progress.
///
/// # Errors
/// As [`write_dir`], naming the view; a view name that is empty, repeated or not `[A-Za-z0-9_]`;
/// an object's `in_views` naming no view.
pub fn write_views(
    scene: &Scene,
    noise: &Noise,
    hints: bool,
    images: bool,
    out: &Path,
    mut on_frame: impl FnMut(usize, usize, usize),
) -> Result<Vec<(String, Synth)>, SynthError> {
    if scene.views.is_empty() {
        let synth = write_dir(scene, noise, hints, images, out, |d, t| on_frame(0, d, t))?;
        return Ok(vec![(String::new(), synth)]);
    }
    check_views(scene)?;
    let mut done = Vec::with_capacity(scene.views.len());
    for (i, view) in scene.views.iter().enumerate() {
        let noise = Noise {
            seed: noise.seed.wrapping_add(i as u64),
            ..*noise
        };
        let synth = write_dir(
            &scene.view_scene(view),
            &noise,
            hints,
            images,
            &out.join(&view.name),
            |d, t| on_frame(i, d, t),
        )
        .map_err(|source| SynthError::View {
            name: view.name.clone(),
            source: Box::new(source),
        })?;
        done.push((view.name.clone(), synth));
    }
    Ok(done)
}

#[cfg(test)]
#[path = "views_tests.rs"]
mod tests;
