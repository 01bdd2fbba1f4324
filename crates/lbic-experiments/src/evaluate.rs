//! The evaluation stage (paper Sect. 4.1, Fig. 4 and 5): eq. (8) tracking errors of ILC
//! (u* replayed open loop), the CNN feedforward alone and LBIC (CNN feedforward + PID) on
//! every train and validation reference, each on a fresh plant of the reference's seed.
//! Writes DIR/metrics.json and DIR/per_reference.csv.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Context, Result};
use lbic_control::tracking::{TrackingConfig, TrackingMode, TrackingRun, replay, run_tracking};
use lbic_core::fsio::write_atomic;
use lbic_policy::Policy;
use serde::{Deserialize, Serialize};

use crate::files::nullable;
use crate::labels::references::LabelSplit;
use crate::labels::store::{DataRef, DataSet, load_data};
use crate::plant::PlantKind;
use crate::progress::Progress;

/// Options of the stage.
#[derive(Debug, Clone, PartialEq)]
pub struct EvaluateOptions {
    /// The labelled data set (folder with manifest.json).
    pub data: PathBuf,
    /// The policy folder written by the training stage.
    pub policy: PathBuf,
    /// Output folder.
    pub out: PathBuf,
    /// Plant to run on (default: the plant the data set was learned on).
    pub plant: Option<PlantKind>,
    /// The real robot instead of the plant (on the wall clock), see [`crate::hardware`];
    /// one connection per reference.
    pub robot: Option<crate::hardware::RobotSpec>,
    /// The world: the simulated arm (rest posture, joint ranges) and the geometry of
    /// eq. (8). Its rest posture must be the data set's (the labels' references are
    /// deviations from it). Written to DIR/scene.toml.
    pub scene: crate::scene::Scene,
}

impl EvaluateOptions {
    /// Evaluates the policy in `policy` on the data set in `data` in the default scene, on
    /// the data set's plant, into `out`.
    pub fn new(
        data: impl Into<PathBuf>,
        policy: impl Into<PathBuf>,
        out: impl Into<PathBuf>,
    ) -> Self {
        Self {
            data: data.into(),
            policy: policy.into(),
            out: out.into(),
            plant: None,
            robot: None,
            scene: crate::scene::Scene::default(),
        }
    }
}

/// Eq. (8) errors of one reference, m.
#[derive(Debug, Clone, Serialize)]
pub struct RefErrors {
    /// Reference index.
    pub index: usize,
    /// The split (`train` or `validation` in the files).
    pub split: LabelSplit,
    /// Samples.
    pub q: usize,
    /// u* replayed open loop.
    pub ilc_m: f64,
    /// CNN feedforward alone.
    pub ff_m: f64,
    /// LBIC: CNN feedforward + PID.
    pub lbic_m: f64,
    /// The ILC run's own figure of u*.
    pub ilc_recorded_m: Option<f64>,
}

/// The policy evaluated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyInfo {
    /// Its folder.
    pub dir: String,
    /// Its kernel height F.
    pub kernel_height: usize,
}

/// DIR/metrics.json without the per-reference rows: means over each split, m (`None`,
/// written as `null`, for an empty split; a stage file must hold every field, `nullable`).
/// Written by the stage inside [`EvaluateMetrics`] and read back alone by the reproduction's
/// metrics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvaluateSummary {
    /// CNN feedforward alone, training references.
    #[serde(deserialize_with = "nullable")]
    pub ff_train_m: Option<f64>,
    /// CNN feedforward alone, validation references.
    #[serde(deserialize_with = "nullable")]
    pub ff_validation_m: Option<f64>,
    /// u* replayed, training references.
    #[serde(deserialize_with = "nullable")]
    pub ilc_train_m: Option<f64>,
    /// u* replayed, validation references.
    #[serde(deserialize_with = "nullable")]
    pub ilc_validation_m: Option<f64>,
    /// LBIC, training references.
    #[serde(deserialize_with = "nullable")]
    pub lbic_train_m: Option<f64>,
    /// LBIC, validation references.
    #[serde(deserialize_with = "nullable")]
    pub lbic_validation_m: Option<f64>,
    /// The ILC runs' own figures, training references.
    #[serde(deserialize_with = "nullable")]
    pub ilc_recorded_train_m: Option<f64>,
    /// The ILC runs' own figures, validation references.
    #[serde(deserialize_with = "nullable")]
    pub ilc_recorded_validation_m: Option<f64>,
    /// Training references.
    pub train_references: usize,
    /// Validation references.
    pub validation_references: usize,
    /// The labels were synthetic.
    pub synthetic_labels: bool,
    /// The plant run on.
    pub plant: String,
    /// The policy.
    pub policy: PolicyInfo,
    /// Mean wall time of one whole-reference feedforward, ms.
    pub feedforward_ms_mean: f64,
    /// What the numbers are.
    pub metric: String,
}

/// DIR/metrics.json: the summary ([`EvaluateSummary`], its fields at the top level of the
/// file) and every reference's errors.
#[derive(Debug, Clone, Serialize)]
pub struct EvaluateMetrics {
    /// Means over each split, counts, plant, policy, the metric's definition.
    #[serde(flatten)]
    pub summary: EvaluateSummary,
    /// Every reference's errors.
    pub per_reference: Vec<RefErrors>,
}

/// What the stage produced: the metrics, the data set and per reference the ILC replay and
/// the LBIC run (for Fig. 5).
#[derive(Debug, Clone)]
pub struct EvaluateOutcome {
    /// DIR/metrics.json.
    pub metrics: EvaluateMetrics,
    /// The data set evaluated.
    pub data: DataSet,
    /// Per reference (data-set order): the ILC replay and the LBIC run.
    pub runs: Vec<(TrackingRun, TrackingRun)>,
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { f64::NAN } else { s / n as f64 }
}

/// Eq. (8) error of a run against its reference, m (the arm `geom`).
fn ee_error(geom: &lbic_arm::ArmGeometry, data: &DataSet, r: &DataRef, run: &TrackingRun) -> f64 {
    crate::metric::mean_ee_error_rel_m(geom, &data.rest_q_rad, &r.y_des, &run.y_rad)
}

fn per_reference_csv(rows: &[RefErrors]) -> String {
    let mut csv = String::from("index,split,q,ilc_m,ff_m,lbic_m\n");
    for e in rows {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{}",
            e.index, e.split, e.q, e.ilc_m, e.ff_m, e.lbic_m
        );
    }
    csv
}

/// Runs the stage (module doc). Progress: task `"evaluate"`, one unit per reference.
pub fn run_evaluate(opts: &EvaluateOptions, progress: &dyn Progress) -> Result<EvaluateOutcome> {
    opts.scene.validate()?;
    // One run per folder: the lock is held until the stage returns.
    let _lock = crate::files::lock_output(&opts.out, progress)?;
    let data = load_data(&opts.data)?;
    let arm = &opts.scene.arm;
    if arm.rest_q_rad != data.rest_q_rad {
        anyhow::bail!(
            "the scene's arm rests at {:?} rad, the data set in {} was learned at rest {:?} rad: evaluate it in the scene it was learned in",
            arm.rest_q_rad,
            data.dir.display(),
            data.rest_q_rad
        );
    }
    opts.scene.write_beside(&opts.out)?;
    let policy = Policy::load(&opts.policy)
        .with_context(|| format!("loading the policy from {}", opts.policy.display()))?;
    let kind = match opts.plant {
        Some(k) => k,
        None => PlantKind::from_name(&data.plant).with_context(|| {
            format!(
                "the data set's plant in {}: pass --plant",
                data.dir.display()
            )
        })?,
    };
    let (lo, hi) = lbic_arm::PressureLimits::default().u_ranges();
    let cfg = TrackingConfig {
        u_min: lo,
        u_max: hi,
        ..TrackingConfig::default()
    };
    progress.begin("evaluate", data.refs.len() as u64);
    let mut rows = Vec::with_capacity(data.refs.len());
    let mut runs = Vec::with_capacity(data.refs.len());
    let mut ff_ms = Vec::new();
    for (i, r) in data.refs.iter().enumerate() {
        let t0 = std::time::Instant::now();
        let u_ff = policy
            .feedforward(&r.y_des)
            .with_context(|| format!("feedforward of reference {}", r.index))?;
        ff_ms.push(t0.elapsed().as_secs_f64() * 1e3);
        let mut plant =
            crate::hardware::open_plant_in(kind, opts.robot.as_ref(), r.plant_seed, arm)?;
        let ilc = replay(plant.as_mut(), &r.u_star, &cfg)
            .with_context(|| format!("ILC replay of reference {}", r.index))?;
        let ff = run_tracking(
            plant.as_mut(),
            &r.y_des,
            &u_ff,
            TrackingMode::FeedforwardOnly,
            &cfg,
        )
        .with_context(|| format!("feedforward-only run of reference {}", r.index))?;
        let lbic = run_tracking(
            plant.as_mut(),
            &r.y_des,
            &u_ff,
            TrackingMode::FeedforwardPlusPid,
            &cfg,
        )
        .with_context(|| format!("LBIC run of reference {}", r.index))?;
        rows.push(RefErrors {
            index: r.index,
            split: r.split,
            q: r.y_des.len(),
            ilc_m: ee_error(&arm.geometry, &data, r, &ilc),
            ff_m: ee_error(&arm.geometry, &data, r, &ff),
            lbic_m: ee_error(&arm.geometry, &data, r, &lbic),
            ilc_recorded_m: r.ilc_recorded_m,
        });
        runs.push((ilc, lbic));
        progress.advance("evaluate", i as u64 + 1, "");
    }
    progress.end("evaluate");
    // NaN (an empty split) is `None`: both are written as `null`.
    let split_mean = |split: LabelSplit, f: &dyn Fn(&RefErrors) -> f64| {
        Some(mean(rows.iter().filter(|e| e.split == split).map(f))).filter(|m| !m.is_nan())
    };
    let summary = EvaluateSummary {
        ff_train_m: split_mean(LabelSplit::Train, &|e| e.ff_m),
        ff_validation_m: split_mean(LabelSplit::Validation, &|e| e.ff_m),
        ilc_train_m: split_mean(LabelSplit::Train, &|e| e.ilc_m),
        ilc_validation_m: split_mean(LabelSplit::Validation, &|e| e.ilc_m),
        lbic_train_m: split_mean(LabelSplit::Train, &|e| e.lbic_m),
        lbic_validation_m: split_mean(LabelSplit::Validation, &|e| e.lbic_m),
        ilc_recorded_train_m: split_mean(LabelSplit::Train, &|e| {
            e.ilc_recorded_m.unwrap_or(f64::NAN)
        }),
        ilc_recorded_validation_m: split_mean(LabelSplit::Validation, &|e| {
            e.ilc_recorded_m.unwrap_or(f64::NAN)
        }),
        train_references: rows.iter().filter(|e| e.split == LabelSplit::Train).count(),
        validation_references: rows
            .iter()
            .filter(|e| e.split == LabelSplit::Validation)
            .count(),
        synthetic_labels: data.synthetic,
        plant: format!("{kind:?}"),
        policy: PolicyInfo {
            dir: opts.policy.display().to_string(),
            kernel_height: policy.net_config().kernel_height,
        },
        feedforward_ms_mean: mean(ff_ms.iter().copied()),
        metric: "eq. (8): mean Euclidean end-effector distance over the reference, m; ilc = u* replayed open loop on a fresh plant, ff = CNN feedforward alone, lbic = CNN feedforward + tracking PID; ilc_recorded = the ILC run's own figure".into(),
    };
    let metrics = EvaluateMetrics {
        summary,
        per_reference: rows,
    };
    crate::files::write_json(&opts.out.join("metrics.json"), &metrics)?;
    write_atomic(
        &opts.out.join("per_reference.csv"),
        per_reference_csv(&metrics.per_reference).as_bytes(),
    )?;
    Ok(EvaluateOutcome {
        metrics,
        data,
        runs,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scene_whose_rest_is_not_the_data_sets_is_refused_naming_both() {
        let root = std::env::temp_dir().join(format!("lbic-eval-scene-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let data = root.join("data");
        crate::labels::store::write_synthetic(&data, 1).unwrap();
        let mut scene = crate::scene::Scene::default();
        scene.arm.rest_q_rad[1] += 0.1;
        let opts = EvaluateOptions {
            scene,
            ..EvaluateOptions::new(&data, root.join("policy"), root.join("moved"))
        };
        let msg = format!(
            "{:#}",
            run_evaluate(&opts, &crate::progress::Silent).unwrap_err()
        );
        assert!(
            msg.contains("rests at") && msg.contains("learned at rest"),
            "{msg}"
        );
        assert!(!root.join("moved").join("scene.toml").exists());
        // The default scene rests where the labels were learned: past the check (and its
        // scene written) to the missing policy.
        let opts = EvaluateOptions::new(&data, root.join("policy"), root.join("same"));
        let msg = format!(
            "{:#}",
            run_evaluate(&opts, &crate::progress::Silent).unwrap_err()
        );
        assert!(msg.contains("loading the policy"), "{msg}");
        let back = crate::scene::Scene::load(&root.join("same").join("scene.toml")).unwrap();
        assert_eq!(back, crate::scene::Scene::default());
        let _ = std::fs::remove_dir_all(&root);
    }
}
