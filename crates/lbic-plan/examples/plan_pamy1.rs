//! Plans the 72 recorded interceptions of `pamy1_interceptions.csv` and times the planner.
//!
//! `cargo run --release -p lbic-plan --example plan_pamy1 [-- PATH_TO_CSV] [--paper]`
//!
//! Prints how many interceptions are reachable (per split), the joint ranges and peak
//! rates of the plans, and the median time of one full plan (`Planner::plan`: solve +
//! 100 Hz IK reference + checks) and of one re-plan (`Planner::replan` at t = 0.3 s
//! towards a moved target), each over many runs.

use std::hint::black_box;
use std::time::Instant;

use lbic_plan::{HitTarget, PlanConfig, PlanError, Planner, Split, load_pamy1_interceptions};

struct Stats {
    n: usize,
    lo: [f64; 3],
    hi: [f64; 3],
    tlo: [f64; 3],
    thi: [f64; 3],
    peak: [f64; 3],
    peak_acc: [f64; 3],
}

impl Stats {
    fn new() -> Self {
        Self {
            n: 0,
            lo: [f64::INFINITY; 3],
            hi: [f64::NEG_INFINITY; 3],
            tlo: [f64::INFINITY; 3],
            thi: [f64::NEG_INFINITY; 3],
            peak: [0.0; 3],
            peak_acc: [0.0; 3],
        }
    }

    fn add(&mut self, r: &lbic_plan::JointReference, q_target: &[f64; 3]) {
        self.n += 1;
        let (a, b) = r.q_range_rad();
        let pr = r.peak_rate_radps();
        let pa = r.peak_acc_radps2();
        for d in 0..3 {
            self.lo[d] = self.lo[d].min(a[d]);
            self.hi[d] = self.hi[d].max(b[d]);
            self.tlo[d] = self.tlo[d].min(q_target[d]);
            self.thi[d] = self.thi[d].max(q_target[d]);
            self.peak[d] = self.peak[d].max(pr[d]);
            self.peak_acc[d] = self.peak_acc[d].max(pa[d]);
        }
    }
}

fn median_us(mut f: impl FnMut(), runs: usize) -> f64 {
    for _ in 0..runs / 10 {
        f();
    }
    let mut ts = Vec::with_capacity(runs);
    for _ in 0..runs {
        let t = Instant::now();
        f();
        ts.push(t.elapsed().as_secs_f64() * 1e6);
    }
    ts.sort_by(f64::total_cmp);
    ts[runs / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let paper = args.iter().any(|a| a == "--paper");
    let path = args
        .iter()
        .enumerate()
        .find(|(i, a)| !a.starts_with("--") && (*i == 0 || args[i - 1] != "--v-hit"))
        .map(|(_, a)| a)
        .cloned()
        .unwrap_or_else(|| {
            lbic_core::data::shared_data_file("pamy1_interceptions.csv")
                .map(|p| p.display().to_string())
                .unwrap_or_else(|| "pamy1_interceptions.csv".into())
        });
    let mut cfg = if paper {
        PlanConfig::paper()
    } else {
        PlanConfig::default()
    };
    if let Some(i) = args.iter().position(|a| a == "--v-hit") {
        cfg.v_hit_mps = args.get(i + 1).ok_or("--v-hit needs a value")?.parse()?;
    }
    let planner = Planner::new(cfg)?;
    let rows = load_pamy1_interceptions(std::path::Path::new(&path))?;
    println!("{} rows from {path} (alpha: {:?})", rows.len(), cfg.alpha);
    let deg = 180.0 / std::f64::consts::PI;
    // Statistics over the 43 train/validation rows [0] and over every reachable row [1].
    let mut st = [Stats::new(), Stats::new()];
    let mut ok_by_split = [0usize; 3];
    let mut n_by_split = [0usize; 3];
    let mut reasons = std::collections::BTreeMap::<String, usize>::new();
    let mut first_ok = None;
    for r in &rows {
        let s = match r.split {
            Split::Train => 0,
            Split::Validation => 1,
            Split::Unused => 2,
        };
        n_by_split[s] += 1;
        let c = r.interception(&cfg.geometry);
        match planner.plan(&c.target()) {
            Ok(p) => {
                ok_by_split[s] += 1;
                if r.split != Split::Unused {
                    first_ok.get_or_insert(c);
                }
                let (_, qt) = planner.check_point(&c.point_world_m)?;
                if r.split != Split::Unused {
                    st[0].add(&p.reference, &qt);
                }
                st[1].add(&p.reference, &qt);
            }
            Err(e) => {
                let key = match &e {
                    PlanError::Unreachable { .. } => "unreachable".to_string(),
                    PlanError::JointLimit { dof, .. } => format!("joint limit DoF{dof}"),
                    PlanError::PathUnreachable { .. } => "path leaves workspace".to_string(),
                    other => format!("{other}"),
                };
                *reasons.entry(key).or_default() += 1;
                if r.split != Split::Unused {
                    println!("  row {} ({:?}) rejected: {e}", r.index, r.split);
                }
            }
        }
    }
    println!(
        "reachable: train {}/{}, validation {}/{}, unused {}/{}; total {}/{}",
        ok_by_split[0],
        n_by_split[0],
        ok_by_split[1],
        n_by_split[1],
        ok_by_split[2],
        n_by_split[2],
        ok_by_split.iter().sum::<usize>(),
        rows.len()
    );
    println!("rejections: {reasons:?}");
    for (k, title) in ["train+validation", "all reachable"].iter().enumerate() {
        let x = &st[k];
        println!("{title} ({} plans):", x.n);
        for d in 0..3 {
            println!(
                "  DoF{d}: targets {:7.1}..{:6.1} deg, plans {:7.1}..{:6.1} deg, peak |dq| {:6.2} rad/s, peak |ddq| {:7.1} rad/s^2",
                x.tlo[d] * deg,
                x.thi[d] * deg,
                x.lo[d] * deg,
                x.hi[d] * deg,
                x.peak[d],
                x.peak_acc[d]
            );
        }
    }
    let Some(c) = first_ok else {
        return Ok(());
    };
    let target = c.target();
    let plan = planner.plan(&target)?;
    println!("reference samples: {}", plan.reference.len());
    if args.iter().any(|a| a == "--no-timing") {
        return Ok(());
    }
    let runs = 20000;
    let plan_us = median_us(
        || {
            let _ = black_box(planner.plan(black_box(&target)));
        },
        runs,
    );
    let solve_us = median_us(
        || {
            let _ = black_box(planner.plan_cylinder(black_box(&target)));
        },
        runs,
    );
    let moved = HitTarget {
        point_world_m: [
            target.point_world_m[0] + 0.02,
            target.point_world_m[1] - 0.02,
            target.point_world_m[2] + 0.01,
        ],
        t_hit_s: target.t_hit_s + 0.01,
    };
    let replan_us = median_us(
        || {
            let _ = black_box(planner.replan(&plan.cylinder, black_box(0.3), Some(&moved)));
        },
        runs,
    );
    let sample_us = median_us(
        || {
            let _ = black_box(planner.reference(black_box(&plan.cylinder)));
        },
        runs,
    );
    // Breakdown: the cylinder grid sampling alone, and the arm's IK alone on the same states.
    let n = plan.reference.len();
    let mut buf = vec![lbic_plan::Kin1::default(); n];
    let grid_us = median_us(
        || {
            for s in plan.cylinder.segments() {
                for c in 0..3 {
                    let k = (((s.t1_s - s.t0_s) / 0.01) as usize + 1).min(n);
                    s.coords[c].sample_into(0.0, 0.01, &mut buf[..k]);
                }
            }
            black_box(&buf);
        },
        runs,
    );
    let states: Vec<lbic_arm::Kin3> = plan
        .reference
        .samples
        .iter()
        .map(|s| plan.cylinder.state(s.t_s))
        .collect();
    let ik_us = median_us(
        || {
            for c in &states {
                let _ = black_box(lbic_arm::cylinder::joint_from_cylinder(
                    &cfg.geometry,
                    black_box(c),
                ));
            }
        },
        runs,
    );
    println!(
        "breakdown: cylinder grid sampling {grid_us:.2} us, lbic_arm::cylinder::joint_from_cylinder x {n} = {ik_us:.2} us ({:.0} ns each)",
        ik_us * 1e3 / n as f64
    );
    println!(
        "median over {runs} runs: plan_us {plan_us:.2} (solve only {solve_us:.2}, reference+IK+check {sample_us:.2}), replan_us {replan_us:.2}"
    );
    Ok(())
}
