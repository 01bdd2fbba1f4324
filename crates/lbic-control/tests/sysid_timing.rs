//! System identification through a disturbed time base: a stall of the robot's link or of
//! the control thread (the arm runs on for several periods on the held command while the
//! identification takes one step) is seen in the observations' time stamps, and the
//! periods it disturbed are dropped and run again (`SysidConfig::timing_tolerance_s`).

use lbic_control::sysid::{self, SysidConfig, SysidError};
use lbic_control::{C64, ControlError, TfPlant, TfPlantConfig, presets};
use lbic_core::{NUM_DOFS, Observation, Plant, PlantError, PlantStats};

/// Set B without noise; at the listed calls of `step` the arm runs `extra` further
/// periods on the same command before the observation is returned (its time stamp then
/// jumps by `(1 + extra) x 10 ms`), as when the robot keeps running through a stall.
struct Stalling {
    inner: TfPlant,
    calls: usize,
    stall_at: Vec<usize>,
    extra: usize,
}

fn quiet() -> TfPlantConfig {
    TfPlantConfig {
        noise_std_rad: [0.0; NUM_DOFS],
        ..TfPlantConfig::default()
    }
}

impl Stalling {
    fn new(stall_at: Vec<usize>) -> Result<Self, ControlError> {
        Self::around(TfPlant::set_b(quiet())?, stall_at)
    }
    fn around(inner: TfPlant, stall_at: Vec<usize>) -> Result<Self, ControlError> {
        Ok(Self {
            inner,
            calls: 0,
            stall_at,
            extra: 10,
        })
    }
}

impl Plant for Stalling {
    fn reset(&mut self) -> Result<Observation, PlantError> {
        self.inner.reset()
    }
    fn step(&mut self, u: &[f64; NUM_DOFS]) -> Result<Observation, PlantError> {
        let stall = self.stall_at.contains(&self.calls);
        self.calls += 1;
        let mut obs = self.inner.step(u)?;
        if stall {
            for _ in 0..self.extra {
                obs = self.inner.step(u)?;
            }
        }
        Ok(obs)
    }
    fn rest_q_rad(&self) -> [f64; NUM_DOFS] {
        self.inner.rest_q_rad()
    }
    fn stats(&self) -> PlantStats {
        self.inner.stats()
    }
    fn name(&self) -> String {
        "stalling set B".into()
    }
}

/// One DoF (DoF0, set B), 2 realisations of 2 kept periods after 25 transient ones (the
/// slowest pole settles; as many after a stall), periods of 1000 samples.
fn config(tolerance_s: f64) -> SysidConfig {
    SysidConfig {
        dofs: vec![0],
        signals: 2,
        periods: 2,
        transient_periods: 25,
        stall_settle_periods: 25,
        timing_tolerance_s: tolerance_s,
        ..SysidConfig::default()
    }
}

/// Largest relative error of the measured FRF against set B's DoF0.
fn worst_error(report: &sysid::SysidReport) -> f64 {
    let truth = &presets::set_b()[0];
    report.dofs[0]
        .frf
        .iter()
        .map(|p| {
            let h = truth.freq_response(p.f_hz);
            (C64::new(p.bla_re, p.bla_im) - h).abs() / h.abs()
        })
        .fold(0.0, f64::max)
}

// A stall in the first kept period of each realisation (25 transient periods of 1000
// steps come first; realisation 1 starts after realisation 0's 27 periods plus the 26
// more its stall costs).
const STALLS: [usize; 2] = [25_400, 53_000 + 25_700];

#[test]
fn stalled_periods_are_dropped_and_the_frf_is_exact() {
    let mut plant = Stalling::new(STALLS.to_vec()).unwrap();
    let report = sysid::identify(&mut plant, &config(0.02), &mut |_| {}).unwrap();
    assert_eq!(report.dofs[0].periods_dropped, 2);
    // Each stall costs the disturbed period and 25 settling ones.
    assert_eq!(report.steps, 2 * (27 + 26) * 1000);
    let err = worst_error(&report);
    assert!(err <= 1e-9, "relative FRF error {err:e}");
}

#[test]
fn without_the_check_the_stalls_corrupt_the_frf() {
    // The same places in the first kept periods, which now follow 25 transient ones directly.
    let mut plant = Stalling::new(vec![25_400, 27_000 + 25_700]).unwrap();
    let report = sysid::identify(&mut plant, &config(0.0), &mut |_| {}).unwrap();
    assert_eq!(report.dofs[0].periods_dropped, 0);
    let err = worst_error(&report);
    assert!(
        err > 1e-3,
        "relative FRF error {err:e}: the stalls should show"
    );
}

#[test]
fn an_undisturbed_plant_drops_nothing() {
    let mut plant = Stalling::new(vec![]).unwrap();
    let report = sysid::identify(&mut plant, &config(0.02), &mut |_| {}).unwrap();
    assert_eq!(report.dofs[0].periods_dropped, 0);
    assert_eq!(report.steps, 2 * 27 * 1000);
    assert!(worst_error(&report) <= 1e-9);
}

#[test]
fn on_set_a_one_period_after_a_stall_settles_the_arm() {
    // The default settling after a stall (one period) on the model of the simulated arm
    // (set A): with a stall in the first kept period of DoF0's first realisation, the FRF
    // equals the undisturbed identification's to 1e-6.
    let cfg = SysidConfig {
        dofs: vec![0, 1, 2, 3],
        signals: 2,
        periods: 2,
        timing_tolerance_s: 0.02,
        ..SysidConfig::default()
    };
    assert_eq!(cfg.stall_settle_periods, 1);
    let identify = |stalls: Vec<usize>| {
        let mut plant = Stalling::around(TfPlant::set_a(quiet()).unwrap(), stalls).unwrap();
        sysid::identify(&mut plant, &cfg, &mut |_| {}).unwrap()
    };
    let clean = identify(vec![]);
    let stalled = identify(vec![2 * 1000 + 400]);
    assert_eq!(stalled.dofs[0].periods_dropped, 1);
    assert_eq!(stalled.steps, clean.steps + 2 * 1000);
    for (d, (a, b)) in stalled.dofs.iter().zip(&clean.dofs).enumerate() {
        for (p, q) in a.frf.iter().zip(&b.frf) {
            let (x, y) = (C64::new(p.bla_re, p.bla_im), C64::new(q.bla_re, q.bla_im));
            let rel = (x - y).abs() / y.abs();
            assert!(
                rel <= 1e-6,
                "DoF{d} at {} Hz: relative difference {rel:e}",
                p.f_hz
            );
        }
    }
}

#[test]
fn a_link_that_keeps_stalling_stops_the_identification() {
    // A stall in every period.
    let stalls: Vec<usize> = (0..40).map(|p| 500 + p * 1000).collect();
    let mut plant = Stalling::new(stalls).unwrap();
    let cfg = SysidConfig {
        transient_periods: 0,
        ..config(0.02)
    };
    let err = sysid::identify(&mut plant, &cfg, &mut |_| {}).unwrap_err();
    assert!(
        matches!(
            err,
            SysidError::TimingFaults {
                dof: 0,
                realisation: 0,
                dropped: 3
            }
        ),
        "{err:?}"
    );
    assert!(err.to_string().contains("timing tolerance"), "{err}");
}

#[test]
fn a_negative_tolerance_is_refused_by_name() {
    let err = config(-1.0).validate().unwrap_err();
    assert!(err.to_string().contains("timing_tolerance_s"), "{err}");
}
