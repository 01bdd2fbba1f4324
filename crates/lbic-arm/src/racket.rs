//! The racket blade: its size, where it sits on the forearm, and its pose.
//!
//! The blade centre lies on the forearm axis `centre_from_elbow_m` past the elbow
//! (FACTS: 0.34-0.37 m). At q3 = 0 the blade normal is the tangential direction of
//! the DoF0 rotation, `t = (-sin q0, cos q0, 0)` (FACTS: "the forearm's local y"; the
//! direction the end effector moves for a positive q0 rate, i.e. towards the net at
//! |q0| < 90 deg); q3 rolls the normal about the forearm axis `a`:
//! `n = cos q3 t + sin q3 (a x t)`; with the forearm pointing outwards `a x t` points
//! up, so a positive q3 opens the blade face upwards.

use serde::{Deserialize, Serialize};

use crate::ArmGeometry;

/// Blade geometry (FACTS: 0.149 x 0.188 m, centre about 0.355 m past the elbow axis).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Racket {
    /// Blade width across the forearm axis, m.
    pub blade_width_m: f64,
    /// Blade height along the forearm axis, m.
    pub blade_height_m: f64,
    /// Distance of the blade centre from the elbow axis along the forearm, m.
    pub centre_from_elbow_m: f64,
}

impl Default for Racket {
    fn default() -> Self {
        Self {
            blade_width_m: 0.149,
            blade_height_m: 0.188,
            centre_from_elbow_m: 0.355,
        }
    }
}

/// Pose of the blade in the world frame: plain data of the ball-world seam, defined in
/// `lbic_core::world` (the runtime's racket sweep carries it) and re-exported here.
pub use lbic_core::world::BladePose;

impl Racket {
    /// Blade pose for the joint angles `q` (q0..q3).
    pub fn pose(&self, geom: &ArmGeometry, q: &[f64; 4]) -> BladePose {
        let (s0, c0) = q[0].sin_cos();
        let (s12, c12) = (q[1] + q[2]).sin_cos();
        let axis_s = [c0 * s12, s0 * s12, c12];
        let t_s = [-s0, c0, 0.0];
        let b_s = cross(&axis_s, &t_s);
        let (s3, c3) = q[3].sin_cos();
        let n_s = [0, 1, 2].map(|i| c3 * t_s[i] + s3 * b_s[i]);
        let elbow = geom.elbow_world(&[q[0], q[1], q[2]]);
        // The shoulder frame's axes are the world's (lib.rs): no rotation.
        BladePose {
            centre_m: [0, 1, 2].map(|i| elbow[i] + self.centre_from_elbow_m * axis_s[i]),
            normal: n_s,
            axis: axis_s,
        }
    }
}

fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::REST_Q_RAD;

    #[test]
    fn blade_frame_is_orthonormal_and_on_the_forearm() {
        let g = ArmGeometry::default();
        let r = Racket::default();
        let q = [0.3, 1.1, 0.6, 0.4];
        let p = r.pose(&g, &q);
        let dot = |a: &[f64; 3], b: &[f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        assert!((dot(&p.normal, &p.normal) - 1.0).abs() < 1e-12);
        assert!((dot(&p.axis, &p.axis) - 1.0).abs() < 1e-12);
        assert!(dot(&p.normal, &p.axis).abs() < 1e-12);
        // with the blade centre at l2 the centre is the end effector
        let r2 = Racket {
            centre_from_elbow_m: g.l2_m,
            ..r
        };
        let ee = g.fk_world(&[q[0], q[1], q[2]]);
        let c = r2.pose(&g, &q).centre_m;
        for i in 0..3 {
            assert!((c[i] - ee[i]).abs() < 1e-12);
        }
        // at q0 = 0, q3 = 0 the normal is the tangential direction +y of the world
        let p0 = r.pose(&g, &REST_Q_RAD);
        assert!((p0.normal[1] - 1.0).abs() < 1e-12);
        // a positive roll opens the face upwards
        let up = r.pose(&g, &[0.0, REST_Q_RAD[1], REST_Q_RAD[2], 0.3]).normal;
        assert!(up[2] > 0.0);
    }
}
