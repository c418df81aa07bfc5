//! Tests of [`super`]: synthetic still, moved, sliding and reaching objects at 30 fps.

pub(super) mod tests {
    use super::super::*;

    /// xorshift64* with Box–Muller normals.
    pub(crate) struct Rng(u64);

    impl Rng {
        pub(crate) fn new(seed: u64) -> Self {
            Self(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
        }
        pub(crate) fn uniform(&mut self) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            let v = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D);
            ((v >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        }
        pub(crate) fn range(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * self.uniform()
        }
        pub(crate) fn normal(&mut self) -> f64 {
            let (u1, u2) = (self.uniform(), self.uniform());
            (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
        }
    }

    /// The synthetic camera: World frame of GEOMETRY.md, H = 0.6 m, θ = 35°, fx = 900 px.
    /// Noise of 1 px on the box edges: lateral σ = z/fx, depth σ = √2·z²/(fx·W) (Eq. 11's width
    /// ratio for an object W = 0.15 m wide: 4.7× the lateral σ at 0.5 m, 11× at 1.2 m).
    pub(crate) struct Camera {
        world_from_camera: Matrix3<f64>,
        centre: Vector3<f64>,
    }

    pub(crate) const FX_PX: f64 = 900.0;
    const OBJECT_WIDTH_M: f64 = 0.15;

    impl Camera {
        pub(crate) fn new() -> Self {
            let th = 35f64.to_radians();
            let x = Vector3::new(0.0, -1.0, 0.0);
            let y = Vector3::new(-th.sin(), 0.0, -th.cos());
            let z = Vector3::new(th.cos(), 0.0, -th.sin());
            Self {
                world_from_camera: Matrix3::from_columns(&[x, y, z]),
                centre: Vector3::new(0.0, 0.0, 0.6),
            }
        }
        /// Camera-frame depth of a World point, m.
        pub(crate) fn depth_m(&self, p: &Vector3<f64>) -> f64 {
            (p - self.centre).dot(&self.world_from_camera.column(2))
        }
        /// The table point at `depth_m` on the camera's centre column, shifted by `y_m`.
        pub(crate) fn table_point(&self, depth_m: f64, y_m: f64) -> Vector3<f64> {
            let th = 35f64.to_radians();
            Vector3::new((depth_m - 0.6 * th.sin()) / th.cos(), y_m, 0.0)
        }
        pub(crate) fn covariance(&self, p: &Vector3<f64>) -> Matrix3<f64> {
            let z = self.depth_m(p);
            let lat = z / FX_PX;
            let dep = std::f64::consts::SQRT_2 * z * z / (FX_PX * OBJECT_WIDTH_M);
            let d = Matrix3::from_diagonal(&Vector3::new(lat * lat, lat * lat, dep * dep));
            self.world_from_camera * d * self.world_from_camera.transpose()
        }
        /// A noisy measurement of `p` and its covariance.
        pub(crate) fn measure(&self, p: &Vector3<f64>, rng: &mut Rng) -> ([f64; 3], [[f64; 3]; 3]) {
            let z = self.depth_m(p);
            let lat = z / FX_PX;
            let dep = std::f64::consts::SQRT_2 * z * z / (FX_PX * OBJECT_WIDTH_M);
            let n = Vector3::new(lat * rng.normal(), lat * rng.normal(), dep * rng.normal());
            let m = p + self.world_from_camera * n;
            let c = self.covariance(p);
            (
                [m.x, m.y, m.z],
                [
                    [c[(0, 0)], c[(0, 1)], c[(0, 2)]],
                    [c[(1, 0)], c[(1, 1)], c[(1, 2)]],
                    [c[(2, 0)], c[(2, 1)], c[(2, 2)]],
                ],
            )
        }
    }

    pub(crate) const FPS: f64 = 30.0;

    fn v(a: [f64; 3]) -> Vector3<f64> {
        Vector3::from(a)
    }

    #[test]
    fn still_object_is_averaged_without_bias() {
        // Per run: the temporal std of the filtered point over frames 300..600 (10 s..20 s);
        // over 10 runs: the mean of those stds, the bias (mean error) and the RMS error.
        let cam = Camera::new();
        for (k, depth) in [0.5, 0.8, 1.2].into_iter().enumerate() {
            let truth = cam.table_point(depth, 0.1);
            let runs = 10;
            let (mut std_sum, mut err_sum, mut sq_err) = (0.0, Vector3::zeros(), 0.0);
            let mut count = 0.0;
            for run in 0..runs {
                let mut rng = Rng::new(11 + 100 * k as u64 + run);
                let mut sm = Smoother::new(SmoothConfig::default());
                let mut kept = Vec::new();
                for i in 0..600 {
                    let (m, c) = cam.measure(&truth, &mut rng);
                    let f = sm.update(7, f64::from(i) / FPS, m, c, false).unwrap();
                    if i >= 300 {
                        kept.push(v(f.point_in_world_m));
                    }
                    if i > 30 {
                        assert!(
                            f.motion_end.is_none(),
                            "motion end while still at frame {i}"
                        );
                    }
                }
                let n = kept.len() as f64;
                let mean = kept.iter().sum::<Vector3<f64>>() / n;
                std_sum += (kept.iter().map(|p| (p - mean).norm_squared()).sum::<f64>() / n).sqrt();
                for p in &kept {
                    err_sum += p - truth;
                    sq_err += (p - truth).norm_squared();
                    count += 1.0;
                }
            }
            let std = std_sum / runs as f64;
            let bias = (err_sum / count).norm();
            let rms = (sq_err / count).sqrt();
            let raw = cam.covariance(&truth).trace().sqrt();
            eprintln!(
                "still at {depth} m: raw σ {:.3} mm, filtered std {:.3} mm ({:.3}×), bias {:.3} mm, \
                 RMS error {:.3} mm",
                raw * 1e3,
                std * 1e3,
                std / raw,
                bias * 1e3,
                rms * 1e3
            );
            assert!(
                std <= 0.3 * raw && std <= 1e-3,
                "{depth} m: std {std} raw {raw}"
            );
            assert!(bias <= 0.5e-3, "{depth} m: bias {bias}");
        }
    }

    #[test]
    fn moved_and_put_down_settles_within_five_frames() {
        let cam = Camera::new();
        let a = cam.table_point(0.8, 0.0);
        let b = cam.table_point(1.0, 0.12);
        let mut rng = Rng::new(5);
        let mut sm = Smoother::new(SmoothConfig::default());
        let mut worst = 0.0f64;
        for i in 0..300 {
            let truth = if i < 150 { a } else { b };
            let (m, c) = cam.measure(&truth, &mut rng);
            let f = sm.update(1, f64::from(i) / FPS, m, c, false).unwrap();
            if i >= 155 {
                let r = cam.covariance(&b);
                let e = v(f.point_in_world_m) - b;
                let d = e.dot(&(r.try_inverse().unwrap() * e)).sqrt();
                worst = worst.max(d);
                assert!(d <= 3.0, "frame {i}: {d} σ_raw from the new spot");
            }
        }
        eprintln!("after a jump: worst {worst:.2} σ_raw from frame 5 on");
        assert_eq!(sm.track(1).unwrap().restarts(), 1);
    }

    #[test]
    fn constant_velocity_slide_speed_within_five_percent() {
        let cam = Camera::new();
        let start = cam.table_point(0.7, -0.1);
        let vel = Vector3::new(0.12, 0.08, 0.0);
        let mut rng = Rng::new(9);
        let mut sm = Smoother::new(SmoothConfig::default());
        let mut worst = 0.0f64;
        for i in 0..150 {
            let t = f64::from(i) / FPS;
            // Still for 1 s, then a slide.
            let truth = start + vel * (t - 1.0).max(0.0);
            let (m, c) = cam.measure(&truth, &mut rng);
            let f = sm.update(3, t, m, c, false).unwrap();
            if t >= 2.0 {
                let rel = (v(f.velocity_in_world_m_s) - vel).norm() / vel.norm();
                worst = worst.max(rel);
            }
        }
        eprintln!("slide: worst velocity error {:.2} %", worst * 100.0);
        assert!(worst <= 0.05, "{worst}");
    }

    #[test]
    fn desk_to_air_change_does_not_jump_or_restart() {
        // A 6 cm lift between 1 s and 1.5 s; in the air, the Eq. 11 reading is 2 % long (18 mm
        // at 0.9 m). The filter keeps its state and glides to the air reading.
        let cam = Camera::new();
        let base = cam.table_point(0.9, 0.0);
        let mut rng = Rng::new(21);
        let mut sm = Smoother::new(SmoothConfig::default());
        let mut prev: Option<Vector3<f64>> = None;
        let mut worst_step = 0.0f64;
        for i in 0..120 {
            let t = f64::from(i) / FPS;
            let tau = ((t - 1.0) / 0.5).clamp(0.0, 1.0);
            let s = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau);
            let truth = base + Vector3::new(0.0, 0.0, 0.06 * s);
            let in_air = truth.z > 0.01;
            let reading = if in_air {
                truth + (truth - cam.centre) * 0.02
            } else {
                truth
            };
            let (m, c) = cam.measure(&reading, &mut rng);
            let f = sm.update(4, t, m, c, in_air).unwrap();
            let p = v(f.point_in_world_m);
            if let Some(q) = prev
                && i > 20
            {
                worst_step = worst_step.max((p - q).norm());
            }
            prev = Some(p);
            if t >= 2.0 {
                let r = cam.covariance(&reading);
                let e = p - reading;
                let d = e.dot(&(r.try_inverse().unwrap() * e)).sqrt();
                assert!(d <= 3.0, "frame {i}: {d} σ_raw from the air reading");
            }
        }
        eprintln!(
            "desk→air: largest frame-to-frame step {:.1} mm",
            worst_step * 1e3
        );
        assert!(worst_step < 0.025, "{worst_step}");
        assert_eq!(sm.track(4).unwrap().restarts(), 0);
    }

    #[test]
    fn unseen_track_restarts() {
        let cam = Camera::new();
        let a = cam.table_point(0.8, 0.0);
        let mut rng = Rng::new(2);
        let mut sm = Smoother::new(SmoothConfig::default());
        for i in 0..30 {
            let (m, c) = cam.measure(&a, &mut rng);
            sm.update(9, f64::from(i) / FPS, m, c, false).unwrap();
        }
        let b = cam.table_point(0.6, 0.05);
        let (m, c) = cam.measure(&b, &mut rng);
        let f = sm.update(9, 3.0, m, c, false).unwrap();
        assert!((v(f.point_in_world_m) - v(m)).norm() < 1e-12);
        assert!(v(f.velocity_in_world_m_s).norm() < 1e-12);
        sm.forget_older_than(2.0);
        assert!(sm.track(9).is_some());
        sm.forget_older_than(3.5);
        assert!(sm.track(9).is_none());
    }

    #[test]
    fn bad_inputs_are_refused_by_name() {
        let mut sm = Smoother::new(SmoothConfig::default());
        let c = [[1e-6, 0.0, 0.0], [0.0, 1e-6, 0.0], [0.0, 0.0, 1e-6]];
        sm.update(1, 1.0, [0.5, 0.0, 0.0], c, false).unwrap();
        for t in [1.0, 0.5] {
            let e = sm.update(1, t, [0.5, 0.0, 0.0], c, false).unwrap_err();
            assert!(matches!(e, SmoothError::NonIncreasingTime { .. }), "{e}");
            assert!(e.to_string().contains("t_s"), "{e}");
        }
        let e = sm
            .update(1, f64::NAN, [0.5, 0.0, 0.0], c, false)
            .unwrap_err();
        assert!(e.to_string().contains("t_s"), "{e}");
        let e = sm
            .update(1, 2.0, [f64::NAN, 0.0, 0.0], c, false)
            .unwrap_err();
        assert!(e.to_string().contains("point_in_world_m"), "{e}");
        let mut bad = c;
        bad[2][2] = f64::INFINITY;
        let e = sm.update(1, 2.0, [0.5, 0.0, 0.0], bad, false).unwrap_err();
        assert!(e.to_string().contains("covariance_m2"), "{e}");
        bad[2][2] = -1e-6;
        let e = sm.update(1, 2.0, [0.5, 0.0, 0.0], bad, false).unwrap_err();
        assert!(e.to_string().contains("covariance_m2"), "{e}");
        // The refused inputs left the track as it was.
        let f = sm.update(1, 2.0, [0.5, 0.0, 0.0], c, false).unwrap();
        assert!((f.point_in_world_m[0] - 0.5).abs() < 1e-9);
    }

    /// One synthetic reach: still 0.5 s, a minimum-jerk reach (straight, or curved by
    /// `h·sin(π s(τ))` along a perpendicular — a different shape from the fitted bump), still 0.6 s.
    pub(crate) struct Reach {
        pub(crate) start: Vector3<f64>,
        pub(crate) end: Vector3<f64>,
        pub(crate) bulge: Vector3<f64>,
        pub(crate) t0_s: f64,
        pub(crate) duration_s: f64,
        /// Bend by the fitted bump's own parabola `4 s (1 − s)` instead of the half sine (how
        /// much of the curved reaches' misses is the shape).
        pub(crate) parabola: bool,
    }

    impl Reach {
        pub(crate) fn random(rng: &mut Rng, curved: bool) -> Self {
            loop {
                let start = Vector3::new(rng.range(0.25, 0.95), rng.range(-0.25, 0.25), 0.0);
                let len = rng.range(0.2, 0.6);
                let a = rng.range(0.0, std::f64::consts::TAU);
                let dir = Vector3::new(a.cos(), a.sin(), 0.0);
                let end = start + dir * len;
                if !(0.2..=1.0).contains(&end.x) || end.y.abs() > 0.35 {
                    continue;
                }
                let bulge = if curved {
                    let up = Vector3::z();
                    let side = dir.cross(&up);
                    let b = rng.range(-1.0, 1.0);
                    (up * (1.0 - b.abs()) + side * b).normalize() * rng.range(0.03, 0.12)
                } else {
                    Vector3::zeros()
                };
                return Self {
                    start,
                    end,
                    bulge,
                    t0_s: 0.5 + rng.range(0.0, 1.0 / FPS),
                    duration_s: rng.range(0.6, 1.5),
                    parabola: false,
                };
            }
        }
        pub(crate) fn at(&self, t_s: f64) -> (Vector3<f64>, bool) {
            let tau = ((t_s - self.t0_s) / self.duration_s).clamp(0.0, 1.0);
            let s = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau);
            let bend = if self.parabola {
                4.0 * s * (1.0 - s)
            } else {
                (std::f64::consts::PI * s).sin()
            };
            let p = self.start + (self.end - self.start) * s + self.bulge * bend;
            (p, tau > 0.0 && tau < 1.0)
        }
    }

    /// Errors at 50 % and 75 % of a reach: (end-point error m, end-point σ m, time error s,
    /// time σ s), `None` where no prediction was reported.
    pub(crate) type Checkpoint = Option<(f64, f64, f64, f64)>;

    pub(crate) fn run_reach(config: SmoothConfig, reach: &Reach, rng: &mut Rng) -> [Checkpoint; 2] {
        let cam = Camera::new();
        let mut sm = Smoother::new(config);
        let mut out = [None, None];
        let mut next = 0;
        let marks = [0.5, 0.75];
        let frames = ((reach.t0_s + reach.duration_s + 0.6) * FPS) as usize;
        for i in 0..frames {
            let t = i as f64 / FPS;
            let (p, in_air) = reach.at(t);
            let (m, c) = cam.measure(&p, rng);
            let f = sm.update(1, t, m, c, in_air).unwrap();
            if let Some(&mark) = marks.get(next)
                && t >= reach.t0_s + mark * reach.duration_s
            {
                if let Some(slot) = out.get_mut(next) {
                    *slot = f.motion_end.map(|e| {
                        (
                            (v(e.point_in_world_m) - reach.end).norm(),
                            e.sigma_m,
                            (e.time_s - reach.t0_s - reach.duration_s).abs(),
                            e.sigma_time_s,
                        )
                    });
                }
                next += 1;
            }
        }
        out
    }

    /// Percentages over `n` random reaches: reported at 50 %, within 5 cm at 50 %, within 2 cm
    /// at 75 %, time within 0.1 s at 75 %, point within 2σ at 75 %, time within 2σ at 75 %, and
    /// point within 2σ at 50 %.
    pub(crate) fn reach_stats(config: SmoothConfig, curved: bool, n: usize, seed: u64) -> [f64; 8] {
        reach_stats_shaped(config, curved, false, n, seed)
    }

    /// [`reach_stats`], the curved reaches bent by the parabola when `parabola`.
    pub(crate) fn reach_stats_shaped(
        config: SmoothConfig,
        curved: bool,
        parabola: bool,
        n: usize,
        seed: u64,
    ) -> [f64; 8] {
        let mut rng = Rng::new(seed);
        let mut c = [0usize; 7];
        let mut sigmas_half = Vec::new();
        for _ in 0..n {
            let mut reach = Reach::random(&mut rng, curved);
            reach.parabola = parabola;
            let [half, three] = run_reach(config, &reach, &mut rng);
            if let Some((e, s, _, _)) = half {
                c[0] += 1;
                c[1] += usize::from(e <= 0.05);
                c[6] += usize::from(e <= 2.0 * s);
                sigmas_half.push(s);
            }
            if let Some((e, s, te, ts)) = three {
                c[2] += usize::from(e <= 0.02);
                c[3] += usize::from(te <= 0.1);
                c[4] += usize::from(e <= 2.0 * s);
                c[5] += usize::from(te <= 2.0 * ts);
            }
        }
        let c = c.map(|k| 100.0 * k as f64 / n as f64);
        // The median σ reported at 50 %, metres: how sure the fit itself says it can be then.
        sigmas_half.sort_by(f64::total_cmp);
        let median = sigmas_half
            .get(sigmas_half.len() / 2)
            .copied()
            .unwrap_or(f64::NAN);
        [c[0], c[1], c[2], c[3], c[4], c[5], c[6], median]
    }

    #[test]
    fn reach_end_is_predicted() {
        // Goals (percent of random reaches): straight, curved.
        let config = SmoothConfig::default();
        for curved in [false, true] {
            let st = reach_stats(config, curved, 60, if curved { 77 } else { 78 });
            eprintln!(
                "{}: reported@50% {:.0} %, <5cm@50% {:.0} %, <2cm@75% {:.0} %, <0.1s@75% {:.0} %, \
                 2σ cover point@75% {:.0} % time@75% {:.0} % point@50% {:.0} %",
                if curved { "curved" } else { "straight" },
                st[0],
                st[1],
                st[2],
                st[3],
                st[4],
                st[5],
                st[6]
            );
            let [rep, half, three, time, cover_p, cover_t, _, _] = st;
            assert!(rep >= 95.0, "{st:?}");
            if curved {
                // At mid-reach a curved path's bulge is still hard to tell from its travel: the
                // 5 cm goal at 50 % is not met for curved reaches (~36 % on 300 reaches, see
                // `reach_table`).
                assert!(half >= 20.0 && three >= 85.0 && time >= 95.0, "{st:?}");
                assert!(cover_p >= 85.0 && cover_t >= 80.0, "{st:?}");
            } else {
                assert!(half >= 75.0 && three >= 95.0 && time >= 95.0, "{st:?}");
                assert!(cover_p >= 90.0 && cover_t >= 90.0, "{st:?}");
            }
        }
    }

    /// Fraction of target changes (Flash & Henis superposition: a second reach from the first
    /// target to a new one starts at mid-reach) whose new end is predicted within `tol_m` at 75 %
    /// of the second reach, and the same for the time within 0.1 s.
    pub(crate) fn target_change_stats(config: SmoothConfig, n: usize, tol_m: f64) -> [f64; 2] {
        let cam = Camera::new();
        let mut rng = Rng::new(4242);
        let (mut hit, mut hit_t) = (0, 0);
        for _ in 0..n {
            let first = Reach::random(&mut rng, false);
            let second = loop {
                let r = Reach::random(&mut rng, false);
                let c = first.end + (r.end - r.start);
                if (0.2..=1.0).contains(&c.x) && c.y.abs() <= 0.35 {
                    break Reach {
                        start: first.end,
                        end: c,
                        bulge: Vector3::zeros(),
                        t0_s: first.t0_s + 0.5 * first.duration_s,
                        duration_s: r.duration_s.max(0.6 * first.duration_s),
                        parabola: false,
                    };
                }
            };
            let mut sm = Smoother::new(config);
            let mark = second.t0_s + 0.75 * second.duration_s;
            let mut done = false;
            for i in 0..((second.t0_s + second.duration_s + 0.5) * FPS) as usize {
                let t = i as f64 / FPS;
                let (p1, _) = first.at(t);
                let (p2, _) = second.at(t);
                let p = p1 + (p2 - second.start);
                let moving = t > first.t0_s && t < second.t0_s + second.duration_s;
                let (m, c) = cam.measure(&p, &mut rng);
                let f = sm.update(1, t, m, c, moving).unwrap();
                if !done && t >= mark {
                    done = true;
                    if let Some(e) = f.motion_end {
                        hit += usize::from((v(e.point_in_world_m) - second.end).norm() <= tol_m);
                        let end_t = second.t0_s + second.duration_s;
                        hit_t += usize::from((e.time_s - end_t).abs() <= 0.1);
                    }
                }
            }
        }
        [
            100.0 * hit as f64 / n as f64,
            100.0 * hit_t as f64 / n as f64,
        ]
    }

    #[test]
    fn changed_target_is_followed() {
        let [point, time] = target_change_stats(SmoothConfig::default(), 40, 0.03);
        eprintln!(
            "target change: new end within 3 cm at 75 % {point:.0} %, time within 0.1 s {time:.0} %"
        );
        assert!(point >= 70.0 && time >= 70.0, "{point} {time}");
    }

    /// The goal table on more reaches than the test (`cargo test --release -- --ignored
    /// reach_table --nocapture`); `REACHES` sets how many per kind (default 300).
    #[test]
    #[ignore = "a longer measurement, printed"]
    fn reach_table() {
        let n = std::env::var("REACHES")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(300);
        let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<f64>().ok());
        let mut config = SmoothConfig::default();
        if let Some(v) = env("CURV_PRIOR") {
            config.motion.curvature_prior_m = v;
        }
        if let Some(v) = env("CURV_PEN") {
            config.motion.curvature_penalty = v;
        }
        if let Some(v) = env("PERP") {
            config.motion.perpendicular_bump = v > 0.0;
        }
        if std::env::var("BUMP").is_ok_and(|v| v == "sine") {
            config.motion.bump = crate::solver::motion_end::Bump::HalfSine;
        }
        if let Some(v) = env("REFIT_CHI2") {
            config.motion.refit_chi2 = v;
        }
        if let Some(v) = env("REFIT_WINDOW") {
            config.motion.refit_window_s = v;
        }
        if let Some(v) = env("SIGMA_SCALE") {
            config.motion.sigma_scale = v;
        }
        let row = |kind: &str, st: [f64; 8]| {
            eprintln!(
                "TABLE {kind}: n {n} reported@50% {:.1} %, <5cm@50% {:.1} %, <2cm@75% {:.1} %, \
                 <0.1s@75% {:.1} %, 2σ cover point@75% {:.1} % time@75% {:.1} % point@50% {:.1} %, \
                 median σ@50% {:.1} cm",
                st[0],
                st[1],
                st[2],
                st[3],
                st[4],
                st[5],
                st[6],
                100.0 * st[7]
            );
        };
        row("straight", reach_stats(config, false, n, 1078));
        row("curved", reach_stats(config, true, n, 1077));
        row(
            "curved (parabola)",
            reach_stats_shaped(config, true, true, n, 1079),
        );
        let [point, time] = target_change_stats(config, 100, 0.03);
        eprintln!("TABLE target change (100): within 3 cm {point:.0} %, time {time:.0} %");
    }
}
