//! Planning (30 Hz): the first interception plan once a plausible prediction exists, then
//! re-plans from the current planned state when the predicted interception moved by more
//! than `replan_dt_s` (0.01 s) or `replan_dist_m` (0.02 m), as the authors did.
//!
//! Time: the reference's origin `t0` is the first 10 ms grid point at or after the tick of
//! the first plan (the arm is at rest until then), so its samples `t0 + k 10 ms` fall on
//! control ticks. Plan time is `tau = t - t0`. A re-plan at tick `t` calls
//! [`Planner::replan`] at `tau_now = t - t0` (exactly continuous in position, velocity and
//! acceleration); the published reference keeps the samples before `tau_now` and takes the
//! new plan's from there on, so it always starts at rest at `t0` (what the feedforward needs).

use lbic_arm::ArmScene;
use lbic_core::TimeNs;
use lbic_core::time::{CONTROL_PERIOD_NS, ns_to_s, s_to_ns};
use lbic_plan::{
    CylinderPlan, HitSelection, HitTarget, PlanConfig, PlanError, PlanTuning, Planner,
};
use serde::{Deserialize, Serialize};

use crate::aim::ReturnAim;
use crate::messages::{MAX_REF_SAMPLES, PredictionMsg, ReferenceMsg};
use crate::scene::LoopScene;
use crate::slot::Latest;

/// Parameters of the planning component.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlanningParams {
    /// The planner's settings (its arm is the scene's: [`PlanningComponent::new`]).
    pub plan: PlanTuning,
    /// Re-plan when the predicted interception time moved by more than this, s (0.01).
    pub replan_dt_s: f64,
    /// Re-plan when the predicted interception point moved by more than this, m (0.02).
    pub replan_dist_m: f64,
    /// Accepted measurements the EKF needs before the first plan (10, about 60 ms of vision).
    pub min_accepted: u64,
    /// Largest apex standard deviation (sqrt trace) for a plan, m (1.0: with the authors'
    /// process noise the cubature spread stays at 0.2-0.35 m until the bounce, so this only
    /// rejects diverged tracks).
    pub max_apex_sd_m: f64,
    /// Oldest prediction used, s (0.1).
    pub max_prediction_age_s: f64,
    /// Return window of the hit in q0, rad ([-4, +22] deg): the ball leaves along the
    /// racket's swing `(-sin q0, cos q0)`, so a hit outside it sends the return off the
    /// table's sides (`lbic intercept` measurements; with the return aim, an upper edge of
    /// 22 deg gave 102 / 106 / 102 returns of 107 on seeds 0 / 1 / 2 against 99 / 106 / 98
    /// at 24 deg and 99 / 104 at 20 deg). An apex outside the window is hit
    /// earlier or later along its flight, by at most `max_hit_shift_s`.
    pub q0_window_rad: [f64; 2],
    /// Largest shift of the hit from the apex along the predicted flight, s (0.1; 0: hit
    /// at the apex, as the paper).
    pub max_hit_shift_s: f64,
    /// Largest distance of the hit from the shoulder, m (0.72, of the reach `l1 + l2` =
    /// 0.78): an apex farther out is hit earlier or later along its flight, within
    /// `max_hit_shift_s`. Near full stretch the arm is close to its singularity and the
    /// 107-trial runs missed every ball beyond 0.75 m.
    pub max_hit_distance_m: f64,
    /// Extra DoF3 roll per m/s of the ball's fall at the hit, rad s/m (0.09; 0: the held
    /// roll only). A hit after the apex meets a falling ball whose downward velocity the
    /// racket keeps in part (its tangential friction removes 30 %); opening the blade by
    /// this much more gives the return back the lift to clear the net.
    pub roll_per_fall_rad_s_per_m: f64,
    /// The DoF3 roll from a forecast of the return (on by default; off: the fall rule
    /// above).
    pub aim: ReturnAim,
    /// No re-plan within this time before the planned hit, s (0: re-plan until the hit).
    /// The feedforward follows a new reference only at its next 10 Hz tick, so a late
    /// re-plan is tracked with the feedforward of the previous reference.
    pub freeze_before_hit_s: f64,
}

impl Default for PlanningParams {
    fn default() -> Self {
        Self {
            plan: PlanTuning::default(),
            replan_dt_s: 0.01,
            replan_dist_m: 0.02,
            min_accepted: 10,
            max_apex_sd_m: 1.0,
            max_prediction_age_s: 0.1,
            freeze_before_hit_s: 0.0,
            q0_window_rad: [-4f64.to_radians(), 22f64.to_radians()],
            max_hit_shift_s: 0.1,
            max_hit_distance_m: 0.72,
            roll_per_fall_rad_s_per_m: 0.09,
            aim: ReturnAim::default(),
        }
    }
}

pub use crate::error::PlanningError;

impl PlanningParams {
    /// Checks the thresholds and the planner's settings for `arm` (its `dt_s` must be
    /// 0.01 s).
    pub fn validate(&self, arm: &ArmScene) -> Result<(), PlanningError> {
        let pos = |field, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(PlanningError::Invalid {
                    field,
                    value,
                    bound: "finite and > 0",
                })
            }
        };
        pos("replan_dt_s", self.replan_dt_s)?;
        pos("replan_dist_m", self.replan_dist_m)?;
        pos("max_apex_sd_m", self.max_apex_sd_m)?;
        pos("max_prediction_age_s", self.max_prediction_age_s)?;
        let [lo, hi] = self.q0_window_rad;
        if !(lo.is_finite() && hi.is_finite() && lo < hi && lo > -1.6 && hi < 1.6) {
            return Err(PlanningError::Invalid {
                field: "q0_window_rad",
                value: if lo.is_finite() { hi } else { lo },
                bound: "finite, lower < upper, within +-1.6 rad",
            });
        }
        if !(self.max_hit_shift_s.is_finite() && (0.0..=0.3).contains(&self.max_hit_shift_s)) {
            return Err(PlanningError::Invalid {
                field: "max_hit_shift_s",
                value: self.max_hit_shift_s,
                bound: "in [0, 0.3] s",
            });
        }
        if !(self.max_hit_distance_m.is_finite() && self.max_hit_distance_m > 0.0) {
            return Err(PlanningError::Invalid {
                field: "max_hit_distance_m",
                value: self.max_hit_distance_m,
                bound: "finite and > 0",
            });
        }
        if !(self.roll_per_fall_rad_s_per_m.is_finite()
            && (0.0..=1.0).contains(&self.roll_per_fall_rad_s_per_m))
        {
            return Err(PlanningError::Invalid {
                field: "roll_per_fall_rad_s_per_m",
                value: self.roll_per_fall_rad_s_per_m,
                bound: "in [0, 1] rad s/m",
            });
        }
        if !(self.freeze_before_hit_s.is_finite() && (0.0..1.0).contains(&self.freeze_before_hit_s))
        {
            return Err(PlanningError::Invalid {
                field: "freeze_before_hit_s",
                value: self.freeze_before_hit_s,
                bound: "in [0, 1) s",
            });
        }
        self.aim
            .validate()
            .map_err(|(field, value, bound)| PlanningError::Invalid {
                field,
                value,
                bound,
            })?;
        if (self.plan.dt_s - 0.01).abs() > 1e-12 {
            return Err(PlanningError::Invalid {
                field: "plan.dt_s",
                value: self.plan.dt_s,
                bound: "0.01 s (the control period)",
            });
        }
        PlanConfig::for_arm(&self.plan, arm).validate()?;
        Ok(())
    }
}

/// Why the planner waits (no plan yet) or skips a prediction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum WaitReason {
    /// No prediction has arrived.
    NoPrediction,
    /// The latest prediction is not valid (no apex found).
    InvalidPrediction,
    /// The latest prediction is older than `max_prediction_age_s`.
    StalePrediction {
        /// Its age, ns.
        age_ns: TimeNs,
    },
    /// Fewer accepted measurements than `min_accepted`.
    TooFewMeasurements {
        /// Accepted measurements.
        accepted: u64,
        /// The minimum.
        min_accepted: u64,
    },
    /// The apex is too uncertain (`apex_sd_m` above `max_apex_sd_m`, or NaN).
    UncertainApex {
        /// The apex standard deviation, m.
        apex_sd_m: f64,
        /// The bound, m.
        max_apex_sd_m: f64,
    },
    /// The first plan was refused (see the reason).
    PlanRefused(RejectReason),
}

impl std::fmt::Display for WaitReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            WaitReason::NoPrediction => write!(f, "no prediction"),
            WaitReason::InvalidPrediction => write!(f, "no valid prediction"),
            WaitReason::StalePrediction { age_ns } => write!(f, "prediction {age_ns} ns old"),
            WaitReason::TooFewMeasurements {
                accepted,
                min_accepted,
            } => write!(
                f,
                "{accepted} accepted measurements < min_accepted {min_accepted}"
            ),
            WaitReason::UncertainApex {
                apex_sd_m,
                max_apex_sd_m,
            } => write!(
                f,
                "apex sd {apex_sd_m:.3} m > max_apex_sd_m {max_apex_sd_m}"
            ),
            WaitReason::PlanRefused(r) => write!(f, "{r}"),
        }
    }
}

/// Why a plan or re-plan was refused.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum RejectReason {
    /// The planner returned no samples.
    EmptyPlan,
    /// The reference would exceed [`MAX_REF_SAMPLES`].
    TooManySamples {
        /// Samples of the (stitched) reference.
        samples: usize,
    },
    /// The planner refused the target (unreachable, too late, a joint range, ...). Its
    /// text in a log is the error's fields by name, e.g.
    /// `{"Planner":{"TooLate":{"t_now_s":...,"t_hit_s":...}}}`; `Display` gives the
    /// planner's message.
    Planner(PlanError),
}

impl std::fmt::Display for RejectReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RejectReason::EmptyPlan => write!(f, "empty re-plan"),
            RejectReason::TooManySamples { samples } => write!(
                f,
                "plan of {samples} samples exceeds MAX_REF_SAMPLES {MAX_REF_SAMPLES}"
            ),
            RejectReason::Planner(m) => write!(f, "{m}"),
        }
    }
}

/// What a planner tick did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum PlanEvent {
    /// No usable prediction and no plan yet.
    Waiting(WaitReason),
    /// The first plan was made.
    First,
    /// Re-planned towards a moved interception.
    Replanned {
        /// Time moved, s.
        dt_s: f64,
        /// Point moved, m.
        dist_m: f64,
    },
    /// Kept the current plan (prediction within the thresholds, missing, or past the hit).
    Kept,
    /// A re-plan was rejected; the current plan is kept.
    Rejected(RejectReason),
}

/// Mutable state of the planning component.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PlanningState {
    /// Origin of the reference, ns (set by the first plan).
    pub t0_ns: Option<TimeNs>,
    /// The latest plan in the cylinder frame (plan time from `t0`).
    pub cylinder: Option<CylinderPlan>,
    /// The target of the latest plan (round time).
    pub target_t_hit_ns: TimeNs,
    /// The target point of the latest plan, world, m.
    pub target_point_m: [f64; 3],
    /// The stitched reference `q - q_rest` from `t0` on the 10 ms grid, rad.
    pub q_rel_rad: Vec<[f64; 3]>,
    /// Plans made (first + re-plans).
    pub version: u64,
    /// Rejected plan attempts.
    pub rejected: u64,
    /// Extra DoF3 roll of the latest plan, rad.
    pub roll_extra_rad: f64,
}

/// What one planner tick produced.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanningOutput {
    /// What happened.
    pub event: PlanEvent,
    /// For a new plan: the index of the first new sample in the stitched reference.
    pub new_from_index: Option<usize>,
}

/// The planning component (immutable; state in [`PlanningState`]).
#[derive(Debug, Clone, PartialEq)]
pub struct PlanningComponent {
    params: PlanningParams,
    scene: LoopScene,
    planner: Planner,
}

impl PlanningComponent {
    /// Validates the parameters and builds the planner for the scene's arm; the hit
    /// selection and the return aim use the scene's flight model, table, net and racket.
    pub fn new(params: PlanningParams, scene: &LoopScene) -> Result<Self, PlanningError> {
        params.validate(&scene.arm)?;
        Ok(Self {
            params,
            scene: *scene,
            planner: Planner::new(PlanConfig::for_arm(&params.plan, &scene.arm))?,
        })
    }

    /// The scene the component plans in.
    pub fn scene(&self) -> &LoopScene {
        &self.scene
    }

    /// The parameters.
    pub fn params(&self) -> &PlanningParams {
        &self.params
    }

    /// The planner.
    pub fn planner(&self) -> &Planner {
        &self.planner
    }

    fn plausible(&self, p: &Latest<PredictionMsg>, t_ns: TimeNs) -> Result<(), WaitReason> {
        let v = &p.value;
        if !v.valid {
            return Err(WaitReason::InvalidPrediction);
        }
        if p.is_stale(t_ns, s_to_ns(self.params.max_prediction_age_s)) {
            return Err(WaitReason::StalePrediction {
                age_ns: p.age_ns(t_ns),
            });
        }
        if v.accepted < self.params.min_accepted {
            return Err(WaitReason::TooFewMeasurements {
                accepted: v.accepted,
                min_accepted: self.params.min_accepted,
            });
        }
        if v.apex_sd_m.is_nan() || v.apex_sd_m > self.params.max_apex_sd_m {
            return Err(WaitReason::UncertainApex {
                apex_sd_m: v.apex_sd_m,
                max_apex_sd_m: self.params.max_apex_sd_m,
            });
        }
        Ok(())
    }

    /// One tick at `t_ns` with the latest prediction (if any).
    pub fn step(
        &self,
        st: &mut PlanningState,
        prediction: Option<&Latest<PredictionMsg>>,
        t_ns: TimeNs,
    ) -> PlanningOutput {
        let kept = |event| PlanningOutput {
            event,
            new_from_index: None,
        };
        let pred = match prediction {
            Some(p) => match self.plausible(p, t_ns) {
                Ok(()) => p.value,
                Err(why) if st.cylinder.is_none() => return kept(PlanEvent::Waiting(why)),
                Err(_) => return kept(PlanEvent::Kept),
            },
            None if st.cylinder.is_none() => {
                return kept(PlanEvent::Waiting(WaitReason::NoPrediction));
            }
            None => return kept(PlanEvent::Kept),
        };
        let (hit_point_m, t_hit_ns) = self.hit_on_flight(&pred);
        match (st.t0_ns, st.cylinder) {
            (Some(t0), Some(prev)) => {
                let dt_s = ns_to_s(t_hit_ns - st.target_t_hit_ns);
                let dist_m = dist(&hit_point_m, &st.target_point_m);
                if dt_s.abs() <= self.params.replan_dt_s && dist_m <= self.params.replan_dist_m {
                    return kept(PlanEvent::Kept);
                }
                let tau_now = ns_to_s(t_ns - t0);
                if prev
                    .t_hit_s()
                    .is_none_or(|th| tau_now >= th - self.params.freeze_before_hit_s)
                {
                    return kept(PlanEvent::Kept);
                }
                let target = HitTarget {
                    point_world_m: hit_point_m,
                    t_hit_s: ns_to_s(t_hit_ns - t0),
                };
                match self.planner.replan(&prev, tau_now, Some(&target)) {
                    Ok(plan) => {
                        let Some(first) = plan.reference.samples.first() else {
                            st.rejected += 1;
                            return kept(PlanEvent::Rejected(RejectReason::EmptyPlan));
                        };
                        let from = (first.t_s / 0.01).round().max(0.0) as usize;
                        let total = from + plan.reference.samples.len();
                        if total > MAX_REF_SAMPLES || from > st.q_rel_rad.len() {
                            st.rejected += 1;
                            return kept(PlanEvent::Rejected(RejectReason::TooManySamples {
                                samples: total,
                            }));
                        }
                        st.q_rel_rad.truncate(from);
                        st.q_rel_rad
                            .extend(plan.reference.samples.iter().map(|s| s.q_rel_rad));
                        st.cylinder = Some(plan.cylinder);
                        st.target_t_hit_ns = t_hit_ns;
                        st.target_point_m = hit_point_m;
                        st.roll_extra_rad = self.roll_for(&pred, &hit_point_m, t_hit_ns);
                        st.version += 1;
                        PlanningOutput {
                            event: PlanEvent::Replanned { dt_s, dist_m },
                            new_from_index: Some(from),
                        }
                    }
                    Err(e) => {
                        st.rejected += 1;
                        kept(PlanEvent::Rejected(RejectReason::Planner(e)))
                    }
                }
            }
            _ => {
                let t0 = t_ns.div_euclid(CONTROL_PERIOD_NS) * CONTROL_PERIOD_NS
                    + if t_ns.rem_euclid(CONTROL_PERIOD_NS) == 0 {
                        0
                    } else {
                        CONTROL_PERIOD_NS
                    };
                let target = HitTarget {
                    point_world_m: hit_point_m,
                    t_hit_s: ns_to_s(t_hit_ns - t0),
                };
                match self.planner.plan(&target) {
                    Ok(plan) if plan.reference.samples.len() <= MAX_REF_SAMPLES => {
                        st.t0_ns = Some(t0);
                        st.cylinder = Some(plan.cylinder);
                        st.q_rel_rad = plan.reference.samples.iter().map(|s| s.q_rel_rad).collect();
                        st.target_t_hit_ns = t_hit_ns;
                        st.target_point_m = hit_point_m;
                        st.roll_extra_rad = self.roll_for(&pred, &hit_point_m, t_hit_ns);
                        st.version += 1;
                        PlanningOutput {
                            event: PlanEvent::First,
                            new_from_index: Some(0),
                        }
                    }
                    Ok(plan) => {
                        st.rejected += 1;
                        kept(PlanEvent::Waiting(WaitReason::PlanRefused(
                            RejectReason::TooManySamples {
                                samples: plan.reference.samples.len(),
                            },
                        )))
                    }
                    Err(e) => {
                        st.rejected += 1;
                        kept(PlanEvent::Waiting(WaitReason::PlanRefused(
                            RejectReason::Planner(e),
                        )))
                    }
                }
            }
        }
    }

    /// The hit selection of this planner: its return window, reach bound and largest
    /// shift, the scene's shoulder and gravity ([`lbic_plan::hit`]).
    pub fn hit_selection(&self) -> HitSelection {
        HitSelection {
            q0_window_rad: self.params.q0_window_rad,
            max_hit_shift_s: self.params.max_hit_shift_s,
            max_hit_distance_m: self.params.max_hit_distance_m,
            shoulder_m: self.scene.arm.geometry.shoulder_in_world_m,
            g_mps2: self.scene.flight.g_mps2,
        }
    }

    /// The interception point and time for a prediction: [`HitSelection::hit`] on its
    /// apex (the apex when it lies inside the return window `q0_window_rad` and within
    /// `max_hit_distance_m` of the shoulder, else the nearest point in time of the flight
    /// through it that does, within `max_hit_shift_s`). Returns (point, world m; time, ns).
    pub fn hit_on_flight(&self, pred: &PredictionMsg) -> ([f64; 3], TimeNs) {
        let (p, shift_s) = self.hit_selection().hit(&pred.apex_m, &pred.apex_v_mps);
        (p, pred.t_apex_ns + s_to_ns(shift_s))
    }

    /// Extra DoF3 roll (over the controller's held roll) for the hit at `point` and
    /// `t_hit_ns` on the flight of `pred`: with `aim.enabled`, the forecast's best roll
    /// ([`ReturnAim::best_roll`]) minus the scene's held roll (`arm.racket_roll_rad`), for the ball's velocity
    /// `(v_x, v_y, -g (t_hit - t_apex))` and the plan's racket velocity
    /// `sign v_hit (-sin q0, cos q0, 0)`, and the ball's spin at the hit: the prediction's
    /// (`apex_w_radps`) when it has one (`spin_known`), else the aim's assumption
    /// `aim.spin_radps`; else (or when the forecast finds no landing)
    /// [`Self::roll_extra`]. Rad.
    pub fn roll_for(&self, pred: &PredictionMsg, point: &[f64; 3], t_hit_ns: TimeNs) -> f64 {
        let aim = &self.params.aim;
        if !aim.enabled {
            return self.roll_extra(pred, t_hit_ns);
        }
        let g = self.scene.flight.g_mps2;
        let plan = &self.params.plan;
        let s = self.scene.arm.geometry.shoulder_in_world_m;
        let q0 = (point[1] - s[1]).atan2(point[0] - s[0]);
        let speed = plan.swing.sign(q0) * plan.v_hit_mps;
        let v_r = [-speed * q0.sin(), speed * q0.cos(), 0.0];
        let d = ns_to_s(t_hit_ns - pred.t_apex_ns);
        let v_b = [pred.apex_v_mps[0], pred.apex_v_mps[1], -g * d];
        let w = if pred.spin_known {
            pred.apex_w_radps
        } else {
            aim.spin_radps
        };
        match aim.best_roll_spinning(&self.scene, point, &v_b, &v_r, &w) {
            Some((roll, _)) => roll - self.scene.arm.racket_roll_rad,
            None => self.roll_extra(pred, t_hit_ns),
        }
    }

    /// Extra DoF3 roll for a hit at `t_hit_ns` on the flight of `pred`:
    /// `k max(0, g (t_hit - t_apex))`, rad (k = `roll_per_fall_rad_s_per_m`; the ball falls
    /// at `g (t_hit - t_apex)` m/s after the apex).
    pub fn roll_extra(&self, pred: &PredictionMsg, t_hit_ns: TimeNs) -> f64 {
        let fall_mps = self.scene.flight.g_mps2 * ns_to_s(t_hit_ns - pred.t_apex_ns);
        self.params.roll_per_fall_rad_s_per_m * fall_mps.max(0.0)
    }

    /// The reference message of the current state (version 0 and empty before the first plan).
    pub fn reference_msg(&self, st: &PlanningState, out: &mut ReferenceMsg) {
        out.version = st.version;
        out.t0_ns = st.t0_ns.unwrap_or(0);
        let n = st.q_rel_rad.len().min(MAX_REF_SAMPLES);
        out.len = n as u64;
        out.t_hit_ns = st.target_t_hit_ns;
        out.hit_point_m = st.target_point_m;
        out.roll_extra_rad = st.roll_extra_rad;
        out.q_rel_rad[..n].copy_from_slice(&st.q_rel_rad[..n]);
        for v in &mut out.q_rel_rad[n..] {
            *v = [0.0; 3];
        }
    }

    /// End of the current reference (back at rest after the hold), ns.
    pub fn reference_end_ns(&self, st: &PlanningState) -> Option<TimeNs> {
        st.t0_ns
            .map(|t0| t0 + (st.q_rel_rad.len().saturating_sub(1)) as TimeNs * CONTROL_PERIOD_NS)
    }
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pred(point: [f64; 3], t_apex_ns: TimeNs, t_ns: TimeNs) -> Latest<PredictionMsg> {
        Latest {
            value: PredictionMsg {
                valid: true,
                apex_m: point,
                t_apex_ns,
                apex_v_mps: [0.0, -1.5, 0.0],
                apex_sd_m: 0.2,
                t_apex_sd_s: 0.01,
                accepted: 20,
                t_estimate_ns: t_ns,
                spin_known: false,
                apex_w_radps: [0.0; 3],
            },
            valid_for_t_ns: t_ns,
            sequence: 1,
        }
    }

    #[test]
    fn first_plan_then_replans_only_beyond_the_thresholds() {
        let c = PlanningComponent::new(PlanningParams::default(), &LoopScene::default()).unwrap();
        let mut st = PlanningState::default();
        let p0 = [0.6, 0.2, 1.07];
        // Not enough measurements yet: waiting.
        let mut early = pred(p0, 900_000_000, 50_000_000);
        early.value.accepted = 3;
        assert_eq!(
            c.step(&mut st, Some(&early), 50_000_000).event,
            PlanEvent::Waiting(WaitReason::TooFewMeasurements {
                accepted: 3,
                min_accepted: 10
            })
        );
        assert_eq!(
            c.step(&mut st, None, 50_000_000).event,
            PlanEvent::Waiting(WaitReason::NoPrediction)
        );
        let mut vague = pred(p0, 900_000_000, 50_000_000);
        vague.value.apex_sd_m = f64::NAN;
        let PlanEvent::Waiting(why @ WaitReason::UncertainApex { .. }) =
            c.step(&mut st, Some(&vague), 50_000_000).event
        else {
            panic!("a NaN apex sd must wait");
        };
        assert!(why.to_string().contains("max_apex_sd_m"), "{why}");
        // First plan at t = 0.1033 s: origin on the next 10 ms grid point.
        let t1 = 103_333_333;
        let out = c.step(&mut st, Some(&pred(p0, 900_000_000, t1)), t1);
        assert_eq!(out.event, PlanEvent::First);
        assert_eq!(st.t0_ns, Some(110_000_000));
        let first = st.q_rel_rad.clone();
        assert!(first[0].iter().all(|v| v.abs() < 1e-12), "starts at rest");
        // A move of 1 cm and 5 ms: kept.
        let t2 = 200_000_000;
        let small = pred([0.61, 0.2, 1.07], 905_000_000, t2);
        assert_eq!(c.step(&mut st, Some(&small), t2).event, PlanEvent::Kept);
        // 3 cm: re-planned from t2; the samples before t2 are unchanged, the new ones
        // continue continuously.
        let big = pred([0.63, 0.2, 1.07], 905_000_000, t2);
        let out = c.step(&mut st, Some(&big), t2);
        assert!(
            matches!(out.event, PlanEvent::Replanned { .. }),
            "{:?}",
            out.event
        );
        let from = out.new_from_index.unwrap();
        assert_eq!(from, 9); // (0.2 - 0.11) / 0.01
        assert_eq!(&st.q_rel_rad[..from], &first[..from]);
        for d in 0..3 {
            assert!(
                (st.q_rel_rad[from][d] - first[from][d]).abs() < 1e-12,
                "same state at t2"
            );
        }
        assert_eq!(st.version, 2);
        // A 20 ms later hit also re-plans; a missing prediction keeps the plan.
        let t3 = 300_000_000;
        let later = pred([0.63, 0.2, 1.07], 925_000_000, t3);
        assert!(matches!(
            c.step(&mut st, Some(&later), t3).event,
            PlanEvent::Replanned { .. }
        ));
        assert_eq!(c.step(&mut st, None, 333_333_333).event, PlanEvent::Kept);
        let mut msg = ReferenceMsg::default();
        c.reference_msg(&st, &mut msg);
        assert_eq!(
            (msg.version, msg.t0_ns, msg.len as usize),
            (3, 110_000_000, st.q_rel_rad.len())
        );
        assert_eq!(
            c.reference_end_ns(&st),
            Some(110_000_000 + (st.q_rel_rad.len() as i64 - 1) * 10_000_000)
        );
    }

    #[test]
    fn a_refused_plan_is_logged_as_the_planners_typed_error() {
        let c = PlanningComponent::new(PlanningParams::default(), &LoopScene::default()).unwrap();
        let mut st = PlanningState::default();
        // The apex 10 ms after the plan's origin (110 ms): too late to plan.
        let t1 = 103_333_333;
        let event = c
            .step(&mut st, Some(&pred([0.6, 0.2, 1.07], 120_000_000, t1)), t1)
            .event;
        let PlanEvent::Waiting(WaitReason::PlanRefused(why @ RejectReason::Planner(e))) = &event
        else {
            panic!("a too-late apex must be refused by the planner: {event:?}");
        };
        assert!(matches!(e, PlanError::TooLate { .. }), "{e:?}");
        // Display is the planner's message; the log holds the error's fields and reads back.
        assert_eq!(why.to_string(), e.to_string());
        let json = serde_json::to_string(&event).unwrap();
        assert!(
            json.starts_with(r#"{"Waiting":{"PlanRefused":{"Planner":{"TooLate":{"t_now_s":"#),
            "{json}"
        );
        assert_eq!(serde_json::from_str::<PlanEvent>(&json).unwrap(), event);
        assert_eq!(st.rejected, 1);
        assert_eq!(st.t0_ns, None);
    }

    #[test]
    fn no_replan_within_the_freeze_window_before_the_hit() {
        let params = PlanningParams {
            freeze_before_hit_s: 0.2,
            ..PlanningParams::default()
        };
        let c = PlanningComponent::new(params, &LoopScene::default()).unwrap();
        let mut st = PlanningState::default();
        let t1 = 103_333_333;
        let p0 = [0.6, 0.2, 1.07];
        assert_eq!(
            c.step(&mut st, Some(&pred(p0, 900_000_000, t1)), t1).event,
            PlanEvent::First
        );
        // 5 cm away, 0.25 s before the planned hit: re-planned.
        let t2 = 650_000_000;
        let moved = pred([0.65, 0.2, 1.07], 900_000_000, t2);
        assert!(matches!(
            c.step(&mut st, Some(&moved), t2).event,
            PlanEvent::Replanned { .. }
        ));
        // Another 5 cm, 0.15 s before the hit: inside the window, kept.
        let t3 = 750_000_000;
        let again = pred([0.6, 0.2, 1.07], 900_000_000, t3);
        assert_eq!(c.step(&mut st, Some(&again), t3).event, PlanEvent::Kept);
        assert_eq!(st.version, 2);
        // The window is validated.
        let bad = PlanningParams {
            freeze_before_hit_s: f64::NAN,
            ..PlanningParams::default()
        };
        assert!(PlanningComponent::new(bad, &LoopScene::default()).is_err());
    }

    #[test]
    fn an_apex_outside_the_return_window_is_hit_along_its_flight() {
        let c = PlanningComponent::new(PlanningParams::default(), &LoopScene::default()).unwrap();
        let [lo, hi] = c.params().q0_window_rad;
        let q0 = |p: &[f64; 3]| p[1].atan2(p[0]);
        // Inside the window: the apex itself.
        let inside = pred([0.6, 0.1, 1.07], 900_000_000, 0).value;
        assert_eq!(c.hit_on_flight(&inside), (inside.apex_m, inside.t_apex_ns));
        // At q0 = 30 deg, flying towards -y at 1.5 m/s: hit later, on the window's edge,
        // lower by g d^2 / 2.
        let r = 0.6;
        let a = [
            r * 30f64.to_radians().cos(),
            r * 30f64.to_radians().sin(),
            1.07,
        ];
        let short = pred(a, 900_000_000, 0).value;
        let (p, t) = c.hit_on_flight(&short);
        let d = (t - short.t_apex_ns) as f64 * 1e-9;
        assert!(d > 0.0 && d <= 0.1 + 1e-9, "shift {d}");
        assert!((q0(&p) - hi).abs() < 1e-6, "q0 {}", q0(&p).to_degrees());
        assert!((p[1] - (a[1] - 1.5 * d)).abs() < 1e-6 && (p[0] - a[0]).abs() < 1e-12);
        assert!((p[2] - (1.07 - 0.5 * 9.802 * d * d)).abs() < 1e-9);
        // Deep ball at q0 = -30 deg: hit earlier, but at most 0.1 s.
        let b = [
            r * (-30f64).to_radians().cos(),
            r * (-30f64).to_radians().sin(),
            1.07,
        ];
        let deep = pred(b, 900_000_000, 0).value;
        let (p, t) = c.hit_on_flight(&deep);
        assert_eq!(t, deep.t_apex_ns - 100_000_000);
        assert!(q0(&p) < lo && q0(&p) > (-30f64).to_radians());
        // Disabled: the apex.
        let off = PlanningComponent::new(
            PlanningParams {
                max_hit_shift_s: 0.0,
                ..PlanningParams::default()
            },
            &LoopScene::default(),
        )
        .unwrap();
        assert_eq!(off.hit_on_flight(&short), (short.apex_m, short.t_apex_ns));
    }

    #[test]
    fn a_ball_beyond_the_hit_distance_is_hit_nearer_or_pulled_in() {
        let c = PlanningComponent::new(PlanningParams::default(), &LoopScene::default()).unwrap();
        let r_max = c.params().max_hit_distance_m;
        let [lo, hi] = c.params().q0_window_rad;
        let s = c.scene().arm.geometry.shoulder_in_world_m;
        let r = |p: &[f64; 3]| dist(p, &s);
        let q0 = |p: &[f64; 3]| (p[1] - s[1]).atan2(p[0] - s[0]);
        // In the window (q0 = 20 deg) but 0.747 m out, flying towards -y at 1.5 m/s: a later
        // hit is nearer; the first such point lies exactly at r_max.
        let far = pred([0.69, 0.25, 1.07], 900_000_000, 0).value;
        assert!(r(&far.apex_m) > 0.74 && (lo..=hi).contains(&q0(&far.apex_m)));
        let (p, t) = c.hit_on_flight(&far);
        let d = (t - far.t_apex_ns) as f64 * 1e-9;
        assert!(d > 0.0 && d <= 0.1, "shift {d}");
        assert!((r(&p) - r_max).abs() < 1e-6, "r {}", r(&p));
        assert!((lo..=hi).contains(&q0(&p)));
        // The same point without horizontal speed: the fall only takes it farther, so the
        // apex is taken and pulled onto r_max along the line to the shoulder.
        let mut out = far;
        out.apex_v_mps = [0.0; 3];
        let (p, t) = c.hit_on_flight(&out);
        assert_eq!(t, out.t_apex_ns);
        assert!((r(&p) - r_max).abs() < 1e-9);
        let (u, w) = (
            [p[0] - s[0], p[1] - s[1], p[2] - s[2]],
            [0.69 - s[0], 0.25 - s[1], 1.07 - s[2]],
        );
        for k in 0..3 {
            assert!(
                (u[k] / r(&p) - w[k] / r(&out.apex_m)).abs() < 1e-12,
                "same direction"
            );
        }
        // Without the bound (r_max beyond the ball) the apex itself.
        let loose = PlanningComponent::new(
            PlanningParams {
                max_hit_distance_m: 0.9,
                ..PlanningParams::default()
            },
            &LoopScene::default(),
        )
        .unwrap();
        assert_eq!(loose.hit_on_flight(&far), (far.apex_m, far.t_apex_ns));
        // The bound is validated.
        let bad = PlanningParams {
            max_hit_distance_m: -1.0,
            ..PlanningParams::default()
        };
        assert!(PlanningComponent::new(bad, &LoopScene::default()).is_err());
    }

    #[test]
    fn the_roll_comes_from_the_return_forecast_unless_disabled() {
        let c = PlanningComponent::new(PlanningParams::default(), &LoopScene::default()).unwrap();
        let p = pred([0.6, 0.1, 1.1], 900_000_000, 0).value;
        let t_hit = 950_000_000;
        let (point, _) = (p.apex_m, p.t_apex_ns);
        let aim = c.params().aim;
        // The ball 0.05 s after the apex: falling at g 0.05; the racket at 5 m/s along the swing.
        let q0 = point[1].atan2(point[0]);
        let v_r = [-5.0 * q0.sin(), 5.0 * q0.cos(), 0.0];
        let v_b = [0.0, -1.5, -9.802 * 0.05];
        let (roll, landing) = aim.best_roll(c.scene(), &point, &v_b, &v_r).unwrap();
        assert!(landing.on_far_half);
        let extra = c.roll_for(&p, &point, t_hit);
        assert!((extra - (roll - c.scene().arm.racket_roll_rad)).abs() < 1e-12);
        let off = PlanningComponent::new(
            PlanningParams {
                aim: ReturnAim {
                    enabled: false,
                    ..ReturnAim::default()
                },
                ..PlanningParams::default()
            },
            &LoopScene::default(),
        )
        .unwrap();
        assert_eq!(off.roll_for(&p, &point, t_hit), off.roll_extra(&p, t_hit));
        // A prediction with the ball's spin: the forecast of that spin, not the assumption.
        let top = [64.0, 0.0, 0.0];
        let spun = PredictionMsg {
            spin_known: true,
            apex_w_radps: top,
            ..p
        };
        let (roll_top, _) = aim
            .best_roll_spinning(c.scene(), &point, &v_b, &v_r, &top)
            .unwrap();
        let extra_top = c.roll_for(&spun, &point, t_hit);
        assert!((extra_top - (roll_top - c.scene().arm.racket_roll_rad)).abs() < 1e-12);
        assert!((roll_top - roll).abs() > 0.02, "{roll_top} vs {roll}");
        // The spin is ignored unless marked known.
        let unmarked = PredictionMsg {
            apex_w_radps: top,
            ..p
        };
        assert_eq!(c.roll_for(&unmarked, &point, t_hit), extra);
    }

    #[test]
    fn a_late_hit_opens_the_blade_by_the_fall_speed() {
        let c = PlanningComponent::new(PlanningParams::default(), &LoopScene::default()).unwrap();
        let k = c.params().roll_per_fall_rad_s_per_m;
        let p = pred([0.6, 0.1, 1.1], 900_000_000, 0).value;
        assert_eq!(c.roll_extra(&p, 900_000_000), 0.0);
        assert_eq!(
            c.roll_extra(&p, 850_000_000),
            0.0,
            "before the apex the ball rises"
        );
        let late = c.roll_extra(&p, 980_000_000);
        assert!((late - k * 9.802 * 0.08).abs() < 1e-12, "{late}");
        // The plan carries it to the reference message.
        let mut st = PlanningState::default();
        let q = 30f64.to_radians();
        let short = pred(
            [0.6 * q.cos(), 0.6 * q.sin(), 1.1],
            900_000_000,
            100_000_000,
        );
        assert_eq!(
            c.step(&mut st, Some(&short), 100_000_000).event,
            PlanEvent::First
        );
        assert!(st.target_t_hit_ns > 900_000_000, "hit after the apex");
        assert!(st.roll_extra_rad > 0.0);
        let mut msg = ReferenceMsg::default();
        c.reference_msg(&st, &mut msg);
        assert_eq!(msg.roll_extra_rad, st.roll_extra_rad);
    }
}
