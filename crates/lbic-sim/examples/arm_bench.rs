//! Measures `sim_realtime_factor` of the arm simulator: simulated seconds per wall second on
//! one core. Run with `cargo run --release -p lbic-sim --example arm_bench [seconds]`.

use std::time::Instant;

use lbic_sim::arm::{ArmSimConfig, bench_workload};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let seconds: f64 = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(200.0);
    let cfg = ArmSimConfig::default();
    bench_workload(&cfg, 1.0)?;
    let t0 = Instant::now();
    let checksum = bench_workload(&cfg, seconds)?;
    let wall = t0.elapsed().as_secs_f64();
    println!(
        "simulated {seconds} s in {wall:.3} s wall: sim_realtime_factor = {:.0} (substeps {}, checksum {checksum:.6})",
        seconds / wall,
        cfg.substeps
    );
    Ok(())
}
