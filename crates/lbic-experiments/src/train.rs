//! The training stage (paper Sect. 3.3): the three CNN feedforward networks pi_0..pi_2 on a
//! labelled data set, one candidate per combination of kernel height F, loss, learning
//! rate and decay, the one with the lowest validation mean absolute error kept.
//!
//! One network per DoF 0-2 (FACTS architecture: six convolutions over (time, DoF) of the
//! window k-20..k+20 of the reference, then 3L-256-64-16-1), Adam, early stopping on the
//! validation loss (`lbic-policy`). Writes DIR/policy.safetensors + DIR/policy.json
//! (architecture, normalisation, tensor shapes: loadable from PyTorch), DIR/selection.json
//! and DIR/history.csv.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use lbic_core::fsio::write_atomic;
use lbic_policy::{
    EpochReport, LabelledReference, Loss, NetConfig, PolicyError, SequenceSet, StopReason,
    TrainConfig, evaluate_loss, train,
};
use serde::{Deserialize, Serialize};

use crate::labels::references::LabelSplit;
use crate::labels::store::{DataRef, load_data, write_synthetic};
use crate::progress::Progress;

/// Options of the stage (the selection grid is the product of the four lists).
#[derive(Debug, Clone, PartialEq)]
pub struct TrainOptions {
    /// The labelled data set (folder with manifest.json, written by the label stage).
    pub data: PathBuf,
    /// Output folder of the policy.
    pub out: PathBuf,
    /// Seed of the weight initialisation and the shuffling.
    pub seed: u64,
    /// Kernel heights F to try (F <= 7).
    pub kernel_heights: Vec<usize>,
    /// Losses to try.
    pub losses: Vec<Loss>,
    /// Initial Adam learning rates to try.
    pub learning_rates: Vec<f64>,
    /// Learning-rate factors per epoch to try (1 = constant).
    pub lr_decays: Vec<f64>,
    /// Upper bound on epochs per candidate.
    pub epochs: usize,
    /// Early-stopping patience, epochs.
    pub patience: usize,
    /// References per mini-batch (each with all its windows).
    pub batch_references: usize,
    /// If `data` holds no data set, first write a synthetic one there (inverse-model labels).
    pub synthetic: bool,
}

impl TrainOptions {
    /// The paper's grid (F in 1, 3, 5, 7; L1; lr 0.003 with decay 0.98; 150 epochs,
    /// patience 20, one reference per batch).
    pub fn new(data: impl Into<PathBuf>, out: impl Into<PathBuf>, seed: u64) -> Self {
        Self {
            data: data.into(),
            out: out.into(),
            seed,
            kernel_heights: vec![1, 3, 5, 7],
            losses: vec![Loss::L1],
            learning_rates: vec![0.003],
            lr_decays: vec![0.98],
            epochs: 150,
            patience: 20,
            batch_references: 1,
            synthetic: false,
        }
    }
}

/// Parses a loss name (`l1`/`mae`, `mse`/`l2`).
pub fn parse_loss(s: &str) -> Result<Loss> {
    Ok(match s.trim().to_ascii_lowercase().as_str() {
        "l1" | "mae" => Loss::L1,
        "mse" | "l2" => Loss::Mse,
        other => bail!("unknown loss `{other}` (l1, mse)"),
    })
}

/// One trained candidate of the selection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    /// Kernel height F.
    pub kernel_height: usize,
    /// Loss.
    pub loss: Loss,
    /// Initial learning rate.
    pub learning_rate: f64,
    /// Learning-rate factor per epoch.
    pub lr_decay_per_epoch: f64,
    /// Epochs trained.
    pub epochs_run: usize,
    /// Epoch of each network's best validation loss.
    pub best_epoch: [usize; 3],
    /// Why training stopped.
    pub stop: StopReason,
    /// Validation L1 of the normalised output per network.
    pub val_l1_normalised: [f64; 3],
    /// Its mean over the networks (the selection criterion).
    pub val_l1_mean_normalised: f64,
    /// Validation mean absolute error per network, pressure units.
    pub val_mae_pu: [f64; 3],
    /// Training L1 of the normalised output per network.
    pub train_l1_normalised: [f64; 3],
    /// Wall time of the training, s.
    pub train_time_s: f64,
}

/// DIR/selection.json: every candidate and the chosen one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Selection {
    /// Index of the chosen candidate in `candidates`.
    pub chosen: usize,
    /// Every trained candidate.
    pub candidates: Vec<Candidate>,
    /// The data, the chosen configuration and the criterion.
    pub summary: SelectionSummary,
}

/// The summary of a selection (also the `training` entry of DIR/policy.json).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SelectionSummary {
    /// The data-set folder.
    pub data: String,
    /// The labels were synthetic.
    pub synthetic_labels: bool,
    /// Training references.
    pub train_references: usize,
    /// Validation references.
    pub validation_references: usize,
    /// Training windows.
    pub train_windows: usize,
    /// Validation windows.
    pub validation_windows: usize,
    /// The chosen candidate's training configuration.
    pub config: TrainConfig,
    /// The chosen candidate.
    pub chosen: Candidate,
    /// What the selection minimised.
    pub selection_metric: String,
}

/// A candidate that was not kept in the selection, and why.
#[derive(Debug, Clone, PartialEq)]
pub enum Skipped {
    /// Its training diverged (a non-finite validation loss) at `epoch`.
    Diverged {
        /// Description of the candidate.
        what: String,
        /// The epoch.
        epoch: usize,
    },
}

/// What the stage produced.
#[derive(Debug, Clone)]
pub struct TrainOutcome {
    /// Every trained candidate.
    pub candidates: Vec<Candidate>,
    /// Index of the chosen one in `candidates`.
    pub chosen: usize,
    /// The chosen candidate's epoch history.
    pub history: Vec<EpochReport>,
    /// Candidates that were skipped.
    pub skipped: Vec<Skipped>,
    /// Training and validation windows.
    pub windows: [usize; 2],
    /// The labels were synthetic.
    pub synthetic: bool,
}

impl TrainOutcome {
    /// The chosen candidate.
    pub fn chosen(&self) -> Option<&Candidate> {
        self.candidates.get(self.chosen)
    }
}

fn labelled(refs: &[&DataRef]) -> Vec<LabelledReference> {
    refs.iter()
        .map(|r| LabelledReference {
            name: format!("ref_{:03}", r.index),
            y_rel_rad: r.y_des.clone(),
            u_star: r.u_star.clone(),
        })
        .collect()
}

fn grid(opts: &TrainOptions) -> Result<Vec<TrainConfig>> {
    let mut grid = Vec::new();
    for &f in &opts.kernel_heights {
        for &loss in &opts.losses {
            for &lr in &opts.learning_rates {
                for &decay in &opts.lr_decays {
                    grid.push(TrainConfig {
                        net: NetConfig {
                            kernel_height: f,
                            ..NetConfig::default()
                        },
                        loss,
                        learning_rate: lr,
                        lr_decay_per_epoch: decay,
                        batch_references: opts.batch_references,
                        max_epochs: opts.epochs,
                        patience: opts.patience,
                        seed: opts.seed,
                        ..TrainConfig::default()
                    });
                }
            }
        }
    }
    if grid.is_empty() {
        bail!("empty selection grid");
    }
    for c in &grid {
        c.validate()
            .with_context(|| format!("candidate F = {}", c.net.kernel_height))?;
    }
    Ok(grid)
}

/// DIR/history.csv: every candidate's epochs.
fn history_csv(histories: &[(usize, Vec<EpochReport>)]) -> String {
    let mut csv = String::from(
        "candidate,epoch,learning_rate,train_loss0,train_loss1,train_loss2,val_loss0,val_loss1,val_loss2\n",
    );
    for (ci, h) in histories {
        for r in h {
            let _ = writeln!(
                csv,
                "{ci},{},{},{},{},{},{},{},{}",
                r.epoch,
                r.learning_rate,
                r.train_loss[0],
                r.train_loss[1],
                r.train_loss[2],
                r.val_loss[0],
                r.val_loss[1],
                r.val_loss[2]
            );
        }
    }
    csv
}

/// Trains one candidate of the grid and measures it; `Err(Skipped)` when its training
/// diverged (reported as a note).
fn train_candidate(
    cfg: &TrainConfig,
    what: &str,
    train_refs: &[LabelledReference],
    val_refs: &[LabelledReference],
    progress: &dyn Progress,
) -> Result<std::result::Result<(Candidate, lbic_policy::TrainOutcome), Skipped>> {
    progress.begin(what, cfg.max_epochs as u64);
    let t0 = Instant::now();
    let result = train(cfg, train_refs, val_refs, &mut |r: &EpochReport| {
        progress.advance(
            what,
            r.epoch as u64 + 1,
            &format!(
                "train {:.4} val {:.4} best {:.4}",
                r.train_loss.iter().sum::<f64>() / 3.0,
                r.val_loss.iter().sum::<f64>() / 3.0,
                r.best_val_loss.iter().sum::<f64>() / 3.0
            ),
        );
    });
    progress.end(what);
    let out = match result {
        Ok(o) => o,
        Err(e @ PolicyError::Diverged { epoch, .. }) => {
            progress.note(&format!("{what}: skipped: {e}"));
            return Ok(Err(Skipped::Diverged {
                what: what.to_string(),
                epoch,
            }));
        }
        Err(e) => return Err(e.into()),
    };
    let train_time_s = t0.elapsed().as_secs_f64();
    let val_l1 = evaluate_loss(&out.policy, val_refs, Loss::L1)?;
    let train_l1 = evaluate_loss(&out.policy, train_refs, Loss::L1)?;
    let scale = cfg.normalisation.u_scale;
    let c = Candidate {
        kernel_height: cfg.net.kernel_height,
        loss: cfg.loss,
        learning_rate: cfg.learning_rate,
        lr_decay_per_epoch: cfg.lr_decay_per_epoch,
        epochs_run: out.history.len(),
        best_epoch: out.best_epoch,
        stop: out.stop,
        val_l1_normalised: val_l1,
        val_l1_mean_normalised: val_l1.iter().sum::<f64>() / 3.0,
        val_mae_pu: [
            val_l1[0] * scale[0],
            val_l1[1] * scale[1],
            val_l1[2] * scale[2],
        ],
        train_l1_normalised: train_l1,
        train_time_s,
    };
    Ok(Ok((c, out)))
}

/// Runs the stage (module doc). Progress: one task per candidate, advanced per epoch.
pub fn run_train(opts: &TrainOptions, progress: &dyn Progress) -> Result<TrainOutcome> {
    if opts.synthetic {
        // The synthetic data set is written under its folder's lock, and only once.
        let _data_lock = crate::files::lock_output(&opts.data, progress)?;
        if !opts.data.join("manifest.json").exists() {
            progress.note(&format!(
                "writing a SYNTHETIC data set (inverse of model set A) to {}",
                opts.data.display()
            ));
            write_synthetic(&opts.data, opts.seed)?;
        }
    }
    // One run per folder: the lock is held until the stage returns.
    let _lock = crate::files::lock_output(&opts.out, progress)?;
    let data = load_data(&opts.data)?;
    let train_refs = labelled(&data.split(LabelSplit::Train));
    let val_refs = labelled(&data.split(LabelSplit::Validation));
    if train_refs.is_empty() || val_refs.is_empty() {
        bail!(
            "{}: need train and validation references (got {} and {})",
            opts.data.display(),
            train_refs.len(),
            val_refs.len()
        );
    }
    let grid = grid(opts)?;
    let first = &grid[0];
    let train_windows = SequenceSet::build(&train_refs, first)?.windows();
    let val_windows = SequenceSet::build(&val_refs, first)?.windows();
    progress.note(&format!(
        "{} training windows ({} references), {} validation windows ({} references){}",
        train_windows,
        train_refs.len(),
        val_windows,
        val_refs.len(),
        if data.synthetic {
            ", SYNTHETIC labels"
        } else {
            ""
        }
    ));
    let mut candidates = Vec::new();
    let mut skipped = Vec::new();
    let mut best: Option<(f64, usize, lbic_policy::TrainOutcome)> = None;
    let mut histories = Vec::new();
    for (ci, cfg) in grid.iter().enumerate() {
        let what = format!(
            "F={} {:?} lr={} ({}/{})",
            cfg.net.kernel_height,
            cfg.loss,
            cfg.learning_rate,
            ci + 1,
            grid.len()
        );
        let (c, out) = match train_candidate(cfg, &what, &train_refs, &val_refs, progress)? {
            Ok(r) => r,
            Err(skip) => {
                skipped.push(skip);
                continue;
            }
        };
        let (mean_l1, train_time_s) = (c.val_l1_mean_normalised, c.train_time_s);
        progress.note(&format!(
            "{what}: {} epochs in {:.0} s, validation MAE {:.0} / {:.0} / {:.0} pu",
            c.epochs_run, train_time_s, c.val_mae_pu[0], c.val_mae_pu[1], c.val_mae_pu[2]
        ));
        histories.push((ci, out.history.clone()));
        candidates.push(c);
        if best.as_ref().is_none_or(|(b, _, _)| mean_l1 < *b) {
            best = Some((mean_l1, candidates.len() - 1, out));
        }
    }
    let Some((_, bi, outcome)) = best else {
        bail!("no candidate trained");
    };
    let chosen = &candidates[bi];
    let summary = SelectionSummary {
        data: data.dir.display().to_string(),
        synthetic_labels: data.synthetic,
        train_references: train_refs.len(),
        validation_references: val_refs.len(),
        train_windows,
        validation_windows: val_windows,
        config: grid[histories[bi].0].clone(),
        chosen: chosen.clone(),
        selection_metric:
            "validation mean absolute error of the normalised output, mean over DoF0-2".into(),
    };
    outcome
        .policy
        .save(&opts.out, Some(serde_json::to_value(&summary)?))?;
    let selection = Selection {
        chosen: bi,
        candidates: candidates.clone(),
        summary,
    };
    crate::files::write_json(&opts.out.join("selection.json"), &selection)?;
    write_atomic(
        &opts.out.join("history.csv"),
        history_csv(&histories).as_bytes(),
    )?;
    let history = histories[bi].1.clone();
    Ok(TrainOutcome {
        candidates,
        chosen: bi,
        history,
        skipped,
        windows: [train_windows, val_windows],
        synthetic: data.synthetic,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::labels::store::inverse_model_labels;
    use lbic_control::presets;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("lbic-train-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn inverse_labels_reproduce_the_reference_on_the_nominal_model_where_unclipped() {
        // A slow, small reference needs no clipping: set A driven by u reproduces y_des.
        let q = 150;
        let y: Vec<[f64; 3]> = (0..q)
            .map(|k| {
                let s = (std::f64::consts::PI * (k + 1) as f64 / q as f64).sin();
                [0.05 * s * s, 0.01 * s * s, 0.05 * s * s]
            })
            .collect();
        let u = inverse_model_labels(&y);
        let models = presets::set_a();
        for d in 0..3 {
            // lifted convention: the output after step k (time k+1) is y_des[k]
            let mut st = lbic_control::TfState::rest(&models[d]);
            for k in 0..q {
                let yk = models[d].step(&mut st, u[k][d], 0.0);
                assert!(
                    (yk - y[k][d]).abs() < 1e-9,
                    "DoF{d} k{k}: {yk} vs {}",
                    y[k][d]
                );
            }
        }
    }

    #[test]
    fn synthetic_data_set_trains_and_evaluates_end_to_end() {
        let data = tmp("data");
        let out = tmp("policy");
        let eval = tmp("eval");
        let opts = TrainOptions {
            kernel_heights: vec![7],
            learning_rates: vec![1e-3],
            lr_decays: vec![1.0],
            epochs: 1,
            patience: 1,
            batch_references: 4,
            synthetic: true,
            ..TrainOptions::new(&data, &out, 1)
        };
        let t = run_train(&opts, &crate::progress::Silent).unwrap();
        assert_eq!(t.chosen().map(|c| c.kernel_height), Some(7));
        let set = load_data(&data).unwrap();
        assert!(set.synthetic);
        assert_eq!(set.split(LabelSplit::Train).len(), 30);
        assert_eq!(set.split(LabelSplit::Validation).len(), 13);
        let p = lbic_policy::Policy::load(&out).unwrap();
        assert_eq!(p.net_config().kernel_height, 7);
        let e = crate::evaluate::run_evaluate(
            &crate::evaluate::EvaluateOptions::new(&data, &out, &eval),
            &crate::progress::Silent,
        )
        .unwrap();
        let m = &e.metrics.summary;
        for (k, v) in [
            ("ff_train_m", m.ff_train_m),
            ("ff_validation_m", m.ff_validation_m),
            ("ilc_train_m", m.ilc_train_m),
            ("ilc_validation_m", m.ilc_validation_m),
            ("lbic_train_m", m.lbic_train_m),
            ("lbic_validation_m", m.lbic_validation_m),
        ] {
            assert!(v.is_some_and(|v| v > 0.0 && v < 1.0), "{k} = {v:?}");
        }
        // The file says the same as the returned metrics.
        let file: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(eval.join("metrics.json")).unwrap())
                .unwrap();
        assert_eq!(file["lbic_train_m"].as_f64(), m.lbic_train_m);
        // ... and reads back as the same summary.
        let back: crate::evaluate::EvaluateSummary =
            crate::files::read_json(&eval.join("metrics.json")).unwrap();
        assert_eq!(&back, m);
        // Weights with flipped bytes fail their recorded checksum, naming the file (issue
        // 18: they used to load and move the error from 0.102 to 0.127 m).
        let wpath = out.join("policy.safetensors");
        let good = std::fs::read(&wpath).unwrap();
        let mut bad = good.clone();
        let n = bad.len();
        for b in &mut bad[n - 400..n - 300] {
            *b ^= 0x01;
        }
        std::fs::write(&wpath, &bad).unwrap();
        let eval_opts = crate::evaluate::EvaluateOptions::new(&data, &out, &eval);
        let err = crate::evaluate::run_evaluate(&eval_opts, &crate::progress::Silent).unwrap_err();
        assert!(format!("{err:#}").contains("policy.safetensors"), "{err:#}");
        std::fs::write(&wpath, &good).unwrap();
        // A series cut short is refused with the file's name.
        let series = data.join("refs/ref_000.csv");
        let text = std::fs::read_to_string(&series).unwrap();
        let cut = &text[..text.len() / 2];
        let cut = &cut[..cut.rfind('\n').unwrap() + 5];
        std::fs::write(&series, cut).unwrap();
        let err = load_data(&data).unwrap_err();
        assert!(format!("{err:#}").contains("ref_000.csv"), "{err:#}");
        for d in [data, out, eval] {
            let _ = std::fs::remove_dir_all(d);
        }
    }
}
