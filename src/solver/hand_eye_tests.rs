#![allow(clippy::unwrap_used, clippy::indexing_slicing)]
use super::*;
use crate::solver::camera::Distortion;

fn camera() -> Intrinsics {
    Intrinsics {
        width_px: 1280,
        height_px: 800,
        fx_px: 910.0,
        fy_px: 905.0,
        cx_px: 641.0,
        cy_px: 399.0,
        distortion: Distortion::from_array([-0.08, 0.02, 0.001, -0.0005, 0.0]),
    }
}

fn rot(axis: [f64; 3], deg: f64) -> Matrix3<f64> {
    Rotation3::from_axis_angle(
        &nalgebra::Unit::new_normalize(Vector3::from(axis)),
        deg.to_radians(),
    )
    .into_inner()
}

/// The camera 1.1 m ahead of the base, 0.8 m up, looking back and down at the workspace.
fn truth() -> (Pose, Pose) {
    let eye = Vector3::new(1.1, 0.25, 0.8);
    let forward = (Vector3::new(0.45, 0.0, 0.25) - eye).normalize();
    let right = forward.cross(&Vector3::z()).normalize();
    let down = forward.cross(&right);
    let base_from_camera = (Matrix3::from_columns(&[right, down, forward]), eye);
    let gripper_from_tag = (rot([0.3, -1.0, 0.2], 12.0), Vector3::new(0.01, -0.02, 0.09));
    (base_from_camera, gripper_from_tag)
}

/// Views of the tag turned toward the camera from `n` places, each tilted and spun differently.
fn views(n: usize, size_m: f64, noise: impl Fn(usize) -> [f64; 2]) -> Vec<GripperTagView> {
    let k = camera();
    let (x, z) = truth();
    (0..n)
        .map(|i| {
            let f = i as f64;
            let place = Vector3::new(
                0.45 + 0.12 * (1.3 * f).sin(),
                0.15 * (0.7 * f).cos(),
                0.25 + 0.1 * (2.1 * f).sin(),
            );
            // The tag's z toward the camera, then tilted about a turning axis and spun.
            let toward = (x.1 - place).normalize();
            let facing = Rotation3::rotation_between(&Vector3::z(), &toward)
                .unwrap()
                .into_inner();
            let tilt = rot(
                [(0.9 * f).cos(), (0.9 * f).sin(), 0.0],
                25.0 * (1.7 * f).sin(),
            );
            let spin = rot([0.0, 0.0, 1.0], 40.0 * f);
            let base_from_tag = (facing * tilt * spin, place);
            let base_from_gripper = compose(&base_from_tag, &inverse(&z));
            let camera_from_tag = compose(&inverse(&x), &base_from_tag);
            let mut c = 0;
            let corners_px = tag_corners(size_m).map(|p| {
                let q = camera_from_tag.0 * p + camera_from_tag.1;
                let px = k.project_to_raw_px([q[0], q[1], q[2]]).unwrap();
                let e = noise(4 * i + c);
                c += 1;
                [px[0] + e[0], px[1] + e[1]]
            });
            GripperTagView {
                base_from_gripper: from_pose(&base_from_gripper),
                corners_px,
            }
        })
        .collect()
}

/// The angle between two rotations, degrees (from the chord: exact near zero, where acos is not).
fn rotation_error_deg(a: &RigidTransform, b: &Pose) -> f64 {
    let chord = (to_pose(a).0 - b.0).norm() / 8f64.sqrt();
    (2.0 * chord.min(1.0).asin()).to_degrees()
}

fn translation_error_m(a: &RigidTransform, b: &Pose) -> f64 {
    (to_pose(a).1 - b.1).norm()
}

#[test]
fn exact_views_give_both_poses_exactly() {
    let (x, z) = truth();
    let fit = fit_gripper_tag(&camera(), 0.08, &views(12, 0.08, |_| [0.0; 2])).unwrap();
    assert!(
        rotation_error_deg(&fit.base_from_camera, &x) < 1e-9,
        "{fit:?}"
    );
    assert!(
        translation_error_m(&fit.base_from_camera, &x) < 1e-9,
        "{fit:?}"
    );
    assert!(
        rotation_error_deg(&fit.gripper_from_tag, &z) < 1e-9,
        "{fit:?}"
    );
    assert!(
        translation_error_m(&fit.gripper_from_tag, &z) < 1e-9,
        "{fit:?}"
    );
    assert!(fit.rms_px < 1e-6 && fit.residual_m < 1e-9, "{fit:?}");
    assert_eq!(fit.residuals_px.len(), 12);
}

#[test]
fn the_algebraic_start_is_near_and_noise_shows_in_sigma() {
    let k = camera();
    let (x, _) = truth();
    // A fixed pseudo-random ±0.5 px pattern.
    let noise = |i: usize| {
        let a = ((i as f64 + 1.0) * 12.9898).sin() * 43_758.545;
        let b = ((i as f64 + 1.0) * 78.233).sin() * 12_345.678;
        [a.rem_euclid(1.0) - 0.5, b.rem_euclid(1.0) - 0.5]
    };
    let seen = views(20, 0.08, noise);
    let tags: Vec<Pose> = seen
        .iter()
        .map(|v| tag_pose(&k, 0.08, &v.corners_px).unwrap())
        .collect();
    let (x0, _) = closed_form(&seen, &tags).unwrap();
    assert!((x0.1 - x.1).norm() < 0.1, "start {:?}", x0.1);
    let fit = fit_gripper_tag(&k, 0.08, &seen).unwrap();
    let e = translation_error_m(&fit.base_from_camera, &x);
    assert!(e < 3e-3, "{e} m: {fit:?}");
    assert!(fit.rms_px > 0.1 && fit.rms_px < 0.5, "{fit:?}");
    assert!(fit.camera_position_sigma_m > 0.0 && e < 5.0 * fit.camera_position_sigma_m);
    assert!(fit.camera_rotation_sigma_deg > 0.0);
}

#[test]
fn too_few_views_one_axis_and_bad_numbers_are_refused() {
    let k = camera();
    let two = views(2, 0.08, |_| [0.0; 2]);
    assert_eq!(
        fit_gripper_tag(&k, 0.08, &two),
        Err(HandEyeError::TooFew { count: 2 })
    );
    // The same pose three times: no rotation at all.
    let one = views(1, 0.08, |_| [0.0; 2]);
    let same = [one[0], one[0], one[0]];
    let e = fit_gripper_tag(&k, 0.08, &same).unwrap_err();
    assert!(matches!(e, HandEyeError::OneAxis { .. }), "{e}");
    assert!(e.to_string().contains("two different axes"), "{e}");
    let mut bad = views(5, 0.08, |_| [0.0; 2]);
    bad[3].corners_px[2][0] = f64::NAN;
    assert_eq!(
        fit_gripper_tag(&k, 0.08, &bad),
        Err(HandEyeError::NotFinite { view: 4 })
    );
}
