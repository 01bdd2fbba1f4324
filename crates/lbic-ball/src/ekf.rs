//! Extended Kalman filter on the ball's position and velocity (the paper's EKF,
//! Sect. 3.4), fed with time-stamped position measurements (about 180 Hz).
//!
//! Model: `x = (p, v)`, prediction with [`BallModel::propagate`] (drag, gravity,
//! table bounce `v+ = Gamma v-` through the saltation Jacobian F), measurement
//! `z = H x + n`, `H = [I 0]`, `n ~ N(0, R)`, `R = r_m2 I`.
//!
//! Per step of length `dt` the process noise is
//! `Q = (dt f_ref) diag(q_pos I, q_vel I) + q_acc [[dt^3/3 I, dt^2/2 I], [dt^2/2 I, dt I]]`,
//! i.e. FACTS' per-sample values `q_pos = 1e-4`, `q_vel = 1e-2` at the reference
//! rate `f_ref = 180 Hz` plus an optional white-acceleration density `q_acc`; Q is
//! multiplied by `bounce_q_factor` (x50) on the step that contains a bounce and the
//! next one (two steps).
//!
//! Update: innovation `y = z - H x`, `S = H P H^T + R`, NIS `d2 = y^T S^-1 y`; gated
//! when `d2 > gate_chi2`; `K = P H^T S^-1`, `x += K y`, Joseph form
//! `P = (I - K H) P (I - K H)^T + K R K^T`.
//!
//! Track management: the first measurement is held; the second initialises
//! `p = z2`, `v = (z2 - z1)/dt - g dt/2 e_z`. A measurement more than
//! `new_ball_jump_m` (1 m) from the prediction starts a new ball; a gap of more
//! than `lost_after_missing` (20) nominal sample periods loses the ball; NaN or
//! non-increasing time stamps and non-finite positions are rejected with a
//! [`RejectReason`] and counted, leaving the state untouched.

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use serde::{Deserialize, Serialize};

use crate::error::ParamError;
use crate::model::BallModel;

/// Longest gap between measurements the filter may bridge, s ([`EkfParams::max_gap_s`]
/// is at most this): a ball flight lasts a second or two, so a longer gap is a lost ball.
pub const MAX_GAP_S: f64 = 1.0;

/// EKF settings: noise, gating and track rules (the motion model is a separate [`BallModel`],
/// given to [`Ekf::new`]). `Default` = the authors' filter (FACTS.md).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EkfParams {
    /// Position process noise per reference sample, m^2 (1e-4).
    pub q_pos_m2: f64,
    /// Velocity process noise per reference sample, (m/s)^2 (1e-2).
    pub q_vel_m2ps2: f64,
    /// Reference rate of the per-sample values, Hz (180).
    pub q_ref_rate_hz: f64,
    /// White-acceleration spectral density, m^2/s^3 (0 by default).
    pub q_acc_m2ps3: f64,
    /// Measurement noise variance per axis, m^2 (1e-4).
    pub r_m2: f64,
    /// Factor on Q for the steps around a bounce (50).
    pub bounce_q_factor: f64,
    /// Number of steps with inflated Q, the bounce step included (2).
    pub bounce_inflation_steps: u32,
    /// NIS gate (chi-square, 3 dof; 16.27 = 99.9 %).
    pub gate_chi2: f64,
    /// Consecutive gated measurements after which the track is restarted.
    pub max_consecutive_outliers: u32,
    /// Distance from the prediction beyond which a measurement is a new ball, m (1).
    pub new_ball_jump_m: f64,
    /// Missing nominal samples after which the ball is lost (20).
    pub lost_after_missing: u32,
    /// Nominal measurement rate, Hz (180), for the loss criterion.
    pub nominal_rate_hz: f64,
}

impl Default for EkfParams {
    fn default() -> Self {
        Self {
            q_pos_m2: 1e-4,
            q_vel_m2ps2: 1e-2,
            q_ref_rate_hz: 180.0,
            q_acc_m2ps3: 0.0,
            r_m2: 1e-4,
            bounce_q_factor: 50.0,
            bounce_inflation_steps: 2,
            gate_chi2: 16.27,
            max_consecutive_outliers: 8,
            new_ball_jump_m: 1.0,
            lost_after_missing: 20,
            nominal_rate_hz: 180.0,
        }
    }
}

impl EkfParams {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ParamError> {
        let nonneg = |v: f64| v.is_finite() && v >= 0.0;
        ParamError::check(
            nonneg(self.q_pos_m2),
            "ekf.q_pos_m2",
            self.q_pos_m2,
            "finite, >= 0",
        )?;
        ParamError::check(
            nonneg(self.q_vel_m2ps2),
            "ekf.q_vel_m2ps2",
            self.q_vel_m2ps2,
            "finite, >= 0",
        )?;
        ParamError::check(
            self.q_ref_rate_hz.is_finite() && self.q_ref_rate_hz > 0.0,
            "ekf.q_ref_rate_hz",
            self.q_ref_rate_hz,
            "> 0",
        )?;
        ParamError::check(
            nonneg(self.q_acc_m2ps3),
            "ekf.q_acc_m2ps3",
            self.q_acc_m2ps3,
            "finite, >= 0",
        )?;
        ParamError::check(
            self.r_m2.is_finite() && self.r_m2 > 0.0,
            "ekf.r_m2",
            self.r_m2,
            "> 0",
        )?;
        ParamError::check(
            self.bounce_q_factor.is_finite() && self.bounce_q_factor >= 1.0,
            "ekf.bounce_q_factor",
            self.bounce_q_factor,
            ">= 1",
        )?;
        ParamError::check(
            self.gate_chi2.is_finite() && self.gate_chi2 > 0.0,
            "ekf.gate_chi2",
            self.gate_chi2,
            "> 0",
        )?;
        ParamError::check(
            self.new_ball_jump_m.is_finite() && self.new_ball_jump_m > 0.0,
            "ekf.new_ball_jump_m",
            self.new_ball_jump_m,
            "> 0",
        )?;
        ParamError::check(
            self.lost_after_missing >= 1,
            "ekf.lost_after_missing",
            f64::from(self.lost_after_missing),
            ">= 1",
        )?;
        ParamError::check(
            self.nominal_rate_hz.is_finite() && self.nominal_rate_hz > 0.0,
            "ekf.nominal_rate_hz",
            self.nominal_rate_hz,
            "> 0",
        )?;
        ParamError::check(
            self.max_gap_s() <= MAX_GAP_S,
            "ekf.lost_after_missing / ekf.nominal_rate_hz",
            self.max_gap_s(),
            "at most 1 s (the longest gap the filter bridges, MAX_GAP_S)",
        )
    }

    /// Longest accepted gap between measurements, s: `lost_after_missing / nominal_rate_hz`.
    pub fn max_gap_s(&self) -> f64 {
        f64::from(self.lost_after_missing) / self.nominal_rate_hz
    }

    /// Process noise of one step of `dt_s`, optionally inflated.
    pub fn process_noise(&self, dt_s: f64, inflated: bool) -> Matrix6<f64> {
        let mut q = Matrix6::zeros();
        let s = dt_s * self.q_ref_rate_hz;
        let (a, b, c) = (dt_s.powi(3) / 3.0, dt_s * dt_s / 2.0, dt_s);
        for i in 0..3 {
            q[(i, i)] = s * self.q_pos_m2 + self.q_acc_m2ps3 * a;
            q[(i + 3, i + 3)] = s * self.q_vel_m2ps2 + self.q_acc_m2ps3 * c;
            q[(i, i + 3)] = self.q_acc_m2ps3 * b;
            q[(i + 3, i)] = self.q_acc_m2ps3 * b;
        }
        if inflated {
            q * self.bounce_q_factor
        } else {
            q
        }
    }
}

/// Why a measurement was rejected (the state is left unchanged).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum RejectReason {
    /// The time stamp is NaN or infinite.
    NonFiniteTime,
    /// A position component is NaN or infinite.
    NonFinitePosition,
    /// The time stamp is not after the last accepted one.
    TimeNotIncreasing {
        /// The rejected stamp, s.
        t_s: f64,
        /// The last accepted stamp, s.
        last_t_s: f64,
    },
    /// The normalised innovation exceeded the gate.
    Outlier {
        /// Its NIS.
        nis: f64,
    },
}

/// Why the track was restarted at this measurement.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum ReinitReason {
    /// The measurement jumped more than `new_ball_jump_m` from the prediction.
    NewBall {
        /// Distance to the prediction, m.
        jump_m: f64,
    },
    /// No accepted measurement for longer than `max_gap_s`.
    LongGap {
        /// The gap, s.
        gap_s: f64,
    },
    /// Too many consecutive outliers.
    Diverged,
}

/// What one call of [`Ekf::update`] did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum UpdateOutcome {
    /// Measurement fused; its NIS.
    Accepted {
        /// Normalised innovation squared (expected value 3).
        nis: f64,
    },
    /// First measurement of a track held until the second arrives.
    Pending,
    /// Track initialised from two measurements.
    Initialised,
    /// The track was restarted; the measurement is held as the first of the new track.
    Restarted(ReinitReason),
    /// Measurement rejected.
    Rejected(RejectReason),
}

/// Counters of what the filter did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct EkfCounts {
    /// Measurements fused.
    pub accepted: u64,
    /// Rejected: NaN/inf time.
    pub rejected_non_finite_time: u64,
    /// Rejected: NaN/inf position.
    pub rejected_non_finite_position: u64,
    /// Rejected: time not increasing.
    pub rejected_time_not_increasing: u64,
    /// Rejected: gated outlier.
    pub rejected_outlier: u64,
    /// Restarts for a new ball.
    pub restarts_new_ball: u64,
    /// Restarts after a long gap.
    pub restarts_gap: u64,
    /// Restarts after consecutive outliers.
    pub restarts_diverged: u64,
    /// Bounces predicted through.
    pub bounces: u64,
}

impl EkfCounts {
    /// All rejected measurements.
    pub fn rejected(&self) -> u64 {
        self.rejected_non_finite_time
            + self.rejected_non_finite_position
            + self.rejected_time_not_increasing
            + self.rejected_outlier
    }
}

/// Phase of the track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TrackPhase {
    /// No measurement yet.
    Empty,
    /// One measurement held.
    Pending {
        /// Its time, s.
        t_s: f64,
        /// Its position, m.
        z: Vector3<f64>,
    },
    /// Tracking: `x`, `p` valid at `t_s`.
    Tracking,
}

/// Mutable state of the EKF (plain data; copy it to snapshot).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EkfState {
    /// Track phase.
    pub phase: TrackPhase,
    /// Estimate (p, v) at `t_s`.
    pub x: Vector6<f64>,
    /// Covariance of `x`.
    pub p: Matrix6<f64>,
    /// Time of the estimate (last accepted measurement), s.
    pub t_s: f64,
    /// Time of the last accepted or held measurement, s (for the monotonic check).
    pub last_t_s: f64,
    /// Time of the last bounce predicted through by this track, s.
    pub last_bounce_t_s: Option<f64>,
    /// Steps of inflated Q still to apply.
    pub inflate_left: u32,
    /// Consecutive gated measurements.
    pub consecutive_outliers: u32,
    /// NIS of the last accepted measurement.
    pub last_nis: f64,
    /// Counters.
    pub counts: EkfCounts,
}

impl Default for EkfState {
    fn default() -> Self {
        Self {
            phase: TrackPhase::Empty,
            x: Vector6::zeros(),
            p: Matrix6::identity(),
            t_s: f64::NEG_INFINITY,
            last_t_s: f64::NEG_INFINITY,
            last_bounce_t_s: None,
            inflate_left: 0,
            consecutive_outliers: 0,
            last_nis: 0.0,
            counts: EkfCounts::default(),
        }
    }
}

impl EkfState {
    /// True when `x`, `p` hold a track estimate.
    pub fn is_tracking(&self) -> bool {
        self.phase == TrackPhase::Tracking
    }

    /// True when the current track has bounced on the table.
    pub fn has_bounced(&self) -> bool {
        self.last_bounce_t_s.is_some()
    }
}

/// The ball EKF: its settings and its motion model, both validated (the state lives in
/// [`EkfState`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ekf {
    params: EkfParams,
    model: BallModel,
}

impl Ekf {
    /// Validates the filter's settings and its motion model.
    pub fn new(params: EkfParams, model: BallModel) -> Result<Self, ParamError> {
        params.validate()?;
        model.validate()?;
        Ok(Self { params, model })
    }

    /// The settings.
    pub fn params(&self) -> &EkfParams {
        &self.params
    }

    /// The motion model.
    pub fn model(&self) -> &BallModel {
        &self.model
    }

    /// Mean and covariance predicted to `t_s` from a tracking state (no mutation),
    /// with the bounce time if one lies in between.
    pub fn predict_to(&self, st: &EkfState, t_s: f64) -> (Vector6<f64>, Matrix6<f64>, Option<f64>) {
        let dt = t_s - st.t_s;
        if dt.is_nan() || dt <= 0.0 {
            return (st.x, st.p, None);
        }
        let step = self.model.propagate(&st.x, st.t_s, dt);
        let bounced = step.bounce_t_s.is_some();
        let q = self
            .params
            .process_noise(dt, bounced || st.inflate_left > 0);
        let p = step.f * st.p * step.f.transpose() + q;
        (step.x, 0.5 * (p + p.transpose()), step.bounce_t_s)
    }

    fn hold_first(&self, st: &mut EkfState, t_s: f64, z: Vector3<f64>) {
        st.phase = TrackPhase::Pending { t_s, z };
        st.last_t_s = t_s;
        st.last_bounce_t_s = None;
        st.inflate_left = 0;
        st.consecutive_outliers = 0;
    }

    /// Processes one measurement `z_m` taken at `t_s` (the camera's time stamp, s).
    /// Rate: every vision sample (about 180 Hz); cost one 6x6 propagation and a
    /// 3x3 solve. Never panics; rejected measurements leave the state unchanged.
    pub fn update(&self, st: &mut EkfState, t_s: f64, z_m: [f64; 3]) -> UpdateOutcome {
        if !t_s.is_finite() {
            st.counts.rejected_non_finite_time += 1;
            return UpdateOutcome::Rejected(RejectReason::NonFiniteTime);
        }
        if !z_m.iter().all(|v| v.is_finite()) {
            st.counts.rejected_non_finite_position += 1;
            return UpdateOutcome::Rejected(RejectReason::NonFinitePosition);
        }
        if t_s <= st.last_t_s {
            st.counts.rejected_time_not_increasing += 1;
            return UpdateOutcome::Rejected(RejectReason::TimeNotIncreasing {
                t_s,
                last_t_s: st.last_t_s,
            });
        }
        let z = Vector3::new(z_m[0], z_m[1], z_m[2]);
        let pr = &self.params;
        match st.phase {
            TrackPhase::Empty => {
                self.hold_first(st, t_s, z);
                UpdateOutcome::Pending
            }
            TrackPhase::Pending { t_s: t1, z: z1 } => {
                let dt = t_s - t1;
                if dt > pr.max_gap_s() || (z - z1).norm() > pr.new_ball_jump_m {
                    self.hold_first(st, t_s, z);
                    return UpdateOutcome::Pending;
                }
                let g = self.model.flight.g_mps2;
                let v = (z - z1) / dt - Vector3::new(0.0, 0.0, 0.5 * g * dt);
                st.x = Vector6::new(z.x, z.y, z.z, v.x, v.y, v.z);
                let r = pr.r_m2;
                let mut p = Matrix6::zeros();
                for i in 0..3 {
                    p[(i, i)] = r;
                    p[(i, i + 3)] = r / dt;
                    p[(i + 3, i)] = r / dt;
                    p[(i + 3, i + 3)] =
                        2.0 * r / (dt * dt) + pr.process_noise(dt, false)[(i + 3, i + 3)];
                }
                st.p = p;
                st.t_s = t_s;
                st.last_t_s = t_s;
                st.phase = TrackPhase::Tracking;
                UpdateOutcome::Initialised
            }
            TrackPhase::Tracking => {
                let gap = t_s - st.t_s;
                if gap > pr.max_gap_s() {
                    st.counts.restarts_gap += 1;
                    self.hold_first(st, t_s, z);
                    return UpdateOutcome::Restarted(ReinitReason::LongGap { gap_s: gap });
                }
                let (x_pred, p_pred, bounce) = self.predict_to(st, t_s);
                let y = z - Vector3::new(x_pred[0], x_pred[1], x_pred[2]);
                if y.norm() > pr.new_ball_jump_m {
                    st.counts.restarts_new_ball += 1;
                    self.hold_first(st, t_s, z);
                    return UpdateOutcome::Restarted(ReinitReason::NewBall { jump_m: y.norm() });
                }
                let s =
                    p_pred.fixed_view::<3, 3>(0, 0).into_owned() + Matrix3::identity() * pr.r_m2;
                let Some(s_inv) = s.try_inverse() else {
                    st.counts.restarts_diverged += 1;
                    self.hold_first(st, t_s, z);
                    return UpdateOutcome::Restarted(ReinitReason::Diverged);
                };
                let nis = (y.transpose() * s_inv * y)[(0, 0)];
                if nis.is_nan() || nis > pr.gate_chi2 {
                    st.consecutive_outliers += 1;
                    if st.consecutive_outliers > pr.max_consecutive_outliers {
                        st.counts.restarts_diverged += 1;
                        self.hold_first(st, t_s, z);
                        return UpdateOutcome::Restarted(ReinitReason::Diverged);
                    }
                    st.counts.rejected_outlier += 1;
                    return UpdateOutcome::Rejected(RejectReason::Outlier { nis });
                }
                // Kalman gain K = P H^T S^-1 (6x3).
                let pht = p_pred.fixed_view::<6, 3>(0, 0).into_owned();
                let k = pht * s_inv;
                let x_new = x_pred + k * y;
                let mut ikh = Matrix6::identity();
                ikh.fixed_view_mut::<6, 3>(0, 0).sub_assign(&k);
                let p_new = ikh * p_pred * ikh.transpose() + k * k.transpose() * pr.r_m2;
                if !x_new.iter().chain(p_new.iter()).all(|v| v.is_finite()) {
                    st.counts.restarts_diverged += 1;
                    self.hold_first(st, t_s, z);
                    return UpdateOutcome::Restarted(ReinitReason::Diverged);
                }
                if let Some(tb) = bounce {
                    st.last_bounce_t_s = Some(tb);
                    st.counts.bounces += 1;
                    st.inflate_left = pr.bounce_inflation_steps.saturating_sub(1);
                } else {
                    st.inflate_left = st.inflate_left.saturating_sub(1);
                }
                st.x = x_new;
                st.p = 0.5 * (p_new + p_new.transpose());
                st.t_s = t_s;
                st.last_t_s = t_s;
                st.consecutive_outliers = 0;
                st.last_nis = nis;
                st.counts.accepted += 1;
                UpdateOutcome::Accepted { nis }
            }
        }
    }
}

use std::ops::SubAssign;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn process_noise_is_inflated_on_the_bounce_step_and_the_next() {
        let params = EkfParams::default();
        let model = BallModel::default();
        let ekf = Ekf::new(params, model).unwrap();
        let dt = 1.0 / 180.0;
        let q = params.process_noise(dt, false);
        assert!((q[(0, 0)] - 1e-4).abs() < 1e-15 && (q[(3, 3)] - 1e-2).abs() < 1e-15);
        // A ball 5 mm above the bounce plane falling at 3 m/s bounces in the next step.
        let zc = model.bounce_plane_z_m();
        let mut st = EkfState::default();
        let mut t = 0.0;
        let mut z = zc + 0.05;
        let mut outcomes = Vec::new();
        for _ in 0..8 {
            outcomes.push(ekf.update(&mut st, t, [0.2, 1.0, z]));
            let before = st;
            t += dt;
            z -= 3.0 * dt;
            if z < zc {
                z = 2.0 * zc - z;
            }
            if st.is_tracking() {
                let (_, p_pred, bounce) = ekf.predict_to(&before, t);
                let step = model.propagate(&before.x, before.t_s, dt);
                let plain = step.f * before.p * step.f.transpose();
                let added = (p_pred - plain)[(3, 3)];
                let inflated = bounce.is_some() || before.inflate_left > 0;
                let expect = if inflated { 50.0 * 1e-2 } else { 1e-2 };
                assert!(
                    (added - expect).abs() < 1e-9,
                    "added {added}, expected {expect}"
                );
            }
        }
        assert!(st.counts.bounces == 1 && st.has_bounced(), "{outcomes:?}");
    }
}
