//! Largest joint rates after full-range pressure steps (one DoF at a time, 1 s), and the
//! static gain at two amplitudes: how nonlinear the simulator is away from small signals.
//! `cargo run --release -p lbic-sim --example arm_steps`

use lbic_core::Plant;
use lbic_sim::arm::ArmSim;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut sim = ArmSim::with_seed(1)?;
    let lim = sim.model().config().pressures;
    let rest = sim.rest_q_rad();
    println!(
        "rest contractions [agonist, antagonist] per DoF: {:.4?}",
        sim.model().rest_contractions()
    );
    for dof in 0..4 {
        let (lo, hi) = lim.u_range(dof);
        for u_step in [lo, hi, 0.25 * lo, 0.25 * hi] {
            sim.reset()?;
            let mut u = [0.0; 4];
            u[dof] = u_step;
            let mut peak: f64 = 0.0;
            let mut q_end = 0.0;
            for _ in 0..150 {
                let o = sim.step(&u)?;
                peak = peak.max(o.dq_radps.map_or(0.0, |d| d[dof].abs()));
                q_end = o.q_rad[dof] - rest[dof];
            }
            println!(
                "DoF{dof} u {u_step:+7.0}: peak rate {peak:5.2} rad/s, angle after 1.5 s {q_end:+.3} rad, gain {:+.2e} rad/unit",
                q_end / u_step
            );
        }
    }
    Ok(())
}
