//! Rigid-body dynamics of the 4-DoF serial chain, hand-written on nalgebra.
//!
//! Chain (shoulder frame S: z up, x where q0 = 0 points; all joints revolute):
//!
//! | body | moved by | joint origin in parent | joint axis (own frame) |
//! |---|---|---|---|
//! | 0 yaw carriage | q0 yaw | (0, 0, 0) | z |
//! | 1 upper arm | q1 shoulder pitch | (0, 0, 0) | y |
//! | 2 forearm tube | q2 elbow pitch | (0, 0, l1) | y |
//! | 3 racket with adapter | q3 racket roll | (0, 0, 0) | z (the forearm axis) |
//!
//! With `R_k = R_{k-1} Rot(axis_k, q_k)` the upright arm points along z, q1 and q2
//! tilt it towards x, so the end effector is at
//! `(cos q0 r, sin q0 r, l1 cos q1 + l2 cos(q1+q2))`, `r = l1 sin q1 + l2 sin(q1+q2)`
//! (the convention of `lbic-arm`).
//!
//! Equations of motion: `M(q) q'' + C(q, q') q' + g(q) = tau`, with
//! - `M(q) = sum_k m_k Jv_k^T Jv_k + Jw_k^T I_k Jw_k + diag(armature)` (the composite
//!   inertia in Jacobian form: `Jv_k[:, j] = z_j x (c_k - o_j)`, `Jw_k[:, j] = z_j`, j <= k),
//! - `C q' + g = RNEA(q, q', 0)` (recursive Newton-Euler in the world frame, gravity as an
//!   upward base acceleration),
//! - energy `E = 1/2 q'^T M q' + sum_k m_k g0 c_k.z`.
//!
//! Units: kg, m, s, rad, N m. All functions are pure and allocation-free.
//!
//! This generic formulation is the reference; the simulator integrates the closed-form
//! Lagrangian of [`super::lagrange`] (about 3x faster), which the tests check against it.

use nalgebra::{Matrix3, Matrix4, Vector3, Vector4};
use serde::{Deserialize, Serialize};

use super::error::SimError;

/// Standard gravity used by the arm model, m/s^2.
pub const GRAVITY_MPS2: f64 = 9.81;

/// Inertial parameters of the chain.
///
/// Sources: masses from FACTS (the lab's MuJoCo model: upper arm 0.21 kg, forearm tube
/// 0.11 kg, racket with adapter 0.68 kg, a fitted value; racket centre 0.355 m past the
/// elbow); centres of mass at mid-tube (assumption); inertias of thin tubes and of the
/// blade as a 0.149 x 0.188 m plate carrying the whole racket mass (typical values).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChainParams {
    /// Upper arm length, shoulder axis to elbow axis, m (FACTS 0.40).
    pub l1_m: f64,
    /// Inertia of the yaw carriage about the vertical axis, kg m^2 (typical value).
    pub yaw_carriage_izz_kgm2: f64,
    /// Upper-arm mass, kg (FACTS 0.21).
    pub upper_arm_mass_kg: f64,
    /// Upper-arm centre of mass along the tube from the shoulder, m (mid-tube).
    pub upper_arm_com_m: f64,
    /// Upper-arm principal inertia about its centre `[transverse, axial]`, kg m^2
    /// (thin tube 0.40 m, radius 0.015 m).
    pub upper_arm_inertia_kgm2: [f64; 2],
    /// Forearm-tube mass, kg (FACTS 0.11).
    pub forearm_mass_kg: f64,
    /// Forearm-tube centre of mass from the elbow axis along the forearm, m (mid-tube).
    pub forearm_com_m: f64,
    /// Forearm principal inertia about its centre `[transverse, axial]`, kg m^2 (thin tube).
    pub forearm_inertia_kgm2: [f64; 2],
    /// Racket-with-adapter mass, kg (FACTS 0.68, fitted by the lab).
    pub racket_mass_kg: f64,
    /// Racket centre of mass past the elbow axis, on the forearm axis, m (FACTS 0.34-0.37).
    pub racket_com_m: f64,
    /// Racket principal inertia about its centre in its own frame
    /// `[x across the blade, y along the blade normal, z along the forearm]`, kg m^2
    /// (0.149 x 0.188 m plate of the whole mass).
    pub racket_inertia_kgm2: [f64; 3],
    /// Reflected inertia of pulley, rope and muscle ends per DoF, added to `M_ii`, kg m^2
    /// (typical value: aluminium pulley r = 0.037 m plus rope and muscle end fittings).
    pub armature_kgm2: [f64; 4],
}

impl Default for ChainParams {
    fn default() -> Self {
        let (w, h, m) = (0.149_f64, 0.188_f64, 0.68_f64);
        Self {
            l1_m: 0.40,
            yaw_carriage_izz_kgm2: 2.0e-3,
            upper_arm_mass_kg: 0.21,
            upper_arm_com_m: 0.20,
            upper_arm_inertia_kgm2: [0.21 * 0.40 * 0.40 / 12.0, 0.21 * 0.015 * 0.015],
            forearm_mass_kg: 0.11,
            forearm_com_m: 0.19,
            forearm_inertia_kgm2: [0.11 * 0.38 * 0.38 / 12.0, 0.11 * 0.012 * 0.012],
            racket_mass_kg: m,
            racket_com_m: 0.355,
            racket_inertia_kgm2: [
                m * h * h / 12.0,
                m * (w * w + h * h) / 12.0,
                m * w * w / 12.0,
            ],
            armature_kgm2: [1.5e-3, 1.5e-3, 1.0e-3, 1.0e-3],
        }
    }
}

impl ChainParams {
    /// Checks that lengths and masses are positive and inertias non-negative and finite.
    pub fn validate(&self) -> Result<(), SimError> {
        let pos = [
            ("chain.l1_m", self.l1_m),
            ("chain.upper_arm_mass_kg", self.upper_arm_mass_kg),
            ("chain.forearm_mass_kg", self.forearm_mass_kg),
            ("chain.racket_mass_kg", self.racket_mass_kg),
        ];
        for (field, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(SimError::invalid(field, v, "must be finite and > 0"));
            }
        }
        let mut nonneg = vec![
            ("chain.yaw_carriage_izz_kgm2", self.yaw_carriage_izz_kgm2),
            ("chain.upper_arm_com_m", self.upper_arm_com_m),
            ("chain.forearm_com_m", self.forearm_com_m),
            ("chain.racket_com_m", self.racket_com_m),
        ];
        nonneg.extend(
            self.upper_arm_inertia_kgm2
                .iter()
                .map(|&v| ("chain.upper_arm_inertia_kgm2", v)),
        );
        nonneg.extend(
            self.forearm_inertia_kgm2
                .iter()
                .map(|&v| ("chain.forearm_inertia_kgm2", v)),
        );
        nonneg.extend(
            self.racket_inertia_kgm2
                .iter()
                .map(|&v| ("chain.racket_inertia_kgm2", v)),
        );
        nonneg.extend(
            self.armature_kgm2
                .iter()
                .map(|&v| ("chain.armature_kgm2", v)),
        );
        for (field, v) in nonneg {
            if !(v.is_finite() && v >= 0.0) {
                return Err(SimError::invalid(field, v, "must be finite and >= 0"));
            }
        }
        if self.armature_kgm2[3] + self.racket_inertia_kgm2[2] <= 0.0 {
            return Err(SimError::invalid(
                "chain.armature_kgm2[3]",
                self.armature_kgm2[3],
                "DoF3 needs a positive inertia about the forearm axis (armature + racket z)",
            ));
        }
        Ok(())
    }
}

/// Solves `m x = b` for a symmetric positive definite 4x4 `m` by an unrolled Cholesky
/// factorisation; `None` if `m` is not positive definite.
#[inline]
pub fn solve_spd4(m: &Matrix4<f64>, b: &[f64; 4]) -> Option<[f64; 4]> {
    // Column-major storage of nalgebra: m[(i, j)] = s[i + 4 j].
    let s = m.as_slice();
    let mut l = [[0.0f64; 4]; 4];
    let mut inv = [0.0f64; 4];
    for j in 0..4 {
        let mut d = s[j + 4 * j];
        for k in 0..j {
            d -= l[j][k] * l[j][k];
        }
        if d.is_nan() || d <= 0.0 {
            return None;
        }
        let r = 1.0 / d.sqrt();
        inv[j] = r;
        for i in j + 1..4 {
            let mut v = s[i + 4 * j];
            for k in 0..j {
                v -= l[i][k] * l[j][k];
            }
            l[i][j] = v * r;
        }
    }
    let mut y = [0.0; 4];
    for i in 0..4 {
        let mut v = b[i];
        for k in 0..i {
            v -= l[i][k] * y[k];
        }
        y[i] = v * inv[i];
    }
    let mut x = [0.0; 4];
    for i in (0..4).rev() {
        let mut v = y[i];
        for k in i + 1..4 {
            v -= l[k][i] * x[k];
        }
        x[i] = v * inv[i];
    }
    Some(x)
}

/// Axis of a revolute joint in its own body frame.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Axis {
    Y,
    Z,
}

/// One rigid body of the chain with the joint that moves it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Body {
    /// Joint origin in the parent frame, along the parent's z axis, m.
    origin_z: f64,
    axis: Axis,
    mass: f64,
    /// Centre of mass along the body's z axis, m.
    com_z: f64,
    /// Principal inertia about the centre of mass, body axes, kg m^2.
    inertia_diag: Vector3<f64>,
}

/// The chain model ready for evaluation (built from [`ChainParams`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    bodies: [Body; 4],
    armature: [f64; 4],
    gravity: f64,
}

/// World-frame kinematics of one configuration: joint origins and axes, centres of mass,
/// rotations and world inertias of the four bodies.
#[derive(Debug, Clone, Copy)]
pub struct ChainKinematics {
    /// Joint origins `o_k` in S, m.
    pub origin: [Vector3<f64>; 4],
    /// Joint axes `z_k` in S (unit).
    pub axis: [Vector3<f64>; 4],
    /// Centres of mass `c_k` in S, m.
    pub com: [Vector3<f64>; 4],
    /// Body inertias about their centres in S, `R_k I_k R_k^T`, kg m^2.
    pub inertia_world: [Matrix3<f64>; 4],
}

impl Chain {
    /// Builds the chain from validated parameters; `gravity_mps2` may be 0 (tests).
    pub fn new(p: &ChainParams, gravity_mps2: f64) -> Self {
        let [ut, ua] = p.upper_arm_inertia_kgm2;
        let [ft, fa] = p.forearm_inertia_kgm2;
        let [rx, ry, rz] = p.racket_inertia_kgm2;
        let bodies = [
            Body {
                origin_z: 0.0,
                axis: Axis::Z,
                mass: 0.0,
                com_z: 0.0,
                inertia_diag: Vector3::new(0.0, 0.0, p.yaw_carriage_izz_kgm2),
            },
            Body {
                origin_z: 0.0,
                axis: Axis::Y,
                mass: p.upper_arm_mass_kg,
                com_z: p.upper_arm_com_m,
                inertia_diag: Vector3::new(ut, ut, ua),
            },
            Body {
                origin_z: p.l1_m,
                axis: Axis::Y,
                mass: p.forearm_mass_kg,
                com_z: p.forearm_com_m,
                inertia_diag: Vector3::new(ft, ft, fa),
            },
            Body {
                origin_z: 0.0,
                axis: Axis::Z,
                mass: p.racket_mass_kg,
                com_z: p.racket_com_m,
                inertia_diag: Vector3::new(rx, ry, rz),
            },
        ];
        Self {
            bodies,
            armature: p.armature_kgm2,
            gravity: gravity_mps2,
        }
    }

    /// Kinematics of every body for the joint angles `q`, rad, expressed in the yawed frame
    /// (S rotated by q0 about z): the dynamics are invariant under q0.
    pub fn kinematics(&self, q: &[f64; 4]) -> ChainKinematics {
        let mut r = Matrix3::identity();
        let mut o = Vector3::zeros();
        let mut k = ChainKinematics {
            origin: [Vector3::zeros(); 4],
            axis: [Vector3::zeros(); 4],
            com: [Vector3::zeros(); 4],
            inertia_world: [Matrix3::zeros(); 4],
        };
        for (i, b) in self.bodies.iter().enumerate() {
            o += r.column(2) * b.origin_z;
            // M, C and g do not depend on q0 (gravity is along the yaw axis): the body-0
            // rotation is skipped and every vector is expressed in the yawed frame.
            if i > 0 {
                // r <- r Rot(axis, q): only two columns change.
                let (sn, cs) = q[i].sin_cos();
                let (a, c) = match b.axis {
                    Axis::Y => (2, 0),
                    Axis::Z => (0, 1),
                };
                // Ry: x' = c x - s z, z' = s x + c z; Rz: x' = c x + s y, y' = -s x + c y.
                let ca = r.column(a).into_owned();
                let cc = r.column(c).into_owned();
                let (new_c, new_a) = match b.axis {
                    Axis::Y => (cc * cs - ca * sn, cc * sn + ca * cs),
                    Axis::Z => (cc * cs - ca * sn, ca * cs + cc * sn),
                };
                r.set_column(c, &new_c);
                r.set_column(a, &new_a);
            }
            k.origin[i] = o;
            k.axis[i] = match b.axis {
                Axis::Y => r.column(1).into_owned(),
                Axis::Z => r.column(2).into_owned(),
            };
            k.com[i] = o + r.column(2) * b.com_z;
            // R diag(d) R^T = sum_k d_k r_k r_k^T (r_k the columns of R), symmetric.
            let d = &b.inertia_diag;
            let mut iw = Matrix3::zeros();
            for c in 0..3 {
                if d[c] != 0.0 {
                    let col = r.column(c);
                    for a in 0..3 {
                        for bb in a..3 {
                            iw[(a, bb)] += d[c] * col[a] * col[bb];
                        }
                    }
                }
            }
            iw[(1, 0)] = iw[(0, 1)];
            iw[(2, 0)] = iw[(0, 2)];
            iw[(2, 1)] = iw[(1, 2)];
            k.inertia_world[i] = iw;
        }
        k
    }

    /// Joint-space mass matrix `M(q)` (composite form via body Jacobians, plus armature), kg m^2.
    pub fn mass_matrix_from(&self, k: &ChainKinematics) -> Matrix4<f64> {
        let mut m = Matrix4::from_diagonal(&Vector4::from(self.armature));
        for b in 0..4 {
            let mass = self.bodies[b].mass;
            let mut jv = [Vector3::zeros(); 4];
            if mass != 0.0 {
                for j in 0..=b {
                    jv[j] = k.axis[j].cross(&(k.com[b] - k.origin[j]));
                }
            }
            let iw = &k.inertia_world[b];
            for i in 0..=b {
                let iz = iw * k.axis[i];
                for j in 0..=i {
                    let v = mass * jv[i].dot(&jv[j]) + iz.dot(&k.axis[j]);
                    m[(i, j)] += v;
                    if i != j {
                        m[(j, i)] += v;
                    }
                }
            }
        }
        m
    }

    /// Mass matrix `M(q)` for the joint angles `q`, kg m^2.
    pub fn mass_matrix(&self, q: &[f64; 4]) -> Matrix4<f64> {
        self.mass_matrix_from(&self.kinematics(q))
    }

    /// Recursive Newton-Euler inverse dynamics: the joint torques
    /// `tau = M(q) qdd + C(q, qd) qd + g(q)` (N m) that produce the accelerations `qdd`
    /// (rad/s^2) at rates `qd` (rad/s). Gravity enters as the base acceleration `+g0 e_z`.
    pub fn rnea_from(&self, k: &ChainKinematics, qd: &[f64; 4], qdd: &[f64; 4]) -> [f64; 4] {
        let mut w = Vector3::zeros();
        let mut wd = Vector3::zeros();
        let mut a_o = Vector3::new(0.0, 0.0, self.gravity);
        let mut o_prev = Vector3::zeros();
        let mut f = [Vector3::zeros(); 4];
        let mut n = [Vector3::zeros(); 4];
        for i in 0..4 {
            let d = k.origin[i] - o_prev;
            a_o += wd.cross(&d) + w.cross(&w.cross(&d));
            let z = k.axis[i];
            let wz = w.cross(&z);
            w += z * qd[i];
            wd += z * qdd[i] + wz * qd[i];
            let rc = k.com[i] - k.origin[i];
            let a_c = a_o + wd.cross(&rc) + w.cross(&w.cross(&rc));
            let iw = &k.inertia_world[i];
            f[i] = a_c * self.bodies[i].mass;
            n[i] = iw * wd + w.cross(&(iw * w)) + rc.cross(&f[i]);
            o_prev = k.origin[i];
        }
        let mut tau = [0.0; 4];
        let mut fc = Vector3::zeros();
        let mut nc = Vector3::zeros();
        for i in (0..4).rev() {
            // Wrench of the subtree from body i outwards, moments about o_i.
            let d = if i < 3 {
                k.origin[i + 1] - k.origin[i]
            } else {
                Vector3::zeros()
            };
            nc = n[i] + nc + d.cross(&fc);
            fc += f[i];
            tau[i] = k.axis[i].dot(&nc) + self.armature[i] * qdd[i];
        }
        tau
    }

    /// [`Self::rnea_from`] for the joint angles `q`.
    pub fn rnea(&self, q: &[f64; 4], qd: &[f64; 4], qdd: &[f64; 4]) -> [f64; 4] {
        self.rnea_from(&self.kinematics(q), qd, qdd)
    }

    /// Gravity torques `g(q)` (the torques that hold the chain still), N m.
    pub fn gravity_torques(&self, q: &[f64; 4]) -> [f64; 4] {
        self.rnea(q, &[0.0; 4], &[0.0; 4])
    }

    /// Forward dynamics `qdd = M(q)^-1 (tau - C qd - g)`, rad/s^2, by Cholesky of M.
    pub fn forward_dynamics_from(
        &self,
        k: &ChainKinematics,
        qd: &[f64; 4],
        tau: &[f64; 4],
    ) -> Result<[f64; 4], SimError> {
        self.forward_dynamics_with_armature(k, qd, tau, &[0.0; 4])
    }

    /// Forward dynamics with `extra` added to the diagonal of M (kg m^2):
    /// `qdd = (M(q) + diag(extra))^-1 (tau - C qd - g)`.
    pub fn forward_dynamics_with_armature(
        &self,
        k: &ChainKinematics,
        qd: &[f64; 4],
        tau: &[f64; 4],
        extra: &[f64; 4],
    ) -> Result<[f64; 4], SimError> {
        let h = self.rnea_from(k, qd, &[0.0; 4]);
        let mut m = self.mass_matrix_from(k);
        for i in 0..4 {
            m[(i, i)] += extra[i];
        }
        let rhs = [tau[0] - h[0], tau[1] - h[1], tau[2] - h[2], tau[3] - h[3]];
        solve_spd4(&m, &rhs).ok_or(SimError::SingularMassMatrix)
    }

    /// Total mechanical energy `1/2 qd^T M qd + sum m_k g0 c_k.z`, J (potential zero at the shoulder height).
    pub fn energy(&self, q: &[f64; 4], qd: &[f64; 4]) -> f64 {
        let k = self.kinematics(q);
        let m = self.mass_matrix_from(&k);
        let v = Vector4::from(*qd);
        let kinetic = 0.5 * v.dot(&(m * v));
        let potential: f64 = (0..4)
            .map(|i| self.bodies[i].mass * self.gravity * k.com[i].z)
            .sum();
        kinetic + potential
    }

    /// End-effector (racket centre) position in S, m.
    pub fn racket_centre(&self, q: &[f64; 4]) -> [f64; 3] {
        let c = self.kinematics(q).com[3];
        let (s0, c0) = q[0].sin_cos();
        [c0 * c.x - s0 * c.y, s0 * c.x + c0 * c.y, c.z]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chain() -> Chain {
        Chain::new(&ChainParams::default(), GRAVITY_MPS2)
    }

    const POSES: [[f64; 4]; 4] = [
        [0.0, 0.514884, 0.513349, 0.0],
        [0.3, 1.2, 0.2, -0.7],
        [-0.9, -0.3, 1.4, 1.1],
        [1.3, 0.05, -0.4, 2.5],
    ];

    #[test]
    fn mass_matrix_two_ways() {
        // CRBA (Jacobian form) against RNEA columns M e_j (no gravity, no rates).
        let c = Chain::new(&ChainParams::default(), 0.0);
        for q in POSES {
            let m = c.mass_matrix(&q);
            for j in 0..4 {
                let mut e = [0.0; 4];
                e[j] = 1.0;
                let col = c.rnea(&q, &[0.0; 4], &e);
                for i in 0..4 {
                    assert!((m[(i, j)] - col[i]).abs() < 1e-12, "M[{i},{j}] at {q:?}");
                }
            }
            assert!(m.cholesky().is_some(), "M positive definite at {q:?}");
            assert!((m - m.transpose()).norm() < 1e-14);
        }
    }

    #[test]
    fn gravity_by_hand_and_fk() {
        let p = ChainParams::default();
        let c = chain();
        for q in POSES {
            let g = c.gravity_torques(&q);
            let (s1, s12) = (q[1].sin(), (q[1] + q[2]).sin());
            let g0 = GRAVITY_MPS2;
            let m_far = p.forearm_mass_kg * p.forearm_com_m + p.racket_mass_kg * p.racket_com_m;
            let g2 = g0 * m_far * s12;
            let g1 = g0
                * (p.upper_arm_mass_kg * p.upper_arm_com_m * s1
                    + (p.forearm_mass_kg + p.racket_mass_kg) * p.l1_m * s1)
                + g2;
            // Gravity pulls the tilted arm further forward: g = -dV/dq, tau_hold = -g ... sign:
            // holding torque equals dV/dq = -m g0 l sin(q) (V = m g0 l cos q).
            assert!((g[0]).abs() < 1e-12);
            assert!((g[1] + g1).abs() < 1e-12, "g1 {} vs {}", g[1], -g1);
            assert!((g[2] + g2).abs() < 1e-12, "g2 {} vs {}", g[2], -g2);
            assert!(g[3].abs() < 1e-12);
            let ee = c.racket_centre(&q);
            let r = p.l1_m * s1 + p.racket_com_m * s12;
            let z = p.l1_m * q[1].cos() + p.racket_com_m * (q[1] + q[2]).cos();
            assert!((ee[0] - q[0].cos() * r).abs() < 1e-12);
            assert!((ee[1] - q[0].sin() * r).abs() < 1e-12);
            assert!((ee[2] - z).abs() < 1e-12);
        }
    }

    #[test]
    fn inverse_of_forward_is_identity() {
        let c = chain();
        let qd = [0.7, -1.3, 2.1, 3.0];
        let tau = [0.4, -2.0, 1.5, 0.05];
        for q in POSES {
            let k = c.kinematics(&q);
            let qdd = c.forward_dynamics_from(&k, &qd, &tau).unwrap();
            let back = c.rnea_from(&k, &qd, &qdd);
            for i in 0..4 {
                assert!((back[i] - tau[i]).abs() < 1e-10);
            }
        }
    }

    #[test]
    fn power_balance() {
        // dE/dt = qd . tau for any torque: checks C against M by finite differences.
        let c = chain();
        let q = POSES[1];
        let qd = [0.7, -1.3, 2.1, 3.0];
        let tau = [0.4, -2.0, 1.5, 0.05];
        let k = c.kinematics(&q);
        let qdd = c.forward_dynamics_from(&k, &qd, &tau).unwrap();
        let h = 1e-6;
        let e = |s: f64| {
            let qs: [f64; 4] = std::array::from_fn(|i| q[i] + s * qd[i] + 0.5 * s * s * qdd[i]);
            let qds: [f64; 4] = std::array::from_fn(|i| qd[i] + s * qdd[i]);
            c.energy(&qs, &qds)
        };
        let de = (e(h) - e(-h)) / (2.0 * h);
        let p: f64 = (0..4).map(|i| qd[i] * tau[i]).sum();
        assert!((de - p).abs() < 1e-6, "dE/dt {de} vs power {p}");
    }
}
