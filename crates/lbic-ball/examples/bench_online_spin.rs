//! Microseconds per prediction of the online spin predictor ([`lbic_ball::spin_online`]):
//! every recorded AIMY arc of the shared data folder (or, without it, 20 seeded synthetic
//! spinning balls) fed at its recorded rate (about 180 Hz) and predicted every third
//! sample (60 Hz), warm-started (the default) and, for comparison, fitted from scratch at
//! every tick. Prints mean, median and p99 per prediction and the share of 60 Hz periods
//! (16.7 ms) used.
//!
//! `cargo run --release -p lbic-ball --example bench_online_spin`

use std::time::Instant;

use lbic_ball::spin::{SpinModel, SpinState, rollout};
use lbic_ball::spin_online::{OnlineSpinParams, OnlineSpinState};

/// Sample times and positions of one arc.
type Arc = (Vec<f64>, Vec<[f64; 3]>);

fn arcs() -> (Vec<Arc>, f64, &'static str) {
    if let Some(dir) = lbic_core::data::shared_data_dir()
        && let Ok((trs, _)) = lbic_ball::load_dir(&dir.join("aimy_2023"), None)
        && !trs.is_empty()
    {
        let arcs = trs.into_iter().map(|t| (t.t_s, t.p_m)).collect();
        return (arcs, 0.7597, "recorded AIMY arcs");
    }
    let model = SpinModel::default();
    let arcs = (0..20)
        .map(|i| {
            let s = SpinState {
                t_s: 0.0,
                p: [0.0, 0.0, 1.1],
                v: [5.0, 0.0, 1.5],
                w: [0.0, -250.0 + 25.0 * i as f64, 0.0],
            };
            let ts: Vec<f64> = (0..180).map(|k| k as f64 / 180.0).collect();
            let f = rollout(&model, &s, 0.795, &ts, 0.001, 2.0);
            (ts, f.at)
        })
        .collect();
    (arcs, 0.795, "synthetic arcs (no data folder)")
}

fn run(arcs: &[Arc], p: &OnlineSpinParams) -> (Vec<f64>, usize) {
    let mut us = Vec::new();
    let mut failed = 0;
    for (ts, ps) in arcs {
        let mut st = OnlineSpinState::default();
        for (k, (&t, &x)) in ts.iter().zip(ps).enumerate() {
            st.push(p, t, x);
            if k % 3 == 2 && st.len() >= p.min_samples {
                let t0 = Instant::now();
                let r = st.predict(p);
                us.push(t0.elapsed().as_secs_f64() * 1e6);
                failed += r.is_err() as usize;
            }
        }
    }
    (us, failed)
}

fn main() {
    let (arcs, plane, what) = arcs();
    let model = SpinModel {
        restitution: 0.962,
        friction: 0.272,
        km: 0.00181,
        kd_per_m: 0.12,
        ..SpinModel::default()
    };
    let warm = OnlineSpinParams {
        model,
        plane_z_m: plane,
        ..OnlineSpinParams::default()
    };
    let cold = OnlineSpinParams {
        full_refit_every: 1,
        ..warm
    };
    println!("{} {what}", arcs.len());
    for (name, p) in [
        ("warm-started (default)", warm),
        ("from scratch every tick", cold),
    ] {
        let (mut us, failed) = run(&arcs, &p);
        us.sort_by(f64::total_cmp);
        let n = us.len();
        let mean = us.iter().sum::<f64>() / n as f64;
        println!(
            "{name:26} {n} predictions ({failed} without apex): mean {mean:.0} us, median {:.0} us, p99 {:.0} us, max {:.0} us; {:.1} % of a 60 Hz period (mean)",
            us[n / 2],
            us[(n - 1) * 99 / 100],
            us[n - 1],
            mean / 16_667.0 * 100.0
        );
    }
}
