//! The subcommands of `lbic`, one module each.

pub mod ball;
pub mod bench;
pub mod evaluate;
pub mod ilc;
pub mod intercept;
pub mod plan;
pub mod reproduce;
pub mod sysid;
pub mod train;

use anyhow::Result;
use lbic_core::Plant;

/// The physical PAM arm simulator with its calibrated defaults, seeded from the master seed.
pub fn sim_plant(seed: u64) -> Result<Box<dyn Plant + Send>> {
    let sim = lbic_sim::arm::ArmSim::with_seed(lbic_core::derive_seed(seed, "sim-arm"))?;
    Ok(Box::new(sim))
}

/// All speed figures: (key, value) pairs for `lbic bench`.
pub fn benches(reps: usize) -> Result<Vec<(String, f64)>> {
    let mut v = Vec::new();
    v.extend(sysid::benches(reps)?);
    v.extend(plan::benches(reps)?);
    v.extend(ball::benches(reps)?);
    v.extend(ilc::benches(reps)?);
    v.extend(train::benches(reps)?);
    v.extend(sim_benches()?);
    Ok(v)
}

/// `sim_realtime_factor`: simulated seconds per wall second of the PAM arm simulator
/// (its default, calibrated configuration) on one core, over 60 s of simulated time.
pub fn sim_benches() -> Result<Vec<(String, f64)>> {
    let cfg = lbic_sim::arm::ArmSimConfig::default();
    let sim_s = 60.0;
    let t0 = std::time::Instant::now();
    std::hint::black_box(lbic_sim::arm::bench_workload(&cfg, sim_s)?);
    let wall = t0.elapsed().as_secs_f64();
    Ok(vec![("sim_realtime_factor".into(), sim_s / wall)])
}
