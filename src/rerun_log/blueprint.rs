//! The viewer layout sent with every recording and live stream, and a user's own (`.rbl`).
//!
//! The default: a large 3D view of the world (table, camera frustum, objects with their
//! trajectories) on the left; on the right the camera image with its boxes and the marker or tag,
//! **one** time-series view with every track's depth (and its σ band), and a text log of events
//! (desk → air, track lost, calibration changed).

use super::sdk as rerun;
use std::path::Path;

use rerun::blueprint::components::PanelState;
use rerun::blueprint::{
    Blueprint, BlueprintPanel, Horizontal, SelectionPanel, Spatial2DView, Spatial3DView,
    TextLogView, TimeSeriesView, Vertical,
};

use crate::rerun_log::RerunError;

/// The entity of the event log.
pub const EVENTS_ENTITY: &str = "events";
/// The root of the depth plots.
pub const PLOTS_ENTITY: &str = "plots";

/// The layout deskrange sends unless the user gives their own.
pub fn default_blueprint() -> Blueprint {
    let world = Spatial3DView::new("World (table frame)")
        .with_origin("/world")
        .with_contents(["/world/**"]);
    let image = Spatial2DView::new("Camera image")
        .with_origin("/world/camera/image")
        .with_contents(["/world/camera/image/**"]);
    let depth = TimeSeriesView::new("Depth of each track (m)")
        .with_origin(format!("/{PLOTS_ENTITY}"))
        .with_contents([format!("/{PLOTS_ENTITY}/**")]);
    let events = TextLogView::new("Events")
        .with_origin(format!("/{EVENTS_ENTITY}"))
        .with_contents([format!("/{EVENTS_ENTITY}/**")]);
    let right =
        Vertical::new([image.into(), depth.into(), events.into()]).with_row_shares([3.0, 2.0, 1.0]);
    // The side panels start collapsed: the views get the window (the time panel stays, to scrub).
    Blueprint::new(Horizontal::new([world.into(), right.into()]).with_column_shares([3.0, 2.0]))
        .with_auto_layout(false)
        .with_auto_views(false)
        .with_blueprint_panel(BlueprintPanel::from_state(PanelState::Collapsed))
        .with_selection_panel(SelectionPanel::from_state(PanelState::Collapsed))
}

/// A user's layout, saved from the viewer (*Save blueprint*, `.rbl`): its messages, to be sent
/// on a recording with [`send_blueprint_file`].
///
/// # Errors
/// The file cannot be read, is not an `.rbl`/`.rrd` stream, or holds no blueprint.
pub fn read_blueprint_file(path: &Path) -> Result<Vec<rerun::log::LogMsg>, RerunError> {
    use rerun::external::re_log_types::StoreKind;
    let file = std::fs::File::open(path).map_err(|source| RerunError::Blueprint {
        path: path.to_path_buf(),
        reason: source.to_string(),
    })?;
    let decoder = re_log_encoding::DecoderApp::decode_eager(std::io::BufReader::new(file))
        .map_err(|e| RerunError::Blueprint {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
    let mut msgs = Vec::new();
    for msg in decoder {
        let msg = msg.map_err(|e| RerunError::Blueprint {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        if msg.store_id().kind() == StoreKind::Blueprint {
            msgs.push(msg);
        }
    }
    if msgs.is_empty() {
        return Err(RerunError::Blueprint {
            path: path.to_path_buf(),
            reason: "it holds no blueprint (save one from the viewer: Blueprint ▸ Save)".to_owned(),
        });
    }
    Ok(msgs)
}

/// Send a user's layout (read by [`read_blueprint_file`]) and make it the active one.
pub fn send_blueprint_file(rec: &rerun::RecordingStream, msgs: Vec<rerun::log::LogMsg>) {
    let Some(first) = msgs.first() else {
        return;
    };
    let blueprint_id = first.store_id().clone();
    rec.send_blueprint(
        msgs,
        rerun::external::re_log_types::BlueprintActivationCommand {
            blueprint_id,
            make_active: true,
            make_default: true,
        },
    );
}
