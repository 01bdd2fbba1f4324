//! What the loop knows of the world: the arm (geometry, rest posture, joint ranges, racket
//! and its held roll), the table with its net, and the flight model of the ball. One
//! [`LoopScene`] is given to [`crate::LoopComponents::new`], and every component reads its
//! part of the world from it: the planner its arm, the return aim the racket, table, net
//! and flight, the controller the rest posture and held roll, the predictor the table and
//! flight of its motion model, the physics task the racket, the round's outcome the net.
//! Nothing in the components' own parameters repeats these values, so they cannot
//! disagree.
//!
//! The front ends build it from the scene file (`lbic_experiments::scene::Scene`, which
//! adds the launcher).

use lbic_arm::ArmScene;
use lbic_ball::{FlightParams, ParamError, TableGeometry};

use crate::error::ConfigError;

/// The world of the loop (module doc). `Default`: the paper's robot, the ITTF table of the
/// project's world frame and the authors' flight model (FACTS.md).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LoopScene {
    /// The arm and its racket.
    pub arm: ArmScene,
    /// The table and its net (the net lies in the plane `y = table.center_xy_m[1]`).
    pub table: TableGeometry,
    /// The ball's flight model used by the predictor, the planner and the return aim
    /// (the authors' filter: kd = 0.1062 1/m, g = 9.802 m/s^2).
    pub flight: FlightParams,
}

impl LoopScene {
    /// Checks the arm, the table and the flight model; the error names the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.arm.validate()?;
        let scene = |e: ParamError| ConfigError::Scene(e);
        self.table.validate().map_err(scene)?;
        self.flight.validate().map_err(scene)?;
        if !self.table.bounded {
            return Err(ConfigError::Scene(ParamError {
                field: "table.bounded",
                value: 0.0,
                bound: "true (the loop judges returns on the table's far half)",
            }));
        }
        Ok(())
    }

    /// y of the net's plane, m: a return must first touch the table beyond it.
    pub fn net_y_m(&self) -> f64 {
        self.table.center_xy_m[1]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_is_valid_and_bad_parts_are_named() {
        LoopScene::default().validate().unwrap();
        assert_eq!(LoopScene::default().net_y_m(), 1.57);
        let mut s = LoopScene::default();
        s.flight.g_mps2 = f64::NAN;
        assert!(
            s.validate()
                .unwrap_err()
                .to_string()
                .contains("flight.g_mps2")
        );
        let mut s = LoopScene::default();
        s.arm.racket_roll_rad = 5.0;
        assert!(
            s.validate()
                .unwrap_err()
                .to_string()
                .contains("arm.racket_roll_rad")
        );
        let s = LoopScene {
            table: TableGeometry::plane(0.8),
            ..LoopScene::default()
        };
        assert!(
            s.validate()
                .unwrap_err()
                .to_string()
                .contains("table.bounded")
        );
    }
}
