//! Closed-loop tests of the ILC on linear plants.

use super::*;
use crate::plant::{TfPlant, TfPlantConfig};
use crate::presets::{set_a, set_b};
use lbic_core::{Observation, PlantError, PlantStats};

/// A linear plant (nominal transfer functions) with a fixed, repeatable input
/// disturbance `w_k` added to every command.
struct InputDisturbed {
    inner: TfPlant,
    w: Vec<[f64; NUM_DOFS]>,
    k: usize,
}

impl Plant for InputDisturbed {
    fn reset(&mut self) -> Result<Observation, PlantError> {
        self.k = 0;
        self.inner.reset()
    }
    fn step(&mut self, u: &[f64; NUM_DOFS]) -> Result<Observation, PlantError> {
        let w = self.w.get(self.k).copied().unwrap_or([0.0; NUM_DOFS]);
        self.k += 1;
        let v: [f64; NUM_DOFS] = std::array::from_fn(|i| u[i] + w[i]);
        self.inner.step(&v)
    }
    fn rest_q_rad(&self) -> [f64; NUM_DOFS] {
        self.inner.rest_q_rad()
    }
    fn stats(&self) -> PlantStats {
        self.inner.stats()
    }
    fn name(&self) -> String {
        "input-disturbed".into()
    }
}

fn wide_plant_config(noise: f64) -> TfPlantConfig {
    TfPlantConfig {
        noise_std_rad: [noise; NUM_DOFS],
        u_min: [-1e7; NUM_DOFS],
        u_max: [1e7; NUM_DOFS],
        ..TfPlantConfig::default()
    }
}

/// Smooth bump references (rest at both ends, exactly at rest for the first five
/// samples, which a delayed model cannot influence), lifted (index i at time i+1).
fn bump_reference(q: usize, amp: [f64; 3]) -> Vec<Vec<f64>> {
    let lead = 5;
    (0..3)
        .map(|d| {
            (0..q)
                .map(|i| {
                    let s = (i + 1).saturating_sub(lead) as f64 / (q - lead) as f64;
                    amp[d] * (0.5 - 0.5 * (std::f64::consts::TAU * s).cos()).powi(2)
                })
                .collect()
        })
        .collect()
}

fn disturbance(q: usize) -> Vec<[f64; NUM_DOFS]> {
    (0..q + 1)
        .map(|k| {
            let t = k as f64 * 0.01;
            [
                200.0 + 150.0 * (3.0 * t).sin(),
                -120.0 + 80.0 * (5.0 * t).cos(),
                90.0 * (2.0 * t).sin(),
                50.0,
            ]
        })
        .collect()
}

/// A filter that trusts the (noise-free) measurement: K -> Bd^{-1}.
fn exact_config() -> IlcConfig {
    IlcConfig {
        iterations: 8,
        sigma_d2: [1e-4; 3],
        sigma_w2: [0.0; 3],
        sigma_y2: [1e-16; 3],
        sigma_02: [1e-4; 3],
        u_min: [-1e6; NUM_DOFS],
        u_max: [1e6; NUM_DOFS],
        dof3: Dof3Hold::Zero,
        converged_rad: 1e-12,
        ..IlcConfig::default()
    }
}

#[test]
fn converges_to_machine_precision_on_nominal_plus_input_disturbance() {
    let q = 150;
    let y_des = bump_reference(q, [0.3, 0.25, -0.2]);
    for models in [set_a(), set_b()] {
        let inner = TfPlant::new(models.clone(), wide_plant_config(0.0)).unwrap();
        let mut plant = InputDisturbed {
            inner,
            w: disturbance(q),
            k: 0,
        };
        // Set B has delays (2, 2, 3): its first nd outputs cannot follow the reference;
        // the bump reference is exactly zero there.
        let ilc = Ilc::new(&exact_config(), &models, &y_des).unwrap();
        let run = ilc.run(&mut plant, &mut |_| {}).unwrap();
        let e = run.error_history_rad();
        assert!(e[0] > 1e-3, "first trial should be off: {e:?}");
        assert!(
            matches!(run.outcome, IlcOutcome::Converged { iteration } if iteration <= 4),
            "{:?} {e:?}",
            run.outcome
        );
        assert!(*e.last().unwrap() < 1e-12, "{e:?}");
        assert_eq!(run.star, run.iterations.len() - 1);
        assert_eq!(run.plant_steps, (run.iterations.len() * q) as u64);
    }
}

#[test]
fn table_1_defaults_learn_on_a_noisy_linear_plant_inside_the_limits() {
    let q = 200;
    // DoF1 admits only +1800 units upwards; keep its bump small enough to stay unclipped.
    let y_des = bump_reference(q, [0.4, 0.1, -0.3]);
    let models = set_a();
    let (lo, hi) = (IlcConfig::default().u_min, IlcConfig::default().u_max);
    let cfg = TfPlantConfig {
        noise_std_rad: [1e-4; NUM_DOFS],
        u_min: lo,
        u_max: hi,
        seed: 4,
        ..TfPlantConfig::default()
    };
    let mut plant = InputDisturbed {
        inner: TfPlant::new(models.clone(), cfg).unwrap(),
        w: disturbance(q),
        k: 0,
    };
    let ilc_cfg = IlcConfig {
        iterations: 12,
        ..IlcConfig::default()
    };
    let ilc = Ilc::new(&ilc_cfg, &models, &y_des).unwrap();
    let mut seen = 0;
    let run = ilc
        .run(&mut plant, &mut |p| {
            assert_eq!(p.iteration, seen);
            seen += 1;
        })
        .unwrap();
    assert_eq!(run.outcome, IlcOutcome::IterationLimit);
    let e = run.error_history_rad();
    let per: Vec<[f64; 3]> = run.iterations.iter().map(|r| r.rms_rad).collect();
    assert!(e[11] < 0.1 * e[0], "{e:?} {per:?}");
    // Every command the ILC sent was inside the limits: the plant never had to clip.
    assert_eq!(plant.stats().clipped, [0; NUM_DOFS]);
    for r in &run.iterations {
        for i in 0..3 {
            assert!(r.u[i].iter().all(|&v| v >= lo[i] && v <= hi[i]));
        }
    }
    let expect_time = 12.0 * (q as f64 * 0.01 + 1.5);
    assert!((run.robot_time_s - expect_time).abs() < 1e-9);
}

#[test]
fn unreachable_reference_is_clipped_not_sent_out_of_limits() {
    let q = 100;
    let y_des = bump_reference(q, [3.0, -3.0, 3.0]);
    let models = set_a();
    let c = IlcConfig {
        iterations: 4,
        ..IlcConfig::default()
    };
    let plant_cfg = TfPlantConfig {
        u_min: c.u_min,
        u_max: c.u_max,
        ..TfPlantConfig::default()
    };
    let mut plant = TfPlant::new(models.clone(), plant_cfg).unwrap();
    let ilc = Ilc::new(&c, &models, &y_des).unwrap();
    let run = ilc.run(&mut plant, &mut |_| {}).unwrap();
    assert!(run.iterations.iter().any(|r| r.clipped > 0));
    assert_eq!(plant.stats().clipped, [0; NUM_DOFS]);
}

#[test]
fn gain_mismatch_diverges_and_keeps_the_best_iterate() {
    let q = 100;
    let y_des = bump_reference(q, [0.05, 0.05, 0.05]);
    let nominal = set_a();
    // True plant has three times the nominal gain: u_{k+1} - u* = -2 (u_k - u*).
    let tripled: [TransferFunction; 4] = std::array::from_fn(|i| {
        let m = &nominal[i];
        TransferFunction::new(
            m.num().iter().map(|b| 3.0 * b).collect(),
            m.den().to_vec(),
            m.delay(),
        )
        .unwrap()
    });
    let mut plant = TfPlant::new(tripled, wide_plant_config(0.0)).unwrap();
    let cfg = IlcConfig {
        iterations: 20,
        ..exact_config()
    };
    let ilc = Ilc::new(&cfg, &nominal, &y_des).unwrap();
    let run = ilc.run(&mut plant, &mut |_| {}).unwrap();
    match run.outcome {
        IlcOutcome::Diverged {
            at_iteration,
            best_iteration,
        } => {
            assert_eq!(at_iteration, 5);
            assert_eq!(best_iteration, 0);
        }
        o => panic!("expected divergence, got {o:?}"),
    }
    assert_eq!(run.star, 0);
    assert_eq!(run.iterations.len(), 6);
}

#[test]
fn rejects_bad_inputs_by_name() {
    let models = set_a();
    let e = Ilc::new(
        &IlcConfig::default(),
        &models,
        &[vec![0.0; 5], vec![0.0; 4], vec![0.0; 5]],
    )
    .unwrap_err();
    assert!(e.to_string().contains("DoF1"), "{e}");
    let e = Ilc::new(
        &IlcConfig::default(),
        &models[..2],
        &bump_reference(20, [0.1; 3]),
    )
    .unwrap_err();
    assert!(e.to_string().contains("models"), "{e}");
    let zero_b0 = TransferFunction::new(vec![0.0, 1e-6], vec![1.0, -0.9], 0).unwrap();
    let ms = [models[0].clone(), zero_b0, models[2].clone()];
    let e = Ilc::new(&IlcConfig::default(), &ms, &bump_reference(20, [0.1; 3])).unwrap_err();
    assert!(matches!(e, IlcError::SingularModel { dof: 1, .. }), "{e}");
}

#[test]
fn horizons_beyond_the_bound_are_refused_before_allocating() {
    use crate::error::ControlError;
    use crate::lifted::{LiftedModel, MAX_HORIZON};
    let models = set_a();
    let q = MAX_HORIZON + 1;
    let e = Ilc::new(&IlcConfig::default(), &models, &bump_reference(q, [0.1; 3])).unwrap_err();
    assert!(
        matches!(
            e,
            IlcError::Control(ControlError::HorizonTooLong { q: got, .. }) if got == q
        ),
        "{e}"
    );
    assert!(e.to_string().contains("1500 samples"), "{e}");
    // 1e9 samples: refused from the length alone (nothing of that size is allocated).
    let e = LiftedModel::new(&models[0], 1_000_000_000).unwrap_err();
    assert!(e.to_string().contains("q = 1000000000"), "{e}");
    let e = crate::ilc::DisturbanceFilter::new(&vec![0.0; q], 1e-9, 1e-3, 1e-9, 1e-7).unwrap_err();
    assert!(matches!(e, ControlError::HorizonTooLong { .. }), "{e}");
}

#[test]
fn set_a_is_minimum_phase() {
    // FACTS.md: set A is minimum phase; a zero outside the unit circle is detected.
    for tf in &set_a()[..3] {
        let m = zero_max_modulus(tf).unwrap();
        assert!(m < 1.0, "{m}");
    }
    let nmp = TransferFunction::new(vec![1.0, -2.0], vec![1.0, -0.5], 0).unwrap();
    assert!((zero_max_modulus(&nmp).unwrap() - 2.0).abs() < 1e-12);
    let set_b_zeros: Vec<f64> = set_b()[..3]
        .iter()
        .map(|t| zero_max_modulus(t).unwrap())
        .collect();
    eprintln!("set B zero moduli {set_b_zeros:?}");
}

#[test]
fn unstable_models_and_delays_beyond_the_horizon_are_refused_by_name() {
    // Sets A and B are stable (issue 18: an unstable model used to fail deep in the
    // Kalman filter's Cholesky factorisation, naming neither the model nor the cause).
    for tf in set_a()[..3].iter().chain(&set_b()[..3]) {
        assert!(pole_max_modulus(tf).unwrap() < 1.0);
    }
    let models = set_a();
    let unstable = TransferFunction::new(vec![1e-5], vec![1.0, -2.5], 0).unwrap();
    assert!((pole_max_modulus(&unstable).unwrap() - 2.5).abs() < 1e-12);
    let ms = [models[0].clone(), models[1].clone(), unstable];
    let e = Ilc::new(&IlcConfig::default(), &ms, &bump_reference(40, [0.1; 3])).unwrap_err();
    assert!(matches!(e, IlcError::UnstableModel { dof: 2, .. }), "{e}");
    assert!(e.to_string().contains("2.5000"), "{e}");
    // A delay of the whole horizon: no input reaches any output (all-zero labels).
    let late =
        TransferFunction::new(models[1].num().to_vec(), models[1].den().to_vec(), 40).unwrap();
    let ms = [models[0].clone(), late.clone(), models[2].clone()];
    let e = Ilc::new(&IlcConfig::default(), &ms, &bump_reference(40, [0.1; 3])).unwrap_err();
    assert!(
        matches!(
            e,
            IlcError::DelayBeyondHorizon {
                dof: 1,
                delay: 40,
                horizon: 40
            }
        ),
        "{e}"
    );
    // One sample shorter than the horizon is accepted.
    let ms = [models[0].clone(), late, models[2].clone()];
    assert!(Ilc::new(&IlcConfig::default(), &ms, &bump_reference(41, [0.1; 3])).is_ok());
}

#[test]
fn plateau_rule_matches_its_definition_on_error_sequences() {
    let rec = |e: f64| IterationRecord {
        iteration: 0,
        u: Vec::new(),
        y: Vec::new(),
        y3: Vec::new(),
        rms_rad: [0.0; 3],
        max_abs_rad: [0.0; 3],
        error_rad: e,
        clipped: 0,
    };
    // A fixed-seed walk of errors: a decay with noise, then flat.
    use rand::RngExt;
    let mut rng = lbic_core::rng_for(99, "plateau-rule-test");
    let errors: Vec<f64> = (0..40)
        .map(|k| {
            let noise = (rng.random::<f64>() - 0.5) * 0.02;
            (0.3 * 0.7f64.powi(k.min(15)) + 0.01) * (1.0 + noise)
        })
        .collect();
    for (w, gain) in [(1, 0.0), (3, 0.05), (5, 0.1), (10, 0.2)] {
        let mut first = None;
        for n in 1..=errors.len() {
            let recs: Vec<_> = errors[..n].iter().map(|&e| rec(e)).collect();
            let direct = n > w && {
                let best_now = errors[..n].iter().copied().fold(f64::INFINITY, f64::min);
                let best_then = errors[..n - w]
                    .iter()
                    .copied()
                    .fold(f64::INFINITY, f64::min);
                best_now >= (1.0 - gain) * best_then
            };
            assert_eq!(plateaued(&recs, w, gain), direct, "w {w} n {n}");
            if direct && first.is_none() {
                first = Some(n);
            }
        }
        // The decay lasts 15 trials: no plateau before it has flattened.
        assert!(first.is_some_and(|n| n > 8), "w {w}: {first:?}");
    }
    let recs: Vec<_> = errors.iter().map(|&e| rec(e)).collect();
    assert!(!plateaued(&recs, 0, 0.05), "window 0 is off");
}

#[test]
fn a_plateau_stops_early_and_keeps_the_best_trial() {
    let q = 200;
    let y_des = bump_reference(q, [0.4, 0.1, -0.3]);
    let models = set_a();
    let (lo, hi) = (IlcConfig::default().u_min, IlcConfig::default().u_max);
    let plant_cfg = TfPlantConfig {
        noise_std_rad: [1e-4; NUM_DOFS],
        u_min: lo,
        u_max: hi,
        seed: 4,
        ..TfPlantConfig::default()
    };
    let run_with = |window: usize| {
        let mut plant = InputDisturbed {
            inner: TfPlant::new(models.clone(), plant_cfg.clone()).unwrap(),
            w: disturbance(q),
            k: 0,
        };
        let cfg = IlcConfig {
            iterations: 30,
            plateau_window: window,
            plateau_gain: 0.05,
            plateau_min_trials: 5,
            ..IlcConfig::default()
        };
        Ilc::new(&cfg, &models, &y_des)
            .unwrap()
            .run(&mut plant, &mut |_| {})
            .unwrap()
    };
    let full = run_with(0);
    let early = run_with(3);
    assert_eq!(full.outcome, IlcOutcome::IterationLimit);
    let IlcOutcome::Plateaued {
        at_iteration,
        best_iteration,
    } = early.outcome
    else {
        panic!("no plateau: {:?}", early.outcome);
    };
    let n = early.iterations.len();
    assert_eq!(at_iteration + 1, n);
    assert!((5..30).contains(&n), "{n} trials");
    // The same trials as the full run up to the stop (same plant, same seed).
    for (a, b) in early.iterations.iter().zip(&full.iterations) {
        assert_eq!(a.error_rad, b.error_rad);
    }
    // u* is the best trial; the robot time counts the trials run.
    let e = early.error_history_rad();
    let best = e.iter().copied().fold(f64::INFINITY, f64::min);
    assert_eq!(early.star, best_iteration);
    assert_eq!(e[best_iteration], best);
    assert!((early.robot_time_s / full.robot_time_s - n as f64 / 30.0).abs() < 1e-12);
}

#[test]
fn a_warm_start_from_the_cold_first_input_is_the_cold_start() {
    let q = 150;
    let y_des = bump_reference(q, [0.3, 0.25, -0.2]);
    for models in [set_a(), set_b()] {
        let ilc = Ilc::new(&IlcConfig::default(), &models, &y_des).unwrap();
        let cold = ilc.initial_state();
        let warm = ilc.initial_state_from(&cold.u).unwrap();
        for (a, b) in warm.u.iter().zip(&cold.u) {
            let scale = b.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            for (x, y) in a.iter().zip(b) {
                assert!((x - y).abs() <= 1e-9 * scale, "{x} vs {y}");
            }
        }
        assert_eq!(warm.updates, 0);
        for (w, c) in warm.kalman.iter().zip(&cold.kalman) {
            assert_eq!(w.p, c.p, "the prior variances are the cold start's");
        }
    }
}

#[test]
fn a_warm_start_at_the_learned_input_starts_where_the_cold_run_ended() {
    let q = 150;
    let y_des = bump_reference(q, [0.3, 0.25, -0.2]);
    let models = set_a();
    let plant = || InputDisturbed {
        inner: TfPlant::new(models.clone(), wide_plant_config(0.0)).unwrap(),
        w: disturbance(q),
        k: 0,
    };
    let ilc = Ilc::new(&exact_config(), &models, &y_des).unwrap();
    let cold = ilc.run(&mut plant(), &mut |_| {}).unwrap();
    let learned = &cold.iterations[cold.star].u;
    let state = ilc.initial_state_from(learned).unwrap();
    let warm = ilc.run_from(&mut plant(), state, &mut |_| {}).unwrap();
    let (ec, ew) = (cold.error_history_rad(), warm.error_history_rad());
    assert!(ec[0] > 1e-3, "{ec:?}");
    assert!(
        ew[0] < 1e-11,
        "the first warm trial is the learned input: {ew:?}"
    );
    assert_eq!(warm.outcome, IlcOutcome::Converged { iteration: 0 });
    // A warm start halfway (the cold run's second input) is at least as good as the cold
    // start at every trial that both ran.
    let mid = ilc.initial_state_from(&cold.iterations[1].u).unwrap();
    let half = ilc.run_from(&mut plant(), mid, &mut |_| {}).unwrap();
    assert!(half.iterations.len() < cold.iterations.len(), "{half:?}");
    assert!((half.error_history_rad()[0] - ec[1]).abs() <= 1e-9 * ec[1]);
}

#[test]
fn a_warm_start_of_the_wrong_shape_is_refused_by_name() {
    let q = 50;
    let y_des = bump_reference(q, [0.1, 0.1, 0.1]);
    let ilc = Ilc::new(&IlcConfig::default(), &set_a(), &y_des).unwrap();
    let e = ilc.initial_state_from(&vec![vec![0.0; q]; 2]).unwrap_err();
    assert!(e.to_string().contains("three input sequences"), "{e}");
    let mut u = vec![vec![0.0; q]; 3];
    u[1].pop();
    let e = ilc.initial_state_from(&u).unwrap_err();
    assert!(e.to_string().contains("horizon's length"), "{e}");
    let mut u = vec![vec![0.0; q]; 3];
    u[2][7] = f64::NAN;
    assert!(ilc.initial_state_from(&u).is_err());
}
