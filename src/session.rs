//! Profiles (and, with the app, sessions) on disk. Every write that matters is atomic: a
//! temporary file in the same folder, flushed to disk, then renamed into place, so a crash leaves
//! either the old file or the new one, never half of one.

use std::fs;
use std::io::Write as _;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

use anyhow::{Context as _, Result};

use crate::solver::{Calibration, Profile};

static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Write `bytes` to `path` atomically (temp file + fsync + rename).
///
/// # Errors
/// Any I/O error, naming the path. The original file is untouched then.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let name = path
        .file_name()
        .with_context(|| format!("{} has no file name", path.display()))?;
    let temp = dir.join(format!(
        ".{}.tmp-{}-{}",
        name.to_string_lossy(),
        std::process::id(),
        TEMP_COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let result = (|| -> Result<()> {
        let mut file = fs::File::create(&temp)
            .with_context(|| format!("creating temporary file {}", temp.display()))?;
        file.write_all(bytes)
            .with_context(|| format!("writing {}", temp.display()))?;
        file.sync_all()
            .with_context(|| format!("flushing {}", temp.display()))?;
        fs::rename(&temp, path)
            .with_context(|| format!("renaming {} to {}", temp.display(), path.display()))?;
        Ok(())
    })();
    if result.is_err() {
        let _ = fs::remove_file(&temp);
    } else {
        if let Ok(d) = fs::File::open(dir) {
            // Make the rename itself durable where the platform allows it.
            let _ = d.sync_all();
        }
        remove_stale_temps(dir, &name.to_string_lossy());
    }
    result
}

/// Temporary files of `name` left by processes that died mid-write (`.NAME.tmp-PID-N` whose PID
/// no longer runs; Linux's `/proc` tells): removed. Nothing is removed where that cannot be told.
fn remove_stale_temps(dir: &Path, name: &str) {
    let proc_root = Path::new("/proc");
    if !proc_root.join("self").exists() {
        return;
    }
    let prefix = format!(".{name}.tmp-");
    let Ok(entries) = fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let file = e.file_name().to_string_lossy().into_owned();
        let Some(rest) = file.strip_prefix(&prefix) else {
            continue;
        };
        let Some(pid) = rest.split('-').next().and_then(|p| p.parse::<u32>().ok()) else {
            continue;
        };
        if pid != std::process::id() && !proc_root.join(pid.to_string()).exists() {
            let _ = fs::remove_file(e.path());
        }
    }
}

/// Read a profile's TOML without checking its rules (a half-finished profile in the app).
///
/// # Errors
/// Unreadable file or invalid TOML, naming the path.
pub fn read_profile(path: &Path) -> Result<Profile> {
    let text =
        fs::read_to_string(path).with_context(|| format!("reading profile {}", path.display()))?;
    Profile::from_toml_str(&text).with_context(|| format!("profile {}", path.display()))
}

/// Read and validate a profile.
///
/// # Errors
/// As [`read_profile`], and every broken rule, naming the path and the field.
pub fn load_profile(path: &Path) -> Result<(Profile, Calibration)> {
    let profile = read_profile(path)?;
    let calibration = profile
        .validate()
        .with_context(|| format!("profile {} is refused", path.display()))?;
    Ok((profile, calibration))
}

/// Save a profile atomically as TOML.
///
/// # Errors
/// I/O errors, naming the path.
pub fn save_profile(path: &Path, profile: &Profile) -> Result<()> {
    let text = profile.to_toml_string()?;
    write_atomic(path, text.as_bytes())
}

/// The session schema.
pub const SESSION_SCHEMA: &str = "deskrange/session@1";

/// Saved work: `sessions/<name>/` with `session.toml`, `profile.toml`, `frames.txt` (one frame
/// locator per line), `detections.jsonl` and `results.jsonl`.
#[derive(Debug, Clone, PartialEq)]
pub struct Session {
    /// The session's name (its folder's name).
    pub name: String,
    /// The profile as it was.
    pub profile: Profile,
    /// Where the frames come from (file paths), in order.
    pub frames: Vec<String>,
    /// The detections.
    pub detections: Vec<crate::formats::FrameRecord>,
    /// The results as they were computed.
    pub results: Vec<crate::formats::ResultRecord>,
    /// Tape-measured distances the operator typed (`measured.jsonl`; absent in older sessions).
    pub measured: Vec<MeasuredRecord>,
}

/// One tape measure: detection `index` of frame `frame`, as typed (`"0.82"`, `"82 cm"`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MeasuredRecord {
    /// Frame number.
    pub frame: u64,
    /// Detection index within the frame.
    pub index: usize,
    /// The distance as typed.
    pub distance: String,
}

#[derive(serde::Serialize, serde::Deserialize)]
struct SessionFile {
    schema: String,
    name: String,
    frames: usize,
    detections: usize,
}

/// A session name must be a plain folder name.
///
/// # Errors
/// Empty names, path separators, leading dots.
pub fn check_session_name(name: &str) -> Result<()> {
    let ok = !name.is_empty()
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_alphanumeric() || matches!(c, '-' | '_' | '.' | ' '));
    if ok {
        Ok(())
    } else {
        anyhow::bail!(
            "session name \"{name}\" must be a plain folder name (letters, digits, - _ . and spaces)"
        )
    }
}

/// Save a session into `root/<name>/`, atomically as a whole: it is written into a temporary
/// folder beside it and renamed into place, replacing an older session of that name.
///
/// # Errors
/// A bad name, I/O errors naming the path.
pub fn save_session(root: &Path, session: &Session) -> Result<std::path::PathBuf> {
    check_session_name(&session.name)?;
    fs::create_dir_all(root).with_context(|| format!("creating {}", root.display()))?;
    recover_session(root, &session.name)?;
    let target = root.join(&session.name);
    let stamp = format!(
        "{}-{}",
        std::process::id(),
        TEMP_COUNTER.fetch_add(1, Ordering::Relaxed)
    );
    let temp = root.join(format!(".{}.tmp-{stamp}", session.name));
    fs::create_dir(&temp).with_context(|| format!("creating {}", temp.display()))?;
    let write = || -> Result<()> {
        let header = SessionFile {
            schema: SESSION_SCHEMA.to_owned(),
            name: session.name.clone(),
            frames: session.frames.len(),
            detections: session.results.len(),
        };
        write_atomic(
            &temp.join("session.toml"),
            toml::to_string(&header)?.as_bytes(),
        )?;
        save_profile(&temp.join("profile.toml"), &session.profile)?;
        let mut frames = session.frames.join("\n");
        frames.push('\n');
        write_atomic(&temp.join("frames.txt"), frames.as_bytes())?;
        write_atomic(
            &temp.join("detections.jsonl"),
            crate::formats::to_jsonl(&session.detections)?.as_bytes(),
        )?;
        write_atomic(
            &temp.join("results.jsonl"),
            crate::formats::to_jsonl(&session.results)?.as_bytes(),
        )?;
        write_atomic(
            &temp.join("measured.jsonl"),
            crate::formats::to_jsonl(&session.measured)?.as_bytes(),
        )?;
        Ok(())
    };
    if let Err(e) = write() {
        let _ = fs::remove_dir_all(&temp);
        return Err(e);
    }
    let old = root.join(format!(".{}.old-{stamp}", session.name));
    if target.exists() {
        fs::rename(&target, &old)
            .with_context(|| format!("moving the older {} aside", target.display()))?;
    }
    if let Err(e) = fs::rename(&temp, &target) {
        // Put the older session back.
        let _ = fs::rename(&old, &target);
        return Err(e).with_context(|| format!("renaming {} into place", temp.display()));
    }
    let _ = fs::remove_dir_all(&old);
    if let Ok(d) = fs::File::open(root) {
        let _ = d.sync_all();
    }
    Ok(target)
}

/// Finish a save that was interrupted between its two renames (the older session moved aside,
/// the new one complete but not yet in place): the new one is moved into place. A save
/// interrupted earlier left the older session in place and only a temporary folder, removed here.
///
/// # Errors
/// The folder cannot be read or renamed.
pub fn recover_session(root: &Path, name: &str) -> Result<()> {
    let target = root.join(name);
    let Ok(entries) = fs::read_dir(root) else {
        return Ok(());
    };
    let (mut temps, mut olds) = (Vec::new(), Vec::new());
    for e in entries.flatten() {
        let file = e.file_name().to_string_lossy().into_owned();
        if let Some(rest) = file.strip_prefix(&format!(".{name}.")) {
            if rest.starts_with("tmp-") {
                temps.push(e.path());
            } else if rest.starts_with("old-") {
                olds.push(e.path());
            }
        }
    }
    if !target.exists() {
        // Only a complete temporary folder can be mid-commit: its session.toml is written first
        // and the folder is renamed only after every file is in.
        temps.sort();
        if let Some(complete) = temps.iter().rev().find(|t| complete_session(t)) {
            fs::rename(complete, &target)
                .with_context(|| format!("recovering {}", target.display()))?;
        } else if let Some(old) = olds.iter().rev().find(|o| complete_session(o)) {
            fs::rename(old, &target).with_context(|| format!("recovering {}", target.display()))?;
        }
    }
    if target.exists() {
        for p in temps.iter().chain(&olds) {
            if p.exists() {
                let _ = fs::remove_dir_all(p);
            }
        }
    }
    Ok(())
}

/// Whether a session folder holds every file a save writes.
fn complete_session(dir: &Path) -> bool {
    [
        "session.toml",
        "profile.toml",
        "frames.txt",
        "detections.jsonl",
        "results.jsonl",
        "measured.jsonl",
    ]
    .iter()
    .all(|f| dir.join(f).is_file())
}

/// Open a session folder (finishing an interrupted save of it first).
///
/// # Errors
/// A missing or malformed file, naming it.
pub fn load_session(dir: &Path) -> Result<Session> {
    if let (Some(root), Some(name)) = (dir.parent(), dir.file_name()) {
        recover_session(root, &name.to_string_lossy())?;
    }
    let header_path = dir.join("session.toml");
    let header: SessionFile = toml::from_str(
        &fs::read_to_string(&header_path)
            .with_context(|| format!("reading {}", header_path.display()))?,
    )
    .with_context(|| format!("{} is not a session file", header_path.display()))?;
    if header.schema != SESSION_SCHEMA {
        anyhow::bail!(
            "{}: unknown schema \"{}\": this deskrange reads \"{SESSION_SCHEMA}\"",
            header_path.display(),
            header.schema
        );
    }
    let profile = read_profile(&dir.join("profile.toml"))?;
    let frames_path = dir.join("frames.txt");
    let frames = fs::read_to_string(&frames_path)
        .with_context(|| format!("reading {}", frames_path.display()))?
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(str::to_owned)
        .collect();
    let det_path = dir.join("detections.jsonl");
    let detections = crate::formats::read_frames(std::io::BufReader::new(
        fs::File::open(&det_path).with_context(|| format!("opening {}", det_path.display()))?,
    ))
    .with_context(|| format!("{}", det_path.display()))?;
    let res_path = dir.join("results.jsonl");
    let results = fs::read_to_string(&res_path)
        .with_context(|| format!("reading {}", res_path.display()))?
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str(l)
                .with_context(|| format!("{} line {} is malformed", res_path.display(), i + 1))
        })
        .collect::<Result<_>>()?;
    let measured_path = dir.join("measured.jsonl");
    let measured = match fs::read_to_string(&measured_path) {
        Ok(text) => text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty())
            .map(|(i, l)| {
                serde_json::from_str(l).with_context(|| {
                    format!("{} line {} is malformed", measured_path.display(), i + 1)
                })
            })
            .collect::<Result<_>>()?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(e) => return Err(e).with_context(|| format!("reading {}", measured_path.display())),
    };
    Ok(Session {
        name: header.name,
        profile,
        frames,
        detections,
        results,
        measured,
    })
}
