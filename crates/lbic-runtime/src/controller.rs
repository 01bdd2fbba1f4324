//! Low-level control (100 Hz): feedforward plus the FACTS tracking PID, pressures to the
//! plant (the paper's Fig. 2b).
//!
//! At tick `t` with the observation `q(t)`, the reference sample `k = (t - t0) / 10 ms`
//! (`r = q_rest + q_rel[k]` for DoF0-2 while `0 <= k < len`, else rest; DoF3 always held at
//! `q_rest[3] + racket_roll_rad` (the scene's arm) plus the reference's `roll_extra_rad` once a plan exists,
//! the blade's tilt for the return)
//! and the feedforward row `u_ff[k]` (0 outside it, or if it belongs to another origin):
//!
//! ```text
//! e = r - q(t)                                   (rad)
//! u = clip(u_ff[k] + PID(e), PressureLimits)     (pressure units; PID with dt = 0.01 s;
//!                                                 lbic_control::tracking::lbic_law)
//! ```

use lbic_arm::{ArmScene, PressureLimits};
use lbic_control::{PidConfig, PidState};
use lbic_core::time::CONTROL_PERIOD_NS;
use lbic_core::{CONTROL_DT_S, NUM_DOFS, NUM_LEARNED_DOFS, TimeNs};
use serde::{Deserialize, Serialize};

use crate::error::ConfigError;
use crate::messages::{CommandMsg, FeedforwardMsg, ObservationMsg, ReferenceMsg};

/// Parameters of the low-level controller (`Default`: FACTS tracking gains and limits). The
/// rest posture and the held racket roll are the scene's ([`ArmScene`], given to
/// [`Controller::new`]).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerParams {
    /// PID gains per DoF.
    pub pid: PidConfig,
    /// Pressure limits (the command is clipped into `u_range`).
    pub limits: PressureLimits,
}

impl ControllerParams {
    /// Checks the gains and the limits.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.pid.validate()?;
        self.limits.validate()?;
        Ok(())
    }
}

/// The controller (immutable; state in [`ControllerState`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Controller {
    params: ControllerParams,
    /// The rest posture with DoF3 at its held roll, rad.
    held_rad: [f64; NUM_DOFS],
}

/// PID states of DoF0..3.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControllerState {
    /// One PID state per DoF.
    pub pid: [PidState; NUM_DOFS],
}

impl Controller {
    /// Validates the parameters and the arm; the controller holds the arm at `arm`'s rest
    /// posture, DoF3 at its held roll (`rest_q_rad[3] + racket_roll_rad`).
    pub fn new(params: ControllerParams, arm: &ArmScene) -> Result<Self, ConfigError> {
        params.validate()?;
        arm.validate()?;
        let mut held_rad = arm.rest_q_rad;
        held_rad[3] = arm.held_roll_q_rad();
        Ok(Self { params, held_rad })
    }

    /// The parameters.
    pub fn params(&self) -> &ControllerParams {
        &self.params
    }

    /// One tick at `t_ns` (module doc).
    pub fn step(
        &self,
        st: &mut ControllerState,
        obs: &ObservationMsg,
        reference: &ReferenceMsg,
        ff: &FeedforwardMsg,
        t_ns: TimeNs,
    ) -> CommandMsg {
        let mut r = self.held_rad;
        let mut u_ff = [0.0; NUM_DOFS];
        if reference.version > 0 {
            r[3] += reference.roll_extra_rad;
        }
        if reference.version > 0 && t_ns >= reference.t0_ns {
            let k = ((t_ns - reference.t0_ns) / CONTROL_PERIOD_NS) as usize;
            if let Some(s) = reference.samples().get(k) {
                for d in 0..NUM_LEARNED_DOFS {
                    r[d] += s[d];
                }
            }
            if ff.ref_version > 0 && ff.t0_ns == reference.t0_ns && (k as u64) < ff.len {
                u_ff = ff.u[k];
            }
        }
        let e: [f64; NUM_DOFS] = std::array::from_fn(|d| r[d] - obs.q_rad[d]);
        let fb = self.params.pid.step(&mut st.pid, &e, CONTROL_DT_S);
        let (lo, hi) = self.params.limits.u_ranges();
        let u = lbic_control::tracking::lbic_law(&u_ff, &fb, &lo, &hi);
        CommandMsg {
            t_ns,
            obs_t_ns: obs.t_ns,
            u,
            u_ff,
            r_rad: r,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use lbic_arm::REST_Q_RAD;

    #[test]
    fn the_lbic_law_is_the_robot_descriptions_clip_of_the_sum() {
        // Cross-check of the one law against PressureLimits::clip (the robot description's
        // admissible ranges), over a seeded sweep through and beyond every DoF's range,
        // NaN and infinities included.
        use rand::{RngExt, SeedableRng};
        let limits = PressureLimits::default();
        let (lo, hi) = limits.u_ranges();
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let specials = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 0.0];
        for k in 0..2000 {
            let u_ff: [f64; NUM_DOFS] =
                std::array::from_fn(|_| rng.random_range(-20000.0..20000.0));
            let mut u_fb: [f64; NUM_DOFS] =
                std::array::from_fn(|_| rng.random_range(-20000.0..20000.0));
            if k % 50 == 0 {
                u_fb[k / 50 % NUM_DOFS] = specials[k / 200 % specials.len()];
            }
            let sum: [f64; NUM_DOFS] = std::array::from_fn(|d| u_ff[d] + u_fb[d]);
            let law = lbic_control::tracking::lbic_law(&u_ff, &u_fb, &lo, &hi);
            assert_eq!(law, limits.clip(&sum).0, "u_ff {u_ff:?} u_fb {u_fb:?}");
            assert!(law.iter().all(|v| v.is_finite()));
        }
    }

    #[test]
    fn dof3_is_held_at_the_racket_roll_and_a_bad_roll_is_refused() {
        let arm = ArmScene {
            racket_roll_rad: 0.3,
            ..ArmScene::default()
        };
        let c = Controller::new(ControllerParams::default(), &arm).unwrap();
        let mut st = ControllerState::default();
        let obs = ObservationMsg {
            t_ns: 0,
            q_rad: REST_Q_RAD,
        };
        let cmd = c.step(
            &mut st,
            &obs,
            &ReferenceMsg::default(),
            &FeedforwardMsg::default(),
            0,
        );
        assert_eq!(cmd.r_rad[3], REST_Q_RAD[3] + 0.3);
        assert_eq!(cmd.r_rad[..3], REST_Q_RAD[..3]);
        // A plan's extra roll adds to it.
        let planned = ReferenceMsg {
            version: 1,
            t0_ns: 1_000_000_000,
            roll_extra_rad: 0.1,
            ..ReferenceMsg::default()
        };
        let mut st2 = ControllerState::default();
        let cmd2 = c.step(&mut st2, &obs, &planned, &FeedforwardMsg::default(), 0);
        assert!((cmd2.r_rad[3] - (REST_Q_RAD[3] + 0.4)).abs() < 1e-15);
        // at rest but 0.3 rad short of the roll: the DoF3 PID pushes, the others do not
        assert!(cmd.u[3] != 0.0);
        assert!(cmd.u[..3].iter().all(|u| *u == 0.0), "{:?}", cmd.u);
        for bad in [f64::NAN, 1.5] {
            let arm = ArmScene {
                racket_roll_rad: bad,
                ..ArmScene::default()
            };
            let e = Controller::new(ControllerParams::default(), &arm)
                .unwrap_err()
                .to_string();
            assert!(e.contains("racket_roll_rad"), "{e}");
        }
    }
}
