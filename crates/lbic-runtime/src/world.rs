//! The ball side of the world seen by the runtime: a [`BallSensor`] (vision: time-stamped
//! positions, possibly none) and, in simulation, a [`BallWorld`] that also advances the
//! true ball with the racket's motion and reports the racket contact.
//!
//! The seam itself lives below the runtime and the simulator, in [`lbic_core::world`]
//! (re-exported here, so `lbic_runtime::world::*` paths keep working); the racket sweep's
//! contact-model view is in `lbic_ball::racket_sweep`. The simulated ball world,
//! `ContactBallWorld`, is `lbic_sim::ballworld::ContactBallWorld` (the runtime does not
//! depend on the simulator).

pub use lbic_core::world::{
    BallSensor, BallTruth, BallWorld, Landing, RacketHit, RacketSweep, ReplaySensor,
    TimedMeasurement,
};
