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
    } else if let Ok(d) = fs::File::open(dir) {
        // Make the rename itself durable where the platform allows it.
        let _ = d.sync_all();
    }
    result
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
