//! Evaluation of the interception-point prediction on recorded sets (`lbic ball evaluate`; `examples/evaluate_sets.rs`).
//!
//! For every arc of every set: the bounce is found in the data ([`find_bounce`]; for
//! a recording that ends just before it, the last 0.12 s arc is extrapolated to the
//! set's bounce plane), and the apex after it where the data shows it
//! ([`observed_apex`]). The prediction uses the samples up to `t_bounce - h` for each
//! horizon `h` (0 = every sample before the bounce) and is scored by
//! - `apex`: distance of the predicted apex after the bounce from the observed one, m;
//! - `bounce`: distance of the predicted bounce point from the observed one, m
//!   (horizons of at least 0.05 s; at 0 it is trivial);
//! - `after_bounce`: for arcs whose recording stops after the bounce but before the
//!   apex, the RMS distance of the predicted flight from the recorded samples after
//!   the bounce, m.
//!
//! Protocols for the model's parameters: `leave_one_out` (fitted on the other arcs of
//! the same set), `other_sets` (fitted on all the other sets, pooled; nothing of the
//! arc's own set), `defaults` (no fit). The table plane is geometry, not a model
//! parameter: in every protocol it is the median bounce height of the *other* arcs of
//! the same set (of the frame when the set has fewer than 3 other bounces).
//!
//! Models: `linear` = the EKF with the linear impact `v+ = Gamma v-` (fitted Gammas
//! are pooled in the frame of the flight heading, so sets of different frames share
//! them); `spin` = the spin arc fit with the physical bounce ([`crate::spin`]): by
//! default ([`EvalOptions::spin_start`], [`EvalOptions::spin_free`]) the lift law
//! `C_L = S / (1 + 2 S)` (not fitted), and restitution (and its speed slope), friction,
//! the grip's tangential restitution and the table's tilt across the flight fitted on
//! the samples after the bounce; every arc flies with its own drag (the evaluated one
//! fitted on its samples before the cut). [`EvalOptions::with_rigid_spin`]: session 8's
//! model (linear Magnus with `km` fitted, rolling bounce, level table, the training arcs'
//! median drag).

use std::collections::BTreeMap;

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::data::{Trajectory, set_name};
use crate::impact_fit::{Regularisation, solve_gamma};
use crate::model::BallModel;
use crate::offline::{PredictOptions, filter_state, observed_apex};
use crate::params::ImpactModel;
use crate::predict::{PredictParams, rollout_to_apex};
use crate::segment::{Bounce, SegmentParams, find_bounce, first_flight_end, fit_arc};
use crate::spin::{
    BounceArc, SpinArc, SpinFitOptions, SpinModel, TableFitFree, fit_spin_arc, fit_table, rollout,
};

/// The prediction model under test.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelKind {
    /// EKF (spin-free) with the linear impact Gamma.
    Linear,
    /// Spin estimated from the arc, physical bounce, Magnus flight.
    Spin,
}

impl ModelKind {
    /// Name in tables.
    pub fn name(self) -> &'static str {
        match self {
            ModelKind::Linear => "linear",
            ModelKind::Spin => "spin",
        }
    }
}

/// Where the model's parameters come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Protocol {
    /// Fitted on the other arcs of the same set.
    LeaveOneOut,
    /// Fitted on the other sets only.
    OtherSets,
    /// The model's defaults.
    Defaults,
}

impl Protocol {
    /// Name in tables.
    pub fn name(self) -> &'static str {
        match self {
            Protocol::LeaveOneOut => "leave_one_out",
            Protocol::OtherSets => "other_sets",
            Protocol::Defaults => "defaults",
        }
    }
    /// All three.
    pub const ALL: [Protocol; 3] = [
        Protocol::LeaveOneOut,
        Protocol::OtherSets,
        Protocol::Defaults,
    ];
}

/// What is scored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Target {
    /// The apex after the bounce.
    Apex,
    /// The bounce point.
    Bounce,
    /// The recorded samples after the bounce (recordings without the apex).
    AfterBounce,
}

impl Target {
    /// Name in tables.
    pub fn name(self) -> &'static str {
        match self {
            Target::Apex => "apex",
            Target::Bounce => "bounce",
            Target::AfterBounce => "after_bounce",
        }
    }
}

/// Options of [`evaluate`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvalOptions {
    /// Prediction times before the bounce, s (0, 0.1, 0.2).
    pub horizons_s: Vec<f64>,
    /// Models to evaluate.
    pub models: Vec<ModelKind>,
    /// Segmentation (bounce, observed apex).
    pub segment: SegmentParams,
    /// Longest window of samples before the cut the spin arc is fitted on, s (0.6).
    pub spin_window_s: f64,
    /// Evaluations of the table fit (Nelder-Mead) per fit (500).
    pub table_fit_evals: usize,
    /// Arcs whose predicted paths are kept for figures (first arcs of the first sets).
    pub examples: usize,
    /// Weights of the spin prior tried in the leave-one-out protocol of the spin model
    /// (`SpinFitOptions::prior_weight`; empty: no prior). The prior's mean is the
    /// component-wise median of the training arcs' `a = km w` (plain fits at the same
    /// horizon); the weight is the one of these with the smallest mean error over the
    /// training arcs, each predicted with the prior of the others (0 is always tried).
    pub spin_prior_weights: Vec<f64>,
    /// With a prior chosen (weight > 0), refit the table (restitution, friction, `km`)
    /// on the training arcs' spin arcs fitted with that prior, so that the bounce model
    /// sees spins estimated as the prediction estimates them.
    pub spin_prior_in_table_fit: bool,
    /// The spin model's start and fixed values (the default protocol uses it as is):
    /// by default the lift law `C_L = S / (1 + 2 S)` (`km` 0.00559, `magnus_s0` 0.5;
    /// Sawicki et al. 2003), restitution 0.9, friction 0.25, level table.
    pub spin_start: SpinModel,
    /// The table parameters the spin model fits on the training arcs (default:
    /// restitution, its slope, friction, tangential restitution and the table's tilt;
    /// `km` and `magnus_s0` stay at `spin_start`'s lift law).
    pub spin_free: TableFitFree,
    /// The drag of every arc fitted on its own samples (the evaluated arc: those before
    /// the cut), instead of the training arcs' median (default true).
    pub spin_kd_per_arc: bool,
}

impl EvalOptions {
    /// The spin model of session 8 (`--spin-physics rigid`): linear Magnus force with
    /// `km` fitted, the rigid rolling bounce on a level table, every arc flown with the
    /// training arcs' median drag.
    pub fn with_rigid_spin(self) -> Self {
        Self {
            spin_start: SpinModel::default(),
            spin_free: TableFitFree::default(),
            spin_kd_per_arc: false,
            ..self
        }
    }
}

/// [`EvalOptions::spin_start`]'s default: the lift law `C_L = S / (1 + 2 S)`.
pub fn default_spin_start() -> SpinModel {
    SpinModel {
        km: LIFT_KM0,
        magnus_s0: LIFT_S0,
        ..SpinModel::default()
    }
}

/// [`EvalOptions::spin_free`]'s default.
pub fn default_spin_free() -> TableFitFree {
    TableFitFree {
        restitution: true,
        restitution_slope: true,
        friction: true,
        km: false,
        magnus_s0: false,
        tangential_restitution: true,
        table_tilt: true,
    }
}

/// Small-spin Magnus coefficient of a 40 mm, 2.7 g ball with `C_L = S` at small `S`:
/// `rho A r / (2 m)` with air 1.2 kg/m^3 (`C_L (rho/2) A |v|^2 / m = km |w| |v|`).
pub const LIFT_KM0: f64 = 1.2 * std::f64::consts::PI * 0.02 * 0.02 * 0.02 / (2.0 * 0.0027);

/// Saturation of the lift law `C_L = S / (1 + S / S0)` with `S0 = 0.5`
/// (`C_L = 1 / (2 + 1 / S)`, Sawicki, Hubbard, Stronge, Am. J. Phys. 71, 2003).
pub const LIFT_S0: f64 = 0.5;

impl Default for EvalOptions {
    fn default() -> Self {
        Self {
            horizons_s: vec![0.0, 0.1, 0.2],
            models: vec![ModelKind::Linear, ModelKind::Spin],
            segment: SegmentParams::default(),
            spin_window_s: 0.6,
            table_fit_evals: 500,
            examples: 4,
            spin_prior_weights: vec![1e-3, 1e-2, 1e-1],
            spin_prior_in_table_fit: true,
            spin_start: default_spin_start(),
            spin_free: default_spin_free(),
            spin_kd_per_arc: true,
        }
    }
}

/// One scored prediction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArcResult {
    /// Set name ([`set_name`]).
    pub set: String,
    /// Source file.
    pub source: String,
    /// Model.
    pub model: ModelKind,
    /// Protocol.
    pub protocol: Protocol,
    /// What was scored.
    pub target: Target,
    /// Prediction time before the bounce, s.
    pub horizon_s: f64,
    /// Error, m (None when the model predicted nothing; see `note`).
    pub error_m: Option<f64>,
    /// Predicted point (apex or bounce), m (file frame).
    pub predicted_m: Option<[f64; 3]>,
    /// Observed point, m.
    pub observed_m: Option<[f64; 3]>,
    /// Why there is no error, if so.
    pub note: String,
}

/// One row of the table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SummaryRow {
    /// Set.
    pub set: String,
    /// Model.
    pub model: ModelKind,
    /// Protocol.
    pub protocol: Protocol,
    /// Target.
    pub target: Target,
    /// Horizon, s.
    pub horizon_s: f64,
    /// Scored arcs.
    pub n: usize,
    /// Arcs without a prediction.
    pub failed: usize,
    /// Median error, m.
    pub median_m: f64,
    /// 90th percentile, m.
    pub p90_m: f64,
    /// Largest, m.
    pub max_m: f64,
}

/// A predicted path beside the recording (for figures).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExamplePath {
    /// Source file.
    pub source: String,
    /// Model.
    pub model: ModelKind,
    /// Horizon, s.
    pub horizon_s: f64,
    /// Recorded positions of the first flight, m.
    pub recorded_m: Vec<[f64; 3]>,
    /// Samples used by the prediction (a prefix of `recorded_m`).
    pub used: usize,
    /// Predicted path from the cut to the apex (5 ms), m.
    pub predicted_m: Vec<[f64; 3]>,
}

/// Parameters fitted for one set and protocol (reported beside the table).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FittedParams {
    /// Set.
    pub set: String,
    /// Protocol (leave-one-out: the fit on the whole set, for information).
    pub protocol: Protocol,
    /// Gamma in the heading frame (flight along -y), row-major (None: defaults).
    pub gamma_heading_frame: Option<[[f64; 3]; 3]>,
    /// The spin model.
    pub spin: Option<SpinModel>,
    /// Arcs the fit used.
    pub arcs: usize,
}

/// Per set: what the data holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SetInfo {
    /// Set.
    pub set: String,
    /// Arcs.
    pub arcs: usize,
    /// With a bounce found in the data.
    pub with_bounce: usize,
    /// With a bounce extrapolated (recording ends before it).
    pub bounce_extrapolated: usize,
    /// With the apex after the bounce in the data.
    pub with_apex: usize,
    /// Median bounce plane (ball centre), m.
    pub bounce_plane_z_m: f64,
    /// Median of the per-arc drag fits, 1/m.
    pub kd_median_per_m: Option<f64>,
}

/// Everything [`evaluate`] found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// Options used.
    pub options: EvalOptions,
    /// Sets.
    pub sets: Vec<SetInfo>,
    /// The table.
    pub table: Vec<SummaryRow>,
    /// Every scored prediction.
    pub arcs: Vec<ArcResult>,
    /// Fitted parameters.
    pub fitted: Vec<FittedParams>,
    /// Example paths.
    pub examples: Vec<ExamplePath>,
    /// The spin priors chosen (spin model, leave-one-out), per arc and horizon.
    #[serde(default)]
    pub priors: Vec<PriorChoice>,
}

/// The spin prior chosen for one arc and horizon (spin model, leave-one-out).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PriorChoice {
    /// Set.
    pub set: String,
    /// Source file of the evaluated arc.
    pub source: String,
    /// Horizon, s.
    pub horizon_s: f64,
    /// Prior mean of `a = km w`, 1/s (median of the training arcs).
    pub a: [f64; 3],
    /// Weight chosen on the training arcs (0: no prior).
    pub weight: f64,
}

/// An arc prepared for scoring.
struct Prep {
    set: usize,
    tr: Trajectory,
    flight_end: usize,
    bounce: Option<Bounce>,
    t_b: Option<f64>,
    p_b: Option<Vector3<f64>>,
    extrapolated: bool,
    apex: Option<Vector3<f64>>,
    plane: f64,
    kd: Option<f64>,
    /// Samples after the bounce for the table fit and the after-bounce score.
    after: Vec<usize>,
}

/// The median of `v` (sorted in place; the mean of the two middle values for an even
/// count), `None` when empty.
pub(crate) fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

/// Linear-interpolated quantile of sorted values.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let n = sorted.len();
    if n == 0 {
        return f64::NAN;
    }
    let x = q * (n - 1) as f64;
    let i = x.floor() as usize;
    let j = (i + 1).min(n - 1);
    sorted[i] + (x - i as f64) * (sorted[j] - sorted[i])
}

fn rot_z(a: f64) -> Matrix3<f64> {
    Matrix3::new(a.cos(), -a.sin(), 0.0, a.sin(), a.cos(), 0.0, 0.0, 0.0, 1.0)
}

/// Heading of the flight from the samples up to index `last` (chord over 0.1 s).
fn chord_heading(tr: &Trajectory, last: usize) -> f64 {
    let t_last = tr.t_s[last];
    let first = (0..=last).find(|&j| tr.t_s[j] >= t_last - 0.1).unwrap_or(0);
    let (a, b) = (tr.p_m[first], tr.p_m[last]);
    (b[1] - a[1]).atan2(b[0] - a[0])
}

fn prepare(trs: Vec<Trajectory>, sets: &[String], sp: &SegmentParams) -> Vec<Prep> {
    let mut out: Vec<Prep> = trs
        .into_iter()
        .map(|tr| {
            let set = sets.iter().position(|s| *s == set_name(&tr)).unwrap_or(0);
            let bounce = find_bounce(&tr.t_s, &tr.p_m, sp).filter(|b| b.mismatch_m <= 0.05);
            let flight_end =
                bounce.map_or_else(|| first_flight_end(&tr.t_s, &tr.p_m, sp), |b| b.flight_end);
            let apex = bounce
                .and_then(|_| observed_apex(&tr, sp))
                .map(|(_, p, _)| p);
            Prep {
                set,
                flight_end,
                t_b: bounce.map(|b| b.t_s),
                p_b: bounce.map(|b| b.p_m),
                bounce,
                extrapolated: false,
                apex,
                plane: f64::NAN,
                kd: None,
                after: Vec::new(),
                tr,
            }
        })
        .collect();
    // Bounce planes: median of the other arcs' bounces in the set (or the frame).
    let planes: Vec<f64> = (0..out.len())
        .map(|i| {
            let mut same: Vec<f64> = out
                .iter()
                .enumerate()
                .filter(|(j, p)| *j != i && p.set == out[i].set && p.bounce.is_some())
                .filter_map(|(_, p)| p.p_b.map(|b| b.z))
                .collect();
            if same.len() >= 3 {
                return median(&mut same).unwrap_or(f64::NAN);
            }
            let mut frame: Vec<f64> = out
                .iter()
                .enumerate()
                .filter(|(j, p)| *j != i && p.tr.layout == out[i].tr.layout && p.bounce.is_some())
                .filter_map(|(_, p)| p.p_b.map(|b| b.z))
                .collect();
            median(&mut frame).unwrap_or_else(|| out[i].tr.layout.default_bounce_plane_z_m())
        })
        .collect();
    for (p, plane) in out.iter_mut().zip(planes) {
        p.plane = plane;
        if p.bounce.is_none() {
            // Recording ends before the bounce: extrapolate the last arc to the plane.
            let end = p.flight_end.min(p.tr.len());
            if end >= 6 {
                let t_end = p.tr.t_s[end - 1];
                let s = (0..end)
                    .find(|&j| p.tr.t_s[j] >= t_end - sp.window_s)
                    .unwrap_or(0);
                if let Some(arc) = fit_arc(&p.tr.t_s[s..end], &p.tr.p_m[s..end], &sp.flight) {
                    let z = |t: f64| arc.state_at(t)[2] - plane;
                    let (z0, z1) = (z(t_end), z(t_end + 0.04));
                    let descending = arc.state_at(t_end)[5] < 0.0;
                    if descending && z0 > 0.0 && z1 < 0.0 {
                        let tb = crate::flight::locate_root(z, t_end, t_end + 0.04, z0, z1, 1e-7);
                        let x = arc.state_at(tb);
                        p.t_b = Some(tb);
                        p.p_b = Some(Vector3::new(x[0], x[1], x[2]));
                        p.extrapolated = true;
                    }
                }
            }
        }
        if let (Some(b), Some(tb)) = (p.bounce, p.t_b) {
            p.after = (b.first_after..p.flight_end.min(p.tr.len()))
                .filter(|&i| p.tr.t_s[i] <= tb + 0.3)
                .collect();
        }
    }
    out
}

/// Indices of the samples the prediction at horizon `h` uses (first flight, before the bounce).
fn used_until(p: &Prep, h: f64) -> Option<(usize, f64)> {
    let tb = p.t_b?;
    let cut = tb - h - 1e-9;
    let last_allowed = match p.bounce {
        Some(b) => b.last_before,
        None => p.flight_end.min(p.tr.len()).checked_sub(1)?,
    };
    let idx = (0..=last_allowed).rev().find(|&i| p.tr.t_s[i] <= cut)?;
    (idx >= 10).then_some((idx, p.tr.t_s[idx]))
}

/// A forecast in the data frame.
struct Pred {
    bounce: Option<Vector3<f64>>,
    apex: Option<Vector3<f64>>,
    at: Vec<Vector3<f64>>,
    path: Vec<[f64; 3]>,
}

fn predict_linear(
    p: &Prep,
    idx: usize,
    gamma_heading: Option<&Matrix3<f64>>,
    query: &[f64],
    want_path: bool,
) -> Result<Pred, String> {
    let h = chord_heading(&p.tr, idx);
    let gamma = gamma_heading.map(|g| {
        crate::params::mat_to_rows(
            &ImpactModel::from_gamma(*g)
                .rotated_to_heading(h)
                .gamma_matrix(),
        )
    });
    let opts = PredictOptions {
        table_top_z_m: Some(p.plane - crate::params::FlightParams::default().radius_m),
        gamma: Some(gamma.unwrap_or_else(|| ImpactModel::default().rotated_to_heading(h).gamma)),
        predict: PredictParams {
            with_uncertainty: false,
            ..PredictParams::default()
        },
        ..PredictOptions::default()
    };
    let (st, model, _) = filter_state(&p.tr, p.tr.t_s[idx], &opts).map_err(|e| e.to_string())?;
    let model: BallModel = model;
    let ro = rollout_to_apex(&model, &st.x, st.t_s, st.has_bounced(), &opts.predict);
    let (apex, bounce, t_apex) = match &ro {
        Ok((t, x, b)) => (
            Some(Vector3::new(x[0], x[1], x[2])),
            b.map(|b| b.1),
            Some(*t),
        ),
        Err(_) => (None, None, None),
    };
    let at = query
        .iter()
        .map(|&t| {
            let x = model.propagate(&st.x, st.t_s, (t - st.t_s).max(0.0)).x;
            Vector3::new(x[0], x[1], x[2])
        })
        .collect();
    let path = match (want_path, t_apex) {
        (true, Some(ta)) => {
            let n = ((ta - st.t_s) / 0.005).ceil() as usize;
            (0..=n)
                .map(|k| {
                    let t = (k as f64 * 0.005).min(ta - st.t_s);
                    let x = model.propagate(&st.x, st.t_s, t.max(0.0)).x;
                    [x[0], x[1], x[2]]
                })
                .collect()
        }
        _ => Vec::new(),
    };
    if let Err(e) = ro
        && query.is_empty()
    {
        return Err(e.to_string());
    }
    Ok(Pred {
        bounce,
        apex,
        at,
        path,
    })
}

fn spin_fit_opts(kd: f64, fit_kd: bool) -> SpinFitOptions {
    SpinFitOptions {
        kd_per_m: kd,
        fit_kd,
        ..SpinFitOptions::default()
    }
}

/// A spin prior: mean of `a = km w` (1/s) and weight ([`SpinFitOptions::prior_weight`]).
#[derive(Debug, Clone, Copy, PartialEq)]
struct SpinPrior {
    a: [f64; 3],
    weight: f64,
}

/// The spin arc of `p` on the samples up to `idx` (at most `window_s` before it), with
/// the drag `kd`, or (`kd_free`) the arc's own drag fitted on those samples (started at
/// `kd`; `kd` when the fit leaves 0.01-0.4 1/m).
fn spin_arc_at(
    p: &Prep,
    idx: usize,
    kd: f64,
    window_s: f64,
    prior: Option<SpinPrior>,
    kd_free: bool,
) -> Option<SpinArc> {
    let t_end = p.tr.t_s[idx];
    let s = (0..=idx).find(|&j| p.tr.t_s[j] >= t_end - window_s)?;
    let mut o = spin_fit_opts(kd, false);
    if let Some(pr) = prior {
        o.prior_a = pr.a;
        o.prior_weight = pr.weight;
    }
    if kd_free {
        let own = SpinFitOptions { fit_kd: true, ..o };
        if let Some(arc) = fit_spin_arc(&p.tr.t_s[s..=idx], &p.tr.p_m[s..=idx], &own)
            .filter(|a| (0.01..=0.4).contains(&a.kd_per_m))
        {
            return Some(arc);
        }
    }
    fit_spin_arc(&p.tr.t_s[s..=idx], &p.tr.p_m[s..=idx], &o)
}

/// Component-wise median of vectors (`None` when empty).
fn median3(v: &[[f64; 3]]) -> Option<[f64; 3]> {
    let mut out = [0.0; 3];
    for (c, o) in out.iter_mut().enumerate() {
        let mut col: Vec<f64> = v.iter().map(|a| a[c]).collect();
        *o = median(&mut col)?;
    }
    Some(out)
}

/// Error of a spin prediction of a training arc: the apex error where the data shows
/// the apex, else the RMS over the samples after the bounce, m.
fn training_error(
    p: &Prep,
    cut: usize,
    model: &SpinModel,
    window_s: f64,
    prior: SpinPrior,
    kd_free: bool,
) -> Option<f64> {
    let query: Vec<f64> = if p.apex.is_none() {
        p.after.iter().map(|&j| p.tr.t_s[j]).collect()
    } else {
        Vec::new()
    };
    let pred = predict_spin(p, cut, model, window_s, Some(prior), kd_free, &query, false).ok()?;
    match p.apex {
        Some(a) => pred.apex.map(|x| (x - a).norm()),
        None => {
            let n = pred.at.len().min(p.after.len());
            (n >= 3).then(|| {
                let ss: f64 = (0..n)
                    .map(|k| (pred.at[k] - v3(p.tr.p_m[p.after[k]])).norm_squared())
                    .sum();
                (ss / n as f64).sqrt()
            })
        }
    }
}

fn v3(a: [f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

/// The spin prior for predicting at horizon `h` with `model` fitted on the training arcs
/// `rest` (the evaluated arc is not among them): mean = component-wise median of the
/// training arcs' plain `a` at the same horizon; weight = the one of `0` and `weights`
/// with the smallest mean [`training_error`] over the training arcs, each predicted with
/// the prior mean of the other training arcs (leave one out within the training set).
/// `None` (no prior) when fewer than 3 training arcs can be scored.
fn choose_prior(
    preps: &[Prep],
    rest: &[usize],
    model: &SpinModel,
    h: f64,
    window_s: f64,
    weights: &[f64],
    kd_free: bool,
) -> Option<SpinPrior> {
    if weights.is_empty() {
        return None;
    }
    let plain: Vec<(usize, usize, [f64; 3])> = rest
        .iter()
        .filter_map(|&j| {
            let (cut, _) = used_until(&preps[j], h)?;
            let arc = spin_arc_at(&preps[j], cut, model.kd_per_m, window_s, None, kd_free)?;
            Some((j, cut, arc.a))
        })
        .collect();
    if plain.len() < 4 {
        return None;
    }
    let all: Vec<[f64; 3]> = plain.iter().map(|x| x.2).collect();
    let centre = median3(&all)?;
    let mut best: Option<(f64, f64)> = None;
    for &w in std::iter::once(&0.0).chain(weights.iter()) {
        let mut sum = 0.0;
        let mut n = 0usize;
        for (k, &(j, cut, _)) in plain.iter().enumerate() {
            let others: Vec<[f64; 3]> = plain
                .iter()
                .enumerate()
                .filter(|(m, _)| *m != k)
                .map(|(_, x)| x.2)
                .collect();
            let Some(c) = median3(&others) else { continue };
            if let Some(e) = training_error(
                &preps[j],
                cut,
                model,
                window_s,
                SpinPrior { a: c, weight: w },
                kd_free,
            ) {
                sum += e;
                n += 1;
            }
        }
        if n < 3 {
            continue;
        }
        let mean = sum / n as f64;
        if best.is_none_or(|b| mean < b.1) {
            best = Some((w, mean));
        }
    }
    best.map(|(weight, _)| SpinPrior { a: centre, weight })
}

#[allow(clippy::too_many_arguments)]
fn predict_spin(
    p: &Prep,
    idx: usize,
    model: &SpinModel,
    window_s: f64,
    prior: Option<SpinPrior>,
    kd_free: bool,
    query: &[f64],
    want_path: bool,
) -> Result<Pred, String> {
    let arc = spin_arc_at(p, idx, model.kd_per_m, window_s, prior, kd_free)
        .ok_or_else(|| "spin arc fit failed".to_string())?;
    // The arc flies on with the drag it was fitted with (the model's unless `kd_free`).
    let model = &SpinModel {
        kd_per_m: arc.kd_per_m,
        ..*model
    };
    let st = arc.state_for(model);
    let f = rollout(model, &st, p.plane, query, 0.002, 2.0);
    let path = match (want_path, f.apex) {
        (true, Some((ta, _))) => {
            let n = ((ta - st.t_s) / 0.005).ceil() as usize;
            let ts: Vec<f64> = (0..=n)
                .map(|k| st.t_s + (k as f64 * 0.005).min(ta - st.t_s))
                .collect();
            rollout(model, &st, p.plane, &ts, 0.002, 2.0).at
        }
        _ => Vec::new(),
    };
    Ok(Pred {
        bounce: f.bounce.map(|b| Vector3::new(b.1[0], b.1[1], b.1[2])),
        apex: f.apex.map(|a| Vector3::new(a.1[0], a.1[1], a.1[2])),
        at: f
            .at
            .iter()
            .map(|a| Vector3::new(a[0], a[1], a[2]))
            .collect(),
        path,
    })
}

/// Gamma in the heading frame (flight along -y) fitted on the bounces of `arcs`.
fn fit_gamma(preps: &[Prep], arcs: &[usize]) -> Option<Matrix3<f64>> {
    let pairs: Vec<(Vector3<f64>, Vector3<f64>)> = arcs
        .iter()
        .filter_map(|&i| preps[i].bounce)
        .filter(|b| b.mismatch_m <= 0.02)
        .map(|b| {
            let h = b.v_minus.y.atan2(b.v_minus.x);
            let r = rot_z(-(h + std::f64::consts::FRAC_PI_2));
            (r * b.v_minus, r * b.v_plus)
        })
        .collect();
    if pairs.len() < 3 {
        return None;
    }
    solve_gamma(&pairs, Some(&Regularisation::default()))
        .ok()
        .map(|r| r.0)
}

/// Training arcs of the table fit: spin arc at the last sample before the bounce
/// (with `prior_weight > 0`: refitted with the spin prior of that weight centred on the
/// component-wise median of the arcs' plain fits).
fn bounce_arcs(
    preps: &[Prep],
    arcs: &[usize],
    kd: f64,
    window_s: f64,
    prior_weight: f64,
    kd_free: bool,
) -> Vec<BounceArc> {
    let plain: Vec<(usize, SpinArc)> = arcs
        .iter()
        .filter_map(|&i| {
            let p = &preps[i];
            let b = p.bounce?;
            if p.after.len() < 5 || b.mismatch_m > 0.02 {
                return None;
            }
            Some((
                i,
                spin_arc_at(p, b.last_before, kd, window_s, None, kd_free)?,
            ))
        })
        .collect();
    let centre = median3(&plain.iter().map(|x| x.1.a).collect::<Vec<_>>());
    plain
        .into_iter()
        .filter_map(|(i, arc)| {
            let p = &preps[i];
            let before = match centre {
                Some(a) if prior_weight > 0.0 => {
                    let b = p.bounce?;
                    let prior = SpinPrior {
                        a,
                        weight: prior_weight,
                    };
                    spin_arc_at(p, b.last_before, kd, window_s, Some(prior), kd_free)?
                }
                _ => arc,
            };
            Some(BounceArc {
                before,
                plane_z_m: p.plane,
                t_after_s: p.after.iter().map(|&j| p.tr.t_s[j]).collect(),
                p_after_m: p.after.iter().map(|&j| p.tr.p_m[j]).collect(),
            })
        })
        .collect()
}

fn fit_spin(
    preps: &[Prep],
    arcs: &[usize],
    start: &SpinModel,
    opts: &EvalOptions,
    prior_weight: f64,
) -> Option<(SpinModel, usize)> {
    let mut kds: Vec<f64> = arcs.iter().filter_map(|&i| preps[i].kd).collect();
    let kd = median(&mut kds)?;
    let base = SpinModel {
        kd_per_m: kd,
        ..*start
    };
    let training = bounce_arcs(
        preps,
        arcs,
        kd,
        opts.spin_window_s,
        prior_weight,
        opts.spin_kd_per_arc,
    );
    if training.len() < 3 {
        return None;
    }
    let m = fit_table(&training, &base, &opts.spin_free, opts.table_fit_evals);
    Some((m, training.len()))
}

/// The parameters of one model for one arc (or a set).
#[derive(Clone, Copy)]
enum Params {
    Linear(Option<Matrix3<f64>>),
    Spin(SpinModel),
    Missing,
}

/// Progress of [`evaluate`]: called with a message per set.
pub trait EvalProgress {
    /// A step is done.
    fn message(&self, text: &str);
}

impl<F: Fn(&str)> EvalProgress for F {
    fn message(&self, text: &str) {
        self(text)
    }
}

/// Runs the evaluation over `trajectories` (any sets; grouped by [`set_name`]).
pub fn evaluate(
    trajectories: Vec<Trajectory>,
    opts: &EvalOptions,
    progress: &dyn EvalProgress,
) -> Evaluation {
    let mut set_names: Vec<String> = trajectories.iter().map(set_name).collect();
    set_names.sort();
    set_names.dedup();
    let mut preps = prepare(trajectories, &set_names, &opts.segment);
    let want_spin = opts.models.contains(&ModelKind::Spin);
    if want_spin {
        for p in preps.iter_mut() {
            // Per-arc drag from the whole first flight before the bounce.
            let last = match p.bounce {
                Some(b) => Some(b.last_before),
                None => p.flight_end.min(p.tr.len()).checked_sub(1),
            };
            if let Some(last) = last.filter(|&l| l >= 20) {
                let s = (0..=last)
                    .find(|&j| p.tr.t_s[j] >= p.tr.t_s[last] - opts.spin_window_s)
                    .unwrap_or(0);
                p.kd = fit_spin_arc(
                    &p.tr.t_s[s..=last],
                    &p.tr.p_m[s..=last],
                    &spin_fit_opts(0.1062, true),
                )
                .map(|a| a.kd_per_m)
                .filter(|k| (0.0..0.5).contains(k));
            }
        }
    }
    let by_set: Vec<Vec<usize>> = (0..set_names.len())
        .map(|s| (0..preps.len()).filter(|&i| preps[i].set == s).collect())
        .collect();
    let mut sets = Vec::new();
    for (s, name) in set_names.iter().enumerate() {
        let idx = &by_set[s];
        let mut planes: Vec<f64> = idx
            .iter()
            .filter_map(|&i| preps[i].bounce.map(|b| b.p_m.z))
            .collect();
        let mut kds: Vec<f64> = idx.iter().filter_map(|&i| preps[i].kd).collect();
        sets.push(SetInfo {
            set: name.clone(),
            arcs: idx.len(),
            with_bounce: idx.iter().filter(|&&i| preps[i].bounce.is_some()).count(),
            bounce_extrapolated: idx.iter().filter(|&&i| preps[i].extrapolated).count(),
            with_apex: idx.iter().filter(|&&i| preps[i].apex.is_some()).count(),
            bounce_plane_z_m: median(&mut planes).unwrap_or(f64::NAN),
            kd_median_per_m: median(&mut kds),
        });
    }
    let mut results = Vec::new();
    let mut fitted = Vec::new();
    let mut examples = Vec::new();
    let mut priors = Vec::new();
    for (s, name) in set_names.iter().enumerate() {
        let idx = &by_set[s];
        let others: Vec<usize> = (0..preps.len()).filter(|&i| preps[i].set != s).collect();
        for &model in &opts.models {
            // Parameters of the other-sets and default protocols (one per set), and the
            // whole-set fit (start of the leave-one-out fits, reported for information).
            let (cross, whole, defaults) = match model {
                ModelKind::Linear => {
                    let c = fit_gamma(&preps, &others);
                    let w = fit_gamma(&preps, idx);
                    for (pr, g, n) in [
                        (Protocol::OtherSets, c, others.len()),
                        (Protocol::LeaveOneOut, w, idx.len()),
                    ] {
                        fitted.push(FittedParams {
                            set: name.clone(),
                            protocol: pr,
                            gamma_heading_frame: g.map(|g| crate::params::mat_to_rows(&g)),
                            spin: None,
                            arcs: n,
                        });
                    }
                    (
                        c.map_or(Params::Missing, |g| Params::Linear(Some(g))),
                        w.map_or(Params::Missing, |g| Params::Linear(Some(g))),
                        Params::Linear(None),
                    )
                }
                ModelKind::Spin => {
                    let d = opts.spin_start;
                    let c = fit_spin(&preps, &others, &d, opts, 0.0);
                    let w = fit_spin(&preps, idx, &d, opts, 0.0);
                    for (pr, f) in [(Protocol::OtherSets, c), (Protocol::LeaveOneOut, w)] {
                        fitted.push(FittedParams {
                            set: name.clone(),
                            protocol: pr,
                            gamma_heading_frame: None,
                            spin: f.map(|f| f.0),
                            arcs: f.map_or(0, |f| f.1),
                        });
                    }
                    (
                        c.map_or(Params::Missing, |f| Params::Spin(f.0)),
                        w.map_or(Params::Missing, |f| Params::Spin(f.0)),
                        Params::Spin(d),
                    )
                }
            };
            progress.message(&format!(
                "{name}: {} arcs, model {}",
                idx.len(),
                model.name()
            ));
            for &i in idx {
                let p = &preps[i];
                if p.t_b.is_none() {
                    continue;
                }
                let rest: Vec<usize> = idx.iter().copied().filter(|&j| j != i).collect();
                let loo = match (model, whole) {
                    (ModelKind::Linear, _) => fit_gamma(&preps, &rest)
                        .map_or(Params::Missing, |g| Params::Linear(Some(g))),
                    (ModelKind::Spin, Params::Spin(start)) => {
                        fit_spin(&preps, &rest, &start, opts, 0.0)
                            .map_or(Params::Missing, |f| Params::Spin(f.0))
                    }
                    _ => Params::Missing,
                };
                for protocol in Protocol::ALL {
                    let params = match protocol {
                        Protocol::LeaveOneOut => loo,
                        Protocol::OtherSets => cross,
                        Protocol::Defaults => defaults,
                    };
                    for &h in &opts.horizons_s {
                        let want_path = protocol == Protocol::LeaveOneOut
                            && (h - 0.2).abs() < 1e-9
                            && p.apex.is_some()
                            && examples
                                .iter()
                                .filter(|e: &&ExamplePath| e.model == model)
                                .count()
                                < opts.examples
                            && !examples
                                .iter()
                                .any(|e: &ExamplePath| e.source == p.tr.source);
                        let mut push = |target: Target,
                                        err: Option<f64>,
                                        pred: Option<Vector3<f64>>,
                                        obs: Option<Vector3<f64>>,
                                        note: &str| {
                            results.push(ArcResult {
                                set: name.clone(),
                                source: p.tr.source.clone(),
                                model,
                                protocol,
                                target,
                                horizon_s: h,
                                error_m: err,
                                predicted_m: pred.map(|v| [v.x, v.y, v.z]),
                                observed_m: obs.map(|v| [v.x, v.y, v.z]),
                                note: note.to_string(),
                            })
                        };
                        let targets_here: Vec<Target> = [
                            (p.apex.is_some()).then_some(Target::Apex),
                            (h >= 0.05 && p.p_b.is_some()).then_some(Target::Bounce),
                            (p.apex.is_none() && p.after.len() >= 3).then_some(Target::AfterBounce),
                        ]
                        .into_iter()
                        .flatten()
                        .collect();
                        if targets_here.is_empty() {
                            continue;
                        }
                        let Some((cut, _)) = used_until(p, h) else {
                            for t in &targets_here {
                                push(*t, None, None, None, "fewer than 11 samples before the cut");
                            }
                            continue;
                        };
                        let query: Vec<f64> = if targets_here.contains(&Target::AfterBounce) {
                            p.after.iter().map(|&j| p.tr.t_s[j]).collect()
                        } else {
                            Vec::new()
                        };
                        let pred = match params {
                            Params::Linear(g) => {
                                predict_linear(p, cut, g.as_ref(), &query, want_path)
                            }
                            Params::Spin(m) => {
                                // The spin prior: leave-one-out only (the set's own
                                // training arcs; never the evaluated one).
                                let prior = if protocol == Protocol::LeaveOneOut {
                                    choose_prior(
                                        &preps,
                                        &rest,
                                        &m,
                                        h,
                                        opts.spin_window_s,
                                        &opts.spin_prior_weights,
                                        opts.spin_kd_per_arc,
                                    )
                                } else {
                                    None
                                };
                                // With a prior, the table is refitted on the training
                                // arcs' spins under the same prior (consistent model).
                                let m = match prior {
                                    Some(pr) if pr.weight > 0.0 && opts.spin_prior_in_table_fit => {
                                        fit_spin(&preps, &rest, &m, opts, pr.weight)
                                            .map_or(m, |f| f.0)
                                    }
                                    _ => m,
                                };
                                if let Some(pr) = prior {
                                    priors.push(PriorChoice {
                                        set: name.clone(),
                                        source: p.tr.source.clone(),
                                        horizon_s: h,
                                        a: pr.a,
                                        weight: pr.weight,
                                    });
                                }
                                predict_spin(
                                    p,
                                    cut,
                                    &m,
                                    opts.spin_window_s,
                                    prior,
                                    opts.spin_kd_per_arc,
                                    &query,
                                    want_path,
                                )
                            }
                            Params::Missing => Err("no parameters (too few training arcs)".into()),
                        };
                        let pred = match pred {
                            Ok(x) => x,
                            Err(e) => {
                                for t in &targets_here {
                                    push(*t, None, None, None, &e);
                                }
                                continue;
                            }
                        };
                        for t in &targets_here {
                            match t {
                                Target::Apex => {
                                    let err = pred.apex.zip(p.apex).map(|(a, b)| (a - b).norm());
                                    push(
                                        *t,
                                        err,
                                        pred.apex,
                                        p.apex,
                                        if err.is_some() {
                                            ""
                                        } else {
                                            "no apex predicted"
                                        },
                                    );
                                }
                                Target::Bounce => {
                                    let err = pred.bounce.zip(p.p_b).map(|(a, b)| (a - b).norm());
                                    let note = if p.extrapolated {
                                        "observed bounce extrapolated"
                                    } else {
                                        ""
                                    };
                                    push(
                                        *t,
                                        err,
                                        pred.bounce,
                                        p.p_b,
                                        if err.is_some() {
                                            note
                                        } else {
                                            "no bounce predicted"
                                        },
                                    );
                                }
                                Target::AfterBounce => {
                                    let n = pred.at.len().min(p.after.len());
                                    let err = (n > 0).then(|| {
                                        let ss: f64 = (0..n)
                                            .map(|k| {
                                                let o = p.tr.p_m[p.after[k]];
                                                (pred.at[k] - Vector3::new(o[0], o[1], o[2]))
                                                    .norm_squared()
                                            })
                                            .sum();
                                        (ss / n as f64).sqrt()
                                    });
                                    push(
                                        *t,
                                        err,
                                        None,
                                        None,
                                        "rms over the samples after the bounce",
                                    );
                                }
                            }
                        }
                        if want_path && !pred.path.is_empty() {
                            examples.push(ExamplePath {
                                source: p.tr.source.clone(),
                                model,
                                horizon_s: h,
                                recorded_m: p.tr.p_m[..p.flight_end.min(p.tr.len())].to_vec(),
                                used: cut + 1,
                                predicted_m: pred.path,
                            });
                        }
                    }
                }
            }
        }
    }
    let table = summarise(&results);
    Evaluation {
        options: opts.clone(),
        sets,
        table,
        arcs: results,
        fitted,
        examples,
        priors,
    }
}

/// Set, model, protocol, target, horizon in microseconds.
type GroupKey = (String, ModelKind, Protocol, Target, i64);

/// The table: median, p90 and max per set, model, protocol, target and horizon.
pub fn summarise(results: &[ArcResult]) -> Vec<SummaryRow> {
    let mut groups: BTreeMap<GroupKey, (Vec<f64>, usize)> = BTreeMap::new();
    for r in results {
        let key = (
            r.set.clone(),
            r.model,
            r.protocol,
            r.target,
            (r.horizon_s * 1e6).round() as i64,
        );
        let e = groups.entry(key).or_default();
        match r.error_m {
            Some(x) => e.0.push(x),
            None => e.1 += 1,
        }
    }
    groups
        .into_iter()
        .map(|((set, model, protocol, target, h), (mut v, failed))| {
            v.sort_by(f64::total_cmp);
            SummaryRow {
                set,
                model,
                protocol,
                target,
                horizon_s: h as f64 * 1e-6,
                n: v.len(),
                failed,
                median_m: quantile(&v, 0.5),
                p90_m: quantile(&v, 0.9),
                max_m: v.last().copied().unwrap_or(f64::NAN),
            }
        })
        .collect()
}

impl SummaryRow {
    /// One human-readable line of the table (errors in cm), as the CLI and the example print it.
    pub fn line(&self) -> String {
        format!(
            "{:32} {:6} {:13} {:12} h={:.1}s n={:3} fail={:2} median {:5.2} cm  p90 {:5.2} cm  max {:6.2} cm",
            self.set,
            self.model.name(),
            self.protocol.name(),
            self.target.name(),
            self.horizon_s,
            self.n,
            self.failed,
            self.median_m * 100.0,
            self.p90_m * 100.0,
            self.max_m * 100.0
        )
    }
}

/// The table as CSV (header line first).
pub fn table_csv(rows: &[SummaryRow]) -> String {
    let mut s = String::from("set,model,protocol,target,horizon_s,n,failed,median_m,p90_m,max_m\n");
    for r in rows {
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{:.5},{:.5},{:.5}\n",
            r.set,
            r.model.name(),
            r.protocol.name(),
            r.target.name(),
            r.horizon_s,
            r.n,
            r.failed,
            r.median_m,
            r.p90_m,
            r.max_m
        ));
    }
    s
}

/// Every scored prediction as CSV.
pub fn arcs_csv(arcs: &[ArcResult]) -> String {
    let mut s = String::from(
        "set,source,model,protocol,target,horizon_s,error_m,pred_x_m,pred_y_m,pred_z_m,obs_x_m,obs_y_m,obs_z_m,note\n",
    );
    let f = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x:.5}"));
    for a in arcs {
        let p = a.predicted_m.map_or([None; 3], |v| v.map(Some));
        let o = a.observed_m.map_or([None; 3], |v| v.map(Some));
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            a.set,
            a.source,
            a.model.name(),
            a.protocol.name(),
            a.target.name(),
            a.horizon_s,
            f(a.error_m),
            f(p[0]),
            f(p[1]),
            f(p[2]),
            f(o[0]),
            f(o[1]),
            f(o[2]),
            a.note.replace(',', ";")
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_and_summary() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(quantile(&v, 0.5), 3.0);
        assert!((quantile(&v, 0.9) - 4.6).abs() < 1e-12);
        let mk = |e: Option<f64>| ArcResult {
            set: "s".into(),
            source: "f".into(),
            model: ModelKind::Linear,
            protocol: Protocol::Defaults,
            target: Target::Apex,
            horizon_s: 0.1,
            error_m: e,
            predicted_m: None,
            observed_m: None,
            note: String::new(),
        };
        let rows = summarise(&[mk(Some(0.02)), mk(Some(0.04)), mk(None)]);
        assert_eq!(rows.len(), 1);
        assert_eq!((rows[0].n, rows[0].failed), (2, 1));
        assert!((rows[0].median_m - 0.03).abs() < 1e-12 && rows[0].max_m == 0.04);
        assert!(table_csv(&rows).lines().count() == 2);
    }
}
