//! The PAM arm simulator: the default plant of `lbic`.
//!
//! A 4-DoF serial chain ([`dynamics`]: RNEA + composite mass matrix on nalgebra) driven per
//! DoF by two McKibben muscles on a pulley ([`muscle`]: force law, Prandtl-Ishlinskii
//! pressure-force hysteresis, first-order pressure lag and valve delay), with rope-pulley
//! friction, viscoelastic creep, stiff end stops, encoder quantisation, sensor and process
//! noise ([`sim`]). Integrated by fixed-step RK4 at 1 kHz (configurable) under the 100 Hz
//! command held between steps; implements [`lbic_core::Plant`] ([`ArmSim`]).
//!
//! Calibrated ([`config`] defaults) so that its best linear approximation around rest
//! resembles the real robot's identified model (set A in FACTS).

pub mod config;
pub mod dynamics;
mod error;
pub mod lagrange;
mod lanes;
pub mod muscle;
pub mod noise;
pub mod sim;

pub use config::{ArmSimConfig, CreepParams, DofParams, FrictionParams, Switches};
pub use dynamics::{Chain, ChainParams};
pub use error::SimError;
pub use muscle::{HysteresisParams, MuscleParams};
pub use sim::{ArmModel, ArmSim, ArmState, bench_workload, bench_workload_reference};
