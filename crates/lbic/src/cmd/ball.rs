//! `lbic ball` (wired once lbic-ball's API is final).
use anyhow::Result;
use clap::Args;
/// Ball tools.
#[derive(Debug, Args)]
pub struct BallArgs {}
/// Runs `lbic ball`.
pub fn run(_a: &BallArgs) -> Result<()> {
    Ok(())
}
