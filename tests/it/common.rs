//! An independent synthetic ground truth for the solver tests: a pinhole camera built by look-at
//! (cross products, not the solver's closed-form axes), its own Brown–Conrady forward model, and
//! helpers that place table points, markers and lifted objects in 3D and project them.
#![allow(dead_code, missing_docs, clippy::wrong_self_convention)]

pub type V3 = [f64; 3];

pub fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
pub fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
pub fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
pub fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
pub fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
pub fn norm(a: V3) -> f64 {
    dot(a, a).sqrt()
}
pub fn normalize(a: V3) -> V3 {
    scale(a, 1.0 / norm(a))
}

/// A test camera over the table (z up, table z = 0), looking along +x tilted down by θ.
#[derive(Debug, Clone, Copy)]
pub struct TestCamera {
    pub width_px: u32,
    pub height_px: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// k1 k2 p1 p2 k3
    pub dist: [f64; 5],
    pub height_m: f64,
    pub tilt_deg: f64,
    pub offset_m: f64,
    /// Roll about the optical axis, degrees (0: the paper's camera).
    pub roll_deg: f64,
    /// Camera axes in world coordinates (right, down, forward) and centre.
    pub right: V3,
    pub down: V3,
    pub forward: V3,
    pub centre: V3,
}

impl TestCamera {
    pub fn new(
        (width_px, height_px): (u32, u32),
        (fx, fy, cx, cy): (f64, f64, f64, f64),
        dist: [f64; 5],
        height_m: f64,
        tilt_deg: f64,
        offset_m: f64,
    ) -> Self {
        let t = tilt_deg.to_radians();
        // Look-at: forward tilted below the horizon, right = forward × up, down = forward × right.
        let forward = normalize([t.cos(), 0.0, -t.sin()]);
        let right = normalize(cross(forward, [0.0, 0.0, 1.0]));
        let down = cross(forward, right);
        Self {
            width_px,
            height_px,
            fx,
            fy,
            cx,
            cy,
            dist,
            height_m,
            tilt_deg,
            offset_m,
            roll_deg: 0.0,
            right,
            down,
            forward,
            centre: [offset_m, 0.0, height_m],
        }
    }

    /// The same camera rolled by φ about its optical axis (the contract: world_from_camera(θ, 0) ·
    /// Rz(φ), i.e. x' = cos φ·x + sin φ·y, y' = −sin φ·x + cos φ·y).
    pub fn rolled(mut self, roll_deg: f64) -> Self {
        let (s, c) = roll_deg.to_radians().sin_cos();
        let (x, y) = (self.right, self.down);
        self.right = add(scale(x, c), scale(y, s));
        self.down = add(scale(x, -s), scale(y, c));
        self.roll_deg = roll_deg;
        self
    }

    /// The 1280×800 camera the plane-source and tag tests share: 0.62 m up, 38° down, with or
    /// without lens distortion.
    pub fn bench(distorted: bool) -> Self {
        Self::new(
            (1280, 800),
            (910.0, 905.0, 641.0, 398.0),
            if distorted {
                [-0.12, 0.03, 0.0005, -0.0003, 0.0]
            } else {
                [0.0; 5]
            },
            0.62,
            38.0,
            0.0,
        )
    }

    pub fn simple(height_m: f64, tilt_deg: f64) -> Self {
        Self::new(
            (1280, 800),
            (900.0, 900.0, 639.5, 399.5),
            [0.0; 5],
            height_m,
            tilt_deg,
            0.1,
        )
    }

    pub fn to_camera(&self, p_world: V3) -> V3 {
        let d = sub(p_world, self.centre);
        [dot(d, self.right), dot(d, self.down), dot(d, self.forward)]
    }

    pub fn depth(&self, p_world: V3) -> f64 {
        self.to_camera(p_world)[2]
    }

    fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let [k1, k2, p1, p2, k3] = self.dist;
        let r2 = x * x + y * y;
        let radial = 1.0 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2;
        (
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        )
    }

    /// A profile with this camera's `[camera]` alone (no plane yet).
    pub fn camera_toml(&self) -> String {
        format!(
            "schema = \"deskrange/profile@1\"\n[camera]\nwidth_px = {}\nheight_px = {}\nfx_px = {:?}\n\
             fy_px = {:?}\ncx_px = {:?}\ncy_px = {:?}\ndistortion = {:?}\n",
            self.width_px, self.height_px, self.fx, self.fy, self.cx, self.cy, self.dist
        )
    }

    /// Raw (distorted) pixel of a world point.
    pub fn project(&self, p_world: V3) -> [f64; 2] {
        let c = self.to_camera(p_world);
        let (x, y) = self.distort(c[0] / c[2], c[1] / c[2]);
        [self.fx * x + self.cx, self.fy * y + self.cy]
    }

    /// Ideal (undistorted) pixel of a world point.
    pub fn project_ideal(&self, p_world: V3) -> [f64; 2] {
        let c = self.to_camera(p_world);
        [
            self.fx * c[0] / c[2] + self.cx,
            self.fy * c[1] / c[2] + self.cy,
        ]
    }

    pub fn in_image(&self, px: [f64; 2], margin: f64) -> bool {
        px[0] >= margin
            && px[1] >= margin
            && px[0] <= f64::from(self.width_px) - 1.0 - margin
            && px[1] <= f64::from(self.height_px) - 1.0 - margin
    }

    /// The world point on the table seen at an ideal pixel.
    pub fn table_point_at_ideal(&self, px: [f64; 2]) -> Option<V3> {
        let ray = add(
            add(
                scale(self.right, (px[0] - self.cx) / self.fx),
                scale(self.down, (px[1] - self.cy) / self.fy),
            ),
            self.forward,
        );
        if ray[2] >= 0.0 {
            return None;
        }
        let t = -self.centre[2] / ray[2];
        Some(add(self.centre, scale(ray, t)))
    }

    /// A marker of width `w` whose bottom edge centre lies at world (x, y, 0), edge along world y.
    /// Returns (left_px, right_px) raw.
    pub fn marker_clicks(&self, x: f64, y: f64, w: f64) -> ([f64; 2], [f64; 2]) {
        (
            self.project([x, y + 0.5 * w, 0.0]),
            self.project([x, y - 0.5 * w, 0.0]),
        )
    }

    /// A profile TOML for this camera and a marker at world (x, y) of width w.
    pub fn profile_toml(&self, marker_x: f64, marker_y: f64, marker_w: f64, extra: &str) -> String {
        let (l, r) = self.marker_clicks(marker_x, marker_y, marker_w);
        format!(
            "schema = \"deskrange/profile@1\"\nname = \"test\"\n\n[camera]\nwidth_px = {}\nheight_px = {}\n\
             fx_px = {:?}\nfy_px = {:?}\ncx_px = {:?}\ncy_px = {:?}\ndistortion = {:?}\n\n[workspace]\n\
             camera_height_m = {:?}\ncamera_tilt_deg = {:?}\nmarker_width_m = {:?}\nmarker_distance_m = {:?}\n\
             camera_offset_m = {:?}\n{}\n[marker]\nleft_px = {:?}\nright_px = {:?}\n{extra}",
            self.width_px,
            self.height_px,
            self.fx,
            self.fy,
            self.cx,
            self.cy,
            self.dist,
            self.height_m,
            self.tilt_deg,
            marker_w,
            marker_x,
            self.offset_m,
            if self.roll_deg == 0.0 {
                String::new()
            } else {
                format!("camera_roll_deg = {:?}", self.roll_deg)
            },
            l,
            r
        )
    }

    /// The box of a thin rod of length `w` along world y, centred at `p` (its bottom edge is the
    /// rod; the box is `thickness_px` tall above it). Exact without distortion.
    pub fn rod_box(&self, p: V3, w: f64, thickness_px: f64) -> [f64; 4] {
        let a = self.project([p[0], p[1] + 0.5 * w, p[2]]);
        let b = self.project([p[0], p[1] - 0.5 * w, p[2]]);
        let bottom = 0.5 * (a[1] + b[1]);
        [
            a[0].min(b[0]),
            bottom - thickness_px,
            a[0].max(b[0]),
            bottom,
        ]
    }
}

/// A tracked detection box with an optional support hint.
pub fn det(
    track: u64,
    bbox: [f64; 4],
    support: Option<deskrange::solver::Support>,
) -> deskrange::solver::Detection {
    deskrange::solver::Detection {
        track_id: Some(track),
        bbox_xyxy_px: bbox,
        support,
    }
}

pub fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

/// The worked examples of the solve contract (copied from the project's shared folder).
pub fn vectors_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/vectors")
}

/// The real RGB-D frames (research licences: read in place from the project's shared folder
/// beside the checkout, never copied). Tests that use them are `#[ignore = "needs …"]`.
pub fn rgbd_dir() -> std::path::PathBuf {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/rgbd");
    assert!(
        dir.is_dir(),
        "the real RGB-D frames are expected at {} (the project's shared/ folder beside the checkout)",
        dir.display()
    );
    dir
}
