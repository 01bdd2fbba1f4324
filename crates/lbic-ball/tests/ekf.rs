//! EKF consistency against a simulated truth that follows the filter's own
//! assumptions, and rejection of bad measurements.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use lbic_ball::ekf::{EkfCounts, ReinitReason, RejectReason};
use lbic_ball::{BallModel, Ekf, EkfParams, EkfState, UpdateOutcome};
use nalgebra::{Matrix6, Vector3, Vector6};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, Normal};

fn consistent_params(noise_sd: f64, q_acc: f64) -> EkfParams {
    EkfParams {
        q_pos_m2: 0.0,
        q_vel_m2ps2: 0.0,
        q_acc_m2ps3: q_acc,
        r_m2: noise_sd * noise_sd,
        bounce_q_factor: 1.0,
        gate_chi2: 1e9,
        ..EkfParams::default()
    }
}

/// Draws a sample of N(0, Q) for the white-acceleration Q of one step.
fn process_noise(q: &Matrix6<f64>, rng: &mut StdRng) -> Vector6<f64> {
    let l = q.cholesky().map(|c| c.l()).unwrap_or_else(Matrix6::zeros);
    let n = Normal::new(0.0, 1.0).unwrap();
    let e = Vector6::from_fn(|_, _| n.sample(rng));
    l * e
}

#[test]
fn nees_and_nis_match_their_expected_values_through_the_bounce() {
    let noise_sd = 0.0015;
    let q_acc = 0.05;
    let params = consistent_params(noise_sd, q_acc);
    let model = BallModel::default();
    let ekf = Ekf::new(params, model).unwrap();
    let dt = 1.0 / 180.0;
    let mut rng = StdRng::seed_from_u64(42);
    let n = Normal::new(0.0, noise_sd).unwrap();
    let (mut nees_sum, mut nis_sum, mut count, mut bounces) = (0.0, 0.0, 0usize, 0u64);
    let mut near_bounce_max_nis: f64 = 0.0;
    for run in 0..40 {
        let mut x = Vector6::new(0.1 + 0.01 * run as f64, 2.6, 1.15, 0.1, -4.2, 0.6);
        let mut st = EkfState::default();
        let mut k_bounce = usize::MAX;
        let mut per_step = Vec::with_capacity(110);
        for k in 0..110 {
            let t = k as f64 * dt;
            if k > 0 {
                let step = model.propagate(&x, t - dt, dt);
                if step.bounce_t_s.is_some() {
                    k_bounce = k;
                }
                x = step.x + process_noise(&params.process_noise(dt, false), &mut rng);
            }
            let z = [
                x[0] + n.sample(&mut rng),
                x[1] + n.sample(&mut rng),
                x[2] + n.sample(&mut rng),
            ];
            let out = ekf.update(&mut st, t, z);
            if let UpdateOutcome::Accepted { nis } = out {
                let e = x - st.x;
                let nees = (e.transpose() * st.p.try_inverse().unwrap() * e)[(0, 0)];
                per_step.push((k, nees, nis));
            }
        }
        // The bounce is a discontinuity: in the step where only one of the truth
        // and the estimate has bounced, the error is the jump itself, which no
        // Gaussian covers; those steps (next to the true bounce) are left out.
        for (k, nees, nis) in per_step {
            if k >= 10 && k.abs_diff(k_bounce) > 1 {
                nees_sum += nees;
                nis_sum += nis;
                count += 1;
            } else if k >= 10 {
                near_bounce_max_nis = near_bounce_max_nis.max(nis);
            }
        }
        bounces += st.counts.bounces;
    }
    let (nees, nis) = (nees_sum / count as f64, nis_sum / count as f64);
    println!(
        "mean NEES {nees:.3} (expected 6), mean NIS {nis:.3} (expected 3), {count} samples, {bounces} bounces; max NIS next to a bounce {near_bounce_max_nis:.1}"
    );
    assert!(bounces >= 40, "every flight bounces");
    assert!((nees - 6.0).abs() < 0.6, "NEES {nees}");
    assert!((nis - 3.0).abs() < 0.3, "NIS {nis}");
}

fn tracking_state(ekf: &Ekf) -> (EkfState, f64) {
    let mut st = EkfState::default();
    let dt = 1.0 / 180.0;
    let mut t = 0.0;
    for k in 0..20 {
        t = k as f64 * dt;
        let z = [0.1, 2.6 - 4.0 * t, 1.1 + 0.5 * t - 4.901 * t * t];
        ekf.update(&mut st, t, z);
    }
    (st, t)
}

#[test]
fn bad_measurements_are_rejected_counted_and_leave_the_state_alone() {
    let ekf = Ekf::new(EkfParams::default(), BallModel::default()).unwrap();
    let (mut st, t) = tracking_state(&ekf);
    assert!(st.is_tracking());
    let snapshot = (st.x, st.p, st.t_s);
    let good = [0.1, 2.6 - 4.0 * t, 1.1];
    assert_eq!(
        ekf.update(&mut st, f64::NAN, good),
        UpdateOutcome::Rejected(RejectReason::NonFiniteTime)
    );
    assert_eq!(
        ekf.update(&mut st, t + 0.005, [f64::NAN, 0.0, 0.0]),
        UpdateOutcome::Rejected(RejectReason::NonFinitePosition)
    );
    assert_eq!(
        ekf.update(&mut st, t + 0.005, [f64::INFINITY, 0.0, 0.0]),
        UpdateOutcome::Rejected(RejectReason::NonFinitePosition)
    );
    assert!(matches!(
        ekf.update(&mut st, t - 0.01, good),
        UpdateOutcome::Rejected(RejectReason::TimeNotIncreasing { .. })
    ));
    assert!(matches!(
        ekf.update(&mut st, t, good),
        UpdateOutcome::Rejected(RejectReason::TimeNotIncreasing { .. })
    ));
    // 30 cm off the prediction: an outlier, not a new ball.
    let (xp, _, _) = ekf.predict_to(&st, t + 1.0 / 180.0);
    let out = ekf.update(&mut st, t + 1.0 / 180.0, [xp[0] + 0.3, xp[1], xp[2]]);
    assert!(
        matches!(out, UpdateOutcome::Rejected(RejectReason::Outlier { .. })),
        "{out:?}"
    );
    assert_eq!((st.x, st.p, st.t_s), snapshot);
    assert_eq!(
        st.counts,
        EkfCounts {
            accepted: st.counts.accepted,
            rejected_non_finite_time: 1,
            rejected_non_finite_position: 2,
            rejected_time_not_increasing: 2,
            rejected_outlier: 1,
            ..EkfCounts::default()
        }
    );
    assert_eq!(st.counts.rejected(), 6);
    // Tracking continues with a good sample afterwards.
    let t2 = t + 2.0 / 180.0;
    let (xp, _, _) = ekf.predict_to(&st, t2);
    assert!(matches!(
        ekf.update(&mut st, t2, [xp[0], xp[1], xp[2]]),
        UpdateOutcome::Accepted { .. }
    ));
}

#[test]
fn a_jump_starts_a_new_ball_and_a_long_gap_loses_the_ball() {
    let ekf = Ekf::new(EkfParams::default(), BallModel::default()).unwrap();
    let (mut st, t) = tracking_state(&ekf);
    let out = ekf.update(&mut st, t + 0.005, [0.1, 0.5, 1.0]);
    assert!(
        matches!(out, UpdateOutcome::Restarted(ReinitReason::NewBall { jump_m }) if jump_m > 1.0),
        "{out:?}"
    );
    assert!(!st.is_tracking() && st.counts.restarts_new_ball == 1);
    let (mut st, t) = tracking_state(&ekf);
    let gap = 21.0 / 180.0;
    let out = ekf.update(&mut st, t + gap, [0.1, 2.6 - 4.0 * (t + gap), 1.0]);
    assert!(
        matches!(out, UpdateOutcome::Restarted(ReinitReason::LongGap { .. })),
        "{out:?}"
    );
    assert_eq!(st.counts.restarts_gap, 1);
    // 19 missing samples (gap of 20 periods) is still the same ball.
    let (mut st, t) = tracking_state(&ekf);
    let gap = 20.0 / 180.0 - 1e-6;
    let (xp, _, _) = ekf.predict_to(&st, t + gap);
    assert!(matches!(
        ekf.update(&mut st, t + gap, [xp[0], xp[1], xp[2]]),
        UpdateOutcome::Accepted { .. }
    ));
}

#[test]
fn garbage_never_corrupts_the_state() {
    let ekf = Ekf::new(EkfParams::default(), BallModel::default()).unwrap();
    let cfg = Config {
        cases: 64,
        rng_algorithm: RngAlgorithm::ChaCha,
        failure_persistence: None,
        ..Config::default()
    };
    let mut runner =
        TestRunner::new_with_rng(cfg, TestRng::from_seed(RngAlgorithm::ChaCha, &[7; 32]));
    let sample = (
        prop_oneof![
            Just(f64::NAN),
            Just(f64::INFINITY),
            -0.1..0.02f64,
            0.0..0.2f64
        ],
        prop::array::uniform3(prop_oneof![Just(f64::NAN), -5.0..5.0f64, Just(1e300)]),
    );
    runner
        .run(&prop::collection::vec(sample, 1..60), |seq| {
            let mut st = EkfState::default();
            let mut t = 0.0;
            for (dt, z) in seq {
                t += dt;
                let _ = ekf.update(&mut st, t, z);
                if st.is_tracking() {
                    prop_assert!(st.x.iter().all(|v| v.is_finite()));
                    prop_assert!(
                        (st.p - st.p.transpose()).abs().max() < 1e-9 * (1.0 + st.p.abs().max())
                    );
                    prop_assert!(st.p.cholesky().is_some(), "P not positive definite");
                }
            }
            Ok(())
        })
        .unwrap();
    let _ = Vector3::<f64>::zeros();
}
