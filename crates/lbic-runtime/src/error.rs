//! Errors of the runtime: invalid configuration, failing plant or world, log mismatches.

use lbic_core::PlantError;

/// A configuration of the loop is invalid (the message names the field and the bound).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// A rate.
    #[error(transparent)]
    Rate(#[from] crate::schedule::RateError),
    /// The EKF or the prediction.
    #[error("predictor: {0}")]
    Predictor(lbic_ball::ParamError),
    /// The planning component.
    #[error(transparent)]
    Planning(#[from] PlanningError),
    /// PID gains.
    #[error("controller: {0}")]
    Control(lbic_control::ControlError),
    /// Pressure limits, or the scene's arm (geometry, rest, joint ranges, racket).
    #[error("arm: {0}")]
    Arm(lbic_arm::ArmError),
    /// The scene's table or flight model.
    #[error("scene: {0}")]
    Scene(lbic_ball::ParamError),
    /// Another field of the round configuration.
    #[error("round.{field} = {value}: must be {bound}")]
    Round {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// The bound.
        bound: &'static str,
    },
}

// Conversions without `#[from]`: the message already shows the cause, which as an error
// `source` would be printed twice in a cause chain.
impl From<lbic_ball::ParamError> for ConfigError {
    fn from(e: lbic_ball::ParamError) -> Self {
        Self::Predictor(e)
    }
}

impl From<lbic_control::ControlError> for ConfigError {
    fn from(e: lbic_control::ControlError) -> Self {
        Self::Control(e)
    }
}

impl From<lbic_arm::ArmError> for ConfigError {
    fn from(e: lbic_arm::ArmError) -> Self {
        Self::Arm(e)
    }
}

/// Invalid planning parameters ([`crate::planning::PlanningParams::validate`]; defined here,
/// with the other configuration errors, so that this module depends on no component).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanningError {
    /// A threshold is out of range.
    #[error("planning.{field} = {value}: must be {bound}")]
    Invalid {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// The bound.
        bound: &'static str,
    },
    /// The planner configuration is invalid.
    #[error(transparent)]
    Plan(#[from] lbic_plan::PlanError),
}

/// Why a round could not be run to its end.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RoundError {
    /// Invalid configuration.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The plant failed.
    #[error("plant failed at t = {t_ns} ns: {cause}")]
    Plant {
        /// Round time, ns.
        t_ns: lbic_core::TimeNs,
        /// The plant's error.
        cause: PlantError,
    },
    /// The ball world failed.
    #[error("ball world failed at t = {t_ns} ns: {reason}")]
    World {
        /// Round time, ns.
        t_ns: lbic_core::TimeNs,
        /// Why.
        reason: String,
    },
    /// A real-time thread panicked or could not be joined.
    #[error("real-time task `{task}` failed: {reason}")]
    Thread {
        /// The task.
        task: &'static str,
        /// Why.
        reason: String,
    },
}
