//! The integration tests' shared plumbing: the repository's root and the demo's files, a command
//! that must succeed, and JSON Lines files read back.
#![allow(dead_code, clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The repository's root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A file of the demo (`assets/demo/<name>`), as a path string for a command line.
pub fn demo(name: &str) -> String {
    root().join("assets/demo").join(name).display().to_string()
}

/// Run `cmd`; it must succeed (its stderr is the failure message). Its output.
pub fn run_ok(cmd: &mut Command) -> Output {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// A running command whose standard error is collected on a thread: the text after `prefix` of
/// the first line that starts with it comes on the channel (e.g. the address `serving results
/// on tcp://` names), and the thread returns the whole of it when the command ends.
pub struct Announcing {
    /// The command.
    pub child: std::process::Child,
    /// The announced text.
    pub announced: std::sync::mpsc::Receiver<String>,
    /// Its standard error, whole, once it ends.
    pub stderr: std::thread::JoinHandle<String>,
}

/// Start `cmd`, watching its standard error for `prefix` ([`Announcing`]).
pub fn spawn_announcing(cmd: &mut Command, prefix: &'static str) -> Announcing {
    use std::io::BufRead as _;
    let mut child = cmd.stderr(std::process::Stdio::piped()).spawn().unwrap();
    let stderr = child.stderr.take().unwrap();
    let (tx, announced) = std::sync::mpsc::channel();
    let stderr = std::thread::spawn(move || {
        let mut all = String::new();
        for line in std::io::BufReader::new(stderr)
            .lines()
            .map_while(Result::ok)
        {
            if let Some(a) = line.strip_prefix(prefix) {
                let _ = tx.send(a.to_owned());
            }
            all.push_str(&line);
            all.push('\n');
        }
        all
    });
    Announcing {
        child,
        announced,
        stderr,
    }
}

/// Every line of the JSON Lines file at `path`, parsed.
pub fn read_jsonl<T: serde::de::DeserializeOwned>(path: &Path) -> Vec<T> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// A Zenoh router on a free loopback port, as `rmw_zenohd` is (no multicast scouting), and its
/// endpoint.
pub fn zenoh_router() -> (zenoh::Session, String) {
    use zenoh::Wait as _;
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"router\"").unwrap();
    c.insert_json5("listen/endpoints", &format!("[\"{endpoint}\"]"))
        .unwrap();
    c.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    (zenoh::open(c).wait().unwrap(), endpoint)
}

/// A fused row's `covariance_world_m2` (nine numbers, row-major) as a matrix.
pub fn covariance_of(row: &serde_json::Value) -> nalgebra::Matrix3<f64> {
    let c: Vec<f64> = row["covariance_world_m2"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    nalgebra::Matrix3::from_row_slice(&c)
}

/// A cell's publisher on the router at `endpoint` (node `deskrange_<cell>`) and its
/// `/<cell>/<topic>` Detection3DArray topics, as `deskrange live --cell <cell>` declares them.
pub fn cell_publisher(
    endpoint: &str,
    cell: &str,
    topics: &[&str],
) -> (
    deskrange::sinks::zenoh_pub::ZenohPublisher,
    Vec<deskrange::sinks::zenoh_pub::TopicHandle>,
) {
    use deskrange::sinks::type_hash::DETECTION_3D_ARRAY;
    use deskrange::sinks::zenoh_pub::{ZenohConfig, ZenohPublisher};
    let mut p = ZenohPublisher::open(ZenohConfig::new(
        &format!("deskrange_{cell}"),
        vec![endpoint.to_owned()],
    ))
    .unwrap();
    let handles = topics
        .iter()
        .map(|topic| {
            p.declare(
                &format!("/{cell}/{topic}"),
                DETECTION_3D_ARRAY.dds_type_name,
                DETECTION_3D_ARRAY.type_hash,
            )
            .unwrap()
        })
        .collect();
    (p, handles)
}
