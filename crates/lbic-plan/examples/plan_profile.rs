//! Runs `Planner::plan` (the fast path) `n` times and nothing else, for instruction
//! counts per plan with `valgrind --tool=callgrind` (which counts instructions, so the
//! machine's load does not disturb it):
//! `valgrind --tool=callgrind target/release/examples/plan_profile 1000`, then
//! `callgrind_annotate` (divide by `n`). Prints the median time of one call (us), as
//! `lbic bench` times `plan_us` (single calls, so a time slice lost to another process
//! spoils a few calls, not the median).

use std::hint::black_box as bb;

use lbic_plan::{HitTarget, PlanConfig, Planner};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let n: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(1000);
    let planner = Planner::new(PlanConfig::default())?;
    let target = HitTarget {
        point_world_m: [0.65, 0.25, 1.07],
        t_hit_s: 0.9,
    };
    let mut samples = 0;
    let mut t = Vec::with_capacity(n);
    for _ in 0..n {
        let t0 = std::time::Instant::now();
        samples += bb(planner.plan(bb(&target)))?.reference.samples.len();
        t.push(t0.elapsed().as_secs_f64() * 1e6);
    }
    t.sort_by(f64::total_cmp);
    let median_us = t.get(n / 2).copied().unwrap_or(f64::NAN);
    println!("{{\"plans\": {n}, \"samples\": {samples}, \"plan_us\": {median_us:.3}}}");
    Ok(())
}
