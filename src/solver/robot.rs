//! Touch-point registration: the rigid transform `robot_from_world` (rotation and translation, no
//! scale) that best maps points given in the World frame onto the same points as the robot
//! touched them in its base frame.
//!
//! The fit is Kabsch's (Umeyama's without scale): with the centroids `w̄`, `r̄` and
//! `M = Σ (r_i − r̄)(w_i − w̄)ᵀ = U Σ Vᵀ`, the rotation is `R = U · diag(1, 1, d) · Vᵀ` with
//! `d = sign det(U Vᵀ)` (so that a reflection is never returned) and the translation
//! `t = r̄ − R w̄`. It minimises `Σ |R w_i + t − r_i|²`.
//!
//! Refused, with the reason: fewer than [`MIN_POINTS`] pairs, a non-finite coordinate, a point
//! given twice (closer than [`REPEAT_TOLERANCE`] of the points' spread), points on one line
//! (their spread across the best line below [`COLLINEAR_TOLERANCE`] of their spread along it:
//! the rotation about that line would be unknown).

use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use thiserror::Error;

use crate::solver::transform::RigidTransform;

/// The fewest point pairs a fit accepts: three points not on one line fix a rigid transform.
pub const MIN_POINTS: usize = 3;

/// Two points closer than this fraction of the points' spread (the largest distance from their
/// centroid) are the same point given twice.
pub const REPEAT_TOLERANCE: f64 = 1e-3;

/// Points whose spread across their best line (RMS) is below this fraction of their spread along
/// it are on one line.
pub const COLLINEAR_TOLERANCE: f64 = 1e-2;

/// A validated `[robot]`: the robot's base frame, in which every output point is given.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotFrame {
    /// The frame's name (`base_link` by default).
    pub frame: String,
    /// `point_in_robot = robot_from_world · point_in_world`, metres.
    pub robot_from_world: RigidTransform,
    /// The RMS residual of the fit it came from, metres, when the profile says.
    pub residual_m: Option<f64>,
}

/// One touched point: where the World frame has it and where the robot touched it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointPair {
    /// The point in the World frame (the profile's), metres.
    pub point_in_world_m: [f64; 3],
    /// The same point in the robot's base frame, metres.
    pub point_in_robot_m: [f64; 3],
}

/// Which of a pair's two points an error is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PointFrame {
    /// `point_in_world_m`.
    World,
    /// `point_in_robot_m`.
    Robot,
}

impl std::fmt::Display for PointFrame {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::World => "world",
            Self::Robot => "robot",
        })
    }
}

/// Why no transform was fitted. Points are numbered from 1 in the order given.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RegistrationError {
    /// Fewer than [`MIN_POINTS`] pairs.
    #[error(
        "the touch points must be at least {MIN_POINTS} (not on one line) to fix a rigid transform, got {count}"
    )]
    TooFew {
        /// How many were given.
        count: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("point {point}: its {frame} coordinates must be finite, got {value:?}")]
    NonFinite {
        /// The point, from 1.
        point: usize,
        /// Which of its two points.
        frame: PointFrame,
        /// The coordinates, metres.
        value: [f64; 3],
    },
    /// Two points coincide.
    #[error(
        "point {second} repeats point {first}: their {frame} coordinates are {distance_m:.3e} m apart, \
         under {REPEAT_TOLERANCE} of the points' spread ({spread_m:.3} m); touch distinct points"
    )]
    Repeated {
        /// The earlier point, from 1.
        first: usize,
        /// The later point, from 1.
        second: usize,
        /// In which frame they coincide.
        frame: PointFrame,
        /// Their distance, metres.
        distance_m: f64,
        /// The largest distance of a point from the centroid, metres.
        spread_m: f64,
    },
    /// The points lie on one line (or all at one place).
    #[error(
        "the {frame} points are collinear: their spread across their best line is {across_m:.3e} m, \
         {ratio:.2e} of their spread along it ({along_m:.3} m), under {COLLINEAR_TOLERANCE}; the \
         rotation about that line would be unknown — touch at least three points not on one line \
         (e.g. three corners of the tag)"
    )]
    Collinear {
        /// Which frame's points.
        frame: PointFrame,
        /// RMS distance along the line, metres.
        along_m: f64,
        /// RMS distance across it (the second principal axis), metres.
        across_m: f64,
        /// `across_m / along_m`.
        ratio: f64,
    },
    /// The decomposition failed (never for finite, non-degenerate points).
    #[error("the fit's singular value decomposition failed")]
    Decomposition,
}

/// A fitted `robot_from_world` and how well it fits.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotFit {
    /// `point_in_robot = robot_from_world · point_in_world`.
    pub robot_from_world: RigidTransform,
    /// `sqrt(mean |robot_from_world · w_i − r_i|²)`, metres.
    pub rms_residual_m: f64,
    /// `|robot_from_world · w_i − r_i|` of each point, in the order given, metres.
    pub residuals_m: Vec<f64>,
    /// The index (from 0) of the point with the largest residual.
    pub worst_point: usize,
}

impl RobotFit {
    /// The largest residual, metres.
    pub fn worst_residual_m(&self) -> f64 {
        self.residuals_m
            .get(self.worst_point)
            .copied()
            .unwrap_or(0.0)
    }
}

fn centroid(points: &[Vector3<f64>]) -> Vector3<f64> {
    let sum: Vector3<f64> = points.iter().sum();
    sum / points.len().max(1) as f64
}

/// Refuse repeated and collinear points of one frame.
fn check_spread(points: &[Vector3<f64>], frame: PointFrame) -> Result<(), RegistrationError> {
    let c = centroid(points);
    let spread_m = points.iter().map(|p| (p - c).norm()).fold(0.0, f64::max);
    for (j, pj) in points.iter().enumerate() {
        for (i, pi) in points.iter().enumerate().take(j) {
            let distance_m = (pj - pi).norm();
            if distance_m <= REPEAT_TOLERANCE * spread_m || spread_m == 0.0 {
                return Err(RegistrationError::Repeated {
                    first: i + 1,
                    second: j + 1,
                    frame,
                    distance_m,
                    spread_m,
                });
            }
        }
    }
    let scatter: Matrix3<f64> = points
        .iter()
        .map(|p| (p - c) * (p - c).transpose())
        .sum::<Matrix3<f64>>()
        / points.len() as f64;
    let mut variances: Vec<f64> = SymmetricEigen::new(scatter)
        .eigenvalues
        .iter()
        .map(|v| v.max(0.0))
        .collect();
    variances.sort_by(|a, b| b.total_cmp(a));
    let along_m = variances.first().copied().unwrap_or(0.0).sqrt();
    let across_m = variances.get(1).copied().unwrap_or(0.0).sqrt();
    let ratio = across_m / along_m;
    if !(ratio >= COLLINEAR_TOLERANCE) {
        return Err(RegistrationError::Collinear {
            frame,
            along_m,
            across_m,
            ratio,
        });
    }
    Ok(())
}

/// The rotation nearest to `m` (Frobenius), never a reflection: with `m = U Σ Vᵀ`,
/// `U · diag(1, 1, d) · Vᵀ`, `d` flipping the direction of the smallest singular value when
/// `U Vᵀ` is a reflection (Kabsch's fix); `None` when the decomposition fails.
pub(crate) fn nearest_rotation(m: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    let svd = m.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let mut d = Vector3::repeat(1.0);
    if (u * v_t).determinant() < 0.0 {
        let smallest = svd
            .singular_values
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(b.1))
            .map_or(2, |(i, _)| i);
        if let Some(v) = d.get_mut(smallest) {
            *v = -1.0;
        }
    }
    Some(u * Matrix3::from_diagonal(&d) * v_t)
}

/// Fit `robot_from_world` (rigid, no scale) to touched point pairs.
///
/// # Errors
/// [`RegistrationError`]: too few, non-finite, repeated or collinear points.
pub fn fit_robot_from_world(pairs: &[PointPair]) -> Result<RobotFit, RegistrationError> {
    if pairs.len() < MIN_POINTS {
        return Err(RegistrationError::TooFew { count: pairs.len() });
    }
    for (i, p) in pairs.iter().enumerate() {
        for (frame, value) in [
            (PointFrame::World, p.point_in_world_m),
            (PointFrame::Robot, p.point_in_robot_m),
        ] {
            if !value.iter().all(|v| v.is_finite()) {
                return Err(RegistrationError::NonFinite {
                    point: i + 1,
                    frame,
                    value,
                });
            }
        }
    }
    let world: Vec<Vector3<f64>> = pairs
        .iter()
        .map(|p| Vector3::from(p.point_in_world_m))
        .collect();
    let robot: Vec<Vector3<f64>> = pairs
        .iter()
        .map(|p| Vector3::from(p.point_in_robot_m))
        .collect();
    check_spread(&world, PointFrame::World)?;
    check_spread(&robot, PointFrame::Robot)?;
    let world_mean = centroid(&world);
    let robot_mean = centroid(&robot);
    let m: Matrix3<f64> = world
        .iter()
        .zip(&robot)
        .map(|(w, r)| (r - robot_mean) * (w - world_mean).transpose())
        .sum();
    let rotation = nearest_rotation(&m).ok_or(RegistrationError::Decomposition)?;
    let translation = robot_mean - rotation * world_mean;
    if !(rotation.iter().all(|v| v.is_finite()) && translation.iter().all(|v| v.is_finite())) {
        return Err(RegistrationError::Decomposition);
    }
    let robot_from_world = RigidTransform {
        rotation: [
            [rotation.m11, rotation.m12, rotation.m13],
            [rotation.m21, rotation.m22, rotation.m23],
            [rotation.m31, rotation.m32, rotation.m33],
        ],
        translation_m: [translation.x, translation.y, translation.z],
    };
    let residuals_m: Vec<f64> = world
        .iter()
        .zip(&robot)
        .map(|(w, r)| (rotation * w + translation - r).norm())
        .collect();
    let rms_residual_m =
        (residuals_m.iter().map(|e| e * e).sum::<f64>() / residuals_m.len() as f64).sqrt();
    let worst_point = residuals_m
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map_or(0, |(i, _)| i);
    Ok(RobotFit {
        robot_from_world,
        rms_residual_m,
        residuals_m,
        worst_point,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A rotation from a unit axis and an angle (Rodrigues).
    fn rotation(axis: [f64; 3], angle_rad: f64) -> [[f64; 3]; 3] {
        let a = Vector3::from(axis).normalize();
        let r = nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(a), angle_rad);
        [0, 1, 2].map(|i| [0, 1, 2].map(|j| r[(i, j)]))
    }

    /// Robot poses to recover: a few rotations (about z as a robot on the table, and tilted) and
    /// translations.
    fn poses() -> Vec<RigidTransform> {
        vec![
            RigidTransform {
                rotation: rotation([0.0, 0.0, 1.0], 0.0),
                translation_m: [0.42, -0.10, -0.05],
            },
            RigidTransform {
                rotation: rotation([0.0, 0.0, 1.0], 2.4),
                translation_m: [-0.3, 0.8, 0.02],
            },
            RigidTransform {
                rotation: rotation([0.3, -0.5, 0.8], -1.1),
                translation_m: [1.2, 0.05, -0.4],
            },
            RigidTransform {
                rotation: rotation([1.0, 0.0, 0.0], std::f64::consts::PI),
                translation_m: [0.0, 0.0, 0.9],
            },
        ]
    }

    /// Points on and above a table, as an operator touches them: a 10 cm tag's corners and a few
    /// more.
    fn world_points() -> Vec<[f64; 3]> {
        vec![
            [0.05, 0.05, 0.0],
            [-0.05, 0.05, 0.0],
            [-0.05, -0.05, 0.0],
            [0.05, -0.05, 0.0],
            [0.35, 0.20, 0.0],
            [0.30, -0.25, 0.0],
            [0.10, 0.0, 0.15],
            [-0.20, 0.30, 0.05],
            [0.45, 0.0, 0.0],
            [0.20, 0.35, 0.10],
            [-0.15, -0.30, 0.0],
            [0.25, -0.10, 0.25],
        ]
    }

    fn pairs(pose: &RigidTransform, world: &[[f64; 3]], noise_m: &[[f64; 3]]) -> Vec<PointPair> {
        world
            .iter()
            .enumerate()
            .map(|(i, &w)| {
                let r = pose.transform_point(w);
                let n = noise_m.get(i).copied().unwrap_or([0.0; 3]);
                PointPair {
                    point_in_world_m: w,
                    point_in_robot_m: [r[0] + n[0], r[1] + n[1], r[2] + n[2]],
                }
            })
            .collect()
    }

    fn max_difference(a: &RigidTransform, b: &RigidTransform) -> (f64, f64) {
        let rot = a
            .rotation
            .iter()
            .flatten()
            .zip(b.rotation.iter().flatten())
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        let t = a
            .translation_m
            .iter()
            .zip(b.translation_m)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        (rot, t)
    }

    #[test]
    fn exact_points_give_the_pose_back_to_1e9() {
        for pose in poses() {
            for count in [3, 4, 8] {
                let world = world_points();
                let fit = fit_robot_from_world(&pairs(&pose, &world[..count], &[])).unwrap();
                let (rot, t) = max_difference(&fit.robot_from_world, &pose);
                assert!(rot < 1e-9 && t < 1e-9, "{count} points: {rot:e} {t:e}");
                assert!(fit.rms_residual_m < 1e-9, "{}", fit.rms_residual_m);
                assert_eq!(fit.residuals_m.len(), count);
                let r = fit.robot_from_world.rotation;
                let det = r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
                    - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
                    + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]);
                assert!(
                    (det - 1.0).abs() < 1e-12,
                    "a rotation, not a reflection: {det}"
                );
            }
        }
    }

    /// Robot noise: each coordinate off by a uniform amount in `±half_width_m` (a robot's
    /// repeatability quoted as ±0.5 mm is a band 1 mm wide), from a small deterministic generator
    /// (no dependency on a random crate).
    fn noise(seed: u64, count: usize, half_width_m: f64) -> Vec<[f64; 3]> {
        let mut state = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
        let mut uniform = || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        (0..count)
            .map(|_| [0, 1, 2].map(|_| half_width_m * (2.0 * uniform() - 1.0)))
            .collect()
    }

    #[test]
    fn one_millimetre_of_robot_noise_leaves_residuals_under_a_millimetre() {
        let world = world_points();
        for (k, pose) in poses()
            .iter()
            .enumerate()
            .flat_map(|(k, p)| (0..5).map(move |s| (k * 5 + s, p)))
        {
            let n = noise(k as u64 + 7, world.len(), 0.0005);
            let fit = fit_robot_from_world(&pairs(pose, &world, &n)).unwrap();
            for (i, e) in fit.residuals_m.iter().enumerate() {
                assert!(*e <= 0.001, "seed {k} point {}: {e}", i + 1);
            }
            // Least squares never does worse than the true transform, whose residuals are the
            // noise itself.
            let rms_noise_m = (n
                .iter()
                .map(|e| Vector3::from(*e).norm_squared())
                .sum::<f64>()
                / n.len() as f64)
                .sqrt();
            assert!(fit.rms_residual_m <= rms_noise_m + 1e-15);
            assert!(
                (fit.worst_residual_m() - fit.residuals_m.iter().copied().fold(0.0, f64::max))
                    .abs()
                    < 1e-15
            );
            // The transform is recovered: every point lands within 1 mm of where it truly is.
            for w in &world {
                let error_m = (Vector3::from(fit.robot_from_world.transform_point(*w))
                    - Vector3::from(pose.transform_point(*w)))
                .norm();
                assert!(error_m < 0.001, "seed {k}: {error_m}");
            }
            let (rot, t) = max_difference(&fit.robot_from_world, pose);
            assert!(rot < 0.005 && t < 0.002, "seed {k}: {rot} {t}");
        }
    }

    #[test]
    fn a_bad_point_has_the_largest_residual() {
        let world = world_points();
        let mut n = vec![[0.0; 3]; world.len()];
        n[5] = [0.02, 0.0, 0.0];
        let fit = fit_robot_from_world(&pairs(&poses()[1], &world, &n)).unwrap();
        assert_eq!(fit.worst_point, 5);
        assert!(fit.worst_residual_m() > 0.01);
    }

    #[test]
    fn fewer_than_three_points_are_refused() {
        let world = world_points();
        let e = fit_robot_from_world(&pairs(&poses()[0], &world[..2], &[])).unwrap_err();
        assert_eq!(e, RegistrationError::TooFew { count: 2 });
        assert!(e.to_string().contains("at least 3"), "{e}");
    }

    #[test]
    fn a_repeated_point_is_refused_naming_both() {
        let mut world = world_points();
        world[3] = world[1];
        let e = fit_robot_from_world(&pairs(&poses()[0], &world, &[])).unwrap_err();
        assert!(
            matches!(
                e,
                RegistrationError::Repeated {
                    first: 2,
                    second: 4,
                    frame: PointFrame::World,
                    ..
                }
            ),
            "{e:?}"
        );
        let text = e.to_string();
        assert!(text.contains("point 4 repeats point 2"), "{text}");
        // Repeated only in the robot's frame: the robot touched the same spot twice.
        let world = world_points();
        let mut p = pairs(&poses()[2], &world, &[]);
        p[6].point_in_robot_m = p[0].point_in_robot_m;
        let e = fit_robot_from_world(&p).unwrap_err();
        assert!(e.to_string().contains("their robot coordinates"), "{e}");
    }

    #[test]
    fn collinear_points_are_refused_saying_why() {
        let world: Vec<[f64; 3]> = (0..5).map(|i| [0.1 * f64::from(i), 0.0, 0.0]).collect();
        let e = fit_robot_from_world(&pairs(&poses()[1], &world, &[])).unwrap_err();
        let text = e.to_string();
        assert!(
            matches!(
                e,
                RegistrationError::Collinear {
                    frame: PointFrame::World,
                    ..
                }
            ),
            "{e:?}"
        );
        assert!(text.contains("collinear") && text.contains("rotation about that line"));
        // Almost collinear (0.1 mm off a 40 cm line) is refused too; 2 cm off is not.
        let mut world = world;
        world[2][1] = 0.0001;
        assert!(fit_robot_from_world(&pairs(&poses()[1], &world, &[])).is_err());
        world[2][1] = 0.02;
        assert!(fit_robot_from_world(&pairs(&poses()[1], &world, &[])).is_ok());
    }

    #[test]
    fn non_finite_coordinates_are_refused_naming_the_point() {
        let world = world_points();
        let mut p = pairs(&poses()[0], &world, &[]);
        p[2].point_in_robot_m[1] = f64::NAN;
        let e = fit_robot_from_world(&p).unwrap_err();
        assert!(
            e.to_string().starts_with("point 3: its robot coordinates"),
            "{e}"
        );
    }
}
