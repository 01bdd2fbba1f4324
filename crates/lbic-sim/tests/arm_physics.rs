//! Physical checks of the arm simulator: energy conservation of the free chain, static
//! balance of gravity, the hysteresis loop, bit-for-bit determinism, pressure limits,
//! large-signal authority.

#![allow(clippy::unwrap_used)] // test code: a panic is a test failure

use lbic_core::{NUM_DOFS, Plant, PlantError};
use lbic_sim::arm::dynamics::GRAVITY_MPS2;
use lbic_sim::arm::{ArmSim, ArmSimConfig};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

fn quiet() -> ArmSimConfig {
    let mut c = ArmSimConfig::default();
    c.enable.noise = false;
    c
}

/// Largest energy error of the free chain over 3 s, relative to its initial kinetic energy.
fn free_chain_drift(substeps: u32) -> f64 {
    let mut c = quiet();
    c.substeps = substeps;
    c.enable.muscles = false;
    c.enable.friction = false;
    c.enable.end_stops = false;
    c.enable.hysteresis = false;
    let mut sim = ArmSim::new(c).unwrap();
    sim.set_joint_state([0.3, 1.0, 0.6, 0.4], [1.0, -0.5, 1.5, 3.0]);
    let e0 = sim.energy_j();
    let k0 = {
        let m = sim.model().chain().mass_matrix(&sim.state().q_rad);
        let v = nalgebra::Vector4::from(sim.state().dq_radps);
        0.5 * v.dot(&(m * v))
    };
    let mut worst: f64 = 0.0;
    for _ in 0..300 {
        sim.step(&[0.0; NUM_DOFS]).unwrap();
        worst = worst.max((sim.energy_j() - e0).abs());
    }
    assert!(
        (sim.state().q_rad[1] - 1.0).abs() > 0.1,
        "the chain should swing"
    );
    worst / k0
}

#[test]
fn free_chain_conserves_energy() {
    // Muscles, friction, stops and noise off; gravity on; a swinging, rolling chain for 3 s.
    let d1k = free_chain_drift(10);
    let d4k = free_chain_drift(40);
    assert!(d1k < 1e-4, "relative energy drift at 1 kHz {d1k:e}");
    // RK4 is fourth order: 4x smaller steps shrink the error by about 256.
    assert!(d4k < d1k / 50.0, "drift at 4 kHz {d4k:e} vs 1 kHz {d1k:e}");
    assert!(d4k < 1e-6, "relative energy drift at 4 kHz {d4k:e}");
}

#[test]
fn static_pose_balances_gravity_by_hand() {
    let mut c = quiet();
    for d in c.dofs.iter_mut() {
        d.friction.coulomb_nm = 0.0;
        d.friction.coulomb_per_tension = 0.0;
        d.friction.viscous_nms = d.friction.viscous_nms.max(3.0);
        d.creep.stiffness_nm_per_rad = 0.0;
    }
    c.dofs[3].friction.viscous_nms = 0.05;
    let p = c.chain;
    let mut sim = ArmSim::new(c).unwrap();
    sim.reset().unwrap();
    let u = [1500.0, -2500.0, 2000.0, 1000.0];
    for _ in 0..6000 {
        sim.step(&u).unwrap();
    }
    let st = sim.state().clone();
    eprintln!("settled at {:?}", st.q_rad);
    assert!(
        st.dq_radps.iter().all(|v| v.abs() < 1e-6),
        "not settled: {:?}",
        st.dq_radps
    );
    let (tau_m, _) = sim.model().muscle_torques(&st.q_rad, &st.pressure_eff);
    let q = st.q_rad;
    let jl = &sim.model().config().joint_limits;
    assert!(
        (0..NUM_DOFS).all(|i| q[i] > jl.min_rad[i] && q[i] < jl.max_rad[i]),
        "in an end stop"
    );
    let (s1, s12) = (q[1].sin(), (q[1] + q[2]).sin());
    let far = p.forearm_mass_kg * p.forearm_com_m + p.racket_mass_kg * p.racket_com_m;
    let hold2 = -GRAVITY_MPS2 * far * s12;
    let hold1 = -GRAVITY_MPS2
        * (p.upper_arm_mass_kg * p.upper_arm_com_m
            + (p.forearm_mass_kg + p.racket_mass_kg) * p.l1_m)
        * s1
        + hold2;
    let hand = [0.0, hold1, hold2, 0.0];
    for i in 0..NUM_DOFS {
        assert!(
            (tau_m[i] - hand[i]).abs() < 1e-4,
            "DoF{i}: muscles {} N m vs gravity {} N m",
            tau_m[i],
            hand[i]
        );
    }
    // The pose moved away from rest (so the check is not trivial), and the pressures are the commanded ones.
    assert!(
        (q[1] - lbic_arm::REST_Q_RAD[1]).abs() > 0.05
            && (q[2] - lbic_arm::REST_Q_RAD[2]).abs() > 0.05
    );
    let lim = &sim.model().config().pressures;
    assert!((st.pressure[1][0] - (lim.anchor_ago[1] + u[1])).abs() < 1e-6);
}

/// Gap between the DoF0 angles at u = 0 on a slow falling and a slow rising sweep
/// (+-3000 units, 60 s per leg; Coulomb friction and creep off), and the loop area.
fn sweep_gap(hysteresis: bool) -> (f64, f64) {
    let mut c = quiet();
    c.enable.hysteresis = hysteresis;
    for d in c.dofs.iter_mut() {
        d.friction.coulomb_nm = 0.0;
        d.friction.coulomb_per_tension = 0.0;
        d.creep.stiffness_nm_per_rad = 0.0;
    }
    let mut sim = ArmSim::new(c).unwrap();
    sim.reset().unwrap();
    let amp = 3000.0;
    let n = 6000; // 60 s per leg
    let mut up_zero = f64::NAN;
    let mut down_zero = f64::NAN;
    let mut area = 0.0;
    let mut prev: Option<(f64, f64)> = None;
    let legs: [(f64, f64); 4] = [(0.0, -amp), (-amp, amp), (amp, -amp), (-amp, amp)];
    for (leg, (a, b)) in legs.iter().enumerate() {
        for k in 0..=n {
            let uu = a + (b - a) * k as f64 / n as f64;
            let obs = sim.step(&[uu, 0.0, 0.0, 0.0]).unwrap();
            let y = obs.q_rad[0];
            if leg >= 1 {
                if let Some((u0, y0)) = prev {
                    area += 0.5 * (y + y0) * (uu - u0);
                }
                prev = Some((uu, y));
            }
            if k == n / 2 && leg == 1 {
                up_zero = y;
            }
            if k == n / 2 && leg == 2 {
                down_zero = y;
            }
        }
    }
    (down_zero - up_zero, area)
}

#[test]
fn hysteresis_shows_as_a_loop_in_a_slow_sweep() {
    let (gap, area) = sweep_gap(true);
    let (gap_off, area_off) = sweep_gap(false);
    eprintln!("gap {gap} area {area}; without hysteresis gap {gap_off} area {area_off}");
    // Falling pressure keeps the agonist force higher (angle lower) than rising pressure: a loop.
    assert!(gap.abs() > 0.01, "loop gap {gap} rad");
    assert!(area.abs() > 20.0, "loop area {area} rad x units");
    // Without the play operators only the (slow-rate) viscous lag remains.
    assert!(
        gap_off.abs() < 0.2 * gap.abs(),
        "gap without hysteresis {gap_off} vs {gap}"
    );
    assert!(area_off.abs() < 0.2 * area.abs());
}

fn run(seed: u64) -> Vec<u64> {
    let mut sim = ArmSim::with_seed(seed).unwrap();
    let mut bits = vec![];
    for round in 0..2 {
        let o = sim.reset().unwrap();
        bits.extend(o.q_rad.iter().map(|v| v.to_bits()));
        for k in 0..150 {
            let t = k as f64 * 0.01;
            let u = [
                3000.0 * (3.0 * t).sin(),
                -2000.0 * (5.0 * t + round as f64).sin(),
                4000.0 * (7.0 * t).cos(),
                500.0,
            ];
            let o = sim.step(&u).unwrap();
            bits.extend(
                o.q_rad
                    .iter()
                    .chain(o.dq_radps.unwrap().iter())
                    .map(|v| v.to_bits()),
            );
        }
    }
    bits
}

#[test]
fn same_seed_same_trajectory_bit_for_bit() {
    let a = run(42);
    assert_eq!(a, run(42));
    assert_ne!(a, run(43));
}

#[test]
fn non_finite_commands_are_refused_and_change_nothing() {
    let mut sim = ArmSim::with_seed(1).unwrap();
    sim.reset().unwrap();
    sim.step(&[1000.0, 0.0, 0.0, 0.0]).unwrap();
    let snap = |s: &ArmSim| {
        let st = s.state();
        format!(
            "{:?} {:?} {:?} {:?} {:?} {:?}",
            st.t_ns, st.q_rad, st.dq_radps, st.pressure, st.pressure_eff, st.last_u
        )
    };
    let before = snap(&sim);
    let e = sim.step(&[0.0, f64::NAN, 0.0, 0.0]).unwrap_err();
    assert!(matches!(e, PlantError::NonFiniteCommand { dof: 1, .. }));
    let e = sim.step(&[0.0, 0.0, 0.0, f64::INFINITY]).unwrap_err();
    assert!(matches!(e, PlantError::NonFiniteCommand { dof: 3, .. }));
    assert_eq!(before, snap(&sim));
    assert_eq!(sim.stats().refused, 2);
    assert_eq!(sim.state().last_u[0], 1000.0);
}

#[test]
fn no_command_gives_an_out_of_limit_pressure() {
    let cfg = Config {
        cases: 64,
        rng_algorithm: RngAlgorithm::ChaCha,
        failure_persistence: None,
        ..Config::default()
    };
    let mut runner =
        TestRunner::new_with_rng(cfg, TestRng::from_seed(RngAlgorithm::ChaCha, &[7; 32]));
    let value = prop_oneof![
        -1e5f64..1e5,
        Just(f64::MAX),
        Just(f64::MIN),
        Just(f64::NAN),
        Just(f64::NEG_INFINITY),
        -8000.0f64..8000.0,
    ];
    let cmds = proptest::collection::vec(proptest::array::uniform4(value), 1..40);
    runner
        .run(&cmds, |cmds| {
            let mut sim = ArmSim::with_seed(3).unwrap();
            sim.reset().unwrap();
            let lim = sim.model().config().pressures;
            let mut expect_clipped = [0u64; NUM_DOFS];
            for u in &cmds {
                let finite = u.iter().all(|v| v.is_finite());
                let r = sim.step(u);
                prop_assert_eq!(r.is_ok(), finite);
                if finite {
                    for d in 0..NUM_DOFS {
                        let (lo, hi) = lim.u_range(d);
                        if u[d] < lo || u[d] > hi {
                            expect_clipped[d] += 1;
                        }
                    }
                }
                let st = sim.state();
                for d in 0..NUM_DOFS {
                    let [pa, pn] = st.pressure[d];
                    prop_assert!(
                        pa >= lim.ago_min[d] - 1e-9 && pa <= lim.ago_max[d] + 1e-9,
                        "DoF{} agonist {}",
                        d,
                        pa
                    );
                    prop_assert!(
                        pn >= lim.ant_min[d] - 1e-9 && pn <= lim.ant_max[d] + 1e-9,
                        "DoF{} antagonist {}",
                        d,
                        pn
                    );
                    prop_assert!(st.q_rad[d].is_finite());
                }
            }
            prop_assert_eq!(sim.stats().clipped, expect_clipped);
            Ok(())
        })
        .unwrap();
}

#[test]
fn reset_returns_to_rest() {
    let mut sim = ArmSim::with_seed(5).unwrap();
    for _ in 0..100 {
        sim.step(&[2000.0, -3000.0, 3000.0, 1000.0]).unwrap();
    }
    let o = sim.reset().unwrap();
    assert_eq!(o.t_ns, 0);
    for i in 0..NUM_DOFS {
        assert!((o.q_rad[i] - lbic_arm::REST_Q_RAD[i]).abs() < 1e-3);
    }
    assert_eq!(sim.rest_q_rad(), lbic_arm::REST_Q_RAD);
}

/// Large-signal authority (the calibration's second goal): a full-pressure swing of DoF0
/// (0.3 s wind-up at -4500, then +4500, as the references do) passes the follow-through
/// angles of FACTS (-71 deg) at the joint rates of the 2022 robot logs (8 rad/s), although
/// the small-signal model (set A) extrapolates a +4500 step from rest to 2.2 rad/s and
/// -46 deg after 0.6 s.
#[test]
fn full_pressure_swing_reaches_robot_rates_and_strokes() {
    let mut sim = ArmSim::new(quiet()).unwrap();
    let rest = sim.rest_q_rad();
    sim.reset().unwrap();
    let (mut peak, mut reach) = (0.0f64, 0.0f64);
    for k in 0..90 {
        let u0 = if k < 30 { -4500.0 } else { 4500.0 };
        let o = sim.step(&[u0, 0.0, 0.0, 0.0]).unwrap();
        peak = peak.max(o.dq_radps.unwrap()[0].abs());
        reach = reach.min(o.q_rad[0] - rest[0]);
    }
    assert!(peak > 8.0, "peak rate {peak} rad/s");
    assert!(
        reach < -71f64.to_radians(),
        "reached {} deg",
        reach.to_degrees()
    );
}
