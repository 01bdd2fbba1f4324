//! Shared by the examples: a plant that stays at rest (the driver's command path and its
//! timing do not depend on the arm).

use lbic_core::{NUM_DOFS, Observation, Plant, PlantError, PlantStats};

/// The emulated arm: always at rest, every command accepted.
pub struct Still;

impl Plant for Still {
    fn reset(&mut self) -> Result<Observation, PlantError> {
        Ok(Self::obs())
    }
    fn step(&mut self, _u: &[f64; NUM_DOFS]) -> Result<Observation, PlantError> {
        Ok(Self::obs())
    }
    fn rest_q_rad(&self) -> [f64; NUM_DOFS] {
        lbic_arm::REST_Q_RAD
    }
    fn stats(&self) -> PlantStats {
        PlantStats::default()
    }
    fn name(&self) -> String {
        "still".into()
    }
}

impl Still {
    fn obs() -> Observation {
        Observation {
            t_ns: 0,
            q_rad: lbic_arm::REST_Q_RAD,
            dq_radps: None,
            pressures: None,
        }
    }
}
