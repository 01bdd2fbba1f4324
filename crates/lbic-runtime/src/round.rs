//! One interception round in simulated time: launch (t = 0) -> prediction -> interception
//! or miss -> return to rest, on the deterministic single-threaded scheduler.
//!
//! The round ends when the reference is over (back at rest after the hold), or after
//! `max_duration_s` if no plan was made: the rule of [`RoundEnd`], shared with the
//! real-time runner, checked after each planning tick (the schedule then runs every
//! task up to and including the end instant). The same inputs give bit-identical logs: there is
//! no wall clock and no thread; every random number comes from the plant and world the
//! caller seeded.
//!
//! The slots: [`run_round`] uses a fresh heap [`Bus`]; [`run_round_on`] takes one, e.g. a
//! shared-memory bus in `/dev/shm` (`Bus::create_shm_named(&name, keep)`,
//! see [`crate::shm`]) that other processes map to watch the round (the log is the
//! same bit for bit: the slots only change where the words live).

use lbic_core::time::s_to_ns;
use lbic_core::{Feedforward, Plant, PlantError, PlantStats, TimeNs};

pub use crate::components::{LoopComponents, RoundConfig};
use crate::error::RoundError;
use crate::log::{PhysicsRecord, RoundLog};
use crate::messages::Bus;
use crate::schedule::{Schedule, Task};
use crate::tasks::{LoopTasks, RoundEnd};
use crate::world::{BallWorld, ReplaySensor, TimedMeasurement};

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
    let mut tasks = LoopTasks::new(parts, plant, ff);
    let mut end = RoundEnd::new(s_to_ns(parts.config.max_duration_s), until_ns);
    let mut schedule = Schedule::new(parts.config.rates, end.end_ns());
    while let Some((t, task)) = schedule.next() {
        match task {
            Task::Physics => tasks.physics.tick(world, bus, t)?,
            Task::Vision => tasks.vision.tick(world, bus, t),
            Task::Predict => tasks.predict.tick(bus, t),
            Task::Plan => {
                tasks.plan.tick(bus, t);
                schedule.set_until(end.follow(&bus.reference).max(t));
            }
            Task::Feedforward => tasks.feedforward.tick(bus, t),
            Task::Control => tasks.control.control(bus, t),
            Task::Actuate => tasks.control.actuate(bus, t),
        }
    }
    Ok(tasks.into_log(world, &parts.scene))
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
