//! Rigid transforms `target_from_source`, and the file contract's default World frame for a
//! camera of tilt θ, roll φ, offset X_camera and height H.

/// A rigid transform `target_from_source`: `p_target = rotation · p_source + translation_m`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidTransform {
    /// 3×3 rotation, row-major.
    pub rotation: [[f64; 3]; 3],
    /// Translation, metres.
    pub translation_m: [f64; 3],
}

impl RigidTransform {
    /// The identity: `target` and `source` are one frame.
    pub const IDENTITY: Self = Self {
        rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        translation_m: [0.0; 3],
    };

    /// From a translation and a rotation quaternion `[x, y, z, w]` (ROS's order, as `/tf` and
    /// `tf2_echo` give it), normalised.
    pub fn from_translation_quaternion(translation_m: [f64; 3], [x, y, z, w]: [f64; 4]) -> Self {
        let r = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z))
            .to_rotation_matrix();
        let m = r.matrix();
        Self {
            rotation: [0, 1, 2].map(|i| [0, 1, 2].map(|j| m[(i, j)])),
            translation_m,
        }
    }

    /// Apply to a point.
    pub fn transform_point(&self, p: [f64; 3]) -> [f64; 3] {
        let r = &self.rotation;
        let t = &self.translation_m;
        [
            r[0][0] * p[0] + r[0][1] * p[1] + r[0][2] * p[2] + t[0],
            r[1][0] * p[0] + r[1][1] * p[1] + r[1][2] * p[2] + t[1],
            r[2][0] * p[0] + r[2][1] * p[1] + r[2][2] * p[2] + t[2],
        ]
    }

    /// Apply the inverse (`source_from_target`) to a point: `rotation⊤ · (p − translation_m)`.
    pub fn inverse_transform_point(&self, p: [f64; 3]) -> [f64; 3] {
        let r = &self.rotation;
        let d = [
            p[0] - self.translation_m[0],
            p[1] - self.translation_m[1],
            p[2] - self.translation_m[2],
        ];
        [
            r[0][0] * d[0] + r[1][0] * d[1] + r[2][0] * d[2],
            r[0][1] * d[0] + r[1][1] * d[1] + r[2][1] * d[2],
            r[0][2] * d[0] + r[1][2] * d[1] + r[2][2] * d[2],
        ]
    }

    /// The inverse, `source_from_target`.
    pub fn inverse(&self) -> Self {
        let col = |j: usize| self.rotation.map(|row| row.get(j).copied().unwrap_or(0.0));
        let rotation = [col(0), col(1), col(2)];
        let p = Self {
            rotation,
            translation_m: [0.0; 3],
        }
        .transform_point(self.translation_m);
        Self {
            rotation,
            translation_m: [-p[0], -p[1], -p[2]],
        }
    }

    /// The composition `self · source_from_inner` (`a_from_b · b_from_c = a_from_c`).
    pub fn compose(&self, inner: &Self) -> Self {
        let r = &self.rotation;
        let col = |j: usize| inner.rotation.map(|row| row.get(j).copied().unwrap_or(0.0));
        let rotation = [0, 1, 2].map(|i| {
            let row = r.get(i).copied().unwrap_or([0.0; 3]);
            [0, 1, 2].map(|j| {
                let c = col(j);
                row[0] * c[0] + row[1] * c[1] + row[2] * c[2]
            })
        });
        Self {
            rotation,
            translation_m: self.transform_point(inner.translation_m),
        }
    }

    /// As a 4×4 row-major matrix.
    pub fn to_matrix_row_major(&self) -> [f64; 16] {
        let r = &self.rotation;
        let t = &self.translation_m;
        [
            r[0][0], r[0][1], r[0][2], t[0], //
            r[1][0], r[1][1], r[1][2], t[1], //
            r[2][0], r[2][1], r[2][2], t[2], //
            0.0, 0.0, 0.0, 1.0,
        ]
    }

    /// The default World frame of the file contract for tilt θ, offset X_camera and height H:
    /// columns `x_cam = (0, −1, 0)`, `y_cam = (−sin θ, 0, −cos θ)`, `z_cam = (cos θ, 0, −sin θ)`,
    /// camera centre `(X_camera, 0, H)`.
    pub fn default_world_from_camera(
        tilt_rad: f64,
        camera_offset_m: f64,
        camera_height_m: f64,
    ) -> Self {
        let (s, c) = tilt_rad.sin_cos();
        Self {
            rotation: [[0.0, -s, c], [-1.0, 0.0, 0.0], [0.0, -c, -s]],
            translation_m: [camera_offset_m, 0.0, camera_height_m],
        }
    }

    /// The same camera rolled by φ about its optical axis:
    /// `world_from_camera(θ, φ) = world_from_camera(θ, 0) · Rz(φ)`.
    pub fn default_world_from_rolled_camera(
        tilt_rad: f64,
        roll_rad: f64,
        camera_offset_m: f64,
        camera_height_m: f64,
    ) -> Self {
        let mut t = Self::default_world_from_camera(tilt_rad, camera_offset_m, camera_height_m);
        let (s, c) = roll_rad.sin_cos();
        let rz = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]];
        let r0 = t.rotation;
        for (row, r0_row) in t.rotation.iter_mut().zip(r0) {
            for (j, out) in row.iter_mut().enumerate() {
                *out = r0_row
                    .iter()
                    .zip(rz)
                    .map(|(a, rz_row)| a * rz_row.get(j).copied().unwrap_or(0.0))
                    .sum();
            }
        }
        t
    }
}

#[cfg(test)]
#[allow(clippy::float_cmp)]
mod tests {
    use super::*;

    #[test]
    fn default_world_from_camera_has_the_contract_axes() {
        let t = RigidTransform::default_world_from_camera(0.6, 0.2, 0.7);
        let (s, c) = 0.6_f64.sin_cos();
        // Columns are x_cam, y_cam, z_cam in world coordinates.
        let col = |j: usize| [t.rotation[0][j], t.rotation[1][j], t.rotation[2][j]];
        assert_eq!(col(0), [0.0, -1.0, 0.0]);
        assert_eq!(col(1), [-s, 0.0, -c]);
        assert_eq!(col(2), [c, 0.0, -s]);
        assert_eq!(t.transform_point([0.0; 3]), [0.2, 0.0, 0.7]);
        let m = t.to_matrix_row_major();
        assert_eq!(m[3], 0.2);
        assert_eq!(m[15], 1.0);
    }

    #[test]
    fn a_composition_applies_the_inner_transform_first() {
        let a = RigidTransform::default_world_from_rolled_camera(0.6, 0.13, 0.2, 0.7);
        let b = RigidTransform::default_world_from_rolled_camera(-0.4, 1.3, -0.1, 0.3);
        let p = [0.11, -0.27, 0.93];
        let ab = a.compose(&b).transform_point(p);
        let expected = a.transform_point(b.transform_point(p));
        for (x, y) in ab.iter().zip(expected) {
            assert!((x - y).abs() < 1e-15, "{ab:?} vs {expected:?}");
        }
    }

    #[test]
    fn the_inverse_undoes_the_transform() {
        let t = RigidTransform::default_world_from_rolled_camera(0.6, 0.13, 0.2, 0.7);
        let p_camera = [0.11, -0.27, 0.93];
        let back = t.inverse_transform_point(t.transform_point(p_camera));
        for (a, b) in back.iter().zip(p_camera) {
            assert!((a - b).abs() < 1e-12, "{back:?} vs {p_camera:?}");
        }
        // The camera centre is the camera frame's origin.
        let origin = t.inverse_transform_point(t.translation_m);
        assert!(origin.iter().all(|v| v.abs() < 1e-15), "{origin:?}");
    }
}
