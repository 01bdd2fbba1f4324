//! The whole paper on one plant, as one function: identify the plant, generate the ILC
//! labels, train the networks, evaluate FF / ILC / LBIC, play the interception trials
//! (deterministic runner) and a few rounds on the real-time runner, then write
//! DIR/metrics.json ([`metrics`], typed as [`ReproduceMetrics`]) and DIR/report.html
//! ([`report`]).
//!
//! Every stage writes its own folder (`DIR/sysid`, `DIR/ilc`, `DIR/policy`, `DIR/evaluate`,
//! `DIR/intercept`, `DIR/realtime`) with the files of its library call; finished stages are
//! recorded in `DIR/stages.json`, so a re-run resumes after the last finished stage (and
//! the ILC and interception stages resume inside themselves). The stages are the library's
//! own calls ([`crate::sysid::run_sysid`], [`crate::ilc::run_ilc`], ...); a front end draws
//! its figures from the outcomes handed to [`Reporter::stage_output`].

pub mod metrics;
pub mod report;

pub use metrics::ReproduceMetrics;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

use crate::evaluate::{EvaluateOptions, EvaluateOutcome, run_evaluate};
use crate::ilc::{IlcOptions, IlcOutcome, NominalSpec, run_ilc};
use crate::intercept::{InterceptOptions, InterceptOutcome, run_intercept};
use crate::labels::ReferenceSource;
use crate::plant::PlantKind;
use crate::progress::Progress;
use crate::sysid::{SysidOptions, SysidOutcome, run_sysid};
use crate::train::{TrainOptions, TrainOutcome, run_train};

/// Options of the reproduction.
#[derive(Debug, Clone, PartialEq)]
pub struct ReproduceOptions {
    /// Output folder.
    pub out: PathBuf,
    /// Master seed of every stage.
    pub seed: u64,
    /// Small counts everywhere (3x3 sysid, 6 references x 6 trials, F = 3 for 10 epochs,
    /// 5 interception trials, 1 real-time round): a smoke run, not the paper's numbers.
    pub quick: bool,
    /// Interception trials (default 107; quick: 5).
    pub trials: Option<u64>,
    /// Rounds on the real-time runner (default 5; quick: 1; 0 skips the stage).
    pub realtime_rounds: Option<u64>,
    /// Where the ILC references come from.
    pub source: ReferenceSource,
    /// How much robot time the identification and the labels take.
    pub protocol: Protocol,
    /// Ignore finished stages in `out` and run everything again.
    pub fresh: bool,
    /// The feedback-policy RL baseline's episode log (`python/baselines/ppo_hysr.py`): when
    /// given, Fig. 10 (LBIC against it, [`crate::baseline`]) is added to the metrics
    /// (`rl_baseline`), DIR/fig10.json and the report. Not a setting of the run: a
    /// finished folder takes another log without running any stage again.
    pub rl_baseline: Option<PathBuf>,
    /// Episodes in the baseline's rolling rates.
    pub rl_window: usize,
    /// The world of every stage (written to DIR/scene.toml and each stage's folder): the
    /// simulated arm of the identification, the labels and the evaluation, the policy's
    /// online validation and the interception trials.
    pub scene: crate::scene::Scene,
}

impl ReproduceOptions {
    /// The paper's run (107 trials, 5 real-time rounds, online references) into `out`.
    pub fn new(out: impl Into<PathBuf>, seed: u64) -> Self {
        Self {
            out: out.into(),
            seed,
            quick: false,
            trials: None,
            realtime_rounds: None,
            source: ReferenceSource::Online,
            protocol: Protocol::Paper,
            fresh: false,
            rl_baseline: None,
            rl_window: crate::baseline::DEFAULT_WINDOW,
            scene: crate::scene::Scene::default(),
        }
    }
}

/// How much robot time the identification and the ILC labels spend (issue 19).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Protocol {
    /// The paper's: 10 multisine realisations x (2 + 10) periods per DoF (1.33 h), 30 ILC
    /// trials per reference.
    #[default]
    Paper,
    /// Minutes of identification (`SysidConfig::short`: 2 kept periods, 5 to 10
    /// realisations chosen from the measured FRF variance) and ILC stopped per reference,
    /// after 10 trials, when 3 trials gained less than 5 % (`plateau_window` 3,
    /// `plateau_gain` 0.05).
    Short,
    /// `short`'s identification, and labels learnt reference after reference: each new
    /// reference starts from the feedforward of a CNN trained on the training references
    /// learnt so far and stops on a plateau after 5 trials (`labels::warm`, issue 19).
    Warm,
}

impl Protocol {
    /// The identification's configuration.
    pub fn sysid(self) -> lbic_control::sysid::SysidConfig {
        match self {
            Protocol::Paper => lbic_control::sysid::SysidConfig::default(),
            Protocol::Short | Protocol::Warm => lbic_control::sysid::SysidConfig::short(),
        }
    }

    /// The label stage's configuration.
    pub fn labels(self) -> crate::labels::LabelConfig {
        let mut c = crate::labels::LabelConfig::default();
        if matches!(self, Protocol::Short | Protocol::Warm) {
            c.ilc.plateau_window = 3;
            c.ilc.plateau_gain = 0.05;
        }
        if self == Protocol::Warm {
            c.warm_start = Some(crate::labels::warm::WarmStartConfig::default());
        }
        c
    }
}

/// The resolved options (written to stages.json; a resume needs them equal).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReproduceSettings {
    /// Master seed.
    pub seed: u64,
    /// Quick run.
    pub quick: bool,
    /// Interception trials.
    pub trials: u64,
    /// Real-time rounds.
    pub realtime_rounds: u64,
    /// Reference source of the labels.
    #[serde(default)]
    pub source: ReferenceSource,
    /// Robot-time protocol (absent in folders written before it existed: the paper's).
    #[serde(default)]
    pub protocol: Protocol,
    /// The scene (absent in folders written before it existed: the default scene).
    #[serde(default)]
    pub scene: crate::scene::Scene,
}

/// What `stages.json` records.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct StageLog {
    /// The settings of the run in this folder.
    #[serde(rename = "options")]
    pub settings: Option<ReproduceSettings>,
    /// (stage, wall seconds) of the finished stages, in order.
    pub done: Vec<(String, f64)>,
}

/// The stages, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// System identification of the simulated arm (the nominal model).
    Sysid,
    /// ILC labels with the identified model as the nominal model.
    Ilc,
    /// CNN training (one per kernel height, chosen by online validation).
    Policy,
    /// ILC, feedforward only and LBIC on every reference.
    Evaluate,
    /// Interception trials on the deterministic runner.
    Intercept,
    /// Rounds on the real-time runner.
    Realtime,
}

impl Stage {
    /// Every stage, in order.
    pub const ALL: [Stage; 6] = [
        Stage::Sysid,
        Stage::Ilc,
        Stage::Policy,
        Stage::Evaluate,
        Stage::Intercept,
        Stage::Realtime,
    ];

    /// The stage's name (its folder and its key in stages.json and metrics.json).
    pub fn name(self) -> &'static str {
        match self {
            Stage::Sysid => "sysid",
            Stage::Ilc => "ilc",
            Stage::Policy => "policy",
            Stage::Evaluate => "evaluate",
            Stage::Intercept => "intercept",
            Stage::Realtime => "realtime",
        }
    }
}

/// A finished library call of the reproduction, for the front end's figures.
#[derive(Debug, Clone, Copy)]
pub enum StageOutput<'a> {
    /// The identification.
    Sysid(&'a SysidOutcome),
    /// The labels.
    Ilc(&'a IlcOutcome),
    /// A training (the policy stage trains one per kernel height).
    Train(&'a TrainOutcome),
    /// The evaluation.
    Evaluate(&'a EvaluateOutcome),
    /// Interception trials (the stage's, the real-time rounds', or a candidate's online
    /// validation).
    Intercept(&'a InterceptOutcome),
    /// Fig. 10 against the RL baseline's log, drawn into the reproduction's own folder
    /// (which the reproduction holds locked while it runs).
    Fig10(&'a crate::baseline::Fig10, &'a crate::baseline::PpoLog),
}

/// Where a stage is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StageEvent {
    /// Finished in an earlier run of this folder.
    DoneEarlier,
    /// Starting now.
    Started,
    /// Finished now, after `wall_s` seconds.
    Finished {
        /// Wall time of the stage, s.
        wall_s: f64,
    },
}

/// The listener of the reproduction: the progress of every call, the stages' course and
/// their outputs (the command line draws its figures from these into `dir`). Defaults do
/// nothing.
pub trait Reporter: Progress {
    /// Stage `stage` (number `index` of [`Stage::ALL`]) is at `event`.
    fn stage(&self, index: usize, stage: Stage, event: StageEvent) {
        let _ = (index, stage, event);
    }
    /// A library call finished and wrote its files into `dir`.
    fn stage_output(&self, dir: &Path, output: StageOutput<'_>) -> Result<()> {
        let _ = (dir, output);
        Ok(())
    }
}

impl Reporter for crate::progress::Silent {}

/// What the reproduction produced.
#[derive(Debug, Clone)]
pub struct ReproduceOutcome {
    /// DIR/metrics.json.
    pub metrics: ReproduceMetrics,
    /// The resolved settings.
    pub settings: ReproduceSettings,
}

/// Interception rounds per candidate in the policy stage's online validation.
pub const SELECTION_TRIALS: u64 = 60;

/// Files of a trained policy folder copied from the chosen candidate.
const POLICY_FILES: [&str; 5] = [
    "policy.safetensors",
    "policy.json",
    "selection.json",
    "history.csv",
    "losses.png",
];

fn run_stage(
    stage: Stage,
    out: &Path,
    o: &ReproduceSettings,
    reporter: &dyn Reporter,
) -> Result<()> {
    let dir = out.join(stage.name());
    match stage {
        Stage::Sysid => {
            let r = run_sysid(
                &SysidOptions {
                    quick: o.quick,
                    config: o.protocol.sysid(),
                    scene: o.scene,
                    ..SysidOptions::new(&dir, PlantKind::Sim, o.seed)
                },
                reporter,
            )?;
            reporter.stage_output(&dir, StageOutput::Sysid(&r))
        }
        Stage::Ilc => {
            let nominal = NominalSpec::File(out.join("sysid").join("model.json"));
            let mut labels = crate::labels::LabelConfig {
                scene: o.scene,
                ..o.protocol.labels()
            };
            if o.quick
                && let Some(w) = &mut labels.warm_start
            {
                // 6 references: 2 cold, then rounds of 2, short trainings.
                w.cold_references = 2;
                w.round_references = 2;
                w.epochs = 5;
                w.fine_tune_epochs = 3;
                w.plateau_min_trials = 3;
            }
            let r = run_ilc(
                &IlcOptions {
                    references: o.quick.then_some(6),
                    iterations: o.quick.then_some(6),
                    source: Some(o.source),
                    labels,
                    ..IlcOptions::new(&dir, PlantKind::Sim, nominal, o.seed)
                },
                reporter,
            )?;
            reporter.stage_output(&dir, StageOutput::Ilc(&r))
        }
        Stage::Policy => policy_stage(out, o, reporter),
        Stage::Evaluate => {
            let r = run_evaluate(
                &EvaluateOptions {
                    scene: o.scene,
                    ..EvaluateOptions::new(out.join("ilc"), out.join("policy"), &dir)
                },
                reporter,
            )?;
            reporter.stage_output(&dir, StageOutput::Evaluate(&r))
        }
        Stage::Intercept | Stage::Realtime => {
            let realtime = stage == Stage::Realtime;
            let trials = if realtime {
                o.realtime_rounds
            } else {
                o.trials
            };
            let r = run_intercept(
                &InterceptOptions {
                    realtime,
                    scene: o.scene,
                    ..InterceptOptions::new(out.join("policy"), trials, &dir, o.seed)
                },
                reporter,
            )?;
            reporter.stage_output(&dir, StageOutput::Intercept(&r))
        }
    }
}

/// The policy stage: train the CNN for each kernel height F (1, 3, 5, 7; quick: 3) and
/// keep the one with the most successes (interceptions + returns; ties: the lower mean
/// eq. (8) tracking error) over [`SELECTION_TRIALS`] interception rounds of validation
/// balls (seed `derive_seed(seed, "policy-selection")`, never the balls of the intercept
/// stage), see [`choose_online`]. The paper picks F by the validation loss of the labels;
/// online, the reference is re-planned at 30 Hz and neither that loss nor the rounds' mean
/// tracking error ranks the candidates as the task does (seed 0, launcher labels: F = 5
/// had the lowest validation MAE, F = 7 the lowest tracking error in the rounds, 0.0155 m,
/// but 48 returns of 60 against F = 1's 58 at 0.0166 m). Each candidate is trained into
/// `DIR/policy_candidates/F{k}` (its validation rounds in `online_validation/`); the chosen
/// one is copied to `DIR/policy` with `online_selection.json`.
fn policy_stage(out: &Path, o: &ReproduceSettings, reporter: &dyn Reporter) -> Result<()> {
    let dir = out.join("policy");
    let heights: Vec<usize> = if o.quick { vec![3] } else { vec![1, 3, 5, 7] };
    let train = |k: usize, dest: &Path| -> Result<()> {
        let r = run_train(
            &TrainOptions {
                kernel_heights: vec![k],
                epochs: if o.quick { 10 } else { 150 },
                ..TrainOptions::new(out.join("ilc"), dest, o.seed)
            },
            reporter,
        )?;
        reporter.stage_output(dest, StageOutput::Train(&r))
    };
    if let [k] = heights[..] {
        return train(k, &dir);
    }
    let seed = lbic_core::derive_seed(o.seed, "policy-selection");
    // The candidates are independent (own seeds, own folders, no shared state): train and
    // validate them on one worker thread per core; the rows keep the order of `heights`,
    // so the outcome does not depend on the thread count.
    let candidate = |k: usize| -> Result<_> {
        let cand = out.join("policy_candidates").join(format!("F{k}"));
        train(k, &cand)?;
        let val_dir = cand.join("online_validation");
        let r = run_intercept(
            &InterceptOptions {
                fresh: true,
                scene: o.scene,
                ..InterceptOptions::new(&cand, SELECTION_TRIALS, &val_dir, seed)
            },
            reporter,
        )
        .with_context(|| format!("online validation of the F = {k} policy"))?;
        reporter.stage_output(&val_dir, StageOutput::Intercept(&r))?;
        let m = r.metrics;
        reporter.note(&format!(
            "F = {k}: online validation over {} rounds: tracking error {:.4} m, intercepted {}, returned {}",
            m.trials,
            m.mean_tracking_error_m.unwrap_or(f64::NAN),
            m.intercepted,
            m.returned
        ));
        Ok((k, cand, m))
    };
    let rows = crate::parallel::map_ordered(&heights, |&k| candidate(k))
        .into_iter()
        .collect::<Result<Vec<_>>>()?;
    let scores: Vec<(u64, Option<f64>)> = rows
        .iter()
        .map(|r| (r.2.intercepted + r.2.returned, r.2.mean_tracking_error_m))
        .collect();
    let best = choose_online(&scores)
        .and_then(|i| rows.get(i))
        .context("no policy candidate has a finite online tracking error")?;
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    for f in POLICY_FILES {
        let src = best.1.join(f);
        if src.is_file() {
            let bytes =
                std::fs::read(&src).with_context(|| format!("reading {}", src.display()))?;
            lbic_core::fsio::write_atomic(&dir.join(f), &bytes)?;
        }
    }
    let summary = metrics::OnlineSelection {
        chosen_kernel_height: best.0,
        criterion: "most interceptions + returns over the validation rounds; ties: lowest mean eq. (8) tracking error".into(),
        trials_per_candidate: SELECTION_TRIALS,
        seed,
        candidates: rows
            .iter()
            .map(|(k, _, m)| metrics::OnlineCandidate {
                kernel_height: *k,
                mean_tracking_error_m: m.mean_tracking_error_m,
                intercepted: m.intercepted,
                returned: m.returned,
                trials: m.trials,
            })
            .collect(),
    };
    crate::files::write_json(&dir.join("online_selection.json"), &summary)?;
    reporter.note(&format!("chose F = {} by online validation", best.0));
    Ok(())
}

/// The index of the best candidate by `(successes, mean tracking error)`: the most
/// successes, then the lowest finite error; candidates without a finite error are never
/// chosen. `None` when none has one.
pub fn choose_online(scores: &[(u64, Option<f64>)]) -> Option<usize> {
    scores
        .iter()
        .enumerate()
        .filter_map(|(i, (n, e))| e.filter(|e| e.is_finite()).map(|e| (i, *n, e)))
        .min_by(|a, b| b.1.cmp(&a.1).then(a.2.total_cmp(&b.2)))
        .map(|(i, _, _)| i)
}

/// The settings of `opts` with the defaults filled in.
pub fn settings(opts: &ReproduceOptions) -> Result<ReproduceSettings> {
    let s = ReproduceSettings {
        seed: opts.seed,
        quick: opts.quick,
        trials: opts
            .trials
            .unwrap_or(if opts.quick { 5 } else { crate::paper::TRIALS }),
        realtime_rounds: opts
            .realtime_rounds
            .unwrap_or(if opts.quick { 1 } else { 5 }),
        source: opts.source,
        protocol: opts.protocol,
        scene: opts.scene,
    };
    s.scene.validate()?;
    if s.trials == 0 {
        bail!("--trials must be at least 1");
    }
    Ok(s)
}

/// Runs the reproduction (module doc).
pub fn run_reproduce(opts: &ReproduceOptions, reporter: &dyn Reporter) -> Result<ReproduceOutcome> {
    let o = settings(opts)?;
    let out = &opts.out;
    // One run per folder (each stage locks its own sub-folder as well).
    let _lock = crate::files::lock_output(out, reporter)?;
    let stages_path = out.join("stages.json");
    let mut log = match std::fs::read_to_string(&stages_path) {
        Ok(t) if !opts.fresh => serde_json::from_str::<StageLog>(&t).with_context(|| {
            format!(
                "{} is corrupted; pass --fresh to start again",
                stages_path.display()
            )
        })?,
        _ => StageLog::default(),
    };
    if log.settings.as_ref().is_some_and(|old| old != &o) {
        bail!(
            "{} holds a run with other options ({:?}); pass --fresh or choose another --out",
            out.display(),
            log.settings
        );
    }
    if opts.fresh {
        // The stages resume inside themselves; start them from scratch.
        for s in Stage::ALL {
            let d = out.join(s.name());
            if d.exists() {
                std::fs::remove_dir_all(&d).with_context(|| format!("removing {}", d.display()))?;
            }
        }
    }
    log.settings = Some(o.clone());
    o.scene.write_beside(out)?;
    for (k, stage) in Stage::ALL.into_iter().enumerate() {
        let name = stage.name();
        if log.done.iter().any(|(s, _)| s == name) {
            reporter.stage(k, stage, StageEvent::DoneEarlier);
            continue;
        }
        if stage == Stage::Realtime && o.realtime_rounds == 0 {
            continue;
        }
        reporter.stage(k, stage, StageEvent::Started);
        let t0 = std::time::Instant::now();
        run_stage(stage, out, &o, reporter).with_context(|| format!("stage {name}"))?;
        let wall_s = t0.elapsed().as_secs_f64();
        log.done.push((name.to_string(), wall_s));
        crate::files::write_json(&stages_path, &log)?;
        reporter.stage(k, stage, StageEvent::Finished { wall_s });
    }
    let mut metrics = metrics::collect_metrics(out, &o, &log)?;
    if let Some(path) = &opts.rl_baseline {
        let ppo = crate::baseline::read_ppo_log(path)?;
        let fig =
            crate::baseline::fig10(crate::baseline::lbic_point(&metrics)?, &ppo, opts.rl_window);
        crate::files::write_json(&out.join("fig10.json"), &fig)?;
        reporter.stage_output(out, StageOutput::Fig10(&fig, &ppo))?;
        metrics.rl_baseline = Some(metrics::RlBaseline {
            log: path.display().to_string(),
            fig10: fig,
        });
    }
    crate::files::write_json(&out.join("metrics.json"), &metrics)?;
    let html = report::report_html(out, &metrics)?;
    lbic_core::fsio::write_atomic(&out.join("report.html"), html.as_bytes())?;
    Ok(ReproduceOutcome {
        metrics,
        settings: o,
    })
}

#[cfg(test)]
mod tests {
    use super::choose_online;

    #[test]
    fn the_online_choice_counts_successes_first_then_the_tracking_error() {
        // F = 1, 3, 5, 7 of a seed-0 run: 118, 85, 115, 106 successes of 120.
        let rows = [
            (118, Some(0.0166)),
            (85, Some(0.0304)),
            (115, Some(0.0173)),
            (106, Some(0.0155)),
        ];
        assert_eq!(choose_online(&rows), Some(0));
        // A tie goes to the lower error; a candidate without a finite error never wins.
        assert_eq!(
            choose_online(&[(10, Some(0.02)), (10, Some(0.01))]),
            Some(1)
        );
        assert_eq!(choose_online(&[(12, None), (10, Some(0.01))]), Some(1));
        assert_eq!(
            choose_online(&[(12, Some(f64::NAN)), (3, Some(0.05))]),
            Some(1)
        );
        assert_eq!(choose_online(&[(12, None)]), None);
        assert_eq!(choose_online(&[]), None);
    }
}
