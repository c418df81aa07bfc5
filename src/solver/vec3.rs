//! Three-vectors as `[f64; 3]`: the handful of operations the plane geometry needs.

/// A 3-vector.
pub type V3 = [f64; 3];

/// a · b.
pub fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// a − b.
pub fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// a + b.
pub fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// s·a.
pub fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// a × b.
pub fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// |a|.
pub fn norm(a: V3) -> f64 {
    dot(a, a).sqrt()
}

/// Where the ray `t·ray` from the camera's centre meets the plane `normal·X + height_m = 0`: the
/// scale `t` (the depth, for a pixel ray with z = 1); `None` when the ray runs parallel to the
/// plane or away from it (at or above the horizon).
pub fn ray_plane_scale(ray: V3, normal: V3, height_m: f64) -> Option<f64> {
    let d = dot(normal, ray);
    (d < 0.0).then(|| -height_m / d)
}

/// a / |a| (a itself when it is zero).
pub fn unit(a: V3) -> V3 {
    scale(a, 1.0 / norm(a).max(1e-300))
}
