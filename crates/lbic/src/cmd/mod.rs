//! The subcommands of `lbic`, one module each: each parses its options, calls the
//! library (`lbic-experiments`), draws its figures and prints its summary.

pub mod ball;
pub mod bench;
pub mod emulate;
pub mod evaluate;
pub mod ilc;
pub mod intercept;
pub mod plan;
pub mod reproduce;
pub mod robot;
pub mod sysid;
pub mod train;

use std::path::Path;

use anyhow::{Context, Result};
use lbic_experiments::reproduce::StageOutput;

/// The figures of a finished library call, drawn into its folder `dir` (the same as the
/// stage's own command draws).
pub fn figures(dir: &Path, output: StageOutput<'_>) -> Result<()> {
    if let StageOutput::Fig10(fig, ppo) = output {
        // Drawn into the reproduction's folder, which the running reproduction holds.
        return reproduce::fig10_figure(dir, fig, ppo);
    }
    under_lock(dir, || match output {
        StageOutput::Sysid(r) => sysid::figures(dir, r),
        StageOutput::Ilc(r) => ilc::figures(dir, r).map(|_| ()),
        StageOutput::Train(r) => train::figures(dir, r),
        StageOutput::Evaluate(r) => evaluate::figures(dir, r, None).map(|_| ()),
        StageOutput::Intercept(r) => intercept::figures(dir, r),
        StageOutput::Fig10(..) => Ok(()),
    })
}

/// Runs `draw` (a finished stage's figures into its folder `dir`) under the folder's lock,
/// as the stage wrote its own files: no other run can start in `dir` while its figures are
/// drawn. The stage released its lock when it returned; a run that took the folder in
/// between makes this fail at once, naming the folder, instead of drawing into its files.
pub fn under_lock<T>(dir: &Path, draw: impl FnOnce() -> Result<T>) -> Result<T> {
    let _lock = lbic_core::fsio::FolderLock::acquire(dir)
        .with_context(|| format!("drawing the figures into {}", dir.display()))?;
    draw()
}

/// The scene of a `--scene FILE` option: the file's, validated (the error names the file
/// and the field), or the default scene without one.
pub fn scene_arg(path: Option<&Path>) -> Result<lbic_experiments::Scene> {
    match path {
        Some(p) => lbic_experiments::Scene::load(p),
        None => Ok(lbic_experiments::Scene::default()),
    }
}
