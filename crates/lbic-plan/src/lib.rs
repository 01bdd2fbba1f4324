//! Reference trajectories of the paper's Section 3.1: the closed-form penalised
//! minimum-jerk planner in the cylinder frame, re-planning, and the distribution
//! `p_ydes` of references sampled from ball interceptions.

pub mod error;
pub mod lu;
pub mod segment;

pub use error::{BallTrajectoryError, LoadError, PlanError};
pub use segment::{Kin1, Segment};
