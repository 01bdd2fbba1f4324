//! The references of the data set, drawn from `p_ydes` (paper Sect. 3.1).
//!
//! Source, in order of preference:
//! 1. **Recorded**: the authors' interception samples `pamy1_interceptions.csv` (the
//!    rows marked train / validation, mapped to our world frame by `lbic-plan`). Training
//!    references are drawn from the training rows and validation references from the
//!    validation rows with `lbic_plan::ReferenceSampler` (uniform with replacement, plus a
//!    Gaussian jitter of point and time so that no two references coincide).
//! 2. **Built-in** (when the file is absent): a pool of 200 interceptions drawn uniformly
//!    over the region FACTS.md gives for the 43 balls (yaw -33..30 deg, 0.5-0.9 m from
//!    the shoulder, 0.09-0.19 m below it, T1 0.85-0.96 s), kept if reachable and plannable;
//!    the same sampler draws both splits from it.
//!
//! Every draw is seeded from the master seed (streams `labels-train`, `labels-validation`,
//! `labels-builtin-pool`).

use std::path::Path;

use anyhow::{Context, Result, bail};
use lbic_arm::cylinder::world_from_cylinder;
use lbic_plan::{
    Interception, InterceptionSet, PlanConfig, Planner, ReferenceSampler, SamplerConfig, Split,
    load_pamy1_interceptions,
};
use rand::RngExt;
use serde::Serialize;

/// Which split a reference belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum LabelSplit {
    /// Training set of the CNN.
    Train,
    /// Validation set of the CNN.
    Validation,
}

impl LabelSplit {
    /// `"train"` or `"validation"`.
    pub fn as_str(self) -> &'static str {
        match self {
            LabelSplit::Train => "train",
            LabelSplit::Validation => "validation",
        }
    }
}

/// One reference of the data set, ready for the ILC.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelReference {
    /// Index in the data set (0-based; file names use it).
    pub index: usize,
    /// Split.
    pub split: LabelSplit,
    /// The planned interception (world frame, m; time from launch, s).
    pub interception: Interception,
    /// Index of the pool interception it was drawn from.
    pub pool_index: usize,
    /// Rest posture of DoF0-2 the plan starts from, rad (absolute).
    pub rest_q_rad: [f64; 3],
    /// Sample times of the lifted samples, s (`t = (i + 1) * 0.01`).
    pub t_s: Vec<f64>,
    /// Planned absolute joint angles at the lifted samples, rad.
    pub q_des_rad: Vec<[f64; 3]>,
    /// The ILC reference: deviations from rest per DoF, lifted (`y_des[d][i]` at `t_s[i]`).
    pub y_des: Vec<Vec<f64>>,
}

/// Where the references came from (for the manifest).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReferenceOrigin {
    /// `"recorded"` or `"built-in"`.
    pub source: String,
    /// The data file used, if any.
    pub file: Option<String>,
    /// Reachable interceptions in the training / validation pools.
    pub pool_sizes: [usize; 2],
}

fn lift(
    index: usize,
    split: LabelSplit,
    pool_index: usize,
    s: &lbic_plan::SampledReference,
) -> LabelReference {
    let r = &s.plan.reference;
    let samples = &r.samples[1.min(r.samples.len())..];
    LabelReference {
        index,
        split,
        interception: s.interception,
        pool_index,
        rest_q_rad: r.rest_q_rad,
        t_s: samples.iter().map(|x| x.t_s).collect(),
        q_des_rad: samples.iter().map(|x| x.q_rad).collect(),
        y_des: (0..3)
            .map(|d| samples.iter().map(|x| x.q_rel_rad[d]).collect())
            .collect(),
    }
}

fn builtin_pool(planner: &Planner, seed: u64) -> Vec<Interception> {
    let geom = planner.config().geometry;
    let mut rng = lbic_core::rng_for(seed, "labels-builtin-pool");
    let candidates: Vec<Interception> = (0..200)
        .map(|_| {
            let theta = rng.random_range(-33.0f64..30.0).to_radians();
            let dist = rng.random_range(0.5f64..0.9);
            let below = rng.random_range(0.09f64..0.19);
            let eta = (dist * dist - below * below).sqrt();
            Interception {
                point_world_m: world_from_cylinder(&geom, &[theta, eta, -below]),
                t_hit_s: rng.random_range(0.85f64..0.96),
            }
        })
        .collect();
    InterceptionSet::from_interceptions(planner, &candidates).reachable
}

/// Draws `n` references (`n_train` of them training) as the module doc describes.
/// `recorded_csv`: the path of `pamy1_interceptions.csv` if it exists.
pub fn sample_references(
    plan: &PlanConfig,
    sampler: &SamplerConfig,
    n: usize,
    n_train: usize,
    seed: u64,
    recorded_csv: Option<&Path>,
) -> Result<(Vec<LabelReference>, ReferenceOrigin)> {
    let planner = Planner::new(*plan).context("invalid plan configuration")?;
    let geom = plan.geometry;
    let (train_pool, val_pool, origin) = match recorded_csv {
        Some(path) => {
            let rows = load_pamy1_interceptions(path)
                .with_context(|| format!("reading {}", path.display()))?;
            let pick = |split: Split| -> Vec<Interception> {
                let c: Vec<Interception> = rows
                    .iter()
                    .filter(|r| r.split == split)
                    .map(|r| r.interception(&geom))
                    .collect();
                InterceptionSet::from_interceptions(&planner, &c).reachable
            };
            let (t, v) = (pick(Split::Train), pick(Split::Validation));
            let o = ReferenceOrigin {
                source: "recorded".into(),
                file: Some(path.display().to_string()),
                pool_sizes: [t.len(), v.len()],
            };
            (t, v, o)
        }
        None => {
            let pool = builtin_pool(&planner, seed);
            let o = ReferenceOrigin {
                source: "built-in".into(),
                file: None,
                pool_sizes: [pool.len(), pool.len()],
            };
            (pool.clone(), pool, o)
        }
    };
    if train_pool.is_empty() || (n > n_train && val_pool.is_empty()) {
        bail!("no reachable interceptions to draw references from ({origin:?})");
    }
    let mut out = Vec::with_capacity(n);
    let sets = [
        (
            LabelSplit::Train,
            train_pool,
            n_train.min(n),
            "labels-train",
        ),
        (
            LabelSplit::Validation,
            val_pool,
            n - n_train.min(n),
            "labels-validation",
        ),
    ];
    for (split, pool, count, stream) in sets {
        if count == 0 {
            continue;
        }
        let s = ReferenceSampler::new(planner.clone(), pool, *sampler)
            .context("building the reference sampler")?;
        let mut rng = lbic_core::rng_for(seed, stream);
        let drawn = s
            .sample(&mut rng, count)
            .with_context(|| format!("sampling {count} {} references", split.as_str()))?;
        for d in &drawn {
            out.push(lift(out.len(), split, d.pool_index, d));
        }
    }
    Ok((out, origin))
}
