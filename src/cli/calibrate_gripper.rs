//! `deskrange calibrate robot --gripper-tag --images GLOB --poses POSES.csv --size LENGTH`:
//! eye-to-hand registration. A tag fixed to the gripper, one image per robot pose and the
//! robot's `base_from_gripper` of each; the camera's pose in the robot base and the tag's pose on
//! the gripper are solved together ([`fit_gripper_tag`]), and `[robot] robot_from_world` follows
//! from the camera's pose in the World frame (the profile's table).

use std::path::Path;

use anyhow::{Context as _, Result, bail};

use super::calibrate_robot::{RobotArgs, csv_records, finite_field};
use crate::calib::apriltag::{GrayView, TagFamily, TagOptions, detect_tags_seeking};
use crate::session;
use crate::solver::hand_eye::{GripperTagView, fit_gripper_tag};
use crate::solver::transform::RigidTransform;

/// The poses file's header, exactly.
pub const POSES_HEADER: [&str; 8] = ["image", "x_m", "y_m", "z_m", "qx", "qy", "qz", "qw"];

/// A unit quaternion may be off unit length by this much (printing rounding); more is refused.
const QUATERNION_TOLERANCE: f64 = 1e-3;

/// One line of the poses file.
#[derive(Debug, Clone, PartialEq)]
pub struct GripperPose {
    /// The image's file name.
    pub image: String,
    /// The file's line, from 1.
    pub line: usize,
    /// The gripper's pose in the robot's base frame.
    pub base_from_gripper: RigidTransform,
}

/// The poses of a poses file, or the line and column that is wrong.
///
/// # Errors
/// A header other than [`POSES_HEADER`], a line without eight fields, a number that is not
/// finite, a quaternion that is not of unit length, an image named twice — each named by `name`,
/// its line (from 1) and its column.
pub fn parse_poses_csv(text: &str, name: &str) -> Result<Vec<GripperPose>> {
    let mut poses: Vec<GripperPose> = Vec::new();
    for (number, fields) in csv_records(text, name, &POSES_HEADER)? {
        let [image, numbers @ ..] = fields.as_slice() else {
            continue;
        };
        let mut values = [0.0; 7];
        for ((value, field), column) in values.iter_mut().zip(numbers).zip(&POSES_HEADER[1..]) {
            *value = finite_field(field, name, number, column, "")?;
        }
        let [x, y, z, qx, qy, qz, qw] = values;
        let norm = (qx * qx + qy * qy + qz * qz + qw * qw).sqrt();
        if !((norm - 1.0).abs() <= QUATERNION_TOLERANCE) {
            bail!(
                "{name} line {number}: the quaternion (qx, qy, qz, qw) has length {norm:.6}, not 1 \
                 (within {QUATERNION_TOLERANCE})"
            );
        }
        if let Some(first) = poses.iter().find(|p| p.image == *image) {
            bail!(
                "{name} line {number}: image {image} is already given on line {}",
                first.line
            );
        }
        poses.push(GripperPose {
            image: (*image).to_owned(),
            line: number,
            base_from_gripper: RigidTransform::from_translation_quaternion(
                [x, y, z],
                [qx, qy, qz, qw],
            ),
        });
    }
    Ok(poses)
}

fn file_name(path: &Path) -> String {
    path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// The ids of the table's tags in the profile (not the gripper's).
fn table_tag_ids(profile: &crate::solver::Profile) -> Vec<u32> {
    profile.tag.as_ref().map_or_else(Vec::new, |t| {
        t.id.into_iter()
            .chain(t.tags.iter().map(|e| e.id))
            .collect()
    })
}

/// The gripper's tag as sought in each view: the lens, its family, its id if given, and the
/// table's tags (never the gripper's).
#[derive(Clone, Copy)]
struct GripperTag<'a> {
    lens: &'a crate::solver::Intrinsics,
    family: TagFamily,
    id: Option<u32>,
    table_ids: &'a [u32],
}

/// The gripper's tag found in one grey frame: its corners, none, or a refusal naming `shown`
/// when several tags could be the gripper's.
fn gripper_tag_in(
    gray: &[u8],
    [w, h]: [usize; 2],
    shown: &str,
    tag: GripperTag<'_>,
) -> Result<Option<[[f64; 2]; 4]>> {
    let GripperTag {
        lens,
        family,
        id,
        table_ids,
    } = tag;
    let view = GrayView::new(w, h, gray).with_context(|| format!("{shown}: the decoded frame"))?;
    let found = detect_tags_seeking(view, family, &TagOptions::default(), Some(lens), id);
    let candidates: Vec<_> = found
        .iter()
        .filter(|t| id.map_or(!table_ids.contains(&t.id), |id| t.id == id))
        .collect();
    match candidates.as_slice() {
        [tag] => Ok(Some(tag.corners_px)),
        [] => Ok(None),
        many => bail!(
            "{shown}: {} {family} tags that could be the gripper's (ids {}): give --id",
            many.len(),
            many.iter()
                .map(|t| t.id.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// The views of `--images` and `--poses`: each image with its line's pose, and the names of the
/// views used, in order.
fn views_from_files(
    pattern: &str,
    poses_path: &Path,
    tag: GripperTag<'_>,
    notes: &mut Vec<String>,
) -> Result<(Vec<GripperTagView>, Vec<String>)> {
    let lens = tag.lens;
    let poses_name = poses_path.display().to_string();
    let text =
        std::fs::read_to_string(poses_path).with_context(|| format!("reading {poses_name}"))?;
    let poses = parse_poses_csv(&text, &poses_name)?;
    let mut images: Vec<std::path::PathBuf> = glob::glob(pattern)
        .with_context(|| format!("--images {pattern}: not a valid pattern"))?
        .filter_map(std::result::Result::ok)
        .collect();
    images.sort();
    if images.is_empty() {
        bail!("--images {pattern}: no file matches");
    }
    for pose in &poses {
        if !images.iter().any(|p| file_name(p) == pose.image) {
            bail!(
                "{poses_name} line {}: image {} is not among --images {pattern}",
                pose.line,
                pose.image
            );
        }
    }
    let mut views = Vec::new();
    let mut used = Vec::new();
    let mut skipped = Vec::new();
    for path in &images {
        let name = file_name(path);
        let Some(pose) = poses.iter().find(|p| p.image == name) else {
            bail!(
                "{}: no line for it in {poses_name} (column image)",
                path.display()
            );
        };
        let shown = path.display().to_string();
        let (gray, wh) = super::calibrate_tag::gray_frame(&shown, [lens.width_px, lens.height_px])?;
        match gripper_tag_in(&gray, wh, &shown, tag)? {
            Some(corners_px) => {
                views.push(GripperTagView {
                    base_from_gripper: pose.base_from_gripper,
                    corners_px,
                });
                used.push(shown);
            }
            None => skipped.push(shown),
        }
    }
    for s in &skipped {
        notes.push(format!("no gripper tag found in {s}: view skipped"));
    }
    notes.push(format!(
        "{} of {} views used ({} skipped: no gripper tag in view)",
        views.len(),
        images.len(),
        skipped.len()
    ));
    Ok((views, used))
}

/// How still the robot must stand for an image of `--bag` to be a view: over ±0.2 s, within 0.5
/// mm and 0.05°; a view within 2 mm and 0.2° of the last one used is the same stop again.
const STILL_WINDOW_S: f64 = 0.2;
const STILL_M: f64 = 5e-4;
const STILL_DEG: f64 = 0.05;
const SAME_STOP_M: f64 = 2e-3;
const SAME_STOP_DEG: f64 = 0.2;

/// The views of `--bag`: each image where the robot stood still, the gripper's pose in the base
/// at its stamp; the views' names (`TOPIC #N at T s`).
fn views_from_bag(
    source: &BagSource,
    base: &str,
    tag: GripperTag<'_>,
    notes: &mut Vec<String>,
) -> Result<(Vec<GripperTagView>, Vec<String>)> {
    let bag = source.bag.as_path();
    let gripper = source.gripper_frame.as_deref().unwrap_or("tool0");
    let (topic, images, tree) = crate::calib::bag::read_bag(bag, source.image_topic.as_deref())?;
    let (mut moving, mut again, mut no_tag) = (0, 0, 0);
    let mut views: Vec<GripperTagView> = Vec::new();
    let mut used = Vec::new();
    for image in &images {
        let shown = format!("{topic} #{} at {:.3} s", image.index, image.stamp_s);
        let base_from_gripper = tree
            .lookup(base, gripper, image.stamp_s)
            .with_context(|| format!("{}: {shown}: {base} -> {gripper}", bag.display()))?;
        if !tree.still(
            base,
            gripper,
            image.stamp_s,
            STILL_WINDOW_S,
            STILL_M,
            STILL_DEG,
        )? {
            moving += 1;
            continue;
        }
        if views.last().is_some_and(|v| {
            let (m, deg) = crate::calib::bag::difference(&v.base_from_gripper, &base_from_gripper);
            m <= SAME_STOP_M && deg <= SAME_STOP_DEG
        }) {
            again += 1;
            continue;
        }
        let wh = [image.width_px as usize, image.height_px as usize];
        match gripper_tag_in(&image.gray, wh, &shown, tag)? {
            Some(corners_px) => {
                views.push(GripperTagView {
                    base_from_gripper,
                    corners_px,
                });
                used.push(shown);
            }
            None => {
                notes.push(format!("no gripper tag found in {shown}: view skipped"));
                no_tag += 1;
            }
        }
    }
    notes.push(format!(
        "{} of {} images used ({moving} skipped: the robot moving; {again}: the same stop again; \
         {no_tag}: no gripper tag in view)",
        views.len(),
        images.len()
    ));
    Ok((views, used))
}

/// A recording with the images and `/tf` (`--bag`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagSource {
    /// The MCAP file.
    pub bag: std::path::PathBuf,
    /// Its image topic (`None`: its one image topic).
    pub image_topic: Option<String>,
    /// The gripper's frame in `/tf` (`None`: `tool0`).
    pub gripper_frame: Option<String>,
    /// The robot base's frame (`None`: the profile's `[robot]`, else `base_link`).
    pub robot_frame: Option<String>,
}

/// Where the views come from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ViewSource {
    /// Images (a glob) and a poses file.
    Files {
        /// The images' pattern.
        images: String,
        /// The poses file.
        poses: std::path::PathBuf,
    },
    /// A ROS 2 recording.
    Bag(BagSource),
}

/// The gripper's tag and its views.
#[derive(Debug, Clone, PartialEq)]
pub struct GripperInputs {
    /// The tag's black square's width, metres.
    pub size_m: f64,
    /// Its family (`tag36h11`).
    pub family: String,
    /// Its id, when given.
    pub id: Option<u32>,
    /// The views.
    pub source: ViewSource,
}

/// A solved gripper-tag registration.
#[derive(Debug, Clone)]
pub struct GripperSolve {
    /// The fit.
    pub fit: crate::solver::hand_eye::GripperTagFit,
    /// The views used, by name, in the fit's order.
    pub views: Vec<String>,
    /// What was skipped and counted, to show.
    pub notes: Vec<String>,
    /// `[robot] robot_from_world` (the camera's pose in the base, composed with the table's).
    pub robot_from_world: RigidTransform,
    /// What the poses came from (the poses file or the recording), for the profile's record.
    pub source: String,
}

/// Solve the gripper-tag registration of `profile` (which needs `[camera]`): the CLI's and the
/// app's one path.
///
/// # Errors
/// The profile refused or without intrinsics, an unknown family, a view source that cannot be
/// read (the file, line or image named), several candidate tags in a view, too few views.
pub fn solve(profile: &crate::solver::Profile, inputs: &GripperInputs) -> Result<GripperSolve> {
    let family = TagFamily::from_name(&inputs.family).with_context(|| {
        format!(
            "--family {}: not an AprilTag 3 family deskrange reads",
            inputs.family
        )
    })?;
    let calibration = profile.validate().context("the profile is refused")?;
    let Some(lens) = calibration.intrinsics().cloned() else {
        bail!(
            "the profile has no [camera]: the tag's pose needs the intrinsics (run `deskrange \
             calibrate intrinsics` first)"
        );
    };
    let table_ids = table_tag_ids(profile);
    let tag = GripperTag {
        lens: &lens,
        family,
        id: inputs.id,
        table_ids: &table_ids,
    };
    let mut notes = Vec::new();
    let (views, used, source) = match &inputs.source {
        ViewSource::Files { images, poses } => {
            let (v, u) = views_from_files(images, poses, tag, &mut notes)?;
            (v, u, poses.display().to_string())
        }
        ViewSource::Bag(bag) => {
            let base = super::calibrate_robot::robot_frame_name(
                bag.robot_frame.as_deref(),
                profile.robot.as_ref(),
            );
            let (v, u) = views_from_bag(bag, &base, tag, &mut notes)?;
            (v, u, bag.bag.display().to_string())
        }
    };
    let fit = fit_gripper_tag(&lens, inputs.size_m, &views).with_context(|| {
        format!(
            "fitting the camera's pose in the robot base to {} views",
            views.len()
        )
    })?;
    let camera_from_world = calibration.table_world_from_camera().inverse();
    let robot_from_world = fit.base_from_camera.compose(&camera_from_world);
    Ok(GripperSolve {
        fit,
        views: used,
        notes,
        robot_from_world,
        source,
    })
}

/// One line on where the fit puts the camera and the tag, and how well it fits.
pub fn describe(fit: &crate::solver::hand_eye::GripperTagFit) -> String {
    let t = &fit.base_from_camera.translation_m;
    let g = &fit.gripper_from_tag.translation_m;
    format!(
        "camera in the robot base at ({:.4}, {:.4}, {:.4}) m, σ {:.2} mm and {:.3}°; the tag on \
         the gripper at ({:.4}, {:.4}, {:.4}) m; RMS {:.3} px ({:.2} mm at the tag)",
        t[0],
        t[1],
        t[2],
        fit.camera_position_sigma_m * 1e3,
        fit.camera_rotation_sigma_deg,
        g[0],
        g[1],
        g[2],
        fit.rms_px,
        fit.residual_m * 1e3
    )
}

pub(super) fn run(args: &RobotArgs) -> Result<()> {
    let Some(size_m) = args.size else {
        bail!("--gripper-tag needs --size, and --images with --poses or --bag");
    };
    let source = match (&args.images, &args.poses, &args.bag) {
        (Some(images), Some(poses), None) => ViewSource::Files {
            images: images.clone(),
            poses: poses.clone(),
        },
        (None, None, Some(bag)) => ViewSource::Bag(BagSource {
            bag: bag.clone(),
            image_topic: args.image_topic.clone(),
            gripper_frame: args.gripper_frame.clone(),
            robot_frame: args.robot_frame.clone(),
        }),
        _ => bail!("--gripper-tag needs --images with --poses, or --bag"),
    };
    let inputs = GripperInputs {
        size_m,
        family: args.family.clone(),
        id: args.id,
        source,
    };
    let profile = session::read_profile(&args.profile)?;
    let solved =
        solve(&profile, &inputs).with_context(|| format!("profile {}", args.profile.display()))?;
    for n in &solved.notes {
        eprintln!("{n}");
    }
    let fit = &solved.fit;
    eprintln!("residual of each view (corners' RMS):");
    for (i, (e, name)) in fit.residuals_px.iter().zip(&solved.views).enumerate() {
        let mark = if i == fit.worst_view {
            "  ← largest"
        } else {
            ""
        };
        eprintln!("  {name}: {e:.3} px{mark}");
    }
    eprintln!("{}", describe(fit));
    super::calibrate_robot::write_robot(
        args,
        profile,
        &solved.robot_from_world,
        fit.residual_m,
        &solved.source,
    )
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::float_cmp)]
mod tests {
    use super::*;

    const HEADER: &str = "image,x_m,y_m,z_m,qx,qy,qz,qw";

    #[test]
    fn a_poses_file_reads_into_poses() {
        let text =
            format!("{HEADER}\na.png,0.1,0.2,0.3,0,0,0.7071068,0.7071068\n\nb.png,1,2,3,0,0,0,1\n");
        let poses = parse_poses_csv(&text, "p.csv").unwrap();
        assert_eq!(poses.len(), 2);
        assert_eq!(poses[0].image, "a.png");
        assert_eq!(poses[1].line, 4);
        // 90° about z: x goes to y.
        let r = poses[0].base_from_gripper.rotation;
        assert!(
            (r[1][0] - 1.0).abs() < 1e-6 && r[0][0].abs() < 1e-6,
            "{r:?}"
        );
        assert_eq!(poses[1].base_from_gripper.translation_m, [1.0, 2.0, 3.0]);
    }

    #[test]
    fn a_bad_poses_file_is_refused_naming_line_and_column() {
        let err = |t: &str| parse_poses_csv(t, "p.csv").unwrap_err().to_string();
        assert!(
            err("image,x,y\n").starts_with("p.csv line 1: the header must be exactly image,x_m")
        );
        let e = err(&format!("{HEADER}\na.png,1,2,3,0,0,0\n"));
        assert!(e.starts_with("p.csv line 2: must have 8"), "{e}");
        let e = err(&format!("{HEADER}\na.png,1,2,3,0,0,zero,1\n"));
        assert!(
            e.starts_with("p.csv line 2, column qz: must be a finite number"),
            "{e}"
        );
        let e = err(&format!("{HEADER}\na.png,1,2,3,0,0,0,2\n"));
        assert!(e.contains("length 2.000000, not 1"), "{e}");
        let e = err(&format!(
            "{HEADER}\na.png,1,2,3,0,0,0,1\na.png,1,2,3,0,0,0,1\n"
        ));
        assert!(
            e.contains("line 3: image a.png is already given on line 2"),
            "{e}"
        );
        assert!(err("").contains("empty"));
    }

    #[test]
    fn inverse_undoes_the_transform() {
        let t = RigidTransform::default_world_from_rolled_camera(0.7, 0.1, 0.05, 0.6);
        let p = [0.3, -0.2, 0.9];
        let q = t.inverse().transform_point(t.transform_point(p));
        assert!(q.iter().zip(p).all(|(a, b)| (a - b).abs() < 1e-12), "{q:?}");
    }
}
