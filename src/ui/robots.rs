//! The app's robot outputs (side panel, *Robot outputs*): the frames the app shows, solved, go to
//! an MCAP recording (*Record MCAP*), to the JSON-lines TCP server robots connect to, to the
//! Foxglove app over WebSocket, and to ROS 2 over Zenoh: the same sinks as `deskrange live --mcap /
//! --serve-tcp / --foxglove / --zenoh`. A worker thread
//! opens and feeds them through a bounded queue, so the UI never waits for a disk, a socket or a
//! router; a frame that finds the queue full is dropped and counted.
//!
//! What goes out is what the app shows: each frame once (live: the newest frame each time the
//! UI draws; `deskrange live` sends every frame), with the calibration in force when the outputs
//! were started (restart them after re-calibrating).

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

use egui::Ui;
use serde::{Deserialize, Serialize};

use super::locked;
use crate::pipeline::{FrameOut, Sinks};
use crate::sinks::ros2::CellGeometry;
use crate::source::Frame;
use crate::ui::{App, Level};

/// Frames waiting for the outputs before new ones are dropped.
pub const QUEUE_FRAMES: usize = 16;

/// The outputs the form asks for (persisted).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct RobotForm {
    /// The cell's name: topics `/<cell>/…`.
    pub cell: String,
    /// Record an MCAP file.
    pub mcap: bool,
    /// Its path.
    pub mcap_path: String,
    /// With the frames as `CompressedImage`.
    pub mcap_images: bool,
    /// Serve JSON lines over TCP.
    pub tcp: bool,
    /// On this address (port 0 picks one).
    pub tcp_address: String,
    /// Publish ROS 2 topics over Zenoh.
    pub zenoh: bool,
    /// The router to join (`tcp/HOST:PORT`); empty: peer mode with multicast scouting.
    pub zenoh_connect: String,
    /// zenoh-bridge-ros2dds's keys instead of rmw_zenoh's (a robot on DDS behind the bridge).
    pub zenoh_bridge: bool,
    /// Zenoh's own JSON5 configuration file (TLS, mutual TLS, user/password), as `live
    /// --zenoh-config` takes it; empty: none.
    pub zenoh_config: String,
    /// Also the frames, as `/<cell>/image_raw/compressed` (JPEG, while someone subscribes).
    pub zenoh_images: bool,
    /// The other cells the fused view shows (`a, b`).
    pub fused_cells: String,
    /// Serve the Foxglove app over WebSocket.
    pub foxglove: bool,
    /// On this address.
    pub foxglove_address: String,
}

impl Default for RobotForm {
    fn default() -> Self {
        Self {
            cell: "deskrange".to_owned(),
            mcap: true,
            mcap_path: "deskrange.mcap".to_owned(),
            mcap_images: false,
            tcp: false,
            tcp_address: "127.0.0.1:7000".to_owned(),
            zenoh: false,
            zenoh_connect: String::new(),
            zenoh_bridge: false,
            zenoh_config: String::new(),
            zenoh_images: false,
            fused_cells: String::new(),
            foxglove: false,
            foxglove_address: crate::sinks::foxglove_sink::DEFAULT_ADDRESS.to_owned(),
        }
    }
}

/// The Zenoh output the form asks for.
#[derive(Debug, Clone)]
struct ZenohPlan {
    connect: Vec<String>,
    bridge: bool,
    config: Option<PathBuf>,
    images: bool,
}

/// What the form's outputs are, checked: the worker opens them.
#[derive(Debug, Clone)]
struct Plan {
    cell: String,
    mcap: Option<(PathBuf, bool)>,
    tcp: Option<SocketAddr>,
    zenoh: Option<ZenohPlan>,
    foxglove: Option<SocketAddr>,
}

impl RobotForm {
    /// The Zenoh routers typed (`tcp/HOST:7447`, comma- or space-separated; none: peer mode).
    pub fn zenoh_endpoints(&self) -> Vec<String> {
        self.zenoh_connect
            .split([',', ' '])
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(str::to_owned)
            .collect()
    }

    /// The outputs, or what is wrong with the form (the field named).
    fn plan(&self) -> Result<Plan, String> {
        let cell = self.cell.trim();
        if cell.is_empty() || !cell.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(format!(
                "cell: \"{cell}\" is not a ROS name (letters, digits and _)"
            ));
        }
        let mcap = if self.mcap {
            let p = self.mcap_path.trim();
            if p.is_empty() {
                return Err("MCAP file: give a path".to_owned());
            }
            Some((PathBuf::from(p), self.mcap_images))
        } else {
            None
        };
        let tcp = if self.tcp {
            Some(
                self.tcp_address
                    .trim()
                    .parse::<SocketAddr>()
                    .map_err(|e| format!("TCP address \"{}\": {e}", self.tcp_address.trim()))?,
            )
        } else {
            None
        };
        let config = match self.zenoh_config.trim() {
            "" => None,
            p if self.zenoh && !std::path::Path::new(p).is_file() => {
                return Err(format!("Zenoh config file: \"{p}\" is not a file"));
            }
            p => Some(PathBuf::from(p)),
        };
        let zenoh = self.zenoh.then(|| ZenohPlan {
            connect: self.zenoh_endpoints(),
            bridge: self.zenoh_bridge,
            config,
            images: self.zenoh_images,
        });
        let foxglove = if self.foxglove {
            Some(
                self.foxglove_address
                    .trim()
                    .parse::<SocketAddr>()
                    .map_err(|e| {
                        format!("Foxglove address \"{}\": {e}", self.foxglove_address.trim())
                    })?,
            )
        } else {
            None
        };
        if mcap.is_none() && tcp.is_none() && zenoh.is_none() && foxglove.is_none() {
            return Err("choose at least one output".to_owned());
        }
        Ok(Plan {
            cell: cell.to_owned(),
            mcap,
            tcp,
            zenoh,
            foxglove,
        })
    }
}

/// What the worker reports.
#[derive(Debug, Default)]
struct Shared {
    /// Frames the outputs took.
    sent: AtomicU64,
    /// Frames dropped because the queue was full.
    dropped: AtomicU64,
    /// The outputs once open (with the TCP server's bound address).
    opened: Mutex<Option<Vec<String>>>,
    /// The first error; the outputs stop at it.
    error: Mutex<Option<String>>,
}

type Item = (FrameOut, Option<Arc<Frame>>);

/// Running robot outputs.
pub struct RobotRun {
    tx: Option<SyncSender<Item>>,
    handle: Option<JoinHandle<Vec<String>>>,
    shared: Arc<Shared>,
    /// The frame last sent (index, live sequence).
    pub(super) sent_key: Option<(usize, Option<u64>)>,
}

impl std::fmt::Debug for RobotRun {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RobotRun")
            .field("sent", &self.shared.sent.load(Ordering::Relaxed))
            .finish_non_exhaustive()
    }
}

fn open_sinks(
    plan: &Plan,
    geometry: Option<&CellGeometry>,
) -> anyhow::Result<(Sinks, Vec<String>)> {
    let mut sinks = Sinks::default();
    let mut names = Vec::new();
    if let Some((path, images)) = &plan.mcap {
        let sink =
            crate::sinks::McapSink::create(path, &plan.cell, geometry.cloned(), true, *images)?;
        names.push(format!("MCAP {}", path.display()));
        sinks.push(Box::new(sink));
    }
    if let Some(addr) = plan.tcp {
        let output = crate::live::robot::ResultOutput::tcp(addr)?;
        if let crate::live::robot::ResultOutput::Tcp { address, .. } = &output {
            names.push(format!("JSON lines on tcp://{address}"));
        }
        let frame_id = crate::sinks::ros2::frame_id_of(geometry);
        sinks.push(Box::new(
            crate::sinks::RobotSink::new(vec![output]).with_frame_id(frame_id),
        ));
    }
    if let Some(z) = &plan.zenoh {
        let mut config = crate::sinks::zenoh_pub::ZenohConfig::new(
            &crate::sinks::zenoh_sink::default_node_name(&plan.cell),
            z.connect.clone(),
        );
        if z.bridge {
            config.keys = crate::sinks::rmw_zenoh::KeyScheme::Ros2Dds;
        }
        config.config_file.clone_from(&z.config);
        let mut sink = crate::sinks::ZenohSink::open(config, &plan.cell, geometry.cloned())?;
        if z.images {
            sink = sink.with_images()?;
        }
        let keys = if z.bridge {
            ", zenoh-bridge-ros2dds keys"
        } else {
            ""
        };
        names.push(if z.connect.is_empty() {
            format!("ROS 2 over Zenoh (peer mode{keys})")
        } else {
            format!("ROS 2 over Zenoh (router {}{keys})", z.connect.join(", "))
        });
        sinks.push(Box::new(sink));
    }
    if let Some(addr) = plan.foxglove {
        let sink = crate::sinks::FoxgloveSink::start(addr, &plan.cell, geometry.cloned())?;
        names.push(format!("Foxglove on ws://{}", sink.address()));
        sinks.push(Box::new(sink));
    }
    Ok((sinks, names))
}

fn set_error(shared: &Shared, e: String) {
    locked(&shared.error).get_or_insert(e);
}

/// The worker: open, feed until the queue closes or an output fails, finish; the summary lines.
fn work(
    plan: &Plan,
    geometry: Option<&CellGeometry>,
    rx: &Receiver<Item>,
    shared: &Shared,
) -> Vec<String> {
    let (mut sinks, names) = match open_sinks(plan, geometry) {
        Ok(s) => s,
        Err(e) => {
            set_error(shared, format!("{e:#}"));
            return Vec::new();
        }
    };
    *locked(&shared.opened) = Some(names);
    for (out, image) in rx {
        if let Err(e) = sinks.frame(&out, image.as_ref()) {
            set_error(shared, crate::error_chain::ErrorChain(&e).to_string());
            break;
        }
        shared.sent.fetch_add(1, Ordering::Relaxed);
    }
    match sinks.finish() {
        Ok(lines) => lines,
        Err(e) => {
            set_error(shared, crate::error_chain::ErrorChain(&e).to_string());
            Vec::new()
        }
    }
}

impl RobotRun {
    /// Start the outputs the form asks for; `geometry` from the profile in force (none: the
    /// boxes go out without positions).
    ///
    /// # Errors
    /// What is wrong with the form, or a thread that cannot be started.
    pub fn start(form: &RobotForm, geometry: Option<CellGeometry>) -> Result<Self, String> {
        let plan = form.plan()?;
        let (tx, rx) = sync_channel::<Item>(QUEUE_FRAMES);
        let shared = Arc::new(Shared::default());
        let worker_shared = Arc::clone(&shared);
        let handle = std::thread::Builder::new()
            .name("deskrange-robot-outputs".to_owned())
            .spawn(move || work(&plan, geometry.as_ref(), &rx, &worker_shared))
            .map_err(|e| format!("cannot start the outputs' thread: {e}"))?;
        Ok(Self {
            tx: Some(tx),
            handle: Some(handle),
            shared,
            sent_key: None,
        })
    }

    /// Hand a frame to the outputs without waiting: `false` (and counted) when the queue is full.
    pub fn send(&self, out: FrameOut, image: Option<Arc<Frame>>) -> bool {
        let Some(tx) = &self.tx else {
            return false;
        };
        match tx.try_send((out, image)) {
            Ok(()) => true,
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                self.shared.dropped.fetch_add(1, Ordering::Relaxed);
                false
            }
        }
    }

    /// Close the queue: the worker sends what is queued, then finishes the outputs.
    pub fn stop(&mut self) {
        self.tx = None;
    }

    /// Whether [`RobotRun::stop`] was called.
    pub fn is_stopping(&self) -> bool {
        self.tx.is_none()
    }

    /// Once stopped and the worker is done: its summary lines and its error.
    pub fn finished(&mut self) -> Option<(Vec<String>, Option<String>)> {
        if !self.is_stopping() || !self.handle.as_ref().is_some_and(JoinHandle::is_finished) {
            return None;
        }
        let lines = self
            .handle
            .take()?
            .join()
            .unwrap_or_else(|_| vec!["the robot outputs' thread panicked".to_owned()]);
        Some((lines, self.error()))
    }

    /// The outputs once open (with the TCP server's bound address).
    pub fn opened(&self) -> Option<Vec<String>> {
        locked(&self.shared.opened).clone()
    }

    /// The first error, if any.
    pub fn error(&self) -> Option<String> {
        locked(&self.shared.error).clone()
    }

    /// Frames taken by the outputs, and frames dropped at the full queue.
    pub fn counts(&self) -> (u64, u64) {
        (
            self.shared.sent.load(Ordering::Relaxed),
            self.shared.dropped.load(Ordering::Relaxed),
        )
    }
}

impl Drop for RobotRun {
    /// The app closing: what is queued goes out and the recording is finished before it exits.
    fn drop(&mut self) {
        self.tx = None;
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

impl App {
    /// Start the outputs of the *Robot outputs* form.
    pub fn start_robots(&mut self) {
        if self.work.robots.is_some() {
            return;
        }
        let geometry = self
            .work
            .eval
            .calibration
            .as_ref()
            .ok()
            .map(CellGeometry::from_calibration);
        match RobotRun::start(&self.state.robots, geometry) {
            Ok(run) => self.work.robots = Some(run),
            Err(e) => self.message(Level::Error, format!("robot outputs: {e}")),
        }
    }

    /// Stop them: what is queued goes out, then the files are finished (off the UI thread).
    pub fn stop_robots(&mut self) {
        if let Some(run) = &mut self.work.robots {
            run.stop();
        }
    }

    /// Each frame: send the frame on screen once, and collect stopped outputs' summaries.
    pub(super) fn feed_robots(&mut self) {
        let key = self.shown_key();
        let due = self
            .work
            .robots
            .as_ref()
            .is_some_and(|r| !r.is_stopping() && key.is_some() && r.sent_key != key);
        if due
            && let Some((out, image)) = self.shown_frame_out()
            && let Some(run) = &mut self.work.robots
        {
            run.send(out, image);
            run.sent_key = key;
        }
        let done = self.work.robots.as_mut().and_then(RobotRun::finished);
        if let Some((lines, error)) = done {
            self.work.robots = None;
            for l in lines {
                self.message(Level::Info, format!("robot outputs: {l}"));
            }
            if let Some(e) = error {
                self.message(Level::Error, format!("robot outputs: {e}"));
            }
        }
    }
}

/// The *Robot outputs* section.
pub fn robots_section_ui(ui: &mut Ui, app: &mut App) {
    egui::CollapsingHeader::new("Robot outputs").show(ui, |ui| {
        let running = app.work.robots.is_some();
        ui.add_enabled_ui(!running, |ui| {
            let f = &mut app.state.robots;
            ui.horizontal(|ui| {
                ui.label("Cell");
                ui.add(egui::TextEdit::singleline(&mut f.cell).desired_width(120.0));
            });
            ui.checkbox(&mut f.mcap, "Record MCAP (ROS 2 messages)");
            ui.horizontal(|ui| {
                ui.add(
                    egui::TextEdit::singleline(&mut f.mcap_path)
                        .hint_text("run.mcap")
                        .desired_width(180.0),
                );
                ui.checkbox(&mut f.mcap_images, "with images");
            });
            ui.checkbox(&mut f.tcp, "JSON lines over TCP");
            ui.add(
                egui::TextEdit::singleline(&mut f.tcp_address)
                    .hint_text("127.0.0.1:7000")
                    .desired_width(180.0),
            );
            ui.checkbox(&mut f.foxglove, "Foxglove (WebSocket)");
            ui.add(
                egui::TextEdit::singleline(&mut f.foxglove_address)
                    .hint_text("127.0.0.1:8765")
                    .desired_width(180.0),
            );
            ui.checkbox(&mut f.zenoh, "ROS 2 over Zenoh (rmw_zenoh)");
            ui.add(
                egui::TextEdit::singleline(&mut f.zenoh_connect)
                    .hint_text("router tcp/HOST:7447, or empty: peer")
                    .desired_width(220.0),
            );
            ui.checkbox(
                &mut f.zenoh_bridge,
                "zenoh-bridge-ros2dds keys (ROS 2 on DDS)",
            );
            ui.checkbox(&mut f.zenoh_images, "with images")
                .on_hover_text(
                    "Each frame as /<cell>/image_raw/compressed (JPEG), encoded only while \
                     someone subscribes (rqt_image_view, another cell's fused view in Rerun)",
                );
            ui.add(
                egui::TextEdit::singleline(&mut f.zenoh_config)
                    .hint_text("Zenoh config file (TLS, mTLS, user/password), or empty")
                    .desired_width(220.0),
            )
            .on_hover_text(
                "Zenoh's own JSON5 configuration, the file zenohd and rmw_zenoh read \
                 (ZENOH_SESSION_CONFIG_URI): certificates, authentication, endpoints",
            );
        });
        let stopping = app.work.robots.as_ref().is_some_and(RobotRun::is_stopping);
        if !running {
            if ui.button("Start outputs").clicked() {
                app.start_robots();
            }
        } else if !stopping && ui.button("Stop outputs").clicked() {
            app.stop_robots();
        }
        if let Some(run) = &app.work.robots {
            let (sent, dropped) = run.counts();
            match run.opened() {
                Some(names) => {
                    for n in names {
                        ui.monospace(n);
                    }
                }
                None => {
                    ui.label("opening…");
                }
            }
            ui.monospace(format!(
                "{sent} frames sent, {dropped} dropped (queue full){}",
                if stopping { "; finishing…" } else { "" }
            ));
            if let Some(e) = run.error() {
                ui.colored_label(super::theme::RED, e);
            }
        }
        super::fused_view::fused_view_ui(ui, app);
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_form_is_checked_by_field() {
        let ok = RobotForm::default().plan();
        assert!(ok.is_ok(), "{ok:?}");
        let bad = |f: RobotForm, what: &str| {
            let e = f.plan().err().unwrap_or_default();
            assert!(e.contains(what), "{e}");
        };
        bad(
            RobotForm {
                cell: "bench a".to_owned(),
                ..RobotForm::default()
            },
            "cell",
        );
        bad(
            RobotForm {
                mcap_path: " ".to_owned(),
                ..RobotForm::default()
            },
            "MCAP file",
        );
        bad(
            RobotForm {
                tcp: true,
                tcp_address: "localhost".to_owned(),
                ..RobotForm::default()
            },
            "TCP address",
        );
        bad(
            RobotForm {
                mcap: false,
                ..RobotForm::default()
            },
            "at least one",
        );
        let zenoh = RobotForm {
            zenoh: true,
            zenoh_connect: "tcp/10.0.0.2:7447, tcp/10.0.0.3:7447".to_owned(),
            ..RobotForm::default()
        }
        .plan();
        let z = zenoh.unwrap().zenoh.unwrap();
        assert_eq!(
            z.connect,
            [
                "tcp/10.0.0.2:7447".to_owned(),
                "tcp/10.0.0.3:7447".to_owned()
            ]
        );
        assert!(!z.bridge && z.config.is_none() && !z.images);
        bad(
            RobotForm {
                zenoh: true,
                zenoh_config: "/no/such/zenoh.json5".to_owned(),
                ..RobotForm::default()
            },
            "Zenoh config file",
        );
        let with_file = RobotForm {
            zenoh: true,
            zenoh_config: concat!(env!("CARGO_MANIFEST_DIR"), "/Cargo.toml").to_owned(),
            ..RobotForm::default()
        }
        .plan()
        .unwrap();
        assert!(with_file.zenoh.unwrap().config.is_some());
    }
}
