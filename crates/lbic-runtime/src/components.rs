//! The loop's components built once from their settings and the scene: the round's
//! configuration ([`RoundConfig`]) and the validated components ([`LoopComponents`]),
//! shared by both runners ([`crate::round`], [`crate::realtime`]) through the tasks
//! ([`crate::tasks::LoopTasks`]).

use serde::{Deserialize, Serialize};

use crate::controller::{Controller, ControllerParams};
use crate::error::ConfigError;
use crate::planning::{PlanningComponent, PlanningParams};
use crate::predictor::{BallPredictor, PredictorParams};
use crate::scene::LoopScene;
use crate::schedule::Rates;

/// Configuration of a round (`Default`: paper/FACTS values): the components' own
/// settings. The world they act in (arm, racket, table and net, flight model) is the
/// [`LoopScene`] given beside it to [`LoopComponents::new`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RoundConfig {
    /// Task rates.
    pub rates: Rates,
    /// Ball prediction.
    pub predictor: PredictorParams,
    /// Planning.
    pub planning: PlanningParams,
    /// Low-level control.
    pub controller: ControllerParams,
    /// Longest round without a plan, s (3.0).
    pub max_duration_s: f64,
}

impl Default for RoundConfig {
    fn default() -> Self {
        Self {
            rates: Rates::default(),
            predictor: PredictorParams::default(),
            planning: PlanningParams::default(),
            controller: ControllerParams::default(),
            max_duration_s: 3.0,
        }
    }
}

impl RoundConfig {
    /// Checks every part, the planner's settings for the arm of `scene`.
    pub fn validate(&self, scene: &LoopScene) -> Result<(), ConfigError> {
        scene.validate()?;
        self.rates.validate()?;
        self.predictor.validate()?;
        self.planning.validate(&scene.arm)?;
        self.controller.validate()?;
        if !(self.max_duration_s.is_finite()
            && self.max_duration_s > 0.0
            && self.max_duration_s <= 60.0)
        {
            return Err(ConfigError::Round {
                field: "max_duration_s",
                value: self.max_duration_s,
                bound: "in (0, 60] s",
            });
        }
        Ok(())
    }
}

/// The validated components of the loop in their scene (immutable; shareable between
/// rounds).
#[derive(Debug, Clone)]
pub struct LoopComponents {
    /// Configuration.
    pub config: RoundConfig,
    /// The world the components act in.
    pub scene: LoopScene,
    /// Ball prediction.
    pub predictor: BallPredictor,
    /// Planning.
    pub planning: PlanningComponent,
    /// Low-level control.
    pub controller: Controller,
}

impl LoopComponents {
    /// Validates `config` in `scene` and builds the components, each reading its part of
    /// the scene.
    pub fn new(config: RoundConfig, scene: LoopScene) -> Result<Self, ConfigError> {
        config.validate(&scene)?;
        Ok(Self {
            config,
            scene,
            predictor: BallPredictor::new(config.predictor, &scene)?,
            planning: PlanningComponent::new(config.planning, &scene)?,
            controller: Controller::new(config.controller, &scene.arm)?,
        })
    }
}
