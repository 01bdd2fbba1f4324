//! The online interception loop of the paper's Sect. 3.4 (Fig. 6) as a multi-rate runtime.
//!
//! Tasks and rates ([`schedule`]): physics 100 Hz (the [`lbic_core::Plant`] step and the
//! ball world), vision 180 Hz, ball prediction 60 Hz ([`predictor`]: EKF + apex after the
//! bounce), planning 30 Hz ([`planning`]: first plan, re-plans when the interception moved
//! by > 0.01 s or 2 cm), feedforward 10 Hz ([`feedforward`]: any
//! [`lbic_core::Feedforward`], e.g. the inverse nominal model), control 100 Hz
//! ([`controller`]: feedforward + FACTS tracking PID). They share only latest values with
//! the time they are valid for, through lock-free seqlock [`slot`]s on a [`messages::Bus`].
//! The bus lives on the heap ([`messages::Bus::new`]) or in a memory-mapped [`shm`]
//! region shared with other processes (`Bus::create_shm_named(&ShmName::new(name)?, keep)`
//! for `/dev/shm/name`, removed at the end unless kept); the task code is the same for both.
//!
//! Two runners call the same task ticks ([`tasks`]):
//! - [`round::run_round`]: deterministic, single-threaded, simulated time (integer ns),
//!   the documented order at shared instants; same inputs -> bit-identical [`log::RoundLog`];
//!   [`round::replay_round`] reproduces a logged round's outputs exactly;
//! - [`realtime::run_round_realtime`]: one thread per task on wall-clock deadlines, with
//!   per-task jitter and deadline-miss statistics.
//!
//! Both take a bus in their `_on` form ([`round::run_round_on`],
//! [`realtime::run_round_realtime_on`]); over a shared-memory bus an external vision or
//! robot process opens the region (`ShmRegion::open_named(&name,
//! &ShmLayout::loop_layout())`, then `region.bus()?.loop_slots()?`) and reads or writes
//! the loop's slots while it runs.
//!
//! Layers (each module uses only modules of its own or a lower layer; no module cycles,
//! checked by `tests/layers.rs`):
//! 1. transport, generic over the messages (it knows them only through
//!    [`words::Words`] and [`shm::ShmMessage`]): [`words`] (word encoding) ->
//!    [`slot`] (seqlock slots on the heap or over shared words) -> [`shm`] (regions in
//!    `/dev/shm`: header, directory, layouts);
//! 2. messages: [`messages`] (the message types, their type ids, and the one table of the
//!    loop's slots that generates [`messages::Bus`], [`messages::LoopSlots`],
//!    [`messages::names`] (also at `shm::names`) and [`shm::ShmLayout::loop_layout`]);
//! 3. components: [`scene`], [`aim`], [`predictor`], [`planning`], [`feedforward`],
//!    [`controller`], the ball seam [`world`], the records [`log`], and [`components`]
//!    (the round's configuration and the validated components);
//! 4. tasks: [`tasks`] (each task's tick, one construction of the round's tasks
//!    [`tasks::LoopTasks`], the one round-end rule [`tasks::RoundEnd`]);
//! 5. runners: [`round`] (deterministic, replay) and [`realtime`] (threads).
//!
//! [`error`] (configuration and round errors) and [`schedule`] (rates, the time grid)
//! are shared definitions below the components; they use no other module but
//! `error -> schedule`.
//!
//! The runtime never depends on the simulator: the ball side is the [`world::BallSensor`] /
//! [`world::BallWorld`] seam (defined in `lbic_core::world`, re-exported in [`world`]); the
//! simulated ball with swept racket contact is `lbic_sim::ballworld::ContactBallWorld`.

pub mod aim;
pub mod components;
pub mod controller;
pub mod error;
pub mod feedforward;
pub mod log;
pub mod messages;
pub mod planning;
pub mod predictor;
pub mod realtime;
pub mod round;
pub mod scene;
pub mod schedule;
pub mod shm;
pub mod slot;
pub mod tasks;
pub mod words;
pub mod world;

pub use components::{LoopComponents, RoundConfig};
pub use controller::{Controller, ControllerParams, ControllerState};
pub use error::{ConfigError, PlanningError, RoundError};
pub use feedforward::{FeedforwardComponent, FeedforwardState, InverseModelFeedforward};
pub use log::{RoundLog, RoundOutcome};
pub use messages::{Bus, LoopSlots};
pub use planning::{
    PlanEvent, PlanningComponent, PlanningParams, PlanningState, RejectReason, WaitReason,
};
pub use predictor::{BallPredictor, PredictorModel, PredictorParams, PredictorState};
pub use realtime::{
    RealtimeConfig, RealtimeRun, TaskTiming, run_round_realtime, run_round_realtime_on,
};
pub use round::{replay_round, run_round, run_round_on};
pub use scene::LoopScene;
pub use schedule::{Rates, Schedule, Task};
pub use shm::{ShmBus, ShmError, ShmLayout, ShmMessage, ShmName, ShmRegion};
pub use slot::{Latest, ReadError, Slot, SlotView};
pub use tasks::{LoopTasks, RoundEnd};
pub use world::{BallSensor, BallWorld, ReplaySensor, TimedMeasurement};
