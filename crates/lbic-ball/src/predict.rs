//! Interception-point prediction (the paper's Sect. 3.1/3.4): from a filter state,
//! roll the motion model forward through the first table bounce and return the
//! apex after it (`vz = 0` going down), the time to it, and their uncertainty.
//!
//! Uncertainty by the cubature (spherical) rule: the 2n = 12 points
//! `x +- sqrt(n) L e_i` (`P = L L^T`, Cholesky) are rolled forward too; the apex
//! covariance and the time variance are their sample moments with weights 1/(2n).
//! Points that find no apex (they miss the table) are counted, not used.
//!
//! Cost: 13 roll-outs of about 0.3-0.6 s at `dt_s` = 2 ms (RK4, ~250 steps each,
//! no Jacobians): about 0.22 ms per call in a release build on this machine
//! (1.3 % of a 60 Hz period; 17 us without the uncertainty), see
//! `examples/bench_predict.rs`. One call of [`predict_apex`] is "one 60 Hz prediction".

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use serde::{Deserialize, Serialize};

use crate::apex::{NoApex, apex_of_flight};
use crate::error::ParamError;
use crate::flight::{BallState, locate_root, rk4_step};
use crate::model::{BallModel, from_state, to_state};

/// Prediction settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PredictParams {
    /// Integration step of the roll-out, s (0.002).
    pub dt_s: f64,
    /// Longest roll-out, s (2.0).
    pub horizon_s: f64,
    /// Propagate the covariance with cubature points (true).
    pub with_uncertainty: bool,
}

impl Default for PredictParams {
    fn default() -> Self {
        Self {
            dt_s: 0.002,
            horizon_s: 2.0,
            with_uncertainty: true,
        }
    }
}

impl PredictParams {
    /// Checks the step and horizon.
    pub fn validate(&self) -> Result<(), ParamError> {
        ParamError::check(
            self.dt_s.is_finite() && self.dt_s >= 1e-5 && self.dt_s <= 0.02,
            "predict.dt_s",
            self.dt_s,
            "in [1e-5, 0.02] s",
        )?;
        ParamError::check(
            self.horizon_s.is_finite() && self.horizon_s > 0.0 && self.horizon_s <= 10.0,
            "predict.horizon_s",
            self.horizon_s,
            "in (0, 10]",
        )
    }
}

/// The predicted interception point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ApexPrediction {
    /// Apex position after the first bounce, m (frame of the filter).
    pub apex_m: [f64; 3],
    /// Time of the apex, s (clock of the filter).
    pub t_apex_s: f64,
    /// Velocity at the apex, m/s (vz = 0).
    pub apex_v_mps: [f64; 3],
    /// Time of the bounce before the apex, s (`None` if the state was already past it).
    pub bounce_t_s: Option<f64>,
    /// Bounce position, m.
    pub bounce_m: Option<[f64; 3]>,
    /// Apex covariance, m^2 (zero without uncertainty).
    pub apex_cov_m2: [[f64; 3]; 3],
    /// Standard deviation of the apex time, s.
    pub t_apex_sd_s: f64,
    /// Cubature points that found no apex.
    pub points_without_apex: u32,
}

/// Why no apex was predicted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PredictError {
    /// The state is not finite.
    #[error("state is not finite")]
    NonFiniteState,
    /// The ball had bounced and is already past its apex.
    #[error("the ball is already past the apex after the bounce")]
    PastApex,
    /// No bounce on the table within the horizon (the ball misses the table).
    #[error("no table bounce within the {horizon_s} s horizon")]
    NoBounce {
        /// The horizon, s.
        horizon_s: f64,
    },
    /// Bounced but no apex within the horizon.
    #[error("no apex within the {horizon_s} s horizon")]
    NoApex {
        /// The horizon, s.
        horizon_s: f64,
    },
    /// Invalid parameters.
    #[error("invalid prediction parameters: {0}")]
    Params(ParamError),
}

/// Apex of one roll-out: (time, state at apex, bounce time and position).
type Rollout = (f64, Vector6<f64>, Option<(f64, Vector3<f64>)>);

/// Rolls `x` at `t_s` forward; `bounced` says the ball is already after the bounce.
/// Returns the first apex after a bounce: the model's flight up to the bounce on its
/// table (Gamma), then [`crate::apex::apex_of_flight`] with the steps left.
pub fn rollout_to_apex(
    model: &BallModel,
    x: &Vector6<f64>,
    t_s: f64,
    bounced: bool,
    pp: &PredictParams,
) -> Result<Rollout, PredictError> {
    if !x.iter().all(|v| v.is_finite()) {
        return Err(PredictError::NonFiniteState);
    }
    if bounced && x[5] <= 0.0 {
        return Err(PredictError::PastApex);
    }
    // Lean roll-out (no Jacobians): RK4 steps of the spin-free model, the bounce
    // located inside its step as in `BallModel::propagate`.
    let fl = model.flight;
    let zc = model.bounce_plane_z_m();
    let gamma = model.impact.gamma_matrix();
    let mut cur = to_state(x);
    let mut t = t_s;
    let n = (pp.horizon_s / pp.dt_s).ceil() as usize;
    let after_bounce =
        |start: &BallState, t: f64, steps: usize, bounce: Option<(f64, Vector3<f64>)>| {
            match apex_of_flight(&fl, start, t, pp.dt_s, steps) {
                Ok((t_apex, apex)) => Ok((t_apex, from_state(&apex), bounce)),
                Err(NoApex::NonFinite) => Err(PredictError::NonFiniteState),
                Err(NoApex::NotWithinSteps) => Err(PredictError::NoApex {
                    horizon_s: pp.horizon_s,
                }),
            }
        };
    if bounced {
        return after_bounce(&cur, t, n, None);
    }
    for i in 0..n {
        let next = rk4_step(&cur, pp.dt_s, &fl);
        let (g0, g1) = (cur.p.z - zc, next.p.z - zc);
        let crossing = g0 > -1e-9 && g1 < 0.0;
        let penetrated = g0 <= -1e-9 && g0 > -model.max_penetration_m && cur.v.z < 0.0;
        if crossing || penetrated {
            let tau = if crossing {
                locate_root(
                    |u| rk4_step(&cur, u, &fl).p.z - zc,
                    0.0,
                    pp.dt_s,
                    g0.max(f64::MIN_POSITIVE),
                    g1,
                    1e-10,
                )
            } else {
                0.0
            };
            let mut before = rk4_step(&cur, tau, &fl);
            if model.table.over_table(before.p.x, before.p.y) && before.v.z < 0.0 {
                let bounce = Some((t + tau, before.p));
                before.v = gamma * before.v;
                // The apex cannot lie inside the bounce step (vz jumps up): the search
                // starts at the step's end.
                let after = rk4_step(&before, pp.dt_s - tau, &fl);
                return after_bounce(&after, t + pp.dt_s, n - i - 1, bounce);
            }
        }
        cur = next;
        t += pp.dt_s;
        if !cur.is_finite() {
            return Err(PredictError::NonFiniteState);
        }
        if cur.p.z < zc - 0.5 {
            break;
        }
    }
    Err(PredictError::NoBounce {
        horizon_s: pp.horizon_s,
    })
}

/// Predicts the apex after the first bounce from the estimate `x` (covariance `p`)
/// valid at `t_s`; `bounced` = the track has already bounced (then the next apex).
/// Rate: the paper's 60 Hz ball-prediction loop; this call is one prediction.
pub fn predict_apex(
    model: &BallModel,
    x: &Vector6<f64>,
    p: &Matrix6<f64>,
    t_s: f64,
    bounced: bool,
    pp: &PredictParams,
) -> Result<ApexPrediction, PredictError> {
    pp.validate().map_err(PredictError::Params)?;
    let (t_apex, xa, bounce) = rollout_to_apex(model, x, t_s, bounced, pp)?;
    let mut cov = Matrix3::zeros();
    let mut t_var = 0.0;
    let mut missing = 0u32;
    if pp.with_uncertainty {
        let sym = 0.5 * (p + p.transpose());
        if let Some(ch) = sym.cholesky() {
            let l = ch.l() * 6f64.sqrt();
            let mut pts: Vec<(f64, Vector3<f64>)> = Vec::with_capacity(12);
            for i in 0..6 {
                for sgn in [1.0, -1.0] {
                    let xi = x + l.column(i) * sgn;
                    match rollout_to_apex(model, &xi, t_s, bounced, pp) {
                        Ok((ti, xs, _)) => pts.push((ti, Vector3::new(xs[0], xs[1], xs[2]))),
                        Err(_) => missing += 1,
                    }
                }
            }
            if !pts.is_empty() {
                let w = 1.0 / pts.len() as f64;
                let mean_p = pts.iter().fold(Vector3::zeros(), |a, (_, q)| a + q * w);
                let mean_t = pts.iter().fold(0.0, |a, (tt, _)| a + tt * w);
                for (ti, q) in &pts {
                    let d = q - mean_p;
                    cov += d * d.transpose() * w;
                    t_var += (ti - mean_t).powi(2) * w;
                }
            }
        } else {
            missing = 12;
        }
    }
    Ok(ApexPrediction {
        apex_m: [xa[0], xa[1], xa[2]],
        t_apex_s: t_apex,
        apex_v_mps: [xa[3], xa[4], xa[5]],
        bounce_t_s: bounce.map(|b| b.0),
        bounce_m: bounce.map(|b| [b.1.x, b.1.y, b.1.z]),
        apex_cov_m2: crate::params::mat_to_rows(&cov),
        t_apex_sd_s: t_var.sqrt(),
        points_without_apex: missing,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::FlightParams;

    #[test]
    fn vacuum_apex_is_analytic() {
        let model = BallModel {
            flight: FlightParams::vacuum(),
            ..BallModel::default()
        };
        let zc = model.bounce_plane_z_m();
        let x = Vector6::new(0.3, 2.6, 1.1, 0.2, -4.0, 1.0);
        let pr = predict_apex(
            &model,
            &x,
            &(Matrix6::identity() * 1e-6),
            0.0,
            false,
            &PredictParams::default(),
        )
        .unwrap();
        let g = 9.802;
        let tb = crate::flight::vacuum_time_to_height(1.1, 1.0, zc, g).unwrap();
        let vminus = Vector3::new(0.2, -4.0, 1.0 - g * tb);
        let vplus = model.impact.gamma_matrix() * vminus;
        let t_up = vplus.z / g;
        let pb = Vector3::new(0.3 + 0.2 * tb, 2.6 - 4.0 * tb, zc);
        let apex = pb + vplus * t_up - Vector3::new(0.0, 0.0, 0.5 * g * t_up * t_up);
        assert!((pr.bounce_t_s.unwrap() - tb).abs() < 1e-8);
        assert!(
            (pr.t_apex_s - (tb + t_up)).abs() < 1e-7,
            "{} vs {}",
            pr.t_apex_s,
            tb + t_up
        );
        for i in 0..3 {
            assert!((pr.apex_m[i] - apex[i]).abs() < 1e-7);
        }
        assert_eq!(pr.points_without_apex, 0);
        assert!(pr.t_apex_sd_s > 0.0 && pr.t_apex_sd_s < 0.01);
    }
}
