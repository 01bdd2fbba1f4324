//! Reference trajectories of the paper's Section 3.1: the closed-form penalised
//! minimum-jerk planner in the cylinder frame, re-planning, and the distribution
//! `p_ydes` of references sampled from ball interceptions.

pub mod config;
pub mod error;
pub mod lu;
pub mod plan;
pub mod reference;
pub mod segment;
pub mod ydes;

pub use config::{AlphaTable, PlanConfig, SwingDirection};
pub use error::{BallTrajectoryError, LoadError, PlanError};
pub use plan::{CylinderPlan, HitTarget, Plan, PlanSegment, Planner, SegmentKind};
pub use reference::{CSV_HEADER, JointReference, RefSample};
pub use segment::{Kin1, Segment};
pub use ydes::{
    BallSample, BounceDetection, Interception, InterceptionSet, RecordedInterception,
    ReferenceSampler, SampledReference, SamplerConfig, Split, interception_from_ball,
    load_pamy1_interceptions, pamy1_world_from_vision,
};
