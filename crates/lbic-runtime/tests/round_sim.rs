//! A whole round end to end on the simulator (dev-dependency), determinism and replay.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use lbic_core::ZeroFeedforward;
use lbic_core::time::CONTROL_PERIOD_NS;
use lbic_runtime::LoopScene;
use lbic_runtime::{LoopComponents, PlanEvent, RoundConfig, RoundLog, replay_round, run_round};

fn round(seed: u64, index: u64, inverse: bool) -> (LoopComponents, RoundLog) {
    let parts = LoopComponents::new(RoundConfig::default(), LoopScene::default()).unwrap();
    let mut plant = common::arm(seed);
    let mut world = common::ball_world(seed, index);
    let ff: Box<dyn lbic_core::Feedforward + Send> = if inverse {
        common::inverse_ff()
    } else {
        Box::new(ZeroFeedforward)
    };
    let log = run_round(&parts, &mut plant, &mut world, ff, None).unwrap();
    (parts, log)
}

#[test]
fn quick_round_runs_and_logs_consistently() {
    let (_, log) = round(3, 0, true);
    let o = &log.outcome;
    eprintln!("outcome: {o:?}");
    // A plan was made from a plausible prediction, then re-planned.
    assert!(o.planned && o.plans >= 1);
    assert!(matches!(
        log.plans
            .iter()
            .find(|p| p.from_index.is_some())
            .unwrap()
            .event,
        PlanEvent::First
    ));
    // Every physics and control tick of the round on the 10 ms grid, in order.
    let n = log.physics.len();
    assert_eq!(log.commands.len(), n);
    for (k, (p, c)) in log.physics.iter().zip(&log.commands).enumerate() {
        assert_eq!(p.t_ns, k as i64 * CONTROL_PERIOD_NS);
        assert_eq!(c.t_ns, p.t_ns);
        assert_eq!(
            c.obs_t_ns, c.t_ns,
            "the deterministic runner uses the fresh observation"
        );
        assert!(p.q_rad.iter().all(|v| v.is_finite()));
        assert!(c.u.iter().all(|v| v.is_finite()));
        assert!(p.ball.is_some());
    }
    // The round lasts until the reference is over (back at rest after the hold).
    let reference = log.final_reference();
    let t0 = log.plans.iter().find_map(|p| p.t0_ns).unwrap();
    assert_eq!(
        log.physics.last().unwrap().t_ns,
        t0 + (reference.len() as i64 - 1) * CONTROL_PERIOD_NS
    );
    assert!(reference.last().unwrap().iter().all(|v| v.abs() < 1e-9));
    // The commands used the stitched reference and the feedforward of the latest reference.
    let rest = lbic_arm::REST_Q_RAD;
    for c in &log.commands {
        if c.t_ns >= t0 + 2 * CONTROL_PERIOD_NS {
            let k = ((c.t_ns - t0) / CONTROL_PERIOD_NS) as usize;
            // The last plan made before this tick defines the sample.
            let mut q: Vec<[f64; 3]> = Vec::new();
            let mut extra = 0.0;
            for p in log.plans.iter().filter(|p| p.t_ns <= c.t_ns) {
                if let Some(f) = p.from_index {
                    q.truncate(f);
                    q.extend_from_slice(&p.new_samples);
                    extra = p.roll_extra_rad;
                }
            }
            for d in 0..3 {
                assert_eq!(c.r_rad[d], rest[d] + q[k][d]);
            }
            // DoF3 is held at its roll plus the plan's extra roll (the return aim).
            let roll = LoopScene::default().arm.racket_roll_rad;
            assert_eq!(c.r_rad[3], rest[3] + roll + extra);
        } else if c.t_ns < t0 {
            let roll = LoopScene::default().arm.racket_roll_rad;
            assert_eq!(c.r_rad[..3], rest[..3]);
            assert_eq!(c.r_rad[3], rest[3] + roll);
            assert_eq!(c.u_ff, [0.0; 4]);
        }
    }
    // Vision samples were delivered in capture order, predictions at 60 Hz, ff at 10 Hz ticks.
    assert!(
        log.vision
            .windows(2)
            .all(|w| w[0].m.t_capture_ns < w[1].m.t_capture_ns)
    );
    assert!(
        log.feedforward
            .iter()
            .all(|f| f.t_ns % 100_000_000 == 0 && f.error.is_none())
    );
    assert!(!log.feedforward.is_empty());
    // Outcome fields agree with the log.
    if let Some(h) = o.hit {
        let p = o.planned_point_m.unwrap();
        let d = ((h.ball_m[0] - p[0]).powi(2)
            + (h.ball_m[1] - p[1]).powi(2)
            + (h.ball_m[2] - p[2]).powi(2))
        .sqrt();
        assert_eq!(o.distance_m, Some(d));
    }
    // The reference path in the world passes the planned point at the planned time.
    let path = log.reference_ee_world(&lbic_arm::ArmGeometry::default(), &rest);
    let th = lbic_core::time::s_to_ns(o.planned_t_hit_s.unwrap());
    let p = o.planned_point_m.unwrap();
    let nearest = path
        .iter()
        .min_by_key(|(t, _)| (t - th).unsigned_abs())
        .unwrap();
    let gap = ((nearest.1[0] - p[0]).powi(2)
        + (nearest.1[1] - p[1]).powi(2)
        + (nearest.1[2] - p[2]).powi(2))
    .sqrt();
    assert!(
        gap < 0.06,
        "reference passes {gap} m from the planned point (<= 5 ms at 5 m/s)"
    );
    // The log survives JSON exactly.
    let back = RoundLog::from_json(&log.to_json().unwrap()).unwrap();
    assert_eq!(back, log);
}

#[test]
fn same_seed_gives_bit_identical_logs() {
    let (_, a) = round(5, 1, false);
    let (_, b) = round(5, 1, false);
    assert_eq!(a.to_json().unwrap(), b.to_json().unwrap());
    let (_, c) = round(6, 1, false);
    assert_ne!(a.physics, c.physics);
}

#[test]
fn replay_reproduces_the_outputs_exactly() {
    let (parts, log) = round(7, 2, true);
    let json = log.to_json().unwrap();
    let logged = RoundLog::from_json(&json).unwrap();
    let replayed = replay_round(&parts, &logged, common::inverse_ff()).unwrap();
    assert_eq!(replayed.outputs(), log.outputs());
    assert_eq!(replayed.vision, log.vision);
    assert_eq!(replayed.physics.len(), log.physics.len());
}

#[test]
fn realtime_runner_runs_a_short_round_with_the_same_records() {
    // 0.3 s of wall-clock time; no timing assertions, only the bookkeeping and the log.
    let parts = LoopComponents::new(RoundConfig::default(), LoopScene::default()).unwrap();
    let mut plant = common::arm(9);
    let mut world = common::ball_world(9, 0);
    let run = lbic_runtime::run_round_realtime(
        &parts,
        &lbic_runtime::RealtimeConfig::default(),
        &mut plant,
        &mut world,
        common::inverse_ff(),
        Some(300_000_000),
    )
    .unwrap();
    let names: Vec<&str> = run.timing.iter().map(|t| t.task.as_str()).collect();
    assert_eq!(
        names,
        [
            "physics",
            "vision",
            "predict",
            "plan",
            "feedforward",
            "control"
        ]
    );
    for t in &run.timing {
        assert!(t.ticks >= 1, "{} never ran", t.task);
        assert!(t.deadline_misses <= t.ticks);
    }
    let log = &run.log;
    assert_eq!(log.physics.len() as u64, run.timing[0].ticks);
    assert!(
        log.physics
            .iter()
            .enumerate()
            .all(|(k, p)| p.t_ns == k as i64 * CONTROL_PERIOD_NS)
    );
    assert!(
        log.commands
            .iter()
            .all(|c| c.u.iter().all(|v| v.is_finite()))
    );
    assert!(
        log.vision
            .windows(2)
            .all(|w| w[0].m.t_capture_ns < w[1].m.t_capture_ns)
    );
}

#[test]
fn config_errors_name_the_field() {
    let c = RoundConfig {
        max_duration_s: -1.0,
        ..RoundConfig::default()
    };
    assert!(
        LoopComponents::new(c, LoopScene::default())
            .unwrap_err()
            .to_string()
            .contains("max_duration_s")
    );
    let mut scene = LoopScene::default();
    scene.arm.rest_q_rad[1] = 3.0;
    assert!(
        LoopComponents::new(RoundConfig::default(), scene)
            .unwrap_err()
            .to_string()
            .contains("arm.rest_q_rad[1]")
    );
    let mut c = RoundConfig::default();
    c.rates.plan_hz = 0;
    assert!(
        LoopComponents::new(c, LoopScene::default())
            .unwrap_err()
            .to_string()
            .contains("plan_hz")
    );
    let mut c = RoundConfig::default();
    c.planning.replan_dist_m = 0.0;
    assert!(
        LoopComponents::new(c, LoopScene::default())
            .unwrap_err()
            .to_string()
            .contains("replan_dist_m")
    );
    let text = serde_json::to_string(&RoundConfig::default()).unwrap();
    let back: RoundConfig = serde_json::from_str(&text).unwrap();
    assert_eq!(back, RoundConfig::default());
    // The world's fields are the scene's, not the configuration's.
    for old in ["racket", "net_y_m"] {
        let e = serde_json::from_str::<RoundConfig>(&format!("{{\"{old}\": 1}}"));
        assert!(e.is_err(), "{old}");
    }
}

#[test]
fn every_component_reads_its_part_of_the_one_scene() {
    // A scene with another rest posture, held roll, shoulder and flight: the controller
    // holds the new rest and roll, the planner starts and ends there and plans for the new
    // shoulder, the return aim and the hit selection use the new gravity, and the round's
    // outcome judges returns at the new net.
    let mut scene = LoopScene::default();
    scene.arm.rest_q_rad[1] += 0.05;
    scene.arm.racket_roll_rad = 0.12;
    scene.arm.geometry.shoulder_in_world_m[2] = 1.25;
    scene.flight.g_mps2 = 9.6;
    scene.table.center_xy_m[1] = 1.6;
    let parts = LoopComponents::new(RoundConfig::default(), scene).unwrap();
    let plan_cfg = parts.planning.planner().config();
    assert_eq!(
        plan_cfg.rest_q_rad,
        [
            scene.arm.rest_q_rad[0],
            scene.arm.rest_q_rad[1],
            scene.arm.rest_q_rad[2]
        ]
    );
    assert_eq!(plan_cfg.geometry, scene.arm.geometry);
    assert_eq!(parts.planning.scene(), &scene);
    assert_eq!(parts.scene.net_y_m(), 1.6);
    let obs = lbic_runtime::messages::ObservationMsg {
        t_ns: 0,
        q_rad: scene.arm.rest_q_rad,
    };
    let cmd = parts.controller.step(
        &mut Default::default(),
        &obs,
        &Default::default(),
        &Default::default(),
        0,
    );
    assert_eq!(cmd.r_rad[..3], scene.arm.rest_q_rad[..3]);
    assert_eq!(cmd.r_rad[3], scene.arm.rest_q_rad[3] + 0.12);
    // The late-hit roll rule reads the scene's gravity: k g dt.
    let pred = lbic_runtime::messages::PredictionMsg {
        t_apex_ns: 0,
        ..Default::default()
    };
    let k = parts.planning.params().roll_per_fall_rad_s_per_m;
    let extra = parts.planning.roll_extra(&pred, 100_000_000);
    assert!((extra - k * 9.6 * 0.1).abs() < 1e-12, "{extra}");
}
