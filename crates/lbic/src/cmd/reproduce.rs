//! `lbic reproduce`: the whole paper on the simulator in one command — identify the plant,
//! generate the ILC labels, train the networks, evaluate FF / ILC / LBIC, play the
//! interception trials (deterministic runner) and a few rounds on the real-time runner —
//! then write `DIR/report.html` and `DIR/metrics.json`.
//!
//! Every stage writes its own folder with the files of its command (`DIR/sysid`,
//! `DIR/ilc`, `DIR/policy`, `DIR/evaluate`, `DIR/intercept`, `DIR/realtime`); finished
//! stages are recorded in `DIR/stages.json`, so a re-run resumes after the last finished
//! stage (and the ILC and interception stages resume inside themselves).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use lbic_core::fsio::write_atomic;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use crate::cmd::evaluate::EvaluateArgs;
use crate::cmd::ilc::IlcArgs;
use crate::cmd::intercept::{FeedforwardKind, InterceptArgs, LauncherKind};
use crate::cmd::sysid::{PlantKind, SysidArgs};
use crate::cmd::train::TrainArgs;
use crate::labels::ReferenceSource;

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
    /// Ignore finished stages in DIR and run everything again.
    #[arg(long)]
    pub fresh: bool,
}

/// The resolved options (a resume needs them equal).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Options {
    seed: u64,
    quick: bool,
    trials: u64,
    realtime_rounds: u64,
    #[serde(default)]
    source: ReferenceSource,
}

/// What `stages.json` records.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct StageLog {
    options: Option<Options>,
    /// (stage, wall seconds) of the finished stages, in order.
    done: Vec<(String, f64)>,
}

const STAGES: [&str; 6] = [
    "sysid",
    "ilc",
    "policy",
    "evaluate",
    "intercept",
    "realtime",
];

fn read_json(path: &Path) -> Result<Value> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

fn run_stage(name: &str, out: &Path, o: &Options) -> Result<()> {
    let dir = out.join(name);
    match name {
        "sysid" => crate::cmd::sysid::run(&SysidArgs {
            out: dir,
            plant: PlantKind::Sim,
            seed: o.seed,
            config: None,
            quick: o.quick,
        }),
        "ilc" => crate::cmd::ilc::run(&IlcArgs {
            out: dir,
            references: o.quick.then_some(6),
            iterations: o.quick.then_some(6),
            seed: o.seed,
            nominal: out.join("sysid").join("model.json").display().to_string(),
            plant: PlantKind::Sim,
            source: Some(o.source),
            config: None,
            data: None,
            jobs: 0,
        }),
        "policy" => policy_stage(out, o),
        "evaluate" => crate::cmd::evaluate::run(&EvaluateArgs {
            data: out.join("ilc"),
            policy: out.join("policy"),
            out: dir,
            plant: None,
            fig5_index: None,
        }),
        "intercept" | "realtime" => {
            let realtime = name == "realtime";
            let trials = if realtime {
                o.realtime_rounds
            } else {
                o.trials
            };
            crate::cmd::intercept::run(&InterceptArgs {
                realtime,
                ..intercept_args(out.join("policy"), trials, dir, o.seed)
            })
            .map(|_| ())
        }
        other => bail!("unknown stage {other}"),
    }
}

/// The options of an interception run of the CNN policy in `policy` (deterministic runner,
/// default launcher, simulated arm).
fn intercept_args(policy: PathBuf, trials: u64, out: PathBuf, seed: u64) -> InterceptArgs {
    InterceptArgs {
        policy: Some(policy),
        trials,
        out,
        seed,
        realtime: false,
        feedforward: FeedforwardKind::Cnn,
        launcher: LauncherKind::Fixed,
        plant: PlantKind::Sim,
        fig_trial: None,
        fresh: false,
        config: None,
        shm: None,
    }
}

/// Interception rounds per candidate in the policy stage's online validation.
const SELECTION_TRIALS: u64 = 60;

/// Files of a trained policy folder copied from the chosen candidate.
const POLICY_FILES: [&str; 5] = [
    "policy.safetensors",
    "policy.json",
    "selection.json",
    "history.csv",
    "losses.png",
];

/// The policy stage: train the CNN for each kernel height F (1, 3, 5, 7; --quick: 3) and
/// keep the one with the most successes (interceptions + returns; ties: the lower mean
/// eq. (8) tracking error) over `SELECTION_TRIALS` interception rounds of validation balls
/// (seed `derive_seed(seed, "policy-selection")`, never the balls of the intercept
/// stage), see [`choose_online`]. The paper picks F by the validation loss of the
/// labels; online, the reference is re-planned at 30 Hz and neither that loss nor the
/// rounds' mean tracking error ranks the candidates as the task does (seed 0, launcher
/// labels: F = 5 had the lowest validation MAE, F = 7 the lowest tracking error in the
/// rounds, 0.0155 m, but 48 returns of 60 against F = 1's 58 at 0.0166 m). Each
/// candidate is trained into `DIR/policy_candidates/F{k}` (its validation rounds in
/// `online_validation/`); the chosen one is copied to `DIR/policy` with
/// `online_selection.json` (every candidate's validation figures).
fn policy_stage(out: &Path, o: &Options) -> Result<()> {
    let dir = out.join("policy");
    let heights: Vec<usize> = if o.quick { vec![3] } else { vec![1, 3, 5, 7] };
    let train = |k: Vec<usize>, dest: PathBuf| {
        crate::cmd::train::run(&TrainArgs {
            data: out.join("ilc"),
            out: dest,
            seed: o.seed,
            kernel_heights: k,
            losses: vec!["l1".into()],
            learning_rates: vec![0.003],
            lr_decays: vec![0.98],
            epochs: if o.quick { 10 } else { 150 },
            patience: 20,
            batch_references: 1,
            synthetic: false,
        })
    };
    if heights.len() == 1 {
        return train(heights, dir);
    }
    let seed = lbic_core::derive_seed(o.seed, "policy-selection");
    let mut rows = Vec::new();
    for &k in &heights {
        let cand = out.join("policy_candidates").join(format!("F{k}"));
        train(vec![k], cand.clone())?;
        let m = crate::cmd::intercept::run(&InterceptArgs {
            fresh: true,
            ..intercept_args(
                cand.clone(),
                SELECTION_TRIALS,
                cand.join("online_validation"),
                seed,
            )
        })
        .with_context(|| format!("online validation of the F = {k} policy"))?;
        eprintln!(
            "F = {k}: online validation over {} rounds: tracking error {:.4} m, intercepted {}, returned {}",
            m.trials,
            m.mean_tracking_error_m.unwrap_or(f64::NAN),
            m.intercepted,
            m.returned
        );
        rows.push((k, cand, m));
    }
    let scores: Vec<(u64, Option<f64>)> = rows
        .iter()
        .map(|r| (r.2.intercepted + r.2.returned, r.2.mean_tracking_error_m))
        .collect();
    let best = choose_online(&scores)
        .and_then(|i| rows.get(i))
        .context("no policy candidate has a finite online tracking error")?;
    std::fs::create_dir_all(&dir)?;
    for f in POLICY_FILES {
        let src = best.1.join(f);
        if src.is_file() {
            write_atomic(&dir.join(f), &std::fs::read(&src)?)?;
        }
    }
    let summary = json!({
        "chosen_kernel_height": best.0,
        "criterion": "most interceptions + returns over the validation rounds; ties: lowest mean eq. (8) tracking error",
        "trials_per_candidate": SELECTION_TRIALS,
        "seed": seed,
        "candidates": rows.iter().map(|(k, _, m)| json!({
            "kernel_height": k,
            "mean_tracking_error_m": m.mean_tracking_error_m,
            "intercepted": m.intercepted,
            "returned": m.returned,
            "trials": m.trials,
        })).collect::<Vec<_>>(),
    });
    write_atomic(
        &dir.join("online_selection.json"),
        serde_json::to_string_pretty(&summary)?.as_bytes(),
    )?;
    eprintln!("chose F = {} by online validation", best.0);
    Ok(())
}

/// The index of the best candidate by `(successes, mean tracking error)`: the most
/// successes, then the lowest finite error; candidates without a finite error are never
/// chosen. `None` when none has one.
fn choose_online(scores: &[(u64, Option<f64>)]) -> Option<usize> {
    scores
        .iter()
        .enumerate()
        .filter_map(|(i, (n, e))| e.filter(|e| e.is_finite()).map(|e| (i, *n, e)))
        .min_by(|a, b| b.1.cmp(&a.1).then(a.2.total_cmp(&b.2)))
        .map(|(i, _, _)| i)
}

/// Runs `lbic reproduce`.
pub fn run(args: &ReproduceArgs) -> Result<()> {
    let o = Options {
        seed: args.seed,
        quick: args.quick,
        trials: args.trials.unwrap_or(if args.quick { 5 } else { 107 }),
        realtime_rounds: args
            .realtime_rounds
            .unwrap_or(if args.quick { 1 } else { 5 }),
        source: args.source,
    };
    if o.trials == 0 {
        bail!("--trials must be at least 1");
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let stages_path = args.out.join("stages.json");
    let mut log = match std::fs::read_to_string(&stages_path) {
        Ok(t) if !args.fresh => serde_json::from_str::<StageLog>(&t).with_context(|| {
            format!(
                "{} is corrupted; pass --fresh to start again",
                stages_path.display()
            )
        })?,
        _ => StageLog::default(),
    };
    if log.options.as_ref().is_some_and(|old| old != &o) {
        bail!(
            "{} holds a run with other options ({:?}); pass --fresh or choose another --out",
            args.out.display(),
            log.options
        );
    }
    if args.fresh {
        // The stages resume inside themselves; start them from scratch.
        for s in STAGES {
            let d = args.out.join(s);
            if d.exists() {
                std::fs::remove_dir_all(&d).with_context(|| format!("removing {}", d.display()))?;
            }
        }
    }
    log.options = Some(o.clone());
    for (k, name) in STAGES.iter().enumerate() {
        if log.done.iter().any(|(s, _)| s == name) {
            crate::emit(&format!("[{}/6] {name}: done earlier", k + 1))?;
            continue;
        }
        if *name == "realtime" && o.realtime_rounds == 0 {
            continue;
        }
        crate::emit(&format!("[{}/6] {name} ...", k + 1))?;
        let t0 = std::time::Instant::now();
        run_stage(name, &args.out, &o).with_context(|| format!("stage {name}"))?;
        log.done
            .push((name.to_string(), t0.elapsed().as_secs_f64()));
        write_atomic(&stages_path, serde_json::to_string_pretty(&log)?.as_bytes())?;
    }
    let metrics = collect_metrics(&args.out, &o, &log)?;
    write_atomic(
        &args.out.join("metrics.json"),
        serde_json::to_string_pretty(&metrics)?.as_bytes(),
    )?;
    let html = report_html(&args.out, &metrics)?;
    write_atomic(&args.out.join("report.html"), html.as_bytes())?;
    let g = |p: &str| metrics.pointer(p).cloned().unwrap_or(Value::Null);
    crate::emit(&format!(
        "reproduce: intercepted {} / {}, returned {} / {} ({} playable balls: intercepted {}, returned {}), mean distance {} m, mean tracking error {} m; LBIC {} / {} m (train / validation); robot time {:.2} h; wrote {}/{{report.html,metrics.json}}",
        g("/intercept/intercepted"),
        g("/intercept/trials"),
        g("/intercept/returned"),
        g("/intercept/trials"),
        g("/intercept/playable"),
        g("/intercept/intercepted_playable"),
        g("/intercept/returned_playable"),
        fmt_num(&g("/intercept/mean_distance_m"), 4),
        fmt_num(&g("/intercept/mean_tracking_error_m"), 4),
        fmt_num(&g("/evaluate/lbic_train_m"), 4),
        fmt_num(&g("/evaluate/lbic_validation_m"), 4),
        g("/robot_time/total_h").as_f64().unwrap_or(f64::NAN),
        args.out.display()
    ))
}

fn fmt_num(v: &Value, digits: usize) -> String {
    v.as_f64()
        .map_or_else(|| "-".to_string(), |x| format!("{x:.digits$}"))
}

/// Gathers every stage's metrics, the robot time and the stage times.
fn collect_metrics(out: &Path, o: &Options, log: &StageLog) -> Result<Value> {
    let sysid = read_json(&out.join("sysid/report.json"))?;
    let ilc = read_json(&out.join("ilc/metrics.json"))?;
    let mut selection = read_json(&out.join("policy/selection.json")).unwrap_or(Value::Null);
    if let (Some(obj), Ok(online)) = (
        selection.as_object_mut(),
        read_json(&out.join("policy/online_selection.json")),
    ) {
        obj.insert("online_selection".into(), online);
    }
    let evaluate = read_json(&out.join("evaluate/metrics.json"))?;
    let intercept = read_json(&out.join("intercept/metrics.json"))?;
    let realtime = read_json(&out.join("realtime/metrics.json")).ok();
    let sysid_s = sysid["robot_time_s"].as_f64().unwrap_or(0.0);
    let ilc_s = ilc["robot_time_s"].as_f64().unwrap_or(0.0);
    let mut evaluate_summary = evaluate.clone();
    if let Some(obj) = evaluate_summary.as_object_mut() {
        obj.remove("per_reference");
    }
    let mut intercept_summary = intercept.clone();
    if let Some(obj) = intercept_summary.as_object_mut() {
        obj.remove("config");
    }
    let stage_times: serde_json::Map<String, Value> = log
        .done
        .iter()
        .map(|(s, t)| (s.clone(), json!(t)))
        .collect();
    Ok(json!({
        "options": o,
        "sysid": {
            "deviation_from_set_a": sysid["deviation_from_set_a"],
            "robot_time_s": sysid_s,
        },
        "ilc": {
            "ilc_error_first_m": ilc["ilc_error_first_m"],
            "ilc_error_final_m": ilc["ilc_error_final_m"],
            "ilc_error_final_train_m": ilc["ilc_error_final_train_m"],
            "ilc_error_final_validation_m": ilc["ilc_error_final_validation_m"],
            "ilc_error_final_max_m": ilc["ilc_error_final_max_m"],
            "ilc_error_per_iteration_m": ilc["ilc_error_per_iteration_m"],
            "references": ilc["references"],
            "iterations": ilc["iterations"],
            "outcomes_converged_limit_diverged": ilc["outcomes"],
            "robot_time_s": ilc_s,
        },
        "policy": selection,
        "evaluate": evaluate_summary,
        "intercept": intercept_summary,
        "realtime": realtime.as_ref().map(|r| json!({
            "trials": r["trials"],
            "intercepted": r["intercepted"],
            "returned": r["returned"],
            "per_component": r["summary"]["realtime"],
        })),
        "robot_time": {
            "sysid_h": sysid_s / 3600.0,
            "ilc_h": ilc_s / 3600.0,
            "total_h": (sysid_s + ilc_s) / 3600.0,
            "paper_total_h": "1.5-2",
            "feedback_rl_baseline_h": 14.0,
            "definition": "as the paper's Fig. 10: system identification plus the ILC trials, in hours of robot (simulated) time",
        },
        "stage_wall_s": stage_times,
    }))
}

/// Standard base64 (RFC 4648, with padding) for embedding PNGs in the report.
fn base64(bytes: &[u8]) -> String {
    const T: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let n = (u32::from(c[0]) << 16)
            | (u32::from(*c.get(1).unwrap_or(&0)) << 8)
            | u32::from(*c.get(2).unwrap_or(&0));
        s.push(T[(n >> 18) as usize & 63] as char);
        s.push(T[(n >> 12) as usize & 63] as char);
        s.push(if c.len() > 1 {
            T[(n >> 6) as usize & 63] as char
        } else {
            '='
        });
        s.push(if c.len() > 2 {
            T[n as usize & 63] as char
        } else {
            '='
        });
    }
    s
}

fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// The figures of the report: (caption, path under DIR).
fn figures(out: &Path) -> Vec<(String, PathBuf)> {
    let mut v = vec![
        (
            "Identified FRF of the simulated arm vs set A (sysid)".to_string(),
            out.join("sysid/frf.png"),
        ),
        (
            "Fig. 3: ILC on one reference".into(),
            first_match(&out.join("ilc"), "fig3_ref_"),
        ),
        (
            "ILC error per iteration".into(),
            out.join("ilc/error_per_iteration.png"),
        ),
        ("CNN training losses".into(), out.join("policy/losses.png")),
        (
            "Fig. 4: ILC vs feedforward only vs LBIC".into(),
            out.join("evaluate/fig4_errors.png"),
        ),
        (
            "Fig. 5: one validation reference".into(),
            first_match(&out.join("evaluate"), "fig5_ref_"),
        ),
        (
            "Fig. 7: joint tracking in an interception round".into(),
            out.join("intercept/fig7_joint_tracking.png"),
        ),
        (
            "Fig. 8: an interception round in the world frame".into(),
            out.join("intercept/fig8_round.png"),
        ),
        (
            "Fig. 9: distance errors of the interceptions".into(),
            out.join("intercept/fig9_distance_errors.png"),
        ),
    ];
    v.retain(|(_, p)| p.is_file());
    v
}

fn first_match(dir: &Path, prefix: &str) -> PathBuf {
    let mut names: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    p.file_name()
                        .and_then(|n| n.to_str())
                        .is_some_and(|n| n.starts_with(prefix) && n.ends_with(".png"))
                })
                .collect()
        })
        .unwrap_or_default();
    names.sort();
    names.into_iter().next().unwrap_or_default()
}

/// The self-contained HTML report.
fn report_html(out: &Path, m: &Value) -> Result<String> {
    let g = |p: &str| m.pointer(p).cloned().unwrap_or(Value::Null);
    let n = |p: &str, d: usize| fmt_num(&g(p), d);
    let mut dev = String::new();
    if let Some(arr) = g("/sysid/deviation_from_set_a").as_array() {
        for d in arr {
            dev.push_str(&format!(
                "DoF{} {:.2} dB / {:.1}&deg;; ",
                d["dof"],
                d["max_gain_dev_db"].as_f64().unwrap_or(f64::NAN),
                d["max_phase_dev_deg"].as_f64().unwrap_or(f64::NAN)
            ));
        }
    }
    let rows: Vec<(String, String, String)> = vec![
        (
            "Identified model vs set A, 0.2-4 Hz (max gain / phase deviation)".into(),
            dev,
            "(set A is the real robot's model; goal within 3 dB / 30&deg;)".into(),
        ),
        (
            "ILC: mean eq. (8) error, first &rarr; last trial".into(),
            format!(
                "{} &rarr; {} m (train {} / validation {}; {} references x {} trials; {})",
                n("/ilc/ilc_error_first_m", 4),
                n("/ilc/ilc_error_final_m", 4),
                n("/ilc/ilc_error_final_train_m", 4),
                n("/ilc/ilc_error_final_validation_m", 4),
                g("/ilc/references"),
                g("/ilc/iterations"),
                match g("/options/source").as_str() {
                    Some("recorded") => "references to the recorded interceptions (the paper's)",
                    Some("launcher") => "one plan each to balls of the simulated launcher",
                    _ =>
                        "the online loop's re-planned references for balls of the simulated launcher",
                }
            ),
            "near-perfect tracking after 30 iterations (20 enough)".into(),
        ),
        (
            "ILC u* replayed (train / validation)".into(),
            format!(
                "{} / {} m",
                n("/evaluate/ilc_train_m", 4),
                n("/evaluate/ilc_validation_m", 4)
            ),
            "&mdash;".into(),
        ),
        (
            "CNN feedforward only (train / validation)".into(),
            format!(
                "{} / {} m",
                n("/evaluate/ff_train_m", 4),
                n("/evaluate/ff_validation_m", 4)
            ),
            "much worse than ILC; no train / validation gap".into(),
        ),
        (
            "LBIC: CNN feedforward + PID (train / validation)".into(),
            format!(
                "{} / {} m",
                n("/evaluate/lbic_train_m", 4),
                n("/evaluate/lbic_validation_m", 4)
            ),
            "under 0.02 m, train and validation alike".into(),
        ),
        (
            "CNN kernel height F".into(),
            {
                let mut t = format!("F = {}", g("/policy/summary/chosen/kernel_height"));
                if let Some(c) = g("/policy/online_selection/candidates").as_array() {
                    t = format!(
                        "F = {} by online validation (interceptions + returns and eq. (8) error in {} rounds of validation balls: {})",
                        g("/policy/online_selection/chosen_kernel_height"),
                        g("/policy/online_selection/trials_per_candidate"),
                        c.iter()
                            .map(|r| format!(
                                "F = {}: {} + {}, {} m",
                                r["kernel_height"],
                                r["intercepted"],
                                r["returned"],
                                fmt_num(&r["mean_tracking_error_m"], 4)
                            ))
                            .collect::<Vec<_>>()
                            .join(", ")
                    );
                }
                t
            },
            "chosen by the validation loss".into(),
        ),
        (
            "Interceptions".into(),
            format!(
                "{} / {} ({} / {} of the balls that bounce on the robot's half)",
                g("/intercept/intercepted"),
                g("/intercept/trials"),
                g("/intercept/intercepted_playable"),
                g("/intercept/playable")
            ),
            "60 / 60".into(),
        ),
        (
            "Returns onto the opponent's half".into(),
            format!(
                "{} / {} ({} / {} of the balls that bounce on the robot's half)",
                g("/intercept/returned"),
                g("/intercept/trials"),
                g("/intercept/returned_playable"),
                g("/intercept/playable")
            ),
            "107 / 107 (feedback-policy RL: 96 %)".into(),
        ),
        (
            "Mean eq. (8) tracking error in the interception rounds (Fig. 9)".into(),
            format!("{} m", n("/intercept/mean_tracking_error_m", 4)),
            "about 0.07 m".into(),
        ),
        (
            "Planned interception point vs ball at the hit".into(),
            format!("{} m", n("/intercept/mean_distance_m", 4)),
            "&mdash;".into(),
        ),
        (
            "Robot time: system identification + ILC (Fig. 10)".into(),
            format!(
                "{} h + {} h = {} h",
                n("/robot_time/sysid_h", 2),
                n("/robot_time/ilc_h", 2),
                n("/robot_time/total_h", 2)
            ),
            "1.5-2 h (feedback-policy RL: about 14 h)".into(),
        ),
    ];
    let mut html = String::from(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>lbic reproduce</title>\n<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}table{border-collapse:collapse;width:100%}td,th{border:1px solid #ccc;padding:.4em;text-align:left;vertical-align:top}th{background:#f3f3f3}img{max-width:100%;border:1px solid #ddd}pre{background:#f7f7f7;padding:1em;overflow-x:auto;font-size:85%}figure{margin:1.5em 0}</style></head><body>\n",
    );
    html.push_str("<h1>lbic reproduce</h1>\n<p>Ma, B&uuml;chler, Sch&ouml;lkopf and Muehlebach (2023), <i>Reinforcement learning with model-based feedforward inputs for robotic table tennis</i>, reproduced on the simulated PAM arm.");
    if g("/options/quick").as_bool() == Some(true) {
        html.push_str(" <b>Quick run: small counts, not the paper's experiment.</b>");
    }
    html.push_str("</p>\n<h2>Our numbers beside the paper's</h2>\n<table><tr><th>quantity</th><th>this run</th><th>paper</th></tr>\n");
    for (a, b, c) in &rows {
        html.push_str(&format!("<tr><td>{a}</td><td>{b}</td><td>{c}</td></tr>\n"));
    }
    html.push_str("</table>\n<h2>Stage times (wall clock)</h2>\n<table><tr><th>stage</th><th>seconds</th></tr>\n");
    if let Some(obj) = g("/stage_wall_s").as_object() {
        for (k, v) in obj {
            html.push_str(&format!(
                "<tr><td>{}</td><td>{:.1}</td></tr>\n",
                escape(k),
                v.as_f64().unwrap_or(f64::NAN)
            ));
        }
    }
    html.push_str("</table>\n");
    if let Some(rt) = g("/realtime/per_component").as_array() {
        html.push_str("<h2>Real-time runner</h2>\n<table><tr><th>component</th><th>rate</th><th>mean jitter</th><th>p99 jitter</th><th>max jitter</th><th>deadline misses / ticks</th></tr>\n");
        for t in rt {
            html.push_str(&format!(
                "<tr><td>{}</td><td>{} Hz</td><td>{:.0} &micro;s</td><td>{:.0} &micro;s</td><td>{:.0} &micro;s</td><td>{} / {}</td></tr>\n",
                escape(t["task"].as_str().unwrap_or("")),
                t["rate_hz"],
                t["mean_jitter_us"].as_f64().unwrap_or(f64::NAN),
                t["p99_jitter_us"].as_f64().unwrap_or(f64::NAN),
                t["max_jitter_us"].as_f64().unwrap_or(f64::NAN),
                t["deadline_misses"],
                t["ticks"]
            ));
        }
        html.push_str("</table>\n");
    }
    html.push_str("<h2>Figures</h2>\n");
    for (caption, path) in figures(out) {
        let bytes = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
        html.push_str(&format!(
            "<figure><img alt=\"{c}\" src=\"data:image/png;base64,{}\"><figcaption>{c}</figcaption></figure>\n",
            base64(&bytes),
            c = escape(&caption)
        ));
    }
    html.push_str("<h2>Resolved configuration and seed</h2>\n<pre>");
    html.push_str(&escape(&serde_json::to_string_pretty(&g("/options"))?));
    for stage in ["sysid", "ilc", "intercept"] {
        if let Ok(text) = std::fs::read_to_string(out.join(stage).join("config.json")) {
            html.push_str(&format!("\n\n{stage}/config.json:\n{}", escape(&text)));
        }
    }
    html.push_str(
        "</pre>\n<p>All metrics: <code>metrics.json</code> beside this file.</p>\n</body></html>\n",
    );
    Ok(html)
}

#[cfg(test)]
mod tests {
    use super::{base64, choose_online};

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

    #[test]
    fn base64_matches_rfc_4648_vectors() {
        for (plain, enc) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(plain.as_bytes()), enc);
        }
    }
}
