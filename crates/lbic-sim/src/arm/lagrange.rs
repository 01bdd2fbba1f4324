//! Closed-form Lagrangian dynamics of this particular chain (the fast path of the
//! simulator; cross-checked against the generic RNEA/CRBA of [`super::dynamics`] in tests).
//!
//! Coordinates `q = (q0 yaw, q1 shoulder, q2 elbow, q3 roll)`, `phi = q1 + q2`. In the yawed
//! frame the kinetic energy is `T = 1/2 w^T N w` with `w = (q0', q1', phi', q3')`:
//!
//! - `N00 = Ka s1^2 + x1 c1^2 + 2 Kb s1 sphi + Q sphi^2 + X cphi^2 + Ic`,
//! - `N11 = Ka`, `N1phi = Kb cos q2`, `Nphiphi = Kc + Rx s3^2 + Ry c3^2`,
//! - `N0phi = (Ry - Rx) s3 c3 sphi`, `N03 = Rz cphi`, `N33 = Rz`, the rest 0,
//!
//! with `Ka = m1 a1^2 + t1 + (m2 + m3) l1^2`, `Kb = (m2 a2 + m3 a3) l1`,
//! `Kc = m2 a2^2 + t2 + m3 a3^2`, `Q = m2 a2^2 + m3 a3^2 + t2 + Rx c3^2 + Ry s3^2`,
//! `X = x2 + Rz` (`m` masses, `a` centres of mass along the links, `t`/`x` transverse/axial
//! tube inertias, `Rx, Ry, Rz` racket principal inertias, `Ic` the yaw carriage).
//! `M = P^T N P + diag(armature)` with `phi' = q1' + q2'`; Coriolis and centrifugal torques
//! `C q' = M' q' - 1/2 [q'^T (dM/dq_i) q']_i`; gravity `g = dV/dq`,
//! `V = g0 (m1 a1 c1 + (m2 + m3) l1 c1 + (m2 a2 + m3 a3) cphi)`.

use nalgebra::Matrix4;

use super::dynamics::{ChainParams, solve_spd4};
use super::error::SimError;
use super::lanes::Lanes;

/// Precomputed constants of the closed-form model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LagrangeChain {
    ka: f64,
    kb: f64,
    kc: f64,
    base_q: f64,
    x1: f64,
    x_phi: f64,
    ic: f64,
    rx: f64,
    ry: f64,
    rz: f64,
    g_upper: f64,
    g_far: f64,
    armature: [f64; 4],
}

/// `M(q)` and its partial derivatives `dM/dq1, dM/dq2, dM/dq3` (q0 does not enter).
struct MassAndPartials {
    m: [[f64; 4]; 4],
    dm: [[[f64; 4]; 4]; 3],
    sin1: f64,
    sin_phi: f64,
}

impl LagrangeChain {
    /// Constants for the parameters `p` and gravity `gravity_mps2`.
    pub fn new(p: &ChainParams, gravity_mps2: f64) -> Self {
        let (m1, m2, m3) = (p.upper_arm_mass_kg, p.forearm_mass_kg, p.racket_mass_kg);
        let (a1, a2, a3, l1) = (p.upper_arm_com_m, p.forearm_com_m, p.racket_com_m, p.l1_m);
        let [t1, x1] = p.upper_arm_inertia_kgm2;
        let [t2, x2] = p.forearm_inertia_kgm2;
        let [rx, ry, rz] = p.racket_inertia_kgm2;
        Self {
            ka: m1 * a1 * a1 + t1 + (m2 + m3) * l1 * l1,
            kb: (m2 * a2 + m3 * a3) * l1,
            kc: m2 * a2 * a2 + t2 + m3 * a3 * a3,
            base_q: m2 * a2 * a2 + m3 * a3 * a3 + t2,
            x1,
            x_phi: x2 + rz,
            ic: p.yaw_carriage_izz_kgm2,
            rx,
            ry,
            rz,
            g_upper: gravity_mps2 * (m1 * a1 + (m2 + m3) * l1),
            g_far: gravity_mps2 * (m2 * a2 + m3 * a3),
            armature: p.armature_kgm2,
        }
    }

    fn mass_and_partials(&self, q: &[f64; 4]) -> MassAndPartials {
        let (s1, c1) = q[1].sin_cos();
        let (s2, c2) = q[2].sin_cos();
        // sin/cos of phi = q1 + q2 by the addition theorem (one sincos fewer per evaluation).
        let (sp, cp) = (s1 * c2 + c1 * s2, c1 * c2 - s1 * s2);
        let (s3, c3) = q[3].sin_cos();
        let (rx, ry, rz) = (self.rx, self.ry, self.rz);
        let qq = self.base_q + rx * c3 * c3 + ry * s3 * s3;
        let x = self.x_phi;
        // N entries.
        let n00 = self.ka * s1 * s1
            + self.x1 * c1 * c1
            + 2.0 * self.kb * s1 * sp
            + qq * sp * sp
            + x * cp * cp
            + self.ic;
        let n11 = self.ka;
        let n1p = self.kb * c2;
        let npp = self.kc + rx * s3 * s3 + ry * c3 * c3;
        let dr = (ry - rx) * s3 * c3;
        let n0p = dr * sp;
        let n03 = rz * cp;
        // Partials of N by theta1 (direct), phi, beta = q2 (direct), q3.
        let d_t1_n00 = 2.0 * (self.ka - self.x1) * s1 * c1 + 2.0 * self.kb * c1 * sp;
        let d_p_n00 = 2.0 * self.kb * s1 * cp + 2.0 * (qq - x) * sp * cp;
        let d_3_n00 = 2.0 * (ry - rx) * s3 * c3 * sp * sp;
        let d_p_n0p = dr * cp;
        let d_3_n0p = (ry - rx) * (c3 * c3 - s3 * s3) * sp;
        let d_p_n03 = -rz * sp;
        let d_b_n1p = -self.kb * s2;
        let d_3_npp = 2.0 * (rx - ry) * s3 * c3;
        let a = &self.armature;
        // M = P^T N P: M00 = N00, M01 = M02 = N0phi, M03 = N03, M11 = N11 + 2 N1phi + Nphiphi,
        // M12 = N1phi + Nphiphi, M22 = Nphiphi, M33 = Rz.
        let build = |n00: f64,
                     n11: f64,
                     n1p: f64,
                     npp: f64,
                     n0p: f64,
                     n03: f64,
                     n33: f64,
                     arm: [f64; 4]| {
            let mut m = [[0.0; 4]; 4];
            m[0][0] = n00 + arm[0];
            m[0][1] = n0p;
            m[0][2] = n0p;
            m[0][3] = n03;
            m[1][1] = n11 + 2.0 * n1p + npp + arm[1];
            m[1][2] = n1p + npp;
            m[2][2] = npp + arm[2];
            m[3][3] = n33 + arm[3];
            for i in 0..4 {
                for j in 0..i {
                    m[i][j] = m[j][i];
                }
            }
            m
        };
        let m = build(n00, n11, n1p, npp, n0p, n03, rz, *a);
        let z = [0.0; 4];
        // d/dq1 = d_theta1 + d_phi; d/dq2 = d_phi + d_beta; d/dq3.
        let dm1 = build(d_t1_n00 + d_p_n00, 0.0, 0.0, 0.0, d_p_n0p, d_p_n03, 0.0, z);
        let dm2 = build(d_p_n00, 0.0, d_b_n1p, 0.0, d_p_n0p, d_p_n03, 0.0, z);
        let dm3 = build(d_3_n00, 0.0, 0.0, d_3_npp, d_3_n0p, 0.0, 0.0, z);
        MassAndPartials {
            m,
            dm: [dm1, dm2, dm3],
            sin1: s1,
            sin_phi: sp,
        }
    }

    /// Mass matrix `M(q)` including armature, kg m^2.
    pub fn mass_matrix(&self, q: &[f64; 4]) -> Matrix4<f64> {
        let mp = self.mass_and_partials(q);
        Matrix4::from_fn(|i, j| mp.m[i][j])
    }

    /// Bias torques `C(q, qd) qd + g(q)`, N m (what RNEA returns for `qdd = 0`).
    pub fn bias_torques(&self, q: &[f64; 4], qd: &[f64; 4]) -> [f64; 4] {
        let mp = self.mass_and_partials(q);
        bias_from(&mp, qd, self.g_upper, self.g_far)
    }

    /// Forward dynamics `qdd = (M + diag(extra))^-1 (tau - C qd - g)`, rad/s^2.
    pub fn forward_dynamics(
        &self,
        q: &[f64; 4],
        qd: &[f64; 4],
        tau: &[f64; 4],
        extra: &[f64; 4],
    ) -> Result<[f64; 4], SimError> {
        let mp = self.mass_and_partials(q);
        let h = bias_from(&mp, qd, self.g_upper, self.g_far);
        let mut m = Matrix4::from_fn(|i, j| mp.m[i][j]);
        for i in 0..4 {
            m[(i, i)] += extra[i];
        }
        let rhs = [tau[0] - h[0], tau[1] - h[1], tau[2] - h[2], tau[3] - h[3]];
        solve_spd4(&m, &rhs).ok_or(SimError::SingularMassMatrix)
    }
}

/// The non-zero entries of `M(q)` and of `dM/dq_k` (k = 1..3), the simulator's fast path.
///
/// `dM/dq_k` has the pattern `[[A, B, B, C], [B, 2 P + Q, P + Q, 0], [B, P + Q, Q, 0],
/// [C, 0, 0, 0]]` (from `M = P^T N P`, with `P = dN1phi/dq_k`, `Q = dNphiphi/dq_k`).
struct Sparse {
    m: [[f64; 4]; 4],
    /// Per k = 1..3: `[A, B, C, 2 P + Q, P + Q, Q]`.
    dm: [[f64; 6]; 3],
    sin1: f64,
    sin_phi: f64,
}

impl LagrangeChain {
    /// [`Self::mass_and_partials`] without the zero entries of the partials (same
    /// expressions in the same order) and with the inline [`lbic_arm::fastmath::sin_cos`]
    /// (within 3e-16 of libm's), so the same values to rounding.
    #[inline(always)]
    fn sparse(&self, q: &[f64; 4]) -> Sparse {
        let (sn, cs) = lbic_arm::fastmath::sin_cos_lanes([q[1], q[2], q[3], 0.0]);
        self.sparse_from(sn, cs)
    }

    /// [`Self::sparse`] from `sn = [sin q1, sin q2, sin q3, _]` and the cosines `cs`.
    #[inline(always)]
    fn sparse_from(&self, sn: [f64; 4], cs: [f64; 4]) -> Sparse {
        let ([s1, s2, s3, _], [c1, c2, c3, _]) = (sn, cs);
        let (sp, cp) = (s1 * c2 + c1 * s2, c1 * c2 - s1 * s2);
        let (rx, ry, rz) = (self.rx, self.ry, self.rz);
        let qq = self.base_q + rx * c3 * c3 + ry * s3 * s3;
        let x = self.x_phi;
        let n00 = self.ka * s1 * s1
            + self.x1 * c1 * c1
            + 2.0 * self.kb * s1 * sp
            + qq * sp * sp
            + x * cp * cp
            + self.ic;
        let n11 = self.ka;
        let n1p = self.kb * c2;
        let npp = self.kc + rx * s3 * s3 + ry * c3 * c3;
        let dr = (ry - rx) * s3 * c3;
        let n0p = dr * sp;
        let n03 = rz * cp;
        let d_t1_n00 = 2.0 * (self.ka - self.x1) * s1 * c1 + 2.0 * self.kb * c1 * sp;
        let d_p_n00 = 2.0 * self.kb * s1 * cp + 2.0 * (qq - x) * sp * cp;
        let d_3_n00 = 2.0 * (ry - rx) * s3 * c3 * sp * sp;
        let d_p_n0p = dr * cp;
        let d_3_n0p = (ry - rx) * (c3 * c3 - s3 * s3) * sp;
        let d_p_n03 = -rz * sp;
        let d_b_n1p = -self.kb * s2;
        let d_3_npp = 2.0 * (rx - ry) * s3 * c3;
        let a = &self.armature;
        let m11 = n11 + 2.0 * n1p + npp + a[1];
        let m12 = n1p + npp;
        let m = [
            [n00 + a[0], n0p, n0p, n03],
            [n0p, m11, m12, 0.0],
            [n0p, m12, npp + a[2], 0.0],
            [n03, 0.0, 0.0, rz + a[3]],
        ];
        // build() of the partials with n11 = npp = 0 (k = 1, 2) or n1p = 0 (k = 3).
        let part =
            |aa: f64, p: f64, q: f64, b: f64, c: f64| [aa, b, c, 0.0 + 2.0 * p + q, p + q, q];
        Sparse {
            m,
            dm: [
                part(d_t1_n00 + d_p_n00, 0.0, 0.0, d_p_n0p, d_p_n03),
                part(d_p_n00, d_b_n1p, 0.0, d_p_n0p, d_p_n03),
                part(d_3_n00, 0.0, d_3_npp, d_3_n0p, 0.0),
            ],
            sin1: s1,
            sin_phi: sp,
        }
    }

    /// [`Self::forward_dynamics`] on the sparse terms: the same operations without the
    /// multiplications by the zero entries of `dM/dq` (exact zeros: `x + 0 y = x`), with
    /// the inline `sin_cos` and the solve by the chain's structure (`solve_chain4`
    /// instead of a 4x4 Cholesky): equal to rounding (tested: 1e-13 relative to the
    /// accelerations' scale), at about half the instructions.
    #[inline(always)]
    pub fn forward_dynamics_fast(
        &self,
        q: &[f64; 4],
        qd: &[f64; 4],
        tau: &[f64; 4],
        extra: &[f64; 4],
    ) -> Result<[f64; 4], SimError> {
        let sp = self.sparse(q);
        self.dynamics_from(&sp, qd, tau, extra)
    }

    /// [`Self::forward_dynamics_fast`] with the joint angles as [`Lanes`] (the simulator's
    /// four-lane fast path): the `sin_cos` of `q1, q2, q3` as one lane operation
    /// ([`super::lanes::sin_cos`], the same bits as `lbic_arm::fastmath::sin_cos_lanes`),
    /// the rest the same code, so the same result bit for bit (tested).
    #[inline(always)]
    pub(crate) fn forward_dynamics_lanes<V: Lanes>(
        &self,
        q: V,
        qd: &[f64; 4],
        tau: &[f64; 4],
        extra: &[f64; 4],
    ) -> Result<[f64; 4], SimError> {
        let (sn, cs) = super::lanes::sin_cos(q.shift_down());
        let sp = self.sparse_from(sn.to_array(), cs.to_array());
        self.dynamics_lanes(&sp, qd, V::from_array(*tau), V::from_array(*extra))
    }

    /// [`Self::dynamics_from`] with the Coriolis rows, `h`, the diagonal and the right-hand
    /// side as lane operations: each lane gets the terms of the scalar code in its order
    /// (selects keep the lanes a term does not reach), the quadratic forms are summed in
    /// order as scalars. The same bits as the scalar code (tested).
    #[inline(always)]
    fn dynamics_lanes<V: Lanes>(
        &self,
        sp: &Sparse,
        qd: &[f64; 4],
        tau: V,
        extra: V,
    ) -> Result<[f64; 4], SimError> {
        let qv = V::from_array(*qd);
        let w = [
            V::splat(qd[0]),
            V::splat(qd[1]),
            V::splat(qd[2]),
            V::splat(qd[3]),
        ];
        let first3 = V::mask([true, true, true, false]);
        let first = V::mask([true, false, false, false]);
        let mut h = V::splat(0.0);
        let mut quad = [0.0; 3];
        for k in 0..3 {
            let [a, b, c, d11, d12, d22] = sp.dm[k];
            // row = [a q0 + b q1 + b q2 + c q3, b q0 + d11 q1 + d12 q2, b q0 + d12 q1 + d22 q2, c q0].
            let mut row = V::from_array([a, b, b, c]) * w[0];
            row = V::select(first3, row + V::from_array([b, d11, d12, d12]) * w[1], row);
            row = V::select(first3, row + V::from_array([b, d12, d22, d22]) * w[2], row);
            row = V::select(first, row + V::splat(c) * w[3], row);
            h = h + row * w[k + 1];
            let pr = (qv * row).to_array();
            let mut qf = 0.0;
            for v in pr {
                qf += v;
            }
            quad[k] = qf;
        }
        let last3 = V::mask([false, true, true, true]);
        let half_quad = V::splat(0.5) * V::from_array([quad[0], quad[0], quad[1], quad[2]]);
        h = V::select(last3, h - half_quad, h);
        let g1 = -self.g_upper * sp.sin1 - self.g_far * sp.sin_phi;
        let g2 = -self.g_far * sp.sin_phi;
        let middle = V::mask([false, true, true, false]);
        h = V::select(middle, h + V::from_array([g1, g1, g2, g2]), h);
        let m = &sp.m;
        let diag = (V::from_array([m[0][0], m[1][1], m[2][2], m[3][3]]) + extra).to_array();
        let mut m = sp.m;
        for i in 0..4 {
            m[i][i] = diag[i];
        }
        let rhs = (tau - h).to_array();
        solve_chain4(&m, &rhs).ok_or(SimError::SingularMassMatrix)
    }

    /// The bias torques and the structured solve of [`Self::forward_dynamics_fast`].
    #[inline(always)]
    fn dynamics_from(
        &self,
        sp: &Sparse,
        qd: &[f64; 4],
        tau: &[f64; 4],
        extra: &[f64; 4],
    ) -> Result<[f64; 4], SimError> {
        let mut h = [0.0; 4];
        let mut quad = [0.0; 3];
        for k in 0..3 {
            let [a, b, c, d11, d12, d22] = sp.dm[k];
            let row = [
                a * qd[0] + b * qd[1] + b * qd[2] + c * qd[3],
                b * qd[0] + d11 * qd[1] + d12 * qd[2],
                b * qd[0] + d12 * qd[1] + d22 * qd[2],
                c * qd[0],
            ];
            let w = qd[k + 1];
            let mut qf = 0.0;
            for i in 0..4 {
                h[i] += row[i] * w;
                qf += qd[i] * row[i];
            }
            quad[k] = qf;
        }
        for k in 0..3 {
            h[k + 1] -= 0.5 * quad[k];
        }
        h[1] += -self.g_upper * sp.sin1 - self.g_far * sp.sin_phi;
        h[2] += -self.g_far * sp.sin_phi;
        let mut m = sp.m;
        for i in 0..4 {
            m[i][i] += extra[i];
        }
        let rhs = [tau[0] - h[0], tau[1] - h[1], tau[2] - h[2], tau[3] - h[3]];
        solve_chain4(&m, &rhs).ok_or(SimError::SingularMassMatrix)
    }
}

/// `M x = b` for this chain's mass matrix, whose roll row couples only to the yaw
/// (`M13 = M23 = 0`, tested): eliminate `x3` (`S = M[0..3][0..3]` with
/// `S00 = M00 - M03^2 / M33`, `r0 = b0 - M03 b3 / M33`), solve the symmetric 3x3 `S` by its
/// cofactors (`x = adj(S) r / det S`: independent products instead of Cholesky's chain of
/// square roots and divisions), then `x3 = (b3 - M03 x0) / M33`. `None` unless `M` is
/// positive definite (Sylvester: `M33 > 0`, `S00 > 0`, `S00 S11 - S01^2 > 0`, `det S > 0`),
/// as [`super::dynamics::solve_spd4`]. Equal to the Cholesky solve to rounding (`cond(M)`
/// times the unit round-off; tested).
#[inline(always)]
fn solve_chain4(m: &[[f64; 4]; 4], b: &[f64; 4]) -> Option<[f64; 4]> {
    let m33 = m[3][3];
    let g = m[0][3] / m33;
    let s00 = m[0][0] - g * m[0][3];
    let (s01, s02, s11, s12, s22) = (m[0][1], m[0][2], m[1][1], m[1][2], m[2][2]);
    let r = [b[0] - g * b[3], b[1], b[2]];
    let c00 = s11 * s22 - s12 * s12;
    let c01 = s02 * s12 - s01 * s22;
    let c02 = s01 * s12 - s02 * s11;
    let c11 = s00 * s22 - s02 * s02;
    let c12 = s01 * s02 - s00 * s12;
    let c22 = s00 * s11 - s01 * s01;
    let det = s00 * c00 + s01 * c01 + s02 * c02;
    if !(m33 > 0.0 && s00 > 0.0 && c22 > 0.0 && det > 0.0) {
        return None;
    }
    let inv = 1.0 / det;
    let x0 = (c00 * r[0] + c01 * r[1] + c02 * r[2]) * inv;
    let x1 = (c01 * r[0] + c11 * r[1] + c12 * r[2]) * inv;
    let x2 = (c02 * r[0] + c12 * r[1] + c22 * r[2]) * inv;
    let x3 = (b[3] - m[0][3] * x0) / m33;
    Some([x0, x1, x2, x3])
}

fn bias_from(mp: &MassAndPartials, qd: &[f64; 4], g_upper: f64, g_far: f64) -> [f64; 4] {
    // C qd = Mdot qd - 1/2 [qd^T dM_i qd], Mdot = sum_k dM_k qd_k (k = 1..3).
    let mut h = [0.0; 4];
    let mut quad = [0.0; 3];
    for k in 0..3 {
        let dm = &mp.dm[k];
        let mut qf = 0.0;
        for i in 0..4 {
            let row: f64 = (0..4).map(|j| dm[i][j] * qd[j]).sum();
            h[i] += row * qd[k + 1];
            qf += qd[i] * row;
        }
        quad[k] = qf;
    }
    for k in 0..3 {
        h[k + 1] -= 0.5 * quad[k];
    }
    // Gravity: g = dV/dq with V = g_upper c1 + g_far cphi.
    h[1] += -g_upper * mp.sin1 - g_far * mp.sin_phi;
    h[2] += -g_far * mp.sin_phi;
    h
}

#[cfg(test)]
mod tests {
    use super::super::dynamics::Chain;
    use super::*;

    #[test]
    fn fast_forward_dynamics_equals_the_reference() {
        let p = ChainParams::default();
        let fast = LagrangeChain::new(&p, 9.81);
        lbic_core::testing::seeded_runner(3000, 23)
            .run(
                &(
                    proptest::array::uniform4(-3.2f64..3.2),
                    proptest::array::uniform4(-12.0f64..12.0),
                    proptest::array::uniform4(-40.0f64..40.0),
                    proptest::array::uniform4(0.0f64..0.05),
                ),
                |(q, qd, tau, extra)| {
                    let a = fast.forward_dynamics(&q, &qd, &tau, &extra);
                    let b = fast.forward_dynamics_fast(&q, &qd, &tau, &extra);
                    match (a, b) {
                        (Ok(a), Ok(b)) => {
                            let scale = a.iter().fold(1.0f64, |m, v| m.max(v.abs()));
                            for i in 0..4 {
                                proptest::prop_assert!(
                                    (a[i] - b[i]).abs() <= 1e-13 * scale,
                                    "{} {} {}",
                                    i,
                                    a[i],
                                    b[i]
                                );
                            }
                        }
                        (a, b) => proptest::prop_assert!(a.is_err() && b.is_err()),
                    }
                    Ok(())
                },
            )
            .unwrap();
    }

    /// The lane path of the simulator gives the bits of `forward_dynamics_fast`, on scalar
    /// and (where the CPU has it) AVX lanes, including angles beyond the polynomial
    /// `sin_cos`'s range (libm).
    #[test]
    fn lane_forward_dynamics_is_the_fast_path_bit_for_bit() {
        use super::super::lanes::Scalar4;
        let fast = LagrangeChain::new(&ChainParams::default(), 9.81);
        let bits = |r: &Result<[f64; 4], SimError>| r.as_ref().ok().map(|v| v.map(f64::to_bits));
        lbic_core::testing::seeded_runner(3000, 29)
            .run(
                &(
                    proptest::array::uniform4(-4.0f64..4.0),
                    proptest::array::uniform4(-12.0f64..12.0),
                    proptest::array::uniform4(-40.0f64..40.0),
                    proptest::array::uniform4(0.0f64..0.05),
                    0u8..8,
                ),
                |(mut q, qd, tau, extra, case)| {
                    if case == 0 {
                        q[2] += 3e5;
                    }
                    let a = fast.forward_dynamics_fast(&q, &qd, &tau, &extra);
                    let b = fast.forward_dynamics_lanes(Scalar4(q), &qd, &tau, &extra);
                    proptest::prop_assert_eq!(bits(&a), bits(&b));
                    proptest::prop_assert_eq!(a.is_err(), b.is_err());
                    #[cfg(target_arch = "x86_64")]
                    if std::is_x86_feature_detected!("avx2") {
                        // SAFETY: AVX2 is present (checked just above).
                        let c = unsafe { avx_lanes(&fast, q, &qd, &tau, &extra) };
                        proptest::prop_assert_eq!(bits(&a), bits(&c));
                    }
                    Ok(())
                },
            )
            .unwrap();
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn avx_lanes(
        fast: &LagrangeChain,
        q: [f64; 4],
        qd: &[f64; 4],
        tau: &[f64; 4],
        extra: &[f64; 4],
    ) -> Result<[f64; 4], SimError> {
        use super::super::lanes::{Avx4, Lanes};
        fast.forward_dynamics_lanes(Avx4::from_array(q), qd, tau, extra)
    }

    #[test]
    fn closed_form_matches_rnea_and_crba() {
        let p = ChainParams::default();
        let generic = Chain::new(&p, 9.81);
        let fast = LagrangeChain::new(&p, 9.81);
        let poses = [
            [0.0, 0.514884, 0.513349, 0.0],
            [0.3, 1.2, 0.2, -0.7],
            [-0.9, -0.3, 1.4, 1.1],
            [1.3, 0.05, -0.4, 2.5],
        ];
        let qd = [0.7, -1.3, 2.1, 3.0];
        for q in poses {
            let m1 = generic.mass_matrix(&q);
            let m2 = fast.mass_matrix(&q);
            assert!((m1 - m2).norm() < 1e-12, "M at {q:?}: {m1} vs {m2}");
            let h1 = generic.rnea(&q, &qd, &[0.0; 4]);
            let h2 = fast.bias_torques(&q, &qd);
            for i in 0..4 {
                assert!(
                    (h1[i] - h2[i]).abs() < 1e-11,
                    "h[{i}] at {q:?}: {} vs {}",
                    h1[i],
                    h2[i]
                );
            }
        }
    }
}
