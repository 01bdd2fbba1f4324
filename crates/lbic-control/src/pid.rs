//! Discrete PID law per DoF (100 Hz), with the gains of FACTS.md "Feedback".
//!
//! With the tracking error `e_k = y_des,k - y_k` (rad) and the period `dt` (s):
//!
//! ```text
//! I_k = I_{k-1} + e_k dt                     (rectangular integration, I_{-1} = 0)
//! D_k = (e_k - e_{k-1}) / dt                 (backward difference, D_0 = 0)
//! u_k = Kp e_k + Ki I_k + Kd D_k             (pressure units)
//! ```
//!
//! The FACTS gains are negative on DoF0-2 because those plants have negative
//! gain (more agonist pressure lowers the angle). The applied command is
//! `u = u_ff + u_k`; clipping is the plant's job.

use crate::error::ControlError;
use lbic_core::NUM_DOFS;
use serde::{Deserialize, Serialize};

/// PID gains of one DoF: `kp` pressure/rad, `ki` pressure/(rad s), `kd` pressure/(rad/s).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PidGains {
    /// Proportional gain, pressure units per rad.
    pub kp: f64,
    /// Integral gain, pressure units per (rad s).
    pub ki: f64,
    /// Derivative gain, pressure units per (rad/s).
    pub kd: f64,
}

impl PidGains {
    /// `PidGains { kp, ki, kd }`.
    pub const fn new(kp: f64, ki: f64, kd: f64) -> Self {
        Self { kp, ki, kd }
    }

    /// Checks that every gain is finite; `dof` names the DoF in the error.
    pub fn validate(&self, dof: usize) -> Result<(), ControlError> {
        for (name, v) in [("kp", self.kp), ("ki", self.ki), ("kd", self.kd)] {
            if !v.is_finite() {
                return Err(ControlError::InvalidParameter {
                    field: format!("pid[{dof}].{name}"),
                    value: v,
                    reason: "gain must be finite",
                });
            }
        }
        Ok(())
    }
}

/// State of one PID: the integral and the previous error.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PidState {
    /// `I_{k-1}`, rad s.
    pub integral: f64,
    /// `e_{k-1}`, rad (`None` before the first step).
    pub prev_error: Option<f64>,
}

/// A discrete PID of one DoF (immutable gains; the state is separate).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pid {
    gains: PidGains,
}

impl Pid {
    /// A PID with validated gains.
    pub fn new(gains: PidGains) -> Result<Self, ControlError> {
        gains.validate(0)?;
        Ok(Self { gains })
    }

    /// The gains.
    pub fn gains(&self) -> PidGains {
        self.gains
    }

    /// One step of the law in the module doc: error `e_k` (rad), period `dt_s` (s)
    /// -> command `u_k` (pressure units); updates `state`. With `dt_s <= 0` or not
    /// finite, the integral and derivative terms are skipped (P only) and the
    /// integral is kept. A non-finite error gives a non-finite command, which the
    /// plant refuses.
    pub fn step(&self, state: &mut PidState, error: f64, dt_s: f64) -> f64 {
        let g = self.gains;
        let dt_ok = dt_s.is_finite() && dt_s > 0.0;
        let mut u = g.kp * error;
        if dt_ok {
            state.integral += error * dt_s;
            u += g.ki * state.integral;
            if let Some(prev) = state.prev_error {
                u += g.kd * (error - prev) / dt_s;
            }
        }
        state.prev_error = Some(error);
        u
    }
}

/// Gains of all four DoFs (serde; `Default` = the FACTS tracking gains).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PidConfig {
    /// Gains of DoF0..DoF3.
    pub dofs: [PidGains; NUM_DOFS],
}

impl Default for PidConfig {
    fn default() -> Self {
        Self {
            dofs: tracking_gains(),
        }
    }
}

impl PidConfig {
    /// Checks every gain.
    pub fn validate(&self) -> Result<(), ControlError> {
        self.dofs
            .iter()
            .enumerate()
            .try_for_each(|(i, g)| g.validate(i))
    }

    /// Applies the PID law per DoF: errors (rad) -> commands (pressure units).
    pub fn step(
        &self,
        states: &mut [PidState; NUM_DOFS],
        errors: &[f64; NUM_DOFS],
        dt_s: f64,
    ) -> [f64; NUM_DOFS] {
        let mut u = [0.0; NUM_DOFS];
        for i in 0..NUM_DOFS {
            u[i] = Pid {
                gains: self.dofs[i],
            }
            .step(&mut states[i], errors[i], dt_s);
        }
        u
    }
}

/// Tracking PID of FACTS.md (newer angle sign): DoF0 (-13000, 0, -300),
/// DoF1 (-30000, 0, -300), DoF2 (-5000, -8000, -100), DoF3 (34222, 16737, 73) as (Kp, Ki, Kd).
pub fn tracking_gains() -> [PidGains; NUM_DOFS] {
    [
        PidGains::new(-13000.0, 0.0, -300.0),
        PidGains::new(-30000.0, 0.0, -300.0),
        PidGains::new(-5000.0, -8000.0, -100.0),
        PidGains::new(34222.0, 16737.0, 73.0),
    ]
}

/// Posture PID (back to rest) of FACTS.md: Kp (-35059, -82290, -36752, 34222),
/// Ki (-69680, -6520, -24606, 16737), Kd (-566.5, -484.1, -531.3, 73.2).
pub fn posture_gains() -> [PidGains; NUM_DOFS] {
    [
        PidGains::new(-35059.0, -69680.0, -566.5),
        PidGains::new(-82290.0, -6520.0, -484.1),
        PidGains::new(-36752.0, -24606.0, -531.3),
        PidGains::new(34222.0, 16737.0, 73.2),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::presets::set_a;
    use crate::tf::{TfState, TransferFunction};

    #[test]
    fn law_matches_its_equation() {
        let pid = Pid::new(PidGains::new(2.0, 3.0, 0.5)).unwrap();
        let mut s = PidState::default();
        // k = 0: I = 0.1 * 0.01, no derivative.
        let u0 = pid.step(&mut s, 0.1, 0.01);
        assert!((u0 - (0.2 + 3.0 * 0.001)).abs() < 1e-15);
        // k = 1: I = 0.001 + 0.003, D = (0.3 - 0.1) / 0.01 = 20.
        let u1 = pid.step(&mut s, 0.3, 0.01);
        assert!((u1 - (0.6 + 3.0 * 0.004 + 0.5 * 20.0)).abs() < 1e-12);
        assert!(Pid::new(PidGains::new(f64::NAN, 0.0, 0.0)).is_err());
        let e = PidConfig {
            dofs: [
                PidGains::default(),
                PidGains::new(0.0, f64::INFINITY, 0.0),
                PidGains::default(),
                PidGains::default(),
            ],
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().contains("pid[1].ki"));
    }

    /// Closed loop `u_k = PID(r - y_k)` on `tf` for `n` steps; returns `y_n`.
    fn closed_loop(tf: &TransferFunction, g: PidGains, r: f64, n: usize) -> Vec<f64> {
        let pid = Pid::new(g).unwrap();
        let (mut ps, mut ts) = (PidState::default(), TfState::rest(tf));
        let mut y = 0.0;
        let mut out = Vec::with_capacity(n);
        for _ in 0..n {
            let u = pid.step(&mut ps, r - y, 0.01);
            y = tf.step(&mut ts, u, 0.0);
            out.push(y);
        }
        out
    }

    #[test]
    fn proportional_loop_on_first_order_plant_matches_closed_form() {
        // y_{k+1} = a y_k + b u_k, u = kp (r - y): y_ss = b kp r / (1 - a + b kp).
        let (a, b, kp, r) = (0.9, 0.05, 2.0, 1.0);
        let tf = TransferFunction::new(vec![b], vec![1.0, -a], 0).unwrap();
        let y = closed_loop(&tf, PidGains::new(kp, 0.0, 0.0), r, 500);
        let y_ss = b * kp * r / (1.0 - a + b * kp);
        assert!((y[499] - y_ss).abs() < 1e-12);
        // An integral term removes the steady-state error.
        let y = closed_loop(&tf, PidGains::new(kp, 5.0, 0.0), r, 3000);
        assert!((y[2999] - r).abs() < 1e-9);
    }

    #[test]
    fn facts_tracking_gains_track_a_step_on_set_a() {
        // The FACTS gains close stable loops on set A (negative plant gains and
        // negative gains on DoF0-2). In steady state the derivative vanishes:
        // with Ki = 0, y_ss = r K Kp / (1 + K Kp) (K = DC gain); with Ki != 0, y_ss = r.
        let models = set_a();
        let gains = tracking_gains();
        let r = 0.1;
        for i in 0..NUM_DOFS {
            let y = closed_loop(&models[i], gains[i], r, 6000);
            assert!(
                y.iter().all(|v| v.is_finite() && v.abs() < 1.0),
                "DoF{i} diverged"
            );
            let k = models[i].dc_gain();
            let y_ss = if gains[i].ki == 0.0 {
                r * k * gains[i].kp / (1.0 + k * gains[i].kp)
            } else {
                r
            };
            assert!(k * gains[i].kp > 0.0, "DoF{i}: loop gain sign");
            let err = y[5000..]
                .iter()
                .fold(0.0f64, |m, v| m.max((v - y_ss).abs()));
            assert!(err < 1e-6, "DoF{i}: |y - y_ss| up to {err} (y_ss {y_ss})");
        }
    }
}
