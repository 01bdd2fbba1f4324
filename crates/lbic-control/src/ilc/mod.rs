//! Iterative learning control with a Kalman filter on the repeatable disturbance
//! (paper Sect. 3.2, Appendix B, Table 1), open loop on any [`Plant`].
//!
//! Per learned DoF `i` (DoF0..DoF2), with the nominal transfer function's lifted model
//! over the reference's horizon `q` ([`LiftedModel`], inputs and outputs as deviations
//! from rest, so `A0 x0 = 0`):
//!
//! ```text
//! trial k:    apply u^k (100 Hz, no feedback on DoF0-2), measure y^k (rad, deviation from rest)
//! Kalman:     z^k = y^k - Bu u^k = Bd d^k + n            -> d_hat^k, P^k     (kalman::kalman_update)
//! input:      u^{k+1} = clip(pinv(Bu) (y_des - Bd d_hat^k), u_min, u_max)  (input::input_update)
//! ```
//!
//! The filter runs in its spectral form ([`spectral`]: the same estimates, `O(q^2)` per
//! update after one eigendecomposition per horizon and model), which carries
//! `Bd d_hat` directly; [`kalman::kalman_update`] is the direct form it is tested against.
//!
//! ```text
//! ```
//!
//! with `u^0` from `d_hat = 0`. All three DoFs run together on the coupled plant; DoF3 is
//! held by its PID towards rest (or at `u = 0`, [`Dof3Hold`]). Lifted index `j` of `u` is the
//! command held during step `j` (time `j * 0.01 s`), index `i` of `y` and `y_des` the angle
//! at time `(i + 1) * 0.01 s`, measured after step `i`.
//!
//! [`Ilc::run`] returns an [`IlcRun`] whose [`IlcOutcome`] says how it ended: converged
//! (error below `converged_rad`), iteration limit (the normal end, as in the paper: 30
//! trials), or diverged (error growing for `diverge_iterations` trials and above
//! `diverge_ratio` x best: stopped, the best iterate kept as `u*`).

pub mod config;
pub mod error;
pub mod input;
pub mod kalman;
pub mod spectral;

pub use config::{Dof3Hold, IlcConfig, LimitMode};
pub use error::IlcError;
pub use input::{
    InputUpdate, input_update, input_update_causal, input_update_causal_effect,
    input_update_effect, pinv_bu_apply,
};
pub use kalman::{DisturbanceFilter, KalmanState, kalman_update, lower_toeplitz_mul};
pub use spectral::{SpectralFilter, SpectralState};

use crate::lifted::input_toeplitz_column;
use crate::pid::{Pid, PidState};
use crate::tf::TransferFunction;
use lbic_core::{CONTROL_DT_S, NUM_DOFS, NUM_LEARNED_DOFS, Plant};
use serde::{Deserialize, Serialize};

/// The learning problem of one DoF: lifted model pieces, filter and limits (immutable).
#[derive(Debug, Clone)]
pub struct IlcDof {
    /// The nominal transfer function.
    pub model: TransferFunction,
    /// First column of `Bu` (`[0; nd]`, then the Markov parameters), rad per pressure unit.
    pub bu_col: Vec<f64>,
    /// Input delay `nd` of the model, samples.
    pub nd: usize,
    /// The Kalman filter (spectral form: `Bd`'s column, the eigenbasis of `Bd Bd^T`,
    /// variances).
    pub filter: SpectralFilter,
    /// Command limits, pressure units.
    pub u_min: f64,
    /// Upper command limit, pressure units.
    pub u_max: f64,
    /// Largest modulus of the numerator's zeros (0 for a constant numerator). Above 1
    /// the model is non-minimum phase: `pinv(Bu)` then grows exponentially over the
    /// horizon and the clipped inputs are poor; the paper's set A is minimum phase.
    pub zero_max_modulus: f64,
}

/// An ILC for one reference: validated config, per-DoF models and the reference.
#[derive(Debug, Clone)]
pub struct Ilc {
    config: IlcConfig,
    dofs: Vec<IlcDof>,
    y_des: Vec<Vec<f64>>,
    q: usize,
}

/// State of the learning between trials.
#[derive(Debug, Clone, PartialEq)]
pub struct IlcState {
    /// Filter state per learned DoF (the prior for the next trial).
    pub kalman: Vec<SpectralState>,
    /// The input of the next trial per learned DoF, pressure units (already clipped).
    pub u: Vec<Vec<f64>>,
    /// Samples clipped by the last input update, summed over DoFs.
    pub clipped: usize,
    /// Number of trials whose measurement has been absorbed.
    pub updates: usize,
}

/// What one trial measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IterationRecord {
    /// Trial index (0-based).
    pub iteration: usize,
    /// Applied inputs per learned DoF, pressure units (length `q`).
    pub u: Vec<Vec<f64>>,
    /// Measured outputs per learned DoF, rad, deviation from rest (length `q`).
    pub y: Vec<Vec<f64>>,
    /// Measured DoF3 angle, rad, deviation from rest.
    pub y3: Vec<f64>,
    /// RMS tracking error per learned DoF, rad.
    pub rms_rad: [f64; NUM_LEARNED_DOFS],
    /// Largest absolute tracking error per learned DoF, rad.
    pub max_abs_rad: [f64; NUM_LEARNED_DOFS],
    /// `sqrt(sum_i rms_i^2)`, rad (the figure the outcome logic uses).
    pub error_rad: f64,
    /// Samples of `u` that the input update clipped to the limits.
    pub clipped: usize,
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum IlcOutcome {
    /// The error fell below `converged_rad` at this trial.
    Converged {
        /// Trial index.
        iteration: usize,
    },
    /// All `iterations` trials ran (the paper's normal end).
    IterationLimit,
    /// The error stopped improving (`plateau_window`, `plateau_gain`): stopped after trial
    /// `at_iteration`, the best trial `best_iteration` is kept as `u*`.
    Plateaued {
        /// Last trial run.
        at_iteration: usize,
        /// Trial with the lowest error.
        best_iteration: usize,
    },
    /// The error grew for `diverge_iterations` trials; stopped after trial `at_iteration`,
    /// the best trial `best_iteration` is kept as `u*`.
    Diverged {
        /// Last trial run.
        at_iteration: usize,
        /// Trial with the lowest error.
        best_iteration: usize,
    },
}

/// Result of [`Ilc::run`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IlcRun {
    /// How it ended.
    pub outcome: IlcOutcome,
    /// Every trial, in order.
    pub iterations: Vec<IterationRecord>,
    /// Index of the trial with the lowest `error_rad`.
    pub best: usize,
    /// Index of the trial whose input is the label `u*`: the last trial, or the best one
    /// after divergence.
    pub star: usize,
    /// Plant steps taken.
    pub plant_steps: u64,
    /// Robot time: trials x (`q` x 0.01 s + `return_to_rest_s`), s.
    pub robot_time_s: f64,
}

impl IlcRun {
    /// The trial that gives the label `u*`.
    pub fn star_record(&self) -> Option<&IterationRecord> {
        self.iterations.get(self.star)
    }

    /// `error_rad` of every trial.
    pub fn error_history_rad(&self) -> Vec<f64> {
        self.iterations.iter().map(|r| r.error_rad).collect()
    }
}

/// Progress report after each trial.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IlcProgress {
    /// Trial just finished (0-based).
    pub iteration: usize,
    /// Trials configured.
    pub iterations: usize,
    /// Its tracking error, rad.
    pub error_rad: f64,
}

/// Largest modulus of the zeros of `b0 z^nb + b1 z^{nb-1} + ... + b_nb` (eigenvalues of
/// the companion matrix of the monic numerator); 0 for `nb = 0`.
pub fn zero_max_modulus(tf: &TransferFunction) -> Result<f64, IlcError> {
    let b = tf.num();
    let nb = b.len() - 1;
    if nb == 0 || b[0] == 0.0 {
        return Ok(0.0);
    }
    let companion = crate::linalg::from_fn(nb, nb, |i, j| {
        if i == 0 {
            -b[j + 1] / b[0]
        } else if i == j + 1 {
            1.0
        } else {
            0.0
        }
    });
    Ok(crate::linalg::eigenvalues(&companion)?
        .iter()
        .map(|z| z.abs())
        .fold(0.0, f64::max))
}

/// Largest modulus of the poles of `tf` (roots of its denominator); 0 for `na = 0`. A
/// model with a pole outside the unit circle ([`UNSTABLE_POLE_MODULUS`]) is refused by
/// [`Ilc::new`]: its lifted matrices grow without bound over the horizon.
pub fn pole_max_modulus(tf: &TransferFunction) -> Result<f64, IlcError> {
    Ok(tf.max_pole_modulus()?)
}

/// Pole modulus above which a nominal model counts as unstable (outside the unit circle,
/// with room for the rounding of the eigenvalue computation on a pole at z = 1).
pub const UNSTABLE_POLE_MODULUS: f64 = 1.0 + 1e-9;

/// Checks that a nominal model can be learned with over a horizon of `q` samples: its
/// poles inside the unit circle and its delay shorter than the horizon (else no input
/// reaches any output and every label would be 0).
pub fn check_nominal_model(dof: usize, tf: &TransferFunction, q: usize) -> Result<(), IlcError> {
    let modulus = pole_max_modulus(tf)?;
    if modulus.is_nan() || modulus > UNSTABLE_POLE_MODULUS {
        return Err(IlcError::UnstableModel { dof, modulus });
    }
    if tf.delay() >= q {
        return Err(IlcError::DelayBeyondHorizon {
            dof,
            delay: tf.delay(),
            horizon: q,
        });
    }
    Ok(())
}

impl Ilc {
    /// Builds the ILC for the reference `y_des` (three DoFs, each of length `q >= 1`,
    /// rad, deviation from rest, lifted: index `i` at time `(i + 1) * 0.01 s`) with the
    /// nominal models of DoF0..DoF2 (`models[0..3]`; further entries are ignored).
    pub fn new(
        config: &IlcConfig,
        models: &[TransferFunction],
        y_des: &[Vec<f64>],
    ) -> Result<Self, IlcError> {
        config.validate()?;
        if models.len() < NUM_LEARNED_DOFS {
            return Err(IlcError::InvalidConfig {
                field: "models".into(),
                value: models.len().to_string(),
                reason: "need one nominal model per learned DoF (3)",
            });
        }
        if y_des.len() != NUM_LEARNED_DOFS {
            return Err(IlcError::InvalidReference {
                dof: y_des.len(),
                len: 0,
                reason: "need exactly three reference sequences (DoF0..DoF2)",
            });
        }
        let q = y_des[0].len();
        crate::lifted::check_horizon(q)?;
        for (dof, y) in y_des.iter().enumerate() {
            if y.len() != q || q == 0 {
                return Err(IlcError::InvalidReference {
                    dof,
                    len: y.len(),
                    reason: "all DoFs need the same non-zero length",
                });
            }
            if y.iter().any(|v| !v.is_finite()) {
                return Err(IlcError::InvalidReference {
                    dof,
                    len: y.len(),
                    reason: "holds a non-finite value",
                });
            }
        }
        let mut dofs = Vec::with_capacity(NUM_LEARNED_DOFS);
        for (i, tf) in models.iter().take(NUM_LEARNED_DOFS).enumerate() {
            let b0 = tf.num()[0];
            if b0 == 0.0 || !b0.is_finite() {
                return Err(IlcError::SingularModel { dof: i, b0 });
            }
            check_nominal_model(i, tf, q)?;
            let filter = SpectralFilter::new(
                &tf.disturbance_markov_parameters(q),
                config.sigma_d2[i],
                config.sigma_y2[i],
                config.sigma_w2[i],
                config.sigma_02[i],
            )?;
            dofs.push(IlcDof {
                model: tf.clone(),
                bu_col: input_toeplitz_column(tf, q),
                nd: tf.delay().min(q),
                filter,
                u_min: config.u_min[i],
                u_max: config.u_max[i],
                zero_max_modulus: zero_max_modulus(tf)?,
            });
        }
        Ok(Self {
            config: config.clone(),
            dofs,
            y_des: y_des.to_vec(),
            q,
        })
    }

    /// Horizon `q`, samples.
    pub fn horizon(&self) -> usize {
        self.q
    }

    /// The configuration.
    pub fn config(&self) -> &IlcConfig {
        &self.config
    }

    /// The reference per learned DoF (rad, deviation from rest, lifted).
    pub fn y_des(&self) -> &[Vec<f64>] {
        &self.y_des
    }

    /// The per-DoF learning problems.
    pub fn dofs(&self) -> &[IlcDof] {
        &self.dofs
    }

    /// Prior `d_hat = 0`, `P = P0` and the first input `u^0 = clip(pinv(Bu) y_des)`.
    pub fn initial_state(&self) -> IlcState {
        let mut kalman = Vec::with_capacity(NUM_LEARNED_DOFS);
        let mut u = Vec::with_capacity(NUM_LEARNED_DOFS);
        let mut clipped = 0;
        for (d, y) in self.dofs.iter().zip(&self.y_des) {
            let k = d.filter.initial_state();
            let up = self.input_for(d, y, &k.e_hat);
            clipped += up.clipped;
            u.push(up.u);
            kalman.push(k);
        }
        IlcState {
            kalman,
            u,
            clipped,
            updates: 0,
        }
    }

    /// A warm start (issue 19, learning reference after reference): the prior of the
    /// disturbance is the one under which the input update of eq. (7) returns `u0`
    /// (per learned DoF, length `q`, pressure units; e.g. the feedforward a network
    /// trained on earlier references predicts), i.e. the prior mean
    /// `e_hat^0 = Bd d_hat^0 = y_des - Bu clip(u0)` with the prior variances of
    /// [`Ilc::initial_state`] (`P = P0`). The first input is `u^0 = clip(pinv(Bu)
    /// (y_des - e_hat^0))`: `clip(u0)` on every sample that reaches the output within the
    /// horizon. Without a warm start (`e_hat^0 = 0`) this is [`Ilc::initial_state`].
    pub fn initial_state_from(&self, u0: &[Vec<f64>]) -> Result<IlcState, IlcError> {
        if u0.len() != NUM_LEARNED_DOFS {
            return Err(IlcError::InvalidReference {
                dof: u0.len(),
                len: 0,
                reason: "a warm start needs exactly three input sequences (DoF0..DoF2)",
            });
        }
        let mut kalman = Vec::with_capacity(NUM_LEARNED_DOFS);
        let mut u = Vec::with_capacity(NUM_LEARNED_DOFS);
        let mut clipped = 0;
        for (i, ((d, y), u0)) in self.dofs.iter().zip(&self.y_des).zip(u0).enumerate() {
            if u0.len() != self.q || u0.iter().any(|v| !v.is_finite()) {
                return Err(IlcError::InvalidReference {
                    dof: i,
                    len: u0.len(),
                    reason: "a warm-start input must be finite and of the horizon's length",
                });
            }
            let u0c: Vec<f64> = u0.iter().map(|v| v.clamp(d.u_min, d.u_max)).collect();
            let bu_u = lower_toeplitz_mul(&d.bu_col, &u0c);
            let mut k = d.filter.initial_state();
            k.e_hat = y.iter().zip(&bu_u).map(|(a, b)| a - b).collect();
            let up = self.input_for(d, y, &k.e_hat);
            clipped += up.clipped;
            u.push(up.u);
            kalman.push(k);
        }
        Ok(IlcState {
            kalman,
            u,
            clipped,
            updates: 0,
        })
    }

    /// The input update of eq. (7) from `e_hat = Bd d_hat`.
    fn input_for(&self, d: &IlcDof, y_des: &[f64], e_hat: &[f64]) -> InputUpdate {
        let update = match self.config.limit_mode {
            LimitMode::Clip => input_update_effect,
            LimitMode::Causal => input_update_causal_effect,
        };
        update(&d.bu_col, d.nd, y_des, e_hat, d.u_min, d.u_max)
    }

    /// Absorbs the measurement `y` (per learned DoF, rad, deviation from rest, length
    /// `q`) of a trial run with `state.u`: Kalman update of `d_hat` per DoF, then the
    /// input update of eq. (7) into `state.u`.
    pub fn update(&self, state: &mut IlcState, y: &[Vec<f64>]) -> Result<(), IlcError> {
        if y.len() != NUM_LEARNED_DOFS || y.iter().any(|v| v.len() != self.q) {
            return Err(IlcError::InvalidReference {
                dof: 0,
                len: y.first().map_or(0, Vec::len),
                reason: "measured outputs must be three sequences of the horizon's length",
            });
        }
        let mut clipped = 0;
        let mut work = Vec::with_capacity(self.q);
        for i in 0..NUM_LEARNED_DOFS {
            let d = &self.dofs[i];
            let bu_u = lower_toeplitz_mul(&d.bu_col, &state.u[i]);
            let z: Vec<f64> = y[i].iter().zip(&bu_u).map(|(a, b)| a - b).collect();
            d.filter.update(&mut state.kalman[i], &z, &mut work)?;
            let up = self.input_for(d, &self.y_des[i], &state.kalman[i].e_hat);
            clipped += up.clipped;
            state.u[i] = up.u;
        }
        state.clipped = clipped;
        state.updates += 1;
        Ok(())
    }

    /// Runs one trial from rest with the inputs `u` (per learned DoF, length `q`):
    /// resets the plant, applies `u` open loop (DoF3 as configured) and returns the
    /// measured deviations from rest `(y of DoF0..2, y of DoF3)`.
    pub fn trial(
        &self,
        plant: &mut dyn Plant,
        u: &[Vec<f64>],
        iteration: usize,
    ) -> Result<(Vec<Vec<f64>>, Vec<f64>), IlcError> {
        let q = self.q;
        let plant_err = |cause| IlcError::Plant { iteration, cause };
        let mut obs = plant.reset().map_err(plant_err)?;
        let rest = plant.rest_q_rad();
        let mut y: Vec<Vec<f64>> = (0..NUM_LEARNED_DOFS)
            .map(|_| Vec::with_capacity(q))
            .collect();
        let mut y3 = Vec::with_capacity(q);
        let pid = match self.config.dof3 {
            Dof3Hold::Pid(g) => Some(Pid::new(g)?),
            Dof3Hold::Zero => None,
        };
        let mut pid_state = PidState::default();
        for k in 0..q {
            let mut cmd = [0.0; NUM_DOFS];
            for i in 0..NUM_LEARNED_DOFS {
                cmd[i] = u[i][k];
            }
            if let Some(p) = &pid {
                let e = -(obs.q_rad[3] - rest[3]);
                cmd[3] = p
                    .step(&mut pid_state, e, CONTROL_DT_S)
                    .clamp(self.config.u_min[3], self.config.u_max[3]);
            }
            obs = plant.step(&cmd).map_err(plant_err)?;
            for (dof, &v) in obs.q_rad.iter().enumerate() {
                if !v.is_finite() {
                    return Err(IlcError::NonFiniteObservation {
                        iteration,
                        dof,
                        step: k,
                        value: v,
                    });
                }
            }
            for i in 0..NUM_LEARNED_DOFS {
                y[i].push(obs.q_rad[i] - rest[i]);
            }
            y3.push(obs.q_rad[3] - rest[3]);
        }
        Ok((y, y3))
    }

    /// Tracking-error figures of measured outputs `y` against the reference.
    pub fn errors(
        &self,
        y: &[Vec<f64>],
    ) -> ([f64; NUM_LEARNED_DOFS], [f64; NUM_LEARNED_DOFS], f64) {
        let mut rms = [0.0; NUM_LEARNED_DOFS];
        let mut max_abs = [0.0f64; NUM_LEARNED_DOFS];
        for i in 0..NUM_LEARNED_DOFS {
            let mut s = 0.0;
            for (a, b) in y[i].iter().zip(&self.y_des[i]) {
                let e = a - b;
                s += e * e;
                max_abs[i] = max_abs[i].max(e.abs());
            }
            rms[i] = (s / self.q as f64).sqrt();
        }
        let total = rms.iter().map(|r| r * r).sum::<f64>().sqrt();
        (rms, max_abs, total)
    }

    /// Runs the whole learning on `plant` (module doc): up to `iterations` trials,
    /// calling `progress` after each. Pure apart from the plant (no clock, no I/O).
    pub fn run(
        &self,
        plant: &mut dyn Plant,
        progress: &mut dyn FnMut(IlcProgress),
    ) -> Result<IlcRun, IlcError> {
        self.run_from(plant, self.initial_state(), progress)
    }

    /// [`Ilc::run`] from the state `state` (e.g. [`Ilc::initial_state_from`], a warm
    /// start) instead of [`Ilc::initial_state`].
    pub fn run_from(
        &self,
        plant: &mut dyn Plant,
        state: IlcState,
        progress: &mut dyn FnMut(IlcProgress),
    ) -> Result<IlcRun, IlcError> {
        let cfg = &self.config;
        let mut state = state;
        let mut records: Vec<IterationRecord> = Vec::with_capacity(cfg.iterations);
        let mut best = 0;
        let mut growing = 0;
        let mut outcome = IlcOutcome::IterationLimit;
        for it in 0..cfg.iterations {
            let (y, y3) = self.trial(plant, &state.u, it)?;
            let (rms_rad, max_abs_rad, error_rad) = self.errors(&y);
            progress(IlcProgress {
                iteration: it,
                iterations: cfg.iterations,
                error_rad,
            });
            if let Some(prev) = records.last() {
                growing = if error_rad > prev.error_rad {
                    growing + 1
                } else {
                    0
                };
            }
            if records.is_empty() || error_rad < records[best].error_rad {
                best = it;
            }
            let best_err = records
                .get(best)
                .map_or(error_rad, |r| r.error_rad.min(error_rad));
            records.push(IterationRecord {
                iteration: it,
                u: state.u.clone(),
                y,
                y3,
                rms_rad,
                max_abs_rad,
                error_rad,
                clipped: state.clipped,
            });
            if error_rad < cfg.converged_rad {
                outcome = IlcOutcome::Converged { iteration: it };
                break;
            }
            if records.len() >= cfg.plateau_min_trials
                && plateaued(&records, cfg.plateau_window, cfg.plateau_gain)
            {
                outcome = IlcOutcome::Plateaued {
                    at_iteration: it,
                    best_iteration: best,
                };
                break;
            }
            if growing >= cfg.diverge_iterations && error_rad > cfg.diverge_ratio * best_err {
                outcome = IlcOutcome::Diverged {
                    at_iteration: it,
                    best_iteration: best,
                };
                break;
            }
            if it + 1 < cfg.iterations {
                let last = &records[it];
                self.update(&mut state, &last.y)?;
            }
        }
        let star = match outcome {
            IlcOutcome::Diverged { best_iteration, .. }
            | IlcOutcome::Plateaued { best_iteration, .. } => best_iteration,
            _ => records.len().saturating_sub(1),
        };
        let trials = records.len();
        let plant_steps = (trials * self.q) as u64;
        let robot_time_s = trials as f64 * (self.q as f64 * CONTROL_DT_S + cfg.return_to_rest_s);
        Ok(IlcRun {
            outcome,
            iterations: records,
            best,
            star,
            plant_steps,
            robot_time_s,
        })
    }
}

/// The plateau rule of [`IlcConfig::plateau_window`]: with `k = records.len() - 1 >= window`
/// (window > 0), `min_{j <= k} e_j >= (1 - gain) min_{j <= k - window} e_j`.
fn plateaued(records: &[IterationRecord], window: usize, gain: f64) -> bool {
    if window == 0 || records.len() <= window {
        return false;
    }
    let best = |n: usize| {
        records[..n]
            .iter()
            .map(|r| r.error_rad)
            .fold(f64::INFINITY, f64::min)
    };
    best(records.len()) >= (1.0 - gain) * best(records.len() - window)
}

#[cfg(test)]
mod tests;
