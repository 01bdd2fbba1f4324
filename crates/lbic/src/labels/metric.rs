//! The tracking metric of the paper's eq. (8): per trajectory, the mean Euclidean
//! distance between the planned and the actual end-effector position,
//!
//! ```text
//! delta = 1/q sum_{k=0}^{q-1} | p*(k) - p(k) |,   p = FK_world(q0, q1, q2)   (m)
//! ```
//!
//! with the forward kinematics of `lbic-arm` (world frame).

use lbic_arm::ArmGeometry;

/// Eq. (8): mean end-effector distance, m, between the planned joint angles `q_des`
/// and the measured ones `q_meas` (both absolute, rad, DoF0..DoF2 per sample; the
/// shorter length is used; 0 for empty input).
pub fn mean_ee_error_m(geom: &ArmGeometry, q_des: &[[f64; 3]], q_meas: &[[f64; 3]]) -> f64 {
    let n = q_des.len().min(q_meas.len());
    if n == 0 {
        return 0.0;
    }
    let sum: f64 = q_des
        .iter()
        .zip(q_meas)
        .map(|(a, b)| {
            let (pa, pb) = (geom.fk_world(a), geom.fk_world(b));
            ((pa[0] - pb[0]).powi(2) + (pa[1] - pb[1]).powi(2) + (pa[2] - pb[2]).powi(2)).sqrt()
        })
        .sum();
    sum / n as f64
}

/// Absolute joint angles per sample from per-DoF deviations `rel[dof][k]` and the rest posture.
pub fn absolute_q(rest: &[f64; 3], rel: &[Vec<f64>]) -> Vec<[f64; 3]> {
    let n = rel.iter().map(Vec::len).min().unwrap_or(0);
    (0..n)
        .map(|k| std::array::from_fn(|d| rest[d] + rel[d][k]))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closed_forms() {
        let g = ArmGeometry::default();
        let q = [[0.0, 0.5, 0.5]; 4];
        assert_eq!(mean_ee_error_m(&g, &q, &q), 0.0);
        // A pure yaw of the rest posture by dq0 moves the end effector on a circle of
        // radius r: chord 2 r sin(dq0 / 2).
        let rest: [f64; 3] = [0.0, 0.514884, 0.513349];
        let r = 0.40 * rest[1].sin() + 0.38 * (rest[1] + rest[2]).sin();
        let dq = 0.1;
        let turned = [[dq, rest[1], rest[2]]; 3];
        let e = mean_ee_error_m(&g, &[rest; 3], &turned);
        assert!((e - 2.0 * r * (dq / 2.0).sin()).abs() < 1e-12, "{e}");
        // Half the samples off: half the mean.
        let mixed = [rest, [dq, rest[1], rest[2]]];
        let e2 = mean_ee_error_m(&g, &[rest; 2], &mixed);
        assert!((e2 - e / 2.0).abs() < 1e-12);
        let abs = absolute_q(&rest, &[vec![0.1, 0.2], vec![0.0, 0.0], vec![1.0, 1.0]]);
        assert_eq!(abs[1], [0.2, rest[1], rest[2] + 1.0]);
    }
}
