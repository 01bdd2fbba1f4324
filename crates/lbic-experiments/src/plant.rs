//! The plant factory: which arm a stage runs on, built from the master seed.
//!
//! Every stage that moves the arm (system identification, ILC, evaluation, interception)
//! builds its plants here, so that a seed names the same plant everywhere: the physical
//! PAM simulator seeds its noise with `derive_seed(seed, "sim-arm")`, the
//! transfer-function plants of sets A and B their output noise with
//! `derive_seed(seed, "tf-plant-noise")`.

use anyhow::{Result, bail};
use lbic_control::{TfPlant, TfPlantConfig};
use lbic_core::Plant;
use serde::{Deserialize, Serialize};

/// Which plant a stage runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum PlantKind {
    /// The physical PAM arm simulator (the default plant).
    Sim,
    /// The transfer-function plant made of the paper's identified set A, with output noise.
    #[cfg_attr(feature = "clap", value(name = "setA"))]
    SetA,
    /// The transfer-function plant made of the older set B.
    #[cfg_attr(feature = "clap", value(name = "setB"))]
    SetB,
}

impl PlantKind {
    /// The name used on the command line and in data-set manifests (`sim`, `setA`, `setB`).
    pub fn cli_name(self) -> &'static str {
        match self {
            PlantKind::Sim => "sim",
            PlantKind::SetA => "setA",
            PlantKind::SetB => "setB",
        }
    }

    /// Parses a plant name as written by a manifest (`sim`, `seta`, `setb`, any case).
    pub fn from_name(name: &str) -> Result<Self> {
        Ok(match name.to_ascii_lowercase().as_str() {
            "sim" => PlantKind::Sim,
            "seta" => PlantKind::SetA,
            "setb" => PlantKind::SetB,
            other => bail!("plant `{other}` unknown (sim, setA, setB)"),
        })
    }
}

/// The physical PAM arm simulator with its calibrated defaults, seeded from the master seed.
pub fn sim_plant(seed: u64) -> Result<Box<dyn Plant + Send>> {
    sim_plant_in(seed, &lbic_arm::ArmScene::default())
}

/// [`sim_plant`] for the arm of a scene: its rest posture and joint ranges
/// ([`crate::Scene::arm_sim`]).
pub fn sim_plant_in(seed: u64, arm: &lbic_arm::ArmScene) -> Result<Box<dyn Plant + Send>> {
    let cfg = lbic_sim::arm::ArmSimConfig {
        rest_q_rad: arm.rest_q_rad,
        joint_limits: arm.joint_limits,
        seed: lbic_core::derive_seed(seed, "sim-arm"),
        ..lbic_sim::arm::ArmSimConfig::default()
    };
    Ok(Box::new(lbic_sim::arm::ArmSim::new(cfg)?))
}

/// Builds the plant of `kind` with the master seed (pressure limits of both muscles from
/// the robot description, rest posture `lbic_arm::REST_Q_RAD`).
pub fn make_plant(kind: PlantKind, seed: u64) -> Result<Box<dyn Plant + Send>> {
    make_plant_in(kind, seed, &lbic_arm::ArmScene::default())
}

/// [`make_plant`] for the arm of a scene (its rest posture; the simulator's joint ranges).
pub fn make_plant_in(
    kind: PlantKind,
    seed: u64,
    arm: &lbic_arm::ArmScene,
) -> Result<Box<dyn Plant + Send>> {
    let (lo, hi) = lbic_arm::PressureLimits::default().u_ranges();
    let cfg = TfPlantConfig {
        rest_q_rad: arm.rest_q_rad,
        u_min: lo,
        u_max: hi,
        seed: lbic_core::derive_seed(seed, "tf-plant-noise"),
        ..TfPlantConfig::default()
    };
    Ok(match kind {
        PlantKind::SetA => Box::new(TfPlant::set_a(cfg)?),
        PlantKind::SetB => Box::new(TfPlant::set_b(cfg)?),
        PlantKind::Sim => sim_plant_in(seed, arm)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_plants_are_seeded() {
        for k in [PlantKind::Sim, PlantKind::SetA, PlantKind::SetB] {
            assert_eq!(PlantKind::from_name(k.cli_name()).ok(), Some(k));
        }
        assert!(PlantKind::from_name("robot").is_err());
        // Same seed, same noisy plant; another seed, another one.
        let run = |seed| -> Vec<[f64; 4]> {
            let mut p = make_plant(PlantKind::SetA, seed).unwrap();
            p.reset().unwrap();
            (0..20)
                .map(|_| p.step(&[200.0, 0.0, 0.0, 0.0]).unwrap().q_rad)
                .collect()
        };
        assert_eq!(run(3), run(3));
        assert_ne!(run(3), run(4));
    }
}
