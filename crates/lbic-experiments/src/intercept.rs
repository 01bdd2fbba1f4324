//! The interception stage (paper Sect. 4.2, Fig. 7-9): consecutive launcher balls played
//! through the online loop (ball prediction 60 Hz, planning 30 Hz, feedforward 10 Hz,
//! control 100 Hz) on a plant.
//!
//! Per trial `i` (deterministic per seed): ball `i` of the simulated launcher (streams of
//! `derive_seed(seed, "ball-world")`), a fresh arm at rest (`derive_seed(seed, "arm{i}")`),
//! one round of [`lbic_runtime::run_round_on`] (or the real-time runner). Results are
//! written after every trial (atomically: DIR/trials.json, DIR/trials.csv, the round shown
//! in DIR/round_log.json) and a re-run with the same configuration resumes; DIR/metrics.json
//! and DIR/config.json at the end.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use lbic_arm::{ArmGeometry, PressureLimits};
use lbic_core::fsio::write_atomic;
use lbic_core::{Feedforward, ZeroFeedforward, derive_seed};
use lbic_policy::Policy;
use lbic_runtime::{
    Bus, InverseModelFeedforward, LoopComponents, RealtimeConfig, RoundConfig, RoundLog, ShmName,
    TaskTiming, run_round_on, run_round_realtime_on,
};
use lbic_sim::ballworld::{
    BallWorldParams, ContactBallWorld, LauncherParams, LauncherSetting, simulate_ball,
};
use serde::{Deserialize, Serialize};

use crate::plant::{PlantKind, make_plant_in};
use crate::progress::Progress;
use crate::scene::Scene;

/// Options of the stage.
#[derive(Debug, Clone, PartialEq)]
pub struct InterceptOptions {
    /// The policy folder written by the training stage (required with the CNN feedforward).
    pub policy: Option<PathBuf>,
    /// Number of consecutive launcher balls.
    pub trials: u64,
    /// Output folder.
    pub out: PathBuf,
    /// Master seed (balls, arm noise).
    pub seed: u64,
    /// Run each round on the real-time runner (threads on wall-clock deadlines).
    pub realtime: bool,
    /// Feedforward in the loop.
    pub feedforward: FeedforwardKind,
    /// Launcher setting.
    pub launcher: LauncherKind,
    /// Plant.
    pub plant: PlantKind,
    /// The trial whose round log is kept for the figures (default: the first intercepted).
    pub fig_trial: Option<u64>,
    /// Ignore earlier results in `out` and start again.
    pub fresh: bool,
    /// The loop's configuration.
    pub round: RoundConfig,
    /// The world: arm, racket, table, flight model, launcher (`launcher` other than
    /// `Fixed` replaces the scene's launcher).
    pub scene: Scene,
    /// Run the loop's latest-value slots in the shared-memory file /dev/shm/NAME (a plain
    /// name: `lbic_runtime::ShmName`), re-created for every trial.
    pub shm: Option<ShmName>,
    /// Keep the shared-memory file after the run (default: removed at the end).
    pub shm_keep: bool,
    /// The real robot and its vision instead of the simulated arm and ball (on the wall
    /// clock), see [`crate::hardware::RobotSession`].
    pub robot: Option<crate::hardware::RobotSpec>,
}

impl InterceptOptions {
    /// `trials` balls of the default launcher through the loop with the CNN policy in
    /// `policy`, on the simulated arm, deterministic runner.
    pub fn new(
        policy: impl Into<PathBuf>,
        trials: u64,
        out: impl Into<PathBuf>,
        seed: u64,
    ) -> Self {
        Self {
            policy: Some(policy.into()),
            trials,
            out: out.into(),
            seed,
            realtime: false,
            feedforward: FeedforwardKind::Cnn,
            launcher: LauncherKind::Fixed,
            plant: PlantKind::Sim,
            fig_trial: None,
            fresh: false,
            round: RoundConfig::default(),
            scene: Scene::default(),
            shm: None,
            shm_keep: false,
            robot: None,
        }
    }
}

/// Feedforward used in the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum FeedforwardKind {
    /// The CNN policy from `lbic train` (LBIC: CNN feedforward + PID).
    Cnn,
    /// The inverse of the nominal model (set A), i.e. the ILC's first iteration.
    Inverse,
    /// No feedforward: PID only.
    Zero,
}

/// Launcher setting.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum LauncherKind {
    /// One setting (the scene's launcher; by default [`LauncherParams::default`]).
    Fixed,
    /// Re-aimed between shots ([`LauncherParams::paper_spread`]).
    Spread,
    /// The AIMY launcher without spin, calibrated from its recorded balls
    /// ([`LauncherSetting::NoSpin`]: launch, spin spread, drag and the physical spin bounce;
    /// docs/ball-spin.md).
    NoSpin,
    /// The AIMY "no spin" setting at 1200 rpm ([`LauncherSetting::NoSpin1200`]).
    #[cfg_attr(feature = "clap", value(name = "no-spin-1200"))]
    #[serde(rename = "no-spin-1200")]
    NoSpin1200,
    /// The AIMY backspin setting ([`LauncherSetting::Backspin`]).
    Backspin,
    /// The AIMY topspin setting ([`LauncherSetting::Topspin`]).
    Topspin,
}

impl LauncherKind {
    /// The calibrated launcher setting of the AIMY kinds (`None`: the scene's launcher,
    /// or its spread re-aim, in the simulator's default truth).
    pub fn setting(self) -> Option<LauncherSetting> {
        match self {
            LauncherKind::Fixed | LauncherKind::Spread => None,
            LauncherKind::NoSpin => Some(LauncherSetting::NoSpin),
            LauncherKind::NoSpin1200 => Some(LauncherSetting::NoSpin1200),
            LauncherKind::Backspin => Some(LauncherSetting::Backspin),
            LauncherKind::Topspin => Some(LauncherSetting::Topspin),
        }
    }
}

/// The resolved configuration of a run (written to config.json; a resume needs it equal).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunConfig {
    /// Master seed.
    pub seed: u64,
    /// Feedforward kind.
    pub feedforward: FeedforwardKind,
    /// The policy folder (CNN feedforward only).
    pub policy: Option<String>,
    /// Launcher setting.
    pub launcher: LauncherKind,
    /// Plant (`Sim`, `SetA`, `SetB`).
    pub plant: String,
    /// Real-time runner.
    pub realtime: bool,
    /// The loop's configuration.
    pub round: RoundConfig,
    /// The world the run played in (its launcher with the setting applied).
    pub scene: Scene,
    /// The simulated ball world (its table and launcher are the scene's).
    pub ball_world: BallWorldParams,
}

/// One trial's figures (a row of trials.csv).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialRow {
    /// Trial index.
    pub trial: u64,
    /// A plan was made.
    pub planned: bool,
    /// The racket touched the ball.
    pub intercepted: bool,
    /// The returned ball landed on the opponent's half.
    pub returned: bool,
    /// Planned interception point vs the ball at the hit, m.
    pub distance_m: Option<f64>,
    /// Eq. (8) over the round: mean end-effector distance between the final reference and
    /// the arm, from the reference's origin to its end, m (the paper's Fig. 9).
    pub tracking_error_m: Option<f64>,
    /// End effector vs the planned point at the planned hit time, m.
    pub ee_to_target_m: Option<f64>,
    /// Plans made (first + re-plans).
    pub plans: u64,
    /// Planned interception time from launch, s.
    pub t_hit_s: Option<f64>,
    /// Planned interception point, m.
    pub target_m: Option<[f64; 3]>,
    /// First table contact of the returned ball, m.
    pub landing_m: Option<[f64; 3]>,
    /// Feedforward failures in the round.
    pub feedforward_failures: u64,
    /// Simulated length of the round, s.
    pub duration_s: f64,
    /// Per-component timing (real-time runner only).
    pub timing: Option<Vec<TaskTiming>>,
    /// The ball's first contact (without the racket) is the robot's half of the table: a
    /// legal incoming ball. A ball that misses the table cannot be hit after its bounce.
    #[serde(default = "playable_default")]
    pub playable: bool,
}

fn playable_default() -> bool {
    true
}

/// The summary of a run (metrics.json without the per-trial rows).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InterceptMetrics {
    /// Trials played.
    pub trials: u64,
    /// Rounds with a plan.
    pub planned: u64,
    /// Balls whose first contact is the robot's half of the table (legal incoming balls).
    pub playable: u64,
    /// Playable balls the racket touched.
    pub intercepted_playable: u64,
    /// Playable balls returned onto the opponent's half.
    pub returned_playable: u64,
    /// Balls the racket touched.
    pub intercepted: u64,
    /// Balls returned onto the opponent's half.
    pub returned: u64,
    /// Mean over intercepted balls of the distance between the planned interception point
    /// and the ball at the hit, m.
    pub mean_distance_m: Option<f64>,
    /// Mean over planned rounds of the eq. (8) tracking error (the paper's Fig. 9), m.
    pub mean_tracking_error_m: Option<f64>,
    /// Mean end effector vs planned point at the planned hit time, m.
    pub mean_ee_to_target_m: Option<f64>,
    /// Feedforward name.
    pub feedforward: String,
    /// Wall time of the trials, s.
    pub wall_s: f64,
    /// Simulated time of the trials, s.
    pub simulated_s: f64,
    /// Per component over all rounds (real-time runner only): worst p99 and max jitter,
    /// mean jitter, total deadline misses.
    pub realtime: Option<Vec<TaskTiming>>,
}

/// The launcher of a setting.
pub fn launcher(kind: LauncherKind) -> LauncherParams {
    match (kind, kind.setting()) {
        (_, Some(setting)) => setting.launcher(),
        (LauncherKind::Spread, None) => LauncherParams::paper_spread(),
        (_, None) => LauncherParams::default(),
    }
}

/// The simulated ball world of a run in `scene` with the launcher setting `kind`
/// (`scene` already has the setting's launcher, [`scene_with_launcher`]): the scene's table
/// and launcher; for an AIMY setting the truth of its calibration (drag, Magnus, the
/// physical spin bounce, [`LauncherSetting::truth`]), else the simulator's default truth.
pub fn ball_world_of(scene: &Scene, kind: LauncherKind) -> BallWorldParams {
    let mut bw = scene.ball_world(&BallWorldParams::default());
    if let Some(setting) = kind.setting() {
        bw.truth = setting.truth(&bw.truth);
    }
    bw
}

/// `scene` with the launcher setting `kind`: `Fixed` keeps the scene's own launcher, any
/// other setting replaces it by [`launcher`]`(kind)`.
pub fn scene_with_launcher(scene: &Scene, kind: LauncherKind) -> Scene {
    let mut s = *scene;
    if kind != LauncherKind::Fixed {
        s.launcher = launcher(kind);
    }
    s
}

/// The runtime's ball world for simulated ball `index` (truth with racket contact + vision)
/// and whether the ball is playable: its first contact without the racket is the robot's
/// half of the table.
pub fn ball_world(
    params: &BallWorldParams,
    seed: u64,
    index: u64,
) -> Result<(ContactBallWorld, bool)> {
    let ball = simulate_ball(params, seed, index, None)
        .with_context(|| format!("simulating ball {index}"))?;
    let playable = ball.truth.first_contact_on_robot_half();
    let world =
        ContactBallWorld::of_simulated(&ball).map_err(|e| anyhow::anyhow!("ball {index}: {e}"))?;
    Ok((world, playable))
}

fn row_of(
    trial: u64,
    log: &RoundLog,
    geom: &ArmGeometry,
    rest: &[f64; 4],
    playable: bool,
) -> TrialRow {
    let o = &log.outcome;
    TrialRow {
        trial,
        planned: o.planned,
        intercepted: o.intercepted,
        returned: o.returned,
        distance_m: o.distance_m,
        tracking_error_m: crate::metric::round_tracking_error_m(log, geom, rest),
        ee_to_target_m: o.ee_to_target_at_planned_hit_m,
        plans: o.plans,
        t_hit_s: o.planned_t_hit_s,
        target_m: o.planned_point_m,
        landing_m: o.landing.map(|l| l.ball_m),
        feedforward_failures: o.feedforward_failures,
        duration_s: o.duration_s,
        timing: None,
        playable,
    }
}

fn mean_of(v: impl Iterator<Item = f64>) -> Option<f64> {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    (n > 0).then(|| s / n as f64)
}

/// Aggregates per-round timing: per task, ticks and misses summed, mean jitter averaged
/// over rounds, p99 and max the worst round's.
fn aggregate_timing(rows: &[TrialRow]) -> Option<Vec<TaskTiming>> {
    let all: Vec<&Vec<TaskTiming>> = rows.iter().filter_map(|r| r.timing.as_ref()).collect();
    let first = all.first()?;
    Some(
        first
            .iter()
            .enumerate()
            .map(|(k, t0)| {
                let per: Vec<&TaskTiming> = all.iter().filter_map(|v| v.get(k)).collect();
                let n = per.len().max(1) as f64;
                TaskTiming {
                    task: t0.task.clone(),
                    rate_hz: t0.rate_hz,
                    ticks: per.iter().map(|t| t.ticks).sum(),
                    mean_jitter_us: per.iter().map(|t| t.mean_jitter_us).sum::<f64>() / n,
                    p99_jitter_us: per.iter().map(|t| t.p99_jitter_us).fold(0.0, f64::max),
                    max_jitter_us: per.iter().map(|t| t.max_jitter_us).fold(0.0, f64::max),
                    mean_exec_us: per.iter().map(|t| t.mean_exec_us).sum::<f64>() / n,
                    max_exec_us: per.iter().map(|t| t.max_exec_us).fold(0.0, f64::max),
                    deadline_misses: per.iter().map(|t| t.deadline_misses).sum(),
                }
            })
            .collect(),
    )
}

/// The feedforward of a kind (the CNN needs its policy).
pub fn make_feedforward(
    kind: FeedforwardKind,
    policy: Option<&Policy>,
) -> Result<Box<dyn Feedforward + Send>> {
    Ok(match kind {
        FeedforwardKind::Cnn => match policy {
            Some(p) => Box::new(p.clone()),
            None => {
                bail!("--feedforward cnn needs --policy DIR (a folder written by `lbic train`)")
            }
        },
        FeedforwardKind::Inverse => Box::new(
            InverseModelFeedforward::new(
                &lbic_control::presets::set_a()[..3],
                &PressureLimits::default(),
                "inverse set A",
            )
            .map_err(|e| anyhow::anyhow!("{e}"))?,
        ),
        FeedforwardKind::Zero => Box::new(ZeroFeedforward),
    })
}

/// DIR/trials.csv: one row per trial.
pub fn trials_csv(rows: &[TrialRow]) -> String {
    let f = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x:.6}"));
    let p = |v: Option<[f64; 3]>, i: usize| v.map_or(String::new(), |x| format!("{:.4}", x[i]));
    let mut s = String::from(
        "trial,planned,intercepted,returned,distance_m,tracking_error_m,ee_to_target_m,plans,t_hit_s,target_x_m,target_y_m,target_z_m,landing_x_m,landing_y_m,feedforward_failures,playable\n",
    );
    for r in rows {
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            r.trial,
            u8::from(r.planned),
            u8::from(r.intercepted),
            u8::from(r.returned),
            f(r.distance_m),
            f(r.tracking_error_m),
            f(r.ee_to_target_m),
            r.plans,
            f(r.t_hit_s),
            p(r.target_m, 0),
            p(r.target_m, 1),
            p(r.target_m, 2),
            p(r.landing_m, 0),
            p(r.landing_m, 1),
            r.feedforward_failures,
            u8::from(r.playable)
        ));
    }
    s
}

/// Writes DIR/trials.json and DIR/trials.csv, both of `rows`.
fn write_trials(out: &Path, rows: &[TrialRow]) -> Result<()> {
    write_atomic(
        &out.join("trials.json"),
        serde_json::to_string(rows)?.as_bytes(),
    )?;
    write_atomic(&out.join("trials.csv"), trials_csv(rows).as_bytes())?;
    Ok(())
}

/// Loads the rows of an earlier run in `out` if its config.json equals `cfg`.
fn resume_rows(out: &Path, cfg: &RunConfig) -> Result<Vec<TrialRow>> {
    let (cfg_path, rows_path) = (out.join("config.json"), out.join("trials.json"));
    let (Ok(old_cfg), Ok(old_rows)) = (
        std::fs::read_to_string(&cfg_path),
        std::fs::read_to_string(&rows_path),
    ) else {
        return Ok(Vec::new());
    };
    let old: RunConfig = match serde_json::from_str(&old_cfg) {
        Ok(c) => c,
        Err(_) => return Ok(Vec::new()),
    };
    if &old != cfg {
        bail!(
            "{} holds results of a different configuration ({}); pass --fresh to start again or choose another --out",
            out.display(),
            cfg_path.display()
        );
    }
    serde_json::from_str(&old_rows).with_context(|| {
        format!(
            "{} is corrupted; pass --fresh to start again",
            rows_path.display()
        )
    })
}

/// What the stage produced.
#[derive(Debug, Clone)]
pub struct InterceptOutcome {
    /// The summary (DIR/metrics.json holds it with definitions and the configuration).
    pub metrics: InterceptMetrics,
    /// Every trial's row.
    pub rows: Vec<TrialRow>,
    /// The round kept for the figures: (trial, log).
    pub fig_log: Option<(u64, RoundLog)>,
    /// The resolved configuration.
    pub config: RunConfig,
}

/// Runs the stage (module doc). Progress: task `"intercept"`, one unit per trial.
pub fn run_intercept(opts: &InterceptOptions, progress: &dyn Progress) -> Result<InterceptOutcome> {
    if opts.trials == 0 {
        bail!("--trials must be at least 1");
    }
    let policy = match (&opts.policy, opts.feedforward) {
        (Some(dir), FeedforwardKind::Cnn) => Some(
            Policy::load(dir)
                .with_context(|| format!("loading the policy from {}", dir.display()))?,
        ),
        (None, FeedforwardKind::Cnn) => {
            bail!("--feedforward cnn needs --policy DIR (a folder written by `lbic train`)")
        }
        _ => None,
    };
    let round_cfg = opts.round;
    let scene = scene_with_launcher(&opts.scene, opts.launcher);
    scene.validate()?;
    let parts =
        LoopComponents::new(round_cfg, scene.for_loop()).map_err(|e| anyhow::anyhow!("{e}"))?;
    let bw = ball_world_of(&scene, opts.launcher);
    bw.validate().map_err(|e| anyhow::anyhow!("{e}"))?;
    let cfg = RunConfig {
        seed: opts.seed,
        feedforward: opts.feedforward,
        policy: opts
            .policy
            .as_ref()
            .filter(|_| opts.feedforward == FeedforwardKind::Cnn)
            .map(|p| p.display().to_string()),
        launcher: opts.launcher,
        plant: match &opts.robot {
            Some(r) => format!("robot udp://{}", r.config.address),
            None => format!("{:?}", opts.plant),
        },
        realtime: opts.realtime,
        round: round_cfg,
        scene,
        ball_world: bw,
    };
    let out = &opts.out;
    // One run per folder: the lock is held until the stage returns.
    let _lock = crate::files::lock_output(out, progress)?;
    let mut rows = if opts.fresh {
        Vec::new()
    } else {
        resume_rows(out, &cfg)?
    };
    let earlier = rows.len();
    rows.retain(|r| r.trial < opts.trials);
    crate::files::write_json(&out.join("config.json"), &cfg)?;
    scene.write_beside(out)?;
    if rows.len() < earlier {
        // A rerun with fewer trials: the files describe the rows of this run, as
        // metrics.json will.
        write_trials(out, &rows)?;
    }
    let geom = scene.arm.geometry;
    let rest = scene.arm.rest_q_rad;
    let log_path = out.join("round_log.json");
    let mut fig_log: Option<(u64, RoundLog)> = std::fs::read_to_string(&log_path)
        .ok()
        .filter(|_| !rows.is_empty())
        .and_then(|t| serde_json::from_str::<(u64, RoundLog)>(&t).ok())
        .filter(|(trial, _)| *trial < opts.trials);
    // The name for the report (without cloning the policy for it).
    let ff_name = match policy.as_ref() {
        Some(p) => Feedforward::name(p),
        None => make_feedforward(opts.feedforward, None)?.name(),
    };
    progress.begin("intercept", opts.trials);
    progress.advance("intercept", rows.len() as u64, "");
    let t_wall = std::time::Instant::now();
    let mut session = match &opts.robot {
        Some(r) => Some(crate::hardware::RobotSession::open(r)?),
        None => None,
    };
    for i in rows.len() as u64..opts.trials {
        let ff = make_feedforward(opts.feedforward, policy.as_ref())?;
        let (log, timing, playable) = match session.as_mut() {
            // On the robot: its vision judges the contacts; every ball counts as playable.
            Some(s) => (
                s.round(&Bus::new(), &parts, ff)
                    .with_context(|| format!("trial {i}"))?,
                None,
                true,
            ),
            None => simulated_round(opts, &parts, &bw, &scene, i, ff)?,
        };
        let mut row = row_of(i, &log, &geom, &rest, playable);
        row.timing = timing;
        let wanted = match opts.fig_trial {
            Some(k) => k == i,
            None => fig_log.is_none() && row.intercepted,
        };
        if wanted || (fig_log.is_none() && i + 1 == opts.trials) {
            write_atomic(&log_path, serde_json::to_string(&(i, &log))?.as_bytes())?;
            fig_log = Some((i, log));
        }
        rows.push(row);
        write_trials(out, &rows)?;
        progress.advance("intercept", i + 1, "");
    }
    progress.end("intercept");
    if let Some(s) = session.take() {
        s.finish(out)?;
    }
    let metrics = summarise(&rows, ff_name, t_wall.elapsed().as_secs_f64());
    write_metrics(&out.join("metrics.json"), &metrics, &cfg)?;
    Ok(InterceptOutcome {
        metrics,
        rows,
        fig_log,
        config: cfg,
    })
}

/// Trial `i` on the simulator: ball `i` of the ball world `bw` (seed
/// `derive_seed(seed, "ball-world")`), a fresh arm of seed `derive_seed(seed, "arm{i}")` in
/// the scene's arm, a fresh bus (heap or `opts.shm`), the deterministic or the real-time
/// runner. Returns the round's log, the real-time runner's timing and whether the ball was
/// playable.
fn simulated_round(
    opts: &InterceptOptions,
    parts: &LoopComponents,
    bw: &BallWorldParams,
    scene: &Scene,
    i: u64,
    ff: Box<dyn Feedforward + Send>,
) -> Result<(RoundLog, Option<Vec<TaskTiming>>, bool)> {
    let (mut world, playable) = ball_world(bw, derive_seed(opts.seed, "ball-world"), i)?;
    let mut plant = make_plant_in(
        opts.plant,
        derive_seed(opts.seed, &format!("arm{i}")),
        &scene.arm,
    )?;
    let plant_ref = plant.as_mut();
    // A fresh bus per trial: the tasks read whatever the slots hold. A region is removed
    // when its bus is dropped unless kept; the last trial's stays when `shm_keep`.
    let bus = match &opts.shm {
        Some(name) => Bus::create_shm_named(name, opts.shm_keep)
            .map_err(|e| anyhow::anyhow!("--shm {name}: {e}"))?,
        None => Bus::new(),
    };
    let (log, timing) = if opts.realtime {
        let r = run_round_realtime_on(
            &bus,
            parts,
            &RealtimeConfig::default(),
            plant_ref,
            &mut world,
            ff,
            None,
        )
        .with_context(|| format!("trial {i}"))?;
        (r.log, Some(r.timing))
    } else {
        (
            run_round_on(&bus, parts, plant_ref, &mut world, ff, None)
                .with_context(|| format!("trial {i}"))?,
            None,
        )
    };
    Ok((log, timing, playable))
}

/// The summary of `rows`.
pub fn summarise(rows: &[TrialRow], feedforward: String, wall_s: f64) -> InterceptMetrics {
    let count = |f: &dyn Fn(&TrialRow) -> bool| rows.iter().filter(|r| f(r)).count() as u64;
    InterceptMetrics {
        trials: rows.len() as u64,
        planned: count(&|r| r.planned),
        playable: count(&|r| r.playable),
        intercepted_playable: count(&|r| r.playable && r.intercepted),
        returned_playable: count(&|r| r.playable && r.returned),
        intercepted: count(&|r| r.intercepted),
        returned: count(&|r| r.returned),
        mean_distance_m: mean_of(rows.iter().filter_map(|r| r.distance_m)),
        mean_tracking_error_m: mean_of(rows.iter().filter_map(|r| r.tracking_error_m)),
        mean_ee_to_target_m: mean_of(rows.iter().filter_map(|r| r.ee_to_target_m)),
        feedforward,
        wall_s,
        simulated_s: rows.iter().map(|r| r.duration_s).sum(),
        realtime: aggregate_timing(rows),
    }
}

/// DIR/metrics.json of the stage (also DIR/realtime/metrics.json of the reproduction)
/// without the configuration: the summary, its headline figures at the top level, the
/// paper's figures beside them and the definitions. Written by [`run_intercept`] with the
/// configuration beside it, read back by the reproduction's metrics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InterceptFile {
    /// The summary of the run.
    pub summary: InterceptMetrics,
    /// Trials played.
    pub trials: u64,
    /// Balls the racket touched.
    pub intercepted: u64,
    /// Balls returned onto the opponent's half.
    pub returned: u64,
    /// Balls whose first contact is the robot's half.
    pub playable: u64,
    /// Playable balls touched.
    pub intercepted_playable: u64,
    /// Playable balls returned.
    pub returned_playable: u64,
    /// Planned point vs ball at the hit, m (`null`: no interception).
    #[serde(deserialize_with = "crate::files::nullable")]
    pub mean_distance_m: Option<f64>,
    /// Mean eq. (8) tracking error over the planned rounds, m (`null`: none planned).
    #[serde(deserialize_with = "crate::files::nullable")]
    pub mean_tracking_error_m: Option<f64>,
    /// The paper's figures beside them.
    pub paper: InterceptPaper,
    /// What each figure means.
    pub definitions: BTreeMap<String, String>,
}

/// The paper's figures in the intercept stage's metrics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InterceptPaper {
    /// Interceptions.
    pub intercepted: String,
    /// Returns.
    pub returned: String,
    /// Fig. 9's error, m.
    pub mean_distance_m: f64,
    /// How to compare.
    pub note: String,
}

impl InterceptFile {
    /// The file of a run with the summary `metrics`.
    pub fn new(metrics: &InterceptMetrics) -> Self {
        use crate::paper;
        let definitions = [
            (
                "intercepted",
                "the racket blade (0.149 x 0.188 m) touched the ball",
            ),
            (
                "playable",
                "balls whose first contact (without the racket) is the robot's half of the table; the launcher's recorded spread sends a few past the table's near edge, and those cannot be hit after a bounce",
            ),
            (
                "returned",
                "the ball's first table contact after the hit lies beyond the net (y > the net: the scene's table centre y)",
            ),
            (
                "mean_distance_m",
                "planned interception point vs the ball centre at the racket contact, over intercepted balls",
            ),
            (
                "mean_tracking_error_m",
                "eq. (8) over the round: mean end-effector distance between the final stitched reference and the arm, over planned rounds",
            ),
            (
                "mean_ee_to_target_m",
                "end effector vs planned point at the tick nearest the planned hit time",
            ),
        ];
        Self {
            summary: metrics.clone(),
            trials: metrics.trials,
            intercepted: metrics.intercepted,
            returned: metrics.returned,
            playable: metrics.playable,
            intercepted_playable: metrics.intercepted_playable,
            returned_playable: metrics.returned_playable,
            mean_distance_m: metrics.mean_distance_m,
            mean_tracking_error_m: metrics.mean_tracking_error_m,
            paper: InterceptPaper {
                intercepted: paper::INTERCEPTED.into(),
                returned: paper::RETURNED.into(),
                mean_distance_m: paper::ROUND_TRACKING_ERROR_M,
                note: "the paper's 0.07 m (Fig. 9) is the eq. (8) end-effector tracking error over an interception round: compare with mean_tracking_error_m".into(),
            },
            definitions: definitions
                .into_iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect(),
        }
    }
}

/// DIR/metrics.json as written: the [`InterceptFile`] and the run's configuration.
#[derive(Serialize)]
struct InterceptFileWithConfig<'a> {
    #[serde(flatten)]
    file: InterceptFile,
    config: &'a RunConfig,
}

/// Writes DIR/metrics.json (keys in sorted order at every level, as a JSON object).
fn write_metrics(path: &Path, metrics: &InterceptMetrics, cfg: &RunConfig) -> Result<()> {
    let written = InterceptFileWithConfig {
        file: InterceptFile::new(metrics),
        config: cfg,
    };
    crate::files::write_json(path, &serde_json::to_value(&written)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// DIR/metrics.json holds the file struct and the configuration, and reads back into
    /// an equal [`InterceptFile`]; `None` means are written as `null`.
    #[test]
    fn metrics_json_is_the_file_struct_with_the_configuration() {
        let metrics = summarise(&[], "zero".into(), 1.5);
        assert_eq!(metrics.mean_distance_m, None);
        let cfg = RunConfig {
            seed: 3,
            feedforward: FeedforwardKind::Zero,
            policy: None,
            launcher: LauncherKind::Fixed,
            plant: "Sim".into(),
            realtime: false,
            round: RoundConfig::default(),
            scene: Scene::default(),
            ball_world: BallWorldParams::default(),
        };
        let dir = std::env::temp_dir().join(format!("lbic-intercept-file-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("metrics.json");
        write_metrics(&path, &metrics, &cfg).unwrap();
        let back: InterceptFile = crate::files::read_json(&path).unwrap();
        assert_eq!(back, InterceptFile::new(&metrics));
        let v: serde_json::Value = crate::files::read_json(&path).unwrap();
        assert!(v["mean_distance_m"].is_null());
        assert_eq!(v["config"], serde_json::to_value(&cfg).unwrap());
        assert_eq!(v["definitions"].as_object().unwrap().len(), 6);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_ball_is_playable_when_it_first_bounces_on_the_robots_half() {
        let bw = BallWorldParams::default();
        let (_, playable) = ball_world(&bw, 7, 0).unwrap();
        assert!(
            playable,
            "the default launcher's nominal ball lands on the table"
        );
        // Launched too fast and flat, the ball flies past the table's near edge.
        let mut fast = bw;
        fast.launcher.velocity_mps = [0.0, -9.0, 2.6];
        let (_, playable) = ball_world(&fast, 7, 0).unwrap();
        assert!(!playable);
        // Too slow: the first contact is the opponent's half (or the net).
        let mut slow = bw;
        slow.launcher.velocity_mps = [0.0, -1.5, 1.0];
        let (_, playable) = ball_world(&slow, 7, 0).unwrap();
        assert!(!playable);
    }
}

#[cfg(test)]
mod setting_tests {
    use super::*;

    #[test]
    fn an_aimy_setting_brings_its_launcher_and_truth_into_the_scenes_table() {
        let mut scene = Scene::default();
        scene.table.center_xy_m[1] = 1.6;
        for kind in [LauncherKind::Fixed, LauncherKind::Spread] {
            let s = scene_with_launcher(&scene, kind);
            let bw = ball_world_of(&s, kind);
            assert_eq!(bw.truth.flight, BallWorldParams::default().truth.flight);
            assert_eq!(bw.launcher, s.launcher);
        }
        for (kind, setting) in [
            (LauncherKind::NoSpin, LauncherSetting::NoSpin),
            (LauncherKind::Backspin, LauncherSetting::Backspin),
            (LauncherKind::Topspin, LauncherSetting::Topspin),
        ] {
            let s = scene_with_launcher(&scene, kind);
            assert_eq!(s.launcher, setting.launcher());
            let bw = ball_world_of(&s, kind);
            assert_eq!(bw.launcher, setting.launcher());
            assert_eq!(bw.truth.flight, setting.truth(&bw.truth).flight);
            assert_ne!(bw.truth.flight, BallWorldParams::default().truth.flight);
            assert_eq!(bw.truth.table.center_xy_m[1], 1.6, "the scene's table");
            bw.validate().unwrap();
        }
        let names: Vec<String> = [LauncherKind::NoSpin1200, LauncherKind::Backspin]
            .iter()
            .map(|k| serde_json::to_string(k).unwrap())
            .collect();
        assert_eq!(names, ["\"no-spin-1200\"", "\"backspin\""]);
    }
}
