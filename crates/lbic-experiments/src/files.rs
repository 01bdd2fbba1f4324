//! Reading the files the stages write and the configurations users give, with errors that
//! name the file.

use std::path::Path;

use anyhow::{Context, Result};
use serde::de::DeserializeOwned;

/// A number the file must hold, `null` allowed (serde would take a missing `Option` as
/// `None`; with this reader a missing field is an error).
pub fn nullable<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
    <Option<f64> as serde::Deserialize>::deserialize(d)
}

/// Reads and parses a JSON file into `T`.
pub fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

/// Reads and parses a TOML configuration file into `T`; `what` names the configuration in
/// the error (e.g. "label config").
pub fn read_toml<T: DeserializeOwned>(path: &Path, what: &str) -> Result<T> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading {what} {}", path.display()))?;
    toml::from_str::<T>(&text).with_context(|| format!("parsing {what} {}", path.display()))
}

/// Writes `value` as pretty JSON to `path`, atomically.
pub fn write_json<T: serde::Serialize + ?Sized>(path: &Path, value: &T) -> Result<()> {
    // The error of `write_atomic` names the file.
    Ok(lbic_core::fsio::write_atomic(
        path,
        serde_json::to_string_pretty(value)?.as_bytes(),
    )?)
}

/// Locks a stage's output folder `dir` (creating it) for the rest of the stage
/// ([`lbic_core::fsio::FolderLock`]): a second run into the same folder fails at once with
/// an error naming it; a stale lock of a run that ended without releasing it is taken over
/// with a note. Dropping the lock removes the folders it created if nothing was written.
pub fn lock_output(
    dir: &Path,
    progress: &dyn crate::progress::Progress,
) -> Result<lbic_core::fsio::FolderLock> {
    let lock = lbic_core::fsio::FolderLock::acquire(dir)?;
    if let Some(note) = lock.note() {
        progress.note(&note);
    }
    Ok(lock)
}
