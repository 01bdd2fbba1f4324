//! Shared foundations of `lbic`: time, seeds, the plant, feedforward and ball-world seams,
//! atomic file writes, the data-folder lookup.
//!
//! Everything here is plain data and small pure functions; no crate below
//! `lbic` or `lbic-runtime` reads the wall clock or spawns threads.

pub mod data;
pub mod feedforward;
pub mod fsio;
pub mod plant;
pub mod seed;
#[cfg(feature = "testing")]
pub mod testing;
pub mod time;
pub mod world;

pub use feedforward::{Feedforward, FeedforwardError, ZeroFeedforward};
pub use plant::{Observation, Plant, PlantError, PlantStats};
pub use seed::{derive_seed, rng_for};
pub use time::{CONTROL_DT_S, CONTROL_PERIOD_NS, TimeNs};

/// Number of actuated degrees of freedom of the arm (DoF0..DoF3).
pub const NUM_DOFS: usize = 4;

/// Number of degrees of freedom that the learning (ILC, CNN) acts on (DoF0..DoF2).
/// DoF3 rolls the racket and is held by a PID.
pub const NUM_LEARNED_DOFS: usize = 3;
