//! The online spin predictor of the interception loop (60 Hz): a buffer of the vision
//! samples of the current flight, the spin arc ([`crate::spin::fit_spin_arc`]) refitted
//! every tick warm-started from the previous tick's solution
//! ([`crate::spin::refit_spin_arc`]), and the roll-out through the physical bounce
//! ([`crate::spin::rollout`]) to the apex after it. Pure: parameters in
//! [`OnlineSpinParams`], state in [`OnlineSpinState`] (fixed size, `Copy`).
//!
//! - `push(t, p)` (every vision sample, 180 Hz): appends to a ring of the last
//!   [`RING`] samples; a time gap over `max_gap_s` starts a new flight (buffer cleared); a
//!   jump over `max_jump_m` is held until the next sample: an outlier (dropped) when that
//!   one continues the flight, the start of a new flight when it lies near the held one
//!   (the EKF's gate does the same for its track); a local minimum of `z` within `bounce_band_m` of the bounce
//!   plane that falls and rises by at least `min_vz_mps` is the bounce: the buffer keeps
//!   only the samples after it and the state remembers that the ball has bounced.
//! - `predict()` (60 Hz): fits `(p, v, a = km w)` at the last sample on the samples of the
//!   last `window_s` (at least `min_samples`): from scratch when there is no previous fit
//!   of this flight (or every `full_refit_every` ticks), else `warm_iters` Gauss-Newton
//!   steps from the previous fit carried to the new last sample. Before the bounce the
//!   state `w = a / km` is rolled through the bounce to the apex after it; after the bounce
//!   the arc is fitted with the spin the bounce left held (from the last roll-out before
//!   it: the spin carried through the bounce; a short arc after the bounce cannot show it)
//!   and rolled forward to its apex (`v_z` = 0 going down).
//!
//! Units SI, the frame of the samples (z up). Cost: one fit over about 100 samples
//! (2-3 ms from scratch, a fraction with the warm start) plus a roll-out of about 0.5 s at
//! `dt_s`; the figure is measured by `examples/bench_online_spin.rs`.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::apex::MagnusFlight;
use crate::error::ParamError;
use crate::spin::{
    SpinArc, SpinFitOptions, SpinModel, SpinState, fit_spin_arc, refit_spin_arc, rollout,
};

/// Capacity of the sample ring (0.7 s at 180 Hz).
pub const RING: usize = 128;

/// Gauss-Newton steps of the first fit after the bounce (spin held).
const FULL_ITERS: usize = 12;

/// Parameters of the online spin predictor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OnlineSpinParams {
    /// Flight and bounce model (drag, Magnus, restitution, friction).
    pub model: SpinModel,
    /// Bounce plane (ball centre on the table: the table's top plus the ball's radius), m
    /// (0.795). A property of the world, not a setting: given in code (the interception
    /// loop takes it from its scene's table, `lbic-runtime`'s `BallPredictor::new`), never
    /// read from or written to a parameter file (a file naming it is refused as an unknown
    /// field).
    #[serde(skip)]
    pub plane_z_m: f64,
    /// Longest stretch of the flight the arc is fitted on, s (0.6).
    pub window_s: f64,
    /// Fewest samples for a fit (12).
    pub min_samples: usize,
    /// Gauss-Newton steps of a warm-started refit (2).
    pub warm_iters: usize,
    /// Fit from scratch every this many predictions of one flight (0: never after the first).
    pub full_refit_every: u32,
    /// Roll-out step, s (0.002).
    pub dt_s: f64,
    /// Roll-out horizon, s (1.5).
    pub horizon_s: f64,
    /// A time gap longer than this starts a new flight, s (0.1).
    pub max_gap_s: f64,
    /// A jump between consecutive samples longer than this starts a new flight, m (0.3).
    pub max_jump_m: f64,
    /// A bounce is a local minimum of z at most this far from the plane, m (0.05).
    pub bounce_band_m: f64,
    /// Fall and rise speed a bounce needs, m/s (0.5).
    pub min_vz_mps: f64,
}

impl Default for OnlineSpinParams {
    fn default() -> Self {
        Self {
            model: SpinModel::default(),
            plane_z_m: 0.795,
            window_s: 0.6,
            min_samples: 12,
            warm_iters: 2,
            full_refit_every: 0,
            dt_s: 0.002,
            horizon_s: 1.5,
            max_gap_s: 0.1,
            max_jump_m: 0.3,
            bounce_band_m: 0.05,
            min_vz_mps: 0.5,
        }
    }
}

impl OnlineSpinParams {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.model.validate()?;
        let pos = |x: f64, hi: f64| x.is_finite() && x > 0.0 && x <= hi;
        ParamError::check(
            self.plane_z_m.is_finite() && self.plane_z_m.abs() < 100.0,
            "spin_online.plane_z_m",
            self.plane_z_m,
            "finite, |.| < 100",
        )?;
        ParamError::check(
            pos(self.window_s, 0.7),
            "spin_online.window_s",
            self.window_s,
            "in (0, 0.7] (the ring holds 128 samples)",
        )?;
        ParamError::check(
            (6..=RING).contains(&self.min_samples),
            "spin_online.min_samples",
            self.min_samples as f64,
            "in [6, 128]",
        )?;
        ParamError::check(
            (1..=20).contains(&self.warm_iters),
            "spin_online.warm_iters",
            self.warm_iters as f64,
            "in [1, 20]",
        )?;
        ParamError::check(
            pos(self.dt_s, 0.01),
            "spin_online.dt_s",
            self.dt_s,
            "in (0, 0.01]",
        )?;
        ParamError::check(
            pos(self.horizon_s, 5.0),
            "spin_online.horizon_s",
            self.horizon_s,
            "in (0, 5]",
        )?;
        ParamError::check(
            pos(self.max_gap_s, 1.0),
            "spin_online.max_gap_s",
            self.max_gap_s,
            "in (0, 1]",
        )?;
        ParamError::check(
            pos(self.max_jump_m, 2.0),
            "spin_online.max_jump_m",
            self.max_jump_m,
            "in (0, 2]",
        )?;
        ParamError::check(
            pos(self.bounce_band_m, 0.5),
            "spin_online.bounce_band_m",
            self.bounce_band_m,
            "in (0, 0.5]",
        )?;
        ParamError::check(
            self.min_vz_mps.is_finite() && self.min_vz_mps >= 0.0 && self.min_vz_mps < 10.0,
            "spin_online.min_vz_mps",
            self.min_vz_mps,
            "in [0, 10)",
        )
    }

    fn fit_options(&self) -> SpinFitOptions {
        SpinFitOptions {
            kd_per_m: self.model.kd_per_m,
            g_mps2: self.model.g_mps2,
            ..SpinFitOptions::default()
        }
    }
}

/// What [`OnlineSpinState::push`] did with a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum PushOutcome {
    /// Appended to the current flight.
    Appended,
    /// Started a new flight (gap or jump): the buffer holds this sample only.
    NewFlight,
    /// The bounce was found before this sample: the buffer holds the samples after it.
    Bounced,
    /// Not used: a time not after the last sample, or a non-finite value.
    Rejected,
    /// Held: a jump over `max_jump_m` from the flight, an outlier or the first sample of a
    /// new ball. Dropped when the next sample continues the flight; the first sample of a
    /// new flight when the next one lies within `max_jump_m` of it (within `max_gap_s`).
    Held,
}

/// One online prediction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OnlinePrediction {
    /// The fitted state at the last sample (spin `w = a / km`).
    pub state: SpinState,
    /// Predicted bounce (time s, ball centre m); None after the bounce.
    pub bounce: Option<(f64, [f64; 3])>,
    /// The apex after the bounce: time s, position m.
    pub apex: (f64, [f64; 3]),
    /// Velocity at the apex, m/s.
    pub apex_v_mps: [f64; 3],
    /// Spin after the bounce, rad/s: before the bounce the spin the physical bounce leaves
    /// to the fitted spin ([`crate::spin::bounce`]), after it the spin held by the fit. The
    /// model's flight keeps the spin constant, so this is also the spin at the apex and at
    /// a hit near it.
    pub spin_after_radps: [f64; 3],
    /// The fit was warm-started.
    pub warm: bool,
    /// RMS residual of the fit, m.
    pub rms_m: f64,
    /// Samples fitted.
    pub samples: usize,
}

/// Why there is no prediction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, thiserror::Error)]
pub enum OnlineError {
    /// Fewer samples than `min_samples` in the window.
    #[error("too few samples of this flight for a spin fit ({0})")]
    TooFewSamples(usize),
    /// The fit failed (singular or not finite).
    #[error("the spin arc fit failed")]
    FitFailed,
    /// The ball has bounced and is past the apex after it.
    #[error("the ball is past the apex after its bounce")]
    PastApex,
    /// No bounce (or no apex after it) within the horizon.
    #[error("no bounce and apex within the horizon")]
    NoApex,
}

/// State of the online predictor (fixed size; `Default` = empty).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OnlineSpinState {
    ring: [[f64; 4]; RING],
    head: usize,
    len: usize,
    /// The ball of this flight has bounced.
    pub bounced: bool,
    /// The last fit of this flight (the warm start).
    pub last_fit: Option<SpinArc>,
    /// Predictions of this flight since the last fit from scratch.
    pub since_full: u32,
    /// `km w` after the bounce predicted by the last fit before it, 1/s (held by the
    /// fits after the bounce: the spin carried through the bounce).
    pub a_after_bounce: Option<[f64; 3]>,
    /// Samples pushed / rejected (outliers included), fits from scratch / warm.
    pub counts: [u64; 4],
    /// A sample held after a jump ([`PushOutcome::Held`]): `[t, x, y, z]`.
    pub pending: Option<[f64; 4]>,
}

impl Default for OnlineSpinState {
    fn default() -> Self {
        Self {
            ring: [[0.0; 4]; RING],
            head: 0,
            len: 0,
            bounced: false,
            last_fit: None,
            since_full: 0,
            a_after_bounce: None,
            counts: [0; 4],
            pending: None,
        }
    }
}

impl OnlineSpinState {
    /// Samples of the current flight in the buffer.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the buffer is empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Sample `k` of the buffer (0 = oldest): `[t, x, y, z]`.
    fn get(&self, k: usize) -> [f64; 4] {
        self.ring[(self.head + RING - self.len + k) % RING]
    }

    fn push_raw(&mut self, s: [f64; 4]) {
        self.ring[self.head] = s;
        self.head = (self.head + 1) % RING;
        self.len = (self.len + 1).min(RING);
    }

    /// Keeps only the last `keep` samples.
    fn keep_last(&mut self, keep: usize) {
        self.len = self.len.min(keep);
    }

    /// Clears the flight (a new ball).
    pub fn reset(&mut self) {
        *self = Self {
            counts: self.counts,
            ..Self::default()
        };
    }

    /// Adds a vision sample at `t_s` (s) of the ball centre `p_m` (m) (module docs).
    pub fn push(&mut self, params: &OnlineSpinParams, t_s: f64, p_m: [f64; 3]) -> PushOutcome {
        if !(t_s.is_finite() && p_m.iter().all(|x| x.is_finite())) {
            self.counts[1] += 1;
            return PushOutcome::Rejected;
        }
        if let Some(last) = (self.len > 0).then(|| self.get(self.len - 1)) {
            if t_s <= last[0] {
                self.counts[1] += 1;
                return PushOutcome::Rejected;
            }
            let s = [t_s, p_m[0], p_m[1], p_m[2]];
            if t_s - last[0] > params.max_gap_s {
                self.reset();
                self.push_raw(s);
                self.counts[0] += 1;
                return PushOutcome::NewFlight;
            }
            let near = |a: [f64; 4]| {
                ((s[1] - a[1]).powi(2) + (s[2] - a[2]).powi(2) + (s[3] - a[3]).powi(2)).sqrt()
                    <= params.max_jump_m
            };
            if !near(last) {
                // A jump: an outlier, or the first sample of a new ball; the next decides.
                if let Some(c) = self.pending
                    && t_s - c[0] <= params.max_gap_s
                    && near(c)
                {
                    self.reset();
                    self.push_raw(c);
                    self.push_raw(s);
                    self.counts[0] += 2;
                    return PushOutcome::NewFlight;
                }
                if self.pending.replace(s).is_some() {
                    self.counts[1] += 1;
                }
                return PushOutcome::Held;
            }
            if self.pending.take().is_some() {
                // The held sample was an outlier: the flight goes on.
                self.counts[1] += 1;
            }
        }
        self.push_raw([t_s, p_m[0], p_m[1], p_m[2]]);
        self.counts[0] += 1;
        if !self.bounced && self.bounce_at_second_last(params) {
            // Keep the sample after the minimum only (the minimum may be in contact).
            self.keep_last(1);
            self.bounced = true;
            self.last_fit = None;
            self.since_full = 0;
            return PushOutcome::Bounced;
        }
        PushOutcome::Appended
    }

    /// Whether the second-last sample is the bounce's minimum (module docs).
    fn bounce_at_second_last(&self, params: &OnlineSpinParams) -> bool {
        let n = self.len;
        if n < 4 {
            return false;
        }
        let (a, b, c, d) = (
            self.get(n - 4),
            self.get(n - 3),
            self.get(n - 2),
            self.get(n - 1),
        );
        let is_min = c[3] <= b[3] && c[3] < d[3];
        let near = (c[3] - params.plane_z_m).abs() <= params.bounce_band_m;
        let fall = (a[3] - b[3]) / (b[0] - a[0]);
        let rise = (d[3] - c[3]) / (d[0] - c[0]);
        is_min && near && fall >= params.min_vz_mps && rise >= params.min_vz_mps
    }

    /// Predicts the apex after the bounce from the buffer (module docs).
    pub fn predict(&mut self, params: &OnlineSpinParams) -> Result<OnlinePrediction, OnlineError> {
        let n = self.len;
        if n == 0 {
            return Err(OnlineError::TooFewSamples(0));
        }
        let t_last = self.get(n - 1)[0];
        let first = (0..n)
            .find(|&k| self.get(k)[0] >= t_last - params.window_s - 1e-12)
            .unwrap_or(0);
        let m = n - first;
        if m < params.min_samples {
            return Err(OnlineError::TooFewSamples(m));
        }
        let mut ts = Vec::with_capacity(m);
        let mut ps = Vec::with_capacity(m);
        for k in first..n {
            let s = self.get(k);
            ts.push(s[0]);
            ps.push([s[1], s[2], s[3]]);
        }
        let mut opts = params.fit_options();
        let full_due = params.full_refit_every > 0 && self.since_full >= params.full_refit_every;
        let (arc, warm) = match (self.bounced, self.a_after_bounce) {
            (true, Some(a_after)) => {
                // After the bounce: the spin the bounce left is held, (p, v) fitted.
                opts.with_spin = false;
                let (start, iters, warm) = match self.last_fit {
                    Some(prev) if !full_due => (prev, params.warm_iters, true),
                    _ => (
                        fit_spin_arc(&ts, &ps, &opts).ok_or(OnlineError::FitFailed)?,
                        FULL_ITERS,
                        false,
                    ),
                };
                let prev = SpinArc {
                    a: a_after,
                    ..start
                };
                (
                    refit_spin_arc(&ts, &ps, &prev, &opts, iters).ok_or(OnlineError::FitFailed)?,
                    warm,
                )
            }
            _ => match self.last_fit {
                Some(prev) if !full_due => {
                    match refit_spin_arc(&ts, &ps, &prev, &opts, params.warm_iters) {
                        Some(a) => (a, true),
                        None => (
                            fit_spin_arc(&ts, &ps, &opts).ok_or(OnlineError::FitFailed)?,
                            false,
                        ),
                    }
                }
                _ => (
                    fit_spin_arc(&ts, &ps, &opts).ok_or(OnlineError::FitFailed)?,
                    false,
                ),
            },
        };
        if warm {
            self.counts[3] += 1;
            self.since_full += 1;
        } else {
            self.counts[2] += 1;
            self.since_full = 0;
        }
        self.last_fit = Some(arc);
        let model = &params.model;
        let state = arc.state(model.km);
        let (bounce, apex, spin_after) = if self.bounced {
            (
                None,
                apex_of_flight(model, &state, params.dt_s, params.horizon_s)?,
                state.w,
            )
        } else {
            let f = rollout(
                model,
                &state,
                params.plane_z_m,
                &[],
                params.dt_s,
                params.horizon_s,
            );
            if let Some(w) = f.spin_after {
                self.a_after_bounce = Some(w.map(|x| x * model.km));
            }
            match (f.bounce, f.apex, f.spin_after) {
                (Some(b), Some(a), Some(w)) => {
                    let v = velocity_at_apex(model, &f, &state, params);
                    (Some(b), (a.0, a.1, v), w)
                }
                _ => return Err(OnlineError::NoApex),
            }
        };
        Ok(OnlinePrediction {
            state,
            bounce,
            apex: (apex.0, apex.1),
            apex_v_mps: apex.2,
            spin_after_radps: spin_after,
            warm,
            rms_m: arc.rms_m,
            samples: m,
        })
    }
}

/// The horizontal velocity at the apex of a roll-out through the bounce: central
/// difference of the roll-out's positions 1 ms either side of the apex time, m/s.
fn velocity_at_apex(
    model: &SpinModel,
    f: &crate::spin::Forecast,
    state: &SpinState,
    params: &OnlineSpinParams,
) -> [f64; 3] {
    let Some((ta, _)) = f.apex else {
        return [0.0; 3];
    };
    let h = 1e-3;
    let g = rollout(
        model,
        state,
        params.plane_z_m,
        &[ta - h, ta + h],
        params.dt_s,
        params.horizon_s,
    );
    match g.at.as_slice() {
        [a, b] => [(b[0] - a[0]) / (2.0 * h), (b[1] - a[1]) / (2.0 * h), 0.0],
        _ => [0.0; 3],
    }
}

/// The apex of a flight without bounce (`v_z` = 0 going down) from `state`: time s,
/// position m, velocity m/s (its `v_z` reported as 0); [`crate::apex::apex_of_flight`]
/// with the spin model's flight, at most 100 000 steps.
fn apex_of_flight(
    model: &SpinModel,
    state: &SpinState,
    dt_s: f64,
    horizon_s: f64,
) -> Result<(f64, [f64; 3], [f64; 3]), OnlineError> {
    let flight = MagnusFlight {
        a: Vector3::new(state.w[0], state.w[1], state.w[2]) * model.km,
        kd_per_m: model.kd_per_m,
        g_mps2: model.g_mps2,
    };
    let p = Vector3::new(state.p[0], state.p[1], state.p[2]);
    let v = Vector3::new(state.v[0], state.v[1], state.v[2]);
    if v.z <= 0.0 {
        return Err(OnlineError::PastApex);
    }
    let n = ((horizon_s / dt_s).ceil() as usize).min(100_000);
    let (t, (pa, va)) = crate::apex::apex_of_flight(&flight, &(p, v), state.t_s, dt_s, n)
        .map_err(|_| OnlineError::NoApex)?;
    Ok((t, [pa.x, pa.y, pa.z], [va.x, va.y, 0.0]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    /// Times, positions, bounce time, (apex time, apex).
    type Synthetic = (Vec<f64>, Vec<[f64; 3]>, f64, (f64, [f64; 3]));

    /// A seeded synthetic ball: samples at 180 Hz with noise `sd` from launch to past
    /// the apex after the bounce, and the true apex.
    fn synthetic(model: &SpinModel, plane: f64, w: [f64; 3], seed: u64, sd: f64) -> Synthetic {
        let s = SpinState {
            t_s: 0.0,
            p: [0.0, 0.0, 1.05],
            v: [5.2, 0.05, 1.4],
            w,
        };
        let truth = rollout(model, &s, plane, &[], 0.0005, 2.0);
        let (tb, ta) = (truth.bounce.unwrap().0, truth.apex.unwrap());
        let ts: Vec<f64> = (0..)
            .map(|k| k as f64 / 180.0)
            .take_while(|&t| t < ta.0 + 0.05)
            .collect();
        let f = rollout(model, &s, plane, &ts, 0.0005, 2.0);
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let n = Normal::new(0.0, sd.max(1e-12)).unwrap();
        let ps =
            f.at.iter()
                .map(|p| {
                    [
                        p[0] + n.sample(&mut rng),
                        p[1] + n.sample(&mut rng),
                        p[2] + n.sample(&mut rng),
                    ]
                })
                .collect();
        (ts, ps, tb, ta)
    }

    fn params(model: SpinModel, plane: f64) -> OnlineSpinParams {
        OnlineSpinParams {
            model,
            plane_z_m: plane,
            ..OnlineSpinParams::default()
        }
    }

    /// Known spin (backspin, topspin, side spin; seeds 1-6, 1 mm noise): fed at 180 Hz and
    /// predicted at 60 Hz, the prediction at the last tick before the bounce finds the true
    /// apex after the bounce within 1.5 cm, the bounce within 1 cm, and the spin across the
    /// flight within 15 %; after the bounce the post-bounce arc predicts it within 1.5 cm.
    #[test]
    fn predicts_the_apex_of_seeded_spinning_balls() {
        let model = SpinModel {
            km: 0.003,
            restitution: 0.93,
            friction: 0.3,
            kd_per_m: 0.12,
            ..SpinModel::default()
        };
        let plane = 0.795;
        let spins = [
            [0.0, -200.0, 0.0],
            [0.0, 150.0, 0.0],
            [0.0, -80.0, 30.0],
            [0.0, 0.0, 0.0],
            [0.0, 220.0, -20.0],
            [0.0, -250.0, 10.0],
        ];
        let p = params(model, plane);
        for (seed, w) in spins.iter().enumerate() {
            let (ts, ps, tb, ta) = synthetic(&model, plane, *w, seed as u64 + 1, 0.001);
            let mut st = OnlineSpinState::default();
            let mut before = None;
            let mut after = None;
            let mut warm = 0;
            for (k, (&t, &x)) in ts.iter().zip(&ps).enumerate() {
                let out = st.push(&p, t, x);
                assert_ne!(out, PushOutcome::Rejected);
                if k % 3 == 2
                    && let Ok(pr) = st.predict(&p)
                {
                    warm += pr.warm as usize;
                    if t < tb {
                        before = Some(pr);
                    } else if t < ta.0 - 0.08 && st.bounced {
                        after = Some(pr);
                    }
                }
            }
            assert!(st.bounced, "seed {seed}: bounce not found");
            assert!(warm > 10, "seed {seed}: warm starts {warm}");
            let b = before.expect("a prediction before the bounce");
            let d = |a: [f64; 3], b: [f64; 3]| {
                ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
            };
            let e_apex = d(b.apex.1, ta.1);
            assert!(e_apex < 0.015, "seed {seed}: apex error {e_apex} m");
            assert!((b.apex.0 - ta.0).abs() < 0.01, "seed {seed}: apex time");
            let fr = rollout(
                &model,
                &SpinState {
                    t_s: 0.0,
                    p: [0.0, 0.0, 1.05],
                    v: [5.2, 0.05, 1.4],
                    w: *w,
                },
                plane,
                &[],
                0.0005,
                2.0,
            );
            let pb = fr.bounce.unwrap();
            assert!(d(b.bounce.unwrap().1, pb.1) < 0.01, "seed {seed}: bounce");
            // The spin the bounce leaves (about y, across this flight along +x), as the
            // truth's bounce leaves it: within 15 % of the true spin before the bounce.
            let w_after = fr.spin_after.unwrap();
            if w[1].abs() > 100.0 {
                assert!(
                    (b.state.w[1] - w[1]).abs() < 0.15 * w[1].abs(),
                    "seed {seed}: spin {:?} vs {w:?}",
                    b.state.w
                );
                assert!(
                    (b.spin_after_radps[1] - w_after[1]).abs() < 0.15 * w[1].abs(),
                    "seed {seed}: spin after the bounce {:?} vs {w_after:?}",
                    b.spin_after_radps
                );
            }
            let a = after.expect("a prediction after the bounce");
            assert!(a.bounce.is_none());
            // After the bounce the held spin is published: the last roll-out's.
            let held = st.a_after_bounce.unwrap().map(|x| x / model.km);
            for (x, y) in a.spin_after_radps.iter().zip(held) {
                assert!(
                    (x - y).abs() < 1e-9 * y.abs().max(1.0),
                    "seed {seed}: held spin"
                );
            }
            let e_after = d(a.apex.1, ta.1);
            assert!(
                e_after < 0.015,
                "seed {seed}: post-bounce apex {e_after} m from {} samples",
                a.samples
            );
        }
    }

    /// The warm-started prediction agrees with a fit from scratch on the same samples
    /// (the offline evaluation's prediction: `fit_spin_arc` over the last `window_s` and
    /// `rollout`) within 2 mm at the apex.
    #[test]
    fn warm_start_agrees_with_the_offline_fit() {
        let model = SpinModel {
            km: 0.003,
            ..SpinModel::default()
        };
        let plane = 0.795;
        let p = params(model, plane);
        for seed in 1..=4u64 {
            let (ts, ps, tb, _) = synthetic(&model, plane, [0.0, -150.0, 10.0], seed, 0.0015);
            let mut st = OnlineSpinState::default();
            let mut last = None;
            for (k, (&t, &x)) in ts.iter().zip(&ps).enumerate() {
                if t >= tb {
                    break;
                }
                st.push(&p, t, x);
                if (k % 3 == 2 || ts[k + 1] >= tb)
                    && let Ok(pr) = st.predict(&p)
                {
                    last = Some((k, pr));
                }
            }
            let (k, online) = last.unwrap();
            assert!(online.warm);
            let t_end = ts[k];
            let s = (0..=k)
                .find(|&j| ts[j] >= t_end - p.window_s - 1e-12)
                .unwrap();
            let arc = fit_spin_arc(&ts[s..=k], &ps[s..=k], &p.fit_options()).unwrap();
            let f = rollout(
                &model,
                &arc.state(model.km),
                plane,
                &[],
                p.dt_s,
                p.horizon_s,
            );
            let off = f.apex.unwrap().1;
            let e = ((off[0] - online.apex.1[0]).powi(2)
                + (off[1] - online.apex.1[1]).powi(2)
                + (off[2] - online.apex.1[2]).powi(2))
            .sqrt();
            assert!(e < 0.002, "seed {seed}: online vs offline apex {e} m");
        }
    }

    /// Outliers of the vision (0.45 m off), one in mid-flight and one at the bounce's
    /// minimum (as the simulated vision makes them): dropped, the bounce found, and the
    /// apex predicted after the bounce within 1.5 cm (without the held sample the flight
    /// would restart after the bounce and predict a second one).
    #[test]
    fn outliers_at_the_bounce_are_dropped() {
        let model = SpinModel {
            km: 0.003,
            ..SpinModel::default()
        };
        let plane = 0.795;
        let p = params(model, plane);
        let (ts, mut ps, tb, ta) = synthetic(&model, plane, [0.0, -150.0, 0.0], 7, 0.001);
        let at_bounce = ts.iter().position(|&t| t >= tb).unwrap();
        for k in [at_bounce / 2, at_bounce] {
            ps[k] = [ps[k][0] - 0.2, ps[k][1] + 0.1, ps[k][2] - 0.4];
        }
        let mut st = OnlineSpinState::default();
        let mut after = None;
        for (k, (&t, &x)) in ts.iter().zip(&ps).enumerate() {
            let out = st.push(&p, t, x);
            assert!(
                out != PushOutcome::NewFlight,
                "sample {k} started a new flight"
            );
            if k % 3 == 2
                && st.bounced
                && t < ta.0 - 0.08
                && let Ok(pr) = st.predict(&p)
            {
                after = Some(pr);
            }
        }
        assert!(st.bounced);
        assert_eq!(st.counts[1], 2, "the two outliers dropped");
        let a = after.expect("a prediction after the bounce");
        let e = ((a.apex.1[0] - ta.1[0]).powi(2)
            + (a.apex.1[1] - ta.1[1]).powi(2)
            + (a.apex.1[2] - ta.1[2]).powi(2))
        .sqrt();
        assert!(e < 0.015, "apex after the bounce {e} m");
    }

    #[test]
    fn gaps_jumps_and_bad_samples() {
        let p = OnlineSpinParams::default();
        let mut st = OnlineSpinState::default();
        assert_eq!(st.push(&p, 0.0, [0.0, 0.0, 1.0]), PushOutcome::Appended);
        assert_eq!(st.push(&p, 0.0, [0.0, 0.0, 1.0]), PushOutcome::Rejected);
        assert_eq!(
            st.push(&p, 0.01, [f64::NAN, 0.0, 1.0]),
            PushOutcome::Rejected
        );
        assert_eq!(st.push(&p, 0.3, [0.0, 0.0, 1.0]), PushOutcome::NewFlight);
        // A jump is held; the next sample near the flight drops it (an outlier) ...
        assert_eq!(st.push(&p, 0.31, [1.0, 0.0, 1.0]), PushOutcome::Held);
        assert_eq!(st.push(&p, 0.32, [0.0, 0.01, 1.0]), PushOutcome::Appended);
        assert_eq!((st.len(), st.pending), (2, None));
        // ... a jump followed by a jump elsewhere: the first dropped, the second held ...
        assert_eq!(st.push(&p, 0.33, [1.0, 0.0, 1.0]), PushOutcome::Held);
        assert_eq!(st.push(&p, 0.34, [0.0, 1.0, 1.0]), PushOutcome::Held);
        assert_eq!(st.pending, Some([0.34, 0.0, 1.0, 1.0]));
        // ... and the next near the held one starts a new flight with both.
        assert_eq!(st.push(&p, 0.35, [0.0, 1.01, 1.0]), PushOutcome::NewFlight);
        assert_eq!((st.len(), st.pending), (2, None));
        assert_eq!(st.counts[1], 4, "rejected: 2 bad, 2 outliers");
        assert_eq!(st.push(&p, 0.5, [1.0, 0.0, 1.0]), PushOutcome::NewFlight);
        assert_eq!(st.len(), 1);
        assert_eq!(st.predict(&p), Err(OnlineError::TooFewSamples(1)));
        assert!(OnlineSpinParams { window_s: 2.0, ..p }.validate().is_err());
        assert!(
            OnlineSpinParams {
                min_samples: 3,
                ..p
            }
            .validate()
            .is_err()
        );
        assert!(p.validate().is_ok());
    }
}
