use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Why a kinematic query or a parameter set was rejected (serialisable, so the planner's
/// refusals carrying it can be logged as values).
#[derive(Debug, Clone, PartialEq, Error, Serialize, Deserialize)]
pub enum ArmError {
    /// The point is outside the annulus of reach `|l1 - l2| <= d <= l1 + l2`.
    #[error(
        "point at {distance_m:.4} m from the shoulder is out of reach ({min_m:.4}..{max_m:.4} m) by {excess_m:.4} m"
    )]
    Unreachable {
        /// Distance of the point from the shoulder, m.
        distance_m: f64,
        /// Smallest reachable distance, m.
        min_m: f64,
        /// Largest reachable distance, m.
        max_m: f64,
        /// How far outside the reachable annulus, m.
        excess_m: f64,
    },
    /// A joint angle is outside its range.
    #[error(
        "DoF{dof} angle {value_rad:.4} rad is beyond its limit {bound_rad:.4} rad by {excess_rad:.4} rad"
    )]
    JointLimit {
        /// Index of the DoF.
        dof: usize,
        /// The angle, rad.
        value_rad: f64,
        /// The violated bound, rad.
        bound_rad: f64,
        /// By how much, rad (positive).
        excess_rad: f64,
    },
    /// The kinematics are singular here (arm stretched, or the end effector on the vertical axis).
    #[error("singular configuration: {0}")]
    Singular(String),
    /// A parameter is invalid.
    #[error("invalid arm parameter `{field}`: {reason}")]
    InvalidParameter {
        /// The parameter's name.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
}
