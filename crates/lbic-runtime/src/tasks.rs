//! The tasks of the loop as small units over the [`Bus`]: each owns its component,
//! the component's state and its slice of the log, and runs one tick at a time. Both
//! runners (simulated time and real time) call exactly these ticks, build them the same
//! way ([`LoopTasks::new`]), end the round by the same rule ([`RoundEnd`]) and gather the
//! same log ([`LoopTasks::into_log`]).

use lbic_arm::racket::BladePose;
use lbic_arm::{ArmGeometry, Racket};
use lbic_core::time::{CONTROL_PERIOD_NS, ns_to_s};
use lbic_core::{Feedforward, NUM_DOFS, Plant, TimeNs};

use crate::components::LoopComponents;
use crate::controller::{Controller, ControllerState};
use crate::error::RoundError;
use crate::feedforward::{FeedforwardComponent, FeedforwardOutput, FeedforwardState};
use crate::log::{
    FeedforwardRecord, PhysicsRecord, PlanRecord, PredictionRecord, RoundLog, RoundOutcome,
    VisionRecord,
};
use crate::messages::{
    Bus, CommandMsg, FeedforwardMsg, Measurement, ObservationMsg, ReferenceMsg, VisionWindow,
};
use crate::planning::{PlanEvent, PlanningComponent, PlanningState};
use crate::predictor::{BallPredictor, PredictorState};
use crate::scene::LoopScene;
use crate::slot::Slot;
use crate::world::{BallSensor, BallWorld, RacketSweep};

/// The tasks of one round, built from the components for either runner (the
/// deterministic one ticks them in turn, the real-time one gives each its thread).
pub struct LoopTasks<'a> {
    /// Plant step and ball world.
    pub physics: PhysicsTask<'a>,
    /// Vision.
    pub vision: VisionTask,
    /// Ball prediction.
    pub predict: PredictTask,
    /// Planning.
    pub plan: PlanTask,
    /// Feedforward.
    pub feedforward: FeedforwardTask,
    /// Control and actuation.
    pub control: ControlTask,
    ff_name: String,
}

impl<'a> LoopTasks<'a> {
    /// Fresh tasks over `plant` and the feedforward `ff`, each with a copy of its
    /// component from `parts` and an empty state and log.
    pub fn new(
        parts: &LoopComponents,
        plant: &'a mut (dyn Plant + Send),
        ff: Box<dyn Feedforward + Send>,
    ) -> Self {
        Self {
            ff_name: ff.name(),
            physics: PhysicsTask::new(plant, parts.scene.arm.geometry, parts.scene.arm.racket),
            vision: VisionTask::default(),
            predict: PredictTask::new(parts.predictor),
            plan: PlanTask::new(parts.planning.clone()),
            feedforward: FeedforwardTask::new(FeedforwardState::new(ff)),
            control: ControlTask::new(parts.controller),
        }
    }

    /// Gathers the tasks' records into the round's log and computes its outcome from the
    /// log and `world`'s contacts (the net of `scene` decides "returned").
    pub fn into_log(self, world: &dyn BallWorld, scene: &LoopScene) -> RoundLog {
        let mut log = RoundLog {
            feedforward_name: self.ff_name,
            physics: self.physics.log,
            vision: self.vision.log,
            predictions: self.predict.log,
            plans: self.plan.log,
            feedforward: self.feedforward.log,
            commands: self.control.log,
            outcome: RoundOutcome::default(),
        };
        log.outcome = outcome(
            &log,
            world,
            self.plan.st.version,
            self.plan.st.rejected,
            self.feedforward.st.failures,
            scene.net_y_m(),
        );
        log
    }
}

/// End of the reference `r`: its last sample `t0 + (len - 1) 10 ms` (back at rest after
/// the hold), ns; `None` before the first plan (version 0).
pub fn reference_end_ns(r: &ReferenceMsg) -> Option<TimeNs> {
    (r.version > 0).then(|| r.t0_ns + (r.len as TimeNs - 1).max(0) * CONTROL_PERIOD_NS)
}

/// The round-end rule of both runners: the round's last instant is the end of the latest
/// reference on the bus ([`reference_end_ns`]), or `max_ns` while no reference was
/// published; a forced end (`until_ns`, e.g. a replay) overrides both. The round runs
/// every tick up to and including that instant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RoundEnd {
    forced: bool,
    end_ns: TimeNs,
    seen_seq: u64,
}

impl RoundEnd {
    /// The rule for a round of at most `max_ns` without a plan, or forced to end at
    /// `until_ns`.
    pub fn new(max_ns: TimeNs, until_ns: Option<TimeNs>) -> Self {
        Self {
            forced: until_ns.is_some(),
            end_ns: until_ns.unwrap_or(max_ns),
            seen_seq: 0,
        }
    }

    /// The round's last instant so far, ns.
    pub fn end_ns(&self) -> TimeNs {
        self.end_ns
    }

    /// Reads the reference slot if it changed since the last call and returns the round's
    /// last instant now in force, ns (a reference that cannot be read leaves it as it was).
    pub fn follow(&mut self, reference: &Slot<ReferenceMsg>) -> TimeNs {
        if !self.forced
            && reference.sequence() != self.seen_seq
            && let Ok(r) = reference.read()
        {
            self.seen_seq = r.sequence;
            if let Some(end) = reference_end_ns(&r.value) {
                self.end_ns = end;
            }
        }
        self.end_ns
    }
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

/// Physics: the plant's step with the latest command and the ball world up to `t`.
pub struct PhysicsTask<'a> {
    /// The arm.
    pub plant: &'a mut (dyn Plant + Send),
    /// Arm geometry (blade pose from the observed angles).
    pub geometry: ArmGeometry,
    /// Racket blade.
    pub racket: Racket,
    last: Option<(TimeNs, BladePose)>,
    /// Log.
    pub log: Vec<PhysicsRecord>,
}

impl<'a> PhysicsTask<'a> {
    /// A physics task over `plant`.
    pub fn new(plant: &'a mut (dyn Plant + Send), geometry: ArmGeometry, racket: Racket) -> Self {
        Self {
            plant,
            geometry,
            racket,
            last: None,
            log: Vec::new(),
        }
    }

    /// Tick at `t_ns`: at the first tick resets the plant (rest, t = 0); later steps it
    /// with the latest command on the bus (zero before the first). Then advances `world`
    /// with the blade's sweep between the previous and the new observation, publishes the
    /// observation and logs the tick.
    pub fn tick(
        &mut self,
        world: &mut dyn BallWorld,
        bus: &Bus,
        t_ns: TimeNs,
    ) -> Result<(), RoundError> {
        let obs = match self.last {
            None => self.plant.reset(),
            Some(_) => {
                let u = bus.command.read().map_or([0.0; NUM_DOFS], |c| c.value.u);
                self.plant.step(&u)
            }
        }
        .map_err(|cause| RoundError::Plant { t_ns, cause })?;
        let pose = self.racket.pose(&self.geometry, &obs.q_rad);
        let (t_prev, pose_prev) = self.last.unwrap_or((t_ns, pose));
        let sweep = RacketSweep {
            t0_ns: t_prev,
            t1_ns: t_ns,
            pose0: pose_prev,
            pose1: pose,
            width_m: self.racket.blade_width_m,
            height_m: self.racket.blade_height_m,
        };
        world
            .advance(t_ns, &sweep)
            .map_err(|reason| RoundError::World { t_ns, reason })?;
        self.last = Some((t_ns, pose));
        bus.observation.write(
            &ObservationMsg {
                t_ns,
                q_rad: obs.q_rad,
            },
            t_ns,
        );
        self.log.push(PhysicsRecord {
            t_ns,
            q_rad: obs.q_rad,
            ball: world.truth(),
            blade_centre_m: pose.centre_m,
            ee_m: self
                .geometry
                .fk_world(&[obs.q_rad[0], obs.q_rad[1], obs.q_rad[2]]),
        });
        Ok(())
    }
}

/// Vision: measurements that became available by `t`, appended to the vision window.
#[derive(Default)]
pub struct VisionTask {
    window: VisionWindow,
    buf: Vec<Measurement>,
    /// Log.
    pub log: Vec<VisionRecord>,
}

impl VisionTask {
    /// Tick at `t_ns`: polls `sensor`, publishes the window if something arrived.
    pub fn tick(&mut self, sensor: &mut dyn BallSensor, bus: &Bus, t_ns: TimeNs) {
        self.buf.clear();
        sensor.poll(t_ns, &mut self.buf);
        if self.buf.is_empty() {
            return;
        }
        for &m in &self.buf {
            self.window.push(m);
            self.log.push(VisionRecord { poll_t_ns: t_ns, m });
        }
        bus.vision.write(&self.window, t_ns);
    }
}

/// Ball prediction.
pub struct PredictTask {
    /// Component.
    pub comp: BallPredictor,
    /// State.
    pub st: PredictorState,
    /// Log.
    pub log: Vec<PredictionRecord>,
}

impl PredictTask {
    /// A task with a fresh state.
    pub fn new(comp: BallPredictor) -> Self {
        Self {
            comp,
            st: PredictorState::default(),
            log: Vec::new(),
        }
    }

    /// Tick at `t_ns`: reads the vision window, fuses and predicts, publishes.
    pub fn tick(&mut self, bus: &Bus, t_ns: TimeNs) {
        let window = bus.vision.read().map(|l| l.value).unwrap_or_default();
        let out = self.comp.step(&mut self.st, &window, t_ns);
        bus.prediction.write(&out.prediction, t_ns);
        self.log.push(PredictionRecord {
            t_ns,
            msg: out.prediction,
            new_measurements: out.updates.len() as u32,
            error: out.error,
        });
    }
}

/// Planning.
pub struct PlanTask {
    /// Component.
    pub comp: PlanningComponent,
    /// State.
    pub st: PlanningState,
    msg: Box<ReferenceMsg>,
    /// Log.
    pub log: Vec<PlanRecord>,
}

impl PlanTask {
    /// A task with a fresh state.
    pub fn new(comp: PlanningComponent) -> Self {
        Self {
            comp,
            st: PlanningState::default(),
            msg: Box::default(),
            log: Vec::new(),
        }
    }

    /// Tick at `t_ns`: reads the prediction, (re-)plans, publishes a changed reference.
    pub fn tick(&mut self, bus: &Bus, t_ns: TimeNs) {
        let pred = bus.prediction.read().ok();
        let out = self.comp.step(&mut self.st, pred.as_ref(), t_ns);
        if let Some(from) = out.new_from_index {
            self.comp.reference_msg(&self.st, &mut self.msg);
            bus.reference.write(&self.msg, t_ns);
            self.log.push(self.record(t_ns, out.event, Some(from)));
        } else if !matches!(out.event, PlanEvent::Kept) {
            let dup = self
                .log
                .last()
                .is_some_and(|r| r.event == out.event && r.version == self.st.version);
            if !dup {
                self.log.push(self.record(t_ns, out.event, None));
            }
        }
    }

    fn record(&self, t_ns: TimeNs, event: PlanEvent, from: Option<usize>) -> PlanRecord {
        PlanRecord {
            t_ns,
            event,
            version: self.st.version,
            t0_ns: self.st.t0_ns,
            target_t_hit_ns: self.st.target_t_hit_ns,
            target_point_m: self.st.target_point_m,
            from_index: from,
            new_samples: from.map_or(Vec::new(), |f| {
                self.st.q_rel_rad.get(f..).unwrap_or_default().to_vec()
            }),
            roll_extra_rad: self.st.roll_extra_rad,
        }
    }

    /// End of the current reference, ns.
    pub fn reference_end_ns(&self) -> Option<TimeNs> {
        self.comp.reference_end_ns(&self.st)
    }
}

/// Feedforward.
pub struct FeedforwardTask {
    /// Component.
    pub comp: FeedforwardComponent,
    /// State (holds the implementation).
    pub st: FeedforwardState,
    reference: Box<ReferenceMsg>,
    seen_seq: u64,
    msg: Box<FeedforwardMsg>,
    /// Log.
    pub log: Vec<FeedforwardRecord>,
}

impl FeedforwardTask {
    /// A task around `st`.
    pub fn new(st: FeedforwardState) -> Self {
        Self {
            comp: FeedforwardComponent,
            st,
            reference: Box::default(),
            seen_seq: 0,
            msg: Box::default(),
            log: Vec::new(),
        }
    }

    /// Tick at `t_ns`: reads the reference (if it changed), computes, publishes.
    pub fn tick(&mut self, bus: &Bus, t_ns: TimeNs) {
        if bus.reference.sequence() != self.seen_seq
            && let Ok(l) = bus.reference.read()
        {
            *self.reference = l.value;
            self.seen_seq = l.sequence;
        }
        match self
            .comp
            .step(&mut self.st, &self.reference, t_ns, &mut self.msg)
        {
            FeedforwardOutput::Unchanged => {}
            FeedforwardOutput::Updated => {
                bus.feedforward.write(&self.msg, t_ns);
                self.log.push(FeedforwardRecord {
                    t_ns,
                    ref_version: self.msg.ref_version,
                    u: self.msg.u[..self.msg.len as usize].to_vec(),
                    error: None,
                });
            }
            FeedforwardOutput::Failed(e) => self.log.push(FeedforwardRecord {
                t_ns,
                ref_version: self.reference.version,
                u: Vec::new(),
                error: Some(e),
            }),
        }
    }
}

/// Low-level control (PID + feedforward) and actuation.
pub struct ControlTask {
    /// Component.
    pub comp: Controller,
    /// State.
    pub st: ControllerState,
    reference: Box<ReferenceMsg>,
    ref_seq: u64,
    ff: Box<FeedforwardMsg>,
    ff_seq: u64,
    pending: Option<CommandMsg>,
    /// Log.
    pub log: Vec<CommandMsg>,
}

impl ControlTask {
    /// A task with a fresh state.
    pub fn new(comp: Controller) -> Self {
        Self {
            comp,
            st: ControllerState::default(),
            reference: Box::default(),
            ref_seq: 0,
            ff: Box::default(),
            ff_seq: 0,
            pending: None,
            log: Vec::new(),
        }
    }

    /// Control tick at `t_ns`: latest observation, reference and feedforward -> command
    /// (kept for [`Self::actuate`]). Without an observation nothing is computed.
    pub fn control(&mut self, bus: &Bus, t_ns: TimeNs) {
        let Ok(obs) = bus.observation.read() else {
            return;
        };
        if bus.reference.sequence() != self.ref_seq
            && let Ok(l) = bus.reference.read()
        {
            *self.reference = l.value;
            self.ref_seq = l.sequence;
        }
        if bus.feedforward.sequence() != self.ff_seq
            && let Ok(l) = bus.feedforward.read()
        {
            *self.ff = l.value;
            self.ff_seq = l.sequence;
        }
        let cmd = self
            .comp
            .step(&mut self.st, &obs.value, &self.reference, &self.ff, t_ns);
        self.log.push(cmd);
        self.pending = Some(cmd);
    }

    /// Actuation tick: publishes the pending command for the next physics step.
    pub fn actuate(&mut self, bus: &Bus, t_ns: TimeNs) {
        if let Some(c) = self.pending.take() {
            bus.command.write(&c, t_ns);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: TimeNs = 1_000_000;

    #[test]
    fn round_end_follows_the_latest_reference_unless_forced() {
        let slot = Slot::<ReferenceMsg>::new();
        let mut end = RoundEnd::new(3_000 * MS, None);
        assert_eq!(end.follow(&slot), 3_000 * MS, "nothing published");
        let mut r = ReferenceMsg {
            version: 0,
            t0_ns: 10 * MS,
            len: 5,
            ..ReferenceMsg::default()
        };
        slot.write(&r, 0);
        assert_eq!(end.follow(&slot), 3_000 * MS, "version 0: no plan yet");
        r.version = 1;
        r.t0_ns = 110 * MS;
        r.len = 31;
        slot.write(&r, 0);
        assert_eq!(end.follow(&slot), 110 * MS + 300 * MS);
        assert_eq!(end.end_ns(), 410 * MS);
        // A re-plan that shortens the reference moves the end back.
        r.version = 2;
        r.len = 1;
        slot.write(&r, 0);
        assert_eq!(end.follow(&slot), 110 * MS);
        r.len = 0;
        assert_eq!(reference_end_ns(&r), Some(110 * MS));
        let mut forced = RoundEnd::new(3_000 * MS, Some(5 * MS));
        assert_eq!(
            forced.follow(&slot),
            5 * MS,
            "a forced end ignores the reference"
        );
    }
}
