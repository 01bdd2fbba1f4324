//! Ball flight and contact models, the ball EKF, the impact-model fit and
//! interception-point prediction (the paper's Sect. 3.1 and 3.4).
//!
//! Modules, bottom up:
//! - [`params`], [`flight`]: `dv/dt = -kd |v| v + km (w x v) - g e_z` with FACTS'
//!   numbers, RK4, the vacuum parabola;
//! - [`contact`]: table (linear Gamma or friction law), net, floor and racket
//!   contacts located in time inside each step (no tunnelling); [`racket_sweep`]: the
//!   ball-world seam's blade sweep over one physics step as a racket motion;
//! - [`model`]: the filter's spin-free model on `x = (p, v)` with the bounce and the
//!   saltation Jacobian;
//! - [`ekf`]: the EKF (180 Hz), with gating, track restarts and rejection reasons;
//! - [`apex`]: the apex after the bounce, the interception point: its definition and
//!   the one way to find it from a state and a flight model, from sampled states, or from
//!   measured positions;
//! - [`predict`]: the apex after the first bounce with cubature uncertainty (60 Hz);
//! - [`data`], [`segment`], [`impact_fit`], [`offline`]: recorded data, bounce
//!   segmentation with arc fits, the least-squares Gamma, and predictions on files.
//!
//! Entry points for the CLI (`lbic ball ...`):
//! - [`load_trajectory`]`(path, rate_hz) -> Trajectory`, [`load_dir`], [`data::group_by_set`];
//! - [`fit_impact`]`(&[Trajectory], &FitOptions) -> FitReport` (one data set or frame), or
//!   [`impact_fit::fit_impact_per_set`] for a folder holding several sets;
//! - [`offline::predict_apex`]`(&Trajectory, until_s, &PredictOptions) -> TrajectoryPrediction`
//!   (`apex_m`, `t_apex_s` on the file's clock);
//! - "one 60 Hz prediction" = [`predict_apex`] (see `examples/bench_predict.rs`).

pub mod apex;
pub mod contact;
pub mod data;
pub mod ekf;
pub mod error;
pub mod evaluate;
pub mod flight;
pub mod impact_fit;
pub mod launch;
pub mod model;
pub mod offline;
pub mod params;
pub mod predict;
pub mod racket_sweep;
pub mod segment;
pub mod spin;
pub mod spin_online;

pub use data::{Trajectory, load_dir, load_trajectory};
pub use ekf::{Ekf, EkfParams, EkfState, UpdateOutcome};
pub use error::{BallError, ParamError};
pub use flight::BallState;
pub use impact_fit::{FitOptions, FitReport, Regularisation, fit_impact};
pub use model::{BallModel, MAX_PROPAGATION_S, PropagationError};
pub use offline::{PredictOptions, TrajectoryPrediction, observed_apex};
pub use params::{FlightParams, ImpactModel, TableGeometry};
pub use predict::{ApexPrediction, PredictParams, predict_apex};
