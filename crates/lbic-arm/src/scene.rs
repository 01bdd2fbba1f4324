//! The arm's part of the scene: where the arm stands and how long its links are, its rest
//! posture, its joint ranges, the racket it holds and the roll at which DoF3 holds the
//! racket. One value of [`ArmScene`] is read by every component that needs one of these
//! (the planner, the controller, the return aim, the simulated arm, the labels and the
//! figures), so that they cannot disagree.
//!
//! `Default` is the robot of the paper as FACTS.md describes it: links 0.40 / 0.38 m,
//! shoulder at (0, 0, 1.21) m, rest (0, 0.514884, 0.513349, 0) rad, joint ranges rest
//! +-85 deg, blade 0.149 x 0.188 m centred 0.355 m past the elbow, held roll 0.05 rad.

use serde::{Deserialize, Serialize};

use crate::{ArmError, ArmGeometry, JointLimits, NUM_DOFS, REST_Q_RAD, Racket};

/// Default roll at which DoF3 holds the racket, rad (0.05): a positive roll opens the
/// blade face upwards and gives the returned ball the lift to clear the net.
pub const DEFAULT_RACKET_ROLL_RAD: f64 = 0.05;

/// Largest held racket roll, rad.
pub const MAX_RACKET_ROLL_RAD: f64 = 1.0;

/// The arm of a scene (module doc).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmScene {
    /// Link lengths and the shoulder's place in the world.
    pub geometry: ArmGeometry,
    /// Rest posture, absolute joint angles, rad.
    pub rest_q_rad: [f64; NUM_DOFS],
    /// Joint ranges, rad.
    pub joint_limits: JointLimits,
    /// The racket's blade.
    pub racket: Racket,
    /// DoF3 holds the racket at `rest_q_rad[3] + racket_roll_rad`, rad.
    pub racket_roll_rad: f64,
}

impl Default for ArmScene {
    fn default() -> Self {
        Self {
            geometry: ArmGeometry::default(),
            rest_q_rad: REST_Q_RAD,
            joint_limits: JointLimits::default(),
            racket: Racket::default(),
            racket_roll_rad: DEFAULT_RACKET_ROLL_RAD,
        }
    }
}

impl ArmScene {
    /// Checks every part: the geometry, the joint ranges, a finite rest posture inside
    /// them, a blade of positive size and a held roll within +-1 rad. The error names the
    /// field (`arm.<field>`).
    pub fn validate(&self) -> Result<(), ArmError> {
        let named = |e: ArmError| match e {
            ArmError::InvalidParameter { field, reason } => ArmError::InvalidParameter {
                field: format!("arm.{field}"),
                reason,
            },
            other => other,
        };
        self.geometry.validate().map_err(named)?;
        self.joint_limits.validate().map_err(named)?;
        for (d, &q) in self.rest_q_rad.iter().enumerate() {
            let (lo, hi) = (self.joint_limits.min_rad[d], self.joint_limits.max_rad[d]);
            if !(q.is_finite() && lo <= q && q <= hi) {
                return Err(ArmError::InvalidParameter {
                    field: format!("arm.rest_q_rad[{d}]"),
                    reason: format!(
                        "must be finite and within the joint range {lo}..{hi} rad, got {q}"
                    ),
                });
            }
        }
        for (field, v) in [
            ("arm.racket.blade_width_m", self.racket.blade_width_m),
            ("arm.racket.blade_height_m", self.racket.blade_height_m),
            (
                "arm.racket.centre_from_elbow_m",
                self.racket.centre_from_elbow_m,
            ),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ArmError::InvalidParameter {
                    field: field.into(),
                    reason: format!("must be a positive length in metres, got {v}"),
                });
            }
        }
        let roll = self.racket_roll_rad;
        if !(roll.is_finite() && roll.abs() <= MAX_RACKET_ROLL_RAD) {
            return Err(ArmError::InvalidParameter {
                field: "arm.racket_roll_rad".into(),
                reason: format!(
                    "must be finite and within +-{MAX_RACKET_ROLL_RAD} rad, got {roll}"
                ),
            });
        }
        Ok(())
    }

    /// Rest posture of DoF0-2, rad (the planner's start and end).
    pub fn rest_q3_rad(&self) -> [f64; 3] {
        [self.rest_q_rad[0], self.rest_q_rad[1], self.rest_q_rad[2]]
    }

    /// Angle at which DoF3 holds the racket, rad (`rest_q_rad[3] + racket_roll_rad`).
    pub fn held_roll_q_rad(&self) -> f64 {
        self.rest_q_rad[3] + self.racket_roll_rad
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_is_valid_and_is_the_crate_defaults() {
        let s = ArmScene::default();
        s.validate().unwrap();
        assert_eq!(s.rest_q_rad, REST_Q_RAD);
        assert_eq!(s.geometry, ArmGeometry::default());
        assert_eq!(s.held_roll_q_rad(), REST_Q_RAD[3] + DEFAULT_RACKET_ROLL_RAD);
    }

    #[test]
    fn each_bad_field_is_named() {
        type Edit = fn(&mut ArmScene);
        let bad: [(Edit, &str); 6] = [
            (|s| s.geometry.l1_m = -0.4, "arm.l1_m"),
            (|s| s.rest_q_rad[2] = f64::NAN, "arm.rest_q_rad[2]"),
            (|s| s.rest_q_rad[0] = 3.0, "arm.rest_q_rad[0]"),
            (|s| s.joint_limits.max_rad[1] = -5.0, "arm.joint_limits[1]"),
            (
                |s| s.racket.blade_height_m = 0.0,
                "arm.racket.blade_height_m",
            ),
            (|s| s.racket_roll_rad = 2.0, "arm.racket_roll_rad"),
        ];
        for (edit, field) in bad {
            let mut s = ArmScene::default();
            edit(&mut s);
            let e = s.validate().unwrap_err().to_string();
            assert!(e.contains(field), "{field}: {e}");
        }
    }

    #[test]
    fn a_partial_toml_keeps_the_other_defaults() {
        let s: ArmScene = toml::from_str("racket_roll_rad = 0.1\n[geometry]\nl1_m = 0.41\nl2_m = 0.38\nshoulder_in_world_m = [0.0, 0.0, 1.2]\n").unwrap();
        assert_eq!(s.racket_roll_rad, 0.1);
        assert_eq!(s.geometry.l1_m, 0.41);
        assert_eq!(s.rest_q_rad, REST_Q_RAD);
        assert!(toml::from_str::<ArmScene>("rest = 1").is_err());
    }
}
