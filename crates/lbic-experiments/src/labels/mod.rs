//! Label generation (paper Sect. 3.2.2): draw references from `p_ydes`, learn each
//! one's feedforward input `u*` with the ILC on the plant, and store the data set
//! (`y_des`, `u*`, error history, measured outputs, robot time).
//!
//! References run in parallel (scoped worker threads pulling the next index; each
//! reference builds its own plant seeded from `(master seed, reference index)`, so the
//! result does not depend on the number of workers or the order). Each finished
//! reference is written at once ([`store`]); a rerun with the same configuration hash
//! skips finished references (resume), a different hash is refused.

pub mod references;
pub mod store;
pub mod warm;

use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use anyhow::{Context, Result, anyhow};
use lbic_arm::ArmGeometry;
use lbic_control::{Ilc, IlcConfig, IlcOutcome, TransferFunction};
use lbic_core::Plant;
use lbic_plan::{PlanConfig, PlanTuning, SamplerConfig};

use crate::scene::Scene;
use serde::{Deserialize, Serialize};

use references::{LabelReference, LabelSplit};
use store::{HistoryRow, ReferenceSummary, Series};

/// Most references a data set may hold (the paper's has 43; each is 30 trials of robot time).
pub const MAX_REFERENCES: usize = 10_000;

/// Configuration of a labelled data set (serde; `Default` = the paper's setting).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LabelConfig {
    /// References in the data set (default 43).
    pub references: usize,
    /// Fraction of them in the training split (default 30/43: 30 train, 13 validation).
    pub train_fraction: f64,
    /// Master seed (references, plants).
    pub seed: u64,
    /// The ILC (default Table 1, 30 iterations).
    pub ilc: IlcConfig,
    /// The planner's settings for the references (its arm is the scene's).
    pub plan: PlanTuning,
    /// The world: the arm the references are planned for, and the table, flight model and
    /// launcher of the launcher and online sources.
    pub scene: Scene,
    /// The sampler of interceptions (default jitter 0.02 m and 0.02 s around the recorded
    /// interceptions, so that no two references coincide).
    pub sampler: SamplerConfig,
    /// Where the interceptions come from (default `recorded`; see [`ReferenceSource`]).
    pub source: ReferenceSource,
    /// For `source = "launcher"`: time from the launch to the start of the reference, s
    /// (0.1: when the online planner has its first plausible prediction, 10 accepted
    /// vision samples and the next 30 Hz tick), so that `T1 = t_hit - launcher_first_plan_s`
    /// as in the online loop.
    pub launcher_first_plan_s: f64,
    /// Learn the references in rounds, each new reference's first trial the feedforward
    /// of a CNN trained on the references learnt so far ([`warm`]; issue 19). Absent (the
    /// default, the paper's protocol): every reference starts from the model inverse.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub warm_start: Option<warm::WarmStartConfig>,
}

/// Where the references' interceptions come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum ReferenceSource {
    /// The authors' recorded interceptions (`pamy1_interceptions.csv`, their 30 / 13 split),
    /// or a built-in distribution over FACTS.md's region when the file is absent: the paper.
    #[default]
    Recorded,
    /// Balls of the simulated launcher (the default `BallWorldParams`), each hit where the
    /// online planner would hit it (apex after the bounce, moved along the flight into the
    /// return window by `PlanningParams::hit_on_flight`): `p_ydes` of the task actually
    /// played, as the paper built its `p_ydes` from the balls of its own launcher.
    Launcher,
    /// Balls of the simulated launcher through the online loop's prediction and planning
    /// (vision noise, EKF, 30 Hz re-plans): each reference is the final stitched reference
    /// of a round, i.e. exactly what the controller tracks online (the reference does not
    /// depend on the arm: the paper's "reference trajectories do not depend on the current
    /// state of the robot").
    Online,
}

impl Default for LabelConfig {
    fn default() -> Self {
        Self {
            references: 43,
            train_fraction: 30.0 / 43.0,
            seed: 0,
            ilc: IlcConfig::default(),
            plan: PlanTuning::default(),
            scene: Scene::default(),
            sampler: SamplerConfig {
                jitter_pos_m: 0.02,
                jitter_t_s: 0.02,
                ..SamplerConfig::default()
            },
            source: ReferenceSource::Recorded,
            launcher_first_plan_s: 0.1,
            warm_start: None,
        }
    }
}

impl LabelConfig {
    /// The planner of the references: the settings `plan` for the scene's arm.
    pub fn plan_config(&self) -> PlanConfig {
        PlanConfig::for_arm(&self.plan, &self.scene.arm)
    }

    /// Checks the fields (and the nested configs); errors name the field.
    pub fn validate(&self) -> Result<()> {
        if !(1..=MAX_REFERENCES).contains(&self.references) {
            return Err(anyhow!(
                "label config `references` = {} must be within 1..={MAX_REFERENCES}",
                self.references
            ));
        }
        if !(0.0..=1.0).contains(&self.train_fraction) {
            return Err(anyhow!(
                "label config `train_fraction` = {} must be within 0..=1",
                self.train_fraction
            ));
        }
        self.ilc.validate().context("label config `ilc`")?;
        self.scene.validate().context("label config `scene`")?;
        self.plan_config()
            .validate()
            .map_err(|e| anyhow!("label config `plan`: {e}"))?;
        self.sampler
            .validate()
            .map_err(|e| anyhow!("label config `sampler`: {e}"))?;
        if !(self.launcher_first_plan_s.is_finite()
            && (0.0..0.5).contains(&self.launcher_first_plan_s))
        {
            return Err(anyhow!(
                "label config `launcher_first_plan_s` = {} must be within 0..0.5 s",
                self.launcher_first_plan_s
            ));
        }
        if let Some(w) = &self.warm_start {
            w.validate()?;
        }
        Ok(())
    }

    /// Training references: `round(references x train_fraction)`.
    pub fn n_train(&self) -> usize {
        ((self.references as f64 * self.train_fraction).round() as usize).min(self.references)
    }
}

/// Seed of reference `index`'s plant under `master`.
pub fn plant_seed(master: u64, index: usize) -> u64 {
    lbic_core::derive_seed(master, &format!("ilc-plant-{index}"))
}

/// What the workers report.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LabelEvent {
    /// Reference `index` was already finished (resume).
    Skipped {
        /// Reference index.
        index: usize,
    },
    /// Reference `index` started.
    Started {
        /// Reference index.
        index: usize,
    },
    /// A trial of reference `index` finished.
    Iteration {
        /// Reference index.
        index: usize,
        /// Trial index.
        iteration: usize,
        /// Trials configured.
        iterations: usize,
        /// Joint error of the trial, rad.
        error_rad: f64,
    },
    /// Reference `index` was learned and written.
    Finished {
        /// Reference index.
        index: usize,
        /// Eq. (8) error of the first trial, m.
        first_m: f64,
        /// Eq. (8) error of u*, m.
        final_m: f64,
    },
}

/// Learns one reference on `plant` and writes its files. Returns its summary.
pub fn run_reference(
    out: &Path,
    cfg: &LabelConfig,
    hash: &str,
    nominal: &[TransferFunction],
    r: &LabelReference,
    plant: &mut dyn Plant,
    events: &(dyn Fn(LabelEvent) + Sync),
) -> Result<ReferenceSummary> {
    run_reference_from(out, cfg, hash, nominal, r, plant, events, None)
}

/// [`run_reference`] from a warm start (its ILC configuration and first input) when
/// `start` is given.
#[allow(clippy::too_many_arguments)]
pub fn run_reference_from(
    out: &Path,
    cfg: &LabelConfig,
    hash: &str,
    nominal: &[TransferFunction],
    r: &LabelReference,
    plant: &mut dyn Plant,
    events: &(dyn Fn(LabelEvent) + Sync),
    start: Option<&warm::WarmStart>,
) -> Result<ReferenceSummary> {
    let ilc = Ilc::new(start.map_or(&cfg.ilc, |w| &w.ilc), nominal, &r.y_des)
        .with_context(|| format!("setting up the ILC of reference {}", r.index))?;
    let state = match start {
        Some(w) => ilc
            .initial_state_from(&w.u0)
            .with_context(|| format!("warm start of reference {}", r.index))?,
        None => ilc.initial_state(),
    };
    let run = ilc
        .run_from(plant, state, &mut |p| {
            events(LabelEvent::Iteration {
                index: r.index,
                iteration: p.iteration,
                iterations: p.iterations,
                error_rad: p.error_rad,
            })
        })
        .with_context(|| format!("running the ILC on reference {}", r.index))?;
    let geom = cfg.scene.arm.geometry;
    let ee: Vec<f64> = run
        .iterations
        .iter()
        .map(|it| ee_error(&geom, r, &it.y))
        .collect();
    let n = run.iterations.len();
    let star = &run.iterations[run.star];
    let first = &run.iterations[0];
    let last = &run.iterations[n - 1];
    let penult = &run.iterations[n.saturating_sub(2)];
    let series = store::series_csv(&Series {
        t_s: &r.t_s,
        y_des: &r.y_des,
        u_star: &star.u,
        y_star: &star.y,
        y_first: &first.y,
        y_penult: &penult.y,
        y_last: &last.y,
    });
    let rows: Vec<HistoryRow> = run
        .iterations
        .iter()
        .zip(&ee)
        .map(|(it, &e)| HistoryRow {
            ee_error_m: e,
            joint_error_rad: it.error_rad,
            rms_rad: it.rms_rad,
            max_abs_rad: it.max_abs_rad,
            clipped: it.clipped,
            max_abs_q3_rad: it.y3.iter().fold(0.0, |m: f64, v| m.max(v.abs())),
        })
        .collect();
    let mut summary = ReferenceSummary {
        index: r.index,
        split: r.split,
        interception_m: r.interception.point_world_m,
        t_hit_s: r.interception.t_hit_s,
        pool_index: r.pool_index,
        q: ilc.horizon(),
        plant_seed: plant_seed(cfg.seed, r.index),
        outcome: run.outcome,
        iterations_run: n,
        star_iteration: run.star,
        best_iteration: run.best,
        robot_time_s: run.robot_time_s,
        ee_error_first_m: ee[0],
        ee_error_final_m: ee[run.star],
        ee_error_per_iteration_m: ee,
        joint_rms_final_rad: star.rms_rad,
        clipped_final_samples: star.clipped,
        plant_clipped: plant.stats().clipped,
        config_hash: hash.into(),
        series_fnv1a64: None,
        history_fnv1a64: None,
        warm_start_round: start.map(|w| w.round),
    };
    store::write_reference(out, &mut summary, &series, &store::history_csv(&rows))?;
    Ok(summary)
}

/// Eq. (8) error of measured deviations `y` against reference `r`, m.
pub fn ee_error(geom: &ArmGeometry, r: &LabelReference, y: &[Vec<f64>]) -> f64 {
    crate::metric::mean_ee_error_m(
        geom,
        &r.q_des_rad,
        &crate::metric::absolute_q(&r.rest_q_rad, y),
    )
}

/// Learns every unfinished reference of `refs` with up to `jobs` workers (module doc)
/// and returns the summaries of all finished references in index order. `plant_for(i)`
/// builds reference `i`'s plant; `stop_after` caps the references started in this call
/// (a stand-in for a killed run in tests); reference `i` starts from `starts[&i]` when
/// present (a warm start, [`warm`]), else from the model inverse (empty `starts`: the
/// paper's cold start).
#[allow(clippy::too_many_arguments)]
pub fn generate(
    out: &Path,
    cfg: &LabelConfig,
    hash: &str,
    nominal: &[TransferFunction],
    refs: &[LabelReference],
    plant_for: &(dyn Fn(usize) -> Result<Box<dyn Plant>> + Sync),
    jobs: usize,
    stop_after: Option<usize>,
    events: &(dyn Fn(LabelEvent) + Sync),
    starts: &std::collections::BTreeMap<usize, warm::WarmStart>,
) -> Result<Vec<ReferenceSummary>> {
    let mut pending = Vec::new();
    for r in refs {
        match store::load_summary(out, r.index, hash)? {
            Some(_) => events(LabelEvent::Skipped { index: r.index }),
            None => pending.push(r),
        }
    }
    let next = AtomicUsize::new(0);
    let failed = AtomicBool::new(false);
    let first_error: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    let limit = stop_after.unwrap_or(usize::MAX);
    let workers = jobs.max(1).min(pending.len().max(1));
    std::thread::scope(|s| {
        for _ in 0..workers {
            s.spawn(|| {
                loop {
                    if failed.load(Ordering::SeqCst) {
                        break;
                    }
                    let j = next.fetch_add(1, Ordering::SeqCst);
                    if j >= pending.len() || j >= limit {
                        break;
                    }
                    let r = pending[j];
                    events(LabelEvent::Started { index: r.index });
                    let result = plant_for(r.index).and_then(|mut plant| {
                        run_reference_from(
                            out,
                            cfg,
                            hash,
                            nominal,
                            r,
                            plant.as_mut(),
                            events,
                            starts.get(&r.index),
                        )
                    });
                    match result {
                        Ok(s) => events(LabelEvent::Finished {
                            index: r.index,
                            first_m: s.ee_error_first_m,
                            final_m: s.ee_error_final_m,
                        }),
                        Err(e) => {
                            failed.store(true, Ordering::SeqCst);
                            if let Ok(mut slot) = first_error.lock() {
                                slot.get_or_insert(e);
                            }
                            break;
                        }
                    }
                }
            });
        }
    });
    if let Some(e) = first_error.into_inner().ok().flatten() {
        return Err(e);
    }
    let mut done = Vec::new();
    for r in refs {
        if let Some(s) = store::load_summary(out, r.index, hash)? {
            done.push(s);
        }
    }
    Ok(done)
}

/// The figures of `DIR/metrics.json` (means over references of eq. (8), m).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Metrics {
    /// Mean eq. (8) error of the first trial, m.
    pub ilc_error_first_m: f64,
    /// Mean eq. (8) error of the u* trial, m.
    pub ilc_error_final_m: f64,
    /// Mean eq. (8) error per trial, m (a reference that stopped early contributes its
    /// u* error to the later trials).
    pub ilc_error_per_iteration_m: Vec<f64>,
    /// Trials until the mean error is within 10 % of the final mean (1-based count).
    pub iterations_to_within_10pct: usize,
    /// Largest eq. (8) error of u* over the references, m.
    pub ilc_error_final_max_m: f64,
    /// Mean final error of the training / validation references, m (NaN if none).
    pub ilc_error_final_train_m: f64,
    /// Mean final error of the validation references, m.
    pub ilc_error_final_validation_m: f64,
    /// References in the data set (finished).
    pub references: usize,
    /// Trials configured per reference.
    pub iterations: usize,
    /// Robot time of all ILC trials incl. returns to rest, s.
    pub robot_time_s: f64,
    /// Mean RMS joint error per DoF of u*, rad.
    pub joint_rms_final_rad: [f64; 3],
    /// Mean number of u* samples at a pressure limit per reference.
    pub clipped_final_samples_mean: f64,
    /// References per outcome: converged, iteration limit, diverged.
    pub outcomes: [usize; 3],
    /// Commands the plants had to clip (should be 0).
    pub plant_clipped_commands: u64,
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { f64::NAN } else { s / n as f64 }
}

/// Aggregates the summaries into [`Metrics`].
pub fn aggregate(summaries: &[ReferenceSummary], iterations: usize) -> Metrics {
    let per_it: Vec<f64> = (0..iterations)
        .map(|k| {
            mean(summaries.iter().map(|s| {
                if k < s.iterations_run {
                    s.ee_error_per_iteration_m[k]
                } else {
                    s.ee_error_final_m
                }
            }))
        })
        .collect();
    let fin = mean(summaries.iter().map(|s| s.ee_error_final_m));
    let within = per_it
        .iter()
        .position(|&e| e <= 1.1 * fin)
        .map_or(iterations, |k| k + 1);
    let split_mean = |split: LabelSplit| {
        mean(
            summaries
                .iter()
                .filter(|s| s.split == split)
                .map(|s| s.ee_error_final_m),
        )
    };
    let mut outcomes = [0; 3];
    for s in summaries {
        let i = match s.outcome {
            IlcOutcome::Converged { .. } | IlcOutcome::Plateaued { .. } => 0,
            IlcOutcome::IterationLimit => 1,
            IlcOutcome::Diverged { .. } => 2,
        };
        outcomes[i] += 1;
    }
    Metrics {
        ilc_error_first_m: mean(summaries.iter().map(|s| s.ee_error_first_m)),
        ilc_error_final_m: fin,
        ilc_error_per_iteration_m: per_it,
        iterations_to_within_10pct: within,
        ilc_error_final_max_m: summaries
            .iter()
            .map(|s| s.ee_error_final_m)
            .fold(0.0, f64::max),
        ilc_error_final_train_m: split_mean(LabelSplit::Train),
        ilc_error_final_validation_m: split_mean(LabelSplit::Validation),
        references: summaries.len(),
        iterations,
        robot_time_s: summaries.iter().map(|s| s.robot_time_s).sum(),
        joint_rms_final_rad: std::array::from_fn(|d| {
            mean(summaries.iter().map(|s| s.joint_rms_final_rad[d]))
        }),
        clipped_final_samples_mean: mean(summaries.iter().map(|s| s.clipped_final_samples as f64)),
        outcomes,
        plant_clipped_commands: summaries
            .iter()
            .map(|s| s.plant_clipped.iter().sum::<u64>())
            .sum(),
    }
}

#[cfg(test)]
mod tests;
