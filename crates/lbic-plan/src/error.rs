//! Errors of the planner, the interception extraction and the data loader.

use lbic_arm::ArmError;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Why a segment solve, a plan or a re-plan was rejected. Serialisable: the online loop's
/// round logs record a refused plan as this value (`lbic_runtime::RejectReason::Planner`).
#[derive(Debug, Clone, PartialEq, Error, Serialize, Deserialize)]
pub enum PlanError {
    /// A parameter or input value is invalid (non-finite, negative, out of its range).
    #[error("invalid planner input `{field}` = {value}: {reason}")]
    InvalidParameter {
        /// Name of the field or argument.
        field: String,
        /// The offending value.
        value: f64,
        /// What it should be.
        reason: String,
    },
    /// The 6x6 (or 3x3) boundary system of a segment was singular to working precision.
    #[error(
        "segment boundary system singular (alpha {alpha}, duration {duration_s} s, pivot {pivot:e} at step {step})"
    )]
    SingularBoundarySystem {
        /// The segment's alpha, 1/s.
        alpha: f64,
        /// The segment's duration, s.
        duration_s: f64,
        /// Elimination step of the failure.
        step: usize,
        /// The too-small pivot.
        pivot: f64,
    },
    /// The interception point cannot be reached (out of the arm's annulus of reach,
    /// on the vertical axis, or closer to it than `min_eta_m`).
    #[error("interception point {point_world_m:?} m unreachable: {reason}")]
    Unreachable {
        /// The requested point, world frame, m.
        point_world_m: [f64; 3],
        /// Why (the arm's message or the planner's radius limit).
        reason: String,
    },
    /// The planned motion leaves a joint range (the worst sample is reported).
    #[error(
        "plan leaves the range of DoF{dof} at t = {t_s:.3} s: {value_rad:.4} rad beyond the bound {bound_rad:.4} rad by {excess_rad:.4} rad ({excess_deg:.2} deg)"
    )]
    JointLimit {
        /// Index of the DoF.
        dof: usize,
        /// Plan time of the worst violation, s.
        t_s: f64,
        /// The planned angle, rad (absolute).
        value_rad: f64,
        /// The violated bound, rad.
        bound_rad: f64,
        /// By how much, rad.
        excess_rad: f64,
        /// By how much, degrees.
        excess_deg: f64,
    },
    /// The planned end-effector path leaves the workspace (IK fails) between the via points.
    #[error("planned path leaves the workspace at t = {t_s:.3} s (cylinder {cyl:?}): {cause}")]
    PathUnreachable {
        /// Plan time, s.
        t_s: f64,
        /// Cylinder coordinates (theta rad, eta m, xi m) at that time.
        cyl: [f64; 3],
        /// The arm's reason.
        cause: ArmError,
    },
    /// The interception is too close in time to plan (segment shorter than `min_segment_s`).
    #[error(
        "too late: interception at {t_hit_s:.3} s leaves {left_s:.3} s from {t_now_s:.3} s, less than min_segment_s = {min_segment_s} s"
    )]
    TooLate {
        /// Plan start (re-plan) time, s.
        t_now_s: f64,
        /// Requested interception time, s.
        t_hit_s: f64,
        /// `t_hit_s - t_now_s`, s.
        left_s: f64,
        /// The configured minimum, s.
        min_segment_s: f64,
    },
    /// The planned joint state became non-finite (should not happen for finite inputs).
    #[error("planned joint state not finite at t = {t_s:.3} s")]
    NonFinite {
        /// Plan time, s.
        t_s: f64,
    },
    /// The plan's span holds more reference samples than a reference may.
    #[error(
        "plan span {t_start_s}..{t_end_s} s at dt_s = {dt_s} s needs more than {max} reference samples"
    )]
    TooManySamples {
        /// Plan start, s.
        t_start_s: f64,
        /// Plan end, s.
        t_end_s: f64,
        /// Sample period, s.
        dt_s: f64,
        /// [`crate::config::MAX_REFERENCE_SAMPLES`].
        max: usize,
    },
    /// A re-plan time outside the previous plan's time span.
    #[error("time {t_s} s outside the plan's span {t_start_s}..{t_end_s} s")]
    OutOfSpan {
        /// Requested time, s.
        t_s: f64,
        /// Plan start, s.
        t_start_s: f64,
        /// Plan end, s.
        t_end_s: f64,
    },
    /// A new interception target was given at or after the previous plan's interception time.
    #[error(
        "re-plan at {t_now_s:.3} s is past the interception at {t_hit_s:.3} s: only the return can be re-planned (pass no target)"
    )]
    PastInterception {
        /// Re-plan time, s.
        t_now_s: f64,
        /// The previous plan's interception time, s.
        t_hit_s: f64,
    },
}

impl PlanError {
    pub(crate) fn invalid(field: &str, value: f64, reason: &str) -> Self {
        PlanError::InvalidParameter {
            field: field.to_string(),
            value,
            reason: reason.to_string(),
        }
    }
}

/// Why an interception could not be extracted from a ball trajectory.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum BallTrajectoryError {
    /// Too few samples, or non-finite / non-increasing time stamps.
    #[error("ball trajectory invalid: {0}")]
    Invalid(String),
    /// No table bounce (z minimum with vz turning from negative to positive near table height).
    #[error("no table bounce found near z = {table_z_m} m (lowest sample z = {min_z_m:.4} m)")]
    NoBounce {
        /// Expected bounce height (ball centre), m.
        table_z_m: f64,
        /// Lowest z of the trajectory, m.
        min_z_m: f64,
    },
    /// The trajectory ends before the apex after the bounce.
    #[error("no apex after the bounce at t = {t_bounce_s:.3} s (trajectory ends while rising)")]
    NoApex {
        /// Time of the bounce from the first sample, s.
        t_bounce_s: f64,
    },
}

/// Why a data file could not be loaded.
#[derive(Debug, Error)]
pub enum LoadError {
    /// The file could not be read.
    #[error("cannot read {path}: {cause}")]
    Io {
        /// The path.
        path: String,
        /// The OS error.
        cause: std::io::Error,
    },
    /// The header lacks a required column.
    #[error("{path}: missing column `{column}`")]
    MissingColumn {
        /// The path.
        path: String,
        /// The column.
        column: String,
    },
    /// A field could not be parsed.
    #[error("{path}:{line}: cannot parse `{field}` = `{text}`")]
    Parse {
        /// The path.
        path: String,
        /// 1-based line number.
        line: usize,
        /// Column name.
        field: String,
        /// The text found.
        text: String,
    },
}
