//! Speed figures of the hot paths on this machine (`lbic bench`; keys end in their unit:
//! `_ns`, `_us`, `_ms`, `_s`, or name a ratio). Wall-clock medians: build with `--release`
//! for meaningful numbers. No test asserts on them.

use std::time::Instant;

use anyhow::{Context, Result};
use lbic_plan::{HitTarget, PlanConfig, Planner};
use lbic_policy::{LabelledReference, NetConfig, Policy, TrainConfig, train};

use crate::plant::{PlantKind, make_plant};

/// Median wall time of `f` over `reps` calls, in seconds.
pub fn median_s(reps: usize, mut f: impl FnMut()) -> f64 {
    let mut t: Vec<f64> = (0..reps.max(1))
        .map(|_| {
            let t0 = Instant::now();
            f();
            t0.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

/// The groups of figures, in the order [`all`] measures them.
pub const GROUPS: [&str; 6] = ["sysid", "plan", "ball", "ilc", "policy", "sim"];

/// Every speed figure as (key, value) pairs, each timed call repeated about `reps` times.
pub fn all(reps: usize) -> Result<Vec<(String, f64)>> {
    groups(reps, &GROUPS)
}

/// The figures of the named groups ([`GROUPS`]; an unknown name is an error).
pub fn groups(reps: usize, names: &[&str]) -> Result<Vec<(String, f64)>> {
    let mut v = Vec::new();
    for name in names {
        match *name {
            "sysid" => v.extend(sysid(reps)?),
            "plan" => v.extend(plan(reps)?),
            "ball" => v.extend(ball(reps)?),
            "ilc" => v.extend(crate::ilc::bench_ilc_ms(reps)?),
            "policy" => v.extend(policy(reps)?),
            "sim" => v.extend(sim()?),
            other => anyhow::bail!(
                "unknown bench group {other:?} (expected one of {})",
                GROUPS.join(", ")
            ),
        }
    }
    Ok(v)
}

/// Speed-ups of `lbic` over its peers: `(key, figure, peer)`, the ratio `peer / figure`
/// (both times, same unit), present when both were measured (in process or read from the
/// peer scripts' JSON under `scripts/bench/`).
pub const PEER_RATIOS: [(&str, &str, &str); 7] = [
    (
        "ilc_speedup_vs_direct",
        "ilc_update_ms",
        "ilc_update_direct_ms",
    ),
    (
        "ilc_speedup_vs_numpy_inverse",
        "ilc_update_ms",
        "ilc_update_numpy_inverse_ms",
    ),
    (
        "ilc_speedup_vs_numpy_cholesky",
        "ilc_update_ms",
        "ilc_update_numpy_cholesky_ms",
    ),
    (
        "ilc_speedup_vs_numpy_spectral",
        "ilc_update_ms",
        "ilc_update_numpy_spectral_ms",
    ),
    (
        "plan_speedup_vs_numpy_solves",
        "plan_us",
        "plan_numpy_solves_us",
    ),
    (
        "plan_speedup_vs_numpy_full",
        "plan_us",
        "plan_numpy_full_us",
    ),
    (
        "train_epoch_speedup_vs_torch",
        "train_epoch_s",
        "train_epoch_torch_s",
    ),
];

/// The [`PEER_RATIOS`] whose figure and peer are both in `figures`.
pub fn peer_ratios(figures: &[(String, f64)]) -> Vec<(String, f64)> {
    let get = |k: &str| figures.iter().find(|(n, _)| n == k).map(|(_, v)| *v);
    PEER_RATIOS
        .iter()
        .filter_map(|(key, fig, peer)| match (get(fig), get(peer)) {
            (Some(a), Some(b)) if a > 0.0 => Some(((*key).to_string(), b / a)),
            _ => None,
        })
        .collect()
}

/// `tf_plant_step_ns` (one 10 ms step of the set-A plant) and `sysid_setA_quick_s` (a
/// 3 x 3 identification of all DoFs of the set-A plant).
pub fn sysid(reps: usize) -> Result<Vec<(String, f64)>> {
    let mut plant = make_plant(PlantKind::SetA, 0)?;
    plant.reset()?;
    let u = [100.0, -100.0, 50.0, 0.0];
    let n = 10_000;
    let per_step = median_s(reps.clamp(1, 20), || {
        for _ in 0..n {
            let _ = plant.step(&u);
        }
    }) / n as f64;
    let cfg = lbic_control::sysid::SysidConfig {
        signals: 3,
        periods: 3,
        ..lbic_control::sysid::SysidConfig::default()
    };
    let t0 = Instant::now();
    lbic_control::identify(plant.as_mut(), &cfg, &mut |_| {})?;
    let quick = t0.elapsed().as_secs_f64();
    Ok(vec![
        ("tf_plant_step_ns".into(), per_step * 1e9),
        ("sysid_setA_quick_s".into(), quick),
    ])
}

/// `plan_us`: one full interception plan (segment solves, 100 Hz sampling through the IK,
/// limit checks) to a paper-like target; `replan_us`: one re-plan from t = 0.3 s of that
/// plan towards a target moved by 3 cm and 10 ms; `aim_roll_us`: the return aim's roll for
/// a hit at that target (81 forecast returns, `lbic_runtime::aim::ReturnAim::best_roll`),
/// which the 30 Hz planner adds to each plan.
pub fn plan(reps: usize) -> Result<Vec<(String, f64)>> {
    let planner = Planner::new(PlanConfig::default())?;
    let target = HitTarget {
        point_world_m: [0.65, 0.25, 1.07],
        t_hit_s: 0.9,
    };
    let moved = HitTarget {
        point_world_m: [0.67, 0.27, 1.06],
        t_hit_s: 0.91,
    };
    let plan = planner.plan(&target)?;
    planner.replan(&plan.cylinder, 0.3, Some(&moved))?;
    let n = reps.max(1) * 10;
    let plan_s = median_s(n, || {
        let _ = std::hint::black_box(planner.plan(std::hint::black_box(&target)));
    });
    let replan_s = median_s(n, || {
        let _ = std::hint::black_box(planner.replan(&plan.cylinder, 0.3, Some(&moved)));
    });
    let aim = lbic_runtime::aim::ReturnAim::default();
    let scene = lbic_runtime::LoopScene::default();
    let p = target.point_world_m;
    let q0 = p[1].atan2(p[0]);
    let v_r = [-5.0 * q0.sin(), 5.0 * q0.cos(), 0.0];
    let v_b = [0.0, -3.5, -0.3];
    let aim_s = median_s(reps.max(1), || {
        let _ = std::hint::black_box(aim.best_roll(&scene, &p, &v_b, &v_r));
    });
    Ok(vec![
        ("plan_us".into(), plan_s * 1e6),
        ("replan_us".into(), replan_s * 1e6),
        ("aim_roll_us".into(), aim_s * 1e6),
    ])
}

/// `ball_predict_us`: one 60 Hz interception prediction (the apex after the bounce with
/// its uncertainty) from a filter state on a simulated flight; `ekf_update_us`: one EKF
/// measurement update.
pub fn ball(reps: usize) -> Result<Vec<(String, f64)>> {
    use lbic_ball::{BallModel, Ekf, EkfParams, EkfState, PredictParams};
    use nalgebra::{Matrix6, Vector6};
    let model = BallModel::default();
    // A ball 0.2 s before its bounce, flying towards the robot.
    let x = Vector6::new(0.0, 2.3, 1.15, 0.0, -3.6, 0.2);
    let p = Matrix6::from_diagonal(&Vector6::new(1e-5, 1e-5, 1e-5, 1e-2, 1e-2, 1e-2));
    let pp = PredictParams::default();
    lbic_ball::predict_apex(&model, &x, &p, 0.0, false, &pp)
        .context("benchmark prediction failed")?;
    let predict_s = median_s(reps, || {
        let _ = std::hint::black_box(lbic_ball::predict_apex(&model, &x, &p, 0.0, false, &pp));
    });
    let ekf = Ekf::new(EkfParams::default(), model)?;
    let mut st = EkfState::default();
    let n = 2000;
    let update_s = median_s(reps.clamp(1, 50), || {
        st = EkfState::default();
        for k in 0..n {
            let t = k as f64 / 180.0;
            let _ = ekf.update(&mut st, t, [0.0, 3.0 - 4.0 * t, 1.2 + t * (1.0 - 4.9 * t)]);
        }
    }) / n as f64;
    Ok(vec![
        ("ball_predict_us".into(), predict_s * 1e6),
        ("ekf_update_us".into(), update_s * 1e6),
    ])
}

/// A planner reference (relative, rad) for the benches.
fn bench_reference() -> Result<Vec<[f64; 3]>> {
    let planner = Planner::new(PlanConfig::default())?;
    let plan = planner.plan(&HitTarget {
        point_world_m: [0.65, 0.25, 1.07],
        t_hit_s: 0.9,
    })?;
    Ok(plan.reference.samples.iter().map(|s| s.q_rel_rad).collect())
}

/// `cnn_feedforward_ms` (feedforward of one whole reference of about 260 samples, three
/// networks of the FACTS architecture with F = 3, median over `reps`) and `train_epoch_s`
/// (one training epoch on 30 references of inverse-model labels, one reference per batch,
/// plus the validation pass on one reference; the median over up to 5 epochs, building
/// the networks not included; `train_epoch_windows` the windows per epoch).
pub fn policy(reps: usize) -> Result<Vec<(String, f64)>> {
    let y = bench_reference()?;
    let net = NetConfig::default();
    let w = (0..3)
        .map(|d| lbic_policy::NetWeights::init(&net, d))
        .collect();
    let policy = Policy::new(w, lbic_policy::Normalisation::default())?;
    policy.feedforward(&y)?;
    let ff_s = median_s(reps.max(1), || {
        let _ = std::hint::black_box(policy.feedforward(std::hint::black_box(&y)));
    });
    let u = crate::labels::store::inverse_model_labels(&y);
    let r = LabelledReference {
        name: "bench".into(),
        y_rel_rad: y.clone(),
        u_star: u,
    };
    let train_refs: Vec<LabelledReference> = vec![r.clone(); 30];
    // Epochs alone: the time between consecutive epoch reports (each epoch's training pass
    // and its validation pass on one reference), after the first epoch (which also builds
    // the networks, the optimiser and the windows); median over `epochs - 1` epochs.
    let epochs = reps.clamp(2, 6);
    let cfg = TrainConfig {
        max_epochs: epochs,
        patience: epochs + 1,
        ..TrainConfig::default()
    };
    let mut stamps = Vec::with_capacity(epochs);
    train(&cfg, &train_refs, std::slice::from_ref(&r), &mut |_| {
        stamps.push(Instant::now())
    })?;
    let mut per: Vec<f64> = stamps
        .windows(2)
        .map(|w| (w[1] - w[0]).as_secs_f64())
        .collect();
    per.sort_by(f64::total_cmp);
    let epoch_s = per.get(per.len() / 2).copied().unwrap_or(f64::NAN);
    Ok(vec![
        ("cnn_feedforward_ms".into(), ff_s * 1e3),
        ("train_epoch_s".into(), epoch_s),
        ("train_epoch_windows".into(), (30 * y.len()) as f64),
    ])
}

/// `sim_realtime_factor`: simulated seconds per wall second of the PAM arm simulator (its
/// default, calibrated configuration) on one core: the median of five rounds of 12 s of
/// simulated time each (60 s in all, each round from rest), so that a time slice lost to
/// another process spoils one round, not the figure; `sim_realtime_factor_min` and
/// `_max` are the slowest and the fastest round.
pub fn sim() -> Result<Vec<(String, f64)>> {
    let cfg = lbic_sim::arm::ArmSimConfig::default();
    let (rounds, round_s) = (5, 12.0);
    let mut factors = Vec::with_capacity(rounds);
    for _ in 0..rounds {
        let t0 = Instant::now();
        std::hint::black_box(lbic_sim::arm::bench_workload(&cfg, round_s)?);
        factors.push(round_s / t0.elapsed().as_secs_f64());
    }
    factors.sort_by(f64::total_cmp);
    Ok(vec![
        ("sim_realtime_factor".into(), factors[rounds / 2]),
        ("sim_realtime_factor_min".into(), factors[0]),
        ("sim_realtime_factor_max".into(), factors[rounds - 1]),
    ])
}
