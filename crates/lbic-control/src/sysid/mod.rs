//! System identification of the arm, DoF by DoF, on any [`Plant`] (FACTS.md,
//! "how set A was obtained"):
//!
//! 1. **Excitation** ([`multisine`]): for each DoF in `config.dofs` and each of
//!    `signals` realisations, the plant is reset and driven by a random-phase
//!    multisine (flat amplitude on `f_k = k * 100 / N` Hz, `k = k_min..=k_max`,
//!    default 0.1-4 Hz, `N = 1000`, peak `peak_u`) on that DoF, `u = 0` on the
//!    others, for `transient_periods + periods` periods; the first
//!    `transient_periods` are discarded. Outputs are `q - plant.rest_q_rad()`.
//!    A period in which an observation's time stamp moved by more than
//!    `timing_tolerance_s` from the 10 ms period (a stall of the robot's link or of
//!    the caller) is dropped with the `stall_settle_periods` after it, and the
//!    realisation runs on until it has `periods` undisturbed periods.
//!    Sample `y_n` is the observation *before* `u_n` is applied, so the FRF is in
//!    the FACTS convention (`b0` lags one sample).
//! 2. **Best linear approximation** ([`bla`]): per-bin DFTs, mean over periods,
//!    `G^[m] = Y^[m] / U^[m]`, mean over realisations, with noise, total and
//!    nonlinear variances (robust method of Pintelon and Schoukens).
//! 3. **Parametric fit** ([`fit`]): Levy + Sanathanan-Koerner least squares for
//!    every delay `0..=max_delay` and orders up to `max_num_order`/`max_den_order`,
//!    unstable fits rejected, smallest model within `selection_factor` of the best cost.
//!
//! Robot time used = plant steps x 0.01 s.

pub mod bla;
pub mod fit;
pub mod multisine;

use crate::complex::C64;
use crate::error::ControlError;
use crate::tf::{SAMPLE_RATE_HZ, TransferFunction};
use fit::FitCandidate;
use lbic_core::{CONTROL_DT_S, CONTROL_PERIOD_NS, NUM_DOFS, Plant, PlantError};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Why identification failed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SysidError {
    /// A configuration value is out of range.
    #[error("sysid config `{field}` = {value} is invalid: {reason}")]
    InvalidConfig {
        /// Field name (with index where it has one).
        field: String,
        /// The offending value, formatted.
        value: String,
        /// The bound or rule it breaks.
        reason: &'static str,
    },
    /// The plant failed.
    #[error("plant failed during sysid: {0}")]
    Plant(PlantError),
    /// The plant returned a non-finite angle.
    #[error("plant returned non-finite angle {value} for DoF{dof} at step {step}")]
    NonFiniteObservation {
        /// DoF index.
        dof: usize,
        /// Step within the realisation.
        step: usize,
        /// The value.
        value: f64,
    },
    /// An excited bin has zero input spectrum.
    #[error("bin {bin} carries no input in realisation {realisation}")]
    NotExcited {
        /// Bin index.
        bin: usize,
        /// Realisation index.
        realisation: usize,
    },
    /// Fewer equations than parameters.
    #[error("fit needs at least {params} real equations but has {bins} bins (2 per bin)")]
    TooFewBins {
        /// Number of bins.
        bins: usize,
        /// Number of parameters.
        params: usize,
    },
    /// A least-squares fit could not be computed.
    #[error("parametric fit failed: {detail}")]
    Fit {
        /// What went wrong.
        detail: String,
    },
    /// Every candidate fit was unstable or failed.
    #[error("no stable model found for DoF{dof}")]
    NoStableFit {
        /// DoF index.
        dof: usize,
    },
    /// The plant's time base was disturbed in too many periods of one realisation.
    #[error(
        "DoF{dof}, realisation {realisation}: {dropped} periods had observation time steps off \
         the 10 ms period by more than the timing tolerance (the robot's link or the control \
         thread stalled); the identification stops rather than fit a disturbed FRF"
    )]
    TimingFaults {
        /// DoF index.
        dof: usize,
        /// Realisation index.
        realisation: usize,
        /// Periods dropped so far.
        dropped: usize,
    },
    /// A model or linear-algebra error.
    #[error(transparent)]
    Control(#[from] ControlError),
}

// Conversions without `#[from]`: the message already shows the cause, which as an error
// `source` would be printed twice in a cause chain.
impl From<PlantError> for SysidError {
    fn from(e: PlantError) -> Self {
        Self::Plant(e)
    }
}

/// How the FRF points are weighted in the parametric fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FitWeighting {
    /// `w_k = 1 / total_var_k` (maximum-likelihood-like; a floor of 1e-6 x the median
    /// variance keeps noiseless bins finite).
    InverseVariance,
    /// `w_k = 1 / |G_k|^2` (relative error, i.e. error in dB and phase).
    Relative,
    /// `w_k = 1`.
    Uniform,
}

/// Parameters of the parametric fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FitConfig {
    /// Largest delay `nd` tried, samples (default 5).
    pub max_delay: usize,
    /// Largest numerator order `nb` tried (default 3).
    pub max_num_order: usize,
    /// Largest denominator order `na` tried (default 3).
    pub max_den_order: usize,
    /// Sanathanan-Koerner reweighting passes after the Levy fit (default 10).
    pub sk_iterations: usize,
    /// Weighting of the FRF points (default inverse variance).
    pub weighting: FitWeighting,
    /// Accept models whose cost is at most this factor times the best (default 1.2).
    pub selection_factor: f64,
    /// Costs below this relative level count as exact fits (default 1e-14).
    pub exact_cost: f64,
    /// Choose among the minimum-phase candidates (every zero strictly inside the unit
    /// circle) when there is one (default false, the paper's protocol: any stable
    /// candidate). The lifted ILC inverts `Bu`, which grows without bound for a
    /// non-minimum-phase model; a short excitation's FRF can make such a structure the
    /// cheapest.
    pub prefer_minimum_phase: bool,
}

impl Default for FitConfig {
    fn default() -> Self {
        Self {
            max_delay: 5,
            max_num_order: 3,
            max_den_order: 3,
            sk_iterations: 10,
            weighting: FitWeighting::InverseVariance,
            selection_factor: 1.2,
            exact_cost: 1e-14,
            prefer_minimum_phase: false,
        }
    }
}

/// Configuration of [`identify`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SysidConfig {
    /// DoFs to identify, in order (default `[0, 1, 2, 3]`).
    pub dofs: Vec<usize>,
    /// Peak multisine amplitude per DoF, pressure units (default 2500, FACTS; DoF1 1620,
    /// 90 % of the +1800 that both DoF1 muscles admit around the newer anchors, so that
    /// the excitation is never clipped).
    pub peak_u: [f64; NUM_DOFS],
    /// Samples per period `N` (default 1000: 0.1 Hz resolution at 100 Hz).
    pub period_samples: usize,
    /// Lowest excited bin (default 1: 0.1 Hz).
    pub k_min: usize,
    /// Highest excited bin (default 40: 4 Hz).
    pub k_max: usize,
    /// Realisations (random-phase multisines) per DoF, `M >= 2` (default 10); the most
    /// when `target_rel_std` stops a DoF earlier.
    pub signals: usize,
    /// Stop exciting a DoF once the BLA is known this well (0, the default and the
    /// paper's protocol: always `signals` realisations): after realisation `m >=
    /// min_signals`, when `max_k sqrt(total_var_k) / |G_BLA(k)| <= target_rel_std` over the
    /// excited bins (the relative standard deviation of the measured FRF, noise and
    /// nonlinear distortion together; 0.1 is about 0.9 dB).
    pub target_rel_std: f64,
    /// Fewest realisations before `target_rel_std` may stop a DoF (default 3: the
    /// variance of two realisations is too rough to stop on).
    pub min_signals: usize,
    /// Steady-state periods kept per realisation, `P >= 2` (default 10).
    pub periods: usize,
    /// Periods discarded at the start of each realisation (default 2).
    pub transient_periods: usize,
    /// Largest deviation of an observation's time stamp step from the 10 ms control
    /// period, s, before the period holding it counts as disturbed (default 0: off, the
    /// identification as before; 0.02, two periods, catches the stalls that lose whole
    /// samples: use it on a control computer whose link rarely stalls; on a loaded virtual
    /// machine, loopback runs met such stalls in a third of the periods and stopped). A stall of the robot's link or of the caller
    /// (`|t_k - t_{k-1} - 10 ms| > tol`) shifts the arm's time base against the
    /// excitation's: that period and the next `stall_settle_periods` periods are dropped and
    /// the realisation runs on until it has `periods` undisturbed ones (at most
    /// `periods` extra periods; more fail with [`SysidError::TimingFaults`]). A simulated
    /// plant steps exactly 10 ms and never trips it.
    pub timing_tolerance_s: f64,
    /// Periods dropped after a disturbed one while the arm settles back onto the periodic
    /// response (default 1: a stall holds the command for some 0.1 s, a perturbation far
    /// smaller than the start from rest that `transient_periods` covers, and the arm's
    /// slowest identified pole settles in well under one 10 s period; a plant with slower
    /// poles needs more).
    pub stall_settle_periods: usize,
    /// Seed of the multisine phases (stream `"sysid-multisine"`).
    pub seed: u64,
    /// Parametric fit settings.
    pub fit: FitConfig,
}

impl Default for SysidConfig {
    fn default() -> Self {
        Self {
            dofs: vec![0, 1, 2, 3],
            peak_u: [2500.0, 1620.0, 2500.0, 2500.0],
            period_samples: 1000,
            k_min: 1,
            k_max: 40,
            signals: 10,
            periods: 10,
            transient_periods: 2,
            timing_tolerance_s: 0.0,
            stall_settle_periods: 1,
            target_rel_std: 0.0,
            min_signals: 3,
            seed: 0,
            fit: FitConfig::default(),
        }
    }
}

impl SysidConfig {
    /// The short identification (issue 19): the noise of the simulated arm's FRF is some
    /// 1e-7 of the nonlinear distortion's variance (the paper protocol's report), so two
    /// kept periods after one transient period suffice for the period mean, and the number
    /// of realisations is chosen from the measured variance: from 5 up to 10, until the
    /// FRF's relative standard deviation is at most 0.12 on every excited bin (the paper's
    /// 10 realisations reach about 0.11 on DoF0 of the simulated arm; with 0.25 the fit
    /// chose another structure for DoF1 and the ILC converged to 5 cm instead of 7 mm;
    /// with 3 realisations at least, DoF2's structure changed: 15 mm);
    /// the fit prefers minimum-phase structures (the ILC inverts the model).
    pub fn short() -> Self {
        Self {
            signals: 10,
            periods: 2,
            transient_periods: 1,
            target_rel_std: 0.12,
            min_signals: 5,
            fit: FitConfig {
                prefer_minimum_phase: true,
                ..FitConfig::default()
            },
            ..Self::default()
        }
    }
}

/// Longest multisine period, samples (1000 s at 100 Hz).
pub const MAX_PERIOD_SAMPLES: usize = 100_000;

/// Most realisations, kept periods or transient periods.
pub const MAX_COUNT: usize = 1000;

/// Most samples the kept records of one DoF hold, `signals x periods x period_samples`
/// (an input and an output each: 160 MB at the bound).
pub const MAX_RECORD_SAMPLES: usize = 10_000_000;

/// Most plant steps of one identification ([`SysidConfig::total_steps`]; 11.6 days of
/// robot time at 100 Hz; the default takes 480 000).
pub const MAX_TOTAL_STEPS: u64 = 100_000_000;

/// Largest delay and model orders the fit tries.
pub const MAX_FIT_DELAY: usize = 100;

/// Largest numerator or denominator order the fit tries.
pub const MAX_FIT_ORDER: usize = 20;

/// Most Sanathanan-Koerner passes.
pub const MAX_SK_ITERATIONS: usize = 1000;

fn invalid(field: impl Into<String>, value: impl ToString, reason: &'static str) -> SysidError {
    SysidError::InvalidConfig {
        field: field.into(),
        value: value.to_string(),
        reason,
    }
}

impl SysidConfig {
    /// Checks every field; the error names the field and the bound.
    pub fn validate(&self) -> Result<(), SysidError> {
        if self.dofs.is_empty() {
            return Err(invalid("dofs", "[]", "list at least one DoF"));
        }
        for (i, &d) in self.dofs.iter().enumerate() {
            if d >= NUM_DOFS {
                return Err(invalid(format!("dofs[{i}]"), d, "DoF index must be 0..=3"));
            }
            if self.dofs[..i].contains(&d) {
                return Err(invalid(format!("dofs[{i}]"), d, "DoF listed twice"));
            }
        }
        for (i, &p) in self.peak_u.iter().enumerate() {
            if !(p.is_finite() && p > 0.0) {
                return Err(invalid(format!("peak_u[{i}]"), p, "must be finite and > 0"));
            }
        }
        if !(4..=MAX_PERIOD_SAMPLES).contains(&self.period_samples) {
            return Err(invalid(
                "period_samples",
                self.period_samples,
                "must be in 4..=100000 (samples per period)",
            ));
        }
        for (field, v) in [
            ("signals", self.signals),
            ("periods", self.periods),
            ("transient_periods", self.transient_periods),
        ] {
            if v > MAX_COUNT {
                return Err(invalid(field, v, "must be at most 1000"));
            }
        }
        let records = self
            .signals
            .checked_mul(self.periods)
            .and_then(|x| x.checked_mul(self.period_samples));
        if records.is_none_or(|r| r > MAX_RECORD_SAMPLES) {
            return Err(invalid(
                "signals x periods x period_samples",
                format!(
                    "{} x {} x {}",
                    self.signals, self.periods, self.period_samples
                ),
                "must be at most 10000000 recorded samples per DoF",
            ));
        }
        if self.total_steps() > MAX_TOTAL_STEPS {
            return Err(invalid(
                "dofs x signals x (transient_periods + periods) x period_samples",
                self.total_steps(),
                "must be at most 100000000 plant steps (11.6 days of robot time)",
            ));
        }
        if self.k_min == 0 {
            return Err(invalid("k_min", 0, "must be >= 1 (no DC excitation)"));
        }
        if self.k_max < self.k_min {
            return Err(invalid("k_max", self.k_max, "must be >= k_min"));
        }
        if self
            .k_max
            .checked_mul(2)
            .is_none_or(|x| x >= self.period_samples)
        {
            return Err(invalid(
                "k_max",
                self.k_max,
                "must be below period_samples / 2 (Nyquist)",
            ));
        }
        if !(self.timing_tolerance_s.is_finite() && self.timing_tolerance_s >= 0.0) {
            return Err(invalid(
                "timing_tolerance_s",
                self.timing_tolerance_s,
                "must be finite and >= 0 (0 turns the check off)",
            ));
        }
        if !(self.target_rel_std.is_finite() && self.target_rel_std >= 0.0) {
            return Err(invalid(
                "target_rel_std",
                self.target_rel_std,
                "must be finite and >= 0 (0: off)",
            ));
        }
        if self.target_rel_std > 0.0 && !(2..=self.signals).contains(&self.min_signals) {
            return Err(invalid(
                "min_signals",
                self.min_signals,
                "must be in 2..=signals",
            ));
        }
        if self.signals < 2 {
            return Err(invalid(
                "signals",
                self.signals,
                "must be >= 2 (total variance)",
            ));
        }
        if self.periods < 2 {
            return Err(invalid(
                "periods",
                self.periods,
                "must be >= 2 (noise variance)",
            ));
        }
        let f = &self.fit;
        if f.max_delay > MAX_FIT_DELAY {
            return Err(invalid("fit.max_delay", f.max_delay, "must be at most 100"));
        }
        for (field, v) in [
            ("fit.max_num_order", f.max_num_order),
            ("fit.max_den_order", f.max_den_order),
        ] {
            if v > MAX_FIT_ORDER {
                return Err(invalid(field, v, "must be at most 20"));
            }
        }
        if f.sk_iterations > MAX_SK_ITERATIONS {
            return Err(invalid(
                "fit.sk_iterations",
                f.sk_iterations,
                "must be at most 1000",
            ));
        }
        if !(f.selection_factor.is_finite() && f.selection_factor >= 1.0) {
            return Err(invalid(
                "fit.selection_factor",
                f.selection_factor,
                "must be >= 1",
            ));
        }
        if !(f.exact_cost.is_finite() && f.exact_cost >= 0.0) {
            return Err(invalid(
                "fit.exact_cost",
                f.exact_cost,
                "must be finite and >= 0",
            ));
        }
        let bins = self.k_max - self.k_min + 1;
        if 2 * bins < f.max_num_order + f.max_den_order + 1 {
            return Err(invalid(
                "fit.max_num_order",
                f.max_num_order,
                "more parameters than equations (2 per bin)",
            ));
        }
        Ok(())
    }

    /// Excited bins `k_min..=k_max`.
    pub fn bins(&self) -> Vec<usize> {
        (self.k_min..=self.k_max).collect()
    }

    /// Plant steps one call of [`identify`] takes:
    /// `dofs x signals x (transient_periods + periods) x period_samples`, plus the periods a
    /// disturbed time base makes it run again (`timing_tolerance_s`; none on a simulated plant).
    /// Saturates at `u64::MAX` (a configuration that large fails [`Self::validate`]).
    pub fn total_steps(&self) -> u64 {
        [
            self.dofs.len() as u64,
            self.signals as u64,
            (self.transient_periods as u64).saturating_add(self.periods as u64),
            self.period_samples as u64,
        ]
        .into_iter()
        .fold(1u64, u64::saturating_mul)
    }
}

/// What [`identify`] is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SysidStage {
    /// Driving the plant with realisation `realisation` of DoF `dof`.
    Exciting,
    /// Computing the BLA and fitting models for DoF `dof`.
    Fitting,
}

/// Progress report passed to the callback of [`identify`] after every period
/// and before each fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SysidProgress {
    /// Current stage.
    pub stage: SysidStage,
    /// DoF being identified.
    pub dof: usize,
    /// Realisation index (0-based) while exciting.
    pub realisation: usize,
    /// Plant steps done so far.
    pub done_steps: u64,
    /// Plant steps in total ([`SysidConfig::total_steps`]).
    pub total_steps: u64,
}

/// One point of the measured FRF.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FrfPoint {
    /// Frequency, Hz.
    pub f_hz: f64,
    /// Real part of the BLA, rad per pressure unit.
    pub bla_re: f64,
    /// Imaginary part of the BLA.
    pub bla_im: f64,
    /// `20 log10 |BLA|`, dB (of rad per pressure unit).
    pub mag_db: f64,
    /// Phase of the BLA, degrees in (-180, 180].
    pub phase_deg: f64,
    /// Noise variance of the BLA.
    pub noise_var: f64,
    /// Total variance of the BLA (noise + stochastic nonlinearity).
    pub total_var: f64,
    /// Variance of the stochastic nonlinear distortion of one realisation.
    pub nonlinear_var: f64,
    /// Gain of the selected model at `f_hz`, dB.
    pub model_mag_db: f64,
    /// Phase of the selected model at `f_hz`, degrees.
    pub model_phase_deg: f64,
}

/// Identification result of one DoF.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DofReport {
    /// DoF index.
    pub dof: usize,
    /// Measured FRF (BLA) with its variances, one point per excited bin.
    pub frf: Vec<FrfPoint>,
    /// The selected model (FACTS convention).
    pub model: TransferFunction,
    /// Index of `model` in `candidates`.
    pub chosen: usize,
    /// Every fitted structure with its cost.
    pub candidates: Vec<FitCandidate>,
    /// Commands the plant clipped while this DoF was excited (should be 0).
    pub clipped_commands: u64,
    /// Realisations run on this DoF (`signals`, or fewer by `target_rel_std`).
    #[serde(default)]
    pub signals_used: usize,
    /// `max_k sqrt(total_var_k) / |G_BLA(k)|` of the final BLA.
    #[serde(default)]
    pub max_rel_std: f64,
    /// Periods dropped because the plant's time base was disturbed in them, and run again
    /// (`SysidConfig::timing_tolerance_s`; 0 on a simulated plant).
    #[serde(default)]
    pub periods_dropped: usize,
}

/// Result of [`identify`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SysidReport {
    /// Plant name.
    pub plant: String,
    /// The configuration used.
    pub config: SysidConfig,
    /// Plant steps taken.
    pub steps: u64,
    /// Robot time used, `steps x 0.01` s.
    pub robot_time_s: f64,
    /// Per-DoF results, in the order of `config.dofs`.
    pub dofs: Vec<DofReport>,
}

impl SysidReport {
    /// The identified models in the order of `config.dofs`, ready for `model.json`.
    pub fn model_set(&self) -> crate::model_set::ModelSet {
        crate::model_set::ModelSet {
            dofs: self.dofs.iter().map(|d| d.model.clone()).collect(),
        }
    }
}

/// Runs the whole identification (module doc) on `plant`. Calls `progress`
/// after every period and before each DoF's fit. Pure apart from the plant:
/// no clock, no I/O; deterministic for a deterministic plant and `config.seed`.
pub fn identify(
    plant: &mut dyn Plant,
    config: &SysidConfig,
    progress: &mut dyn FnMut(SysidProgress),
) -> Result<SysidReport, SysidError> {
    config.validate()?;
    let n = config.period_samples;
    let bins = config.bins();
    let total_steps = config.total_steps();
    let keep = config.periods * n;
    let rest = plant.rest_q_rad();
    let mut rng = lbic_core::rng_for(config.seed, "sysid-multisine");
    let mut done: u64 = 0;
    let mut reports = Vec::with_capacity(config.dofs.len());
    for &dof in &config.dofs {
        let clipped_before = plant.stats().clipped[dof];
        let mut records = Vec::with_capacity(config.signals);
        // The BLA that met `target_rel_std`, if one did: the DoF's final estimate.
        let mut stopped_with = None;
        let mut periods_dropped = 0usize;
        for r in 0..config.signals {
            let s =
                multisine::multisine(n, config.k_min, config.k_max, config.peak_u[dof], &mut rng);
            let mut obs = plant.reset()?;
            let mut rec = bla::ExperimentRecord {
                u: Vec::with_capacity(keep),
                y: Vec::with_capacity(keep),
            };
            let tol_ns = config.timing_tolerance_s * 1e9;
            let mut prev_t = obs.t_ns;
            // Periods still to discard before the next kept one (the transient).
            let mut settle = config.transient_periods;
            let mut period_u = Vec::with_capacity(n);
            let mut period_y = Vec::with_capacity(n);
            let mut step = 0usize;
            let mut kept = 0usize;
            let mut dropped_here = 0usize;
            while kept < config.periods {
                period_u.clear();
                period_y.clear();
                let mut disturbed = false;
                for &s_i in &s {
                    let y = obs.q_rad[dof] - rest[dof];
                    if !y.is_finite() {
                        return Err(SysidError::NonFiniteObservation {
                            dof,
                            step,
                            value: obs.q_rad[dof],
                        });
                    }
                    if step > 0 && tol_ns > 0.0 {
                        let dt = (obs.t_ns - prev_t) as f64;
                        disturbed |= (dt - CONTROL_PERIOD_NS as f64).abs() > tol_ns;
                    }
                    prev_t = obs.t_ns;
                    let mut u = [0.0; NUM_DOFS];
                    u[dof] = s_i;
                    period_u.push(u[dof]);
                    period_y.push(y);
                    obs = plant.step(&u)?;
                    done += 1;
                    step += 1;
                }
                progress(SysidProgress {
                    stage: SysidStage::Exciting,
                    dof,
                    realisation: r,
                    done_steps: done,
                    total_steps,
                });
                if disturbed {
                    dropped_here += 1;
                    periods_dropped += 1;
                    if dropped_here > config.periods {
                        return Err(SysidError::TimingFaults {
                            dof,
                            realisation: r,
                            dropped: dropped_here,
                        });
                    }
                    settle = settle.max(config.stall_settle_periods);
                } else if settle > 0 {
                    settle -= 1;
                } else {
                    rec.u.extend_from_slice(&period_u);
                    rec.y.extend_from_slice(&period_y);
                    kept += 1;
                }
            }
            records.push(rec);
            if config.target_rel_std > 0.0
                && records.len() >= config.min_signals.max(2)
                && r + 1 < config.signals
            {
                let bla = bla::estimate_bla(&records, n, &bins, SAMPLE_RATE_HZ)?;
                if max_rel_std(&bla) <= config.target_rel_std {
                    stopped_with = Some(bla);
                    break;
                }
            }
        }
        progress(SysidProgress {
            stage: SysidStage::Fitting,
            dof,
            realisation: records.len(),
            done_steps: done,
            total_steps,
        });
        let bla = match stopped_with {
            Some(b) => b,
            None => bla::estimate_bla(&records, n, &bins, SAMPLE_RATE_HZ)?,
        };
        let f_hz: Vec<f64> = bla.iter().map(|p| p.f_hz).collect();
        let g: Vec<C64> = bla.iter().map(|p| p.g).collect();
        let var: Vec<f64> = bla.iter().map(|p| p.total_var).collect();
        let w = fit::fit_weights(&g, &var, config.fit.weighting);
        let outcome = fit::fit_and_select(&f_hz, &g, &w, &config.fit, dof)?;
        let frf = bla
            .iter()
            .map(|p| {
                let h = outcome.model.freq_response(p.f_hz);
                FrfPoint {
                    f_hz: p.f_hz,
                    bla_re: p.g.re,
                    bla_im: p.g.im,
                    mag_db: p.g.mag_db(),
                    phase_deg: p.g.arg().to_degrees(),
                    noise_var: p.noise_var,
                    total_var: p.total_var,
                    nonlinear_var: p.nonlinear_var,
                    model_mag_db: h.mag_db(),
                    model_phase_deg: h.arg().to_degrees(),
                }
            })
            .collect();
        reports.push(DofReport {
            dof,
            frf,
            model: outcome.model,
            chosen: outcome.chosen,
            candidates: outcome.candidates,
            clipped_commands: plant.stats().clipped[dof] - clipped_before,
            signals_used: records.len(),
            max_rel_std: max_rel_std(&bla),
            periods_dropped,
        });
    }
    Ok(SysidReport {
        plant: plant.name(),
        config: config.clone(),
        steps: done,
        robot_time_s: done as f64 * CONTROL_DT_S,
        dofs: reports,
    })
}

/// `max_k sqrt(total_var_k) / |G_BLA(k)|`: the relative standard deviation of the measured
/// FRF at its worst bin (infinite where the BLA is zero).
pub fn max_rel_std(bla: &[bla::BlaPoint]) -> f64 {
    bla.iter()
        .map(|p| {
            let g = p.g.norm_sqr();
            if g > 0.0 {
                (p.total_var / g).sqrt()
            } else {
                f64::INFINITY
            }
        })
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod bound_tests {
    use super::*;

    #[test]
    fn a_plant_failure_is_shown_once() {
        let e = SysidError::from(PlantError::Io("robot stopped: no reply".into()));
        let text = e.to_string();
        assert_eq!(text.matches("no reply").count(), 1, "{text}");
        // Not also a `source`, which a cause chain ({:#}) would print a second time.
        assert!(std::error::Error::source(&e).is_none());
    }

    #[test]
    fn unbounded_sizes_are_refused_with_the_field_and_range() {
        let d = SysidConfig::default();
        assert!(d.validate().is_ok());
        assert_eq!(d.total_steps(), 480_000);
        for (c, field, range) in [
            (
                SysidConfig {
                    period_samples: 4_000_000_000,
                    ..d.clone()
                },
                "`period_samples` = 4000000000",
                "4..=100000",
            ),
            (
                SysidConfig {
                    signals: 1_000_000,
                    ..d.clone()
                },
                "`signals`",
                "at most 1000",
            ),
            (
                SysidConfig {
                    periods: 1000,
                    signals: 1000,
                    ..d.clone()
                },
                "signals x periods x period_samples",
                "10000000",
            ),
            (
                SysidConfig {
                    transient_periods: 1000,
                    period_samples: 100_000,
                    periods: 2,
                    ..d.clone()
                },
                "plant steps",
                "100000000",
            ),
            (
                SysidConfig {
                    k_max: usize::MAX,
                    ..d.clone()
                },
                "`k_max`",
                "Nyquist",
            ),
            (
                SysidConfig {
                    fit: FitConfig {
                        max_delay: 1_000_000,
                        ..FitConfig::default()
                    },
                    ..d.clone()
                },
                "`fit.max_delay`",
                "at most 100",
            ),
            (
                SysidConfig {
                    fit: FitConfig {
                        max_den_order: 1_000,
                        ..FitConfig::default()
                    },
                    ..d.clone()
                },
                "`fit.max_den_order`",
                "at most 20",
            ),
            (
                SysidConfig {
                    fit: FitConfig {
                        sk_iterations: usize::MAX,
                        ..FitConfig::default()
                    },
                    ..d.clone()
                },
                "`fit.sk_iterations`",
                "at most 1000",
            ),
        ] {
            let msg = c.validate().unwrap_err().to_string();
            assert!(msg.contains(field) && msg.contains(range), "{msg}");
        }
        let huge = SysidConfig {
            signals: usize::MAX,
            periods: usize::MAX,
            transient_periods: usize::MAX,
            period_samples: usize::MAX,
            ..d
        };
        assert_eq!(huge.total_steps(), u64::MAX);
        assert!(huge.validate().is_err());
    }
}
