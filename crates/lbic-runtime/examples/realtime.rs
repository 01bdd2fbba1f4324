//! Plays rounds with the real-time runner (one thread per task on wall-clock deadlines) and
//! prints the per-task jitter and deadline misses.
//! `cargo run --release -p lbic-runtime --example realtime -- [ROUNDS] [SEED]`
#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "../tests/common/mod.rs"]
mod common;

use lbic_runtime::LoopScene;
use lbic_runtime::{LoopComponents, RealtimeConfig, RoundConfig, TaskTiming, run_round_realtime};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let rounds: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(3);
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let parts = LoopComponents::new(RoundConfig::default(), LoopScene::default()).unwrap();
    let mut all: Vec<Vec<TaskTiming>> = Vec::new();
    for i in 0..rounds {
        let mut plant = common::arm(seed + i);
        let mut world = common::ball_world(seed, i);
        let run = run_round_realtime(
            &parts,
            &RealtimeConfig::default(),
            &mut plant,
            &mut world,
            common::inverse_ff(),
            None,
        )
        .unwrap();
        let o = &run.log.outcome;
        println!(
            "round {i}: {:.2} s, planned {} plans {} intercepted {} returned {} distance {:?}",
            o.duration_s, o.planned, o.plans, o.intercepted, o.returned, o.distance_m
        );
        let stale = run
            .log
            .commands
            .iter()
            .filter(|c| c.obs_t_ns != c.t_ns)
            .count();
        println!(
            "  commands from a stale observation: {stale}/{}",
            run.log.commands.len()
        );
        for t in &run.timing {
            println!(
                "  {:12} {:4} Hz ticks {:4} jitter mean {:7.1} us p99 {:7.1} us max {:7.1} us | exec mean {:7.1} us max {:8.1} us | misses {}",
                t.task,
                t.rate_hz,
                t.ticks,
                t.mean_jitter_us,
                t.p99_jitter_us,
                t.max_jitter_us,
                t.mean_exec_us,
                t.max_exec_us,
                t.deadline_misses
            );
        }
        all.push(run.timing);
    }
    println!("over {rounds} rounds (max of per-round max, mean of per-round means, total misses):");
    for j in 0..all[0].len() {
        let name = &all[0][j].task;
        let max = all.iter().map(|r| r[j].max_jitter_us).fold(0.0, f64::max);
        let p99 = all.iter().map(|r| r[j].p99_jitter_us).fold(0.0, f64::max);
        let mean = all.iter().map(|r| r[j].mean_jitter_us).sum::<f64>() / all.len() as f64;
        let exec = all.iter().map(|r| r[j].max_exec_us).fold(0.0, f64::max);
        let misses: u64 = all.iter().map(|r| r[j].deadline_misses).sum();
        let ticks: u64 = all.iter().map(|r| r[j].ticks).sum();
        println!(
            "  {name:12} jitter mean {mean:7.1} us, p99 {p99:7.1} us, max {max:7.1} us; max exec {exec:8.1} us; misses {misses}/{ticks}"
        );
    }
}
