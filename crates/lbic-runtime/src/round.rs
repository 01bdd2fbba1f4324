//! One interception round in simulated time: launch (t = 0) -> prediction -> interception
//! or miss -> return to rest, on the deterministic single-threaded scheduler.
//!
//! The round ends when the reference is over (back at rest after the hold), or after
//! `max_duration_s` if no plan was made. The same inputs give bit-identical logs: there is
//! no wall clock and no thread; every random number comes from the plant and world the
//! caller seeded.
//!
//! The slots: [`run_round`] uses a fresh heap [`Bus`]; [`run_round_on`] takes one, e.g. a
//! shared-memory bus in `/dev/shm` (`Bus::create_shm_named(&name, keep)`,
//! see [`crate::shm`]) that other processes map to watch the round (the log is the
//! same bit for bit: the slots only change where the words live).

use lbic_core::time::{ns_to_s, s_to_ns};
use lbic_core::{Feedforward, Plant, PlantError, PlantStats, TimeNs};
use serde::{Deserialize, Serialize};

use crate::controller::{Controller, ControllerParams};
use crate::error::{ConfigError, RoundError};
use crate::feedforward::FeedforwardState;
use crate::log::{PhysicsRecord, RoundLog, RoundOutcome};
use crate::messages::Bus;
use crate::planning::{PlanningComponent, PlanningParams};
use crate::predictor::{BallPredictor, PredictorParams};
use crate::scene::LoopScene;
use crate::schedule::{Rates, Schedule, Task};
use crate::tasks::{ControlTask, FeedforwardTask, PhysicsTask, PlanTask, PredictTask, VisionTask};
use crate::world::{BallWorld, ReplaySensor, TimedMeasurement};

/// Configuration of a round (`Default`: paper/FACTS values): the components' own
/// settings. The world they act in (arm, racket, table and net, flight model) is the
/// [`LoopScene`] given beside it to [`LoopComponents::new`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RoundConfig {
    /// Task rates.
    pub rates: Rates,
    /// Ball prediction.
    pub predictor: PredictorParams,
    /// Planning.
    pub planning: PlanningParams,
    /// Low-level control.
    pub controller: ControllerParams,
    /// Longest round without a plan, s (3.0).
    pub max_duration_s: f64,
}

impl Default for RoundConfig {
    fn default() -> Self {
        Self {
            rates: Rates::default(),
            predictor: PredictorParams::default(),
            planning: PlanningParams::default(),
            controller: ControllerParams::default(),
            max_duration_s: 3.0,
        }
    }
}

impl RoundConfig {
    /// Checks every part, the planner's settings for the arm of `scene`.
    pub fn validate(&self, scene: &LoopScene) -> Result<(), ConfigError> {
        scene.validate()?;
        self.rates.validate()?;
        self.predictor.validate()?;
        self.planning.validate(&scene.arm)?;
        self.controller.validate()?;
        if !(self.max_duration_s.is_finite()
            && self.max_duration_s > 0.0
            && self.max_duration_s <= 60.0)
        {
            return Err(ConfigError::Round {
                field: "max_duration_s",
                value: self.max_duration_s,
                bound: "in (0, 60] s",
            });
        }
        Ok(())
    }
}

/// The validated components of the loop in their scene (immutable; shareable between
/// rounds).
#[derive(Debug, Clone)]
pub struct LoopComponents {
    /// Configuration.
    pub config: RoundConfig,
    /// The world the components act in.
    pub scene: LoopScene,
    /// Ball prediction.
    pub predictor: BallPredictor,
    /// Planning.
    pub planning: PlanningComponent,
    /// Low-level control.
    pub controller: Controller,
}

impl LoopComponents {
    /// Validates `config` in `scene` and builds the components, each reading its part of
    /// the scene.
    pub fn new(config: RoundConfig, scene: LoopScene) -> Result<Self, ConfigError> {
        config.validate(&scene)?;
        Ok(Self {
            config,
            scene,
            predictor: BallPredictor::new(config.predictor, &scene)?,
            planning: PlanningComponent::new(config.planning, &scene)?,
            controller: Controller::new(config.controller, &scene.arm)?,
        })
    }
}

/// Runs one round on the deterministic scheduler (module doc): `plant` (reset at t = 0),
/// `world` (launch at t = 0) and the feedforward `ff`, over a fresh heap [`Bus`]
/// (`run_round_on(&Bus::new(), ..)`). Returns the round's log with its outcome.
/// `until_ns` forces the end (replay); `None`: the rule of the module doc.
pub fn run_round(
    parts: &LoopComponents,
    plant: &mut (dyn Plant + Send),
    world: &mut dyn BallWorld,
    ff: Box<dyn Feedforward + Send>,
    until_ns: Option<TimeNs>,
) -> Result<RoundLog, RoundError> {
    run_round_on(&Bus::new(), parts, plant, world, ff, until_ns)
}

/// [`run_round`] over the slots of `bus`, e.g. a shared-memory bus
/// ([`Bus::create_shm`]) that other processes map to watch the loop. The tasks read
/// whatever the slots hold, so start from an empty bus (a new [`Bus::new`] or a freshly
/// created region) for a round that matches [`run_round`] bit for bit; a bus left by an
/// earlier round would hand its old vision window and reference to the new one.
pub fn run_round_on(
    bus: &Bus,
    parts: &LoopComponents,
    plant: &mut (dyn Plant + Send),
    world: &mut dyn BallWorld,
    ff: Box<dyn Feedforward + Send>,
    until_ns: Option<TimeNs>,
) -> Result<RoundLog, RoundError> {
    let cfg = &parts.config;
    let ff_name = ff.name();
    let mut physics = PhysicsTask::new(plant, parts.scene.arm.geometry, parts.scene.arm.racket);
    let mut vision = VisionTask::default();
    let mut predict = PredictTask::new(parts.predictor);
    let mut plan = PlanTask::new(parts.planning.clone());
    let mut feedforward = FeedforwardTask::new(FeedforwardState::new(ff));
    let mut control = ControlTask::new(parts.controller);
    let max_ns = s_to_ns(cfg.max_duration_s);
    let mut schedule = Schedule::new(cfg.rates, until_ns.unwrap_or(max_ns));
    while let Some((t, task)) = schedule.next() {
        match task {
            Task::Physics => physics.tick(world, bus, t)?,
            Task::Vision => vision.tick(world, bus, t),
            Task::Predict => predict.tick(bus, t),
            Task::Plan => {
                plan.tick(bus, t);
                if until_ns.is_none()
                    && let Some(end) = plan.reference_end_ns()
                {
                    schedule.set_until(end.max(t));
                }
            }
            Task::Feedforward => feedforward.tick(bus, t),
            Task::Control => control.control(bus, t),
            Task::Actuate => control.actuate(bus, t),
        }
    }
    Ok(finish_log(
        ff_name,
        physics,
        vision,
        predict,
        plan,
        feedforward,
        control,
        world,
        &parts.scene,
    ))
}

/// Gathers the tasks' records into the round's log and computes its outcome (shared by
/// the deterministic and the real-time runner).
#[allow(clippy::too_many_arguments)]
pub(crate) fn finish_log(
    ff_name: String,
    physics: PhysicsTask<'_>,
    vision: VisionTask,
    predict: PredictTask,
    plan: PlanTask,
    feedforward: FeedforwardTask,
    control: ControlTask,
    world: &dyn BallWorld,
    scene: &LoopScene,
) -> RoundLog {
    let mut log = RoundLog {
        feedforward_name: ff_name,
        physics: physics.log,
        vision: vision.log,
        predictions: predict.log,
        plans: plan.log,
        feedforward: feedforward.log,
        commands: control.log,
        outcome: RoundOutcome::default(),
    };
    log.outcome = outcome(
        &log,
        world,
        plan.st.version,
        plan.st.rejected,
        feedforward.st.failures,
        scene.net_y_m(),
    );
    log
}

/// The outcome of a finished round from its log and the world's contacts.
fn outcome(
    log: &RoundLog,
    world: &dyn BallWorld,
    plans: u64,
    rejected: u64,
    ff_failures: u64,
    net_y_m: f64,
) -> RoundOutcome {
    let last_plan = log.plans.iter().rev().find(|p| p.from_index.is_some());
    let planned_point = last_plan.map(|p| p.target_point_m);
    let planned_t = last_plan.map(|p| p.target_t_hit_ns);
    let hit = world.racket_hit();
    let landing = world.landing();
    let d = |a: &[f64; 3], b: &[f64; 3]| {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    };
    let at_planned: Option<&PhysicsRecord> = planned_t.and_then(|th| {
        log.physics
            .iter()
            .min_by_key(|r| (r.t_ns - th).unsigned_abs())
    });
    RoundOutcome {
        planned: planned_point.is_some(),
        intercepted: hit.is_some(),
        returned: landing.is_some_and(|l| l.ball_m[1] > net_y_m),
        plans,
        rejected_plans: rejected,
        planned_point_m: planned_point,
        planned_t_hit_s: planned_t.map(ns_to_s),
        hit,
        distance_m: hit.zip(planned_point).map(|(h, p)| d(&h.ball_m, &p)),
        ball_to_target_at_planned_hit_m: at_planned
            .zip(planned_point)
            .and_then(|(r, p)| r.ball.map(|b| d(&b.p_m, &p))),
        ee_to_target_at_planned_hit_m: at_planned.zip(planned_point).map(|(r, p)| d(&r.ee_m, &p)),
        landing,
        duration_s: log.physics.last().map_or(0.0, |r| ns_to_s(r.t_ns)),
        feedforward_failures: ff_failures,
    }
}

/// A plant that replays the observations of a log (the command is ignored).
pub struct LogPlant {
    obs: Vec<PhysicsRecord>,
    next: usize,
    rest: [f64; 4],
    stats: PlantStats,
}

impl LogPlant {
    /// From the physics records of a log.
    pub fn new(log: &RoundLog, rest_q_rad: [f64; 4]) -> Self {
        Self {
            obs: log.physics.clone(),
            next: 0,
            rest: rest_q_rad,
            stats: PlantStats::default(),
        }
    }

    fn emit(&mut self) -> Result<lbic_core::Observation, PlantError> {
        let r = self.obs.get(self.next).ok_or_else(|| {
            PlantError::Io(format!("log has only {} observations", self.obs.len()))
        })?;
        self.next += 1;
        Ok(lbic_core::Observation {
            t_ns: r.t_ns,
            q_rad: r.q_rad,
            dq_radps: None,
            pressures: None,
        })
    }
}

impl Plant for LogPlant {
    fn reset(&mut self) -> Result<lbic_core::Observation, PlantError> {
        self.next = 0;
        self.emit()
    }

    fn step(&mut self, _u: &[f64; 4]) -> Result<lbic_core::Observation, PlantError> {
        self.stats.steps += 1;
        self.emit()
    }

    fn rest_q_rad(&self) -> [f64; 4] {
        self.rest
    }

    fn stats(&self) -> PlantStats {
        self.stats
    }

    fn name(&self) -> String {
        "log-replay".into()
    }
}

/// Replays a logged round: the logged observations as the plant, the logged measurements
/// delivered at their logged vision ticks, the same components and a feedforward `ff`
/// equal to the one of the round. The outputs (`RoundLog::outputs`) match the log's
/// exactly when the components are the same.
pub fn replay_round(
    parts: &LoopComponents,
    log: &RoundLog,
    ff: Box<dyn Feedforward + Send>,
) -> Result<RoundLog, RoundError> {
    let mut plant = LogPlant::new(log, parts.scene.arm.rest_q_rad);
    let mut sensor = ReplaySensor::new(
        log.vision
            .iter()
            .map(|v| TimedMeasurement {
                m: v.m,
                available_ns: v.poll_t_ns,
            })
            .collect(),
    );
    let until = log.physics.last().map_or(0, |r| r.t_ns);
    run_round(parts, &mut plant, &mut sensor, ff, Some(until))
}
