//! The table from one printed AprilTag: tags rendered on the table through the independent test
//! camera (with lens distortion, at many places, yaws and sizes) are found with their id and
//! their corners to 0.05 px, and give the table plane; OpenCV's own drawing of a tag is read with
//! the same id; `deskrange calibrate tag` end to end, and its refusals.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::cast_lossless
)]

use std::process::Command;

use crate::common::{self, TestCamera};
use deskrange::calib::apriltag::{GrayView, TagFamily, TagOptions, detect_tags};
use deskrange::solver::{Intrinsics, Profile};

const BLACK: f64 = 25.0;
const WHITE: f64 = 215.0;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_deskrange"))
}

pub(crate) fn lens(cam: &TestCamera) -> Intrinsics {
    Profile::from_toml_str(&cam.camera_toml())
        .unwrap()
        .camera
        .unwrap()
        .intrinsics()
        .unwrap()
}

/// The test camera's raw pixel back to its ideal one (fixed-point inversion of its distortion).
fn ideal_of(cam: &TestCamera, raw: [f64; 2]) -> [f64; 2] {
    let [k1, k2, p1, p2, k3] = cam.dist;
    let (xd, yd) = ((raw[0] - cam.cx) / cam.fx, (raw[1] - cam.cy) / cam.fy);
    let (mut x, mut y) = (xd, yd);
    for _ in 0..20 {
        let r2 = x * x + y * y;
        let radial = 1.0 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2;
        let dx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
        let dy = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
        x = (xd - dx) / radial;
        y = (yd - dy) / radial;
    }
    [cam.fx * x + cam.cx, cam.fy * y + cam.cy]
}

/// A tag lying on the table: centre (x, y) in the world, yaw, side of the black square.
#[derive(Clone, Copy, Debug)]
struct Placement {
    x_m: f64,
    y_m: f64,
    yaw_deg: f64,
    size_m: f64,
    id: u32,
}

impl Placement {
    /// Printed right and printed down on the table (seen from above, as printed).
    fn axes(&self) -> ([f64; 3], [f64; 3]) {
        let (s, c) = self.yaw_deg.to_radians().sin_cos();
        ([c, s, 0.0], [s, -c, 0.0])
    }
    /// World point of tag coordinates (−1..1 over the black square, y down as printed).
    fn world(&self, u: f64, v: f64) -> [f64; 3] {
        let (a, b) = self.axes();
        let h = 0.5 * self.size_m;
        [
            self.x_m + h * (u * a[0] + v * b[0]),
            self.y_m + h * (u * a[1] + v * b[1]),
            0.0,
        ]
    }
    /// AprilTag's corner order: bottom-left, bottom-right, top-right, top-left as printed.
    fn corners_px(&self, cam: &TestCamera) -> [[f64; 2]; 4] {
        [[-1.0, 1.0], [1.0, 1.0], [1.0, -1.0], [-1.0, -1.0]]
            .map(|[u, v]| cam.project(self.world(u, v)))
    }
}

/// The camera's raw grey image of a tag on a lightly textured table, area-sampled (12x12).
fn render(cam: &TestCamera, tag: &Placement) -> Vec<u8> {
    let grid = TagFamily::Tag36h11.pattern(tag.id).unwrap();
    let w = grid.len() as f64;
    let (width, height) = (cam.width_px as usize, cam.height_px as usize);
    let table = |x: f64, y: f64| 118.0 + 10.0 * (0.05 * x).sin() * (0.07 * y).cos();
    let mut img: Vec<u8> = (0..width * height)
        .map(|i| table((i % width) as f64, (i / width) as f64).round() as u8)
        .collect();
    let reach = (w + 2.5) / w;
    let outline: Vec<[f64; 2]> = [
        [-reach, -reach],
        [reach, -reach],
        [reach, reach],
        [-reach, reach],
    ]
    .iter()
    .map(|&[u, v]| cam.project(tag.world(u, v)))
    .collect();
    let lo = outline
        .iter()
        .fold([f64::INFINITY; 2], |a, p| [a[0].min(p[0]), a[1].min(p[1])]);
    let hi = outline.iter().fold([f64::NEG_INFINITY; 2], |a, p| {
        [a[0].max(p[0]), a[1].max(p[1])]
    });
    let (a, b) = tag.axes();
    let ss = 12;
    for y in (lo[1].floor() as usize).saturating_sub(2)..((hi[1].ceil() as usize) + 2).min(height) {
        for x in
            (lo[0].floor() as usize).saturating_sub(2)..((hi[0].ceil() as usize) + 2).min(width)
        {
            let mut sum = 0.0;
            for sy in 0..ss {
                for sx in 0..ss {
                    let raw = [
                        x as f64 - 0.5 + (sx as f64 + 0.5) / ss as f64,
                        y as f64 - 0.5 + (sy as f64 + 0.5) / ss as f64,
                    ];
                    let p = cam.table_point_at_ideal(ideal_of(cam, raw)).unwrap();
                    let (dx, dy) = (p[0] - tag.x_m, p[1] - tag.y_m);
                    let u = (dx * a[0] + dy * a[1]) / (0.5 * tag.size_m);
                    let v = (dx * b[0] + dy * b[1]) / (0.5 * tag.size_m);
                    let (cx, cy) = (((u + 1.0) / 2.0 * w).floor(), ((v + 1.0) / 2.0 * w).floor());
                    sum += if cx < -1.0 || cy < -1.0 || cx > w || cy > w {
                        table(raw[0], raw[1])
                    } else if cx < 0.0
                        || cy < 0.0
                        || cx >= w
                        || cy >= w
                        || grid[cy as usize][cx as usize]
                    {
                        WHITE
                    } else {
                        BLACK
                    };
                }
            }
            img[y * width + x] = (sum / (ss * ss) as f64).round() as u8;
        }
    }
    img
}

fn detect(
    cam: &TestCamera,
    img: &[u8],
    with_lens: bool,
) -> Vec<deskrange::calib::apriltag::TagDetection> {
    let k = lens(cam);
    let view = GrayView::new(cam.width_px as usize, cam.height_px as usize, img).unwrap();
    detect_tags(
        view,
        TagFamily::Tag36h11,
        &TagOptions::default(),
        with_lens.then_some(&k),
    )
}

#[test]
fn tags_on_the_table_are_found_to_a_twentieth_of_a_pixel_and_give_the_plane() {
    let cam = TestCamera::bench(true);
    let placements = [
        Placement {
            x_m: 0.75,
            y_m: 0.0,
            yaw_deg: 0.0,
            size_m: 0.10,
            id: 17,
        },
        Placement {
            x_m: 0.9,
            y_m: 0.25,
            yaw_deg: 30.0,
            size_m: 0.10,
            id: 0,
        },
        Placement {
            x_m: 0.65,
            y_m: -0.3,
            yaw_deg: -75.0,
            size_m: 0.08,
            id: 586,
        },
        Placement {
            x_m: 1.1,
            y_m: -0.1,
            yaw_deg: 180.0,
            size_m: 0.10,
            id: 42,
        },
        Placement {
            x_m: 0.7,
            y_m: 0.35,
            yaw_deg: 120.0,
            size_m: 0.06,
            id: 300,
        },
    ];
    for tag in placements {
        let img = render(&cam, &tag);
        let found = detect(&cam, &img, true);
        assert_eq!(found.len(), 1, "{tag:?}: {found:?}");
        let d = &found[0];
        assert_eq!(d.id, tag.id);
        let want = tag.corners_px(&cam);
        for (got, want) in d.corners_px.iter().zip(want) {
            let e = (got[0] - want[0]).hypot(got[1] - want[1]);
            assert!(e < 0.05, "{tag:?}: corner {got:?} vs {want:?} ({e:.3} px)");
        }
        // The plane from the detected corners.
        let text = format!(
            "{}[tag]\nfamily = \"tag36h11\"\nid = {}\nsize_m = {}\ncorners_px = {:?}\n",
            cam.camera_toml(),
            d.id,
            tag.size_m,
            d.corners_px
        );
        let (_, cal) = Profile::load_str(&text).unwrap_or_else(|e| panic!("{e}\n{text}"));
        let dh = (cal.camera_height_m() - cam.height_m).abs() / cam.height_m;
        let dt = (cal.tilt_rad().to_degrees() - cam.tilt_deg).abs();
        assert!(
            dh < 2e-3 && dt < 0.1,
            "{tag:?}: H {} θ {}",
            cal.camera_height_m(),
            cal.tilt_rad().to_degrees()
        );
    }
}

#[test]
fn a_small_far_tag_is_still_found_and_the_lens_matters_at_the_edge() {
    let cam = TestCamera::bench(true);
    // About 34 px wide and half that deep (seen 60° from face-on), near the image's left edge.
    let tag = Placement {
        x_m: 1.1,
        y_m: 0.55,
        yaw_deg: 15.0,
        size_m: 0.045,
        id: 9,
    };
    let img = render(&cam, &tag);
    let found = detect(&cam, &img, true);
    assert_eq!(found.len(), 1, "{found:?}");
    let d = &found[0];
    assert!(
        d.max_side_px < 40.0 && d.max_side_px > 28.0,
        "{}",
        d.max_side_px
    );
    let want = tag.corners_px(&cam);
    let worst = |c: &[[f64; 2]; 4]| {
        c.iter()
            .zip(want)
            .map(|(g, w)| (g[0] - w[0]).hypot(g[1] - w[1]))
            .fold(0.0, f64::max)
    };
    assert!(worst(&d.corners_px) < 0.1, "{:?} vs {want:?}", d.corners_px);
    // Without the lens the edges are fitted as straight lines in the raw image: still found.
    let plain = detect(&cam, &img, false);
    assert_eq!(plain.first().map(|d| d.id), Some(9));
}

#[test]
fn opencvs_drawing_of_a_tag_reads_as_the_same_id() {
    // cv2.aruco.generateImageMarker(DICT_APRILTAG_36h11, 17, 160) with a 20 px white margin on
    // grey; OpenCV 5.1 detects id 17 with corners (80, 60) (239, 60) (239, 219) (80, 219).
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/tag/opencv_aruco_tag36h11_id17.png");
    let img = image::open(&path).unwrap().to_luma8();
    let view = GrayView::new(img.width() as usize, img.height() as usize, img.as_raw()).unwrap();
    let found = detect_tags(view, TagFamily::Tag36h11, &TagOptions::default(), None);
    assert_eq!(found.len(), 1, "{found:?}");
    assert_eq!((found[0].id, found[0].hamming), (17, 0));
    // OpenCV draws AprilTag's tags turned by 180°: AprilTag's bottom-left is OpenCV's top-right.
    let want = [[239.5, 59.5], [79.5, 59.5], [79.5, 219.5], [239.5, 219.5]];
    for (got, want) in found[0].corners_px.iter().zip(want) {
        assert!(
            (got[0] - want[0]).abs() < 0.05 && (got[1] - want[1]).abs() < 0.05,
            "{got:?} vs {want:?}"
        );
    }
}

pub(crate) fn write_png(path: &std::path::Path, cam: &TestCamera, img: Vec<u8>) {
    image::GrayImage::from_raw(cam.width_px, cam.height_px, img)
        .unwrap()
        .save(path)
        .unwrap();
}

#[test]
fn calibrate_tag_writes_the_plane_and_names_what_it_refuses() {
    let cam = TestCamera::bench(true);
    let dir = tempfile::tempdir().unwrap();
    let cam_toml = dir.path().join("cam.toml");
    std::fs::write(&cam_toml, cam.camera_toml()).unwrap();
    let tag = Placement {
        x_m: 0.8,
        y_m: 0.1,
        yaw_deg: 20.0,
        size_m: 0.10,
        id: 17,
    };
    let png = dir.path().join("table.png");
    write_png(&png, &cam, render(&cam, &tag));
    let out_toml = dir.path().join("cell.toml");
    let run = |extra: &[&str], image: &std::path::Path| {
        bin()
            .args(["calibrate", "tag", "--image"])
            .arg(image)
            .arg("--profile")
            .arg(&cam_toml)
            .args(["--family", "tag36h11", "--size", "10cm", "--output"])
            .arg(&out_toml)
            .args(extra)
            .output()
            .unwrap()
    };
    let out = run(&["--id", "17"], &png);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("tag36h11 id 17 found") && stderr.contains("H (camera height)"),
        "{stderr}"
    );
    let text = std::fs::read_to_string(&out_toml).unwrap();
    let (profile, cal) = Profile::load_str(&text).unwrap();
    let t = profile.tag.unwrap();
    assert_eq!(
        (t.family.as_str(), t.id, t.size_m),
        ("tag36h11", Some(17), 0.10)
    );
    assert!(
        (cal.camera_height_m() - cam.height_m).abs() < 2e-3 * cam.height_m,
        "{}",
        cal.camera_height_m()
    );
    assert!((cal.tilt_rad().to_degrees() - cam.tilt_deg).abs() < 0.1);
    // The tag's near edge is the marker, and an on-desk point reads its true depth.
    assert!(cal.marker().is_some());
    let p = [0.9, -0.1, 0.0];
    let b = cam.rod_box(p, 0.02, 30.0);
    let mut solver = deskrange::solver::Solver::new(cal);
    let s = solver
        .solve(&common::det(0, b, Some(deskrange::solver::Support::Desk)))
        .unwrap();
    assert!(
        common::rel(s.depth.depth_m, cam.depth(p)) < 3e-3,
        "{} vs {}",
        s.depth.depth_m,
        cam.depth(p)
    );

    // The wrong id, no tag at all, an unsupported family: refused, saying what was seen.
    let out = run(&["--id", "5"], &png);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("id 5 not found") && stderr.contains("found id 17"),
        "{stderr}"
    );
    let far = dir.path().join("far.png");
    let tiny = Placement {
        x_m: 1.0,
        y_m: 0.0,
        yaw_deg: 10.0,
        size_m: 0.025,
        id: 17,
    };
    write_png(&far, &cam, render(&cam, &tiny));
    let out = run(&[], &far);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(
        stderr.contains("too small to trust") || stderr.contains("no tag36h11 tag found"),
        "{stderr}"
    );
    let blank = dir.path().join("blank.png");
    write_png(
        &blank,
        &cam,
        vec![120; (cam.width_px * cam.height_px) as usize],
    );
    let out = run(&[], &blank);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && stderr.contains("no tag36h11 tag found"),
        "{stderr}"
    );
    let out = bin()
        .args(["calibrate", "tag", "--image"])
        .arg(&png)
        .arg("--profile")
        .arg(&cam_toml)
        .args(["--family", "tagStandard41h12", "--size", "10cm", "--output"])
        .arg(&out_toml)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && stderr.contains("tag36h11, tag25h9, tag16h5"),
        "{stderr}"
    );
}

/// `tools/compare-opencv-tag.py`: a tag rendered onto every real RGB-D frame (10 cm and 5 cm,
/// 23–123 px wide), the table measured from it by `calibrate tag` + `solve` and by OpenCV's
/// detector + solvePnP(IPPE_SQUARE) + LM on the same image, both against the depth sensor.
#[test]
#[ignore = "needs ../shared/data/rgbd and OpenCV's Python package (DESKRANGE_CV_PYTHON; .ci/run installs it)"]
fn on_real_frames_the_tag_gives_the_table_at_least_as_well_as_opencv() {
    let python = std::env::var("DESKRANGE_CV_PYTHON").unwrap_or_else(|_| {
        format!(
            "{}/.cache/deskrange/py/cv/bin/python3",
            std::env::var("HOME").unwrap()
        )
    });
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = Command::new(python)
        .arg(root.join("tools/compare-opencv-tag.py"))
        .arg(env!("CARGO_BIN_EXE_deskrange"))
        .arg(common::rgbd_dir())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let (summary, frames) = lines.split_last().unwrap();
    assert!(frames.len() >= 28, "{stdout}");
    for f in frames {
        let ours = &f["deskrange"];
        assert!(ours.is_object(), "not measured: {f}");
        let median = ours["median_pct"].as_f64().unwrap();
        assert!(median <= 0.5, "table depth median {median} % on {f}");
    }
    let s = &summary["summary"];
    let (ours, theirs) = (
        s["median_of_medians_pct"]["deskrange"].as_f64().unwrap(),
        s["median_of_medians_pct"]["opencv"].as_f64().unwrap(),
    );
    assert!(
        ours <= theirs + 0.05,
        "deskrange {ours} % vs OpenCV {theirs} %"
    );
    assert_eq!(s["found_by_deskrange"], frames.len());
}

/// Two tags rendered into one image (placed apart, so that their patches do not overlap).
fn render_two(cam: &TestCamera, a: &Placement, b: &Placement) -> Vec<u8> {
    let background = render(cam, &Placement { x_m: -10.0, ..*a });
    let mut img = render(cam, a);
    for ((out, &pixel), &bg) in img.iter_mut().zip(&render(cam, b)).zip(&background) {
        if pixel != bg {
            *out = pixel;
        }
    }
    img
}

#[test]
fn calibrate_tag_fits_every_tag_of_known_size_and_anchors_the_world_to_the_largest() {
    let cam = TestCamera::bench(true);
    let dir = tempfile::tempdir().unwrap();
    let cam_toml = dir.path().join("cam.toml");
    std::fs::write(&cam_toml, cam.camera_toml()).unwrap();
    let big = Placement {
        x_m: 0.75,
        y_m: 0.15,
        yaw_deg: 20.0,
        size_m: 0.10,
        id: 17,
    };
    let small = Placement {
        x_m: 0.85,
        y_m: -0.2,
        yaw_deg: -35.0,
        size_m: 0.06,
        id: 23,
    };
    let png = dir.path().join("two.png");
    write_png(&png, &cam, render_two(&cam, &big, &small));
    let out_toml = dir.path().join("cell.toml");
    let run = |sizes: &str| {
        bin()
            .args(["calibrate", "tag", "--image"])
            .arg(&png)
            .arg("--profile")
            .arg(&cam_toml)
            .args(["--sizes", sizes, "--world", "tag", "--output"])
            .arg(&out_toml)
            .output()
            .unwrap()
    };
    let out = run("17=10cm,23=6cm");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("table plane fitted to 2 tags"), "{stderr}");
    let (profile, cal) = Profile::load_str(&std::fs::read_to_string(&out_toml).unwrap()).unwrap();
    let tag = profile.tag.unwrap();
    assert_eq!(
        (tag.id, tag.size_m, tag.world.as_deref()),
        (Some(17), 0.10, Some("tag"))
    );
    let ids: Vec<u32> = tag.tags.iter().map(|t| t.id).collect();
    assert_eq!(ids, [17, 23]);
    assert!((tag.tags[1].size_m - 0.06).abs() < 1e-15);
    assert!(
        tag.tags.iter().all(|t| t.residual_px.unwrap() < 0.2),
        "{:?}",
        tag.tags
    );
    assert!(
        (cal.camera_height_m() - cam.height_m).abs() < 2e-3 * cam.height_m,
        "{}",
        cal.camera_height_m()
    );
    // The World frame is tag 17's: a table point comes out in its frame, to a few millimetres.
    let p = [0.9, 0.05, 0.0];
    let mut solver = deskrange::solver::Solver::new(cal);
    let s = solver
        .solve(&common::det(0, cam.rod_box(p, 0.02, 30.0), None))
        .unwrap();
    let got = s.position.unwrap().point_in_world_m;
    let (sy, cy) = big.yaw_deg.to_radians().sin_cos();
    let (dx, dy) = (p[0] - big.x_m, p[1] - big.y_m);
    let want = [cy * dx + sy * dy, -sy * dx + cy * dy, 0.0];
    for (a, b) in got.iter().zip(want) {
        assert!((a - b).abs() < 0.004, "{got:?} vs {want:?}");
    }
    // A size typed wrong puts that tag off the plane of the other: refused, naming it.
    let out = run("17=10cm,23=9cm");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("tag 23 is off the common table plane"),
        "{stderr}"
    );
}
