//! Low-level control (100 Hz): feedforward plus the FACTS tracking PID, pressures to the
//! plant (the paper's Fig. 2b).
//!
//! At tick `t` with the observation `q(t)`, the reference sample `k = (t - t0) / 10 ms`
//! (`r = q_rest + q_rel[k]` for DoF0-2 while `0 <= k < len`, else rest; DoF3 always rest)
//! and the feedforward row `u_ff[k]` (0 outside it, or if it belongs to another origin):
//!
//! ```text
//! e = r - q(t)                                   (rad)
//! u = clip(u_ff[k] + PID(e), PressureLimits)     (pressure units; PID with dt = 0.01 s)
//! ```

use lbic_arm::{PressureLimits, REST_Q_RAD};
use lbic_control::{ControlError, PidConfig, PidState};
use lbic_core::time::CONTROL_PERIOD_NS;
use lbic_core::{CONTROL_DT_S, NUM_DOFS, NUM_LEARNED_DOFS, TimeNs};
use serde::{Deserialize, Serialize};

use crate::error::ConfigError;
use crate::messages::{CommandMsg, FeedforwardMsg, ObservationMsg, ReferenceMsg};

/// Parameters of the low-level controller (`Default`: FACTS tracking gains and limits).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerParams {
    /// PID gains per DoF.
    pub pid: PidConfig,
    /// Pressure limits (the command is clipped into `u_range`).
    pub limits: PressureLimits,
    /// Rest posture, rad (absolute).
    pub rest_q_rad: [f64; NUM_DOFS],
}

impl Default for ControllerParams {
    fn default() -> Self {
        Self {
            pid: PidConfig::default(),
            limits: PressureLimits::default(),
            rest_q_rad: REST_Q_RAD,
        }
    }
}

impl ControllerParams {
    /// Checks the gains, the limits and that the rest posture is finite.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.pid.validate()?;
        self.limits.validate()?;
        if let Some((i, &v)) = self
            .rest_q_rad
            .iter()
            .enumerate()
            .find(|(_, v)| !v.is_finite())
        {
            return Err(ConfigError::Control(ControlError::InvalidParameter {
                field: format!("controller.rest_q_rad[{i}]"),
                value: v,
                reason: "must be finite",
            }));
        }
        Ok(())
    }
}

/// The controller (immutable; state in [`ControllerState`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Controller {
    params: ControllerParams,
}

/// PID states of DoF0..3.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControllerState {
    /// One PID state per DoF.
    pub pid: [PidState; NUM_DOFS],
}

impl Controller {
    /// Validates the parameters.
    pub fn new(params: ControllerParams) -> Result<Self, ConfigError> {
        params.validate()?;
        Ok(Self { params })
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
        let mut r = self.params.rest_q_rad;
        let mut u_ff = [0.0; NUM_DOFS];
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
        let raw: [f64; NUM_DOFS] = std::array::from_fn(|d| u_ff[d] + fb[d]);
        let (u, _) = self.params.limits.clip(&raw);
        CommandMsg {
            t_ns,
            obs_t_ns: obs.t_ns,
            u,
            u_ff,
            r_rad: r,
        }
    }
}
