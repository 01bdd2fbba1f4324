//! Joint ranges.
//!
//! FACTS.md gives the robot's joint ranges as "about +-85 deg"; with q1, q2
//! measured from the upright arm, the 43 interception targets reach q1 = 99 deg,
//! so we read the +-85 deg as a range about the rest posture, which contains every
//! target (q0 -33..30, q1 58..99, q2 4.5..92 deg) and the follow-through
//! (q0 -71..61 deg). The ranges are configuration.

use serde::{Deserialize, Serialize};

use crate::{ArmError, NUM_DOFS, REST_Q_RAD};

/// Half-width of the default joint ranges about the rest posture, rad (85 deg).
pub const DEFAULT_HALF_RANGE_RAD: f64 = 85.0 * std::f64::consts::PI / 180.0;

/// Lower and upper bound of every joint angle, rad (absolute angles).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointLimits {
    /// Lower bounds per DoF, rad.
    pub min_rad: [f64; NUM_DOFS],
    /// Upper bounds per DoF, rad.
    pub max_rad: [f64; NUM_DOFS],
}

impl Default for JointLimits {
    fn default() -> Self {
        Self {
            min_rad: REST_Q_RAD.map(|r| r - DEFAULT_HALF_RANGE_RAD),
            max_rad: REST_Q_RAD.map(|r| r + DEFAULT_HALF_RANGE_RAD),
        }
    }
}

impl JointLimits {
    /// Checks that every range is finite and non-empty.
    pub fn validate(&self) -> Result<(), ArmError> {
        for d in 0..NUM_DOFS {
            let (lo, hi) = (self.min_rad[d], self.max_rad[d]);
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(ArmError::InvalidParameter {
                    field: format!("joint_limits[{d}]"),
                    reason: format!("needs finite min < max, got {lo}..{hi} rad"),
                });
            }
        }
        Ok(())
    }

    /// Checks one joint angle against its range; the error says by how much it is exceeded.
    pub fn check(&self, dof: usize, q_rad: f64) -> Result<(), ArmError> {
        let (lo, hi) = (self.min_rad[dof], self.max_rad[dof]);
        if q_rad.is_nan() {
            return Err(ArmError::InvalidParameter {
                field: format!("q{dof}"),
                reason: "angle is NaN".into(),
            });
        }
        if q_rad < lo {
            Err(ArmError::JointLimit {
                dof,
                value_rad: q_rad,
                bound_rad: lo,
                excess_rad: lo - q_rad,
            })
        } else if q_rad > hi {
            Err(ArmError::JointLimit {
                dof,
                value_rad: q_rad,
                bound_rad: hi,
                excess_rad: q_rad - hi,
            })
        } else {
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_contain_the_paper_targets() {
        let l = JointLimits::default();
        let deg = std::f64::consts::PI / 180.0;
        for (dof, v) in [
            (0, -71.0),
            (0, 61.0),
            (1, 58.0),
            (1, 99.0),
            (2, 4.5),
            (2, 92.0),
        ] {
            assert!(l.check(dof, v * deg).is_ok(), "DoF{dof} {v} deg");
        }
        match l.check(1, 120.0 * deg) {
            Err(ArmError::JointLimit {
                dof: 1, excess_rad, ..
            }) => {
                let expect = 120.0 * deg - (REST_Q_RAD[1] + DEFAULT_HALF_RANGE_RAD);
                assert!((excess_rad - expect).abs() < 1e-12);
            }
            other => panic!("unexpected {other:?}"),
        }
        assert!(l.validate().is_ok());
    }
}
