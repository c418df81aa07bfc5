//! The *Robot: register it* section: the touch-point registration of `calibrate robot --touch`
//! in the app. The touch table is typed or pasted as the CLI's CSV (`world_x_m,…,robot_z_m`,
//! one touched point a line: e.g. the tag's corners, (±s/2, ±s/2, 0) in a tag-anchored world),
//! *Fit* runs the same rigid fit and lists each point's residual with the largest marked, and
//! *Apply* writes `[robot]` into the profile (its frame name as typed), after which every output
//! is in the robot's base frame. *Gripper tag* is `calibrate robot --gripper-tag` in the app: the
//! images and poses file (or a ROS 2 recording with `/tf`) and the tag's size, solved on a worker
//! thread by the CLI's own [`crate::cli::calibrate_gripper::solve`], each view's residual listed,
//! *Apply* as for the touch points.

use egui::Ui;

use crate::cli::calibrate_gripper::{BagSource, GripperInputs, GripperSolve, ViewSource};
use crate::solver::profile::{DEFAULT_ROBOT_FRAME, RobotSection};
use crate::solver::robot::{RobotFit, fit_robot_from_world};

/// The section's state.
#[derive(Debug, Default)]
pub struct RobotRegister {
    /// The touch table as typed or pasted (the CLI's CSV).
    pub csv: String,
    /// The frame name to write (empty: the profile's, else `base_link`).
    pub frame: String,
    /// The last fit, or why there is none.
    pub fit: Option<Result<RobotFit, String>>,
    /// The gripper-tag form.
    pub gripper: GripperForm,
    /// The gripper-tag solve running on its thread.
    pub gripper_job: Option<std::thread::JoinHandle<Result<GripperSolve, String>>>,
    /// The last gripper-tag solve, or why there is none.
    pub gripper_fit: Option<Result<GripperSolve, String>>,
}

/// The gripper-tag form, as `calibrate robot --gripper-tag` takes it.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct GripperForm {
    /// The images (a glob: `poses/*.png`), with `poses`.
    pub images: String,
    /// The poses file (`image,x_m,y_m,z_m,qx,qy,qz,qw`).
    pub poses: String,
    /// Or a ROS 2 recording (MCAP) with the images and `/tf`.
    pub bag: String,
    /// The gripper's frame in the recording's `/tf` (empty: `tool0`).
    pub gripper_frame: String,
    /// The tag's width (`8cm`, `0.08`).
    pub size: String,
    /// Its id (empty: the one tag that is not the table's).
    pub id: String,
}

impl GripperForm {
    /// What `solve` takes, or the field that is wrong.
    ///
    /// # Errors
    /// No size or a bad one, an id that is not a number, neither images with poses nor a
    /// recording (or both).
    pub fn inputs(&self, robot_frame: &str) -> Result<GripperInputs, String> {
        let size_m = crate::cli::calibrate::parse_positive_length(self.size.trim())
            .map_err(|e| format!("tag size: {e}"))?;
        let id = match self.id.trim() {
            "" => None,
            t => Some(
                t.parse::<u32>()
                    .map_err(|_| format!("tag id: \"{t}\" is not a number"))?,
            ),
        };
        let (images, poses, bag) = (self.images.trim(), self.poses.trim(), self.bag.trim());
        let source = match (images.is_empty(), poses.is_empty(), bag.is_empty()) {
            (false, false, true) => ViewSource::Files {
                images: images.to_owned(),
                poses: poses.into(),
            },
            (true, true, false) => ViewSource::Bag(BagSource {
                bag: bag.into(),
                image_topic: None,
                gripper_frame: Some(self.gripper_frame.trim())
                    .filter(|f| !f.is_empty())
                    .map(str::to_owned),
                robot_frame: Some(robot_frame)
                    .filter(|f| !f.is_empty())
                    .map(str::to_owned),
            }),
            _ => {
                return Err(
                    "gripper tag: give the images and the poses file, or a recording".to_owned(),
                );
            }
        };
        Ok(GripperInputs {
            size_m,
            family: "tag36h11".to_owned(),
            id,
            source,
        })
    }
}

/// The touch-point table's header, as the CLI's (`calibrate robot --touch`).
pub fn touch_header() -> String {
    crate::cli::calibrate_robot::TOUCH_HEADER.join(",")
}

/// Fit `[robot]` to the touch table as typed.
///
/// # Errors
/// The table's first wrong line and column, or why the points fix no rigid transform.
pub fn fit_table(csv: &str) -> Result<RobotFit, String> {
    let pairs = crate::cli::calibrate_robot::parse_touch_csv(csv, "the touch table")
        .map_err(|e| e.to_string())?;
    fit_robot_from_world(&pairs).map_err(|e| format!("the touch table: {e}"))
}

/// The section.
pub fn robot_register_ui(ui: &mut Ui, app: &mut super::App) {
    egui::CollapsingHeader::new("Robot: register it (touch points, gripper tag)").show(ui, |ui| {
        match &app.work.form.passthrough.robot {
            Some(r) => {
                ui.label(format!(
                    "[robot] frame {}: every output is in the robot's base frame{}",
                    r.frame,
                    r.residual_m
                        .map_or_else(String::new, |e| format!(" (fit RMS {:.2} mm)", e * 1e3))
                ));
                if ui.button("Remove [robot]").clicked() {
                    app.work.form.passthrough.robot = None;
                }
            }
            None => {
                ui.label("no [robot]: outputs are in the World frame (the table's)");
            }
        }
        ui.label(format!(
            "touched points, one a line (world point as this profile's World frame gives it, \
             robot point as the robot reports its tool tip), header {}",
            touch_header()
        ));
        let reg = &mut app.work.robot_register;
        ui.add(
            egui::TextEdit::multiline(&mut reg.csv)
                .hint_text(touch_header())
                .desired_rows(6)
                .code_editor(),
        );
        ui.horizontal(|ui| {
            ui.label("robot frame");
            ui.add(
                egui::TextEdit::singleline(&mut reg.frame)
                    .hint_text(DEFAULT_ROBOT_FRAME)
                    .desired_width(100.0),
            );
            if ui.button("Fit").clicked() {
                reg.fit = Some(fit_table(&reg.csv));
            }
        });
        let mut apply = None;
        match &reg.fit {
            Some(Ok(fit)) => {
                for (i, e) in fit.residuals_m.iter().enumerate() {
                    let mark = if i == fit.worst_point {
                        "  (the largest)"
                    } else {
                        ""
                    };
                    ui.label(format!("point {}: {:.3} mm{mark}", i + 1, e * 1e3));
                }
                ui.label(format!(
                    "RMS residual {:.3} mm over {} points",
                    fit.rms_residual_m * 1e3,
                    fit.residuals_m.len()
                ));
                if ui.button("Apply [robot] to the profile").clicked() {
                    apply = Some(fit.clone());
                }
            }
            Some(Err(e)) => {
                ui.colored_label(ui.visuals().error_fg_color, e);
            }
            None => {}
        }
        if let Some(fit) = apply {
            app.apply_robot(&fit.robot_from_world, fit.rms_residual_m);
        }
        gripper_ui(ui, app);
    });
}

/// *Gripper tag*: the form, *Solve* (on a worker thread), each view's residual, *Apply*.
fn gripper_ui(ui: &mut Ui, app: &mut super::App) {
    ui.separator();
    ui.label("Gripper tag (eye-to-hand): a tag on the gripper, 5–20 robot poses");
    let reg = &mut app.work.robot_register;
    let busy = reg.gripper_job.is_some();
    ui.add_enabled_ui(!busy, |ui| {
        let f = &mut reg.gripper;
        for (value, hint) in [
            (&mut f.images, "images: poses/*.png"),
            (&mut f.poses, "poses file: poses.csv"),
            (&mut f.bag, "or a ROS 2 recording: run.mcap"),
            (&mut f.gripper_frame, "its gripper frame: tool0"),
            (&mut f.size, "tag size: 8cm"),
            (&mut f.id, "tag id (empty: the one not on the table)"),
        ] {
            ui.add(
                egui::TextEdit::singleline(value)
                    .hint_text(hint)
                    .desired_width(220.0),
            );
        }
    });
    if busy {
        ui.horizontal(|ui| {
            ui.spinner();
            ui.label("finding the tag in every view…");
        });
        ui.ctx()
            .request_repaint_after(std::time::Duration::from_millis(100));
    } else if ui.button("Solve from the gripper tag").clicked() {
        app.start_gripper_solve();
    }
    app.collect_gripper_solve();
    let mut apply = None;
    match &app.work.robot_register.gripper_fit {
        Some(Ok(solved)) => {
            for n in &solved.notes {
                ui.label(n);
            }
            let fit = &solved.fit;
            for (i, (e, name)) in fit.residuals_px.iter().zip(&solved.views).enumerate() {
                let mark = if i == fit.worst_view {
                    "  (the largest)"
                } else {
                    ""
                };
                ui.label(format!("{name}: {e:.3} px{mark}"));
            }
            ui.label(crate::cli::calibrate_gripper::describe(fit));
            if ui.button("Apply [robot] to the profile").clicked() {
                apply = Some((solved.robot_from_world, fit.residual_m));
            }
        }
        Some(Err(e)) => {
            ui.colored_label(ui.visuals().error_fg_color, e);
        }
        None => {}
    }
    if let Some((robot_from_world, residual_m)) = apply {
        app.apply_robot(&robot_from_world, residual_m);
    }
}

impl super::App {
    /// Write `[robot]` into the profile (the frame as typed, else the profile's, else
    /// `base_link`): every output is then in the robot's base frame.
    pub fn apply_robot(
        &mut self,
        robot_from_world: &crate::solver::transform::RigidTransform,
        residual_m: f64,
    ) {
        let typed = self.work.robot_register.frame.trim();
        let frame = crate::cli::calibrate_robot::robot_frame_name(
            (!typed.is_empty()).then_some(typed),
            self.work.form.passthrough.robot.as_ref(),
        );
        self.work.form.passthrough.robot = Some(RobotSection {
            frame,
            robot_from_world: robot_from_world.to_matrix_row_major().to_vec(),
            residual_m: Some(residual_m),
        });
    }

    /// Start the gripper-tag solve of the form on the profile in force, on a worker thread.
    pub fn start_gripper_solve(&mut self) {
        let reg = &mut self.work.robot_register;
        if reg.gripper_job.is_some() {
            return;
        }
        let inputs = match reg.gripper.inputs(reg.frame.trim()) {
            Ok(i) => i,
            Err(e) => {
                reg.gripper_fit = Some(Err(e));
                return;
            }
        };
        let profile = self.work.eval.profile.clone();
        let job = std::thread::Builder::new()
            .name("deskrange-gripper-tag".to_owned())
            .spawn(move || {
                crate::cli::calibrate_gripper::solve(&profile, &inputs)
                    .map_err(|e| format!("{e:#}"))
            });
        match job {
            Ok(h) => {
                reg.gripper_fit = None;
                reg.gripper_job = Some(h);
            }
            Err(e) => reg.gripper_fit = Some(Err(format!("cannot start the solve: {e}"))),
        }
    }

    /// Take the solve's result once its thread is done.
    pub fn collect_gripper_solve(&mut self) {
        let reg = &mut self.work.robot_register;
        if reg
            .gripper_job
            .as_ref()
            .is_some_and(std::thread::JoinHandle::is_finished)
            && let Some(h) = reg.gripper_job.take()
        {
            reg.gripper_fit = Some(
                h.join()
                    .unwrap_or_else(|_| Err("the gripper-tag solve panicked".to_owned())),
            );
        }
    }
}
