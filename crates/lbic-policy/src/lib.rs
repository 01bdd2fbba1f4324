//! The CNN feedforward policy of LBIC (paper Sect. 3.3, FACTS.md "Policy network").
//!
//! One network `pi_d` per DoF 0-2 maps the window `k-h..k+h` (h = 20) of the relative
//! reference of all three DoFs, as three channels (normalised position, velocity, acceleration;
//! see [`features`]), to the normalised feedforward input `u_k / u_scale_d`; DoF3's
//! feedforward is 0. The networks are trained on ILC labels ([`train`]), run for a whole
//! reference in one batch ([`Policy::feedforward`]) and are stored as safetensors with the
//! architecture in a JSON beside them ([`store`]).
//!
//! This is the only crate of the workspace that depends on the NN framework: burn 0.22 with
//! its pure-Rust `flex` CPU backend, autodiff and the Adam optimiser.

pub mod config;
pub mod error;
pub mod features;
pub mod net;
pub mod policy;
pub mod store;
pub mod train;
pub mod weights;

pub use config::{Loss, NetConfig, Normalisation, TrainConfig};
pub use error::PolicyError;
pub use policy::Policy;
pub use train::{
    EpochReport, LabelledReference, SequenceSet, StopReason, TrainOutcome, evaluate_loss, train,
    train_from,
};
pub use weights::{NamedTensor, NetWeights};

#[cfg(test)]
mod tests;
