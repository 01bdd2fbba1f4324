//! Progress bars for long work (drawn on stderr; hidden when stderr is not a terminal):
//! the command line's listener of the library's progress reports.

use std::collections::HashMap;
use std::sync::Mutex;

use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use lbic_experiments::reproduce::{Reporter, Stage, StageEvent, StageOutput};

/// A progress bar of `total` steps with a message prefix.
pub fn bar(total: u64, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(total);
    let style = ProgressStyle::with_template(
        "{prefix:>12} [{bar:40}] {pos}/{len} {msg} ({elapsed_precise}, eta {eta})",
    )
    .unwrap_or_else(|_| ProgressStyle::default_bar())
    .progress_chars("=> ");
    pb.set_style(style);
    pb.set_prefix(what.to_string());
    pb
}

/// One bar per task of the library's progress reports, notes on stderr; as a
/// [`Reporter`], the stages' course on stdout and their figures drawn after each call.
#[derive(Default)]
pub struct Bars {
    multi: MultiProgress,
    bars: Mutex<HashMap<String, ProgressBar>>,
}

impl Bars {
    /// No bars yet.
    pub fn new() -> Self {
        Self::default()
    }
}

impl lbic_experiments::Progress for Bars {
    fn begin(&self, task: &str, total: u64) {
        let b = self.multi.add(bar(total, task));
        if let Ok(mut m) = self.bars.lock() {
            m.insert(task.to_string(), b);
        }
    }

    fn advance(&self, task: &str, done: u64, message: &str) {
        if let Ok(m) = self.bars.lock()
            && let Some(b) = m.get(task)
        {
            b.set_position(done);
            if !message.is_empty() {
                b.set_message(message.to_string());
            }
        }
    }

    fn end(&self, task: &str) {
        if let Ok(mut m) = self.bars.lock()
            && let Some(b) = m.remove(task)
        {
            b.finish_and_clear();
        }
    }

    fn note(&self, text: &str) {
        let _ = self.multi.println(text);
        if self.multi.is_hidden() {
            eprintln!("{text}");
        }
    }
}

impl Reporter for Bars {
    fn stage(&self, index: usize, stage: Stage, event: StageEvent) {
        let n = Stage::ALL.len();
        let line = match event {
            StageEvent::DoneEarlier => {
                format!("[{}/{n}] {}: done earlier", index + 1, stage.name())
            }
            StageEvent::Started => format!("[{}/{n}] {} ...", index + 1, stage.name()),
            StageEvent::Finished { .. } => return,
        };
        let _ = crate::emit(&line);
    }

    fn stage_output(&self, dir: &std::path::Path, output: StageOutput<'_>) -> anyhow::Result<()> {
        crate::cmd::figures(dir, output)
    }
}
