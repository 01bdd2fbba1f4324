//! Times "one 60 Hz prediction": [`lbic_ball::predict_apex`] from a filter state
//! 0.2 s before the bounce (13 roll-outs through the bounce to the apex), and one
//! EKF update (the 180 Hz call).
//!
//! Also the spin model's prediction ([`lbic_ball::spin`]): the spin arc fitted on the
//! last 0.6 s of samples (108 at 180 Hz) and the roll-out through the physical bounce
//! to the apex.
//!
//! `cargo run --release -p lbic-ball --example bench_predict`

use std::time::Instant;

use lbic_ball::{BallModel, Ekf, EkfParams, EkfState, PredictParams, predict_apex};
use nalgebra::{Matrix6, Vector6};

fn main() {
    let model = BallModel::default();
    let x = Vector6::new(0.0, 2.3, 1.15, 0.0, -3.6, 0.2);
    let p = Matrix6::from_diagonal(&Vector6::new(1e-5, 1e-5, 1e-5, 1e-2, 1e-2, 1e-2));
    let pp = PredictParams::default();
    let n = 2000;
    let mut sink = 0.0;
    let t0 = Instant::now();
    for _ in 0..n {
        if let Ok(r) = predict_apex(&model, &x, &p, 0.0, false, &pp) {
            sink += r.t_apex_s;
        }
    }
    let per = t0.elapsed().as_secs_f64() / n as f64;
    println!(
        "predict_apex (with cubature uncertainty): {:.1} us per call ({:.2} % of a 60 Hz period)",
        per * 1e6,
        per * 60.0 * 100.0
    );
    let pp0 = PredictParams {
        with_uncertainty: false,
        ..pp
    };
    let t0 = Instant::now();
    for _ in 0..n {
        if let Ok(r) = predict_apex(&model, &x, &p, 0.0, false, &pp0) {
            sink += r.t_apex_s;
        }
    }
    println!(
        "predict_apex (mean only): {:.1} us per call",
        t0.elapsed().as_secs_f64() / n as f64 * 1e6
    );
    let ekf = match Ekf::new(EkfParams::default(), BallModel::default()) {
        Ok(e) => e,
        Err(e) => {
            eprintln!("{e}");
            return;
        }
    };
    let mut st = EkfState::default();
    let m = 20_000;
    let t0 = Instant::now();
    for k in 0..m {
        let t = k as f64 / 180.0;
        let tt = t % 0.5;
        ekf.update(
            &mut st,
            t,
            [0.0, 2.3 - 3.6 * tt, 1.15 + 0.2 * tt - 4.9 * tt * tt],
        );
    }
    println!(
        "EKF update: {:.2} us per call (sink {sink:.1})",
        t0.elapsed().as_secs_f64() / m as f64 * 1e6
    );
    spin_bench();
}

fn spin_bench() {
    use lbic_ball::spin::{SpinFitOptions, SpinModel, SpinState, fit_spin_arc, rollout};
    let model = SpinModel::default();
    let s0 = SpinState {
        t_s: 0.0,
        p: [0.0, 0.0, 1.2],
        v: [4.5, 0.05, 1.0],
        w: [0.0, -60.0, 5.0],
    };
    let ts: Vec<f64> = (0..108).map(|k| k as f64 / 180.0).collect();
    let f = rollout(&model, &s0, 0.76, &ts, 0.001, 1.0);
    let ps = f.at;
    let n = 300;
    let mut sink = 0.0;
    let t0 = Instant::now();
    for _ in 0..n {
        if let Some(arc) = fit_spin_arc(&ts, &ps, &SpinFitOptions::default()) {
            let st = arc.state(model.km);
            let r = rollout(&model, &st, 0.76, &[], 0.002, 2.0);
            sink += r.apex.map_or(0.0, |a| a.0);
        }
    }
    println!(
        "spin model: arc fit (108 samples) + roll-out to the apex: {:.1} us per prediction (sink {sink:.1})",
        t0.elapsed().as_secs_f64() / n as f64 * 1e6
    );
}
