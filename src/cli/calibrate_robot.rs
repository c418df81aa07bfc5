//! `deskrange calibrate robot --touch POINTS.csv`: points touched by the robot, given in the World
//! frame and in the robot's base frame → the profile's `[robot]` (`robot_from_world`, fitted
//! rigidly, and its RMS residual).

use std::path::PathBuf;

use anyhow::{Context as _, Result, bail};
use clap::Args;

use crate::session;
use crate::solver::profile::{DEFAULT_ROBOT_FRAME, RobotSection};
use crate::solver::robot::{PointPair, RobotFit, fit_robot_from_world};

/// The touch file's header, exactly.
pub const TOUCH_HEADER: [&str; 6] = [
    "world_x_m",
    "world_y_m",
    "world_z_m",
    "robot_x_m",
    "robot_y_m",
    "robot_z_m",
];

/// `deskrange calibrate robot`: `--touch POINTS.csv`, or `--gripper-tag --images GLOB --poses
/// POSES.csv --size LENGTH`.
#[derive(Debug, Args)]
pub struct RobotArgs {
    /// The touched points: CSV with the header
    /// `world_x_m,world_y_m,world_z_m,robot_x_m,robot_y_m,robot_z_m`, one point a line (World
    /// points as the profile's World frame gives them, e.g. the tag's corners).
    #[arg(
        long,
        required_unless_present = "gripper_tag",
        conflicts_with = "gripper_tag"
    )]
    pub touch: Option<PathBuf>,
    /// Eye-to-hand instead: a tag fixed to the gripper, seen by this camera in 5–20 robot poses
    /// (`--images` and `--poses`, or a ROS 2 recording `--bag`; and `--size`); the camera's pose
    /// in the robot base and the tag's on the gripper are solved together (AX = ZB).
    #[arg(long)]
    pub gripper_tag: bool,
    /// With `--gripper-tag`, instead of `--images` and `--poses`: a ROS 2 recording (MCAP, as
    /// `ros2 bag record -s mcap /tf /tf_static /camera/image_raw` writes it) of the robot stopping
    /// at each pose: each image where the robot stood still (±0.2 s) is a view, the gripper's
    /// pose looked up in `/tf` at its stamp; images while it moves, or at the same stop again,
    /// are skipped and counted.
    #[arg(long, conflicts_with_all = ["images", "poses"])]
    pub bag: Option<PathBuf>,
    /// With `--bag`: the image topic (`sensor_msgs/msg/Image` or `CompressedImage`); default the
    /// recording's one image topic.
    #[arg(long, requires = "bag")]
    pub image_topic: Option<String>,
    /// With `--bag`: the gripper's tf frame, the tag fixed to it (default `tool0`); the base is
    /// `--robot-frame`'s.
    #[arg(long, requires = "bag")]
    pub gripper_frame: Option<String>,
    /// With `--gripper-tag`: the images, one per robot pose (a glob, e.g. `'poses/*.png'`).
    #[arg(long)]
    pub images: Option<String>,
    /// With `--gripper-tag`: the robot's gripper pose for each image, CSV with the header
    /// `image,x_m,y_m,z_m,qx,qy,qz,qw` (the image's file name; `base_from_gripper` as
    /// translation and unit quaternion, what `ros2 run tf2_ros tf2_echo base_link tool0` prints).
    #[arg(long)]
    pub poses: Option<PathBuf>,
    /// With `--gripper-tag`: the side of the gripper tag's black square, with its unit (`8cm`).
    #[arg(long, value_parser = super::calibrate::parse_positive_length)]
    pub size: Option<f64>,
    /// With `--gripper-tag`: the gripper tag's id (default: the one tag in view that is not the
    /// profile's table tag).
    #[arg(long)]
    pub id: Option<u32>,
    /// With `--gripper-tag`: the tag's AprilTag 3 family.
    #[arg(long, default_value = "tag36h11")]
    pub family: String,
    /// The profile whose World frame the world points are in.
    #[arg(long)]
    pub profile: PathBuf,
    /// The profile to write: `--profile` with `[robot]` added or replaced (may be `--profile`
    /// itself; written atomically).
    #[arg(long)]
    pub output: PathBuf,
    /// The robot's base frame name (default: the profile's `[robot] frame`, else `base_link`).
    #[arg(long)]
    pub robot_frame: Option<String>,
}

/// The records of a CSV file whose first non-blank line must be exactly `header`: each later
/// non-blank line's number (from 1) and its fields, trimmed, `header.len()` of them.
///
/// # Errors
/// An empty file, another header, a line with another number of fields — each named by `name`
/// and its line.
pub(super) fn csv_records<'a>(
    text: &'a str,
    name: &str,
    header: &[&str],
) -> Result<Vec<(usize, Vec<&'a str>)>> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let Some((header_index, first)) = lines.next() else {
        bail!(
            "{name} is empty: its first line must be {}",
            header.join(",")
        );
    };
    let columns: Vec<&str> = first
        .trim_start_matches('\u{feff}')
        .split(',')
        .map(str::trim)
        .collect();
    if columns != header {
        bail!(
            "{name} line {}: the header must be exactly {}, got {}",
            header_index + 1,
            header.join(","),
            first.trim()
        );
    }
    lines
        .map(|(i, line)| {
            let fields: Vec<&str> = line.split(',').map(str::trim).collect();
            if fields.len() != header.len() {
                bail!(
                    "{name} line {}: must have {} comma-separated fields ({}), got {}",
                    i + 1,
                    header.len(),
                    header.join(","),
                    fields.len()
                );
            }
            Ok((i + 1, fields))
        })
        .collect()
}

/// A CSV field that must be a finite number (`unit` said in the refusal, e.g. ` (metres)`).
///
/// # Errors
/// Anything else, named by `name`, its line and its column.
pub(super) fn finite_field(
    field: &str,
    name: &str,
    line: usize,
    column: &str,
    unit: &str,
) -> Result<f64> {
    match field.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => bail!(
            "{name} line {line}, column {column}: must be a finite number{unit}, got \"{field}\""
        ),
    }
}

/// The point pairs of a touch file, or the line and column that is wrong.
///
/// # Errors
/// A header other than [`TOUCH_HEADER`], a line without six fields, a field that is not a
/// finite number — each named by `name`, its line (from 1) and its column.
pub fn parse_touch_csv(text: &str, name: &str) -> Result<Vec<PointPair>> {
    let mut pairs = Vec::new();
    for (number, fields) in csv_records(text, name, &TOUCH_HEADER)? {
        let mut values = [0.0; 6];
        for ((value, field), column) in values.iter_mut().zip(&fields).zip(TOUCH_HEADER) {
            *value = finite_field(field, name, number, column, " (metres)")?;
        }
        let [wx, wy, wz, rx, ry, rz] = values;
        pairs.push(PointPair {
            point_in_world_m: [wx, wy, wz],
            point_in_robot_m: [rx, ry, rz],
        });
    }
    Ok(pairs)
}

/// The file's line of each point (1-based), for messages.
fn point_lines(text: &str) -> Vec<usize> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .skip(1)
        .map(|(i, _)| i + 1)
        .collect()
}

fn print_fit(fit: &RobotFit, lines: &[usize], name: &str) {
    let line_of = |i: usize| lines.get(i).copied().unwrap_or(i + 2);
    eprintln!("residual of each touched point ({name}):");
    for (i, e) in fit.residuals_m.iter().enumerate() {
        let mark = if i == fit.worst_point {
            "  ← largest"
        } else {
            ""
        };
        eprintln!(
            "  point {:>3} (line {:>3}): {:8.3} mm{mark}",
            i + 1,
            line_of(i),
            e * 1e3
        );
    }
    eprintln!(
        "RMS residual {:.3} mm over {} points; largest {:.3} mm at point {} (line {})",
        fit.rms_residual_m * 1e3,
        fit.residuals_m.len(),
        fit.worst_residual_m() * 1e3,
        fit.worst_point + 1,
        line_of(fit.worst_point)
    );
}

pub(super) fn run(args: &RobotArgs) -> Result<()> {
    let Some(touch) = &args.touch else {
        return super::calibrate_gripper::run(args);
    };
    let name = touch.display().to_string();
    let text = std::fs::read_to_string(touch).with_context(|| format!("reading {name}"))?;
    let pairs = parse_touch_csv(&text, &name)?;
    let lines = point_lines(&text);
    let profile = session::read_profile(&args.profile)?;
    // The world points are in the profile's World frame: it must be a valid one.
    profile
        .validate()
        .with_context(|| format!("profile {} is refused", args.profile.display()))?;
    let fit = fit_robot_from_world(&pairs).with_context(|| {
        format!(
            "fitting robot_from_world to the {} points of {name} (point N is the N-th line after the header)",
            pairs.len()
        )
    })?;
    print_fit(&fit, &lines, &name);
    write_robot(
        args,
        profile,
        &fit.robot_from_world,
        fit.rms_residual_m,
        &name,
    )
}

/// The frame name `[robot]` gets: the one given, else the profile's, else `base_link`.
pub(crate) fn robot_frame_name(given: Option<&str>, current: Option<&RobotSection>) -> String {
    given.map_or_else(
        || current.map_or_else(|| DEFAULT_ROBOT_FRAME.to_owned(), |r| r.frame.clone()),
        str::to_owned,
    )
}

/// `[robot]` with `robot_from_world` and its residual written into `profile`, saved to
/// `--output`.
pub(super) fn write_robot(
    args: &RobotArgs,
    mut profile: crate::solver::Profile,
    robot_from_world: &crate::solver::transform::RigidTransform,
    residual_m: f64,
    name: &str,
) -> Result<()> {
    let frame = robot_frame_name(args.robot_frame.as_deref(), profile.robot.as_ref());
    profile.robot = Some(RobotSection {
        frame,
        robot_from_world: robot_from_world.to_matrix_row_major().to_vec(),
        residual_m: Some(residual_m),
    });
    profile
        .validate()
        .with_context(|| format!("the profile with the [robot] fitted from {name}"))?;
    session::save_profile(&args.output, &profile)?;
    eprintln!(
        "wrote [robot] (frame {}) to {}",
        profile.robot.as_ref().map_or("", |r| r.frame.as_str()),
        args.output.display()
    );
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::float_cmp)] // the numbers are read back exactly
mod tests {
    use super::*;

    const HEADER: &str = "world_x_m,world_y_m,world_z_m,robot_x_m,robot_y_m,robot_z_m";

    #[test]
    fn a_touch_file_reads_into_pairs() {
        let text = format!("{HEADER}\n0.1,0.2,0,1,2,3\n\n -0.1 , 0.0,0.05,4,5,6\n");
        let pairs = parse_touch_csv(&text, "t.csv").unwrap();
        assert_eq!(pairs.len(), 2);
        assert_eq!(pairs[1].point_in_world_m, [-0.1, 0.0, 0.05]);
        assert_eq!(pairs[1].point_in_robot_m, [4.0, 5.0, 6.0]);
        assert_eq!(point_lines(&text), vec![2, 4]);
    }

    #[test]
    fn a_bad_touch_file_is_refused_naming_line_and_column() {
        let e = parse_touch_csv("x,y,z\n", "t.csv").unwrap_err().to_string();
        assert!(
            e.starts_with("t.csv line 1: the header must be exactly world_x_m,"),
            "{e}"
        );
        let e = parse_touch_csv(&format!("{HEADER}\n1,2,3,4,5\n"), "t.csv")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("t.csv line 2: must have 6"), "{e}");
        let e = parse_touch_csv(&format!("{HEADER}\n1,2,3,4,5,6\n1,2,3,4,five,6\n"), "t.csv")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("t.csv line 3, column robot_y_m: must be a finite number"),
            "{e}"
        );
        let e = parse_touch_csv(&format!("{HEADER}\nNaN,2,3,4,5,6\n"), "t.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("column world_x_m"), "{e}");
        let e = parse_touch_csv("", "t.csv").unwrap_err().to_string();
        assert!(e.contains("empty"), "{e}");
    }
}
