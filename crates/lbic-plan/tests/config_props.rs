//! Property test (fixed seed) of the planner's TOML configuration: arbitrary mutations of
//! a valid file give `Ok` or a clear error naming the field, never a panic or an abort; a
//! configuration that validates plans an interception with a bounded reference.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use lbic_core::testing::{edits, mutate, seeded_runner};
use lbic_plan::{HitTarget, MAX_REFERENCE_SAMPLES, PlanConfig, Planner};

fn runner(cases: u32) -> proptest::test_runner::TestRunner {
    seeded_runner(cases, 18)
}
use proptest::prelude::*;

#[test]
fn plan_toml_mutations_never_panic() {
    let base = toml::to_string(&PlanConfig::default()).unwrap();
    assert!(toml::from_str::<PlanConfig>(&base).is_ok());
    runner(384)
        .run(&(edits(), 0.0f64..12.0), |(e, t_hit)| {
            let text = mutate(&base, &e);
            if let Ok(cfg) = toml::from_str::<PlanConfig>(&text) {
                match Planner::new(cfg) {
                    Ok(p) => {
                        let target = HitTarget {
                            point_world_m: [0.65, 0.1, 1.07],
                            t_hit_s: t_hit,
                        };
                        if let Ok(plan) = p.plan(&target) {
                            prop_assert!(plan.reference.len() <= MAX_REFERENCE_SAMPLES);
                        }
                    }
                    Err(err) => prop_assert!(err.to_string().contains('`'), "{err}"),
                }
            }
            Ok(())
        })
        .unwrap();
}
