//! Reference trajectories of the paper's Section 3.1: the closed-form penalised
//! minimum-jerk planner in the cylinder frame, re-planning, and the distribution
//! `p_ydes` of references sampled from ball interceptions.
//!
//! * [`segment`]: one coordinate over one segment, `min ∫ jerk^2 + alpha^6 tau^2` with
//!   position, velocity and acceleration fixed at both ends, in closed form
//!   (`tau^(6) = alpha^6 tau`), stable for any `alpha T`, continuous as `alpha -> 0`.
//! * [`plan`]: [`Planner::plan`] (rest -> interception at T1 -> rest after T2 -> hold T3,
//!   sampled at 100 Hz through the arm's IK and checked against the workspace and the
//!   joint ranges) and [`Planner::replan`] (from any time of a previous plan, exactly
//!   continuous).
//! * [`reference`](mod@reference): the sampled [`JointReference`] and its CSV.
//! * [`hit`]: the hit selection, where on the predicted flight through the apex the
//!   racket meets the ball (return window, reach bound), for the online planner and the
//!   label sources alike.
//! * [`ydes`]: interceptions from ball trajectories (apex after the first bounce), the
//!   loader of the authors' `pamy1_interceptions.csv` with its frame, and the seeded
//!   [`ReferenceSampler`].
//!
//! Frames and angles follow `lbic-arm`: world z up, shoulder at (0, 0, 1.21) m, q0 = 0
//! along +x (across the table), positive towards +y (the net); cylinder coordinates `(theta = q0, eta = radius, xi = height above the
//! shoulder)`. Times in s from the launch; angles in rad; lengths in m.
//!
//! ```
//! use lbic_plan::{HitTarget, PlanConfig, Planner};
//! let planner = Planner::new(PlanConfig::default())?;
//! let plan = planner.plan(&HitTarget { point_world_m: [0.6, 0.2, 1.07], t_hit_s: 0.9 })?;
//! assert_eq!(plan.reference.len(), 261); // 0 ..= 2.6 s at 100 Hz
//! let again = planner.replan(&plan.cylinder, 0.3, None)?; // from t = 0.3 s, same target
//! assert!((again.cylinder.state(0.3).vel[0] - plan.cylinder.state(0.3).vel[0]).abs() < 1e-9);
//! let csv = plan.reference.to_csv();
//! assert!(csv.starts_with("t_s,q0_rad"));
//! # Ok::<(), lbic_plan::PlanError>(())
//! ```

pub mod config;
pub mod error;
pub mod hit;
pub mod lu;
pub mod plan;
pub mod reference;
pub mod segment;
pub mod ydes;

pub use config::{
    AlphaTable, DT_RANGE_S, MAX_REFERENCE_SAMPLES, MAX_SEGMENT_S, MAX_T_HIT_S, PlanConfig,
    PlanTuning, SwingDirection,
};
pub use error::{BallTrajectoryError, LoadError, PlanError};
pub use hit::HitSelection;
pub use plan::{CylinderPlan, HitTarget, Plan, PlanSegment, Planner, SegmentKind};
pub use reference::{CSV_HEADER, JointReference, RefSample};
pub use segment::{Kin1, Segment};
pub use ydes::{
    BallSample, BounceDetection, Interception, InterceptionSet, RecordedInterception,
    ReferenceSampler, SampledReference, SamplerConfig, Split, interception_from_ball,
    load_pamy1_interceptions, pamy1_world_from_vision, parse_pamy1_interceptions,
};
