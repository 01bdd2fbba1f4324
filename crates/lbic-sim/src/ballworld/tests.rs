//! Tests of the simulated ball world.

use super::*;
use lbic_ball::contact::ContactKind;

/// Statistics of the apex after the bounce for `n` launcher balls.
pub(crate) fn apex_stats(
    params: &BallWorldParams,
    n: u64,
    allow_miss: bool,
) -> Vec<(f64, [f64; 3], f64, f64)> {
    let mut out = Vec::new();
    for i in 0..n {
        let mut r_l = lbic_core::rng_for(7, &format!("ball{i}/launcher"));
        let mut r_t = lbic_core::rng_for(7, &format!("ball{i}/truth"));
        let launch = params.launcher.sample(&mut r_l);
        let truth = simulate_truth(&launch, &params.truth, None, &mut r_t).unwrap();
        let first = truth.events.first().unwrap();
        if allow_miss && (first.kind != ContactKind::Table || first.before.p.y > 1.57) {
            continue;
        }
        assert_eq!(
            first.kind,
            ContactKind::Table,
            "ball {i}: first contact {:?} at {:?}",
            first.kind,
            first.before.p
        );
        assert!(
            first.before.p.y < 1.57 && first.before.p.y > 0.2,
            "ball {i} bounces at y {}",
            first.before.p.y
        );
        let (t, s) = truth.apex_after_first_bounce().unwrap();
        let speed = s.v.norm();
        let rel = s.p - nalgebra::Vector3::new(0.0, 0.0, 1.21);
        let q0 = rel.y.atan2(rel.x).to_degrees();
        out.push((t, [s.p.x, s.p.y, s.p.z], speed, q0));
    }
    out
}

#[test]
fn re_aimed_launcher_spreads_wider_than_one_setting() {
    let q0_range = |launcher: LauncherParams| {
        let params = BallWorldParams {
            launcher,
            ..BallWorldParams::default()
        };
        let st = apex_stats(&params, 60, true);
        let (lo, hi) = st
            .iter()
            .fold((f64::MAX, f64::MIN), |a, s| (a.0.min(s.3), a.1.max(s.3)));
        (st.len(), lo, hi)
    };
    let (n1, lo1, hi1) = q0_range(LauncherParams::default());
    let (n, lo, hi) = q0_range(LauncherParams::paper_spread());
    println!(
        "one setting: q0 {lo1:.1}..{hi1:.1} deg; re-aimed: q0 {lo:.1}..{hi:.1} deg, {n} of 60 balls on the robot's half"
    );
    assert_eq!(
        n1, 60,
        "every ball of one setting bounces on the robot's half"
    );
    assert!(n >= 54, "{n} of 60 on the table");
    assert!(hi - lo > hi1 - lo1 + 5.0, "q0 {lo}..{hi} vs {lo1}..{hi1}");
    assert!(lo > -60.0 && hi < 75.0, "q0 {lo}..{hi}");
}

#[test]
fn launcher_balls_reach_the_arm_at_the_papers_times() {
    let params = BallWorldParams::default();
    let st = apex_stats(&params, 40, false);
    let mut ts: Vec<f64> = st.iter().map(|s| s.0).collect();
    ts.sort_by(f64::total_cmp);
    let med = ts[ts.len() / 2];
    let (
        mut dmin,
        mut dmax,
        mut below_min,
        mut below_max,
        mut q0min,
        mut q0max,
        mut vmin,
        mut vmax,
    ) = (
        f64::MAX,
        f64::MIN,
        f64::MAX,
        f64::MIN,
        f64::MAX,
        f64::MIN,
        f64::MAX,
        f64::MIN,
    );
    for (_, p, v, q0) in &st {
        let d = (p[0] * p[0] + p[1] * p[1] + (p[2] - 1.21).powi(2)).sqrt();
        dmin = dmin.min(d);
        dmax = dmax.max(d);
        below_min = below_min.min(1.21 - p[2]);
        below_max = below_max.max(1.21 - p[2]);
        q0min = q0min.min(*q0);
        q0max = q0max.max(*q0);
        vmin = vmin.min(*v);
        vmax = vmax.max(*v);
    }
    println!(
        "apex time {:.3}..{:.3} (median {med:.3}) s; distance {dmin:.3}..{dmax:.3} m; below shoulder {below_min:.3}..{below_max:.3} m; q0 {q0min:.1}..{q0max:.1} deg; speed {vmin:.2}..{vmax:.2} m/s",
        ts[0],
        ts[ts.len() - 1]
    );
    assert!(med > 0.85 && med < 0.96, "median apex time {med}");
    let (p10, p90) = (ts[ts.len() / 10], ts[ts.len() * 9 / 10]);
    // The paper's 43 balls (0.85-0.96 s) are a selection of reachable ones; the
    // recorded launchers' spread gives a somewhat wider range.
    assert!(p10 > 0.78 && p90 < 0.99, "apex time p10 {p10} p90 {p90}");
    // Within reach (0.78 m) but for the tail of the spread.
    assert!(dmin > 0.4 && dmax < 0.85, "distance {dmin}..{dmax}");
    assert!(
        below_min > 0.05 && below_max < 0.23,
        "below {below_min}..{below_max}"
    );
    // In front of the arm, on the +y side: the paper's -33..+30 deg would put the bounce
    // of the deepest balls before the table's near edge (module doc of the launcher).
    assert!(q0min > -35.0 && q0max < 50.0, "q0 {q0min}..{q0max}");
}

/// Runs the EKF over the samples captured up to `until_s` and predicts the apex.
fn predict_until(
    ball: &SimulatedBall,
    ekf: &lbic_ball::Ekf,
    until_s: f64,
) -> (lbic_ball::ApexPrediction, lbic_ball::EkfState) {
    let mut st = lbic_ball::EkfState::default();
    for m in ball.measurements.iter().filter(|m| m.t_s <= until_s) {
        ekf.update(&mut st, m.t_s, m.p_m);
    }
    let pred = lbic_ball::predict_apex(
        ekf.model(),
        &st.x,
        &st.p,
        st.t_s,
        st.has_bounced(),
        &lbic_ball::PredictParams::default(),
    )
    .unwrap();
    (pred, st)
}

#[test]
fn ekf_on_simulated_vision_predicts_the_true_apex() {
    let params = BallWorldParams::default();
    let ekf = lbic_ball::Ekf::new(
        lbic_ball::EkfParams::default(),
        lbic_ball::BallModel::default(),
    )
    .unwrap();
    let mut errs = [Vec::new(), Vec::new()];
    let (mut outliers_made, mut outliers_rejected, mut bad_accepted) = (0, 0, 0);
    for i in 0..12 {
        let ball = simulate_ball(&params, 11, i, None).unwrap();
        let tb = ball.truth.first_bounce().unwrap().t_s;
        let (t_apex, apex) = ball.truth.apex_after_first_bounce().unwrap();
        for (k, until) in [tb, tb - 0.2].into_iter().enumerate() {
            let (pred, st) = predict_until(&ball, &ekf, until);
            let d = ((pred.apex_m[0] - apex.p.x).powi(2)
                + (pred.apex_m[1] - apex.p.y).powi(2)
                + (pred.apex_m[2] - apex.p.z).powi(2))
            .sqrt();
            errs[k].push((
                d,
                (pred.t_apex_s - t_apex).abs(),
                pred.apex_cov_m2[0][0] + pred.apex_cov_m2[1][1] + pred.apex_cov_m2[2][2],
            ));
            if k == 0 {
                outliers_made += ball
                    .measurements
                    .iter()
                    .filter(|m| m.is_outlier && m.t_s <= until)
                    .count();
                outliers_rejected += st.counts.rejected_outlier;
                bad_accepted += st.counts.restarts_new_ball + st.counts.restarts_diverged;
            }
        }
    }
    for (k, e) in errs.iter_mut().enumerate() {
        e.sort_by(|a, b| a.0.total_cmp(&b.0));
        let med = e[e.len() / 2];
        println!(
            "from {}: apex error median {:.3} m (time {:.4} s), worst {:.3} m; predicted sd median {:.3} m",
            ["bounce", "0.2 s before"][k],
            med.0,
            med.1,
            e[e.len() - 1].0,
            med.2.sqrt()
        );
        // The filter's model (kd 0.1062, no spin) is not the truth's (kd 0.129,
        // Magnus with backspin): the error grows with the prediction horizon.
        assert!(med.0 < [0.05, 0.1][k], "median apex error {}", med.0);
        assert!(med.1 < 0.02, "median apex time error {}", med.1);
    }
    println!(
        "outliers generated {outliers_made}, rejected {outliers_rejected}, restarts {bad_accepted}"
    );
    assert!(outliers_rejected as usize >= outliers_made.saturating_sub(1));
}

#[test]
fn impact_fit_recovers_the_true_gamma_from_simulated_vision() {
    let mut params = BallWorldParams::default();
    params.truth.gamma_jitter_sd = 0.0;
    params.launcher.spin_radps = [0.0; 3];
    params.launcher.spin_sd_radps = [0.0; 3];
    params.vision.outlier_prob = 0.0;
    // Spread the launch directions so that the v- are not collinear.
    params.launcher.velocity_sd_mps = [0.4, 0.5, 0.3];
    let mut trs = Vec::new();
    for i in 0..30 {
        let b = simulate_ball(&params, 5, i, None).unwrap();
        let t = b.measurements.iter().map(|m| m.t_s).collect();
        let p = b.measurements.iter().map(|m| m.p_m).collect();
        trs.push(lbic_ball::Trajectory::from_samples(
            &format!("sim{i}"),
            lbic_ball::data::Layout::Aimy2023,
            t,
            p,
        ));
    }
    let opts = lbic_ball::FitOptions {
        segment: lbic_ball::segment::SegmentParams {
            flight: params.truth.flight,
            ..Default::default()
        },
        ..Default::default()
    };
    let rep = lbic_ball::fit_impact(&trs, &opts).unwrap();
    let truth = lbic_ball::params::rows_to_mat(&lbic_ball::params::FACTS_GAMMA);
    let err = (lbic_ball::params::rows_to_mat(&rep.gamma) - truth)
        .abs()
        .max();
    println!(
        "fit on simulated vision: used {} of 30, cond {:.1}, max entry error {err:.4}, Gamma {:.3?}",
        rep.used, rep.condition_number, rep.gamma
    );
    // Skipped balls are the ones the wide spread sends into the net or off the table.
    println!("skipped: {:?}", rep.skipped);
    assert!(rep.used >= 20);
    assert!(err < 0.05, "max entry error {err}");
}

#[test]
fn simulation_is_deterministic_per_seed() {
    let p = BallWorldParams::default();
    let a = simulate_ball(&p, 3, 0, None).unwrap();
    let b = simulate_ball(&p, 3, 0, None).unwrap();
    let c = simulate_ball(&p, 4, 0, None).unwrap();
    assert_eq!(a.measurements, b.measurements);
    assert_ne!(a.measurements, c.measurements);
    // Vision stamps increase and follow the rate; latency is applied.
    assert!(a.measurements.windows(2).all(|w| w[1].t_s > w[0].t_s));
    assert!(
        a.measurements
            .iter()
            .all(|m| (m.available_s - m.t_s - p.vision.latency_s).abs() < 1e-12)
    );
    let n_expected =
        ((a.truth.samples.last().unwrap().0 - p.vision.first_frame_s) * p.vision.rate_hz) as usize;
    assert!(a.measurements.len() < n_expected && a.measurements.len() > n_expected * 8 / 10);
}

#[test]
fn default_filter_is_conservative_on_the_simulated_world() {
    // The true world (kd 0.129, Magnus, Gamma jitter, 1.5 mm noise) is not the
    // filter's model; FACTS' Q and R (1 cm) are loose, so the normalised errors
    // must come out below their expected values (6 and 3), never far above.
    let params = BallWorldParams::default();
    let ekf = lbic_ball::Ekf::new(
        lbic_ball::EkfParams::default(),
        lbic_ball::BallModel::default(),
    )
    .unwrap();
    let (mut nees_sum, mut nis_sum, mut n) = (0.0, 0.0, 0usize);
    for i in 0..8 {
        let ball = simulate_ball(&params, 21, i, None).unwrap();
        let tb = ball.truth.first_bounce().unwrap().t_s;
        let mut st = lbic_ball::EkfState::default();
        for m in &ball.measurements {
            if let lbic_ball::UpdateOutcome::Accepted { nis } = ekf.update(&mut st, m.t_s, m.p_m) {
                if (m.t_s - tb).abs() < 0.02 || st.counts.accepted < 10 {
                    continue;
                }
                let truth = ball.truth.state_at(m.t_s).unwrap();
                let e = nalgebra::Vector6::new(
                    truth.p.x, truth.p.y, truth.p.z, truth.v.x, truth.v.y, truth.v.z,
                ) - st.x;
                nees_sum += (e.transpose() * st.p.try_inverse().unwrap() * e)[(0, 0)];
                nis_sum += nis;
                n += 1;
            }
        }
    }
    let (nees, nis) = (nees_sum / n as f64, nis_sum / n as f64);
    println!(
        "default filter on the simulated world: mean NEES {nees:.2} (6 if matched), mean NIS {nis:.3} (3 if matched), {n} samples"
    );
    assert!(nees < 6.0 && nis < 3.0);
}
