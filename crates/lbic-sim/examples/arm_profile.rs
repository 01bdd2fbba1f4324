//! Runs the simulator's benchmark workload (`bench_workload`, the fast path `lbic bench`
//! times) for `seconds` of simulated time and nothing else, for instruction counts per
//! control step with `valgrind --tool=callgrind` (which counts instructions, so the
//! machine's load does not disturb it):
//! `valgrind --tool=callgrind target/release/examples/arm_profile 60`, then
//! `callgrind_annotate` (divide by the 100 control steps per simulated second). Prints the
//! checksum of the final angles and, with a second argument `fnv`, an FNV-1a hash of
//! every observation's bits (angles, rates, pressures) of a fixed-seed run with the
//! workload's command: two builds that print the same hash gave the same observations
//! bit for bit.

use lbic_core::Plant;
use lbic_sim::arm::{ArmSim, ArmSimConfig, bench_workload};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let seconds: f64 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(60.0);
    if args.next().as_deref() == Some("fnv") {
        println!(
            "{{\"observation_fnv1a\": \"{:016x}\"}}",
            observation_hash(seconds)?
        );
        return Ok(());
    }
    let sum = bench_workload(&ArmSimConfig::default(), seconds)?;
    println!("{{\"seconds\": {seconds}, \"checksum\": {sum:.12}}}");
    Ok(())
}

/// FNV-1a over the bits of every observation of `seconds` of the seeded default arm
/// (seed 7) under the benchmark's sum of sines, with a phase of large commands into the
/// end stops and every tenth step given as eight muscle pressures.
fn observation_hash(seconds: f64) -> Result<u64, Box<dyn std::error::Error>> {
    let mut sim = ArmSim::with_seed(7)?;
    let mut hash = 0xcbf2_9ce4_8422_2325u64;
    let mut eat = |v: f64| {
        for b in v.to_bits().to_le_bytes() {
            hash = (hash ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    };
    let obs = sim.reset()?;
    obs.q_rad.iter().for_each(|&v| eat(v));
    let steps = (seconds / lbic_core::CONTROL_DT_S).round() as u64;
    for k in 0..steps {
        let t = k as f64 * lbic_core::CONTROL_DT_S;
        let amp = if k > steps / 2 { 4500.0 } else { 1500.0 };
        let u: [f64; 4] = std::array::from_fn(|i| {
            let f = 0.3 + 0.7 * i as f64;
            amp * (std::f64::consts::TAU * f * t).sin()
                + 500.0 * (std::f64::consts::TAU * 2.3 * f * t).sin()
        });
        let obs = if k % 10 == 5 {
            let p = std::array::from_fn(|i| [15000.0 + 0.5 * u[i], 15000.0 - 0.5 * u[i]]);
            sim.step_muscles(&p)?
        } else {
            sim.step(&u)?
        };
        obs.q_rad.iter().for_each(|&v| eat(v));
        obs.dq_radps.iter().flatten().for_each(|&v| eat(v));
        obs.pressures
            .iter()
            .flatten()
            .flatten()
            .for_each(|&v| eat(v));
        let st = sim.state();
        st.q_rad
            .iter()
            .chain(&st.dq_radps)
            .chain(&st.creep_q_rad)
            .for_each(|&v| eat(v));
    }
    Ok(hash)
}
