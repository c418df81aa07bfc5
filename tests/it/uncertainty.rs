//! `sigma_depth_m` (first-order propagation) against a Monte-Carlo estimate: perturb the raw box
//! edges, the marker clicks and the operator's H, θ, W, L′ by their stated σ, solve again, and
//! compare the spread of the depths with the reported σ.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::float_cmp,
    clippy::needless_range_loop
)]

use crate::common;

use common::TestCamera;
use deskrange::solver::{Detection, Profile, Solver, Support};
use deskrange::synth::rng::Rng;

struct Inputs {
    cam: TestCamera,
    marker: (f64, f64, f64),
    sigma: Sigma,
}

#[derive(Clone, Copy)]
struct Sigma {
    box_px: f64,
    click_px: f64,
    h_m: f64,
    tilt_deg: f64,
    w_m: f64,
    l_m: f64,
}

fn uncertainty_section(s: Sigma) -> String {
    format!(
        "\n[uncertainty]\nbox_edge_px = {:?}\nclick_px = {:?}\ncamera_height_m = {:?}\ncamera_tilt_deg = {:?}\nmarker_width_m = {:?}\nmarker_distance_m = {:?}\n",
        s.box_px, s.click_px, s.h_m, s.tilt_deg, s.w_m, s.l_m
    )
}

/// A profile whose inputs are perturbed by the σ (None: unperturbed).
fn profile(inp: &Inputs, rng: Option<&mut Rng>) -> String {
    let (mx, my, mw) = inp.marker;
    let (l, r) = inp.cam.marker_clicks(mx, my, mw);
    let s = inp.sigma;
    let mut g = [0.0; 8];
    if let Some(rng) = rng {
        for v in &mut g {
            *v = rng.gaussian();
        }
    }
    let c = &inp.cam;
    format!(
        "schema = \"deskrange/profile@1\"\n[camera]\nwidth_px = {}\nheight_px = {}\nfx_px = {:?}\nfy_px = {:?}\ncx_px = {:?}\ncy_px = {:?}\ndistortion = {:?}\n\
         [workspace]\ncamera_height_m = {:?}\ncamera_tilt_deg = {:?}\nmarker_width_m = {:?}\nmarker_distance_m = {:?}\ncamera_offset_m = {:?}\n\
         [marker]\nleft_px = {:?}\nright_px = {:?}\n{}",
        c.width_px,
        c.height_px,
        c.fx,
        c.fy,
        c.cx,
        c.cy,
        c.dist,
        c.height_m + s.h_m * g[0],
        c.tilt_deg + s.tilt_deg * g[1],
        mw + s.w_m * g[2],
        mx + s.l_m * g[3],
        c.offset_m,
        [l[0] + s.click_px * g[4], l[1] + s.click_px * g[5]],
        [r[0] + s.click_px * g[6], r[1] + s.click_px * g[7]],
        uncertainty_section(s),
    )
}

fn perturb(b: [f64; 4], sigma: f64, rng: &mut Rng) -> [f64; 4] {
    // x0, x1 and y1 matter; y0 does not enter the geometry.
    [
        b[0] + sigma * rng.gaussian(),
        b[1],
        b[2] + sigma * rng.gaussian(),
        b[3] + sigma * rng.gaussian(),
    ]
}

fn std_dev(xs: &[f64]) -> f64 {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
}

fn check(inp: &Inputs, desk_box: [f64; 4], air_box: Option<[f64; 4]>, label: &str) {
    let (_, cal) = Profile::load_str(&profile(inp, None)).unwrap();
    let mut solver = Solver::new(cal);
    let d = |b, s| Detection {
        track_id: Some(1),
        bbox_xyxy_px: b,
        support: Some(s),
    };
    let desk = solver.solve(&d(desk_box, Support::Desk)).unwrap();
    let reported = match air_box {
        None => desk.depth.sigma_depth_m,
        Some(a) => {
            solver
                .solve(&d(a, Support::Air))
                .unwrap()
                .depth
                .sigma_depth_m
        }
    };
    let mut rng = Rng::new(42);
    let mut depths = Vec::new();
    for _ in 0..6000 {
        let (_, cal) = Profile::load_str(&profile(inp, Some(&mut rng))).unwrap();
        let mut solver = Solver::new(cal);
        let desk = solver
            .solve(&d(
                perturb(desk_box, inp.sigma.box_px, &mut rng),
                Support::Desk,
            ))
            .unwrap();
        depths.push(match air_box {
            None => desk.depth.depth_m,
            Some(a) => {
                solver
                    .solve(&d(perturb(a, inp.sigma.box_px, &mut rng), Support::Air))
                    .unwrap()
                    .depth
                    .depth_m
            }
        });
    }
    let mc = std_dev(&depths);
    let ratio = reported / mc;
    // 6000 samples: the standard error of a σ estimate is ~1 %; first-order vs true spread adds a
    // little more at these noise levels. 6 % is a bound that a wrong term (a missing √2, a missing
    // input) breaks.
    assert!(
        (ratio - 1.0).abs() < 0.06,
        "{label}: first-order σ {reported:.6} m vs Monte-Carlo {mc:.6} m (ratio {ratio:.3})"
    );
}

#[test]
fn on_desk_sigma_matches_monte_carlo_pixel_noise_only() {
    let cam = TestCamera::new(
        (1280, 800),
        (900.0, 905.0, 640.0, 400.0),
        [0.0; 5],
        0.6,
        35.0,
        0.0,
    );
    let inp = Inputs {
        cam,
        marker: (0.9, 0.0, 0.1),
        sigma: Sigma {
            box_px: 1.0,
            click_px: 1.0,
            h_m: 0.0,
            tilt_deg: 0.0,
            w_m: 0.0,
            l_m: 0.0,
        },
    };
    check(
        &inp,
        cam.rod_box([0.7, 0.15, 0.0], 0.08, 30.0),
        None,
        "desk, pixels",
    );
    check(
        &inp,
        cam.rod_box([1.4, -0.3, 0.0], 0.08, 30.0),
        None,
        "desk far, pixels",
    );
}

#[test]
fn on_desk_sigma_matches_monte_carlo_with_operator_inputs_and_distortion() {
    let cam = TestCamera::new(
        (1280, 800),
        (983.0, 992.0, 623.7, 402.6),
        [-0.12, 0.013, 0.0002, -0.0008, 0.0],
        0.88,
        43.0,
        0.29,
    );
    let sigma = Sigma {
        box_px: 1.0,
        click_px: 0.7,
        h_m: 0.005,
        tilt_deg: 1.0,
        w_m: 0.001,
        l_m: 0.005,
    };
    let inp = Inputs {
        cam,
        marker: (1.25, 0.1, 0.12),
        sigma,
    };
    check(
        &inp,
        cam.rod_box([1.1, 0.4, 0.0], 0.07, 20.0),
        None,
        "desk, all inputs",
    );
}

#[test]
fn in_air_sigma_matches_monte_carlo() {
    let cam = TestCamera::new(
        (1280, 800),
        (900.0, 900.0, 640.0, 400.0),
        [0.0; 5],
        0.6,
        35.0,
        0.0,
    );
    let sigma = Sigma {
        box_px: 1.0,
        click_px: 1.0,
        h_m: 0.005,
        tilt_deg: 0.5,
        w_m: 0.0,
        l_m: 0.0,
    };
    let inp = Inputs {
        cam,
        marker: (0.9, 0.0, 0.1),
        sigma,
    };
    check(
        &inp,
        cam.rod_box([0.8, 0.0, 0.0], 0.09, 30.0),
        Some(cam.rod_box([0.7, 0.0, 0.2], 0.09, 30.0)),
        "air",
    );
}

#[test]
fn each_operator_input_alone_matches_monte_carlo() {
    let cam = TestCamera::new(
        (1280, 800),
        (900.0, 900.0, 640.0, 400.0),
        [0.0; 5],
        0.7,
        40.0,
        0.1,
    );
    let zero = Sigma {
        box_px: 0.05,
        click_px: 0.05,
        h_m: 0.0,
        tilt_deg: 0.0,
        w_m: 0.0,
        l_m: 0.0,
    };
    let one_at_a_time = [
        ("H", Sigma { h_m: 0.01, ..zero }),
        (
            "tilt",
            Sigma {
                tilt_deg: 1.0,
                ..zero
            },
        ),
        ("W", Sigma { w_m: 0.002, ..zero }),
        ("L′", Sigma { l_m: 0.01, ..zero }),
    ];
    for (label, sigma) in one_at_a_time {
        let inp = Inputs {
            cam,
            marker: (1.0, 0.05, 0.1),
            sigma,
        };
        // A point well below the marker's row, where every input matters.
        check(&inp, cam.rod_box([0.6, -0.1, 0.0], 0.08, 30.0), None, label);
    }
}
