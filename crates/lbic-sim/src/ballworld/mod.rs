//! The simulated ball world: flight truth with contacts, the launcher and the
//! vision system, and the online loop's ball world over them ([`ContactBallWorld`], the
//! ball-world seam of `lbic_core::world` with the racket in the loop), all seeded (streams "launcher", "truth", "vision" of one master
//! seed via [`lbic_core::rng_for`]).

pub mod contact_world;
pub mod launcher;
pub mod setting;
pub mod truth;
pub mod vision;

pub use contact_world::ContactBallWorld;
pub use launcher::LauncherParams;
pub use setting::LauncherSetting;
pub use truth::{TruthParams, TruthTrajectory, simulate_truth};
pub use vision::{VisionParams, VisionSample, observe};

use lbic_ball::contact::RacketMotion;
use lbic_ball::{BallState, ParamError};
use serde::{Deserialize, Serialize};

/// Configuration of one simulated ball.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BallWorldParams {
    /// Launcher.
    pub launcher: LauncherParams,
    /// True physics.
    pub truth: TruthParams,
    /// Vision.
    pub vision: VisionParams,
}

impl BallWorldParams {
    /// Validates every part.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.launcher.validate()?;
        self.truth.validate()?;
        self.vision.validate()
    }
}

/// One simulated ball: its launch state, the true flight and what the cameras saw.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulatedBall {
    /// Launch state at t = 0.
    pub launch: BallState,
    /// True flight.
    pub truth: TruthTrajectory,
    /// Vision samples (capture-time stamps).
    pub measurements: Vec<VisionSample>,
}

/// Simulates ball number `ball_index` under `master_seed` (deterministic:
/// the streams are `ball{i}/launcher`, `ball{i}/truth`, `ball{i}/vision`).
pub fn simulate_ball(
    params: &BallWorldParams,
    master_seed: u64,
    ball_index: u64,
    racket: Option<&dyn RacketMotion>,
) -> Result<SimulatedBall, ParamError> {
    params.validate()?;
    let mut r_l = lbic_core::rng_for(master_seed, &format!("ball{ball_index}/launcher"));
    let mut r_t = lbic_core::rng_for(master_seed, &format!("ball{ball_index}/truth"));
    let mut r_v = lbic_core::rng_for(master_seed, &format!("ball{ball_index}/vision"));
    let launch = params.launcher.sample(&mut r_l);
    let truth = simulate_truth(&launch, &params.truth, racket, &mut r_t)?;
    let measurements = observe(&truth, &params.vision, f64::INFINITY, &mut r_v)?;
    Ok(SimulatedBall {
        launch,
        truth,
        measurements,
    })
}

#[cfg(test)]
mod tests;
