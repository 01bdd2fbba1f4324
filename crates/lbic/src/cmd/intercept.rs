//! `lbic intercept`: consecutive launcher balls played through the online loop (the
//! library's `lbic_experiments::intercept`), with the paper's Fig. 7, 8 and 9.

use std::path::{Path, PathBuf};

use anyhow::Result;
use clap::Args;
use lbic_arm::ArmGeometry;
use lbic_core::time::ns_to_s;
use lbic_experiments::PlantKind;
use lbic_experiments::intercept::{
    FeedforwardKind, InterceptOptions, InterceptOutcome, LauncherKind, TrialRow, run_intercept,
};
use lbic_runtime::{RoundConfig, RoundLog};

use crate::plot::{self, Panel, Series, Style};
use crate::progress::Bars;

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
// Negative numbers are values ("--t-hit -1" gets the range error, not "unexpected argument").
#[command(allow_negative_numbers = true)]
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
    /// Launcher: `fixed` (the scene's launcher, one setting with the recorded launchers'
    /// shot-to-shot spread; interception points over q0 of about -20..+40 deg, nearly all
    /// within reach), `spread` (also re-aimed between shots: a wider area, some balls out of
    /// reach), or a setting of the AIMY launcher calibrated from its recorded balls, with its
    /// spin, drag and the physical spin bounce (docs/ball-spin.md): `no-spin`,
    /// `no-spin-1200`, `backspin`, `topspin`.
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
    /// controller, max_duration_s; missing ones take the defaults), e.g.
    /// `[planning.plan]\nv_hit_mps = 4.0` or `[controller.pid]...`. The world (arm, racket
    /// and its held roll, table, flight model, launcher) is --scene.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The scene as TOML (sections arm, table, flight, launcher; missing ones take the
    /// defaults), e.g. `[arm]\nracket_roll_rad = 0.05`; see docs/scene.md. Written to
    /// DIR/scene.toml. --launcher spread replaces its launcher.
    #[arg(long, value_name = "FILE")]
    pub scene: Option<PathBuf>,
    /// Run the loop's latest-value slots in the shared-memory file /dev/shm/NAME (NAME a
    /// plain name of letters, digits, `.`, `_`, `-`; re-created for every trial), so that
    /// another process can watch or feed the loop: it opens the file with
    /// `ShmRegion::open_named(&name, &ShmLayout::loop_layout())` (lbic-runtime). The file is
    /// removed at the end of the run unless --shm-keep; a file there that is not an lbic
    /// region is never replaced.
    #[arg(long)]
    pub shm: Option<lbic_runtime::ShmName>,
    /// Keep the shared-memory file of the last trial after the run.
    #[arg(long, requires = "shm")]
    pub shm_keep: bool,
    #[command(flatten)]
    pub robot: super::robot::RobotArgs,
    /// With --robot: the tennicam ball vision, a ZeroMQ PUB endpoint (the lab's:
    /// tcp://rodau:7660; an emulator: `lbic emulate lab`). Each trial then brings the
    /// arm to rest, waits for a new ball from the launcher (up to 60 s) and plays it on
    /// the wall clock; interception and landing are judged from the vision. Writes
    /// DIR/vision.json (frames, repeats, latency).
    #[arg(long, value_name = "tcp://HOST:PORT", requires = "robot")]
    pub vision: Option<String>,
}

impl InterceptArgs {
    /// The library's options.
    pub fn options(&self) -> Result<InterceptOptions> {
        let round = match &self.config {
            Some(p) => lbic_experiments::files::read_toml::<RoundConfig>(p, "loop config")?,
            None => RoundConfig::default(),
        };
        Ok(InterceptOptions {
            policy: self.policy.clone(),
            trials: self.trials,
            out: self.out.clone(),
            seed: self.seed,
            realtime: self.realtime,
            feedforward: self.feedforward,
            launcher: self.launcher,
            plant: self.plant,
            fig_trial: self.fig_trial,
            fresh: self.fresh,
            round,
            scene: super::scene_arg(self.scene.as_deref())?,
            shm: self.shm.clone(),
            shm_keep: self.shm_keep,
            robot: self.robot.spec(self.vision.as_deref())?,
        })
    }
}

/// Fig. 9 of every trial, Fig. 7 and Fig. 8 of the round kept.
pub fn figures(out: &Path, r: &InterceptOutcome) -> Result<()> {
    let scene = &r.config.scene;
    let geom = scene.arm.geometry;
    let rest = scene.arm.rest_q_rad;
    fig9(&out.join("fig9_distance_errors.png"), &r.rows)?;
    if let Some((k, log)) = &r.fig_log {
        fig7(&out.join("fig7_joint_tracking.png"), *k, log, &rest)?;
        fig8(&out.join("fig8_round.png"), *k, log, &geom, &rest, scene)?;
    }
    Ok(())
}

/// Runs `lbic intercept`.
pub fn run(args: &InterceptArgs) -> Result<()> {
    let opts = args.options()?;
    let r = super::robot::finish(
        opts.robot.as_ref(),
        &args.out,
        run_intercept(&opts, &Bars::new()),
    )?;
    super::under_lock(&args.out, || figures(&args.out, &r))?;
    let metrics = &r.metrics;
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
    Ok(())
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
    scene: &lbic_experiments::Scene,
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
        let tg = &scene.table;
        let (x0, x1) = (
            tg.center_xy_m[0] - 0.5 * tg.width_m,
            tg.center_xy_m[0] + 0.5 * tg.width_m,
        );
        let (y0, y1) = (
            tg.center_xy_m[1] - 0.5 * tg.length_m,
            tg.center_xy_m[1] + 0.5 * tg.length_m,
        );
        let net_y = tg.center_xy_m[1];
        if table {
            // the scene's table outline and the net line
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
                &[net_y, net_y],
                Style::Dashed,
                4,
            ));
        } else {
            series.push(Series::new(
                "table top",
                &[y0, y1],
                &[tg.top_z_m, tg.top_z_m],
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
