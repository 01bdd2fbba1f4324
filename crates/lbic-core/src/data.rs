//! Where the recorded data lives: one lookup for every crate, test and command.
//!
//! The project's recorded data (ball trajectories, the authors' interceptions, robot
//! logs) is not part of the repository; it sits in a folder `shared/data` beside the
//! checkout. [`shared_data_dir`] finds it: the environment variable `LBIC_DATA` first,
//! then `../shared/data` relative to the working directory, then the same folder
//! relative to this workspace's root (as compiled).

use std::path::PathBuf;

/// Name of the environment variable that overrides the data folder.
pub const DATA_ENV: &str = "LBIC_DATA";

/// The candidate data folders, in the order [`shared_data_dir`] tries them.
pub fn data_dir_candidates() -> Vec<PathBuf> {
    let mut v = Vec::new();
    if let Some(d) = std::env::var_os(DATA_ENV) {
        v.push(PathBuf::from(d));
    }
    v.push(PathBuf::from("../shared/data"));
    // crates/lbic-core -> the workspace root -> its sibling `shared/data`.
    v.push(PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/data"
    )));
    v
}

/// The first existing data folder of [`data_dir_candidates`], or `None`.
pub fn shared_data_dir() -> Option<PathBuf> {
    data_dir_candidates().into_iter().find(|p| p.is_dir())
}

/// `name` inside the data folder, if the folder and the file exist.
pub fn shared_data_file(name: &str) -> Option<PathBuf> {
    data_dir_candidates()
        .into_iter()
        .map(|d| d.join(name))
        .find(|p| p.exists())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn candidates_end_with_the_workspace_sibling() {
        let c = data_dir_candidates();
        assert!(c.len() >= 2);
        let last = c
            .last()
            .map(|p| p.display().to_string())
            .unwrap_or_default();
        assert!(last.ends_with("/../../../shared/data"), "{last}");
        // A file that cannot exist is not found.
        assert!(shared_data_file("no-such-file-here.csv").is_none());
    }
}
