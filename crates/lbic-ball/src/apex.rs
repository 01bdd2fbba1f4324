//! The apex after the bounce: the paper's interception point (Sect. 3.1 and 3.4), one
//! definition and the ways to find it, by what the caller has.
//!
//! **Definition.** The apex after the first table bounce at `t_b` is the first instant
//! `t_a > t_b` at which the ball's vertical velocity turns from rising to falling:
//! `v_z(t_a) = 0` with `v_z > 0` on `(t_b, t_a)`. Outputs: `t_a` (s, the caller's clock)
//! and the ball's state there (position m, velocity m/s, world or data frame as given).
//!
//! **From a state and a flight model** (a roll-out: the 60 Hz predictors and the
//! forecasts). The state is stepped by the model's fixed-step RK4 of length `dt_s`; in
//! the first step whose end has `v_z <= 0` ([`apex_in_step`]) the root of
//! `v_z(step(x, u)) = 0` for `u` in `[0, h]` is found by the regula falsi of
//! [`crate::flight::locate_root`] to [`APEX_TIME_TOL_S`], and the state at it is one
//! step of length `u`. The flight model is a parameter ([`Flight`]):
//! - [`FlightParams`]: `dv/dt = -kd |v| v + km (w x v) - g e_z` with slowly decaying spin
//!   (flight.rs), on [`BallState`]; the EKF's spin-free model uses it with `w = 0`
//!   (`predict.rs`, `BallModel`);
//! - [`MagnusFlight`]: the spinning ball of spin.rs, `dv/dt = -kd |v| v + a x v - g e_z`
//!   with a constant `a = km w`, on `(p, v)`.
//!
//! The bounce before the apex belongs to the caller, because its law differs: the EKF's
//! linear Gamma on the bounded table (`predict::rollout_to_apex`, which then continues
//! with [`apex_of_flight`]), the physical spin bounce on an infinite plane
//! (`spin::rollout`, which checks [`apex_in_step`] in every step after its bounce). A ball
//! that has already bounced (the online spin predictor, `spin_online.rs`, and the EKF
//! track after its bounce) goes straight to [`apex_of_flight`].
//!
//! **From sampled true states** (the simulator's truth, `lbic-sim`'s
//! `TruthTrajectory::apex_after_first_bounce`): [`apex_time_of_samples`], the first pair
//! of samples after the bounce with `v_z > 0` then `v_z <= 0`, and `t_a` linear in `v_z`
//! between them (exact for a drag-free flight, where `v_z` is linear in time).
//!
//! **From measured positions** (recorded balls, no velocities): [`observed_apex`], an arc
//! of the drag flight fitted to the samples around the highest one after the bounce,
//! evaluated where its `v_z = 0`. The label source's estimator on ball trajectories is
//! a drag-free parabola vertex in `lbic-plan` (`ydes::interception_from_ball`; that crate
//! does not depend on this one); the two differ on purpose: one fits the drag model to
//! noisy recorded arcs, the other is the authors' label rule.
//!
//! Rate: the roll-outs run at the predictor's rate (60 Hz), one roll-out per call.

use nalgebra::Vector3;

use crate::data::Trajectory;
use crate::flight::{BallState, locate_root, rk4_step};
use crate::params::FlightParams;
use crate::segment::{SegmentParams, find_bounce, fit_arc};

/// Tolerance of the apex time inside its step, s.
pub const APEX_TIME_TOL_S: f64 = 1e-9;

/// A flight model: one integration step of a ball state.
pub trait Flight {
    /// The state it steps (position, velocity and whatever else the model carries).
    type State: Copy;
    /// The state after `h_s` seconds of free flight from `s` (any `h_s >= 0`).
    fn step(&self, s: &Self::State, h_s: f64) -> Self::State;
    /// Vertical velocity of `s`, m/s.
    fn vz(s: &Self::State) -> f64;
    /// Whether every component of `s` is finite.
    fn is_finite(s: &Self::State) -> bool;
}

/// Drag, Magnus with slowly decaying spin and gravity (flight.rs), RK4.
impl Flight for FlightParams {
    type State = BallState;
    fn step(&self, s: &BallState, h_s: f64) -> BallState {
        rk4_step(s, h_s, self)
    }
    fn vz(s: &BallState) -> f64 {
        s.v.z
    }
    fn is_finite(s: &BallState) -> bool {
        s.is_finite()
    }
}

/// The spinning ball of spin.rs: `dv/dt = -kd |v| v + a x v - g e_z` with a constant
/// `a = km w` (1/s), on the state `(p m, v m/s)`, RK4 ([`crate::spin::rk4`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MagnusFlight {
    /// `km w`, 1/s.
    pub a: Vector3<f64>,
    /// Quadratic drag, 1/m.
    pub kd_per_m: f64,
    /// Gravity, m/s^2.
    pub g_mps2: f64,
}

impl Flight for MagnusFlight {
    type State = (Vector3<f64>, Vector3<f64>);
    fn step(&self, s: &Self::State, h_s: f64) -> Self::State {
        crate::spin::rk4(&s.0, &s.1, &self.a, self.kd_per_m, self.g_mps2, h_s)
    }
    fn vz(s: &Self::State) -> f64 {
        s.1.z
    }
    fn is_finite(s: &Self::State) -> bool {
        s.0.iter().chain(s.1.iter()).all(|x| x.is_finite())
    }
}

/// The apex inside one step of length `h_s` from `start` (which rises, `v_z > 0`) to a
/// state with `v_z = vz_end_mps <= 0`: the time into the step, s, and the state there.
pub fn apex_in_step<F: Flight>(
    flight: &F,
    start: &F::State,
    h_s: f64,
    vz_end_mps: f64,
) -> (f64, F::State) {
    let tau = locate_root(
        |u| F::vz(&flight.step(start, u)),
        0.0,
        h_s,
        F::vz(start),
        vz_end_mps,
        APEX_TIME_TOL_S,
    );
    (tau, flight.step(start, tau))
}

/// Why a roll-out found no apex.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoApex {
    /// The state became non-finite.
    NonFinite,
    /// No apex within the steps allowed.
    NotWithinSteps,
}

/// The apex of a free flight (no contact) from `start` at `t_s`: steps of `dt_s` (at most
/// `max_steps`) until one ends falling after a rising start ([`apex_in_step`]). Returns
/// the apex time (s, the clock of `t_s`) and the state there. A start that is not rising
/// never finds one (`NotWithinSteps`); callers refuse it first.
pub fn apex_of_flight<F: Flight>(
    flight: &F,
    start: &F::State,
    t_s: f64,
    dt_s: f64,
    max_steps: usize,
) -> Result<(f64, F::State), NoApex> {
    let mut cur = *start;
    let mut t = t_s;
    for _ in 0..max_steps {
        let next = flight.step(&cur, dt_s);
        if F::vz(&cur) > 0.0 && F::vz(&next) <= 0.0 {
            let (tau, apex) = apex_in_step(flight, &cur, dt_s, F::vz(&next));
            return Ok((t + tau, apex));
        }
        cur = next;
        t += dt_s;
        if !F::is_finite(&cur) {
            return Err(NoApex::NonFinite);
        }
    }
    Err(NoApex::NotWithinSteps)
}

/// The apex time in a sampled trajectory `(t_s, state)` (increasing times): the first
/// pair of samples at or after `after_s` (the bounce) whose `v_z` goes from `> 0` to
/// `<= 0`, and the time linear in `v_z` between them, s. `None` when there is none.
pub fn apex_time_of_samples<S>(
    samples: &[(f64, S)],
    after_s: f64,
    vz: impl Fn(&S) -> f64,
) -> Option<f64> {
    let w = samples
        .windows(2)
        .find(|w| w[0].0 >= after_s && vz(&w[0].1) > 0.0 && vz(&w[1].1) <= 0.0)?;
    let (t0, vz0) = (w[0].0, vz(&w[0].1));
    let (t1, vz1) = (w[1].0, vz(&w[1].1));
    let f = vz0 / (vz0 - vz1);
    Some(t0 + f * (t1 - t0))
}

/// The apex after the first bounce that the data itself shows: an arc fitted to
/// the samples after the bounce (up to 0.1 s past the highest sample, within the
/// first flight), evaluated where its vz = 0. Returns (apex time s, apex m, bounce time
/// s) on the file's relative clock; `None` when the data does not show it (fewer than 3
/// samples after the highest one, or it is at the flight's end).
pub fn observed_apex(tr: &Trajectory, sp: &SegmentParams) -> Option<(f64, Vector3<f64>, f64)> {
    let b = find_bounce(&tr.t_s, &tr.p_m, sp)?;
    let (s, e) = (b.first_after, b.flight_end);
    let imax = (s..e).max_by(|&i, &j| tr.p_m[i][2].total_cmp(&tr.p_m[j][2]))?;
    if imax + 3 > e - 1 || imax <= s + 1 {
        return None;
    }
    let tmax = tr.t_s[imax];
    let e2 = (imax..e)
        .rev()
        .find(|&j| tr.t_s[j] <= tmax + 0.1)
        .unwrap_or(e - 1);
    let s2 = (s..=imax).find(|&j| tr.t_s[j] >= tmax - 0.15).unwrap_or(s);
    let arc = fit_arc(&tr.t_s[s2..=e2], &tr.p_m[s2..=e2], &sp.flight)?;
    let vz = |t: f64| arc.state_at(t)[5];
    let (lo, hi) = (tr.t_s[s2], tr.t_s[e2]);
    let (a, c) = (vz(lo), vz(hi));
    if !(a > 0.0 && c < 0.0) {
        return None;
    }
    let t = locate_root(vz, lo, hi, a, c, 1e-7);
    let x = arc.state_at(t);
    Some((t, Vector3::new(x[0], x[1], x[2]), b.t_s))
}

#[cfg(test)]
mod tests {
    use super::*;

    const G: f64 = 9.802;

    /// The closed-form apex of a drag-free flight from `(p, v)`: `t = vz / g`,
    /// `p + v t - g t^2 / 2 e_z`.
    fn vacuum_apex(p: Vector3<f64>, v: Vector3<f64>) -> (f64, Vector3<f64>) {
        let t = v.z / G;
        (t, p + v * t - Vector3::new(0.0, 0.0, 0.5 * G * t * t))
    }

    /// Both flight models without drag and spin find the parabola's apex (time to 1e-9 s,
    /// point to 1e-9 m), from any step length and start time.
    #[test]
    fn drag_free_apex_is_the_parabola_vertex_in_both_flight_models() {
        let p = Vector3::new(0.3, 1.2, 0.8);
        let v = Vector3::new(0.4, -3.5, 1.7);
        let (ta, pa) = vacuum_apex(p, v);
        let fp = FlightParams {
            g_mps2: G,
            ..FlightParams::vacuum()
        };
        let mf = MagnusFlight {
            a: Vector3::zeros(),
            kd_per_m: 0.0,
            g_mps2: G,
        };
        for (dt, t0) in [(0.002, 0.0), (0.001, 1.25), (0.0137, -0.4)] {
            let (t1, s1) = apex_of_flight(&fp, &BallState::new(p, v), t0, dt, 10_000).unwrap();
            let (t2, s2) = apex_of_flight(&mf, &(p, v), t0, dt, 10_000).unwrap();
            for (t, q, vz) in [(t1, s1.p, s1.v.z), (t2, s2.0, s2.1.z)] {
                assert!((t - t0 - ta).abs() < 1e-9, "dt {dt}: {} vs {ta}", t - t0);
                assert!((q - pa).norm() < 1e-9, "dt {dt}: {q:?} vs {pa:?}");
                assert!(vz.abs() < 1e-8, "vz {vz}");
            }
        }
    }

    /// With drag and no spin the two models integrate the same equation: the same apex
    /// (to 1e-12), and the drag lowers it below the parabola's.
    #[test]
    fn the_two_flight_models_agree_without_spin() {
        let p = Vector3::new(0.0, 2.0, 0.9);
        let v = Vector3::new(0.2, -4.5, 2.2);
        let fp = FlightParams {
            km: 0.0,
            ..FlightParams::lab_ball_model()
        };
        let mf = MagnusFlight {
            a: Vector3::zeros(),
            kd_per_m: fp.kd_per_m,
            g_mps2: fp.g_mps2,
        };
        let (t1, s1) = apex_of_flight(&fp, &BallState::new(p, v), 0.0, 0.002, 1000).unwrap();
        let (t2, s2) = apex_of_flight(&mf, &(p, v), 0.0, 0.002, 1000).unwrap();
        assert!((t1 - t2).abs() < 1e-12 && (s1.p - s2.0).norm() < 1e-12);
        let (ta, pa) = vacuum_apex(p, v);
        assert!(t1 < ta && s1.p.z < pa.z, "{t1} {ta} {} {}", s1.p.z, pa.z);
        // Backspin (a along -x for a ball flying towards -y) lifts it: a later, higher apex.
        let lifted = MagnusFlight {
            a: Vector3::new(-0.4, 0.0, 0.0),
            ..mf
        };
        let (t3, s3) = apex_of_flight(&lifted, &(p, v), 0.0, 0.002, 1000).unwrap();
        assert!(t3 > t2 && s3.0.z > s2.0.z, "{t3} {t2}");
    }

    /// A falling start, too few steps and a non-finite flight each give no apex.
    #[test]
    fn no_apex_is_reported_by_reason() {
        let fp = FlightParams::vacuum();
        let p = Vector3::new(0.0, 0.0, 1.0);
        let falling = BallState::new(p, Vector3::new(0.0, -3.0, -0.5));
        assert_eq!(
            apex_of_flight(&fp, &falling, 0.0, 0.002, 500),
            Err(NoApex::NotWithinSteps)
        );
        let rising = BallState::new(p, Vector3::new(0.0, -3.0, 2.0));
        assert_eq!(
            apex_of_flight(&fp, &rising, 0.0, 0.002, 50),
            Err(NoApex::NotWithinSteps)
        );
        let mf = MagnusFlight {
            a: Vector3::zeros(),
            kd_per_m: f64::NAN,
            g_mps2: G,
        };
        assert_eq!(
            apex_of_flight(&mf, &(p, rising.v), 0.0, 0.002, 500),
            Err(NoApex::NonFinite)
        );
    }

    /// Sampled drag-free states: `v_z` is linear in time, so the interpolated apex time is
    /// exact; samples before `after_s` (a rise before the bounce) are not looked at.
    #[test]
    fn sampled_apex_time_is_exact_for_a_linear_vz() {
        let (vz0, dt) = (1.3, 0.001);
        let samples: Vec<(f64, f64)> = (0..400)
            .map(|k| {
                let t = k as f64 * dt;
                // A first rise and fall, a "bounce" at t = 0.2 s, a second rise.
                let vz = if t < 0.2 {
                    0.5 - G * t
                } else {
                    vz0 - G * (t - 0.2)
                };
                (t, vz)
            })
            .collect();
        let first = apex_time_of_samples(&samples, 0.0, |v| *v).unwrap();
        assert!((first - 0.5 / G).abs() < 1e-12, "{first}");
        let after = apex_time_of_samples(&samples, 0.2, |v| *v).unwrap();
        assert!((after - (0.2 + vz0 / G)).abs() < 1e-12, "{after}");
        assert_eq!(apex_time_of_samples(&samples[..250], 0.2, |v| *v), None);
    }
}
