//! The viewer layout sent with every recording and live stream, and a user's own (`.rbl`).
//!
//! The default: a large 3D view of the world (table, camera frustum, objects with their
//! trajectories) on the left; on the right the camera image with its boxes and the marker or tag,
//! **one** time-series view with every track's depth (and its σ band), and a text log of events
//! (desk → air, track lost, calibration changed). The depth plot's legend is off: with a ±2σ
//! band per track it listed three series per track and covered the plot; the series carry their
//! names (`#3`, `#3 +2σ`) for hovering, and the view's selection panel turns the legend back on.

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

/// `deskrange fuse --rerun`'s layout for `cells`: the one 3D world (every cell's camera frustum,
/// its objects and the fused ones) on the left; on the right each cell's camera image with every
/// object projected into it (the cell's own, the other cells' and the fused ones, each in its
/// colour).
pub fn fused_blueprint(cells: &[String]) -> Blueprint {
    let world = Spatial3DView::new("World (every camera, fused)")
        .with_origin("/world")
        .with_contents(["/world/**"]);
    let images: Vec<rerun::blueprint::ContainerLike> = cells
        .iter()
        .map(|cell| {
            Spatial2DView::new(format!("Camera {cell}"))
                .with_origin(format!("/world/cells/{cell}/camera"))
                .with_contents(["/world/**"])
                .into()
        })
        .collect();
    let root: rerun::blueprint::ContainerLike = if images.is_empty() {
        world.into()
    } else {
        Horizontal::new([world.into(), Vertical::new(images).into()])
            .with_column_shares([3.0, 2.0])
            .into()
    };
    Blueprint::new(root)
        .with_auto_layout(false)
        .with_auto_views(false)
        .with_blueprint_panel(BlueprintPanel::from_state(PanelState::Collapsed))
        .with_selection_panel(SelectionPanel::from_state(PanelState::Collapsed))
}

/// The default layout as the messages of one blueprint store: [`default_blueprint`] and the
/// depth plot's legend, hidden (in its top-left corner when turned on).
///
/// The Rust SDK (0.36.3) has no setter for a time-series view's properties (Python's
/// `plot_legend=`), so the property is logged into the same blueprint store at the path the
/// viewer reads it from, `view/<id>/PlotLegend`, the view's id read back from the blueprint's own
/// messages.
///
/// # Errors
/// The SDK could not record into memory.
pub fn default_layout() -> Result<Vec<rerun::log::LogMsg>, RerunError> {
    use re_sdk_types::blueprint::archetypes::PlotLegend;
    use rerun::blueprint::components::{Corner2D, ViewClass};
    use rerun::external::re_log_types::StoreKind;
    use rerun::log::{Chunk, LogMsg};
    let recording = |error| RerunError::Recording { error };
    let (scratch, storage) = rerun::RecordingStreamBuilder::new(super::APPLICATION_ID)
        .memory()
        .map_err(recording)?;
    default_blueprint()
        .send(
            &scratch,
            rerun::blueprint::BlueprintActivation {
                make_active: true,
                make_default: true,
            },
        )
        .map_err(recording)?;
    scratch
        .flush_blocking()
        .map_err(|error| RerunError::Flush { error })?;
    let mut msgs: Vec<LogMsg> = storage
        .take()
        .into_iter()
        .filter(|m| {
            m.store_id().kind() == StoreKind::Blueprint
                && !matches!(m, LogMsg::BlueprintActivationCommand(_))
        })
        .collect();
    let Some(blueprint_id) = msgs.first().map(|m| m.store_id().clone()) else {
        return Ok(msgs);
    };
    let time_series_views: Vec<_> = msgs
        .iter()
        .filter_map(|m| match m {
            LogMsg::ArrowMsg(_, arrow) => Chunk::from_arrow_msg(arrow).ok(),
            _ => None,
        })
        .filter(|chunk| {
            chunk
                .iter_component::<ViewClass>("ViewBlueprint:class_identifier".into())
                .any(|batch| batch.iter().any(|c| c.0.as_str() == "TimeSeries"))
        })
        .map(|chunk| chunk.entity_path().clone())
        .collect();
    let (properties, storage) = rerun::RecordingStreamBuilder::new(super::APPLICATION_ID)
        .recording_id(blueprint_id.recording_id().clone())
        .blueprint()
        .memory()
        .map_err(recording)?;
    properties.set_time_sequence("blueprint", 0);
    for view in time_series_views {
        properties
            .log(
                format!("{view}/PlotLegend"),
                &PlotLegend::new()
                    .with_corner(Corner2D::LeftTop)
                    .with_visible(false),
            )
            .map_err(recording)?;
    }
    properties
        .flush_blocking()
        .map_err(|error| RerunError::Flush { error })?;
    msgs.extend(
        storage
            .take()
            .into_iter()
            .filter(|m| m.store_id() == &blueprint_id && matches!(m, LogMsg::ArrowMsg(..))),
    );
    Ok(msgs)
}

/// A user's layout, saved from the viewer (*Save blueprint*, `.rbl`): its messages, to be sent
/// on a recording with `send_layout`.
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

/// Send a layout ([`default_layout`], or a user's read by [`read_blueprint_file`]) and make it
/// the active and default one.
pub fn send_layout(rec: &rerun::RecordingStream, msgs: Vec<rerun::log::LogMsg>) {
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
