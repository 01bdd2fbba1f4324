//! The tracking metric of the paper's eq. (8): per trajectory, the mean Euclidean
//! distance between the planned and the actual end-effector position,
//!
//! ```text
//! delta = 1/q sum_{k=0}^{q-1} | p*(k) - p(k) |,   p = FK_world(q0, q1, q2)   (m)
//! ```
//!
//! with the forward kinematics of `lbic-arm` (world frame). This module is the one home of
//! eq. (8): the ILC labels, the offline evaluation and the interception rounds (the
//! paper's Fig. 9 quantity) all call it.

use lbic_arm::ArmGeometry;
use lbic_runtime::RoundLog;

/// The mean Euclidean distance of paired points, m (`None` for no pairs): the sum in
/// eq. (8), over whatever pairs the caller aligned.
pub fn mean_distance_m(pairs: impl IntoIterator<Item = ([f64; 3], [f64; 3])>) -> Option<f64> {
    let (mut sum, mut n) = (0.0, 0usize);
    for (a, b) in pairs {
        sum += ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
        n += 1;
    }
    (n > 0).then(|| sum / n as f64)
}

/// Eq. (8): mean end-effector distance, m, between the planned joint angles `q_des`
/// and the measured ones `q_meas` (both absolute, rad, DoF0..DoF2 per sample; the
/// shorter length is used; 0 for empty input).
pub fn mean_ee_error_m(geom: &ArmGeometry, q_des: &[[f64; 3]], q_meas: &[[f64; 3]]) -> f64 {
    mean_distance_m(
        q_des
            .iter()
            .zip(q_meas)
            .map(|(a, b)| (geom.fk_world(a), geom.fk_world(b))),
    )
    .unwrap_or(0.0)
}

/// Eq. (8) of relative outputs: `y_des` and `y` are deviations from `rest` (rad, DoF0..2
/// first in each sample), as the ILC data set and the tracking runs store them.
pub fn mean_ee_error_rel_m(
    geom: &ArmGeometry,
    rest: &[f64; 4],
    y_des: &[[f64; 3]],
    y: &[impl AsRef<[f64]>],
) -> f64 {
    let abs = |v: &[f64]| [rest[0] + v[0], rest[1] + v[1], rest[2] + v[2]];
    let q_des: Vec<[f64; 3]> = y_des.iter().map(|v| abs(v)).collect();
    let q_meas: Vec<[f64; 3]> = y.iter().map(|v| abs(v.as_ref())).collect();
    mean_ee_error_m(geom, &q_des, &q_meas)
}

/// Eq. (8) over an interception round (the paper's Fig. 9): the mean distance between the
/// end effector of the final stitched reference and the measured end effector at the same
/// control ticks, from the reference's origin to its end, m; `None` without a reference.
pub fn round_tracking_error_m(log: &RoundLog, geom: &ArmGeometry, rest: &[f64; 4]) -> Option<f64> {
    let reference = log.reference_ee_world(geom, rest);
    let t0 = reference.first()?.0;
    let period = lbic_core::CONTROL_PERIOD_NS;
    let mut pairs = Vec::new();
    for r in &log.physics {
        if r.t_ns < t0 || (r.t_ns - t0) % period != 0 {
            continue;
        }
        let k = ((r.t_ns - t0) / period) as usize;
        let Some((_, p)) = reference.get(k) else {
            break;
        };
        pairs.push((r.ee_m, *p));
    }
    mean_distance_m(pairs)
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
