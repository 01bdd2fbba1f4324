//! Linear models, lifted matrices, system identification and PID for `lbic`.
//!
//! - [`tf`]: discrete transfer functions with delay in the FACTS.md convention
//!   `y_k = -a1 y_{k-1} - ... + b0 u_{k-1-nd} + ...` (100 Hz).
//! - [`presets`]: the identified sets A and B.
//! - [`lifted`]: the lifted matrices `A0`, `Bu`, `Bd` of the paper's Appendix B.
//! - [`plant`]: [`TfPlant`], a [`lbic_core::Plant`] made of four transfer functions.
//! - [`sysid`]: multisine excitation, best linear approximation, parametric fit.
//! - [`ilc`]: iterative learning control with a Kalman filter on the repeatable disturbance.
//! - [`pid`]: the discrete PID law and the FACTS gains.
//! - [`linalg`]: the only module that touches the dense linear-algebra backend.

#![warn(missing_docs)]

pub mod complex;
pub mod error;
pub mod ilc;
pub mod lifted;
pub mod linalg;
pub mod model_set;
pub mod pid;
pub mod plant;
pub mod presets;
pub mod sysid;
pub mod tf;
pub mod tracking;

pub use complex::C64;
pub use error::ControlError;
pub use ilc::{Dof3Hold, Ilc, IlcConfig, IlcError, IlcOutcome, IlcRun};
pub use lifted::LiftedModel;
pub use model_set::ModelSet;
pub use pid::{Pid, PidConfig, PidGains, PidState};
pub use plant::{TfPlant, TfPlantConfig};
pub use sysid::{SysidConfig, SysidProgress, SysidReport, identify};
pub use tf::{SAMPLE_RATE_HZ, TfState, TransferFunction};
