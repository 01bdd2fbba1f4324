//! Property tests (fixed seed) of the inputs this crate parses: `model.json`
//! ([`ModelSet::from_json`]) and the TOML configurations of the ILC and of sysid. Arbitrary
//! bytes and mutations of valid files give `Ok` or a clear error, never a panic or an
//! abort; what validates can be built (the ILC over a short reference) without either.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use lbic_control::ilc::config::MAX_ITERATIONS;
use lbic_control::sysid::{MAX_RECORD_SAMPLES, MAX_TOTAL_STEPS};
use lbic_control::{Ilc, IlcConfig, LiftedModel, ModelSet, SysidConfig, presets};
use lbic_core::testing::{edits, mutate, seeded_runner};

fn runner(cases: u32) -> proptest::test_runner::TestRunner {
    seeded_runner(cases, 18)
}
use proptest::prelude::*;

fn reference(q: usize) -> Vec<Vec<f64>> {
    (0..3)
        .map(|d| {
            (0..q)
                .map(|i| 0.01 * (d as f64 + 1.0) * (i as f64 * 0.2).sin())
                .collect()
        })
        .collect()
}

/// Whatever a parsed model set holds, using it returns (errors are fine).
fn exercise_models(ms: &ModelSet) {
    for tf in ms.dofs.iter().take(4) {
        let _ = LiftedModel::new(tf, 40);
        let _ = tf.markov_parameters(40);
    }
    if ms.dofs.len() >= 3 {
        let _ = Ilc::new(&IlcConfig::default(), &ms.dofs, &reference(30));
    }
}

#[test]
fn model_json_arbitrary_bytes_never_panic() {
    runner(256)
        .run(&prop::collection::vec(any::<u8>(), 0..300), |bytes| {
            let text = String::from_utf8_lossy(&bytes);
            if let Ok(ms) = ModelSet::from_json(&text) {
                exercise_models(&ms);
            }
            Ok(())
        })
        .unwrap();
}

#[test]
fn model_json_mutations_never_panic_and_errors_are_one_line() {
    let base = ModelSet {
        dofs: presets::set_a().to_vec(),
    }
    .to_json()
    .unwrap();
    assert!(ModelSet::from_json(&base).is_ok());
    runner(384)
        .run(&edits(), |e| {
            let text = mutate(&base, &e);
            match ModelSet::from_json(&text) {
                Ok(ms) => exercise_models(&ms),
                Err(err) => {
                    let msg = err.to_string();
                    prop_assert!(!msg.is_empty() && !msg.contains('\n'), "{msg}");
                }
            }
            Ok(())
        })
        .unwrap();
}

#[test]
fn ilc_toml_mutations_never_panic() {
    let base = toml::to_string(&IlcConfig::default()).unwrap();
    assert_eq!(
        toml::from_str::<IlcConfig>(&base).unwrap(),
        IlcConfig::default()
    );
    runner(384)
        .run(&edits(), |e| {
            let text = mutate(&base, &e);
            if let Ok(cfg) = toml::from_str::<IlcConfig>(&text) {
                match cfg.validate() {
                    Ok(()) => {
                        prop_assert!(cfg.iterations <= MAX_ITERATIONS);
                        let _ = Ilc::new(&cfg, &presets::set_a(), &reference(20));
                    }
                    Err(err) => prop_assert!(err.to_string().contains('`')),
                }
            }
            Ok(())
        })
        .unwrap();
}

#[test]
fn sysid_toml_mutations_never_panic_and_valid_sizes_are_bounded() {
    let base = toml::to_string(&SysidConfig::default()).unwrap();
    assert_eq!(
        toml::from_str::<SysidConfig>(&base).unwrap(),
        SysidConfig::default()
    );
    runner(384)
        .run(&edits(), |e| {
            let text = mutate(&base, &e);
            if let Ok(cfg) = toml::from_str::<SysidConfig>(&text) {
                match cfg.validate() {
                    Ok(()) => {
                        prop_assert!(cfg.total_steps() <= MAX_TOTAL_STEPS);
                        prop_assert!(
                            cfg.signals * cfg.periods * cfg.period_samples <= MAX_RECORD_SAMPLES
                        );
                        let _ = cfg.bins();
                    }
                    Err(err) => prop_assert!(err.to_string().contains('`')),
                }
            }
            Ok(())
        })
        .unwrap();
}
