//! What the app persists between runs (eframe storage): overlay toggles, the last files, the
//! detector and live-source forms.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::live;

/// Which overlays are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Overlay {
    /// Detection boxes.
    pub boxes: bool,
    /// Labels with distance ± σ, desk/air, track.
    pub labels: bool,
    /// The contact point (box bottom centre).
    pub contact: bool,
    /// Boxes whose distance failed, with the reason.
    pub errors: bool,
    /// The marker's bottom edge.
    pub marker: bool,
    /// The pixel grid when zoomed in.
    pub grid: bool,
    /// The workspace detector's difference mask and merged fragments.
    #[serde(default)]
    pub mask: bool,
    /// Each track's Kalman-filtered point and predicted motion end (`--smooth`).
    #[serde(default)]
    pub smooth: bool,
    /// The calibrated table plane as a 10 cm grid.
    #[serde(default)]
    pub table_grid: bool,
}

impl Default for Overlay {
    fn default() -> Self {
        Self {
            boxes: true,
            labels: true,
            contact: true,
            errors: true,
            marker: true,
            grid: true,
            mask: false,
            smooth: false,
            table_grid: false,
        }
    }
}

/// What the app persists between runs (eframe storage).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct State {
    /// The profile last opened or saved.
    pub last_profile: Option<PathBuf>,
    /// The session last opened or saved.
    pub last_session: Option<PathBuf>,
    /// Overlay toggles.
    pub overlay: Overlay,
    /// Whether the results table is shown.
    pub show_table: bool,
    /// Where sessions are saved.
    pub sessions_root: PathBuf,
    /// Playback rate, frames per second.
    pub playback_fps: f64,
    /// Detector settings.
    pub detect: crate::detect::DetectSettings,
    /// The live source form: kind, URL / device / path, replay rate, detector on or off.
    pub live_kind: live::LiveKind,
    /// What the live form opens.
    pub live_input: String,
    /// Replay rate, frames per second.
    pub replay_fps: f64,
    /// Camera frame size `WxH` (empty: the camera's).
    pub camera_size: String,
    /// Camera pixel format (empty: the camera's).
    pub camera_format: String,
    /// Whether live frames go through the detector.
    pub live_detect: bool,
    /// Rerun destination (`spawn`, `connect=URL`, `save=PATH`).
    pub rerun_target: String,
    /// How frames go to Rerun.
    pub rerun_images: crate::rerun_log::ImageMode,
    /// The robot outputs' form (MCAP, JSON lines over TCP, ROS 2 over Zenoh).
    pub robots: super::robots::RobotForm,
}

impl Default for State {
    fn default() -> Self {
        Self {
            last_profile: None,
            last_session: None,
            overlay: Overlay::default(),
            show_table: true,
            sessions_root: PathBuf::from("sessions"),
            playback_fps: 30.0,
            detect: crate::detect::DetectSettings::default(),
            live_kind: live::LiveKind::default(),
            live_input: String::new(),
            replay_fps: 30.0,
            camera_size: String::new(),
            camera_format: String::new(),
            live_detect: false,
            rerun_target: "spawn".to_owned(),
            rerun_images: crate::rerun_log::ImageMode::default(),
            robots: super::robots::RobotForm::default(),
        }
    }
}
