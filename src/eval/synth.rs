//! `deskrange eval synth`: the on-desk methods swept over H, θ, roll, click noise and lens
//! distortion in the synthetic workspace, and the in-air method against lift height.

use serde::Serialize;

use super::METHODS;
use super::stats::{MethodStats, stats};
use crate::solver::sheet::{estimate_tilt_roll, plane_from_sheet};
use crate::solver::{Calibration, DistanceModel, Profile};
use crate::synth::rng::Rng;

/// One row of a synthetic sweep: a parameter value and each method's on-desk error.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepRow {
    /// The swept parameter's value.
    pub value: f64,
    /// Per method (see [`METHODS`]).
    pub methods: Vec<MethodStats>,
}

/// A sweep over one parameter.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Sweep {
    /// What is swept ("camera height H (m)").
    pub parameter: String,
    /// Rows.
    pub rows: Vec<SweepRow>,
}

/// The in-air method against lift height.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LiftRow {
    /// Lift above the table, metres.
    pub lift_m: f64,
    /// Median |relative error| of the in-air distance, per cent.
    pub median_percent: f64,
    /// 95th percentile, per cent.
    pub p95_percent: f64,
    /// Detections compared.
    pub samples: usize,
}

/// `deskrange eval synth`'s report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SynthReport {
    /// Sweeps of the on-desk methods.
    pub sweeps: Vec<Sweep>,
    /// The in-air method with 1 px box noise.
    pub lift: Vec<LiftRow>,
    /// Noise draws per point.
    pub draws: usize,
}

/// The four on-desk methods' profiles for a generated scene: the paper's Eq. 7 (roll ignored),
/// the paper's with θ estimated from the marker, the plane model with the true roll, and sheet
/// calibration from an A4 sheet's corners with `click_px` noise.
fn method_profiles(
    scene: &crate::synth::Scene,
    synth: &crate::synth::Synth,
    click_px: f64,
    rng: &mut Rng,
) -> Vec<Option<Profile>> {
    let camera = scene.camera().ok();
    let mut paper = synth.profile.clone();
    if let Some(ws) = paper.workspace.as_mut() {
        ws.camera_roll_deg = None;
        ws.model = Some(DistanceModel::Marker);
    }
    let mut plane = synth.profile.clone();
    if let Some(ws) = plane.workspace.as_mut() {
        ws.camera_roll_deg = Some(scene.workspace.camera_roll_deg);
        ws.model = Some(DistanceModel::Plane);
    }
    let estimated = (|| {
        let cal = Calibration::from_profile(&paper).ok()?;
        let k = *cal.intrinsics()?;
        let g = crate::solver::health::marker_geometry(&cal).ok()?;
        let (t, _, _) = estimate_tilt_roll(&k, &g, cal.tilt_rad(), Some(0.0)).ok()?;
        let mut p = paper.clone();
        p.workspace.as_mut()?.camera_tilt_deg = t.to_degrees();
        Some(p)
    })();
    let sheet = (|| {
        let cam = camera?;
        let clean = cam.sheet_corners_px(scene.marker.distance_m + 0.05, 0.297, 0.210)?;
        let px = clean.map(|[u, v]| [u + click_px * rng.gaussian(), v + click_px * rng.gaussian()]);
        let fit = plane_from_sheet(&cam.intrinsics, px, 0.297, 0.210).ok()?;
        let mut p = synth.profile.clone();
        let ws = p.workspace.as_mut()?;
        ws.camera_height_m = fit.camera_height_m;
        ws.camera_tilt_deg = fit.tilt_rad.to_degrees();
        ws.camera_roll_deg = Some(fit.roll_rad.to_degrees());
        ws.model = Some(DistanceModel::Plane);
        Some(p)
    })();
    vec![Some(paper), estimated, Some(plane), sheet]
}

/// Relative errors of the solved detections against the truth, split desk / air.
fn solved_errors(profile: &Profile, synth: &crate::synth::Synth) -> Option<(Vec<f64>, Vec<f64>)> {
    let cal = Calibration::from_profile(profile).ok()?;
    let outcomes = crate::formats::solve_frames(&cal, &synth.frames);
    let (mut desk, mut air) = (Vec::new(), Vec::new());
    for (o, t) in outcomes.iter().flatten().zip(&synth.truth) {
        let e = match o {
            Ok(s) => (s.depth.depth_m - t.depth_m).abs() / t.depth_m,
            Err(_) => f64::INFINITY,
        };
        match t.support {
            crate::formats::SupportRecord::Desk => desk.push(e),
            crate::formats::SupportRecord::Air => air.push(e),
        }
    }
    Some((desk, air))
}

/// Sweeps of H, θ, roll, click noise and lens distortion over `base`, and the in-air method
/// against lift height. `progress(done, total)` is called as it goes.
pub fn eval_synth(
    base: &crate::synth::Scene,
    draws: usize,
    seed: u64,
    mut progress: impl FnMut(usize, usize),
) -> SynthReport {
    use crate::synth::{Noise, Scene};
    type Edit = fn(&mut Scene, f64, &mut Noise);
    let sweeps: [(&str, &[f64], Edit); 5] = [
        ("camera height H (m)", &[0.5, 0.6, 0.7, 0.8], |s, v, _| {
            s.workspace.camera_height_m = v;
        }),
        ("tilt θ (°)", &[25.0, 30.0, 35.0, 45.0], |s, v, _| {
            s.workspace.camera_tilt_deg = v;
        }),
        ("roll φ (°)", &[0.0, 5.0, 10.0, 15.0], |s, v, _| {
            s.workspace.camera_roll_deg = v;
        }),
        (
            "marker click noise σ (px)",
            &[0.0, 0.5, 1.0, 2.0],
            |_, v, n| {
                n.click_px = v;
            },
        ),
        ("lens distortion k1", &[0.0, -0.1, -0.2, 0.1], |s, v, _| {
            s.camera.distortion = Some(vec![v, 0.0, 0.0, 0.0, 0.0]);
        }),
    ];
    let lifts = [0.05, 0.10, 0.15, 0.20, 0.30];
    let total = sweeps.iter().map(|s| s.1.len()).sum::<usize>() + lifts.len();
    let mut done = 0;
    let mut rng = Rng::new(seed);
    let mut out = Vec::new();
    for (name, values, edit) in sweeps {
        let mut rows = Vec::new();
        for &v in values {
            let mut errors: Vec<Vec<f64>> = vec![Vec::new(); METHODS.len()];
            let mut failed = vec![0usize; METHODS.len()];
            for d in 0..draws {
                let mut scene = base.clone();
                let mut noise = Noise {
                    click_px: 0.5,
                    box_px: 1.0,
                    seed: seed.wrapping_add(d as u64 * 7919),
                };
                edit(&mut scene, v, &mut noise);
                let Ok(synth) = scene.generate(&noise, false) else {
                    failed.iter_mut().for_each(|f| *f += 1);
                    continue;
                };
                for (m, profile) in method_profiles(&scene, &synth, 0.3, &mut rng)
                    .into_iter()
                    .enumerate()
                {
                    match profile.as_ref().and_then(|p| solved_errors(p, &synth)) {
                        Some((desk, _)) => {
                            if let Some(e) = errors.get_mut(m) {
                                e.extend(desk.iter().filter(|e| e.is_finite()));
                            }
                            if let Some(f) = failed.get_mut(m) {
                                *f += desk.iter().filter(|e| !e.is_finite()).count();
                            }
                        }
                        None => {
                            if let Some(f) = failed.get_mut(m) {
                                *f += 1;
                            }
                        }
                    }
                }
            }
            rows.push(SweepRow {
                value: v,
                methods: METHODS
                    .iter()
                    .enumerate()
                    .map(|(i, m)| {
                        stats(
                            m,
                            errors.get(i).cloned().unwrap_or_default(),
                            failed.get(i).copied().unwrap_or(0),
                        )
                    })
                    .collect(),
            });
            done += 1;
            progress(done, total);
        }
        out.push(Sweep {
            parameter: name.to_owned(),
            rows,
        });
    }
    // The in-air method: one object 10 frames on the desk, then 20 frames held at the lift.
    let mut lift_rows = Vec::new();
    for lift in lifts {
        let mut errors = Vec::new();
        for d in 0..draws {
            let mut scene = base.clone();
            let mut object = match scene.objects.first() {
                Some(o) => o.clone(),
                None => break,
            };
            object.path = (0..30)
                .map(|f| [0.8, 0.0, if f < 10 { 0.0 } else { lift }])
                .collect();
            scene.objects = vec![object];
            scene.frames = Some(30);
            let noise = Noise {
                click_px: 0.5,
                box_px: 1.0,
                seed: seed.wrapping_add(d as u64 * 104_729),
            };
            let Ok(synth) = scene.generate(&noise, false) else {
                continue;
            };
            if let Some((_, air)) = solved_errors(&synth.profile, &synth) {
                errors.extend(air);
            }
        }
        let s = stats("air", errors, 0);
        lift_rows.push(LiftRow {
            lift_m: lift,
            median_percent: s.median_percent,
            p95_percent: s.p95_percent,
            samples: s.samples,
        });
        done += 1;
        progress(done, total);
    }
    SynthReport {
        sweeps: out,
        lift: lift_rows,
        draws,
    }
}
