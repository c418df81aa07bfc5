//! OpenCV's `cornerSubPix`.

use super::plane::Plane;

/// OpenCV's `cornerSubPix` on one corner: the point where the image gradients in a
/// `(2·half_window + 1)²` window are orthogonal to the lines to it, iterated until the step is
/// below `eps_px` or `max_iter` iterations. Returns the initial point if it moves more than the
/// window.
pub(super) fn corner_subpix(
    img: &Plane,
    start: [f64; 2],
    half_window: usize,
    max_iter: usize,
    eps_px: f64,
) -> [f64; 2] {
    let hw = half_window as isize;
    let side = 2 * half_window + 1;
    let hwf = half_window as f64;
    let mask: Vec<f64> = (0..side * side)
        .map(|k| {
            let (y, x) = ((k / side) as f64 - hwf, (k % side) as f64 - hwf);
            (-(x * x) / (hwf * hwf)).exp() * (-(y * y) / (hwf * hwf)).exp()
        })
        .collect();
    let mut c = start;
    let mut patch = vec![0.0_f64; (side + 2) * (side + 2)];
    for _ in 0..max_iter {
        for (k, p) in patch.iter_mut().enumerate() {
            let (y, x) = (
                (k / (side + 2)) as f64 - hwf - 1.0,
                (k % (side + 2)) as f64 - hwf - 1.0,
            );
            *p = img.sample(c[0] + x, c[1] + y);
        }
        let at = |x: isize, y: isize| {
            patch
                .get(((y + hw + 1) as usize) * (side + 2) + (x + hw + 1) as usize)
                .copied()
                .unwrap_or(0.0)
        };
        let (mut a, mut b, mut cc, mut bb1, mut bb2) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for (k, m) in mask.iter().enumerate() {
            let (y, x) = ((k / side) as isize - hw, (k % side) as isize - hw);
            let gx = at(x + 1, y) - at(x - 1, y);
            let gy = at(x, y + 1) - at(x, y - 1);
            let (gxx, gxy, gyy) = (gx * gx * m, gx * gy * m, gy * gy * m);
            a += gxx;
            b += gxy;
            cc += gyy;
            bb1 += gxx * x as f64 + gxy * y as f64;
            bb2 += gxy * x as f64 + gyy * y as f64;
        }
        let det = a * cc - b * b;
        if det.abs() <= f64::EPSILON * f64::EPSILON {
            break;
        }
        let s = 1.0 / det;
        let n = [
            c[0] + cc * s * bb1 - b * s * bb2,
            c[1] - b * s * bb1 + a * s * bb2,
        ];
        let err = (n[0] - c[0]).powi(2) + (n[1] - c[1]).powi(2);
        c = n;
        if c[0] < 0.0
            || c[0] >= img.w as f64
            || c[1] < 0.0
            || c[1] >= img.h as f64
            || err <= eps_px * eps_px
        {
            break;
        }
    }
    if (c[0] - start[0]).abs() > hwf
        || (c[1] - start[1]).abs() > hwf
        || !c[0].is_finite()
        || !c[1].is_finite()
    {
        return start;
    }
    c
}
