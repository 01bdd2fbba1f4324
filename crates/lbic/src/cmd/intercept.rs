//! `lbic intercept`: consecutive launcher balls played through the online loop
//! (ball prediction 60 Hz, planning 30 Hz, feedforward 10 Hz, control 100 Hz) on the
//! simulator, with the paper's Fig. 7, 8 and 9.
//!
//! Per trial `i` (deterministic per `--seed`): ball `i` of the simulated launcher (streams
//! of `derive_seed(seed, "ball-world")`), a fresh arm at rest (`derive_seed(seed, "arm{i}")`),
//! one round of [`lbic_runtime::run_round`] (or the real-time runner). Results are written
//! after every trial (atomically) and a re-run with the same configuration resumes.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use lbic_arm::{ArmGeometry, PressureLimits};
use lbic_core::fsio::write_atomic;
use lbic_core::time::ns_to_s;
use lbic_core::{Feedforward, ZeroFeedforward, derive_seed};
use lbic_policy::Policy;
use lbic_runtime::{
    Bus, ContactBallWorld, InverseModelFeedforward, LoopComponents, RealtimeConfig, RoundConfig,
    RoundLog, ShmRegion, TaskTiming, TimedMeasurement, run_round_on, run_round_realtime_on,
};
use lbic_sim::ballworld::{BallWorldParams, LauncherParams, simulate_ball};
use serde::{Deserialize, Serialize};

use crate::cmd::sysid::{PlantKind, make_plant};
use crate::plot::{self, Panel, Series, Style};
use crate::progress;

/// Play launcher balls through the online interception loop and report the paper's figures.
///
/// Every trial launches one simulated ball (the launcher's seeded spread), and the loop
/// predicts it (EKF + apex after the bounce, 60 Hz), plans a minimum-jerk reference to the
/// interception (30 Hz, re-planned when the interception moves by > 0.01 s or 2 cm),
/// computes the feedforward over the current reference (10 Hz; the CNN policy by default)
/// and tracks it with feedforward + PID (100 Hz). A ball is intercepted when the racket
/// blade touches it, and returned when its first table contact after the hit lies beyond
/// the net.
///
/// Writes DIR/metrics.json (trials, intercepted, returned, mean_distance_m = planned
/// interception point vs ball at the hit, mean_tracking_error_m = the paper's Fig. 9
/// eq. (8) error over the round, ...), DIR/trials.csv, DIR/fig7_joint_tracking.png,
/// DIR/fig8_round.png, DIR/fig9_distance_errors.png, DIR/round_log.json (the round shown,
/// replayable) and DIR/config.json. With --realtime: one thread per component on wall-clock
/// deadlines, and per-component jitter and deadline misses in metrics.json.
#[derive(Debug, Args, Clone)]
pub struct InterceptArgs {
    /// The policy folder written by `lbic train` (required with --feedforward cnn).
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// Number of consecutive launcher balls.
    #[arg(long, default_value_t = 107)]
    pub trials: u64,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Master seed (balls, arm noise).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Run each round on the real-time runner (threads on wall-clock deadlines; a round
    /// takes its real duration, about 2.7 s) and report jitter and deadline misses.
    #[arg(long)]
    pub realtime: bool,
    /// Feedforward in the loop.
    #[arg(long, value_enum, default_value_t = FeedforwardKind::Cnn)]
    pub feedforward: FeedforwardKind,
    /// Launcher: `fixed` (one setting with the recorded launchers' shot-to-shot spread;
    /// interception points over q0 of about -20..+40 deg, nearly all within reach) or `spread`
    /// (also re-aimed between shots: a wider area, some balls out of reach).
    #[arg(long, value_enum, default_value_t = LauncherKind::Fixed)]
    pub launcher: LauncherKind,
    /// Plant (the simulator by default).
    #[arg(long, value_enum, default_value_t = PlantKind::Sim)]
    pub plant: PlantKind,
    /// The trial shown in Fig. 7 and 8 (default: the first intercepted one).
    #[arg(long)]
    pub fig_trial: Option<u64>,
    /// Ignore earlier results in DIR and start again.
    #[arg(long)]
    pub fresh: bool,
    /// Loop configuration as TOML (fields of `RoundConfig`: rates, predictor, planning,
    /// controller, racket, max_duration_s, net_y_m; missing ones take the defaults), e.g.
    /// `[controller]\nracket_roll_rad = 0.05` or `[planning.plan]\nv_hit_mps = 4.0`.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Run the loop's latest-value slots in the shared-memory file /dev/shm/NAME (re-created
    /// for every trial), so that another process can watch or feed the loop: it opens the
    /// file with `ShmRegion::open(path, &ShmLayout::loop_layout())` (lbic-runtime).
    #[arg(long)]
    pub shm: Option<String>,
}

/// Feedforward used in the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize, Deserialize)]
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
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LauncherKind {
    /// One setting ([`LauncherParams::default`]).
    Fixed,
    /// Re-aimed between shots ([`LauncherParams::paper_spread`]).
    Spread,
}

/// The resolved configuration of a run (written to config.json; a resume needs it equal).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct RunConfig {
    seed: u64,
    feedforward: FeedforwardKind,
    policy: Option<String>,
    launcher: LauncherKind,
    plant: String,
    realtime: bool,
    round: RoundConfig,
    ball_world: BallWorldParams,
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
#[derive(Debug, Clone, PartialEq, Serialize)]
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

fn launcher(kind: LauncherKind) -> LauncherParams {
    match kind {
        LauncherKind::Spread => LauncherParams::paper_spread(),
        LauncherKind::Fixed => LauncherParams::default(),
    }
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
    let meas = ball
        .measurements
        .iter()
        .map(|s| TimedMeasurement::from_seconds(s.t_s, s.available_s, s.p_m))
        .collect();
    let t = &ball.truth;
    let playable = t.first_contact_on_robot_half();
    let world = ContactBallWorld::new(ball.launch, t.flight, t.table, t.contacts, t.dt_s, meas)
        .map_err(|e| anyhow::anyhow!("ball {index}: {e}"))?;
    Ok((world, playable))
}

/// Eq. (8) over a round: mean distance between the end effector of the final reference and
/// the measured end effector at the same ticks (from the reference origin to its end), m.
pub fn round_tracking_error_m(log: &RoundLog, geom: &ArmGeometry, rest: &[f64; 4]) -> Option<f64> {
    let reference = log.reference_ee_world(geom, rest);
    let t0 = reference.first()?.0;
    let period = lbic_core::CONTROL_PERIOD_NS;
    let (mut sum, mut n) = (0.0, 0usize);
    for r in &log.physics {
        if r.t_ns < t0 || (r.t_ns - t0) % period != 0 {
            continue;
        }
        let k = ((r.t_ns - t0) / period) as usize;
        let Some((_, p)) = reference.get(k) else {
            break;
        };
        sum +=
            ((r.ee_m[0] - p[0]).powi(2) + (r.ee_m[1] - p[1]).powi(2) + (r.ee_m[2] - p[2]).powi(2))
                .sqrt();
        n += 1;
    }
    (n > 0).then(|| sum / n as f64)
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
        tracking_error_m: round_tracking_error_m(log, geom, rest),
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

fn make_feedforward(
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

fn trials_csv(rows: &[TrialRow]) -> String {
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

/// Runs `lbic intercept`; returns the summary (also written to DIR/metrics.json).
pub fn run(args: &InterceptArgs) -> Result<InterceptMetrics> {
    if args.trials == 0 {
        bail!("--trials must be at least 1");
    }
    let policy = match (&args.policy, args.feedforward) {
        (Some(dir), FeedforwardKind::Cnn) => Some(
            Policy::load(dir)
                .with_context(|| format!("loading the policy from {}", dir.display()))?,
        ),
        (None, FeedforwardKind::Cnn) => {
            bail!("--feedforward cnn needs --policy DIR (a folder written by `lbic train`)")
        }
        _ => None,
    };
    let round_cfg = match &args.config {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("reading loop config {}", p.display()))?;
            toml::from_str::<RoundConfig>(&text)
                .with_context(|| format!("parsing loop config {}", p.display()))?
        }
        None => RoundConfig::default(),
    };
    let parts = LoopComponents::new(round_cfg).map_err(|e| anyhow::anyhow!("{e}"))?;
    let bw = BallWorldParams {
        launcher: launcher(args.launcher),
        ..BallWorldParams::default()
    };
    bw.validate().map_err(|e| anyhow::anyhow!("{e}"))?;
    let cfg = RunConfig {
        seed: args.seed,
        feedforward: args.feedforward,
        policy: args
            .policy
            .as_ref()
            .filter(|_| args.feedforward == FeedforwardKind::Cnn)
            .map(|p| p.display().to_string()),
        launcher: args.launcher,
        plant: format!("{:?}", args.plant),
        realtime: args.realtime,
        round: round_cfg,
        ball_world: bw,
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let mut rows = if args.fresh {
        Vec::new()
    } else {
        resume_rows(&args.out, &cfg)?
    };
    rows.retain(|r| r.trial < args.trials);
    write_atomic(
        &args.out.join("config.json"),
        serde_json::to_string_pretty(&cfg)?.as_bytes(),
    )?;
    let geom = round_cfg.geometry();
    let rest = round_cfg.controller.rest_q_rad;
    let ball_seed = derive_seed(args.seed, "ball-world");
    let log_path = args.out.join("round_log.json");
    let mut fig_log: Option<(u64, RoundLog)> = std::fs::read_to_string(&log_path)
        .ok()
        .filter(|_| !rows.is_empty())
        .and_then(|t| serde_json::from_str::<(u64, RoundLog)>(&t).ok());
    // The name for the report (without cloning the policy for it).
    let ff_name = match policy.as_ref() {
        Some(p) => Feedforward::name(p),
        None => make_feedforward(args.feedforward, None)?.name(),
    };
    let pb = progress::bar(args.trials, "intercept");
    pb.set_position(rows.len() as u64);
    let t_wall = std::time::Instant::now();
    for i in rows.len() as u64..args.trials {
        let (mut world, playable) = ball_world(&bw, ball_seed, i)?;
        let mut plant = make_plant(args.plant, derive_seed(args.seed, &format!("arm{i}")))?;
        let ff = make_feedforward(args.feedforward, policy.as_ref())?;
        let plant_ref = plant.as_mut();
        // A fresh bus per trial: the tasks read whatever the slots hold.
        let bus = match &args.shm {
            Some(name) => {
                let path = ShmRegion::default_path(name);
                Bus::create_shm(&path).map_err(|e| anyhow::anyhow!("--shm {name}: {e}"))?
            }
            None => Bus::new(),
        };
        let (log, timing) = if args.realtime {
            let r = run_round_realtime_on(
                &bus,
                &parts,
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
                run_round_on(&bus, &parts, plant_ref, &mut world, ff, None)
                    .with_context(|| format!("trial {i}"))?,
                None,
            )
        };
        let mut row = row_of(i, &log, &geom, &rest, playable);
        row.timing = timing;
        let wanted = match args.fig_trial {
            Some(k) => k == i,
            None => fig_log.is_none() && row.intercepted,
        };
        if wanted || (fig_log.is_none() && i + 1 == args.trials) {
            write_atomic(&log_path, serde_json::to_string(&(i, &log))?.as_bytes())?;
            fig_log = Some((i, log));
        }
        rows.push(row);
        write_atomic(
            &args.out.join("trials.json"),
            serde_json::to_string(&rows)?.as_bytes(),
        )?;
        write_atomic(&args.out.join("trials.csv"), trials_csv(&rows).as_bytes())?;
        pb.inc(1);
    }
    pb.finish_and_clear();
    let count = |f: &dyn Fn(&TrialRow) -> bool| rows.iter().filter(|r| f(r)).count() as u64;
    let metrics = InterceptMetrics {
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
        feedforward: ff_name,
        wall_s: t_wall.elapsed().as_secs_f64(),
        simulated_s: rows.iter().map(|r| r.duration_s).sum(),
        realtime: aggregate_timing(&rows),
    };
    let json = serde_json::json!({
        "summary": &metrics,
        "trials": metrics.trials,
        "intercepted": metrics.intercepted,
        "returned": metrics.returned,
        "playable": metrics.playable,
        "intercepted_playable": metrics.intercepted_playable,
        "returned_playable": metrics.returned_playable,
        "mean_distance_m": metrics.mean_distance_m,
        "mean_tracking_error_m": metrics.mean_tracking_error_m,
        "paper": {
            "intercepted": "60/60",
            "returned": "107/107",
            "mean_distance_m": 0.07,
            "note": "the paper's 0.07 m (Fig. 9) is the eq. (8) end-effector tracking error over an interception round: compare with mean_tracking_error_m"
        },
        "definitions": {
            "intercepted": "the racket blade (0.149 x 0.188 m) touched the ball",
            "playable": "balls whose first contact (without the racket) is the robot's half of the table; the launcher's recorded spread sends a few past the table's near edge, and those cannot be hit after a bounce",
            "returned": "the ball's first table contact after the hit lies beyond the net (y > net_y_m)",
            "mean_distance_m": "planned interception point vs the ball centre at the racket contact, over intercepted balls",
            "mean_tracking_error_m": "eq. (8) over the round: mean end-effector distance between the final stitched reference and the arm, over planned rounds",
            "mean_ee_to_target_m": "end effector vs planned point at the tick nearest the planned hit time",
        },
        "config": &cfg,
    });
    write_atomic(
        &args.out.join("metrics.json"),
        serde_json::to_string_pretty(&json)?.as_bytes(),
    )?;
    fig9(&args.out.join("fig9_distance_errors.png"), &rows)?;
    if let Some((k, log)) = &fig_log {
        fig7(&args.out.join("fig7_joint_tracking.png"), *k, log, &rest)?;
        fig8(
            &args.out.join("fig8_round.png"),
            *k,
            log,
            &geom,
            &rest,
            &round_cfg,
        )?;
    }
    crate::emit(&format!(
        "{} trials ({}): planned {}, intercepted {}, returned {} ({} playable: intercepted {}, returned {}); mean distance (plan vs ball at the hit) {} m, mean eq. (8) tracking error {} m; wrote {}/{{metrics.json,trials.csv,fig7_joint_tracking.png,fig8_round.png,fig9_distance_errors.png}}",
        metrics.trials,
        metrics.feedforward,
        metrics.planned,
        metrics.intercepted,
        metrics.returned,
        metrics.playable,
        metrics.intercepted_playable,
        metrics.returned_playable,
        metrics
            .mean_distance_m
            .map_or("-".into(), |v| format!("{v:.4}")),
        metrics
            .mean_tracking_error_m
            .map_or("-".into(), |v| format!("{v:.4}")),
        args.out.display()
    ))?;
    if let Some(rt) = &metrics.realtime {
        for t in rt {
            crate::emit(&format!(
                "  {:>11} {:>3} Hz: jitter mean {:.0} us, p99 {:.0} us, max {:.0} us; {} deadline misses in {} ticks",
                t.task,
                t.rate_hz,
                t.mean_jitter_us,
                t.p99_jitter_us,
                t.max_jitter_us,
                t.deadline_misses,
                t.ticks
            ))?;
        }
    }
    Ok(metrics)
}

/// Fig. 7: joint tracking in one round: the final stitched reference (dashed) and the
/// measured angles (solid) of DoF0-2, degrees, over time from the launch.
fn fig7(path: &Path, trial: u64, log: &RoundLog, rest: &[f64; 4]) -> Result<()> {
    let Some(t0) = log.reference_origin_ns() else {
        return Ok(());
    };
    let reference = log.final_reference();
    let t_hit = log.outcome.planned_t_hit_s;
    let panels: Vec<Panel> = (0..3)
        .map(|d| {
            let tr: Vec<f64> = (0..reference.len())
                .map(|k| ns_to_s(t0 + k as i64 * lbic_core::CONTROL_PERIOD_NS))
                .collect();
            let yr: Vec<f64> = reference
                .iter()
                .map(|q| (q[d] + rest[d]).to_degrees())
                .collect();
            let tm: Vec<f64> = log.physics.iter().map(|r| ns_to_s(r.t_ns)).collect();
            let ym: Vec<f64> = log
                .physics
                .iter()
                .map(|r| r.q_rad[d].to_degrees())
                .collect();
            let mut series = vec![
                Series::new("reference", &tr, &yr, Style::Dashed, 5),
                Series::new("measured", &tm, &ym, Style::Line, 0),
            ];
            if let Some(th) = t_hit {
                let (lo, hi) = yr
                    .iter()
                    .chain(&ym)
                    .fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(*v), b.max(*v)));
                series.push(Series::new(
                    "planned hit",
                    &[th, th],
                    &[lo, hi],
                    Style::Dashed,
                    3,
                ));
            }
            Panel {
                title: format!("DoF{d} (paper's DoF {})", d + 1),
                x_label: "time from launch (s)".into(),
                y_label: "angle (deg)".into(),
                log_x: false,
                series,
            }
        })
        .collect();
    plot::save_grid(
        path,
        &format!(
            "Fig. 7: joint tracking in interception round {trial} ({})",
            log.feedforward_name
        ),
        &panels,
        3,
        1,
        (900, 280),
    )
}

/// Fig. 8: the round in the world frame, top view (x, y) and side view (y, z): the ball
/// before (red) and after (black) the hit, the reference (dashed) and actual (solid)
/// end-effector paths, the planned interception point, the table and the net.
fn fig8(
    path: &Path,
    trial: u64,
    log: &RoundLog,
    geom: &ArmGeometry,
    rest: &[f64; 4],
    cfg: &RoundConfig,
) -> Result<()> {
    let t_hit_ns = log.outcome.hit.map(|h| h.t_ns);
    let (mut before, mut after): (Vec<[f64; 3]>, Vec<[f64; 3]>) = (Vec::new(), Vec::new());
    for r in &log.physics {
        if let Some(b) = r.ball {
            if t_hit_ns.is_some_and(|th| r.t_ns >= th) {
                after.push(b.p_m);
            } else {
                before.push(b.p_m);
            }
        }
    }
    // Keep the flight above the floor and near the table.
    let keep = |p: &&[f64; 3]| p[2] > 0.7 && p[1] > -0.8 && p[1] < 3.5;
    let before: Vec<[f64; 3]> = before.iter().filter(keep).copied().collect();
    let after: Vec<[f64; 3]> = after.iter().filter(keep).copied().collect();
    let reference: Vec<[f64; 3]> = log
        .reference_ee_world(geom, rest)
        .iter()
        .map(|r| r.1)
        .collect();
    let actual: Vec<[f64; 3]> = log.physics.iter().map(|r| r.ee_m).collect();
    let target = log.outcome.planned_point_m;
    let view = |a: usize, b: usize, title: &str, xl: &str, yl: &str, table: bool| {
        let col = |v: &[[f64; 3]], i: usize| v.iter().map(|p| p[i]).collect::<Vec<f64>>();
        let mut series = vec![
            Series::new(
                "ball before the hit",
                &col(&before, a),
                &col(&before, b),
                Style::Points,
                1,
            ),
            Series::new(
                "ball after the hit",
                &col(&after, a),
                &col(&after, b),
                Style::Points,
                5,
            ),
            Series::new(
                "reference (end effector)",
                &col(&reference, a),
                &col(&reference, b),
                Style::Dashed,
                2,
            ),
            Series::new(
                "actual (end effector)",
                &col(&actual, a),
                &col(&actual, b),
                Style::Line,
                0,
            ),
        ];
        if let Some(t) = target {
            series.push(Series::new(
                "planned interception",
                &[t[a]],
                &[t[b]],
                Style::Points,
                3,
            ));
        }
        if table {
            // table outline (x 0.4 -+ 0.7625, y 0.2 .. 2.94) and the net line
            let (x0, x1, y0, y1) = (0.4 - 0.7625, 0.4 + 0.7625, 0.2, 2.94);
            series.push(Series::new(
                "table",
                &[x0, x1, x1, x0, x0],
                &[y0, y0, y1, y1, y0],
                Style::Line,
                4,
            ));
            series.push(Series::new(
                "net",
                &[x0, x1],
                &[cfg.net_y_m, cfg.net_y_m],
                Style::Dashed,
                4,
            ));
        } else {
            series.push(Series::new(
                "table top",
                &[0.2, 2.94],
                &[0.775, 0.775],
                Style::Line,
                4,
            ));
        }
        Panel {
            title: title.into(),
            x_label: xl.into(),
            y_label: yl.into(),
            log_x: false,
            series,
        }
    };
    let panels = [
        view(0, 1, "top view", "x (m)", "y (m)", true),
        view(1, 2, "side view", "y (m)", "z (m)", false),
    ];
    plot::save_grid(
        path,
        &format!(
            "Fig. 8: interception round {trial}: {}{}",
            if log.outcome.intercepted {
                "intercepted"
            } else {
                "missed"
            },
            if log.outcome.returned {
                ", returned"
            } else {
                ""
            }
        ),
        &panels,
        1,
        2,
        (620, 620),
    )
}

/// Fig. 9: per-trial errors sorted in ascending order: the eq. (8) tracking error of the
/// round (the paper's Fig. 9) and the distance between planned point and ball at the hit.
fn fig9(path: &Path, rows: &[TrialRow]) -> Result<()> {
    let sorted = |f: &dyn Fn(&TrialRow) -> Option<f64>| {
        let mut v: Vec<f64> = rows.iter().filter_map(f).collect();
        v.sort_by(f64::total_cmp);
        v
    };
    let track = sorted(&|r| r.tracking_error_m);
    let dist = sorted(&|r| r.distance_m);
    let idx = |v: &[f64]| (1..=v.len()).map(|i| i as f64).collect::<Vec<f64>>();
    let panel = Panel {
        title: "sorted per trial".into(),
        x_label: "trial (sorted)".into(),
        y_label: "error (m)".into(),
        log_x: false,
        series: vec![
            Series::new(
                "eq. (8) tracking error of the round",
                &idx(&track),
                &track,
                Style::Points,
                0,
            ),
            Series::new(
                "planned point vs ball at the hit",
                &idx(&dist),
                &dist,
                Style::Points,
                1,
            ),
            Series::new(
                "paper's mean (0.07 m)",
                &[1.0, track.len().max(dist.len()).max(2) as f64],
                &[0.07, 0.07],
                Style::Dashed,
                5,
            ),
        ],
    };
    plot::save_grid(
        path,
        "Fig. 9: distance errors of the interceptions",
        &[panel],
        1,
        1,
        (1000, 520),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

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
