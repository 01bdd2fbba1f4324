//! Property tests (fixed seed): for random stable transfer functions with
//! delays, the lifted `Bu u + Bd d` equals a direct simulation of the
//! recursion, and the TfPlant never applies a command outside its limits.

use lbic_control::{LiftedModel, TfPlant, TfPlantConfig, TransferFunction};
use lbic_core::Plant;
use proptest::prelude::*;
use proptest::test_runner::TestRunner;

fn runner(cases: u32) -> TestRunner {
    lbic_core::testing::seeded_runner(cases, 42)
}

/// Denominator with real poles `p` (|p| < 1): prod (1 - p z^-1).
fn den_from_poles(poles: &[f64]) -> Vec<f64> {
    let mut den = vec![1.0];
    for &p in poles {
        let mut next = den.clone();
        next.push(0.0);
        for (i, &d) in den.iter().enumerate() {
            next[i + 1] -= p * d;
        }
        den = next;
    }
    den
}

#[test]
fn lifted_equals_recursion_for_random_models() {
    let strategy = (
        prop::collection::vec(-1.0f64..1.0, 1..5),
        prop::collection::vec(-0.99f64..0.99, 0..4),
        0usize..6,
        prop::collection::vec(-1.0f64..1.0, 40),
        prop::collection::vec(-1.0f64..1.0, 40),
    );
    runner(64)
        .run(&strategy, |(num, poles, delay, u, d)| {
            let tf = TransferFunction::new(num, den_from_poles(&poles), delay).unwrap();
            let q = u.len();
            let lm = LiftedModel::new(&tf, q).unwrap();
            let y = lm.predict(&vec![0.0; tf.state_dim()], &u, &d).unwrap();
            let mut u_ext = u.clone();
            u_ext.push(0.0);
            let mut d_ext = vec![0.0];
            d_ext.extend_from_slice(&d);
            let y_rec = tf.simulate_with_disturbance(&u_ext, &d_ext).unwrap();
            for i in 0..q {
                prop_assert!((y[i] - y_rec[i + 1]).abs() < 1e-9 * (1.0 + y_rec[i + 1].abs()));
            }
            // Toeplitz first columns are the matrices' first columns.
            for i in 0..q {
                prop_assert_eq!(lm.bu[(i, 0)], lm.bu_col[i]);
                prop_assert_eq!(lm.bd[(i, 0)], lm.bd_col[i]);
            }
            Ok(())
        })
        .unwrap();
}

#[test]
fn plant_commands_are_clipped_into_limits() {
    // A plant whose DoFs are pure one-step gains y_{k+1} = u_k exposes the applied command.
    let strategy = prop::collection::vec(prop::array::uniform4(-20000.0f64..20000.0), 1..30);
    runner(64)
        .run(&strategy, |cmds| {
            let unit = TransferFunction::new(vec![1.0], vec![1.0], 0).unwrap();
            let cfg = TfPlantConfig {
                noise_std_rad: [0.0; 4],
                rest_q_rad: [0.0; 4],
                ..TfPlantConfig::default()
            };
            let mut p = TfPlant::new([0, 1, 2, 3].map(|_| unit.clone()), cfg.clone()).unwrap();
            p.reset().unwrap();
            let mut expected_clips = [0u64; 4];
            for u in &cmds {
                let q = p.step(u).unwrap().q_rad;
                for i in 0..4 {
                    prop_assert!(q[i] >= cfg.u_min[i] && q[i] <= cfg.u_max[i]);
                    prop_assert_eq!(q[i], u[i].clamp(cfg.u_min[i], cfg.u_max[i]));
                    if u[i] < cfg.u_min[i] || u[i] > cfg.u_max[i] {
                        expected_clips[i] += 1;
                    }
                }
            }
            prop_assert_eq!(p.stats().clipped, expected_clips);
            Ok(())
        })
        .unwrap();
}
