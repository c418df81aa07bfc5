//! `deskrange eval rgbd DIR`: on-desk distance accuracy against a real depth sensor.
//!
//! For each frame (`<frame>/{color.png, depth.png, camera.json}`): the table is found in the
//! sensor's points ([`find_table`]: the flat surface with the largest connected region, its border
//! of mixed pixels left out, refitted by least squares); a virtual marker (W = 0.10 m)
//! and a virtual A4 sheet are placed on that plane in view; the operator's inputs are perturbed the
//! way a tape measure and an inclinometer would (H ± 5 mm, θ ± 1°, marker clicks ± 0.5 px, sheet
//! corners σ 0.3 px); and every table pixel's depth is predicted by each method and compared with
//! the sensor's reading there.

//!
//! `deskrange eval synth` runs the same methods in the synthetic workspace ([`eval_synth`]).
//!
//! `deskrange eval real-texture` scores the workspace detector on real table textures: objects cut
//! out of the real frames by their height above the table, laid on bare table of other frames
//! ([`build_scenes`], [`eval_real_texture`]).
//!
//! `deskrange eval multiview` holds one camera's monocular reading to the truth triangulated from
//! a second calibrated camera ([`multiview`]).
//!
//! Here: the entry points and the per-frame evaluation. Beside it: `rgbd` (the table's plane and
//! surface in the sensor's points), `stats` (percentiles, per-method summaries), `report`
//! (Markdown and plots), `synth` (the synthetic sweeps) and `error` ([`EvalError`]).

mod error;
pub mod multiview;
mod real_texture;
mod real_texture_eval;
mod report;
mod rgbd;
mod stats;
mod synth;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::solver::camera::{Distortion, Intrinsics};
use crate::solver::profile::{CameraSection, MarkerSection, WorkspaceSection};
use crate::solver::sheet::{
    MarkerGeometry, estimate_tilt_roll, normal_from_tilt_roll, plane_from_sheet,
    tilt_roll_from_normal,
};
use crate::solver::vec3::{V3, add, cross, dot, ray_plane_scale, scale, sub, unit};
use crate::solver::{Calibration, DistanceModel, PROFILE_SCHEMA, Profile};
use crate::synth::rng::Rng;

pub use error::EvalError;
pub use real_texture::{
    Cutout, PastedObject, RealFrame, RealScene, SceneOptions, build_scenes, load_real_frame,
};
pub use real_texture_eval::{
    ObjectScore, RealTextureFigure, WHOLE_BOTTOM_MAX_PX, WHOLE_IOU_MIN, eval_real_texture,
    real_texture_markdown, score_scene,
};
pub use report::{markdown, synth_markdown, write_plots};
pub use rgbd::{Plane, find_table, table_region};
pub use stats::MethodStats;
pub(crate) use stats::percentile;
use stats::stats;
pub use synth::{LiftRow, Sweep, SweepRow, SynthReport, eval_synth};

/// `camera.json` of a frame.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct FrameCamera {
    /// Width, pixels.
    pub width_px: u32,
    /// Height, pixels.
    pub height_px: u32,
    /// fx.
    pub fx_px: f64,
    /// fy.
    pub fy_px: f64,
    /// cx.
    pub cx_px: f64,
    /// cy.
    pub cy_px: f64,
    /// Metres per depth unit.
    pub depth_unit_m: f64,
}

/// The methods compared.
pub const METHODS: [&str; 4] = [
    "paper (measured H, θ)",
    "paper (estimated θ)",
    "plane (true roll)",
    "sheet (0.3 px)",
];

/// Per-frame results.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrameReport {
    /// `<source>/<frame>`.
    pub frame: String,
    /// Fitted H, metres.
    pub camera_height_m: f64,
    /// Fitted θ, degrees.
    pub tilt_deg: f64,
    /// Fitted φ, degrees.
    pub roll_deg: f64,
    /// Table pixels compared.
    pub table_pixels: usize,
    /// RMS distance of the table's points ([`find_table`]) from the fitted plane, millimetres.
    pub plane_rms_mm: f64,
    /// Per method: median and p95 of |relative depth error|, per cent, and pixels the method
    /// could not solve.
    pub methods: Vec<MethodStats>,
}

/// The whole report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    /// Frames.
    pub frames: Vec<FrameReport>,
    /// All frames pooled.
    pub overall: Vec<MethodStats>,
    /// Perturbation draws per frame.
    pub draws: usize,
    /// Seed.
    pub seed: u64,
}

/// Frame folders under `dir` (any depth ≤ 2 holding `depth.png` and `camera.json`), sorted.
///
/// # Errors
/// [`EvalError::ListDir`] when `dir` cannot be listed, [`EvalError::NoFrames`] when it holds no
/// frame.
pub fn find_frames(dir: &Path) -> Result<Vec<PathBuf>, EvalError> {
    let mut out = Vec::new();
    let has = |p: &Path| p.join("depth.png").is_file() && p.join("camera.json").is_file();
    if has(dir) {
        out.push(dir.to_path_buf());
    }
    let list_error = |cause| EvalError::ListDir {
        dir: dir.to_path_buf(),
        cause,
    };
    for entry in std::fs::read_dir(dir).map_err(list_error)? {
        let p = entry.map_err(list_error)?.path();
        if !p.is_dir() {
            continue;
        }
        if has(&p) {
            out.push(p.clone());
        }
        if let Ok(inner) = std::fs::read_dir(&p) {
            for e in inner.flatten() {
                if e.path().is_dir() && has(&e.path()) {
                    out.push(e.path());
                }
            }
        }
    }
    out.sort();
    if out.is_empty() {
        return Err(EvalError::NoFrames {
            dir: dir.to_path_buf(),
        });
    }
    Ok(out)
}

fn camera_section(c: &FrameCamera) -> CameraSection {
    CameraSection {
        width_px: c.width_px,
        height_px: c.height_px,
        fx_px: c.fx_px,
        fy_px: c.fy_px,
        cx_px: c.cx_px,
        cy_px: c.cy_px,
        distortion: None,
        calibration: None,
        frame_id: None,
    }
}

fn marker_profile(
    c: &FrameCamera,
    h: f64,
    tilt_deg: f64,
    w: f64,
    l: f64,
    ends: [[f64; 2]; 2],
    plane: Option<(f64, DistanceModel)>,
) -> Profile {
    Profile {
        schema: Some(PROFILE_SCHEMA.to_owned()),
        name: None,
        camera: Some(camera_section(c)),
        workspace: Some(WorkspaceSection {
            camera_height_m: h,
            camera_tilt_deg: tilt_deg,
            marker_width_m: Some(w),
            marker_distance_m: Some(l),
            camera_offset_m: 0.0,
            camera_roll_deg: plane.map(|p| p.0),
            model: plane.map(|p| p.1),
        }),
        marker: Some(MarkerSection {
            left_px: Some(ends[0]),
            right_px: Some(ends[1]),
            width_px: None,
            bottom_v_px: None,
        }),
        world_from_camera: None,
        uncertainty: None,
        sheet: None,
        tag: None,
        robot: None,
        zenoh: None,
    }
}

/// Per method: the |relative errors| of every prediction, and a subsample of
/// `[u, v, sensor depth m, signed relative error]` for the plots.
pub type FrameSamples = (Vec<Vec<f64>>, Vec<Vec<[f64; 4]>>);

/// Plot samples kept per method and frame.
const PLOT_SAMPLES: usize = 3000;

/// A depth image, 16-bit millimetres.
pub(crate) type DepthImage = image::ImageBuffer<image::Luma<u16>, Vec<u16>>;

/// A frame folder's `camera.json` and `depth.png` (16-bit millimetres), each error naming the
/// folder and the file.
///
/// # Errors
/// [`EvalError::Read`], [`EvalError::Camera`], [`EvalError::Depth`].
pub(crate) fn read_camera_and_depth(dir: &Path) -> Result<(FrameCamera, DepthImage), EvalError> {
    let camera_text =
        std::fs::read_to_string(dir.join("camera.json")).map_err(|cause| EvalError::Read {
            dir: dir.to_path_buf(),
            file: "camera.json",
            cause,
        })?;
    let camera: FrameCamera =
        serde_json::from_str(&camera_text).map_err(|cause| EvalError::Camera {
            dir: dir.to_path_buf(),
            cause,
        })?;
    let depth = image::open(dir.join("depth.png"))
        .map_err(|cause| EvalError::Depth {
            dir: dir.to_path_buf(),
            cause,
        })?
        .to_luma16();
    Ok((camera, depth))
}

/// Evaluate one frame folder.
///
/// # Errors
/// An unreadable or invalid `camera.json` or `depth.png` ([`EvalError::Read`],
/// [`EvalError::Camera`], [`EvalError::Depth`], [`EvalError::SizeMismatch`]), no table plane
/// ([`EvalError::NoTable`]), or no room for the virtual marker ([`EvalError::NoMarkerSpot`],
/// [`EvalError::MarkerOutside`]).
pub fn eval_frame(
    dir: &Path,
    name: &str,
    draws: usize,
    seed: u64,
) -> Result<(FrameReport, FrameSamples), EvalError> {
    let (camera, depth) = read_camera_and_depth(dir)?;
    if (depth.width(), depth.height()) != (camera.width_px, camera.height_px) {
        return Err(EvalError::SizeMismatch {
            dir: dir.to_path_buf(),
            depth_px: [depth.width(), depth.height()],
            camera_px: [camera.width_px, camera.height_px],
        });
    }
    let k = Intrinsics {
        width_px: camera.width_px,
        height_px: camera.height_px,
        fx_px: camera.fx_px,
        fy_px: camera.fy_px,
        cx_px: camera.cx_px,
        cy_px: camera.cy_px,
        distortion: Distortion::default(),
    };
    let ray = |u: f64, v: f64| k.back_project([u, v], 1.0);
    let mut pixels: Vec<([f64; 2], f64)> = Vec::new();
    let mut points = Vec::new();
    // Every second pixel each way; `cells` maps that grid to the points.
    let grid_w = camera.width_px.div_ceil(2) as usize;
    let mut cells = vec![None; grid_w * camera.height_px.div_ceil(2) as usize];
    for (u, v, p) in depth.enumerate_pixels() {
        if u % 2 != 0 || v % 2 != 0 || p.0[0] == 0 {
            continue;
        }
        if let Some(c) = cells.get_mut((v / 2) as usize * grid_w + (u / 2) as usize) {
            *c = Some(points.len());
        }
        let d = f64::from(p.0[0]) * camera.depth_unit_m;
        let (uf, vf) = (f64::from(u), f64::from(v));
        pixels.push(([uf, vf], d));
        points.push(scale(ray(uf, vf), d));
    }
    let mut rng = Rng::new(seed);
    let (plane, inliers) =
        find_table(&points, &cells, grid_w, &mut rng).ok_or_else(|| EvalError::NoTable {
            dir: dir.to_path_buf(),
        })?;
    let rms = (inliers
        .iter()
        .filter_map(|&i| points.get(i))
        .map(|p| (dot(plane.normal, *p) + plane.height_m).powi(2))
        .sum::<f64>()
        / inliers.len().max(1) as f64)
        .sqrt();
    let (tilt, roll) = tilt_roll_from_normal(plane.normal);
    let n = plane.normal;
    let h = plane.height_m;
    // The camera's heading on the table, and "right" across it (towards +x in the image).
    let f = unit(sub([0.0, 0.0, 1.0], scale(n, n[2])));
    let mut across = unit(cross(n, f));
    if across[0] < 0.0 {
        across = scale(across, -1.0);
    }
    let foot = scale(n, -h);
    let hit = |px: [f64; 2]| -> Option<V3> {
        let r = ray(px[0], px[1]);
        ray_plane_scale(r, n, h).map(|t| scale(r, t))
    };
    let project = |p: V3| {
        [
            k.fx_px * p[0] / p[2] + k.cx_px,
            k.fy_px * p[1] / p[2] + k.cy_px,
        ]
    };
    let (w, hgt) = (f64::from(camera.width_px), f64::from(camera.height_px));
    let inside = |p: [f64; 2]| p[0] >= 2.0 && p[1] >= 2.0 && p[0] <= w - 3.0 && p[1] <= hgt - 3.0;
    // The table point seen lowest in the middle of the image that holds the marker and the sheet.
    let centre_px = |rows: &[f64]| -> Option<V3> {
        [0.5, 0.35, 0.65, 0.25, 0.75].iter().find_map(|&fx| {
            rows.iter().find_map(|&fy| {
                let p = hit([fx * w, fy * hgt])?;
                // Table all around the spot (not an object, not a hole in the depth).
                let near = inliers
                    .iter()
                    .filter(|&&i| {
                        points
                            .get(i)
                            .is_some_and(|q| dot(sub(*q, p), sub(*q, p)) < 0.06 * 0.06)
                    })
                    .count();
                (near >= 40).then_some(p)
            })
        })
    };
    let marker_w = 0.10;
    let marker_mid =
        centre_px(&[0.75, 0.7, 0.65, 0.6, 0.55, 0.5, 0.8, 0.45, 0.4]).ok_or_else(|| {
            EvalError::NoMarkerSpot {
                dir: dir.to_path_buf(),
            }
        })?;
    let marker_ends = [
        sub(marker_mid, scale(across, 0.5 * marker_w)),
        add(marker_mid, scale(across, 0.5 * marker_w)),
    ]
    .map(project);
    if !marker_ends.iter().all(|p| inside(*p)) {
        return Err(EvalError::MarkerOutside {
            dir: dir.to_path_buf(),
        });
    }
    let l_prime = dot(f, sub(marker_mid, foot));
    let sheet_centre = centre_px(&[0.6, 0.55, 0.65, 0.5, 0.7, 0.45]).unwrap_or(marker_mid);
    let (sw, sd) = (0.297, 0.210);
    let corner = |a: f64, b: f64| {
        project(add(
            sheet_centre,
            add(scale(across, a * 0.5 * sw), scale(f, b * 0.5 * sd)),
        ))
    };
    let sheet = [
        corner(-1.0, -1.0),
        corner(1.0, -1.0),
        corner(1.0, 1.0),
        corner(-1.0, 1.0),
    ];

    // The table pixels to predict (at most ~20 000).
    let table: Vec<([f64; 2], f64)> = {
        let step = (inliers.len() / 20_000).max(1);
        inliers
            .iter()
            .step_by(step)
            .filter_map(|&i| pixels.get(i).copied())
            .collect()
    };
    let mut errors: Vec<Vec<f64>> = vec![Vec::new(); METHODS.len()];
    let mut signed: Vec<Vec<[f64; 4]>> = vec![Vec::new(); METHODS.len()];
    let mut failed = vec![0usize; METHODS.len()];
    let mut record = |m: usize, depth: Option<f64>, px: [f64; 2], truth: f64| match depth {
        Some(d) if d.is_finite() && d > 0.0 => {
            if let (Some(e), Some(s)) = (errors.get_mut(m), signed.get_mut(m)) {
                e.push((d - truth).abs() / truth);
                s.push([px[0], px[1], truth, (d - truth) / truth]);
            }
        }
        _ => {
            if let Some(f) = failed.get_mut(m) {
                *f += 1;
            }
        }
    };
    // The plane model with the true plane: no draws needed.
    for (px, truth) in &table {
        record(2, ray_plane_scale(ray(px[0], px[1]), n, h), *px, *truth);
    }
    let eq7 = |cal: &Calibration, px: [f64; 2]| -> Option<f64> {
        let m = cal
            .measure_box([px[0] - 0.5, px[1] - 1.0, px[0] + 0.5, px[1]])
            .ok()?;
        cal.depth_on_table(&m).ok().map(|r| r.depth_m)
    };
    for _ in 0..draws {
        let h_meas = h + rng.range(-0.005, 0.005);
        let tilt_meas = tilt.to_degrees() + rng.range(-1.0, 1.0);
        let clicks = marker_ends.map(|[u, v]| [u + rng.range(-0.5, 0.5), v + rng.range(-0.5, 0.5)]);
        // The paper's method with the measured inputs (no roll: the paper has none).
        let paper = Calibration::from_profile(&marker_profile(
            &camera, h_meas, tilt_meas, marker_w, l_prime, clicks, None,
        ))
        .ok();
        // The same with θ estimated from the marker (K, H, W, L′ known; roll taken as 0).
        let geometry = MarkerGeometry {
            ends_px: clicks,
            width_m: marker_w,
            forward_m: l_prime,
            camera_height_m: h_meas,
        };
        let estimated = estimate_tilt_roll(&k, &geometry, tilt_meas.to_radians(), Some(0.0))
            .ok()
            .and_then(|(t, _, _)| {
                Calibration::from_profile(&marker_profile(
                    &camera,
                    h_meas,
                    t.to_degrees(),
                    marker_w,
                    l_prime,
                    clicks,
                    None,
                ))
                .ok()
            });
        // Sheet calibration with 0.3 px corner noise.
        let noisy = sheet.map(|[u, v]| [u + 0.3 * rng.gaussian(), v + 0.3 * rng.gaussian()]);
        let sheet_plane = plane_from_sheet(&k, noisy, sw, sd).ok().map(|p| {
            (
                normal_from_tilt_roll(p.tilt_rad, p.roll_rad),
                p.camera_height_m,
            )
        });
        for (px, truth) in &table {
            record(0, paper.as_ref().and_then(|c| eq7(c, *px)), *px, *truth);
            record(1, estimated.as_ref().and_then(|c| eq7(c, *px)), *px, *truth);
            let r = ray(px[0], px[1]);
            record(
                3,
                sheet_plane.and_then(|(sn, sh)| ray_plane_scale(r, sn, sh)),
                *px,
                *truth,
            );
        }
    }
    let methods = METHODS
        .iter()
        .enumerate()
        .map(|(i, m)| {
            stats(
                m,
                errors.get(i).cloned().unwrap_or_default(),
                failed.get(i).copied().unwrap_or(0),
            )
        })
        .collect();
    Ok((
        FrameReport {
            frame: name.to_owned(),
            camera_height_m: h,
            tilt_deg: tilt.to_degrees(),
            roll_deg: roll.to_degrees(),
            table_pixels: table.len(),
            plane_rms_mm: 1e3 * rms,
            methods,
        },
        (
            errors,
            signed
                .into_iter()
                .map(|v| {
                    let step = (v.len() / PLOT_SAMPLES).max(1);
                    v.into_iter().step_by(step).collect()
                })
                .collect(),
        ),
    ))
}
