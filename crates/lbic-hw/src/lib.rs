//! The front end to the real Pamy2 robot, and an emulator that speaks its protocol.
//!
//! - [`telegram`]: the 92-byte command and 460-byte reply UDP telegrams, byte for byte;
//! - [`config`]: the robot configuration (our JSON or the lab's pam.json);
//! - [`supervisor`]: the safety supervisor, a pure state machine;
//! - [`driver`]: [`Pamy2Driver`], the robot behind `lbic_core::Plant` (500 Hz exchange
//!   thread, 100 Hz steps, ramps to the anchors and down to the minimum pressures);
//! - [`emulator`]: [`Emulator`], a UDP server that serves any plant with the same
//!   telegrams, with fault injection;
//! - [`tennicam`]: the ball-vision stream's frames, frame transform and de-duplication
//!   (pure); [`tennicam_net`]: its ZeroMQ SUB source and a PUB emulator of the vision
//!   host, over [`zmtp`] (ZeroMQ's PUB/SUB wire protocol in std Rust);
//! - [`posture`]: the posture controller of `reset` (PID move to rest, bounded rate);
//! - [`rt`]: deadline sleeps, real-time priority, memory locking, thread pinning.
//!
//! Unlike the algorithm crates, this one reads the wall clock and spawns threads: it
//! talks to hardware. Facts about the robot and their origin: `docs/hardware.md`.

pub mod config;
pub mod driver;
pub mod emulator;
pub mod posture;
pub mod rt;
pub mod step_clock;
pub mod supervisor;
pub mod telegram;
pub mod tennicam;
pub mod tennicam_net;
pub mod zmtp;

pub use config::{ConfigError, RobotConfig, WireMap, parse_robot_url};
pub use driver::{HwError, LinkStats, Pamy2Driver, RunReport};
pub use emulator::{Emulator, EmulatorOptions, EmulatorReport, Faults};
pub use step_clock::PlantClock;
pub use supervisor::{
    Decision, Event, Reading, StopReason, Supervisor, SupervisorParams, SupervisorState,
};
