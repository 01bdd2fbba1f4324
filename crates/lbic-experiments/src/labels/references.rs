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
//! 3. **Launcher** (`ReferenceSource::Launcher`, beyond the paper): balls of the simulated
//!    launcher, hit where the online planner hits them ([`launcher_references`]).
//!
//! Every draw is seeded from the master seed (streams `labels-train`, `labels-validation`,
//! `labels-builtin-pool`, `labels-launcher-train`, `labels-launcher-validation`).

use std::path::Path;

use anyhow::{Context, Result, bail};
use lbic_arm::cylinder::world_from_cylinder;
use lbic_core::time::{ns_to_s, s_to_ns};
use lbic_plan::{
    Interception, InterceptionSet, PlanConfig, PlanTuning, Planner, ReferenceSampler,
    SamplerConfig, Split, load_pamy1_interceptions,
};
use lbic_runtime::{PlanningComponent, PlanningParams};
use lbic_sim::ballworld::{BallWorldParams, simulate_truth};
use rand::RngExt;
use serde::{Deserialize, Serialize};

use super::{LabelConfig, ReferenceSource};
use crate::scene::Scene;

/// Which split a reference belongs to: written `"train"` / `"validation"` in every file
/// (summaries, manifest, CSV), read back as this type (anything else is refused).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LabelSplit {
    /// Training set of the CNN.
    Train,
    /// Validation set of the CNN.
    Validation,
}

impl LabelSplit {
    /// Both splits, training first.
    pub const ALL: [LabelSplit; 2] = [LabelSplit::Train, LabelSplit::Validation];

    /// `"train"` or `"validation"`.
    pub fn as_str(self) -> &'static str {
        match self {
            LabelSplit::Train => "train",
            LabelSplit::Validation => "validation",
        }
    }
}

impl std::fmt::Display for LabelSplit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for LabelSplit {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        LabelSplit::ALL
            .into_iter()
            .find(|k| k.as_str() == s)
            .ok_or_else(|| format!("unknown split `{s}` (train or validation)"))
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
    /// Training / validation pools: reachable interceptions (recorded, built-in), or the
    /// balls tried to make the references (launcher, online).
    pub pool_sizes: [usize; 2],
    /// Distinct interceptions of the pool among the training / validation references
    /// (recorded, built-in: without replacement, all of them while the split's count is
    /// at most its pool; launcher, online: one ball each, all distinct).
    pub distinct: [usize; 2],
}

/// Distinct pool interceptions among the references of each split (training, validation).
pub fn distinct_per_split(refs: &[LabelReference]) -> [usize; 2] {
    [LabelSplit::Train, LabelSplit::Validation].map(|split| {
        let mut idx: Vec<usize> = refs
            .iter()
            .filter(|r| r.split == split)
            .map(|r| r.pool_index)
            .collect();
        idx.sort_unstable();
        idx.dedup();
        idx.len()
    })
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
                distinct: [0; 2],
            };
            (t, v, o)
        }
        None => {
            let pool = builtin_pool(&planner, seed);
            let o = ReferenceOrigin {
                source: "built-in".into(),
                file: None,
                pool_sizes: [pool.len(), pool.len()],
                distinct: [0; 2],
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

/// Balls tried per requested launcher reference before giving up (a ball that misses the
/// table or whose interception cannot be planned is skipped).
const LAUNCHER_TRIES_PER_REFERENCE: usize = 20;

/// The interception the online planner would choose for one simulated launcher ball:
/// the true apex after the first table bounce, moved along the flight into the return
/// window by the online planner's hit selection ([`PlanningComponent::hit_selection`],
/// [`lbic_plan::HitSelection::hit`]). `None` when the ball's first contact
/// is not the robot's half of the table or it has no apex after the bounce. Returns (point, world m; time
/// from the launch, s).
pub fn launcher_interception(
    planning: &PlanningComponent,
    balls: &BallWorldParams,
    master_seed: u64,
    ball_index: u64,
) -> Result<Option<([f64; 3], f64)>> {
    let mut r_l = lbic_core::rng_for(master_seed, &format!("ball{ball_index}/launcher"));
    let mut r_t = lbic_core::rng_for(master_seed, &format!("ball{ball_index}/truth"));
    let launch = balls.launcher.sample(&mut r_l);
    let truth = simulate_truth(&launch, &balls.truth, None, &mut r_t)
        .context("simulating a launcher ball")?;
    if !truth.first_contact_on_robot_half() {
        return Ok(None);
    }
    let Some((t_apex_s, apex)) = truth.apex_after_first_bounce() else {
        return Ok(None);
    };
    let (point, shift_s) = planning
        .hit_selection()
        .hit(&[apex.p.x, apex.p.y, apex.p.z], &[apex.v.x, apex.v.y, 0.0]);
    // On the loop's nanosecond clock, as the online planner times its hit.
    let t_hit_ns = s_to_ns(t_apex_s) + s_to_ns(shift_s);
    Ok(Some((point, ns_to_s(t_hit_ns))))
}

/// Draws the references of both splits ball by ball: `n_train.min(n)` training and the
/// rest validation references; the balls of split `s` are numbered 0, 1, ... under the
/// master seed `derive_seed(seed, "{stream}-{s}")`, and `make(split, master, ball)` turns
/// one into a reference (`None`: skipped). Fails after `tries` balls per requested
/// reference. Returns the references (indices in order) and the balls tried per split.
fn draw_per_split(
    n: usize,
    n_train: usize,
    seed: u64,
    stream: &str,
    tries: usize,
    mut make: impl FnMut(LabelSplit, u64, u64) -> Result<Option<LabelReference>>,
) -> Result<(Vec<LabelReference>, [usize; 2])> {
    let mut out: Vec<LabelReference> = Vec::with_capacity(n);
    let mut tried = [0usize; 2];
    let splits = [
        (LabelSplit::Train, n_train.min(n)),
        (LabelSplit::Validation, n - n_train.min(n)),
    ];
    for (s, (split, count)) in splits.into_iter().enumerate() {
        let master = lbic_core::derive_seed(seed, &format!("{stream}-{}", split.as_str()));
        let mut made = 0;
        let mut ball = 0u64;
        while made < count {
            if ball as usize >= tries * count {
                bail!(
                    "only {made} of {count} {} references ({stream}) after {ball} balls",
                    split.as_str()
                );
            }
            if let Some(mut r) = make(split, master, ball)? {
                r.index = out.len();
                out.push(r);
                made += 1;
            }
            ball += 1;
        }
        tried[s] = ball as usize;
    }
    Ok((out, tried))
}

/// Draws `n` references (`n_train` of them training) from balls of the simulated
/// launcher (`ReferenceSource::Launcher`): ball `i` of split `s` is ball `i` of the ball
/// world under `derive_seed(seed, "labels-launcher-{s}")`, so the two splits and the
/// balls of `lbic intercept` (`derive_seed(seed, "ball-world")`) never share a ball.
/// Each ball's interception is [`launcher_interception`]; its reference starts
/// `first_plan_s` after the launch (`T1 = t_hit - first_plan_s`), as the online first
/// plan does. Balls whose plan fails (out of reach, joint range) are skipped.
pub fn launcher_references(
    plan: &PlanTuning,
    scene: &Scene,
    n: usize,
    n_train: usize,
    seed: u64,
    first_plan_s: f64,
) -> Result<(Vec<LabelReference>, ReferenceOrigin)> {
    let planner = Planner::new(PlanConfig::for_arm(plan, &scene.arm))
        .context("invalid plan configuration")?;
    let planning = PlanningComponent::new(
        PlanningParams {
            plan: *plan,
            ..PlanningParams::default()
        },
        &scene.for_loop(),
    )
    .context("planning parameters of the launcher references")?;
    let balls = scene.ball_world(&BallWorldParams::default());
    let (out, tried) = draw_per_split(
        n,
        n_train,
        seed,
        "labels-launcher",
        LAUNCHER_TRIES_PER_REFERENCE,
        |split, master, ball| {
            let Some((point, t_hit)) = launcher_interception(&planning, &balls, master, ball)?
            else {
                return Ok(None);
            };
            let interception = Interception {
                point_world_m: point,
                t_hit_s: t_hit - first_plan_s,
            };
            let Ok(p) = planner.plan(&interception.target()) else {
                return Ok(None);
            };
            let sampled = lbic_plan::SampledReference {
                pool_index: ball as usize,
                interception,
                plan: p,
            };
            Ok(Some(lift(0, split, ball as usize, &sampled)))
        },
    )?;
    let origin = ReferenceOrigin {
        source: "launcher".into(),
        file: None,
        pool_sizes: tried,
        distinct: [0; 2],
    };
    Ok((out, origin))
}

/// The references of a label configuration: [`sample_references`] for
/// `ReferenceSource::Recorded`, [`launcher_references`] for `ReferenceSource::Launcher`.
pub fn references_for(
    cfg: &LabelConfig,
    recorded_csv: Option<&Path>,
) -> Result<(Vec<LabelReference>, ReferenceOrigin)> {
    let (refs, mut origin) = references_by_source(cfg, recorded_csv)?;
    origin.distinct = distinct_per_split(&refs);
    Ok((refs, origin))
}

fn references_by_source(
    cfg: &LabelConfig,
    recorded_csv: Option<&Path>,
) -> Result<(Vec<LabelReference>, ReferenceOrigin)> {
    match cfg.source {
        ReferenceSource::Recorded => sample_references(
            &cfg.plan_config(),
            &cfg.sampler,
            cfg.references,
            cfg.n_train(),
            cfg.seed,
            recorded_csv,
        ),
        ReferenceSource::Launcher => launcher_references(
            &cfg.plan,
            &cfg.scene,
            cfg.references,
            cfg.n_train(),
            cfg.seed,
            cfg.launcher_first_plan_s,
        ),
        ReferenceSource::Online => online_references(
            &cfg.plan,
            &cfg.scene,
            cfg.references,
            cfg.n_train(),
            cfg.seed,
        ),
    }
}

/// Rounds tried per requested online reference before giving up (a round without a plan,
/// e.g. a ball that misses the table, is skipped).
const ONLINE_TRIES_PER_REFERENCE: usize = 5;

/// Draws `n` references (`n_train` of them training) as the online loop makes them
/// (`ReferenceSource::Online`): ball `i` of split `s` is ball `i` of the ball world under
/// `derive_seed(seed, "labels-online-{s}")` (never a ball of `lbic intercept`), played
/// through one round of the loop (`RoundConfig` with `plan`, the simulated arm under PID
/// with zero feedforward: the reference does not depend on the arm; balls that miss the
/// robot's half of the table are skipped); the reference is the
/// round's final stitched reference from its origin `t0`, and the interception its last
/// target (`T1 = t_hit - t0`).
pub fn online_references(
    plan: &PlanTuning,
    scene: &Scene,
    n: usize,
    n_train: usize,
    seed: u64,
) -> Result<(Vec<LabelReference>, ReferenceOrigin)> {
    let mut round = lbic_runtime::RoundConfig::default();
    round.planning.plan = *plan;
    let parts = lbic_runtime::LoopComponents::new(round, scene.for_loop())
        .map_err(|e| anyhow::anyhow!("round configuration: {e}"))?;
    let balls = scene.ball_world(&BallWorldParams::default());
    let rest = scene.arm.rest_q3_rad();
    let (out, tried) = draw_per_split(
        n,
        n_train,
        seed,
        "labels-online",
        ONLINE_TRIES_PER_REFERENCE,
        |split, master, ball| {
            let (mut world, playable) = crate::intercept::ball_world(&balls, master, ball)?;
            if !playable {
                return Ok(None);
            }
            let mut plant = crate::plant::make_plant_in(
                crate::plant::PlantKind::Sim,
                lbic_core::derive_seed(master, &format!("arm{ball}")),
                &scene.arm,
            )?;
            let log = lbic_runtime::run_round(
                &parts,
                plant.as_mut(),
                &mut world,
                Box::new(lbic_core::ZeroFeedforward),
                None,
            )
            .with_context(|| format!("online round of {} ball {ball}", split.as_str()))?;
            let (Some(t0), Some(last)) = (
                log.reference_origin_ns(),
                log.plans.iter().rev().find(|p| p.from_index.is_some()),
            ) else {
                return Ok(None);
            };
            let reference = log.final_reference();
            if reference.len() < 2 {
                return Ok(None);
            }
            let samples = &reference[1..];
            Ok(Some(LabelReference {
                index: 0,
                split,
                interception: Interception {
                    point_world_m: last.target_point_m,
                    t_hit_s: ns_to_s(last.target_t_hit_ns - t0),
                },
                pool_index: ball as usize,
                rest_q_rad: rest,
                t_s: (1..=samples.len()).map(|k| k as f64 * 0.01).collect(),
                q_des_rad: samples
                    .iter()
                    .map(|q| [rest[0] + q[0], rest[1] + q[1], rest[2] + q[2]])
                    .collect(),
                y_des: (0..3)
                    .map(|d| samples.iter().map(|q| q[d]).collect())
                    .collect(),
            }))
        },
    )?;
    let origin = ReferenceOrigin {
        source: "online".into(),
        file: None,
        pool_sizes: tried,
        distinct: [0; 2],
    };
    Ok((out, origin))
}
