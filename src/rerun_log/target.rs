//! Where a Rerun log goes: `--rerun spawn | connect[=URL] | save=PATH.rrd`.

use std::path::PathBuf;
use std::str::FromStr;

/// Where the log goes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RerunTarget {
    /// Start the `rerun` viewer (from `pip install rerun-sdk==0.36.3`) and stream to it.
    Spawn,
    /// Stream to a running viewer, e.g. `rerun+http://127.0.0.1:9876/proxy`.
    Connect(String),
    /// Write an `.rrd` file (open it with `rerun file.rrd`).
    Save(PathBuf),
}

/// The default viewer address.
pub const DEFAULT_URL: &str = "rerun+http://127.0.0.1:9876/proxy";

impl FromStr for RerunTarget {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (kind, value) = match s.split_once('=') {
            Some((k, v)) => (k, Some(v)),
            None => (s, None),
        };
        match (kind, value) {
            ("spawn", None) => Ok(Self::Spawn),
            ("connect", None) => Ok(Self::Connect(DEFAULT_URL.to_owned())),
            ("connect", Some(url)) if !url.trim().is_empty() => {
                Ok(Self::Connect(url.trim().to_owned()))
            }
            ("save", Some(path)) if !path.trim().is_empty() => {
                Ok(Self::Save(PathBuf::from(path.trim())))
            }
            _ => Err(format!(
                "rerun destination {s:?}: expected spawn, connect, connect=URL or save=PATH.rrd"
            )),
        }
    }
}

impl std::fmt::Display for RerunTarget {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Spawn => write!(f, "spawn"),
            Self::Connect(url) => write!(f, "connect={url}"),
            Self::Save(p) => write!(f, "save={}", p.display()),
        }
    }
}
