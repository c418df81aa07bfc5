//! Eye-to-hand registration with a tag on the gripper (`calibrate robot --gripper-tag`), on
//! synthetic robot cells: a robot base placed in the table's World frame, a tag fixed to its
//! gripper seen in 20 poses through the independent test camera (with lens distortion). Against
//! the truth with 0.3 px corner noise, against OpenCV's `calibrateRobotWorldHandEye` on the same
//! corners (Python, run by CI), and end to end on rendered images.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::cast_lossless
)]

use std::io::Write as _;
use std::process::{Command, Stdio};

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

use crate::common::TestCamera;
use crate::tag::{lens, write_png};
use deskrange::calib::apriltag::TagFamily;
use deskrange::solver::Profile;
use deskrange::solver::hand_eye::{GripperTagView, fit_gripper_tag};
use deskrange::solver::transform::RigidTransform;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_deskrange"))
}

fn rigid(t: &Isometry3<f64>) -> RigidTransform {
    let m = t.to_homogeneous();
    RigidTransform {
        rotation: [0, 1, 2].map(|i| [0, 1, 2].map(|j| m[(i, j)])),
        translation_m: [m[(0, 3)], m[(1, 3)], m[(2, 3)]],
    }
}

fn isometry(t: &RigidTransform) -> Isometry3<f64> {
    let r = nalgebra::Matrix3::from_fn(|i, j| t.rotation[i][j]);
    Isometry3::from_parts(
        Translation3::from(Vector3::from(t.translation_m)),
        UnitQuaternion::from_matrix(&r),
    )
}

fn row_major(t: &Isometry3<f64>) -> Vec<f64> {
    let m = t.to_homogeneous();
    (0..16).map(|i| m[(i / 4, i % 4)]).collect()
}

fn from_row_major(v: &[f64]) -> Isometry3<f64> {
    isometry(&RigidTransform {
        rotation: [0, 1, 2].map(|i| [0, 1, 2].map(|j| v[4 * i + j])),
        translation_m: [v[3], v[7], v[11]],
    })
}

/// A deterministic normal sample (xorshift64*, Box–Muller).
fn normal(state: &mut u64) -> f64 {
    let mut uniform = || {
        *state ^= *state >> 12;
        *state ^= *state << 25;
        *state ^= *state >> 27;
        ((state.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    };
    let (u, v) = (uniform(), uniform());
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// A robot cell: the camera (the table's World frame is its default one), the robot base in that
/// world, the tag on the gripper, and the gripper's poses.
struct Cell {
    cam: TestCamera,
    world_from_base: Isometry3<f64>,
    gripper_from_tag: Isometry3<f64>,
    base_from_gripper: Vec<Isometry3<f64>>,
}

impl Cell {
    /// The base 0.45 m ahead of the camera's foot, turned 120°, 5 cm below the table; the tag
    /// 9 cm out from the flange, tilted 10°; `n` poses holding the tag toward the camera from
    /// places above the table, tilted up to 25° and spun.
    fn new(n: usize, seed: u64) -> Self {
        let cam = TestCamera::bench(true);
        let world_from_base = Isometry3::from_parts(
            Translation3::new(0.45, -0.12, -0.05),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 120f64.to_radians()),
        );
        let gripper_from_tag = Isometry3::from_parts(
            Translation3::new(0.01, -0.015, 0.09),
            UnitQuaternion::from_axis_angle(
                &Unit::new_normalize(Vector3::new(0.4, -1.0, 0.1)),
                10f64.to_radians(),
            ),
        );
        let mut state = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
        let centre = Vector3::from(cam.centre);
        let base_from_gripper = (0..n)
            .map(|_| {
                let mut u = || normal(&mut state);
                let place = Vector3::new(0.68 + 0.15 * u(), 0.15 * u(), 0.2 + 0.08 * u());
                let toward = (centre - place).normalize();
                let facing = UnitQuaternion::rotation_between(&Vector3::z(), &toward).unwrap();
                let tilt_axis = Unit::new_normalize(Vector3::new(u(), u(), 0.0));
                let tilt = UnitQuaternion::from_axis_angle(
                    &tilt_axis,
                    (20.0 * u()).clamp(-35.0, 35.0).to_radians(),
                );
                let spin =
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), (60.0 * u()).to_radians());
                let world_from_tag =
                    Isometry3::from_parts(Translation3::from(place), facing * tilt * spin);
                world_from_base.inverse() * world_from_tag * gripper_from_tag.inverse()
            })
            .collect();
        Self {
            cam,
            world_from_base,
            gripper_from_tag,
            base_from_gripper,
        }
    }

    fn world_from_tag(&self, i: usize) -> Isometry3<f64> {
        self.world_from_base * self.base_from_gripper[i] * self.gripper_from_tag
    }

    /// The tag's corners in view `i` (AprilTag's order: x right, y up the print), raw pixels.
    fn corners_px(&self, i: usize, size_m: f64) -> [[f64; 2]; 4] {
        let h = 0.5 * size_m;
        let t = self.world_from_tag(i);
        [[-h, -h], [h, -h], [h, h], [-h, h]].map(|[x, y]| {
            let p = t * nalgebra::Point3::new(x, y, 0.0);
            self.cam.project([p.x, p.y, p.z])
        })
    }

    fn views(&self, size_m: f64, noise_px: f64, seed: u64) -> Vec<GripperTagView> {
        let mut state = seed | 1;
        (0..self.base_from_gripper.len())
            .map(|i| GripperTagView {
                base_from_gripper: rigid(&self.base_from_gripper[i]),
                corners_px: self.corners_px(i, size_m).map(|[x, y]| {
                    [
                        x + noise_px * normal(&mut state),
                        y + noise_px * normal(&mut state),
                    ]
                }),
            })
            .collect()
    }

    /// The camera's pose in the robot base, as the truth has it.
    fn base_from_camera(&self) -> Isometry3<f64> {
        let c = &self.cam;
        let r = nalgebra::Matrix3::from_columns(&[
            Vector3::from(c.right),
            Vector3::from(c.down),
            Vector3::from(c.forward),
        ]);
        let world_from_camera = Isometry3::from_parts(
            Translation3::from(Vector3::from(c.centre)),
            UnitQuaternion::from_matrix(&r),
        );
        self.world_from_base.inverse() * world_from_camera
    }
}

/// Rotation (degrees) and translation (metres) between two poses.
fn error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    let d = a.inverse() * b;
    (
        d.rotation.angle().to_degrees(),
        (a.translation.vector - b.translation.vector).norm(),
    )
}

const SIZE_M: f64 = 0.08;

#[test]
fn twenty_poses_with_a_third_of_a_pixel_of_noise_give_the_camera_within_the_goals() {
    let mut worst = (0.0f64, 0.0f64);
    for seed in 1..=5 {
        let cell = Cell::new(20, seed);
        let fit = fit_gripper_tag(
            &lens(&cell.cam),
            SIZE_M,
            &cell.views(SIZE_M, 0.3, 100 + seed),
        )
        .unwrap();
        let (rot_deg, trans_m) = error(&isometry(&fit.base_from_camera), &cell.base_from_camera());
        let (tag_rot_deg, tag_m) = error(&isometry(&fit.gripper_from_tag), &cell.gripper_from_tag);
        eprintln!(
            "seed {seed}: camera {rot_deg:.4}° {:.3} mm (σ {:.3}° {:.3} mm), tag {tag_rot_deg:.4}° {:.3} mm, RMS {:.3} px",
            trans_m * 1e3,
            fit.camera_rotation_sigma_deg,
            fit.camera_position_sigma_m * 1e3,
            tag_m * 1e3,
            fit.rms_px
        );
        worst = (worst.0.max(rot_deg), worst.1.max(trans_m));
        // The σ reported is the error's scale.
        assert!(trans_m < 4.0 * fit.camera_position_sigma_m, "seed {seed}");
        assert!(fit.rms_px > 0.2 && fit.rms_px < 0.5, "seed {seed}: {fit:?}");
    }
    assert!(worst.0 <= 0.05 && worst.1 <= 0.5e-3, "worst {worst:?}");
}

/// `tools/compare-opencv-handeye.py`: OpenCV's solvePnP (IPPE_SQUARE + LM) per view and
/// `calibrateRobotWorldHandEye` (Shah's and Li's methods) on the same noisy corners and robot
/// poses as deskrange's fit.
#[test]
#[ignore = "needs OpenCV's Python package (DESKRANGE_CV_PYTHON; .ci/run installs it)"]
fn the_camera_is_found_at_least_as_well_as_by_opencv() {
    let python = std::env::var("DESKRANGE_CV_PYTHON").unwrap_or_else(|_| {
        format!(
            "{}/.cache/deskrange/py/cv/bin/python3",
            std::env::var("HOME").unwrap()
        )
    });
    let script =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/compare-opencv-handeye.py");
    let (mut ours_sq, mut theirs_sq) = (0.0, [0.0; 2]);
    let (mut ours_rot, mut theirs_rot) = (0.0f64, [0.0f64; 2]);
    let trials = 6;
    for seed in 1..=trials {
        let cell = Cell::new(20, seed);
        let views = cell.views(SIZE_M, 0.3, 200 + seed);
        let k = lens(&cell.cam);
        let input = serde_json::json!({
            "fx": k.fx_px, "fy": k.fy_px, "cx": k.cx_px, "cy": k.cy_px,
            "dist": cell.cam.dist, "size_m": SIZE_M,
            "views": views.iter().map(|v| serde_json::json!({
                "corners_px": v.corners_px,
                "base_from_gripper": row_major(&isometry(&v.base_from_gripper)),
            })).collect::<Vec<_>>(),
        });
        let mut child = Command::new(&python)
            .arg(&script)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        child
            .stdin
            .take()
            .unwrap()
            .write_all(input.to_string().as_bytes())
            .unwrap();
        let out = child.wait_with_output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let theirs: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let truth = cell.base_from_camera();
        let fit = fit_gripper_tag(&k, SIZE_M, &views).unwrap();
        let (r, t) = error(&isometry(&fit.base_from_camera), &truth);
        ours_sq += t * t;
        ours_rot = ours_rot.max(r);
        let mut line = format!("seed {seed}: deskrange {r:.4}° {:.3} mm", t * 1e3);
        for (m, name) in ["shah", "li"].iter().enumerate() {
            let v: Vec<f64> = theirs[name]["base_from_camera"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            let (r, t) = error(&from_row_major(&v), &truth);
            theirs_sq[m] += t * t;
            theirs_rot[m] = theirs_rot[m].max(r);
            line += &format!(", OpenCV {name} {r:.4}° {:.3} mm", t * 1e3);
        }
        eprintln!("{line}");
        assert!(r <= 0.05 && t <= 0.5e-3, "{line}");
    }
    let rms = |s: f64| (s / f64::from(trials as u32)).sqrt() * 1e3;
    eprintln!(
        "RMS camera position error over {trials} cells: deskrange {:.3} mm, OpenCV Shah {:.3} mm, Li {:.3} mm; worst rotation {ours_rot:.4}° vs {:.4}° / {:.4}°",
        rms(ours_sq),
        rms(theirs_sq[0]),
        rms(theirs_sq[1]),
        theirs_rot[0],
        theirs_rot[1]
    );
    for m in 0..2 {
        assert!(
            ours_sq <= theirs_sq[m],
            "deskrange {} mm vs OpenCV {} mm",
            rms(ours_sq),
            rms(theirs_sq[m])
        );
        assert!(ours_rot <= theirs_rot[m]);
    }
}

/// The camera's raw grey image of the gripper's tag at `world_from_tag` (any pose), over a
/// lightly textured background, area-sampled (6×6).
fn render(cam: &TestCamera, world_from_tag: &Isometry3<f64>, size_m: f64, id: u32) -> Vec<u8> {
    let grid = TagFamily::Tag36h11.pattern(id).unwrap();
    let w = grid.len() as f64;
    let (width, height) = (cam.width_px as usize, cam.height_px as usize);
    let background = |x: f64, y: f64| 118.0 + 10.0 * (0.05 * x).sin() * (0.07 * y).cos();
    let mut img: Vec<u8> = (0..width * height)
        .map(|i| background((i % width) as f64, (i / width) as f64).round() as u8)
        .collect();
    let reach = 0.5 * size_m * (w + 2.5) / w;
    let outline: Vec<[f64; 2]> = [
        [-reach, -reach],
        [reach, -reach],
        [reach, reach],
        [-reach, reach],
    ]
    .iter()
    .map(|&[x, y]| {
        let p = world_from_tag * nalgebra::Point3::new(x, y, 0.0);
        cam.project([p.x, p.y, p.z])
    })
    .collect();
    let lo = outline
        .iter()
        .fold([f64::INFINITY; 2], |a, p| [a[0].min(p[0]), a[1].min(p[1])]);
    let hi = outline.iter().fold([f64::NEG_INFINITY; 2], |a, p| {
        [a[0].max(p[0]), a[1].max(p[1])]
    });
    let tag_from_world = world_from_tag.inverse();
    let centre = Vector3::from(cam.centre);
    let [k1, k2, p1, p2, k3] = cam.dist;
    let ss = 6;
    for y in (lo[1].floor().max(0.0) as usize).saturating_sub(2)
        ..((hi[1].ceil() as usize) + 2).min(height)
    {
        for x in (lo[0].floor().max(0.0) as usize).saturating_sub(2)
            ..((hi[0].ceil() as usize) + 2).min(width)
        {
            let mut sum = 0.0;
            for sy in 0..ss {
                for sx in 0..ss {
                    let raw = [
                        x as f64 - 0.5 + (sx as f64 + 0.5) / ss as f64,
                        y as f64 - 0.5 + (sy as f64 + 0.5) / ss as f64,
                    ];
                    // Undistort (fixed point), then the ray to the tag's plane.
                    let (xd, yd) = ((raw[0] - cam.cx) / cam.fx, (raw[1] - cam.cy) / cam.fy);
                    let (mut u, mut v) = (xd, yd);
                    for _ in 0..20 {
                        let r2 = u * u + v * v;
                        let radial = 1.0 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2;
                        u = (xd - (2.0 * p1 * u * v + p2 * (r2 + 2.0 * u * u))) / radial;
                        v = (yd - (p1 * (r2 + 2.0 * v * v) + 2.0 * p2 * u * v)) / radial;
                    }
                    let ray = Vector3::from(cam.right) * u
                        + Vector3::from(cam.down) * v
                        + Vector3::from(cam.forward);
                    let o = tag_from_world * nalgebra::Point3::from(centre);
                    let d = tag_from_world * ray;
                    let s = -o.z / d.z;
                    let (px, py) = (o.x + s * d.x, o.y + s * d.y);
                    // Cells across the print, rows down it (the pattern's first row is the top).
                    let cx = ((px / size_m + 0.5) * w).floor();
                    let cy = ((0.5 - py / size_m) * w).floor();
                    sum += if !(s > 0.0) || cx < -1.0 || cy < -1.0 || cx > w || cy > w {
                        background(raw[0], raw[1])
                    } else if cx < 0.0
                        || cy < 0.0
                        || cx >= w
                        || cy >= w
                        || grid[cy as usize][cx as usize]
                    {
                        215.0
                    } else {
                        25.0
                    };
                }
            }
            img[y * width + x] = (sum / f64::from(ss * ss)).round() as u8;
        }
    }
    img
}

fn quaternion_row(name: &str, t: &Isometry3<f64>) -> String {
    let q = t.rotation.quaternion();
    let p = t.translation.vector;
    format!(
        "{name},{:?},{:?},{:?},{:?},{:?},{:?},{:?}\n",
        p.x, p.y, p.z, q.i, q.j, q.k, q.w
    )
}

/// The first `n` poses of `cell` rendered into `dir/poseNN.png` (tag 42) and their poses file's
/// text.
fn write_views(dir: &std::path::Path, cell: &Cell, n: usize) -> String {
    let mut poses = String::from("image,x_m,y_m,z_m,qx,qy,qz,qw\n");
    for i in 0..n {
        let name = format!("pose{i:02}.png");
        write_png(
            &dir.join(&name),
            &cell.cam,
            render(&cell.cam, &cell.world_from_tag(i), SIZE_M, 42),
        );
        poses += &quaternion_row(&name, &cell.base_from_gripper[i]);
    }
    poses
}

#[test]
fn calibrate_robot_with_a_gripper_tag_writes_the_robot_frame_from_images() {
    let dir = tempfile::tempdir().unwrap();
    let cell = Cell::new(12, 7);
    let mut poses = write_views(dir.path(), &cell, 12);
    // A view where the tag is out of sight: skipped and counted.
    let empty = cell.world_from_tag(0) * Isometry3::translation(5.0, 0.0, 0.0);
    write_png(
        &dir.path().join("pose12.png"),
        &cell.cam,
        render(&cell.cam, &empty, SIZE_M, 42),
    );
    poses += &quaternion_row("pose12.png", &cell.base_from_gripper[0]);
    std::fs::write(dir.path().join("poses.csv"), &poses).unwrap();
    let profile = dir.path().join("cell.toml");
    std::fs::write(&profile, cell.cam.profile_toml(0.8, 0.0, 0.2, "")).unwrap();
    let run = |images: &str, poses: &str, extra: &[&str]| {
        std::fs::write(dir.path().join("p.csv"), poses).unwrap();
        bin()
            .args([
                "calibrate",
                "robot",
                "--gripper-tag",
                "--size",
                "8cm",
                "--images",
            ])
            .arg(dir.path().join(images))
            .arg("--poses")
            .arg(dir.path().join("p.csv"))
            .arg("--profile")
            .arg(&profile)
            .arg("--output")
            .arg(dir.path().join("robot.toml"))
            .args(extra)
            .output()
            .unwrap()
    };
    let out = run("pose*.png", &poses, &[]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("12 of 13 views used (1 skipped"),
        "{stderr}"
    );
    assert!(stderr.contains("pose12.png: view skipped"), "{stderr}");
    assert!(stderr.contains("← largest"), "{stderr}");
    let written =
        Profile::from_toml_str(&std::fs::read_to_string(dir.path().join("robot.toml")).unwrap())
            .unwrap();
    let robot = written.robot.unwrap();
    assert_eq!(robot.frame, "base_link");
    let (r, t) = error(
        &from_row_major(&robot.robot_from_world),
        &cell.world_from_base.inverse(),
    );
    assert!(r < 0.05 && t < 1e-3, "{r}° {t} m\n{stderr}");
    assert!(robot.residual_m.unwrap() < 2e-4, "{robot:?}");

    // Refusals, each naming what is wrong.
    let err = |poses: &str, extra: &[&str]| {
        let out = run("pose*.png", poses, extra);
        assert!(!out.status.success());
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let header = "image,x_m,y_m,z_m,qx,qy,qz,qw\n";
    let e = err(&poses.replace("pose03.png", "elsewhere.png"), &[]);
    assert!(
        e.contains("image elsewhere.png is not among --images"),
        "{e}"
    );
    let e = err(
        &poses.replacen(
            &quaternion_row("pose05.png", &cell.base_from_gripper[5]),
            "",
            1,
        ),
        &[],
    );
    assert!(e.contains("pose05.png: no line for it in"), "{e}");
    let e = err(&format!("{header}pose00.png,1,2,3,0,0,0,1,9\n"), &[]);
    assert!(
        e.contains("line 2: must have 8 comma-separated fields"),
        "{e}"
    );
    let two: String = poses.lines().take(3).map(|l| format!("{l}\n")).collect();
    let out = run("pose0[01].png", &two, &[]);
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("2 views of the gripper's tag: at least 3"),
        "{e}"
    );
    let e = err(&poses, &["--id", "7"]);
    assert!(e.contains("0 views of the gripper's tag"), "{e}");
    // --gripper-tag without its inputs, and with --touch.
    let out = bin()
        .args([
            "calibrate",
            "robot",
            "--gripper-tag",
            "--profile",
            "p",
            "--output",
            "o",
        ])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("--images"));
    let out = bin()
        .args(["calibrate", "robot", "--profile", "p", "--output", "o"])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("--touch"));
}

/// A ROS 2 recording of the robot stopping at each of the cell's poses (`/tf_static` base_link →
/// link1, `/tf` link1 → tool0 at 20 Hz moving between the stops, a PNG frame of the camera in the
/// middle of each stop, another later in the same stop, one while moving), as `ros2 bag record -s
/// mcap` writes it; the writer is deskrange's ROS 2 message types through mcap's writer.
fn write_bag(path: &std::path::Path, cell: &Cell, images: &[Vec<u8>]) {
    use deskrange::sinks::ros2::{self as msg, RosMessage as _};
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .create(file)
        .unwrap();
    let tf_schema = w
        .add_schema(
            msg::TfMessage::TYPE_NAME,
            "ros2msg",
            msg::TfMessage::schema().as_bytes(),
        )
        .unwrap();
    let image_schema = w
        .add_schema(
            msg::CompressedImage::TYPE_NAME,
            "ros2msg",
            msg::CompressedImage::schema().as_bytes(),
        )
        .unwrap();
    let tf_static = w
        .add_channel(tf_schema, "/tf_static", "cdr", &Default::default())
        .unwrap();
    let tf = w
        .add_channel(tf_schema, "/tf", "cdr", &Default::default())
        .unwrap();
    let camera = w
        .add_channel(
            image_schema,
            "/camera/image_raw/compressed",
            "cdr",
            &Default::default(),
        )
        .unwrap();
    let stamped = |parent: &str, child: &str, t_s: f64, p: &Isometry3<f64>| {
        let q = p.rotation.quaternion();
        let v = p.translation.vector;
        msg::TransformStamped {
            header: msg::Header {
                stamp: msg::Time::from_unix_s(t_s),
                frame_id: parent.to_owned(),
            },
            child_frame_id: child.to_owned(),
            transform: msg::Transform {
                translation: msg::Xyz {
                    x: v.x,
                    y: v.y,
                    z: v.z,
                },
                rotation: msg::Quaternion {
                    x: q.i,
                    y: q.j,
                    z: q.k,
                    w: q.w,
                },
            },
        }
    };
    let mut messages: Vec<(f64, u16, Vec<u8>)> = Vec::new();
    let cdr = |m: &msg::TfMessage| cdr::serialize::<_, _, cdr::CdrLe>(m, cdr::Infinite).unwrap();
    let t0 = 1_700_000_000.0;
    let base_from_link1 = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.15),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3),
    );
    let transforms = vec![stamped("base_link", "link1", t0, &base_from_link1)];
    messages.push((t0, tf_static, cdr(&msg::TfMessage { transforms })));
    // Stop i from t0 + 2i to t0 + 2i + 1, moving to stop i + 1 in the second after.
    let n = cell.base_from_gripper.len();
    let at = |t: f64| -> Isometry3<f64> {
        let s = ((t - t0) / 2.0).clamp(0.0, (n - 1) as f64);
        let i = (s.floor() as usize).min(n - 1);
        let f = (2.0 * (s - i as f64) - 1.0).clamp(0.0, 1.0);
        let a = cell.base_from_gripper[i];
        let b = cell.base_from_gripper[(i + 1).min(n - 1)];
        a.lerp_slerp(&b, f)
    };
    for k in 0..=(40 * n) {
        let t = t0 + 0.05 * k as f64;
        let link1_from_tool0 = base_from_link1.inverse() * at(t);
        let transforms = vec![stamped("link1", "tool0", t, &link1_from_tool0)];
        messages.push((t, tf, cdr(&msg::TfMessage { transforms })));
    }
    let png = |gray: &Vec<u8>| {
        let mut bytes = Vec::new();
        image::GrayImage::from_raw(cell.cam.width_px, cell.cam.height_px, gray.clone())
            .unwrap()
            .write_to(
                &mut std::io::Cursor::new(&mut bytes),
                image::ImageFormat::Png,
            )
            .unwrap();
        bytes
    };
    let mut frame = |t: f64, data: Vec<u8>| {
        let m = msg::CompressedImage {
            header: msg::Header {
                stamp: msg::Time::from_unix_s(t),
                frame_id: "camera".to_owned(),
            },
            format: "png".to_owned(),
            data,
        };
        messages.push((
            t,
            camera,
            cdr::serialize::<_, _, cdr::CdrLe>(&m, cdr::Infinite).unwrap(),
        ));
    };
    for (i, gray) in images.iter().enumerate() {
        let stop = t0 + 2.0 * i as f64;
        let bytes = png(gray);
        frame(stop + 0.5, bytes.clone());
        frame(stop + 0.8, bytes.clone());
        if i == 0 {
            frame(stop + 1.5, bytes);
        }
    }
    messages.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (seq, (t, channel_id, data)) in messages.iter().enumerate() {
        let ns = (t * 1e9) as u64;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: *channel_id,
                sequence: seq as u32,
                log_time: ns,
                publish_time: ns,
            },
            data,
        )
        .unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn calibrate_robot_with_a_gripper_tag_reads_a_ros2_recording() {
    let dir = tempfile::tempdir().unwrap();
    let cell = Cell::new(12, 7);
    let images: Vec<Vec<u8>> = (0..12)
        .map(|i| render(&cell.cam, &cell.world_from_tag(i), SIZE_M, 42))
        .collect();
    let bag = dir.path().join("cell.mcap");
    write_bag(&bag, &cell, &images);
    let profile = dir.path().join("cell.toml");
    std::fs::write(&profile, cell.cam.profile_toml(0.8, 0.0, 0.2, "")).unwrap();
    let run = |extra: &[&str]| {
        bin()
            .args([
                "calibrate",
                "robot",
                "--gripper-tag",
                "--size",
                "8cm",
                "--bag",
            ])
            .arg(&bag)
            .arg("--profile")
            .arg(&profile)
            .arg("--output")
            .arg(dir.path().join("robot.toml"))
            .args(extra)
            .output()
            .unwrap()
    };
    let out = run(&[]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains(
            "12 of 25 images used (1 skipped: the robot moving; 12: the same stop again; 0: no \
             gripper tag in view)"
        ),
        "{stderr}"
    );
    let written =
        Profile::from_toml_str(&std::fs::read_to_string(dir.path().join("robot.toml")).unwrap())
            .unwrap();
    let robot = written.robot.unwrap();
    let (r, t) = error(
        &from_row_major(&robot.robot_from_world),
        &cell.world_from_base.inverse(),
    );
    assert!(r < 0.05 && t < 1e-3, "{r}° {t} m\n{stderr}");
    // A gripper frame the recording does not have, and another image topic: named.
    let out = run(&["--gripper-frame", "flange"]);
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && e.contains("flange"), "{e}");
    let out = run(&["--image-topic", "/camera/image_raw"]);
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && e.contains("topics with images: /camera/image_raw/compressed"),
        "{e}"
    );
}

/// The app's *Robot: register it › Gripper tag*: the same images and poses file as the command
/// line's test, solved on the app's worker thread through the CLI's own `solve`; each view's
/// residual listed, *Apply* writes the `[robot]` the truth has (within the CLI test's bounds).
#[cfg(feature = "gui")]
#[test]
fn the_app_registers_the_robot_from_a_gripper_tag() {
    use deskrange::ui::{AppArgs, State};
    let dir = tempfile::tempdir().unwrap();
    let cell = Cell::new(12, 7);
    let poses = write_views(dir.path(), &cell, 12);
    std::fs::write(dir.path().join("poses.csv"), &poses).unwrap();
    let profile = dir.path().join("cell.toml");
    std::fs::write(&profile, cell.cam.profile_toml(0.8, 0.0, 0.2, "")).unwrap();
    let mut h = crate::app::harness(
        AppArgs {
            profile: Some(profile),
            ..AppArgs::default()
        },
        State::default(),
    );
    h.step();
    // A form without its size is refused by field, before any thread starts.
    h.state_mut().start_gripper_solve();
    let refused = h.state().work.robot_register.gripper_fit.clone();
    assert!(
        matches!(&refused, Some(Err(e)) if e.starts_with("tag size")),
        "{:?}",
        refused.map(|r| r.map(|s| s.views))
    );
    {
        let f = &mut h.state_mut().work.robot_register.gripper;
        f.images = dir.path().join("pose*.png").display().to_string();
        f.poses = dir.path().join("poses.csv").display().to_string();
        f.size = "8cm".to_owned();
    }
    h.state_mut().start_gripper_solve();
    assert!(h.state().work.robot_register.gripper_job.is_some());
    let start = std::time::Instant::now();
    while h.state().work.robot_register.gripper_fit.is_none() {
        assert!(start.elapsed().as_secs() < 300, "the solve never ended");
        h.step();
        h.state_mut().collect_gripper_solve();
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let solved = match h.state().work.robot_register.gripper_fit.as_ref().unwrap() {
        Ok(s) => s.clone(),
        Err(e) => panic!("{e}"),
    };
    assert_eq!(solved.views.len(), 12);
    assert!(
        solved
            .notes
            .iter()
            .any(|n| n.contains("12 of 12 views used"))
    );
    h.state_mut()
        .apply_robot(&solved.robot_from_world, solved.fit.residual_m);
    let robot = h.state().work.form.passthrough.robot.clone().unwrap();
    assert_eq!(robot.frame, "base_link");
    let (r, t) = error(
        &from_row_major(&robot.robot_from_world),
        &cell.world_from_base.inverse(),
    );
    assert!(r < 0.05 && t < 1e-3, "{r}° {t} m");
}
