//! How a long stage tells its caller how far it is, without knowing who listens.
//!
//! The stages of this crate report named tasks (`"sysid"`, `"references"`, `"ref 3"`,
//! `"F=3 L1 lr=0.003 (1/4)"`, `"intercept"`): a task begins with its total of units,
//! advances with a short message, and ends. The command line draws progress bars from
//! these calls, the Python package may forward them to a callback, tests ignore them
//! ([`Silent`]). Free-text remarks (a skipped candidate, a warning) go to [`Progress::note`].
//! Implementations must be `Sync`: the ILC stage reports from its worker threads.

/// The listener of a stage's progress. Every method has a default that does nothing.
pub trait Progress: Sync {
    /// Task `task` starts with `total` units of work.
    fn begin(&self, task: &str, total: u64) {
        let _ = (task, total);
    }
    /// Task `task` has done `done` of its units; `message` says what it is at.
    fn advance(&self, task: &str, done: u64, message: &str) {
        let _ = (task, done, message);
    }
    /// Task `task` is over.
    fn end(&self, task: &str) {
        let _ = task;
    }
    /// A remark for the user (a warning, a skipped candidate, a choice made).
    fn note(&self, text: &str) {
        let _ = text;
    }
}

/// A listener that ignores everything.
#[derive(Debug, Clone, Copy, Default)]
pub struct Silent;

impl Progress for Silent {}
