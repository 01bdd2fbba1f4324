//! Plays N consecutive launcher balls on the simulator with the deterministic runner and
//! prints the interception figures.
//! `cargo run --release -p lbic-runtime --example rounds -- [N] [SEED] [inverse|zero] [spread|one]`
#![allow(clippy::unwrap_used, clippy::expect_used)]

use lbic_arm::PressureLimits;
use lbic_control::presets::set_a;
use lbic_core::ZeroFeedforward;
use lbic_runtime::{InverseModelFeedforward, LoopComponents, LoopScene, RoundConfig, run_round};
use lbic_sim::arm::ArmSim;
use lbic_sim::ballworld::{BallWorldParams, ContactBallWorld, LauncherParams, simulate_ball};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(20);
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let inverse = args.get(3).is_none_or(|s| s != "zero");
    let spread = args.get(4).is_none_or(|s| s != "one");
    // Sweep knobs (development): ROLL = DoF3 hold roll (rad), VHIT = hit speed (m/s).
    let mut cfg = RoundConfig::default();
    let mut scene = LoopScene::default();
    if let Some(v) = std::env::var("ROLL").ok().and_then(|v| v.parse().ok()) {
        scene.arm.racket_roll_rad = v;
    }
    if let Some(v) = std::env::var("VHIT").ok().and_then(|v| v.parse().ok()) {
        cfg.planning.plan.v_hit_mps = v;
    }
    let parts = LoopComponents::new(cfg, scene).unwrap();
    let bw = BallWorldParams {
        launcher: if spread {
            LauncherParams::paper_spread()
        } else {
            LauncherParams::default()
        },
        ..BallWorldParams::default()
    };
    let (mut hit, mut ret, mut planned) = (0, 0, 0);
    let (mut dists, mut ee) = (Vec::new(), Vec::new());
    let t_wall = std::time::Instant::now();
    let mut sim_s = 0.0;
    for i in 0..n {
        let ball = simulate_ball(&bw, seed, i, None).unwrap();
        let mut world = ContactBallWorld::of_simulated(&ball).unwrap();
        let mut plant =
            ArmSim::with_seed(lbic_core::derive_seed(seed, &format!("arm{i}"))).unwrap();
        let ff: Box<dyn lbic_core::Feedforward + Send> = if inverse {
            Box::new(
                InverseModelFeedforward::new(&set_a()[..3], &PressureLimits::default(), "inverse")
                    .unwrap(),
            )
        } else {
            Box::new(ZeroFeedforward)
        };
        let log = run_round(&parts, &mut plant, &mut world, ff, None).unwrap();
        let o = &log.outcome;
        if std::env::var("DEBUG_BALL")
            .ok()
            .and_then(|v| v.parse::<u64>().ok())
            == Some(i)
        {
            let mut last = String::new();
            for p in &log.plans {
                let e = format!("{:?}", p.event);
                if e != last {
                    println!(
                        "    plan t {} {} v{} T1 {} target {:?}",
                        p.t_ns,
                        e.chars().take(160).collect::<String>(),
                        p.version,
                        p.target_t_hit_ns,
                        p.target_point_m
                    );
                    last = e;
                }
            }
            if let Some(b) = log
                .physics
                .iter()
                .find(|r| r.ball.is_some_and(|b| b.p_m[2] < 0.8))
            {
                println!("    ball below 0.8 m at {} : {:?}", b.t_ns, b.ball);
            }
        }
        if let Some(h) = o.hit {
            let k = log
                .physics
                .iter()
                .position(|r| r.t_ns >= h.t_ns)
                .unwrap_or(1)
                .max(1);
            let (a, b) = (&log.physics[k - 1], &log.physics[k]);
            let v: Vec<f64> = (0..3)
                .map(|d| {
                    ((b.blade_centre_m[d] - a.blade_centre_m[d]) / 0.01 * 100.0).round() / 100.0
                })
                .collect();
            let r = |x: [f64; 3]| x.map(|v| (v * 100.0).round() / 100.0);
            println!(
                "  hit: blade velocity {v:?} m/s, ball v before {:?} after {:?}",
                r(h.v_before_mps),
                r(h.v_after_mps)
            );
        }
        if !o.planned {
            let mut why: Vec<String> = log.plans.iter().map(|p| format!("{:?}", p.event)).collect();
            why.dedup();
            if std::env::var("DEBUG_PRED").is_ok() {
                for p in log.predictions.iter().take(40) {
                    println!(
                        "    pred t {} valid {} apex {:?} t_apex {} acc {} t_est {} err {:?}",
                        p.t_ns,
                        p.msg.valid,
                        p.msg.apex_m,
                        p.msg.t_apex_ns,
                        p.msg.accepted,
                        p.msg.t_estimate_ns,
                        p.error
                    );
                }
            }
            println!(
                "  not planned: {}",
                why.iter()
                    .rev()
                    .take(3)
                    .cloned()
                    .collect::<Vec<_>>()
                    .join(" | ")
            );
        }
        sim_s += o.duration_s;
        // Joint tracking at the planned hit and RMS over the round (deg).
        if let Some(th) = o.planned_t_hit_s {
            let k = log
                .commands
                .iter()
                .position(|c| (c.t_ns as f64 * 1e-9 - th).abs() < 0.005)
                .unwrap_or(0);
            let (c, p) = (&log.commands[k], &log.physics[k]);
            let e: Vec<String> = (0..3)
                .map(|d| format!("{:+.1}", (p.q_rad[d] - c.r_rad[d]).to_degrees()))
                .collect();
            let rms: Vec<String> = (0..3)
                .map(|d| {
                    let s: f64 = log
                        .commands
                        .iter()
                        .zip(&log.physics)
                        .map(|(c, p)| (p.q_rad[d] - c.r_rad[d]).powi(2))
                        .sum();
                    format!("{:.1}", (s / log.commands.len() as f64).sqrt().to_degrees())
                })
                .collect();
            let blade = p.blade_centre_m;
            let bd = p.ball.map(|b| {
                ((b.p_m[0] - blade[0]).powi(2)
                    + (b.p_m[1] - blade[1]).powi(2)
                    + (b.p_m[2] - blade[2]).powi(2))
                .sqrt()
            });
            println!(
                "  q - r at T1 (deg) [{}], RMS over round (deg) [{}], blade centre to ball at T1 {:?} m",
                e.join(", "),
                rms.join(", "),
                bd.map(|v| (v * 1000.0).round() / 1000.0)
            );
        }
        planned += usize::from(o.planned);
        hit += usize::from(o.intercepted);
        ret += usize::from(o.returned);
        if let Some(d) = o.distance_m {
            dists.push(d);
        }
        if let Some(e) = o.ee_to_target_at_planned_hit_m {
            ee.push(e);
        }
        println!(
            "ball {i:3}: planned {} plans {:2} hit {} returned {} dist {:>7} ee@T1 {:>7} ball@T1 {:>7} target {:?} T1 {:?}",
            o.planned,
            o.plans,
            o.intercepted,
            o.returned,
            o.distance_m.map_or("-".into(), |d| format!("{d:.3}")),
            o.ee_to_target_at_planned_hit_m
                .map_or("-".into(), |d| format!("{d:.3}")),
            o.ball_to_target_at_planned_hit_m
                .map_or("-".into(), |d| format!("{d:.3}")),
            o.planned_point_m
                .map(|p| p.map(|v| (v * 1000.0).round() / 1000.0)),
            o.planned_t_hit_s.map(|t| (t * 1000.0).round() / 1000.0),
        );
        println!(
            "  landing {:?}",
            o.landing
                .map(|l| l.ball_m.map(|v| (v * 100.0).round() / 100.0))
        );
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let wall = t_wall.elapsed().as_secs_f64();
    println!(
        "feedforward {} launcher {}: {n} balls, planned {planned}, intercepted {hit}, returned {ret}, mean distance {:.4} m (n={}), mean ee-to-target at T1 {:.4} m (n={}); {:.1} s simulated in {:.2} s wall ({:.0}x real time)",
        if inverse { "inverse-set-a" } else { "zero" },
        if spread {
            "paper_spread"
        } else {
            "one-setting"
        },
        mean(&dists),
        dists.len(),
        mean(&ee),
        ee.len(),
        sim_s,
        wall,
        sim_s / wall
    );
}
