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

/// Every line of the JSON Lines file at `path`, parsed.
pub fn read_jsonl<T: serde::de::DeserializeOwned>(path: &Path) -> Vec<T> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}
