//! The log of a round as plain data (serde): time series of ball truth, measurements,
//! predictions, plans (with the new reference samples), feedforward updates, commands and
//! joint angles, and the outcome. JSON via [`RoundLog::to_json`] for plots and replay.

use lbic_core::{NUM_DOFS, TimeNs};
use serde::{Deserialize, Serialize};

use crate::messages::{CommandMsg, Measurement, PredictionMsg};
use crate::planning::PlanEvent;
use crate::world::{BallTruth, Landing, RacketHit};

/// One physics tick (100 Hz).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PhysicsRecord {
    /// Tick, ns.
    pub t_ns: TimeNs,
    /// Observed joint angles, rad (absolute).
    pub q_rad: [f64; NUM_DOFS],
    /// True ball (simulation), if known.
    pub ball: Option<BallTruth>,
    /// Racket blade centre from the observed angles, world, m.
    pub blade_centre_m: [f64; 3],
    /// End effector (forward kinematics of DoF0-2), world, m.
    pub ee_m: [f64; 3],
}

/// One measurement delivered by vision.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VisionRecord {
    /// Vision tick that delivered it, ns.
    pub poll_t_ns: TimeNs,
    /// The measurement.
    pub m: Measurement,
}

/// One prediction tick (60 Hz).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PredictionRecord {
    /// Tick, ns.
    pub t_ns: TimeNs,
    /// Published prediction.
    pub msg: PredictionMsg,
    /// New measurements fused at this tick.
    pub new_measurements: u32,
    /// Why there was no prediction.
    pub error: Option<String>,
}

/// One planning tick that changed something or was not a plain `Kept` (30 Hz).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanRecord {
    /// Tick, ns.
    pub t_ns: TimeNs,
    /// What happened.
    pub event: PlanEvent,
    /// Reference version after the tick.
    pub version: u64,
    /// Reference origin, ns.
    pub t0_ns: Option<TimeNs>,
    /// Target interception time, ns.
    pub target_t_hit_ns: TimeNs,
    /// Target interception point, world, m.
    pub target_point_m: [f64; 3],
    /// Index of the first new reference sample (new plans).
    pub from_index: Option<usize>,
    /// The new reference samples `q - q_rest` from `from_index` on, rad.
    pub new_samples: Vec<[f64; 3]>,
    /// Extra DoF3 roll of the plan after the tick, rad.
    #[serde(default)]
    pub roll_extra_rad: f64,
}

/// One feedforward computation (10 Hz, when the reference changed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeedforwardRecord {
    /// Tick, ns.
    pub t_ns: TimeNs,
    /// Reference version it was computed for.
    pub ref_version: u64,
    /// The feedforward, pressure units (`u[k]` held during step k from the origin).
    pub u: Vec<[f64; NUM_DOFS]>,
    /// Failure message, if it failed.
    pub error: Option<String>,
}

/// How a round ended.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RoundOutcome {
    /// A plan was made.
    pub planned: bool,
    /// The racket touched the ball.
    pub intercepted: bool,
    /// The returned ball's first table contact lies on the opponent's half.
    pub returned: bool,
    /// Plans made (first + re-plans).
    pub plans: u64,
    /// Rejected plan attempts.
    pub rejected_plans: u64,
    /// Final planned interception point, world, m.
    pub planned_point_m: Option<[f64; 3]>,
    /// Final planned interception time, s.
    pub planned_t_hit_s: Option<f64>,
    /// The racket contact.
    pub hit: Option<RacketHit>,
    /// Distance between the planned interception point and the ball at the hit, m.
    pub distance_m: Option<f64>,
    /// Distance between the planned point and the true ball at the tick nearest the
    /// planned hit time (defined for misses too), m.
    pub ball_to_target_at_planned_hit_m: Option<f64>,
    /// Distance between the actual end effector and the planned point at that tick, m.
    pub ee_to_target_at_planned_hit_m: Option<f64>,
    /// First table contact after the hit.
    pub landing: Option<Landing>,
    /// Round length, s.
    pub duration_s: f64,
    /// Feedforward failures.
    pub feedforward_failures: u64,
}

/// Everything a round recorded.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RoundLog {
    /// Name of the feedforward.
    pub feedforward_name: String,
    /// Physics ticks.
    pub physics: Vec<PhysicsRecord>,
    /// Delivered measurements.
    pub vision: Vec<VisionRecord>,
    /// Prediction ticks.
    pub predictions: Vec<PredictionRecord>,
    /// Planning events (every tick that was not a plain `Kept`).
    pub plans: Vec<PlanRecord>,
    /// Feedforward computations.
    pub feedforward: Vec<FeedforwardRecord>,
    /// Control ticks.
    pub commands: Vec<CommandMsg>,
    /// Outcome.
    pub outcome: RoundOutcome,
}

/// The outputs of the loop's components in a log (what a replay must reproduce).
#[derive(Debug, Clone, PartialEq)]
pub struct RoundOutputs<'a> {
    /// Predictions.
    pub predictions: &'a [PredictionRecord],
    /// Plans.
    pub plans: &'a [PlanRecord],
    /// Feedforward.
    pub feedforward: &'a [FeedforwardRecord],
    /// Commands.
    pub commands: &'a [CommandMsg],
}

impl RoundLog {
    /// The component outputs.
    pub fn outputs(&self) -> RoundOutputs<'_> {
        RoundOutputs {
            predictions: &self.predictions,
            plans: &self.plans,
            feedforward: &self.feedforward,
            commands: &self.commands,
        }
    }

    /// The stitched reference `q - q_rest` (rad, 10 ms grid from the origin) after all plans.
    pub fn final_reference(&self) -> Vec<[f64; 3]> {
        let mut q: Vec<[f64; 3]> = Vec::new();
        for p in &self.plans {
            if let Some(from) = p.from_index {
                q.truncate(from);
                q.extend_from_slice(&p.new_samples);
            }
        }
        q
    }

    /// Origin of the reference (sample 0), ns, if a plan was made.
    pub fn reference_origin_ns(&self) -> Option<TimeNs> {
        self.plans.iter().find_map(|p| p.t0_ns)
    }

    /// The end-effector path of the final stitched reference in the world frame (Fig. 8's
    /// dashed line): `(t_ns, p_m)` per 10 ms sample, through `geometry`'s forward kinematics
    /// of `rest + q_rel` (DoF0-2).
    pub fn reference_ee_world(
        &self,
        geometry: &lbic_arm::ArmGeometry,
        rest_q_rad: &[f64; NUM_DOFS],
    ) -> Vec<(TimeNs, [f64; 3])> {
        let Some(t0) = self.reference_origin_ns() else {
            return Vec::new();
        };
        self.final_reference()
            .iter()
            .enumerate()
            .map(|(k, q)| {
                let abs = [
                    rest_q_rad[0] + q[0],
                    rest_q_rad[1] + q[1],
                    rest_q_rad[2] + q[2],
                ];
                (
                    t0 + k as TimeNs * lbic_core::CONTROL_PERIOD_NS,
                    geometry.fk_world(&abs),
                )
            })
            .collect()
    }

    /// JSON text of the log.
    pub fn to_json(&self) -> Result<String, serde_json::Error> {
        serde_json::to_string(self)
    }

    /// Parses a log from JSON.
    pub fn from_json(text: &str) -> Result<Self, serde_json::Error> {
        serde_json::from_str(text)
    }
}
