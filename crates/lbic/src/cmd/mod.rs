//! The subcommands of `lbic`, one module each.

pub mod ball;
pub mod bench;
pub mod plan;
pub mod sysid;

use anyhow::Result;
use lbic_core::Plant;

/// The physical PAM arm simulator with its calibrated defaults, seeded from the master seed.
pub fn sim_plant(seed: u64) -> Result<Box<dyn Plant>> {
    let sim = lbic_sim::arm::ArmSim::with_seed(lbic_core::derive_seed(seed, "sim-arm"))?;
    Ok(Box::new(sim))
}

/// All speed figures: (key, value) pairs for `lbic bench`.
pub fn benches(reps: usize) -> Result<Vec<(String, f64)>> {
    let mut v = Vec::new();
    v.extend(sysid::benches(reps)?);
    v.extend(plan::benches(reps)?);
    Ok(v)
}
