//! `lbic plan` (wired once lbic-plan's API is final).
use anyhow::Result;
use clap::Args;
/// Plan an interception reference.
#[derive(Debug, Args)]
pub struct PlanArgs {}
/// Runs `lbic plan`.
pub fn run(_a: &PlanArgs) -> Result<()> {
    Ok(())
}
