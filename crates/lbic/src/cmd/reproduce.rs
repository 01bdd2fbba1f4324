//! `lbic reproduce`: the whole paper on the simulator in one command (the library's
//! `lbic_experiments::reproduce`), every stage's figures drawn as it finishes.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use lbic_experiments::labels::ReferenceSource;
use lbic_experiments::reproduce::report::fmt_num;
use lbic_experiments::reproduce::{ReproduceOptions, run_reproduce};

use crate::progress::Bars;

/// Run the whole method on the simulator and write a report with the paper's figures.
///
/// Stages (each in its own sub-folder, with the outputs of the stage command):
/// 1. `sysid`: multisine identification of the simulated arm (the nominal model);
/// 2. `ilc`: 43 references (30 train, 13 validation), by default the stitched references
///    of the online loop for balls of the simulated launcher (`--source recorded`: the
///    authors' recorded interceptions), 30 ILC trials each, with the identified model as
///    the nominal model;
/// 3. `policy`: train the three CNNs for each kernel height (1, 3, 5, 7) and keep the one
///    that plays best (most interceptions + returns) in 60 rounds of validation balls;
/// 4. `evaluate`: ILC, feedforward only and LBIC on every reference (Fig. 4, 5);
/// 5. `intercept`: 107 consecutive launcher balls through the online loop with the CNN
///    feedforward (Fig. 7, 8, 9);
/// 6. `realtime`: rounds on the real-time runner (thread per component), jitter and misses.
///
/// Then DIR/metrics.json (every stage's metrics, robot time as in the paper's Fig. 10,
/// stage times) and DIR/report.html (self-contained: figures, our numbers beside the
/// paper's, the resolved configuration). --quick shrinks every count (a smoke run of a few
/// minutes; its numbers are not the paper's). A re-run with the same options resumes.
#[derive(Debug, Args)]
// Negative numbers are values ("--t-hit -1" gets the range error, not "unexpected argument").
#[command(allow_negative_numbers = true)]
pub struct ReproduceArgs {
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Master seed of every stage.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Small counts everywhere (3x3 sysid, 6 references x 6 trials, F = 3 for 10 epochs,
    /// 5 interception trials, 1 real-time round): minutes, for smoke tests and CI.
    #[arg(long)]
    pub quick: bool,
    /// Interception trials (default 107, the paper's consecutive returns; --quick: 5).
    #[arg(long)]
    pub trials: Option<u64>,
    /// Rounds on the real-time runner (default 5; --quick: 1; 0 skips the stage).
    #[arg(long)]
    pub realtime_rounds: Option<u64>,
    /// Where the 43 ILC references come from: `online` (default: balls of the simulated
    /// launcher through the loop's prediction and 30 Hz re-planning, so that the policy
    /// learns the stitched references it will track; the paper likewise drew its
    /// references from the balls of its own launcher), `launcher` (the same balls, one
    /// plan each to the true interception) or `recorded` (the authors' 43 recorded
    /// interceptions, for the paper's offline figures on the paper's references).
    #[arg(long, value_enum, default_value = "online")]
    pub source: ReferenceSource,
    /// Robot-time protocol: `paper` (default: 10 multisine realisations of 12 periods per
    /// DoF, 1.33 h; 30 ILC trials per reference) or `short` (2 kept periods and 5 to 10
    /// realisations chosen from the measured FRF variance; each reference's ILC stopped,
    /// after 10 trials, when 3 trials gained less than 5 %, its best trial kept) or `warm`
    /// (`short`'s identification; the references learnt in rounds, training references
    /// first, each new one's first ILC trial the feedforward of a CNN trained on the
    /// training references learnt so far, stopped on a plateau after 5 trials; the curve
    /// of robot time against that network's error in DIR/ilc/warm_start.csv).
    #[arg(long, value_enum, default_value = "paper")]
    pub protocol: lbic_experiments::reproduce::Protocol,
    /// Ignore finished stages in DIR and run everything again.
    #[arg(long)]
    pub fresh: bool,
    /// The feedback-policy RL baseline's episode log (the CSV of
    /// `python/baselines/ppo_hysr.py`: PPO on the lab's task `lbic/HysrOneBall-v0`). Adds
    /// Fig. 10 (success against robot hours, LBIC and PPO) to DIR/fig10.png, DIR/fig10.json,
    /// metrics.json (`rl_baseline`) and the report. On a finished DIR no stage runs again.
    #[arg(long, value_name = "FILE")]
    pub rl_baseline: Option<PathBuf>,
    /// Episodes in the baseline's rolling hit and return rates.
    #[arg(long, default_value_t = lbic_experiments::baseline::DEFAULT_WINDOW, value_parser = clap::value_parser!(usize))]
    pub rl_window: usize,
    /// The scene as TOML (arm, racket, table and net, flight model, launcher; missing
    /// fields take the defaults; docs/scene.md) of the labels, the policy's online
    /// validation and the interception trials. Written to DIR/scene.toml.
    #[arg(long, value_name = "FILE")]
    pub scene: Option<PathBuf>,
}

/// Runs `lbic reproduce`.
pub fn run(args: &ReproduceArgs) -> Result<()> {
    let opts = ReproduceOptions {
        out: args.out.clone(),
        seed: args.seed,
        quick: args.quick,
        trials: args.trials,
        realtime_rounds: args.realtime_rounds,
        source: args.source,
        protocol: args.protocol,
        fresh: args.fresh,
        rl_baseline: args.rl_baseline.clone(),
        rl_window: args.rl_window,
        scene: super::scene_arg(args.scene.as_deref())?,
    };
    let r = run_reproduce(&opts, &Bars::new())?;
    let m = &r.metrics;
    if let Some(b) = &m.rl_baseline {
        crate::emit(&format!("fig10: {}", serde_json::to_value(&b.fig10)?))?;
    }
    let ic = &m.intercept;
    crate::emit(&format!(
        "reproduce: intercepted {} / {}, returned {} / {} ({} playable balls: intercepted {}, returned {}), mean distance {} m, mean tracking error {} m; LBIC {} / {} m (train / validation); robot time {:.2} h; wrote {}/{{report.html,metrics.json}}",
        ic.intercepted,
        ic.trials,
        ic.returned,
        ic.trials,
        ic.playable,
        ic.intercepted_playable,
        ic.returned_playable,
        fmt_num(ic.mean_distance_m, 4),
        fmt_num(ic.mean_tracking_error_m, 4),
        fmt_num(m.evaluate.lbic_train_m, 4),
        fmt_num(m.evaluate.lbic_validation_m, 4),
        m.robot_time.total_h,
        args.out.display()
    ))
}

/// Fig. 10 into `dir/fig10.png`: per success measure (racket contact; return onto the
/// opponent's half) LBIC's step (nothing until its robot time, then its rate) and PPO's
/// rolling rate against robot hours, with LBIC's rate as a dashed level.
pub fn fig10_figure(
    dir: &std::path::Path,
    fig: &lbic_experiments::baseline::Fig10,
    ppo: &lbic_experiments::baseline::PpoLog,
) -> Result<()> {
    use crate::plot::{Panel, Series, Style, save_grid};
    use lbic_experiments::baseline::rolling_rate;
    let h_end = ppo
        .robot_hours
        .last()
        .copied()
        .unwrap_or(0.0)
        .max(1.5 * fig.lbic.robot_hours)
        .max(1.0);
    let panel = |title: &str, success: &[bool], lbic_rate: f64| {
        let rate = rolling_rate(success, fig.window);
        // At most ~2000 points: every k-th episode.
        let step = (rate.len() / 2000).max(1);
        let (xs, ys): (Vec<f64>, Vec<f64>) = ppo
            .robot_hours
            .iter()
            .zip(&rate)
            .step_by(step)
            .map(|(h, r)| (*h, *r))
            .unzip();
        let l = fig.lbic.robot_hours;
        Panel {
            title: title.to_string(),
            x_label: "robot time, h".into(),
            y_label: "success rate".into(),
            log_x: false,
            series: vec![
                Series::new(
                    &format!("LBIC (sysid + ILC {l:.2} h, then {lbic_rate:.2})"),
                    &[0.0, l, l, h_end],
                    &[0.0, 0.0, lbic_rate, lbic_rate],
                    Style::Line,
                    0,
                ),
                Series::new(
                    &format!("PPO, rolling {} episodes", fig.window),
                    &xs,
                    &ys,
                    Style::Line,
                    1,
                ),
                // Rate 1, also fixing the axis at [0, 1].
                Series::new("", &[0.0, h_end], &[1.0, 1.0], Style::Dashed, 5),
            ],
        }
    };
    save_grid(
        &dir.join("fig10.png"),
        &format!(
            "Fig. 10 on the simulator: LBIC vs feedback-policy RL (PPO: {} episodes, {} steps)",
            fig.ppo_episodes, fig.ppo_env_steps
        ),
        &[
            panel("hit rate (racket contact)", &ppo.hit, fig.lbic.hit_rate),
            panel(
                "return rate (landed on the opponent's half)",
                &ppo.returned,
                fig.lbic.return_rate,
            ),
        ],
        1,
        2,
        (620, 420),
    )
}
