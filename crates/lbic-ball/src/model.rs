//! The filter's motion model on the 6-vector `x = (p, v)` (the paper's state zeta):
//! `dp/dt = v`, `dv/dt = -kd |v| v - g e_z` (spin neglected as in the paper), with the
//! table impact `v+ = Gamma v-`, `p+ = p-` at the located bounce time, and the
//! step's state-transition Jacobian (through the bounce via the saltation matrix).

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use serde::{Deserialize, Serialize};

use crate::error::ParamError;
use crate::flight::{BallState, locate_root, rk4_step};
use crate::params::{FlightParams, ImpactModel, TableGeometry};

/// Longest interval [`BallModel::try_propagate`] integrates, s: a ball flight lasts a
/// second or two, so a longer interval is a wrong time stamp (or a wrong unit).
pub const MAX_PROPAGATION_S: f64 = 10.0;

/// Smallest allowed [`BallModel::max_step_s`], s (bounds the sub-steps of one interval
/// to `MAX_PROPAGATION_S / MIN_STEP_S` = 1e6).
pub const MIN_STEP_S: f64 = 1e-5;

/// Most sub-steps [`BallModel::propagate`] takes for one interval (whatever its length).
pub const MAX_SUBSTEPS: usize = 1_000_000;

/// Why [`BallModel::try_propagate`] refused an interval.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum PropagationError {
    /// The start time or the interval is NaN or infinite.
    #[error("ball propagation from t = {t_s} s over {dt_s} s: time not finite")]
    NonFiniteTime {
        /// Start time, s.
        t_s: f64,
        /// Interval, s.
        dt_s: f64,
    },
    /// The interval is negative or longer than [`MAX_PROPAGATION_S`].
    #[error(
        "ball propagation over {dt_s} s: the interval must be in [0, {max_s}] s (a ball flight lasts seconds; time stamps in another unit?)"
    )]
    IntervalOutOfRange {
        /// Interval, s.
        dt_s: f64,
        /// [`MAX_PROPAGATION_S`].
        max_s: f64,
    },
}

/// Motion model of the EKF and of the apex prediction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BallModel {
    /// Flight model (spin is zero in this model, so `km` has no effect).
    pub flight: FlightParams,
    /// Table geometry (the bounce plane is `top_z_m + radius_m` for the ball centre).
    pub table: TableGeometry,
    /// Table impact.
    pub impact: ImpactModel,
    /// Longest internal integration step, s (default 0.005).
    pub max_step_s: f64,
    /// A descending estimate found up to this far below the bounce plane bounces
    /// at once (a filter update can push it slightly below), m (default 0.02).
    pub max_penetration_m: f64,
}

impl Default for BallModel {
    fn default() -> Self {
        Self {
            flight: FlightParams::default(),
            table: TableGeometry::default(),
            impact: ImpactModel::default(),
            max_step_s: 0.005,
            max_penetration_m: 0.02,
        }
    }
}

/// Result of propagating the model over an interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelStep {
    /// State at the end of the interval.
    pub x: Vector6<f64>,
    /// Jacobian `d x_end / d x_start`.
    pub f: Matrix6<f64>,
    /// Time (absolute, s) of a table bounce inside the interval, if any.
    pub bounce_t_s: Option<f64>,
}

/// Splits `x` into a spin-free [`BallState`].
pub fn to_state(x: &Vector6<f64>) -> BallState {
    BallState::new(
        Vector3::new(x[0], x[1], x[2]),
        Vector3::new(x[3], x[4], x[5]),
    )
}

/// Joins position and velocity of `s` into `x`.
pub fn from_state(s: &BallState) -> Vector6<f64> {
    Vector6::new(s.p.x, s.p.y, s.p.z, s.v.x, s.v.y, s.v.z)
}

impl BallModel {
    /// Validates all parts.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.flight.validate()?;
        self.table.validate()?;
        self.impact.validate()?;
        ParamError::check(
            self.max_step_s.is_finite() && self.max_step_s >= MIN_STEP_S && self.max_step_s <= 0.05,
            "model.max_step_s",
            self.max_step_s,
            "in [1e-5, 0.05] s",
        )
    }

    /// Height of the ball centre at table contact, m.
    pub fn bounce_plane_z_m(&self) -> f64 {
        self.table.top_z_m + self.flight.radius_m
    }

    /// Time derivative `(v, -kd |v| v - g e_z)`.
    pub fn derivative(&self, x: &Vector6<f64>) -> Vector6<f64> {
        let v = Vector3::new(x[3], x[4], x[5]);
        let a = -self.flight.kd_per_m * v.norm() * v - Vector3::new(0.0, 0.0, self.flight.g_mps2);
        Vector6::new(v.x, v.y, v.z, a.x, a.y, a.z)
    }

    /// Continuous-time Jacobian `A = [[0, I], [0, -kd (|v| I + v v^T / |v|)]]`.
    pub fn jacobian_continuous(&self, v: &Vector3<f64>) -> Matrix6<f64> {
        let mut a = Matrix6::zeros();
        a.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&Matrix3::identity());
        let n = v.norm();
        let dv = if n > 1e-12 {
            -self.flight.kd_per_m * (Matrix3::identity() * n + v * v.transpose() / n)
        } else {
            Matrix3::zeros()
        };
        a.fixed_view_mut::<3, 3>(3, 3).copy_from(&dv);
        a
    }

    /// Flight-only transition Jacobian over `h` at mid-interval velocity `v_mid`:
    /// `exp(A h)` to third order.
    fn flight_jacobian(&self, v_mid: &Vector3<f64>, h: f64) -> Matrix6<f64> {
        let a = self.jacobian_continuous(v_mid) * h;
        let a2 = a * a;
        Matrix6::identity() + a + a2 * 0.5 + a2 * a / 6.0
    }

    /// One RK4 sub-step without contact, with its Jacobian.
    fn free_substep(&self, x: &Vector6<f64>, h: f64) -> (Vector6<f64>, Matrix6<f64>) {
        let s = to_state(x);
        let mid = rk4_step(&s, 0.5 * h, &self.flight);
        let end = rk4_step(&s, h, &self.flight);
        (from_state(&end), self.flight_jacobian(&mid.v, h))
    }

    /// Saltation matrix of the bounce at `x-` (before) / `x+` (after):
    /// `S = J + (f+ - J f-) e_pz^T / vz-` with `J = diag(I, Gamma)`.
    pub fn saltation(&self, x_minus: &Vector6<f64>, x_plus: &Vector6<f64>) -> Matrix6<f64> {
        let mut j = Matrix6::identity();
        j.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&self.impact.gamma_matrix());
        let fm = self.derivative(x_minus);
        let fp = self.derivative(x_plus);
        let vz = x_minus[5];
        if vz.abs() < 1e-9 {
            return j;
        }
        let corr = (fp - j * fm) / vz;
        let mut s = j;
        for r in 0..6 {
            s[(r, 2)] += corr[r];
        }
        s
    }

    /// Applies the bounce to a state at contact.
    pub fn bounce(&self, x: &Vector6<f64>) -> Vector6<f64> {
        let v = self.impact.gamma_matrix() * Vector3::new(x[3], x[4], x[5]);
        Vector6::new(x[0], x[1], x[2], v.x, v.y, v.z)
    }

    /// [`Self::propagate`] for a finite interval in `[0, MAX_PROPAGATION_S]` from a finite
    /// time; any other interval is refused with a [`PropagationError`].
    pub fn try_propagate(
        &self,
        x: &Vector6<f64>,
        t_s: f64,
        dt_s: f64,
    ) -> Result<ModelStep, PropagationError> {
        if !(t_s.is_finite() && dt_s.is_finite()) {
            return Err(PropagationError::NonFiniteTime { t_s, dt_s });
        }
        if !(0.0..=MAX_PROPAGATION_S).contains(&dt_s) {
            return Err(PropagationError::IntervalOutOfRange {
                dt_s,
                max_s: MAX_PROPAGATION_S,
            });
        }
        Ok(self.propagate(x, t_s, dt_s))
    }

    /// Propagates `x` from `t_s` by `dt_s` (sub-steps of at most `max_step_s`), bouncing
    /// on the table at the located contact time (only when descending and over the
    /// table). Returns the end state, the Jacobian and the bounce time. Rate: called once
    /// per measurement (180 Hz) by the EKF.
    ///
    /// The number of sub-steps is capped at [`MAX_SUBSTEPS`], so any interval returns
    /// promptly; beyond [`MAX_PROPAGATION_S`] (or with a non-finite interval) the result
    /// is meaningless: use [`Self::try_propagate`] to have such an interval refused.
    pub fn propagate(&self, x: &Vector6<f64>, t_s: f64, dt_s: f64) -> ModelStep {
        // `as usize` saturates (NaN -> 0), so the count is always in 1..=MAX_SUBSTEPS.
        let n = ((dt_s / self.max_step_s).ceil() as usize).clamp(1, MAX_SUBSTEPS);
        let h = dt_s / n as f64;
        let zc = self.bounce_plane_z_m();
        let mut cur = *x;
        let mut f = Matrix6::identity();
        let mut bounce_t_s = None;
        let mut t = t_s;
        for _ in 0..n {
            let (next, fs) = self.free_substep(&cur, h);
            let g0 = cur[2] - zc;
            let g1 = next[2] - zc;
            let crossing = g0 > -1e-9 && g1 < 0.0;
            let penetrated = g0 <= -1e-9 && g0 > -self.max_penetration_m && cur[5] < 0.0;
            if (crossing || penetrated) && bounce_t_s.is_none() {
                let tau = if crossing {
                    let s0 = to_state(&cur);
                    locate_root(
                        |u| rk4_step(&s0, u, &self.flight).p.z - zc,
                        0.0,
                        h,
                        g0.max(f64::MIN_POSITIVE),
                        g1,
                        1e-10,
                    )
                } else {
                    0.0
                };
                let (before, f1) = if tau > 0.0 {
                    self.free_substep(&cur, tau)
                } else {
                    (cur, Matrix6::identity())
                };
                if self.table.over_table(before[0], before[1]) && before[5] < 0.0 {
                    let after = self.bounce(&before);
                    let sal = self.saltation(&before, &after);
                    let (end, f2) = self.free_substep(&after, h - tau);
                    f = f2 * sal * f1 * f;
                    cur = end;
                    bounce_t_s = Some(t + tau);
                    t += h;
                    continue;
                }
            }
            f = fs * f;
            cur = next;
            t += h;
        }
        ModelStep {
            x: cur,
            f,
            bounce_t_s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn num_jac(m: &BallModel, x: &Vector6<f64>, dt: f64) -> Matrix6<f64> {
        let mut j = Matrix6::zeros();
        for c in 0..6 {
            let e = 1e-6;
            let mut xp = *x;
            xp[c] += e;
            let mut xm = *x;
            xm[c] -= e;
            let d = (m.propagate(&xp, 0.0, dt).x - m.propagate(&xm, 0.0, dt).x) / (2.0 * e);
            j.set_column(c, &d);
        }
        j
    }

    #[test]
    fn jacobian_matches_finite_differences_with_and_without_bounce() {
        let m = BallModel::default();
        let free = Vector6::new(0.3, 2.0, 1.1, 0.4, -4.5, 1.0);
        let st = m.propagate(&free, 0.0, 0.02);
        assert!(st.bounce_t_s.is_none());
        assert!((st.f - num_jac(&m, &free, 0.02)).abs().max() < 1e-5);
        // Ball 1 cm above the bounce plane, falling: bounces within 20 ms.
        let fall = Vector6::new(0.3, 1.0, m.bounce_plane_z_m() + 0.01, 0.4, -4.5, -2.0);
        let st = m.propagate(&fall, 0.0, 0.02);
        assert!(st.bounce_t_s.is_some());
        let err = (st.f - num_jac(&m, &fall, 0.02)).abs().max();
        assert!(err < 1e-4, "saltation Jacobian off by {err}");
    }
}

#[cfg(test)]
mod bound_tests {
    use super::*;

    #[test]
    fn long_or_non_finite_intervals_are_refused_and_never_hang() {
        let m = BallModel::default();
        let x = Vector6::new(0.3, 2.0, 1.1, 0.4, -4.5, 1.0);
        for dt in [5555.0, 1e300, f64::MAX, -0.01, 10.0 + 1e-9] {
            let e = m.try_propagate(&x, 0.0, dt).unwrap_err();
            assert!(
                matches!(e, PropagationError::IntervalOutOfRange { .. }),
                "{dt}: {e}"
            );
            assert!(e.to_string().contains("[0, 10] s"), "{e}");
        }
        for (t, dt) in [(0.0, f64::NAN), (0.0, f64::INFINITY), (f64::NAN, 0.01)] {
            assert!(matches!(
                m.try_propagate(&x, t, dt),
                Err(PropagationError::NonFiniteTime { .. })
            ));
        }
        // The unchecked form returns (capped sub-steps) instead of looping for ages.
        for dt in [1e300, f64::INFINITY, f64::NAN] {
            let _ = m.propagate(&x, 0.0, dt);
        }
        // In range: the same numbers as the unchecked form.
        let a = m.try_propagate(&x, 0.0, 0.02).unwrap();
        assert_eq!(a, m.propagate(&x, 0.0, 0.02));
    }

    #[test]
    fn max_step_has_a_lower_bound() {
        let m = BallModel {
            max_step_s: 1e-300,
            ..BallModel::default()
        };
        let e = m.validate().unwrap_err();
        assert_eq!(e.field, "model.max_step_s");
    }
}
