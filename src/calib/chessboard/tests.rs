#![allow(clippy::cast_lossless)]

use super::*;
use nalgebra::{Rotation3, Vector3};

/// Pinhole camera with OpenCV's Brown–Conrady distortion.
#[derive(Clone, Copy)]
struct Cam {
    f: [f64; 2],
    c: [f64; 2],
    d: [f64; 5],
}

impl Cam {
    fn distort(&self, x: f64, y: f64) -> [f64; 2] {
        let [k1, k2, p1, p2, k3] = self.d;
        let r2 = x * x + y * y;
        let rad = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        let xd = x * rad + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
        let yd = y * rad + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
        [self.f[0] * xd + self.c[0], self.f[1] * yd + self.c[1]]
    }

    fn undistort(&self, u: f64, v: f64) -> [f64; 2] {
        let [k1, k2, p1, p2, k3] = self.d;
        let (xd, yd) = ((u - self.c[0]) / self.f[0], (v - self.c[1]) / self.f[1]);
        let (mut x, mut y) = (xd, yd);
        for _ in 0..20 {
            let r2 = x * x + y * y;
            let rad = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
            x = (xd - 2.0 * p1 * x * y - p2 * (r2 + 2.0 * x * x)) / rad;
            y = (yd - p1 * (r2 + 2.0 * y * y) - 2.0 * p2 * x * y) / rad;
        }
        [x, y]
    }
}

/// A board (square side 1 unit, inner corner (i, j) at (i, j)) seen by a camera.
struct Scene {
    cam: Cam,
    camera_from_board: Rotation3<f64>,
    t: Vector3<f64>,
    cols: usize,
    rows: usize,
    /// Board x range painted with a grey occluder, if any.
    occluder_x: Option<(f64, f64)>,
    /// A board rectangle `[x0, y0, x1, y1]` painted with a grey level, if any.
    patch: Option<([f64; 4], f64)>,
    /// Width of the white printed margin around the squares, squares.
    margin: f64,
    /// A frame around the margin: width (squares) and grey level.
    frame: Option<(f64, f64)>,
    /// Gaussian PSF, pixels. "Clean" renders use 1.2 px: cornerSubPix's gradient
    /// orthogonality is biased by up to ~0.08 px on aliased (unblurred) box-filtered edges.
    blur_px: f64,
    gradient: f64,
    noise: f64,
    w: usize,
    h: usize,
}

impl Scene {
    fn new(cols: usize, rows: usize, rot: [f64; 3], dist: f64) -> Self {
        let cam = Cam {
            f: [520.0, 520.0],
            c: [321.3, 238.7],
            d: [0.0; 5],
        };
        let camera_from_board = Rotation3::new(Vector3::from(rot));
        let centre = Vector3::new((cols as f64 - 1.0) / 2.0, (rows as f64 - 1.0) / 2.0, 0.0);
        let t = Vector3::new(0.0, 0.0, dist) - camera_from_board * centre;
        Scene {
            cam,
            camera_from_board,
            t,
            cols,
            rows,
            occluder_x: None,
            patch: None,
            margin: 0.7,
            frame: None,
            blur_px: 1.2,
            gradient: 1.0,
            noise: 0.0,
            w: 640,
            h: 480,
        }
    }

    fn value(&self, u: f64, v: f64) -> f64 {
        let [x, y] = self.cam.undistort(u, v);
        let rt = self.camera_from_board.inverse();
        let o = rt * (-self.t);
        let d = rt * Vector3::new(x, y, 1.0);
        let s = -o.z / d.z;
        if !(s > 0.0) {
            return 110.0;
        }
        let (bx, by) = (o.x + s * d.x, o.y + s * d.y);
        if let Some((a, b)) = self.occluder_x
            && bx > a
            && bx < b
            && by > -1.8
            && by < self.rows as f64 + 0.8
        {
            return 90.0;
        }
        if let Some(([x0, y0, x1, y1], level)) = self.patch
            && bx > x0
            && bx < x1
            && by > y0
            && by < y1
        {
            return level;
        }
        let (cw, ch) = (self.cols as f64, self.rows as f64);
        if bx >= -1.0 && bx < cw && by >= -1.0 && by < ch {
            let (a, b) = (bx.floor() as i64, by.floor() as i64);
            return if (a + b).rem_euclid(2) == 0 {
                25.0
            } else {
                215.0
            };
        }
        let inside = |m: f64| bx >= -1.0 - m && bx < cw + m && by >= -1.0 - m && by < ch + m;
        if inside(self.margin) {
            215.0
        } else if let Some((fw, level)) = self.frame
            && inside(self.margin + fw)
        {
            level
        } else {
            110.0
        }
    }

    fn render(&self) -> Vec<u8> {
        let (w, h) = (self.w, self.h);
        let corners: Vec<f64> = (0..=h)
            .flat_map(|j| (0..=w).map(move |i| (i, j)))
            .map(|(i, j)| self.value(i as f64 - 0.5, j as f64 - 0.5))
            .collect();
        let ss = 8;
        let mut img = vec![0.0_f64; w * h];
        for j in 0..h {
            for i in 0..w {
                let c = [
                    corners[j * (w + 1) + i],
                    corners[j * (w + 1) + i + 1],
                    corners[(j + 1) * (w + 1) + i],
                    corners[(j + 1) * (w + 1) + i + 1],
                ];
                img[j * w + i] = if c.iter().all(|v| (v - c[0]).abs() < 1e-9) {
                    c[0]
                } else {
                    // N-rooks pattern: every sample has its own x and y offset, so an axis-aligned
                    // edge's position is resolved to 1/ss² px (a regular grid gives only 1/ss).
                    let n = ss * ss;
                    let s: f64 = (0..n)
                        .map(|k| {
                            self.value(
                                i as f64 - 0.5 + (k as f64 + 0.5) / n as f64,
                                j as f64 - 0.5 + (((k * 29) % n) as f64 + 0.5) / n as f64,
                            )
                        })
                        .sum();
                    s / n as f64
                };
            }
        }
        if self.blur_px > 0.0 {
            let p = Plane {
                w,
                h,
                d: img.iter().map(|v| *v as f32).collect(),
            }
            .blurred(self.blur_px);
            img = p.d.iter().map(|v| f64::from(*v)).collect();
        }
        let mut rng = 0x9E37_79B9_7F4A_7C15_u64;
        let mut uniform = move || {
            rng ^= rng >> 12;
            rng ^= rng << 25;
            rng ^= rng >> 27;
            (rng.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
        };
        img.iter()
            .enumerate()
            .map(|(k, v)| {
                let x = (k % w) as f64 / w as f64;
                let gain = 1.0 / self.gradient + (1.0 - 1.0 / self.gradient) * x;
                let n = self.noise
                    * (-2.0 * uniform().max(1e-300).ln()).sqrt()
                    * (std::f64::consts::TAU * uniform()).cos();
                (v * gain + n).round().clamp(0.0, 255.0) as u8
            })
            .collect()
    }

    fn truth(&self) -> Vec<[f64; 2]> {
        (0..self.rows)
            .flat_map(|j| (0..self.cols).map(move |i| (i, j)))
            .map(|(i, j)| {
                let p = self.camera_from_board * Vector3::new(i as f64, j as f64, 0.0) + self.t;
                self.cam.distort(p.x / p.z, p.y / p.z)
            })
            .collect()
    }

    fn detect(&self) -> Result<Vec<[f64; 2]>, ChessboardError> {
        let img = self.render();
        find_chessboard(
            GrayView::new(self.w, self.h, &img).unwrap(),
            self.cols,
            self.rows,
        )
    }
}

fn max_err(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1]))
        .fold(0.0, f64::max)
}

#[test]
fn clean_render_within_005_px() {
    for (rot, dist) in [
        ([0.25, -0.3, 0.1], 13.0),
        ([-0.4, 0.2, -0.15], 12.0),
        ([0.0, 0.0, 0.05], 15.0),
    ] {
        let sc = Scene::new(9, 6, rot, dist);
        let got = sc.detect().unwrap();
        let e = max_err(&got, &sc.truth());
        assert!(e < 0.05, "rot {rot:?}: max error {e} px");
    }
}

#[test]
fn barrel_distortion_found() {
    let mut sc = Scene::new(9, 6, [0.2, -0.25, 0.05], 8.6);
    sc.cam.d = [-0.3, 0.08, 0.0, 0.0, 0.0];
    let truth = sc.truth();
    let extreme = truth
        .iter()
        .map(|p| ((p[0] - 320.0).powi(2) + (p[1] - 240.0).powi(2)).sqrt())
        .fold(0.0, f64::max);
    assert!(
        extreme > 250.0,
        "board should reach the image corners ({extreme})"
    );
    let got = sc.detect().unwrap();
    let e = max_err(&got, &truth);
    assert!(e < 0.15, "max error {e} px");
}

#[test]
fn blur_gradient_noise_found() {
    let mut sc = Scene::new(9, 6, [0.3, 0.35, -0.1], 12.5);
    sc.blur_px = 1.5;
    let e = max_err(&sc.detect().unwrap(), &sc.truth());
    assert!(e < 0.08, "blur: max error {e} px");
    sc.gradient = 3.0;
    sc.noise = 4.0;
    let e = max_err(&sc.detect().unwrap(), &sc.truth());
    assert!(e < 0.2, "blur+gradient+noise: max error {e} px");
}

#[test]
fn heavy_noise_found() {
    // Noise makes junctions inside the squares; the board's own corners must still seed it.
    let mut sc = Scene::new(9, 6, [-0.25, 0.3, 0.2], 13.5);
    sc.noise = 14.0;
    sc.gradient = 2.0;
    // At this noise cornerSubPix itself scatters by tenths of a pixel (median 0.2 px here);
    // what is checked is that the board is found whole and every corner is the right one.
    let e = max_err(&sc.detect().unwrap(), &sc.truth());
    assert!(e < 1.0, "max error {e} px");
}

#[test]
fn rotated_boards_keep_a_consistent_order() {
    // Board turned 180 degrees and 90 degrees (rows along the image x axis).
    for rz in [std::f64::consts::PI, std::f64::consts::FRAC_PI_2, -1.2] {
        let sc = Scene::new(9, 6, [0.15, -0.2, rz], 13.0);
        let got = sc.detect().unwrap();
        assert_eq!(got.len(), 54);
        let (a, b) = (sub(got[8], got[0]), sub(got[45], got[0]));
        assert!(a[0] * b[1] - a[1] * b[0] > 0.0, "handedness");
        assert!(
            norm(got[0]) <= norm(got[53]),
            "first corner nearest the top-left"
        );
        let truth = sc.truth();
        // The same corners as the truth, in the truth's order or turned 180 degrees.
        let rev: Vec<[f64; 2]> = truth.iter().rev().copied().collect();
        let e = max_err(&got, &truth).min(max_err(&got, &rev));
        assert!(e < 0.05, "rz {rz}: max error {e} px");
    }
}

#[test]
fn occluded_border_still_found() {
    let mut sc = Scene::new(9, 6, [0.1, 0.3, 0.0], 12.5);
    sc.occluder_x = Some((8.6, 11.0));
    let e = max_err(&sc.detect().unwrap(), &sc.truth());
    assert!(e < 0.05, "max error {e} px");
}

#[test]
fn printed_border_is_not_taken_for_a_row() {
    // A thin margin with a dark frame beyond makes X-like junctions at the outer squares'
    // corners; a wide margin and a wide dark frame are the other extremes.
    for (rot, margin, frame) in [
        ([0.1, -0.2, 0.05], 0.25, (0.8, 60.0)),
        ([-0.3, 0.2, 0.1], 0.15, (0.5, 20.0)),
        ([0.2, 0.3, -0.05], 1.6, (0.6, 40.0)),
        ([0.0, 0.0, 0.4], 0.3, (3.0, 30.0)),
    ] {
        let mut sc = Scene::new(9, 6, rot, 14.0);
        sc.margin = margin;
        sc.frame = Some(frame);
        let e = max_err(&sc.detect().unwrap(), &sc.truth());
        assert!(e < 0.05, "margin {margin}: max error {e} px");
    }
}

#[test]
fn occluded_border_square_is_refused_or_found_whole() {
    // One outer square (dark, then light) covered: never a partial grid.
    for (cell, level) in [
        ((3.0, -1.0), 200.0),
        ((4.0, -1.0), 30.0),
        ((9.0, 2.0), 120.0),
    ] {
        let mut sc = Scene::new(9, 6, [0.15, -0.2, 0.05], 13.0);
        sc.patch = Some((
            [cell.0 + 0.1, cell.1 + 0.1, cell.0 + 0.9, cell.1 + 0.9],
            level,
        ));
        match sc.detect() {
            Ok(got) => {
                let e = max_err(&got, &sc.truth());
                assert!(e < 0.05, "cell {cell:?}: max error {e} px");
            }
            Err(err) => assert!(
                matches!(err, ChessboardError::NotFound { expected: 54, found, .. } if found < 54),
                "{err:?}"
            ),
        }
    }
}

#[test]
fn heavy_distortion_found() {
    let mut sc = Scene::new(9, 6, [0.15, 0.2, -0.1], 9.5);
    sc.cam.d = [-0.42, 0.18, 0.001, -0.001, -0.03];
    sc.margin = 0.3;
    sc.frame = Some((0.6, 50.0));
    let e = max_err(&sc.detect().unwrap(), &sc.truth());
    assert!(e < 0.15, "max error {e} px");
}

#[test]
fn occluded_corner_column_not_found() {
    let mut sc = Scene::new(9, 6, [0.1, 0.3, 0.0], 12.5);
    sc.occluder_x = Some((7.5, 8.5));
    let err = sc.detect().unwrap_err();
    assert!(
        matches!(err, ChessboardError::NotFound { expected: 54, found, .. } if found < 54),
        "{err:?}"
    );
}

#[test]
fn board_cut_by_image_edge_not_found() {
    let mut sc = Scene::new(9, 6, [0.1, -0.1, 0.0], 11.0);
    sc.t.x += 4.3;
    assert!(
        sc.truth().iter().any(|p| p[0] > 640.0),
        "last column outside"
    );
    let err = sc.detect().unwrap_err();
    assert!(matches!(err, ChessboardError::NotFound { .. }), "{err:?}");
}

#[test]
fn blank_and_bad_inputs() {
    let data = vec![128_u8; 64 * 48];
    let img = GrayView::new(64, 48, &data).unwrap();
    assert_eq!(
        find_chessboard(img, 9, 6),
        Err(ChessboardError::NotFound {
            found: 0,
            found_cols: 0,
            found_rows: 0,
            expected: 54
        })
    );
    assert_eq!(
        GrayView::new(64, 47, &data).unwrap_err(),
        ChessboardError::BadImage {
            width: 64,
            height: 47,
            len: 3072
        }
    );
    let bad = GrayView {
        width: 10,
        height: 10,
        data: &data,
    };
    assert!(matches!(
        find_chessboard(bad, 9, 6),
        Err(ChessboardError::BadImage { .. })
    ));
    assert_eq!(
        find_chessboard(img, 1, 6),
        Err(ChessboardError::BadBoard { cols: 1, rows: 6 })
    );
}

#[test]
fn wrong_board_size_is_not_found() {
    let sc = Scene::new(9, 6, [0.2, -0.1, 0.0], 13.0);
    let img = sc.render();
    let v = GrayView::new(640, 480, &img).unwrap();
    assert!(find_chessboard(v, 9, 6).is_ok());
    assert!(matches!(
        find_chessboard(v, 8, 6),
        Err(ChessboardError::NotFound { found: 54, .. })
    ));
    assert!(matches!(
        find_chessboard(v, 10, 6),
        Err(ChessboardError::NotFound { .. })
    ));
}

#[test]
fn subpix_converges_on_a_rendered_corner() {
    let sc = Scene::new(9, 6, [0.2, 0.1, 0.3], 12.0);
    let img = sc.render();
    let truth = sc.truth();
    let start: Vec<[f64; 2]> = truth.iter().map(|p| [p[0] + 1.3, p[1] - 0.8]).collect();
    let view = GrayView::new(640, 480, &img).unwrap();
    let got = refine_corners(view, &start, 8);
    // Converges to the same point from 1.5 px away, and that point is near the truth.
    assert!(max_err(&got, &refine_corners(view, &truth, 8)) < 0.01);
    assert!(max_err(&got, &truth) < 0.08, "{}", max_err(&got, &truth));
}
