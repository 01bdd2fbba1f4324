//! `lbic train`: the CNN feedforward policy (paper Sect. 3.3) trained on an ILC-labelled
//! data set, with the kernel height F (and loss, learning rate, schedule) chosen on the
//! validation references. Also the data-set reader shared with `lbic evaluate`, a
//! synthetic data set (inverse of the nominal model) and the policy's speed figures.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use lbic_control::lifted::input_toeplitz_column;
use lbic_control::presets;
use lbic_core::fsio::write_atomic;
use lbic_policy::{
    EpochReport, LabelledReference, Loss, NetConfig, Policy, SequenceSet, TrainConfig,
    evaluate_loss, train,
};
use serde::Serialize;

use crate::plot::{self, Panel, Series, Style};
use crate::progress;

/// Train the CNN feedforward policy on an ILC data set.
///
/// One network per DoF 0-2 (FACTS architecture: six
/// convolutions over (time, DoF) of the window k-20..k+20 of the reference, then
/// 3L-256-64-16-1), Adam, early stopping on the validation loss. Every combination of
/// --kernel-heights x --losses x --learning-rates x --lr-decays is trained; the one with
/// the lowest validation mean absolute error (normalised units, mean over DoFs) is kept.
/// Writes DIR/policy.safetensors + DIR/policy.json (architecture, normalisation, tensor
/// shapes: loadable from PyTorch), DIR/selection.json, DIR/history.csv, DIR/losses.png.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// The labelled data set (folder with manifest.json, written by `lbic ilc`).
    #[arg(long)]
    pub data: PathBuf,
    /// Output folder of the policy.
    #[arg(long)]
    pub out: PathBuf,
    /// Seed of the weight initialisation and the shuffling.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Kernel heights F to try (F <= 7).
    #[arg(long, value_delimiter = ',', default_value = "1,3,5,7")]
    pub kernel_heights: Vec<usize>,
    /// Losses to try: l1, mse.
    #[arg(long, value_delimiter = ',', default_value = "l1")]
    pub losses: Vec<String>,
    /// Initial Adam learning rates to try.
    #[arg(long, value_delimiter = ',', default_value = "0.003")]
    pub learning_rates: Vec<f64>,
    /// Learning-rate factors per epoch to try (1 = constant).
    #[arg(long, value_delimiter = ',', default_value = "0.98")]
    pub lr_decays: Vec<f64>,
    /// Upper bound on epochs per candidate.
    #[arg(long, default_value_t = 150)]
    pub epochs: usize,
    /// Early-stopping patience, epochs.
    #[arg(long, default_value_t = 20)]
    pub patience: usize,
    /// References per mini-batch (each with all its windows).
    #[arg(long, default_value_t = 1)]
    pub batch_references: usize,
    /// If --data holds no data set, first write a synthetic one there: references from the
    /// planner (recorded interceptions), u* = inverse of the nominal model set A (clipped).
    #[arg(long)]
    pub synthetic: bool,
}

/// One reference of a labelled data set.
#[derive(Debug, Clone, PartialEq)]
pub struct DataRef {
    /// Index in the data set.
    pub index: usize,
    /// `train` or `validation`.
    pub split: String,
    /// Sample times, s (`y_des[k]` is wanted at `t_s[k]`).
    pub t_s: Vec<f64>,
    /// Reference, deviation from rest, rad (DoF0-2).
    pub y_des: Vec<[f64; 3]>,
    /// The ILC input u*, pressure units (DoF0-2).
    pub u_star: Vec<[f64; 3]>,
    /// Seed of the plant the labels were learned on.
    pub plant_seed: u64,
    /// Eq. (8) error of u* as recorded by the ILC run, m (if recorded).
    pub ilc_recorded_m: Option<f64>,
}

/// A labelled data set read through its manifest.
#[derive(Debug, Clone, PartialEq)]
pub struct DataSet {
    /// The folder.
    pub dir: PathBuf,
    /// Plant the labels were learned on (`sim`, `seta`, `setb`).
    pub plant: String,
    /// Rest posture, rad.
    pub rest_q_rad: [f64; 4],
    /// `true` for a synthetic data set (inverse-model labels).
    pub synthetic: bool,
    /// The references in index order.
    pub refs: Vec<DataRef>,
}

impl DataSet {
    /// References of one split.
    pub fn split(&self, name: &str) -> Vec<&DataRef> {
        self.refs.iter().filter(|r| r.split == name).collect()
    }
}

fn read_columns(path: &Path) -> Result<HashMap<String, Vec<f64>>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let header: Vec<String> = lines
        .next()
        .unwrap_or("")
        .split(',')
        .map(|s| s.trim().to_string())
        .collect();
    let mut cols = vec![Vec::new(); header.len()];
    for (ln, line) in lines.enumerate() {
        for (c, f) in line.split(',').enumerate().take(header.len()) {
            let v: f64 = f
                .trim()
                .parse()
                .with_context(|| format!("{} line {}: `{f}`", path.display(), ln + 2))?;
            cols[c].push(v);
        }
    }
    Ok(header.into_iter().zip(cols).collect())
}

/// Reads a data set written by `lbic ilc` (or [`write_synthetic`]) through `manifest.json`:
/// per reference the series CSV (`t_s`, `ydes_q{d}_rad`, `ustar{d}_pu`) and the summary JSON
/// (`plant_seed`, `ee_error_final_m`).
pub fn load_data(dir: &Path) -> Result<DataSet> {
    let mpath = dir.join("manifest.json");
    let m: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(&mpath)
            .with_context(|| format!("reading {} (is --data a data set?)", mpath.display()))?,
    )
    .with_context(|| format!("parsing {}", mpath.display()))?;
    if let Some(s) = m.get("status").and_then(|s| s.as_str())
        && s != "complete"
    {
        bail!(
            "{}: status `{s}`: the data set is not finished",
            mpath.display()
        );
    }
    let plant = m
        .get("plant")
        .and_then(|p| p.as_str())
        .unwrap_or("sim")
        .to_string();
    let rest: Vec<f64> = m
        .get("rest_q_rad")
        .and_then(|r| serde_json::from_value(r.clone()).ok())
        .unwrap_or_else(|| lbic_arm::REST_Q_RAD.to_vec());
    if rest.len() != 4 {
        bail!("{}: rest_q_rad needs 4 values", mpath.display());
    }
    let entries = m
        .get("references")
        .and_then(|r| r.as_array())
        .with_context(|| format!("{}: no `references` list", mpath.display()))?;
    let mut refs = Vec::with_capacity(entries.len());
    for e in entries {
        let index = e.get("index").and_then(|v| v.as_u64()).unwrap_or(0) as usize;
        let split = e
            .get("split")
            .and_then(|v| v.as_str())
            .unwrap_or("train")
            .to_string();
        let series = dir.join(e.get("series").and_then(|v| v.as_str()).unwrap_or(""));
        let cols = read_columns(&series)?;
        let col = |name: &str| -> Result<&Vec<f64>> {
            cols.get(name)
                .with_context(|| format!("{}: column `{name}` missing", series.display()))
        };
        let t_s = col("t_s")?.clone();
        let yd = [
            col("ydes_q0_rad")?,
            col("ydes_q1_rad")?,
            col("ydes_q2_rad")?,
        ];
        let us = [col("ustar0_pu")?, col("ustar1_pu")?, col("ustar2_pu")?];
        let q = t_s.len();
        if q == 0 || yd.iter().chain(&us).any(|c| c.len() != q) {
            bail!("{}: empty or ragged columns", series.display());
        }
        let y_des = (0..q).map(|k| [yd[0][k], yd[1][k], yd[2][k]]).collect();
        let u_star = (0..q).map(|k| [us[0][k], us[1][k], us[2][k]]).collect();
        let summary: Option<serde_json::Value> = e
            .get("summary")
            .and_then(|v| v.as_str())
            .and_then(|p| std::fs::read_to_string(dir.join(p)).ok())
            .and_then(|t| serde_json::from_str(&t).ok());
        let plant_seed = summary
            .as_ref()
            .and_then(|s| s.get("plant_seed"))
            .and_then(|v| v.as_u64())
            .unwrap_or(index as u64);
        let ilc_recorded_m = summary
            .as_ref()
            .and_then(|s| s.get("ee_error_final_m"))
            .and_then(|v| v.as_f64());
        refs.push(DataRef {
            index,
            split,
            t_s,
            y_des,
            u_star,
            plant_seed,
            ilc_recorded_m,
        });
    }
    refs.sort_by_key(|r| r.index);
    Ok(DataSet {
        dir: dir.to_path_buf(),
        plant,
        rest_q_rad: [rest[0], rest[1], rest[2], rest[3]],
        synthetic: m
            .get("synthetic")
            .and_then(|v| v.as_bool())
            .unwrap_or(false),
        refs,
    })
}

/// Inverse of the nominal model set A per DoF, `u = pinv(Bu) y_des` (lifted, x0 = 0), clipped
/// to the pressure limits of both muscles and the ILC limits: the labels of a synthetic set.
pub fn inverse_model_labels(y_des: &[[f64; 3]]) -> Vec<[f64; 3]> {
    let models = presets::set_a();
    let limits = lbic_arm::PressureLimits::default();
    let q = y_des.len();
    let mut u = vec![[0.0; 3]; q];
    for d in 0..3 {
        let col = input_toeplitz_column(&models[d], q);
        let r: Vec<f64> = y_des.iter().map(|y| y[d]).collect();
        let ud = lbic_control::ilc::pinv_bu_apply(&col, models[d].delay(), &r);
        let (lo, hi) = limits.u_range(d);
        for k in 0..q {
            u[k][d] = ud[k].clamp(lo, hi);
        }
    }
    u
}

/// Writes a synthetic data set into `dir` in the format of `lbic ilc`: 43 references drawn
/// as `lbic ilc` draws them (30 train, 13 validation), labels from [`inverse_model_labels`],
/// plant `seta` (on which these labels are nearly what ILC would learn).
pub fn write_synthetic(dir: &Path, seed: u64) -> Result<()> {
    let cfg = crate::labels::LabelConfig {
        seed,
        ..crate::labels::LabelConfig::default()
    };
    let csv = ["../shared/data", "/work/shared/data"]
        .iter()
        .map(|d| Path::new(d).join("pamy1_interceptions.csv"))
        .find(|p| p.exists());
    let (refs, origin) = crate::labels::references::sample_references(
        &cfg.plan,
        &cfg.sampler,
        cfg.references,
        cfg.n_train(),
        seed,
        csv.as_deref(),
    )?;
    std::fs::create_dir_all(dir.join("refs"))?;
    let mut list = Vec::new();
    for r in &refs {
        let q = r.t_s.len();
        let y: Vec<[f64; 3]> = (0..q)
            .map(|k| [r.y_des[0][k], r.y_des[1][k], r.y_des[2][k]])
            .collect();
        let u = inverse_model_labels(&y);
        let mut text = String::from(
            "k,t_s,ydes_q0_rad,ydes_q1_rad,ydes_q2_rad,ustar0_pu,ustar1_pu,ustar2_pu\n",
        );
        for k in 0..q {
            text.push_str(&format!(
                "{k},{},{},{},{},{},{},{}\n",
                r.t_s[k], y[k][0], y[k][1], y[k][2], u[k][0], u[k][1], u[k][2]
            ));
        }
        let series = format!("refs/ref_{:03}.csv", r.index);
        let summary = format!("refs/ref_{:03}.json", r.index);
        write_atomic(&dir.join(&series), text.as_bytes())?;
        let s = serde_json::json!({
            "index": r.index,
            "split": r.split.as_str(),
            "plant_seed": lbic_core::derive_seed(seed, &format!("synthetic-plant-{}", r.index)),
            "synthetic": true,
        });
        write_atomic(
            &dir.join(&summary),
            serde_json::to_string_pretty(&s)?.as_bytes(),
        )?;
        list.push(serde_json::json!({
            "index": r.index, "split": r.split.as_str(), "series": series, "summary": summary,
        }));
    }
    let manifest = serde_json::json!({
        "what": "SYNTHETIC labelled data set: references as `lbic ilc` draws them, u* = inverse of the nominal model set A (pinv(Bu) y_des, clipped); not ILC labels",
        "status": "complete",
        "synthetic": true,
        "plant": "seta",
        "rest_q_rad": lbic_arm::REST_Q_RAD,
        "references_from": origin,
        "units": {"angles": "rad, deviations from rest_q_rad", "inputs": "pressure units", "time": "s; row k: u applied during [t_s - 0.01, t_s), y wanted at t_s"},
        "references": list,
    });
    write_atomic(
        &dir.join("manifest.json"),
        serde_json::to_string_pretty(&manifest)?.as_bytes(),
    )?;
    Ok(())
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

fn parse_loss(s: &str) -> Result<Loss> {
    Ok(match s.trim().to_ascii_lowercase().as_str() {
        "l1" | "mae" => Loss::L1,
        "mse" | "l2" => Loss::Mse,
        other => bail!("--losses: unknown loss `{other}` (l1, mse)"),
    })
}

/// One trained candidate of the selection.
#[derive(Debug, Clone, Serialize)]
struct Candidate {
    kernel_height: usize,
    loss: Loss,
    learning_rate: f64,
    lr_decay_per_epoch: f64,
    epochs_run: usize,
    best_epoch: [usize; 3],
    stop: lbic_policy::StopReason,
    val_l1_normalised: [f64; 3],
    val_l1_mean_normalised: f64,
    val_mae_pu: [f64; 3],
    train_l1_normalised: [f64; 3],
    train_time_s: f64,
}

/// Runs `lbic train`.
pub fn run(args: &TrainArgs) -> Result<()> {
    if args.synthetic && !args.data.join("manifest.json").exists() {
        eprintln!(
            "writing a SYNTHETIC data set (inverse of model set A) to {}",
            args.data.display()
        );
        write_synthetic(&args.data, args.seed)?;
    }
    let data = load_data(&args.data)?;
    let train_refs = labelled(&data.split("train"));
    let val_refs = labelled(&data.split("validation"));
    if train_refs.is_empty() || val_refs.is_empty() {
        bail!(
            "{}: need train and validation references (got {} and {})",
            args.data.display(),
            train_refs.len(),
            val_refs.len()
        );
    }
    let losses = args
        .losses
        .iter()
        .map(|s| parse_loss(s))
        .collect::<Result<Vec<_>>>()?;
    let mut grid = Vec::new();
    for &f in &args.kernel_heights {
        for &loss in &losses {
            for &lr in &args.learning_rates {
                for &decay in &args.lr_decays {
                    grid.push(TrainConfig {
                        net: NetConfig {
                            kernel_height: f,
                            ..NetConfig::default()
                        },
                        loss,
                        learning_rate: lr,
                        lr_decay_per_epoch: decay,
                        batch_references: args.batch_references,
                        max_epochs: args.epochs,
                        patience: args.patience,
                        seed: args.seed,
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
    std::fs::create_dir_all(&args.out)?;
    let first = &grid[0];
    let train_windows = SequenceSet::build(&train_refs, first)?.windows();
    let val_windows = SequenceSet::build(&val_refs, first)?.windows();
    eprintln!(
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
    );
    let mut candidates = Vec::new();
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
        let pb = progress::bar(cfg.max_epochs as u64, &what);
        let t0 = Instant::now();
        let result = train(cfg, &train_refs, &val_refs, &mut |r: &EpochReport| {
            pb.set_position(r.epoch as u64 + 1);
            pb.set_message(format!(
                "train {:.4} val {:.4} best {:.4}",
                r.train_loss.iter().sum::<f64>() / 3.0,
                r.val_loss.iter().sum::<f64>() / 3.0,
                r.best_val_loss.iter().sum::<f64>() / 3.0
            ));
        });
        pb.finish_and_clear();
        let out = match result {
            Ok(o) => o,
            Err(lbic_policy::PolicyError::InvalidData(m)) if m.contains("diverged") => {
                eprintln!("{what}: skipped: {m}");
                continue;
            }
            Err(e) => return Err(e.into()),
        };
        let train_time_s = t0.elapsed().as_secs_f64();
        let val_l1 = evaluate_loss(&out.policy, &val_refs, Loss::L1)?;
        let train_l1 = evaluate_loss(&out.policy, &train_refs, Loss::L1)?;
        let mean_l1 = val_l1.iter().sum::<f64>() / 3.0;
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
            val_l1_mean_normalised: mean_l1,
            val_mae_pu: [
                val_l1[0] * scale[0],
                val_l1[1] * scale[1],
                val_l1[2] * scale[2],
            ],
            train_l1_normalised: train_l1,
            train_time_s,
        };
        eprintln!(
            "{what}: {} epochs in {:.0} s, validation MAE {:.0} / {:.0} / {:.0} pu",
            c.epochs_run, train_time_s, c.val_mae_pu[0], c.val_mae_pu[1], c.val_mae_pu[2]
        );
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
    let summary = serde_json::json!({
        "data": data.dir.display().to_string(),
        "synthetic_labels": data.synthetic,
        "train_references": train_refs.len(),
        "validation_references": val_refs.len(),
        "train_windows": train_windows,
        "validation_windows": val_windows,
        "config": grid[histories[bi].0],
        "chosen": chosen,
        "selection_metric": "validation mean absolute error of the normalised output, mean over DoF0-2",
    });
    outcome.policy.save(&args.out, Some(summary.clone()))?;
    let selection =
        serde_json::json!({ "chosen": bi, "candidates": candidates, "summary": summary });
    write_atomic(
        &args.out.join("selection.json"),
        serde_json::to_string_pretty(&selection)?.as_bytes(),
    )?;
    let mut csv = String::from(
        "candidate,epoch,learning_rate,train_loss0,train_loss1,train_loss2,val_loss0,val_loss1,val_loss2\n",
    );
    for (ci, h) in &histories {
        for r in h {
            csv.push_str(&format!(
                "{ci},{},{},{},{},{},{},{},{}\n",
                r.epoch,
                r.learning_rate,
                r.train_loss[0],
                r.train_loss[1],
                r.train_loss[2],
                r.val_loss[0],
                r.val_loss[1],
                r.val_loss[2]
            ));
        }
    }
    write_atomic(&args.out.join("history.csv"), csv.as_bytes())?;
    let h = &histories[bi].1;
    let panels: Vec<Panel> = (0..3)
        .map(|d| {
            let e: Vec<f64> = h.iter().map(|r| r.epoch as f64).collect();
            let tr: Vec<f64> = h.iter().map(|r| r.train_loss[d]).collect();
            let va: Vec<f64> = h.iter().map(|r| r.val_loss[d]).collect();
            Panel {
                title: format!("pi_{d} (DoF{d}), F = {}", chosen.kernel_height),
                x_label: "epoch".into(),
                y_label: format!("{:?} loss (normalised)", chosen.loss),
                log_x: false,
                series: vec![
                    Series::new("train", &e, &tr, Style::Line, 0),
                    Series::new("validation", &e, &va, Style::Line, 1),
                ],
            }
        })
        .collect();
    plot::save_grid(
        &args.out.join("losses.png"),
        "CNN policy training",
        &panels,
        1,
        3,
        (500, 360),
    )?;
    crate::emit(&format!(
        "chose F = {} ({:?}, lr {}, decay {}): validation MAE {:.0} / {:.0} / {:.0} pu (DoF0-2), {} epochs, {:.0} s; wrote {}/{{policy.safetensors,policy.json,selection.json,history.csv,losses.png}}",
        chosen.kernel_height,
        chosen.loss,
        chosen.learning_rate,
        chosen.lr_decay_per_epoch,
        chosen.val_mae_pu[0],
        chosen.val_mae_pu[1],
        chosen.val_mae_pu[2],
        chosen.epochs_run,
        chosen.train_time_s,
        args.out.display()
    ))
}

/// A planner reference of `n` samples (relative, rad) for the benches.
fn bench_reference() -> Result<Vec<[f64; 3]>> {
    let planner = lbic_plan::Planner::new(lbic_plan::PlanConfig::default())?;
    let plan = planner.plan(&lbic_plan::HitTarget {
        point_world_m: [0.65, 0.25, 1.07],
        t_hit_s: 0.9,
    })?;
    Ok(plan.reference.samples.iter().map(|s| s.q_rel_rad).collect())
}

/// Speed figures: `cnn_feedforward_ms` (feedforward of one whole reference of about 260
/// samples, three networks of the FACTS architecture with F = 3, median over `reps`) and
/// `train_epoch_s` (one training epoch on 30 references of inverse-model labels, one reference
/// per batch, plus the validation pass on one reference).
pub fn benches(reps: usize) -> Result<Vec<(String, f64)>> {
    let y = bench_reference()?;
    let net = NetConfig::default();
    let w = (0..3)
        .map(|d| lbic_policy::NetWeights::init(&net, d))
        .collect();
    let policy = Policy::new(w, lbic_policy::Normalisation::default())?;
    policy.feedforward(&y)?;
    let ff_s = crate::cmd::bench::median_s(reps.max(1), || {
        let _ = std::hint::black_box(policy.feedforward(std::hint::black_box(&y)));
    });
    let u = inverse_model_labels(&y);
    let r = LabelledReference {
        name: "bench".into(),
        y_rel_rad: y.clone(),
        u_star: u,
    };
    let train_refs: Vec<LabelledReference> = vec![r.clone(); 30];
    let cfg = TrainConfig {
        max_epochs: 1,
        ..TrainConfig::default()
    };
    let t0 = Instant::now();
    train(&cfg, &train_refs, std::slice::from_ref(&r), &mut |_| {})?;
    let epoch_s = t0.elapsed().as_secs_f64();
    Ok(vec![
        ("cnn_feedforward_ms".into(), ff_s * 1e3),
        ("train_epoch_s".into(), epoch_s),
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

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
        let args = TrainArgs {
            data: data.clone(),
            out: out.clone(),
            seed: 1,
            kernel_heights: vec![7],
            losses: vec!["l1".into()],
            learning_rates: vec![1e-3],
            lr_decays: vec![1.0],
            epochs: 1,
            patience: 1,
            batch_references: 4,
            synthetic: true,
        };
        run(&args).unwrap();
        let set = load_data(&data).unwrap();
        assert!(set.synthetic);
        assert_eq!(set.split("train").len(), 30);
        assert_eq!(set.split("validation").len(), 13);
        let p = Policy::load(&out).unwrap();
        assert_eq!(p.net_config().kernel_height, 7);
        crate::cmd::evaluate::run(&crate::cmd::evaluate::EvaluateArgs {
            data: data.clone(),
            policy: out.clone(),
            out: eval.clone(),
            plant: None,
            fig5_index: None,
        })
        .unwrap();
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(eval.join("metrics.json")).unwrap())
                .unwrap();
        for k in [
            "ff_train_m",
            "ff_validation_m",
            "ilc_train_m",
            "ilc_validation_m",
            "lbic_train_m",
            "lbic_validation_m",
        ] {
            let v = m[k].as_f64().unwrap_or(f64::NAN);
            assert!(v.is_finite() && v > 0.0 && v < 1.0, "{k} = {v}");
        }
        assert!(eval.join("fig4_errors.png").exists());
        for d in [data, out, eval] {
            let _ = std::fs::remove_dir_all(d);
        }
    }
}
