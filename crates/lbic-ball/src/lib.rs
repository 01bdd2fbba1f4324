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
