//! The one round-end rule ([`lbic_runtime::RoundEnd`]) in both runners: for the same
//! inputs the deterministic and the real-time runner end a round at the same physics
//! step. Deterministic: the inputs leave no choice to thread timing (a silent sensor, so
//! the planner never publishes; the reference, if any, is on the bus before the round).
//! No timing assertion: only which simulated instants ran.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use lbic_core::time::CONTROL_PERIOD_NS;
use lbic_core::{TimeNs, ZeroFeedforward};
use lbic_runtime::messages::ReferenceMsg;
use lbic_runtime::{
    Bus, LoopComponents, LoopScene, RealtimeConfig, ReplaySensor, RoundConfig, RoundLog, run_round,
    run_round_on, run_round_realtime_on,
};

const MS: TimeNs = 1_000_000;

fn last_physics_ns(log: &RoundLog) -> Option<TimeNs> {
    log.physics.last().map(|p| p.t_ns)
}

#[test]
fn both_runners_end_a_round_at_the_same_step() {
    let cfg = RoundConfig {
        max_duration_s: 0.25,
        ..RoundConfig::default()
    };
    let parts = LoopComponents::new(cfg, LoopScene::default()).unwrap();
    // A reference of 16 samples from 50 ms: its last sample is at 200 ms.
    let reference = ReferenceMsg {
        version: 1,
        t0_ns: 50 * MS,
        len: 16,
        ..ReferenceMsg::default()
    };
    let cases = [
        ("no plan: max_duration_s", None, None, 250 * MS),
        ("the reference on the bus", Some(reference), None, 200 * MS),
        ("forced end", Some(reference), Some(120 * MS), 120 * MS),
    ];
    for (what, on_bus, until_ns, expected) in cases {
        let (det_bus, rt_bus) = (Bus::new(), Bus::new());
        if let Some(r) = on_bus {
            det_bus.reference.write(&r, 0);
            rt_bus.reference.write(&r, 0);
        }
        let det = run_round_on(
            &det_bus,
            &parts,
            &mut common::arm(1),
            &mut ReplaySensor::new(Vec::new()),
            Box::new(ZeroFeedforward),
            until_ns,
        )
        .unwrap();
        let rt = run_round_realtime_on(
            &rt_bus,
            &parts,
            &RealtimeConfig::default(),
            &mut common::arm(1),
            &mut ReplaySensor::new(Vec::new()),
            Box::new(ZeroFeedforward),
            until_ns,
        )
        .unwrap();
        assert_eq!(last_physics_ns(&det), Some(expected), "{what}");
        assert_eq!(last_physics_ns(&rt.log), Some(expected), "{what}");
        assert_eq!(rt.log.physics.len(), det.physics.len(), "{what}");
        assert!(det.plans.iter().all(|p| p.from_index.is_none()), "{what}");
    }
}

#[test]
fn a_planned_round_ends_at_the_last_sample_of_its_last_reference() {
    let parts = LoopComponents::new(RoundConfig::default(), LoopScene::default()).unwrap();
    let mut plant = common::arm(3);
    let mut world = common::ball_world(3, 0);
    let log = run_round(&parts, &mut plant, &mut world, common::inverse_ff(), None).unwrap();
    // The reference as the plan records rebuild it: origin and length after the last plan.
    let mut t0 = None;
    let mut len = 0;
    for p in &log.plans {
        if let Some(from) = p.from_index {
            t0 = Some(p.t0_ns.unwrap());
            len = from + p.new_samples.len();
        }
    }
    let t0 = t0.expect("the round planned");
    assert_eq!(
        last_physics_ns(&log),
        Some(t0 + (len as TimeNs - 1) * CONTROL_PERIOD_NS)
    );
}
