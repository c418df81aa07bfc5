//! `deskrange fuse --rerun …`: every cell's objects as it reported them and the fused ones, in the
//! one shared world (timelines `frame`, the fused frame, and `time`, seconds from the first
//! stamp).
//!
//! | entity | what |
//! |---|---|
//! | `world/cells/<cell>` | the cell's objects of its latest frame, one colour per cell, labelled `cup #7` (the cell's own id) |
//! | `world/cells/<cell>/camera` | its camera: `Transform3D` = world_from_camera (`/tf_static`), `Pinhole` from its `camera_info`, RDF (static; from recordings) |
//! | `world/cells/<cell>/camera/image` | its frames, when the recording has them (`--mcap-images`) |
//! | `world/fused/<id>` | each fused track's point, labelled `cup #3 (a+b)` (the cells that saw it) |
//! | `world/fused/<id>/uncertainty` | its ±2σ ellipsoid (the fused covariance's axes) |
//!
//! The layout ([`crate::rerun_log::fused_blueprint`]) has the 3D world and one image view per
//! cell, every object projected into it. A fused track that is gone is cleared on the next fused
//! frame. Logging is the recording
//! stream's own (batched on its thread): a call never waits for the viewer or the disk; `fuse`
//! calls it from [`super::fused_worker`]'s thread, so even the calls are out of its latency.

use std::collections::{BTreeMap, BTreeSet};

use nalgebra::{Matrix3, SymmetricEigen, UnitQuaternion};

use super::sdk as rerun;
use super::{RerunError, RerunTarget, f32x3, open_stream};
use crate::fuse::cameras::{CellCamera, CellImage};
use crate::fuse::{CellFrame, FusedFrame, Gaussian};

/// One colour per cell, in the order the cells first report.
pub const CELL_COLOURS: [(u8, u8, u8); 6] = [
    (66, 135, 245),
    (245, 130, 48),
    (60, 180, 75),
    (145, 30, 180),
    (70, 240, 240),
    (240, 50, 230),
];

/// Colour of the fused points.
const FUSED_COLOUR: (u8, u8, u8) = (250, 250, 250);

/// Logs `fuse`'s cells and fused tracks.
pub struct FusedLogger {
    rec: rerun::RecordingStream,
    first_stamp_s: Option<f64>,
    cells: BTreeMap<String, usize>,
    live: BTreeSet<u64>,
}

impl FusedLogger {
    /// Open `target` (a saved `.rrd` gets Rerun's footer unless `live`) with the layout for
    /// `cells` (each one's colour is its place in `cells`).
    ///
    /// # Errors
    /// As [`super::RerunLogger::start`].
    pub fn start(target: &RerunTarget, live: bool, cells: &[String]) -> Result<Self, RerunError> {
        let rec = open_stream(target, !live)?;
        super::fused_blueprint(cells)
            .send(
                &rec,
                rerun::blueprint::BlueprintActivation {
                    make_active: true,
                    make_default: true,
                },
            )
            .map_err(|error| RerunError::Recording { error })?;
        rec.log_static("world", &rerun::ViewCoordinates::FLU())?;
        Ok(Self {
            rec,
            first_stamp_s: None,
            cells: cells
                .iter()
                .enumerate()
                .map(|(i, c)| (c.clone(), i))
                .collect(),
            live: BTreeSet::new(),
        })
    }

    /// The stamp the `time` timeline counts from (else the first one logged).
    pub fn set_time_origin(&mut self, stamp_s: f64) {
        self.first_stamp_s = Some(stamp_s);
    }

    fn colour_of(&mut self, cell: &str) -> rerun::Color {
        let n = self.cells.len();
        let index = *self.cells.entry(cell.to_owned()).or_insert(n);
        let (r, g, b) = CELL_COLOURS
            .get(index % CELL_COLOURS.len())
            .copied()
            .unwrap_or(FUSED_COLOUR);
        rerun::Color::from_rgb(r, g, b)
    }

    /// A cell's camera: its frustum in the world, in the cell's colour (static).
    ///
    /// # Errors
    /// The stream refused the data.
    pub fn log_camera(&mut self, camera: &CellCamera) -> Result<(), RerunError> {
        let colour = self.colour_of(&camera.cell);
        let path = format!("world/cells/{}/camera", camera.cell);
        if let Some(t) = &camera.world_from_camera {
            self.rec
                .log_static(path.as_str(), &super::transform_of(t))?;
        }
        if let Some(k) = &camera.pinhole {
            self.rec.log_static(
                path.as_str(),
                &super::pinhole_of(
                    [k.fx_px, k.fy_px],
                    [k.cx_px, k.cy_px],
                    [k.width_px, k.height_px],
                )
                .with_color(colour),
            )?;
        }
        Ok(())
    }

    /// One recorded frame of a cell's camera at `stamp_s` (its stamp on the shared clock).
    ///
    /// # Errors
    /// The stream refused the data.
    pub fn log_image(&mut self, image: &CellImage, stamp_s: f64) -> Result<(), RerunError> {
        self.set_time(stamp_s);
        let media = if image.format.to_ascii_lowercase().contains("png") {
            rerun::MediaType::PNG
        } else {
            rerun::MediaType::JPEG
        };
        self.rec.log(
            format!("world/cells/{}/camera/image", image.cell).as_str(),
            &rerun::EncodedImage::from_file_contents(image.data.clone()).with_media_type(media),
        )?;
        Ok(())
    }

    fn set_time(&mut self, stamp_s: f64) {
        let first = *self.first_stamp_s.get_or_insert(stamp_s);
        let t = (stamp_s - first).max(0.0);
        if t.is_finite() {
            self.rec
                .set_time("time", std::time::Duration::from_secs_f64(t));
        }
    }

    /// A cell's frame, as it came.
    ///
    /// # Errors
    /// The stream refused the data.
    pub fn log_cell(&mut self, frame: &CellFrame) -> Result<(), RerunError> {
        self.set_time(frame.stamp_s);
        let colour = self.colour_of(&frame.cell);
        let path = format!("world/cells/{}", frame.cell);
        let points: Vec<[f32; 3]> = frame
            .observations
            .iter()
            .map(|o| f32x3(o.position.mean_m))
            .collect();
        let labels: Vec<String> = frame
            .observations
            .iter()
            .map(|o| format!("{} #{}", o.label, o.cell_track_id))
            .collect();
        self.rec.log(
            path.as_str(),
            &rerun::Points3D::new(points)
                .with_colors([colour])
                .with_radii([rerun::Radius::new_scene_units(0.008)])
                .with_labels(labels),
        )?;
        Ok(())
    }

    /// A fused frame: each track's point and ±2σ ellipsoid; the tracks gone since the last one
    /// cleared.
    ///
    /// # Errors
    /// The stream refused the data.
    pub fn log_fused(&mut self, frame: &FusedFrame) -> Result<(), RerunError> {
        self.rec
            .set_time_sequence("frame", i64::try_from(frame.frame).unwrap_or(i64::MAX));
        self.set_time(frame.stamp_s);
        let (r, g, b) = FUSED_COLOUR;
        let now: BTreeSet<u64> = frame.objects.iter().map(|o| o.track_id).collect();
        for gone in self.live.difference(&now) {
            self.rec.log(
                format!("world/fused/{gone}").as_str(),
                &rerun::Clear::recursive(),
            )?;
        }
        for o in &frame.objects {
            let path = format!("world/fused/{}", o.track_id);
            self.rec.log(
                path.as_str(),
                &rerun::Points3D::new([f32x3(o.position.mean_m)])
                    .with_colors([rerun::Color::from_rgb(r, g, b)])
                    .with_radii([rerun::Radius::new_scene_units(0.012)])
                    .with_labels([format!(
                        "{} #{} ({})",
                        o.label,
                        o.track_id,
                        o.cells.join("+")
                    )]),
            )?;
            if let Some((half_sizes, xyzw)) = two_sigma_ellipsoid(&o.position) {
                self.rec.log(
                    format!("{path}/uncertainty").as_str(),
                    &rerun::Ellipsoids3D::from_centers_and_half_sizes(
                        [f32x3(o.position.mean_m)],
                        [half_sizes],
                    )
                    .with_quaternions([rerun::components::RotationQuat::from(
                        rerun::datatypes::Quaternion::from_xyzw(xyzw),
                    )])
                    .with_colors([rerun::Color::from_unmultiplied_rgba(r, g, b, 90)]),
                )?;
            }
        }
        self.live = now;
        Ok(())
    }

    /// Flush and close.
    ///
    /// # Errors
    /// The destination could not be flushed.
    pub fn finish(self) -> Result<(), RerunError> {
        self.rec
            .flush_blocking()
            .map_err(|error| RerunError::Flush { error })
    }
}

/// The ±2σ ellipsoid of a position: half sizes along the covariance's principal axes and their
/// rotation (x, y, z, w); `None` for a covariance that is not positive definite.
pub fn two_sigma_ellipsoid(g: &Gaussian) -> Option<([f32; 3], [f32; 4])> {
    let c = g.covariance_m2;
    let m = Matrix3::from_fn(|i, j| {
        c.get(i)
            .and_then(|row| row.get(j))
            .copied()
            .unwrap_or(f64::NAN)
    });
    let eig = SymmetricEigen::new(m);
    if !eig.eigenvalues.iter().all(|v| *v > 0.0 && v.is_finite()) {
        return None;
    }
    let mut axes = eig.eigenvectors;
    if axes.determinant() < 0.0 {
        axes.column_mut(2).neg_mut();
    }
    let q = UnitQuaternion::from_matrix(&axes);
    let e = &eig.eigenvalues;
    let half = |i: usize| (2.0 * e.get(i).copied().unwrap_or(0.0).sqrt()) as f32;
    Some((
        [half(0), half(1), half(2)],
        [q.i as f32, q.j as f32, q.k as f32, q.w as f32],
    ))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_ellipsoid_has_the_covariances_axes() {
        // σ 3 cm along x, 1 cm along y, 2 mm along z: half sizes 2σ, no turn.
        let g = Gaussian {
            mean_m: [0.0; 3],
            covariance_m2: [[9e-4, 0.0, 0.0], [0.0, 1e-4, 0.0], [0.0, 0.0, 4e-6]],
        };
        let (mut half, q) = two_sigma_ellipsoid(&g).unwrap();
        // Each half size lies along the axis its quaternion turns x, y or z onto.
        let rot = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            f64::from(q[3]),
            f64::from(q[0]),
            f64::from(q[1]),
            f64::from(q[2]),
        ));
        let mut along = [0.0f32; 3];
        for (i, axis) in [
            nalgebra::Vector3::x(),
            nalgebra::Vector3::y(),
            nalgebra::Vector3::z(),
        ]
        .iter()
        .enumerate()
        {
            let v = rot * axis;
            let k = v.iamax();
            along[k] = half[i];
        }
        half = along;
        for (got, want) in half.iter().zip([0.06f32, 0.02, 0.004]) {
            assert!((got - want).abs() < 1e-6, "{half:?}");
        }
        let flat = Gaussian {
            mean_m: [0.0; 3],
            covariance_m2: [[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
        };
        assert!(two_sigma_ellipsoid(&flat).is_none());
    }
}
