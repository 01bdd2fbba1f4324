//! Labels learnt reference after reference (issue 19; the paper's future work): the first
//! trial of each new reference is the feedforward a CNN trained on the references already
//! learnt predicts, instead of the nominal model's inverse.
//!
//! The references are learnt in rounds, training references first (index order), then the
//! validation references:
//!
//! ```text
//! round 0:      the first `cold_references`, from u^0 = clip(pinv(Bu) y_des) (the paper's start)
//! round r >= 1: the next `round_references`; before it, the CNN pi^r is trained on the
//!               (y_des, u*) of every TRAINING reference finished so far (pi^1 from the seeded
//!               initialisation for `epochs` epochs, pi^r for r >= 2 fine-tuned from
//!               pi^{r-1} for `fine_tune_epochs`; not retrained when no training reference
//!               was added), and each reference of the round starts from
//!               u^0 = pi^r(y_des) (Ilc::initial_state_from: the disturbance prior under
//!               which eq. (7) returns u^0) and stops by the plateau rule of this config
//!               (`plateau_window`, `plateau_gain`, after `plateau_min_trials`: 5 by
//!               default; the first update from a good start overshoots, seed 0's error
//!               went 30-75 mm -> 90-260 mm at trial 2 and back under 10 mm by trial 10,
//!               so with 5 the rule often keeps the network's input: labels 19 mm, yet
//!               LBIC 9.6 mm on validation in 0.91 h; with 10: labels 6.2 mm in 1.16 h)
//! ```
//!
//! No validation label ever trains a warm-start network, and the training's early stopping
//! looks at the training references only (they are its "validation" set, with a patience of
//! the whole run: the epoch of the lowest training loss is kept), so the validation split
//! stays out of everything the labels are tuned on. The first trial of a warm-started
//! reference is the network's open-loop feedforward on a reference it has not seen: its
//! eq. (8) error is the policy's error at that point of the robot time, for free
//! ([`WarmRound::first_trial_error_mean_m`], the curve of DIR/warm_start.csv).
//!
//! Each round's network is saved to `DIR/warm/round_NN` (a policy folder); a resumed run
//! loads it instead of training again (the training is seeded, so both give the same
//! network). Wall time, not robot time, is what the trainings cost.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result, anyhow, bail};
use lbic_control::{IlcConfig, TransferFunction};
use lbic_core::Plant;
use lbic_policy::{LabelledReference, Loss, NetConfig, Policy, TrainConfig, train_from};
use serde::{Deserialize, Serialize};

use super::references::{LabelReference, LabelSplit};
use super::store::{self, ReferenceSummary};
use super::{LabelConfig, LabelEvent};
use crate::progress::Progress;

/// Settings of warm-started labels (module doc). `Default` is the `warm` protocol's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WarmStartConfig {
    /// References of round 0, learnt from the model inverse (training references).
    pub cold_references: usize,
    /// References per later round.
    pub round_references: usize,
    /// Kernel height F of the warm-start network.
    pub kernel_height: usize,
    /// Epochs of the first network's training.
    pub epochs: usize,
    /// Epochs of each later network's fine-tuning from the previous one.
    pub fine_tune_epochs: usize,
    /// Adam learning rate of the trainings (decay 0.98 per epoch, L1 loss).
    pub learning_rate: f64,
    /// Plateau window W of a warm-started reference (see `IlcConfig::plateau_window`).
    pub plateau_window: usize,
    /// Plateau gain of a warm-started reference.
    pub plateau_gain: f64,
    /// Trials a warm-started reference always runs.
    pub plateau_min_trials: usize,
}

impl Default for WarmStartConfig {
    fn default() -> Self {
        Self {
            cold_references: 6,
            round_references: 4,
            kernel_height: 3,
            epochs: 60,
            fine_tune_epochs: 20,
            learning_rate: 3e-3,
            plateau_window: 3,
            plateau_gain: 0.05,
            plateau_min_trials: 5,
        }
    }
}

impl WarmStartConfig {
    /// Checks the fields; errors name the field.
    pub fn validate(&self) -> Result<()> {
        let bad = |f: &str, v: String, why: &str| {
            Err(anyhow!("label config `warm_start.{f}` = {v} {why}"))
        };
        if self.cold_references == 0 {
            return bad("cold_references", "0".into(), "must be at least 1");
        }
        if self.round_references == 0 {
            return bad("round_references", "0".into(), "must be at least 1");
        }
        if !(1..=7).contains(&self.kernel_height) {
            return bad(
                "kernel_height",
                self.kernel_height.to_string(),
                "must be within 1..=7",
            );
        }
        if !(1..=10_000).contains(&self.epochs) || self.fine_tune_epochs > 10_000 {
            return bad(
                "epochs",
                format!("{} / {}", self.epochs, self.fine_tune_epochs),
                "must be within 1..=10000 (fine_tune_epochs 0..=10000)",
            );
        }
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return bad(
                "learning_rate",
                self.learning_rate.to_string(),
                "must be finite and > 0",
            );
        }
        self.ilc(&IlcConfig::default())
            .validate()
            .context("label config `warm_start` (plateau rule)")?;
        Ok(())
    }

    /// The ILC configuration of a warm-started reference: `base` with this plateau rule.
    pub fn ilc(&self, base: &IlcConfig) -> IlcConfig {
        IlcConfig {
            plateau_window: self.plateau_window,
            plateau_gain: self.plateau_gain,
            plateau_min_trials: self.plateau_min_trials,
            ..base.clone()
        }
    }

    fn train_config(&self, seed: u64, epochs: usize) -> TrainConfig {
        TrainConfig {
            net: NetConfig {
                kernel_height: self.kernel_height,
                ..NetConfig::default()
            },
            loss: Loss::L1,
            learning_rate: self.learning_rate,
            max_epochs: epochs.max(1),
            patience: epochs.max(1),
            seed,
            ..TrainConfig::default()
        }
    }
}

/// The start of one warm-started reference.
#[derive(Debug, Clone, PartialEq)]
pub struct WarmStart {
    /// The round it belongs to (>= 1).
    pub round: usize,
    /// The ILC configuration (the warm plateau rule).
    pub ilc: IlcConfig,
    /// The first input per learned DoF, pressure units (length `q`).
    pub u0: Vec<Vec<f64>>,
}

/// One round of the curve (DIR/warm_start.json and .csv).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WarmRound {
    /// Round (0: from the model inverse).
    pub round: usize,
    /// Indices of its references.
    pub references: Vec<usize>,
    /// Training references the round's network was trained on (0 in round 0).
    pub trained_on: usize,
    /// Epochs of that training (0: none; the previous network kept or round 0).
    pub epochs: usize,
    /// Mean L1 of the network's normalised output on the references it was trained on.
    pub train_l1_normalised: Option<f64>,
    /// Mean eq. (8) error of the round's first trials, m: the network's open-loop error on
    /// references it has not seen (round 0: the model inverse's).
    pub first_trial_error_mean_m: f64,
    /// Mean eq. (8) error of the round's labels u*, m.
    pub final_error_mean_m: f64,
    /// Mean trials per reference.
    pub trials_mean: f64,
    /// Robot time of the round's trials, s.
    pub robot_time_s: f64,
    /// Robot time of the labels up to and including this round, s.
    pub robot_time_cumulative_s: f64,
}

/// The order of learning: training references first, each split in index order.
pub fn learning_order(refs: &[LabelReference]) -> Vec<&LabelReference> {
    let mut order: Vec<&LabelReference> = refs.iter().collect();
    order.sort_by_key(|r| (r.split != LabelSplit::Train, r.index));
    order
}

/// The rounds over `order` (module doc): `cold` references, then chunks of `per_round`.
pub fn rounds<T: Copy>(order: &[T], cold: usize, per_round: usize) -> Vec<Vec<T>> {
    let cold = cold.min(order.len());
    let mut out = vec![order[..cold].to_vec()];
    out.extend(order[cold..].chunks(per_round.max(1)).map(<[T]>::to_vec));
    out.retain(|r| !r.is_empty());
    out
}

/// `(y_des, u*)` of a finished reference, read back from its series file.
fn labelled(out: &Path, s: &ReferenceSummary) -> Result<LabelledReference> {
    let [series, _, _] = store::ref_paths(out, s.index);
    let cols: BTreeMap<String, Vec<f64>> = store::read_csv_columns(&series)?.into_iter().collect();
    let col = |n: &str| {
        cols.get(n)
            .with_context(|| format!("{}: column `{n}` missing", series.display()))
    };
    let yd = [
        col("ydes_q0_rad")?,
        col("ydes_q1_rad")?,
        col("ydes_q2_rad")?,
    ];
    let us = [col("ustar0_pu")?, col("ustar1_pu")?, col("ustar2_pu")?];
    let q = yd[0].len();
    if q != s.q || yd.iter().chain(&us).any(|c| c.len() != q) {
        bail!(
            "{}: ragged columns or not the summary's horizon {}",
            series.display(),
            s.q
        );
    }
    Ok(LabelledReference {
        name: format!("ref_{:03}", s.index),
        y_rel_rad: (0..q).map(|k| [yd[0][k], yd[1][k], yd[2][k]]).collect(),
        u_star: (0..q).map(|k| [us[0][k], us[1][k], us[2][k]]).collect(),
    })
}

/// The feedforward of `policy` on reference `r` as ILC inputs (per DoF, length `q`).
pub fn policy_inputs(policy: &Policy, r: &LabelReference) -> Result<Vec<Vec<f64>>> {
    let q = r.y_des.first().map_or(0, Vec::len);
    let rows: Vec<[f64; 3]> = (0..q)
        .map(|k| [r.y_des[0][k], r.y_des[1][k], r.y_des[2][k]])
        .collect();
    let u = policy
        .feedforward(&rows)
        .with_context(|| format!("warm-start feedforward of reference {}", r.index))?;
    Ok((0..3)
        .map(|d| u.iter().map(|row| row[d]).collect())
        .collect())
}

/// Folder of round `round`'s network.
pub fn round_dir(out: &Path, round: usize) -> std::path::PathBuf {
    out.join("warm").join(format!("round_{round:02}"))
}

/// Learns every unfinished reference in rounds (module doc) and returns the summaries of
/// all finished references in index order and the rounds' curve. `warm` is the config
/// (`cfg.warm_start`); the rest as [`super::generate`].
#[allow(clippy::too_many_arguments)]
pub fn generate_warm(
    out: &Path,
    cfg: &LabelConfig,
    warm: &WarmStartConfig,
    hash: &str,
    nominal: &[TransferFunction],
    refs: &[LabelReference],
    plant_for: &(dyn Fn(usize) -> Result<Box<dyn Plant>> + Sync),
    jobs: usize,
    events: &(dyn Fn(LabelEvent) + Sync),
    progress: &dyn Progress,
) -> Result<(Vec<ReferenceSummary>, Vec<WarmRound>)> {
    warm.validate()?;
    let order = learning_order(refs);
    let plan = rounds(&order, warm.cold_references, warm.round_references);
    let warm_ilc = warm.ilc(&cfg.ilc);
    let mut policy: Option<Policy> = None;
    let mut trained_on = 0usize;
    let mut curve = Vec::with_capacity(plan.len());
    let mut cumulative = 0.0;
    let mut finished: BTreeMap<usize, ReferenceSummary> = BTreeMap::new();
    for (round, members) in plan.iter().enumerate() {
        let mut epochs = 0;
        let mut train_l1 = None;
        let mut starts = BTreeMap::new();
        if round > 0 {
            let train_done: Vec<&ReferenceSummary> = finished
                .values()
                .filter(|s| s.split == LabelSplit::Train)
                .collect();
            if !train_done.is_empty() && train_done.len() != trained_on {
                let data = train_done
                    .iter()
                    .map(|s| labelled(out, s))
                    .collect::<Result<Vec<_>>>()?;
                let dir = round_dir(out, round);
                let n = if policy.is_some() {
                    warm.fine_tune_epochs
                } else {
                    warm.epochs
                };
                let loaded = Policy::load(&dir).ok().filter(|p| {
                    p.net_config().kernel_height == warm.kernel_height
                        && dir.join("trained_on.json").is_file()
                        && crate::files::read_json::<usize>(&dir.join("trained_on.json"))
                            .is_ok_and(|k| k == data.len())
                });
                let p = match loaded {
                    Some(p) => p,
                    None if n == 0 => policy.clone().context("no network to keep")?,
                    None => {
                        let what = format!("warm-start network {round}");
                        progress.begin(&what, n as u64);
                        let seed = lbic_core::derive_seed(cfg.seed, &format!("warm-cnn-{round}"));
                        let r = train_from(
                            &warm.train_config(seed, n),
                            policy.as_ref(),
                            &data,
                            &data,
                            &mut |e| progress.advance(&what, e.epoch as u64 + 1, ""),
                        )
                        .with_context(|| format!("training the {what}"))?;
                        progress.end(&what);
                        r.policy.save(&dir, None)?;
                        crate::files::write_json(&dir.join("trained_on.json"), &data.len())?;
                        r.policy
                    }
                };
                let l1 = lbic_policy::evaluate_loss(&p, &data, Loss::L1)?;
                train_l1 = Some(l1.iter().sum::<f64>() / 3.0);
                epochs = n;
                trained_on = data.len();
                policy = Some(p);
            }
            if let Some(p) = &policy {
                for r in members {
                    if store::load_summary(out, r.index, hash)?.is_none() {
                        starts.insert(
                            r.index,
                            WarmStart {
                                round,
                                ilc: warm_ilc.clone(),
                                u0: policy_inputs(p, r)?,
                            },
                        );
                    }
                }
            }
        }
        let round_refs: Vec<LabelReference> = members.iter().map(|r| (*r).clone()).collect();
        let done = super::generate(
            out,
            cfg,
            hash,
            nominal,
            &round_refs,
            plant_for,
            jobs,
            None,
            events,
            &starts,
        )?;
        if done.len() != round_refs.len() {
            bail!(
                "round {round}: {} of {} references finished",
                done.len(),
                round_refs.len()
            );
        }
        let n = done.len() as f64;
        let robot: f64 = done.iter().map(|s| s.robot_time_s).sum();
        cumulative += robot;
        curve.push(WarmRound {
            round,
            references: done.iter().map(|s| s.index).collect(),
            trained_on: if round == 0 { 0 } else { trained_on },
            epochs,
            train_l1_normalised: train_l1,
            first_trial_error_mean_m: done.iter().map(|s| s.ee_error_first_m).sum::<f64>() / n,
            final_error_mean_m: done.iter().map(|s| s.ee_error_final_m).sum::<f64>() / n,
            trials_mean: done.iter().map(|s| s.iterations_run as f64).sum::<f64>() / n,
            robot_time_s: robot,
            robot_time_cumulative_s: cumulative,
        });
        for s in done {
            finished.insert(s.index, s);
        }
    }
    Ok((finished.into_values().collect(), curve))
}

/// DIR/warm_start.csv: the curve, one row per round.
pub fn curve_csv(curve: &[WarmRound]) -> String {
    use std::fmt::Write as _;
    let mut s = String::from(
        "round,references,trained_on,epochs,first_trial_error_mean_m,final_error_mean_m,trials_mean,robot_time_s,robot_time_cumulative_s\n",
    );
    for r in curve {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{}",
            r.round,
            r.references.len(),
            r.trained_on,
            r.epochs,
            r.first_trial_error_mean_m,
            r.final_error_mean_m,
            r.trials_mean,
            r.robot_time_s,
            r.robot_time_cumulative_s
        );
    }
    s
}
