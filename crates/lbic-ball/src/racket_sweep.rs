//! The ball-world seam's racket sweep ([`lbic_core::world::RacketSweep`]: the blade's
//! poses at both ends of one physics step) as a [`RacketMotion`] of the contact model.

use lbic_core::time::ns_to_s;
use lbic_core::world::RacketSweep;
use nalgebra::Vector3;

use crate::contact::{RacketMotion, RacketPose};

impl RacketMotion for RacketSweep {
    /// Linear interpolation of the centre, normal and axis (renormalised) over the step;
    /// the blade velocity is the centre's mean velocity over the step.
    fn pose_at(&self, t_s: f64) -> Option<RacketPose> {
        let (t0, t1) = (ns_to_s(self.t0_ns), ns_to_s(self.t1_ns));
        let span = t1 - t0;
        let a = if span > 0.0 {
            ((t_s - t0) / span).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let v3 = |x: [f64; 3]| Vector3::new(x[0], x[1], x[2]);
        let lerp = |p: [f64; 3], q: [f64; 3]| v3(p) * (1.0 - a) + v3(q) * a;
        let c = lerp(self.pose0.centre_m, self.pose1.centre_m);
        let n = lerp(self.pose0.normal, self.pose1.normal);
        let ax = lerp(self.pose0.axis, self.pose1.axis);
        let (nn, an) = (n.norm(), ax.norm());
        if !(nn > 1e-9 && an > 1e-9) {
            return None;
        }
        let velocity = if span > 0.0 {
            (v3(self.pose1.centre_m) - v3(self.pose0.centre_m)) / span
        } else {
            Vector3::zeros()
        };
        let normal = n / nn;
        // Keep the axis orthogonal to the normal after interpolation.
        let axis = ax / an;
        let axis = (axis - normal * axis.dot(&normal)).normalize();
        Some(RacketPose {
            center: c,
            normal,
            long_axis: axis,
            half_long_m: 0.5 * self.height_m,
            half_short_m: 0.5 * self.width_m,
            velocity,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use lbic_core::world::BladePose;

    fn blade(x: f64, normal: [f64; 3]) -> BladePose {
        BladePose {
            centre_m: [x, 0.6, 1.0],
            normal,
            axis: [0.0, 0.0, 1.0],
        }
    }

    #[test]
    fn the_sweep_interpolates_the_blade_and_moves_at_its_mean_velocity() {
        let s = RacketSweep {
            t0_ns: 10_000_000,
            t1_ns: 20_000_000,
            pose0: blade(0.2, [-1.0, 0.0, 0.0]),
            pose1: blade(-0.2, [0.0, -1.0, 0.0]),
            width_m: 0.149,
            height_m: 0.188,
        };
        let mid = s.pose_at(0.015).expect("pose inside the step");
        assert!((mid.center.x).abs() < 1e-12);
        // The normal is the renormalised mean of the two.
        let h = 0.5f64.sqrt();
        assert!((mid.normal - Vector3::new(-h, -h, 0.0)).norm() < 1e-12);
        assert!((mid.velocity - Vector3::new(-40.0, 0.0, 0.0)).norm() < 1e-9);
        assert_eq!((mid.half_long_m, mid.half_short_m), (0.094, 0.0745));
        // Before the step it is the start pose, after it the end pose.
        assert!((s.pose_at(0.0).expect("clamped").center.x - 0.2).abs() < 1e-12);
        assert!((s.pose_at(1.0).expect("clamped").center.x + 0.2).abs() < 1e-12);
        // Opposite normals cancel half-way: no blade there.
        let flip = RacketSweep {
            pose1: blade(-0.2, [1.0, 0.0, 0.0]),
            ..s
        };
        assert!(flip.pose_at(0.015).is_none());
    }
}
