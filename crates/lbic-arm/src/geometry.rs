//! Link lengths, placement of the shoulder in the world, and the kinematics of
//! DoF0-2 (DoF3 rolls the racket about the forearm and does not move the end effector).

use serde::{Deserialize, Serialize};

use crate::ArmError;

/// Below this `|sin q2|` the planar Jacobian is treated as singular.
const SINGULAR_SIN_Q2: f64 = 1e-9;

/// Geometry of the arm: link lengths and the shoulder's position in the world.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmGeometry {
    /// Upper arm, shoulder axis to elbow axis, m (FACTS: 0.40).
    pub l1_m: f64,
    /// Elbow axis to the end effector (racket centre), m (FACTS: 0.38).
    pub l2_m: f64,
    /// Shoulder (intersection of the DoF0 and DoF1 axes) in the world frame, m.
    pub shoulder_in_world_m: [f64; 3],
}

impl Default for ArmGeometry {
    fn default() -> Self {
        Self {
            l1_m: 0.40,
            l2_m: 0.38,
            shoulder_in_world_m: [0.0, 0.0, 1.21],
        }
    }
}

impl ArmGeometry {
    /// Checks that both links are positive and finite and the shoulder is finite.
    pub fn validate(&self) -> Result<(), ArmError> {
        for (field, v) in [("l1_m", self.l1_m), ("l2_m", self.l2_m)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ArmError::InvalidParameter {
                    field: field.into(),
                    reason: format!("must be a positive length in metres, got {v}"),
                });
            }
        }
        if self.shoulder_in_world_m.iter().any(|v| !v.is_finite()) {
            return Err(ArmError::InvalidParameter {
                field: "shoulder_in_world_m".into(),
                reason: format!("must be finite, got {:?}", self.shoulder_in_world_m),
            });
        }
        Ok(())
    }

    /// Largest distance of the end effector from the shoulder, `l1 + l2`, m.
    pub fn reach_m(&self) -> f64 {
        self.l1_m + self.l2_m
    }

    /// Maps a point from the shoulder frame S to the world frame W (parallel axes):
    /// `p_W = o + p_S`.
    pub fn world_from_shoulder(&self, p_s: &[f64; 3]) -> [f64; 3] {
        let o = self.shoulder_in_world_m;
        [o[0] + p_s[0], o[1] + p_s[1], o[2] + p_s[2]]
    }

    /// Maps a point from the world frame W to the shoulder frame S (inverse of
    /// [`Self::world_from_shoulder`]).
    pub fn shoulder_from_world(&self, p_w: &[f64; 3]) -> [f64; 3] {
        let o = self.shoulder_in_world_m;
        [p_w[0] - o[0], p_w[1] - o[1], p_w[2] - o[2]]
    }

    /// Planar forward kinematics: `(eta, xi) = (l1 sin q1 + l2 sin(q1+q2), l1 cos q1 + l2 cos(q1+q2))`,
    /// the end effector's distance from the vertical shoulder axis and its height above the shoulder, m.
    pub fn planar_fk(&self, q1: f64, q2: f64) -> [f64; 2] {
        let q12 = q1 + q2;
        [
            self.l1_m * q1.sin() + self.l2_m * q12.sin(),
            self.l1_m * q1.cos() + self.l2_m * q12.cos(),
        ]
    }

    /// Forward kinematics of the end effector in the shoulder frame, m:
    /// `p_S = (cos q0 r, sin q0 r, xi)` with `(r, xi)` = [`Self::planar_fk`].
    pub fn fk_shoulder(&self, q: &[f64; 3]) -> [f64; 3] {
        let [r, xi] = self.planar_fk(q[1], q[2]);
        [q[0].cos() * r, q[0].sin() * r, xi]
    }

    /// Forward kinematics of the end effector in the world frame, m.
    pub fn fk_world(&self, q: &[f64; 3]) -> [f64; 3] {
        self.world_from_shoulder(&self.fk_shoulder(q))
    }

    /// Position of the elbow axis in the world frame, m.
    pub fn elbow_world(&self, q: &[f64; 3]) -> [f64; 3] {
        let r = self.l1_m * q[1].sin();
        let z = self.l1_m * q[1].cos();
        self.world_from_shoulder(&[q[0].cos() * r, q[0].sin() * r, z])
    }

    /// Planar inverse kinematics on the branch `q2 >= 0`: from `(eta, xi)` to `(q1, q2)`.
    ///
    /// `cos q2 = (d^2 - l1^2 - l2^2) / (2 l1 l2)`, `q2 = acos(.)`,
    /// `q1 = atan2(eta, xi) - atan2(l2 sin q2, l1 + l2 cos q2)`, with `d^2 = eta^2 + xi^2`.
    pub fn planar_ik(&self, eta: f64, xi: f64) -> Result<[f64; 2], ArmError> {
        let (l1, l2) = (self.l1_m, self.l2_m);
        let d = eta.hypot(xi);
        self.check_reach(d)?;
        let c2 = ((d * d - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)).clamp(-1.0, 1.0);
        let q2 = c2.acos();
        let q1 = eta.atan2(xi) - (l2 * q2.sin()).atan2(l1 + l2 * c2);
        Ok([q1, q2])
    }

    /// Inverse kinematics of the end effector from a world point, elbow branch `q2 >= 0`,
    /// radius `r >= 0`. Fails when the point is out of reach or on the vertical shoulder axis.
    pub fn ik_world(&self, p_w: &[f64; 3]) -> Result<[f64; 3], ArmError> {
        let p = self.shoulder_from_world(p_w);
        let r = p[0].hypot(p[1]);
        if r < 1e-12 {
            return Err(ArmError::Singular(format!(
                "point {p_w:?} lies on the vertical shoulder axis (q0 undefined)"
            )));
        }
        let q0 = p[1].atan2(p[0]);
        let [q1, q2] = self.planar_ik(r, p[2])?;
        Ok([q0, q1, q2])
    }

    /// Planar Jacobian `d(eta, xi) / d(q1, q2)`:
    /// `[[l1 c1 + l2 c12, l2 c12], [-l1 s1 - l2 s12, -l2 s12]]`; its determinant is `-l1 l2 sin q2`.
    pub fn jacobian_planar(&self, q1: f64, q2: f64) -> [[f64; 2]; 2] {
        let (l1, l2) = (self.l1_m, self.l2_m);
        let (s1, c1) = q1.sin_cos();
        let (s12, c12) = (q1 + q2).sin_cos();
        [
            [l1 * c1 + l2 * c12, l2 * c12],
            [-l1 * s1 - l2 * s12, -l2 * s12],
        ]
    }

    /// Time derivative of the planar Jacobian for joint rates `(dq1, dq2)`.
    pub fn jacobian_planar_dot(&self, q1: f64, q2: f64, dq1: f64, dq2: f64) -> [[f64; 2]; 2] {
        let (l1, l2) = (self.l1_m, self.l2_m);
        let (s1, c1) = q1.sin_cos();
        let (s12, c12) = (q1 + q2).sin_cos();
        let dq12 = dq1 + dq2;
        [
            [-l1 * s1 * dq1 - l2 * s12 * dq12, -l2 * s12 * dq12],
            [-l1 * c1 * dq1 - l2 * c12 * dq12, -l2 * c12 * dq12],
        ]
    }

    /// Checks that a distance `d` from the shoulder lies in the annulus of reach
    /// `|l1 - l2| <= d <= l1 + l2`; the error says by how much it does not.
    pub(crate) fn check_reach(&self, d: f64) -> Result<(), ArmError> {
        let (min_m, max_m) = ((self.l1_m - self.l2_m).abs(), self.l1_m + self.l2_m);
        if d.is_finite() && d <= max_m && d >= min_m {
            return Ok(());
        }
        let excess_m = if d > max_m { d - max_m } else { min_m - d };
        Err(ArmError::Unreachable {
            distance_m: d,
            min_m,
            max_m,
            excess_m,
        })
    }

    /// Returns an error if the planar Jacobian is singular at `q2` (`|sin q2| < 1e-9`).
    pub(crate) fn check_regular(&self, q2: f64) -> Result<(), ArmError> {
        if q2.sin().abs() < SINGULAR_SIN_Q2 {
            Err(ArmError::Singular(format!(
                "elbow angle q2 = {q2:.3e} rad: arm stretched or folded, Jacobian not invertible"
            )))
        } else {
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::REST_Q_RAD;
    use proptest::prelude::*;
    use proptest::test_runner::TestRunner;

    fn runner(cases: u32) -> TestRunner {
        lbic_core::testing::seeded_runner(cases, 7)
    }

    #[test]
    fn rest_posture_matches_facts() {
        let g = ArmGeometry::default();
        let [r, xi] = g.planar_fk(REST_Q_RAD[1], REST_Q_RAD[2]);
        assert!((r - 0.5224).abs() < 1e-4, "radius {r}");
        assert!((xi - 0.5443).abs() < 1e-4, "height {xi}");
        // q0 = 0 points along +x of the world.
        let p = g.fk_world(&[0.0, REST_Q_RAD[1], REST_Q_RAD[2]]);
        assert!(p[1].abs() < 1e-12 && (p[0] - r).abs() < 1e-12);
        assert!((p[2] - (1.21 + xi)).abs() < 1e-12);
        // positive q0 turns towards +y (the net).
        let p = g.fk_world(&[0.3, REST_Q_RAD[1], REST_Q_RAD[2]]);
        assert!(p[1] > 0.0);
    }

    #[test]
    fn frames_are_inverse() {
        let g = ArmGeometry::default();
        let p = [0.3, -1.2, 2.5];
        let back = g.world_from_shoulder(&g.shoulder_from_world(&p));
        for i in 0..3 {
            assert!((back[i] - p[i]).abs() < 1e-15);
        }
    }

    #[test]
    fn fk_ik_round_trip_over_workspace() {
        let g = ArmGeometry::default();
        runner(2000)
            .run(
                &(-3.0f64..3.0, 0.05f64..3.0, 0.02f64..3.1),
                |(q0, q1, q2)| {
                    let q = [q0, q1, q2];
                    // keep r clearly positive so q0 is defined
                    let [r, _] = g.planar_fk(q1, q2);
                    prop_assume!(r > 1e-3);
                    let p = g.fk_world(&q);
                    let qi = g
                        .ik_world(&p)
                        .map_err(|e| TestCaseError::fail(e.to_string()))?;
                    let pi = g.fk_world(&qi);
                    for i in 0..3 {
                        prop_assert!((pi[i] - p[i]).abs() < 1e-10, "position {:?} vs {:?}", pi, p);
                        prop_assert!((qi[i] - q[i]).abs() < 1e-7, "angles {:?} vs {:?}", qi, q);
                    }
                    Ok(())
                },
            )
            .unwrap();
    }

    #[test]
    fn unreachable_says_by_how_much() {
        let g = ArmGeometry::default();
        let e = g.ik_world(&[0.0, 1.0, 1.21]).unwrap_err();
        match e {
            ArmError::Unreachable { excess_m, .. } => assert!((excess_m - 0.22).abs() < 1e-12),
            other => panic!("unexpected {other:?}"),
        }
        assert!(matches!(
            g.ik_world(&[0.0, 0.0, 1.8]),
            Err(ArmError::Singular(_))
        ));
        assert!(g.ik_world(&[0.0, 0.005, 1.21]).is_err());
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let g = ArmGeometry::default();
        let (q1, q2, h) = (0.7, 0.9, 1e-6);
        let j = g.jacobian_planar(q1, q2);
        let f = |a: f64, b: f64| g.planar_fk(a, b);
        for k in 0..2 {
            let d1 = (f(q1 + h, q2)[k] - f(q1 - h, q2)[k]) / (2.0 * h);
            let d2 = (f(q1, q2 + h)[k] - f(q1, q2 - h)[k]) / (2.0 * h);
            assert!((j[k][0] - d1).abs() < 1e-8 && (j[k][1] - d2).abs() < 1e-8);
        }
        let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
        assert!((det + g.l1_m * g.l2_m * q2.sin()).abs() < 1e-12);
    }

    #[test]
    fn validate_names_field() {
        let g = ArmGeometry {
            l2_m: -1.0,
            ..ArmGeometry::default()
        };
        assert!(g.validate().unwrap_err().to_string().contains("l2_m"));
        assert!(ArmGeometry::default().validate().is_ok());
    }
}
