//! `lbic bench`: speed figures measured on this machine, printed as one JSON object.

use anyhow::Result;
use clap::Args;

/// Measure speed figures on this machine and print them as one JSON object.
///
/// Times the hot paths (keys end in their unit: `_us` microseconds, `_ms` milliseconds, `_s` seconds).
/// Build with `--release` for meaningful numbers.
#[derive(Debug, Args)]
// Negative numbers are values ("--t-hit -1" gets the range error, not "unexpected argument").
#[command(allow_negative_numbers = true)]
pub struct BenchArgs {
    /// Repetitions of each timed call (the median is reported).
    #[arg(long, default_value_t = 200)]
    pub reps: usize,
}

/// Runs `lbic bench`.
pub fn run(args: &BenchArgs) -> Result<()> {
    let mut out = serde_json::Map::new();
    out.insert(
        "build".into(),
        if cfg!(debug_assertions) {
            "debug"
        } else {
            "release"
        }
        .into(),
    );
    for (k, v) in lbic_experiments::bench::all(args.reps)? {
        out.insert(k, v.into());
    }
    crate::emit(&serde_json::Value::Object(out).to_string())?;
    Ok(())
}
