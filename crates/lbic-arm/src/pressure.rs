//! Muscle pressure limits and the pressure-difference mapping.
//!
//! Each DoF has an agonist and an antagonist muscle. The control input is the
//! pressure difference `u` (robot pressure units):
//!
//! `p_ago = anchor_ago + u`, `p_ant = anchor_ant - u`.
//!
//! Both muscles must stay within their own limits, so the admissible range of `u` is
//! `[max(ago_min - anchor_ago, anchor_ant - ant_max, u_min), min(ago_max - anchor_ago, anchor_ant - ant_min, u_max)]`.
//! (The authors' code only checked the agonist; for DoF1 the antagonist shrinks the
//! range from -7200..4300 to -6700..1800.)

use serde::{Deserialize, Serialize};

use crate::{ArmError, NUM_DOFS};

/// Anchors and limits of all muscles, pressure units (defaults: FACTS.md, the newer robot).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PressureLimits {
    /// Agonist pressure at rest, per DoF.
    pub anchor_ago: [f64; NUM_DOFS],
    /// Antagonist pressure at rest, per DoF.
    pub anchor_ant: [f64; NUM_DOFS],
    /// Smallest agonist pressure, per DoF.
    pub ago_min: [f64; NUM_DOFS],
    /// Largest agonist pressure, per DoF.
    pub ago_max: [f64; NUM_DOFS],
    /// Smallest antagonist pressure, per DoF.
    pub ant_min: [f64; NUM_DOFS],
    /// Largest antagonist pressure, per DoF.
    pub ant_max: [f64; NUM_DOFS],
    /// Lower limit on the pressure difference used by the ILC, per DoF.
    pub u_min: [f64; NUM_DOFS],
    /// Upper limit on the pressure difference used by the ILC, per DoF.
    pub u_max: [f64; NUM_DOFS],
}

impl Default for PressureLimits {
    fn default() -> Self {
        Self {
            anchor_ago: [17500.0, 20700.0, 16000.0, 15000.0],
            anchor_ant: [17500.0, 16300.0, 16000.0, 15000.0],
            ago_min: [13000.0, 13500.0, 10000.0, 8000.0],
            ago_max: [22000.0, 25000.0, 22000.0, 22000.0],
            ant_min: [13000.0, 14500.0, 10000.0, 8000.0],
            ant_max: [22000.0, 23000.0, 22000.0, 22000.0],
            u_min: [-4500.0, -7200.0, -6000.0, -7000.0],
            u_max: [4500.0, 4300.0, 6000.0, 7000.0],
        }
    }
}

impl PressureLimits {
    /// Checks finiteness, ordered limits, anchors inside the limits and a non-empty `u` range.
    pub fn validate(&self) -> Result<(), ArmError> {
        let bad = |field: String, reason: String| Err(ArmError::InvalidParameter { field, reason });
        for d in 0..NUM_DOFS {
            let vals = [
                self.anchor_ago[d],
                self.anchor_ant[d],
                self.ago_min[d],
                self.ago_max[d],
                self.ant_min[d],
                self.ant_max[d],
                self.u_min[d],
                self.u_max[d],
            ];
            if vals.iter().any(|v| !v.is_finite()) {
                return bad(
                    format!("pressure limits of DoF{d}"),
                    "must be finite".into(),
                );
            }
            if !(self.ago_min[d] <= self.anchor_ago[d] && self.anchor_ago[d] <= self.ago_max[d]) {
                return bad(
                    format!("anchor_ago[{d}]"),
                    format!(
                        "{} outside agonist limits {}..{}",
                        self.anchor_ago[d], self.ago_min[d], self.ago_max[d]
                    ),
                );
            }
            if !(self.ant_min[d] <= self.anchor_ant[d] && self.anchor_ant[d] <= self.ant_max[d]) {
                return bad(
                    format!("anchor_ant[{d}]"),
                    format!(
                        "{} outside antagonist limits {}..{}",
                        self.anchor_ant[d], self.ant_min[d], self.ant_max[d]
                    ),
                );
            }
            let (lo, hi) = self.u_range(d);
            if !(lo <= 0.0 && 0.0 <= hi) {
                return bad(
                    format!("u_min[{d}]/u_max[{d}]"),
                    format!("admissible pressure difference {lo}..{hi} does not contain 0 (rest)"),
                );
            }
        }
        Ok(())
    }

    /// Admissible pressure-difference range `(lo, hi)` of one DoF (both muscles and the u limits).
    pub fn u_range(&self, dof: usize) -> (f64, f64) {
        let lo = (self.ago_min[dof] - self.anchor_ago[dof])
            .max(self.anchor_ant[dof] - self.ant_max[dof])
            .max(self.u_min[dof]);
        let hi = (self.ago_max[dof] - self.anchor_ago[dof])
            .min(self.anchor_ant[dof] - self.ant_min[dof])
            .min(self.u_max[dof]);
        (lo, hi)
    }

    /// Admissible ranges of all DoFs as `(lo, hi)` arrays.
    pub fn u_ranges(&self) -> ([f64; NUM_DOFS], [f64; NUM_DOFS]) {
        let mut lo = [0.0; NUM_DOFS];
        let mut hi = [0.0; NUM_DOFS];
        for d in 0..NUM_DOFS {
            (lo[d], hi[d]) = self.u_range(d);
        }
        (lo, hi)
    }

    /// Clips `u` into the admissible ranges; returns the clipped command and which DoFs were clipped.
    /// A NaN component maps to 0 (rest) and counts as clipped; callers that must refuse NaN
    /// (the plant seam) check finiteness first.
    pub fn clip(&self, u: &[f64; NUM_DOFS]) -> ([f64; NUM_DOFS], [bool; NUM_DOFS]) {
        let mut out = [0.0; NUM_DOFS];
        let mut clipped = [false; NUM_DOFS];
        for d in 0..NUM_DOFS {
            let (lo, hi) = self.u_range(d);
            let v = u[d];
            out[d] = if v.is_nan() { 0.0 } else { v.clamp(lo, hi) };
            clipped[d] = v.is_nan() || out[d] != v;
        }
        (out, clipped)
    }

    /// Muscle pressures `[p_ago, p_ant]` per DoF of a command, after clipping it into range.
    pub fn muscle_pressures(&self, u: &[f64; NUM_DOFS]) -> [[f64; 2]; NUM_DOFS] {
        let (u, _) = self.clip(u);
        let mut p = [[0.0; 2]; NUM_DOFS];
        for d in 0..NUM_DOFS {
            p[d] = [self.anchor_ago[d] + u[d], self.anchor_ant[d] - u[d]];
        }
        p
    }

    /// The newer robot's map from pressure units to bar: `bar = 0.0002 p - 1.7888`.
    pub fn pressure_to_bar(p: f64) -> f64 {
        0.0002 * p - 1.7888
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

    #[test]
    fn ranges_enforce_both_muscles() {
        let p = PressureLimits::default();
        assert_eq!(p.u_range(0), (-4500.0, 4500.0));
        assert_eq!(p.u_range(1), (-6700.0, 1800.0));
        assert_eq!(p.u_range(2), (-6000.0, 6000.0));
        assert_eq!(p.u_range(3), (-7000.0, 7000.0));
        assert!(p.validate().is_ok());
        assert!((PressureLimits::pressure_to_bar(15000.0) - 1.2112).abs() < 1e-9);
    }

    #[test]
    fn any_command_keeps_both_muscles_in_limits() {
        let p = PressureLimits::default();
        let cfg = Config {
            cases: 5000,
            failure_persistence: None,
            ..Config::default()
        };
        let mut runner =
            TestRunner::new_with_rng(cfg, TestRng::from_seed(RngAlgorithm::ChaCha, &[3; 32]));
        let any = prop_oneof![
            -1e6f64..1e6,
            Just(f64::NAN),
            Just(f64::INFINITY),
            Just(f64::NEG_INFINITY)
        ];
        runner
            .run(&[any.clone(), any.clone(), any.clone(), any], |u| {
                let pr = p.muscle_pressures(&u);
                for d in 0..NUM_DOFS {
                    prop_assert!(pr[d][0] >= p.ago_min[d] && pr[d][0] <= p.ago_max[d]);
                    prop_assert!(pr[d][1] >= p.ant_min[d] && pr[d][1] <= p.ant_max[d]);
                }
                let (c, flags) = p.clip(&u);
                for d in 0..NUM_DOFS {
                    let (lo, hi) = p.u_range(d);
                    prop_assert!(c[d] >= lo && c[d] <= hi);
                    prop_assert_eq!(flags[d], !(u[d] >= lo && u[d] <= hi));
                }
                Ok(())
            })
            .unwrap();
    }

    #[test]
    fn bad_anchor_is_named() {
        let mut p = PressureLimits::default();
        p.anchor_ant[2] = 30000.0;
        let e = p.validate().unwrap_err().to_string();
        assert!(e.contains("anchor_ant[2]"), "{e}");
    }
}
