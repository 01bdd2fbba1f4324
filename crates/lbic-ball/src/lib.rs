//! Ball flight and contact models, the ball EKF, the impact-model fit and
//! interception-point prediction (the paper's Sect. 3.1 and 3.4).

pub mod contact;
pub mod error;
pub mod flight;
pub mod params;

pub use error::{BallError, ParamError};
pub use flight::BallState;
pub use params::{FlightParams, ImpactModel, TableGeometry};
pub mod model;
pub use model::BallModel;
pub mod ekf;
pub use ekf::{Ekf, EkfParams, EkfState, UpdateOutcome};
pub mod predict;
pub use predict::{ApexPrediction, PredictParams, predict_apex};
pub mod data;
pub use data::{Trajectory, load_dir, load_trajectory};
pub mod impact_fit;
pub mod segment;
pub use impact_fit::{FitOptions, FitReport, Regularisation, fit_impact};
pub mod offline;
pub use offline::{
    PredictOptions, TrajectoryPrediction, observed_apex, predict_apex as predict_apex_on_trajectory,
};
