//! `lbic ilc`: the labelled data set of the paper's Sect. 3.2 — references from
//! `p_ydes`, ILC with the Kalman filter on each, the data set, metrics and Fig. 3 plots.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use anyhow::{Context, Result, bail};
use clap::Args;
use indicatif::{MultiProgress, ProgressBar};
use lbic_control::sysid::SysidConfig;
use lbic_control::{Ilc, IlcConfig, ModelSet, TransferFunction, presets};
use lbic_core::fsio::write_atomic;
use serde::Serialize;

use crate::cmd::sysid::{PlantKind, make_plant};
use crate::labels::references::{LabelReference, ReferenceOrigin, references_for};
use crate::labels::store::{self, HISTORY_HEADER, SERIES_HEADER};
use crate::labels::{self, LabelConfig, LabelEvent, Metrics, ReferenceSource};
use crate::plot::{self, Panel, Series, Style};
use crate::progress;

/// Generate the labelled data set with ILC (references, learned inputs, metrics, plots).
///
/// Draws N references from p_ydes (the recorded
/// interceptions of `pamy1_interceptions.csv` when found, else a built-in distribution;
/// with `--source launcher`, balls of the simulated launcher hit where the online planner
/// hits them; with `--source online`, the stitched references the online loop makes for
/// such balls),
/// learns each one's feedforward input with ILC (Kalman filter on the repeatable
/// disturbance, Table 1 variances, open loop, DoF3 held by its PID) on the plant, and
/// writes DIR/refs/ref_NNN{.csv,_history.csv,.json}, DIR/model.json (the nominal model),
/// DIR/metrics.json, DIR/manifest.json, DIR/config.json and PNG plots (Fig. 3).
/// Rerunning with the same options resumes: finished references are kept.
#[derive(Debug, Args)]
pub struct IlcArgs {
    /// Output folder (created if missing; a rerun resumes).
    #[arg(long)]
    pub out: PathBuf,
    /// Number of references (default 43: 30 train, 13 validation).
    #[arg(long)]
    pub references: Option<usize>,
    /// ILC iterations (trials) per reference (default 30).
    #[arg(long)]
    pub iterations: Option<usize>,
    /// Master seed: references, plants and identification derive from it.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Nominal model: `sysid` (identify the plant first, as the paper did), `setA`,
    /// `setB`, or the path of a `model.json` written by `lbic sysid`.
    #[arg(long, default_value = "sysid")]
    pub nominal: String,
    /// Plant to learn on.
    #[arg(long, value_enum, default_value = "sim")]
    pub plant: PlantKind,
    /// Where the references come from: `recorded` (the authors' 43 samples, the paper),
    /// `launcher` (balls of the simulated launcher, one plan each to where `lbic intercept`
    /// hits them) or `online` (the same kind of balls through the loop's prediction and
    /// 30 Hz re-planning: the stitched references `lbic intercept` tracks). Default:
    /// `recorded`, or the config's `source`.
    #[arg(long, value_enum)]
    pub source: Option<ReferenceSource>,
    /// Label configuration as TOML (fields of `LabelConfig`: references, train_fraction,
    /// seed, ilc, plan, sampler, source, launcher_first_plan_s); options given on the
    /// command line override it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Folder with `pamy1_interceptions.csv` (default: ../shared/data, then the
    /// project's shared data folder).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Worker threads (0 = one per core).
    #[arg(long, default_value_t = 0)]
    pub jobs: usize,
}

/// What goes into the configuration hash (everything that changes the data).
#[derive(Debug, Serialize)]
struct HashInput<'a> {
    format: u32,
    labels: &'a LabelConfig,
    plant: PlantKind,
    nominal: String,
    sysid: Option<&'a SysidConfig>,
    references_from: &'a ReferenceOrigin,
}

/// The nominal-model choice, resolved.
enum Nominal {
    Sysid(SysidConfig),
    Fixed(ModelSet, String),
}

fn sysid_config(seed: u64) -> SysidConfig {
    // As `lbic sysid` does: keep the multisine inside both muscles' limits.
    let mut cfg = SysidConfig::default();
    let limits = lbic_arm::PressureLimits::default();
    for d in 0..lbic_core::NUM_DOFS {
        let (lo, hi) = limits.u_range(d);
        cfg.peak_u[d] = cfg.peak_u[d].min(0.9 * lo.abs().min(hi));
    }
    cfg.seed = lbic_core::derive_seed(seed, "sysid");
    cfg
}

fn resolve_nominal(spec: &str, seed: u64) -> Result<Nominal> {
    Ok(match spec {
        "sysid" => Nominal::Sysid(sysid_config(seed)),
        "setA" => Nominal::Fixed(
            ModelSet {
                dofs: presets::set_a().to_vec(),
            },
            "setA".into(),
        ),
        "setB" => Nominal::Fixed(
            ModelSet {
                dofs: presets::set_b().to_vec(),
            },
            "setB".into(),
        ),
        path => {
            let m = ModelSet::load(Path::new(path)).with_context(|| {
                format!("--nominal {path}: not sysid/setA/setB nor a model file")
            })?;
            let text = m.to_json()?;
            Nominal::Fixed(m, format!("file:{}", store::fnv1a_hex(&text)))
        }
    })
}

/// Resolves the label configuration: file or defaults, CLI overrides, pressure limits.
pub fn resolve_config(args: &IlcArgs) -> Result<LabelConfig> {
    let mut cfg = match &args.config {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("reading label config {}", p.display()))?;
            toml::from_str::<LabelConfig>(&text)
                .with_context(|| format!("parsing label config {}", p.display()))?
        }
        None => LabelConfig::default(),
    };
    if let Some(n) = args.references {
        cfg.references = n;
    }
    if let Some(k) = args.iterations {
        cfg.ilc.iterations = k;
    }
    if let Some(s) = args.source {
        cfg.source = s;
    }
    cfg.seed = args.seed;
    // Both muscles' limits and the ILC limits of FACTS.md, from the robot description.
    let (lo, hi) = lbic_arm::PressureLimits::default().u_ranges();
    for d in 0..lbic_core::NUM_DOFS {
        cfg.ilc.u_min[d] = cfg.ilc.u_min[d].max(lo[d]);
        cfg.ilc.u_max[d] = cfg.ilc.u_max[d].min(hi[d]);
    }
    cfg.validate()?;
    Ok(cfg)
}

fn data_csv(args: &IlcArgs) -> Option<PathBuf> {
    let name = "pamy1_interceptions.csv";
    let candidates: Vec<PathBuf> = match &args.data {
        Some(d) => vec![d.join(name)],
        None => vec![
            PathBuf::from("../shared/data").join(name),
            PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data")).join(name),
        ],
    };
    candidates.into_iter().find(|p| p.exists())
}

/// Everything `lbic ilc` needs before learning: config, references, hash.
pub struct Prepared {
    /// The resolved label configuration.
    pub cfg: LabelConfig,
    /// The references.
    pub refs: Vec<LabelReference>,
    /// Where they came from.
    pub origin: ReferenceOrigin,
    /// Configuration hash.
    pub hash: String,
}

fn prepare(args: &IlcArgs, nominal: &Nominal) -> Result<Prepared> {
    let cfg = resolve_config(args)?;
    let csv = data_csv(args);
    let (refs, origin) = references_for(&cfg, csv.as_deref())?;
    let (nominal_name, sysid) = match nominal {
        Nominal::Sysid(c) => ("sysid".to_string(), Some(c)),
        Nominal::Fixed(_, name) => (name.clone(), None),
    };
    let hash_text = serde_json::to_string(&HashInput {
        format: 1,
        labels: &cfg,
        plant: args.plant,
        nominal: nominal_name,
        sysid,
        references_from: &ReferenceOrigin {
            file: None,
            ..origin.clone()
        },
    })?;
    Ok(Prepared {
        cfg,
        refs,
        origin,
        hash: store::fnv1a_hex(&hash_text),
    })
}

fn check_manifest(out: &Path, hash: &str) -> Result<()> {
    let p = out.join("manifest.json");
    if !p.exists() {
        return Ok(());
    }
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&p)?)
        .with_context(|| format!("parsing {}", p.display()))?;
    let old = v.get("config_hash").and_then(|h| h.as_str()).unwrap_or("");
    if old != hash {
        bail!(
            "{} holds a data set of another configuration (hash {old}, this run {hash}): \
             use another --out folder or delete it",
            out.display()
        );
    }
    Ok(())
}

/// The nominal models of DoF0..DoF3: from DIR/model.json on resume, else identified or given.
fn nominal_models(
    args: &IlcArgs,
    nominal: &Nominal,
    out: &Path,
) -> Result<(Vec<TransferFunction>, Option<serde_json::Value>)> {
    let path = out.join("model.json");
    if let Nominal::Sysid(cfg) = nominal {
        if path.exists() {
            let m = ModelSet::load(&path)?;
            return Ok((m.dofs, None));
        }
        let mut plant = make_plant(args.plant, lbic_core::derive_seed(args.seed, "ilc-sysid"))?;
        let pb = progress::bar(cfg.total_steps(), "sysid");
        let report = lbic_control::identify(plant.as_mut(), cfg, &mut |p| {
            pb.set_position(p.done_steps);
            pb.set_message(format!("DoF{} {:?}", p.dof, p.stage));
        })
        .context("identifying the nominal model")?;
        pb.finish_and_clear();
        let models = report.model_set();
        models.save(&path)?;
        let info = serde_json::json!({
            "plant": report.plant,
            "robot_time_s": report.robot_time_s,
            "steps": report.steps,
            "models": models,
        });
        write_atomic(
            &out.join("sysid.json"),
            serde_json::to_string_pretty(&info)?.as_bytes(),
        )?;
        return Ok((models.dofs, Some(info)));
    }
    let Nominal::Fixed(m, _) = nominal else {
        bail!("unreachable nominal choice");
    };
    m.save(&path)?;
    Ok((m.dofs.clone(), None))
}

fn manifest(
    p: &Prepared,
    args: &IlcArgs,
    status: &str,
    nominal_dofs: &[TransferFunction],
) -> serde_json::Value {
    let refs: Vec<serde_json::Value> = p
        .refs
        .iter()
        .map(|r| {
            let [a, b, c] = store::ref_paths(Path::new(""), r.index);
            serde_json::json!({
                "index": r.index,
                "split": r.split.as_str(),
                "series": a.display().to_string(),
                "history": b.display().to_string(),
                "summary": c.display().to_string(),
            })
        })
        .collect();
    serde_json::json!({
        "what": "ILC-labelled data set (Ma et al. 2023, Sect. 3.2): per reference y_des, the learned feedforward u*, error history, measured outputs, robot time",
        "status": status,
        "config_hash": p.hash,
        "plant": args.plant,
        "nominal": args.nominal,
        "nominal_models_file": "model.json",
        "nominal_models": nominal_dofs,
        "references_from": p.origin,
        "rest_q_rad": lbic_arm::REST_Q_RAD,
        "units": {
            "angles": "rad; ydes_*, ystar_*, yfirst_*, ypenult_*, ylast_* are deviations from rest_q_rad",
            "inputs": "pressure units (pu): pressure difference u, p_ago = anchor_ago + u, p_ant = anchor_ant - u",
            "time": "s; row k of a series: u applied during [t_s - 0.01, t_s), y measured at t_s",
            "errors": "ee_error_m: eq. (8) mean end-effector distance, m; joint errors rad",
        },
        "files": {
            "refs/ref_NNN.csv": SERIES_HEADER,
            "refs/ref_NNN_history.csv": HISTORY_HEADER,
            "refs/ref_NNN.json": "summary: split, interception, outcome, iterations, robot_time_s, eq. (8) errors per iteration",
            "metrics.json": "means over references (eq. 8), robot time",
            "model.json": "nominal transfer functions (FACTS convention)",
            "config.json": "the resolved configuration",
            "fig3_ref_NNN.png": "reference and first / last two iterations per DoF (paper Fig. 3)",
            "error_per_iteration.png": "mean eq. (8) error per ILC iteration",
        },
        "python": "import pandas as pd; df = pd.read_csv('refs/ref_000.csv')",
        "references": refs,
    })
}

fn fig3(out: &Path, index: usize, split: &str, iterations: usize) -> Result<PathBuf> {
    let [series, _, _] = store::ref_paths(out, index);
    let cols: HashMap<String, Vec<f64>> = store::read_csv_columns(&series)?.into_iter().collect();
    let get = |name: &str| cols.get(name).cloned().unwrap_or_default();
    let t = get("t_s");
    let rest = lbic_arm::REST_Q_RAD;
    let deg = |name: &str, d: usize| -> Vec<f64> {
        get(name)
            .iter()
            .map(|v| (v + rest[d]).to_degrees())
            .collect()
    };
    let panels: Vec<Panel> = (0..3)
        .map(|d| Panel {
            title: format!("DoF{d} (paper's DoF {})", d + 1),
            x_label: "time (s)".into(),
            y_label: "angle (deg)".into(),
            log_x: false,
            series: vec![
                Series::new(
                    "reference",
                    &t,
                    &deg(&format!("ydes_q{d}_rad"), d),
                    Style::Dashed,
                    5,
                ),
                Series::new(
                    "iteration 1",
                    &t,
                    &deg(&format!("yfirst_q{d}_rad"), d),
                    Style::Line,
                    1,
                ),
                Series::new(
                    &format!("iteration {}", iterations.saturating_sub(1).max(1)),
                    &t,
                    &deg(&format!("ypenult_q{d}_rad"), d),
                    Style::Line,
                    3,
                ),
                Series::new(
                    &format!("iteration {iterations}"),
                    &t,
                    &deg(&format!("ylast_q{d}_rad"), d),
                    Style::Line,
                    2,
                ),
            ],
        })
        .collect();
    let path = out.join(format!("fig3_ref_{index:03}.png"));
    plot::save_grid(
        &path,
        &format!("ILC learning, reference {index} ({split})"),
        &panels,
        1,
        3,
        (460, 360),
    )?;
    Ok(path)
}

fn error_plot(out: &Path, m: &Metrics) -> Result<()> {
    let k: Vec<f64> = (1..=m.ilc_error_per_iteration_m.len())
        .map(|v| v as f64)
        .collect();
    let mm: Vec<f64> = m
        .ilc_error_per_iteration_m
        .iter()
        .map(|e| 1000.0 * e)
        .collect();
    let goal = vec![10.0; k.len()];
    plot::save_grid(
        &out.join("error_per_iteration.png"),
        &format!(
            "Mean end-effector error (eq. 8) over {} references",
            m.references
        ),
        &[Panel {
            title: "ILC convergence".into(),
            x_label: "iteration".into(),
            y_label: "mean error (mm)".into(),
            log_x: false,
            series: vec![
                Series::new("mean eq. (8) error", &k, &mm, Style::Line, 0),
                Series::new("", &k, &mm, Style::Points, 0),
                Series::new("10 mm", &k, &goal, Style::Dashed, 5),
            ],
        }],
        1,
        1,
        (640, 420),
    )
}

/// Runs `lbic ilc`.
pub fn run(args: &IlcArgs) -> Result<()> {
    let out = &args.out;
    std::fs::create_dir_all(out.join(store::REFS_DIR))
        .with_context(|| format!("creating {}", out.display()))?;
    let nominal = resolve_nominal(&args.nominal, args.seed)?;
    let prep = prepare(args, &nominal)?;
    check_manifest(out, &prep.hash)?;
    // Claim the folder for this configuration before identifying (a killed run then
    // resumes with the same model.json, and another configuration is refused).
    write_atomic(
        &out.join("manifest.json"),
        serde_json::to_string_pretty(&manifest(&prep, args, "identifying", &[]))?.as_bytes(),
    )?;
    let (models, sysid_info) = nominal_models(args, &nominal, out)?;
    if models.len() < 3 {
        bail!(
            "the nominal model has {} DoFs, the ILC needs DoF0..DoF2",
            models.len()
        );
    }
    for (d, tf) in models.iter().take(3).enumerate() {
        let m = lbic_control::ilc::zero_max_modulus(tf)?;
        if m >= 1.0 {
            eprintln!(
                "warning: nominal model of DoF{d} is non-minimum phase (zero modulus {m:.3}): \
                 pinv(Bu) grows over the horizon and the ILC inputs will mostly be clipped"
            );
        }
    }
    let resolved = serde_json::json!({
        "plant": args.plant, "seed": args.seed, "nominal": args.nominal,
        "config_hash": prep.hash, "labels": prep.cfg,
    });
    write_atomic(
        &out.join("config.json"),
        serde_json::to_string_pretty(&resolved)?.as_bytes(),
    )?;
    write_atomic(
        &out.join("manifest.json"),
        serde_json::to_string_pretty(&manifest(&prep, args, "in_progress", &models))?.as_bytes(),
    )?;
    let jobs = if args.jobs == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        args.jobs
    };
    let k = prep.cfg.ilc.iterations;
    let multi = MultiProgress::new();
    let overall = multi.add(progress::bar(prep.refs.len() as u64, "references"));
    let bars: Mutex<HashMap<usize, ProgressBar>> = Mutex::new(HashMap::new());
    let events = |e: LabelEvent| match e {
        LabelEvent::Skipped { .. } => overall.inc(1),
        LabelEvent::Started { index } => {
            let b = multi.add(progress::bar(k as u64, &format!("ref {index}")));
            if let Ok(mut m) = bars.lock() {
                m.insert(index, b);
            }
        }
        LabelEvent::Iteration {
            index,
            iteration,
            error_rad,
            ..
        } => {
            if let Ok(m) = bars.lock()
                && let Some(b) = m.get(&index)
            {
                b.set_position(iteration as u64 + 1);
                b.set_message(format!("err {:.2e} rad", error_rad));
            }
        }
        LabelEvent::Finished { index, final_m, .. } => {
            if let Ok(mut m) = bars.lock()
                && let Some(b) = m.remove(&index)
            {
                b.finish_and_clear();
            }
            overall.inc(1);
            overall.set_message(format!("ref {index}: {:.1} mm", 1000.0 * final_m));
        }
    };
    let plant_kind = args.plant;
    let master = prep.cfg.seed;
    let plant_for = move |i: usize| {
        make_plant(plant_kind, labels::plant_seed(master, i))
            .map(|p| p as Box<dyn lbic_core::Plant>)
    };
    let summaries = labels::generate(
        out, &prep.cfg, &prep.hash, &models, &prep.refs, &plant_for, jobs, None, &events,
    )?;
    overall.finish_and_clear();

    let m = labels::aggregate(&summaries, k);
    let sysid_time = match &sysid_info {
        Some(v) => v.get("robot_time_s").and_then(|x| x.as_f64()),
        None => std::fs::read_to_string(out.join("sysid.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|v| v.get("robot_time_s").and_then(|x| x.as_f64())),
    };
    let mut metrics = serde_json::to_value(&m)?;
    if let Some(obj) = metrics.as_object_mut() {
        obj.insert("sysid_robot_time_s".into(), sysid_time.into());
        obj.insert(
            "references_from".into(),
            serde_json::to_value(&prep.origin)?,
        );
        obj.insert("config_hash".into(), prep.hash.clone().into());
    }
    write_atomic(
        &out.join("metrics.json"),
        serde_json::to_string_pretty(&metrics)?.as_bytes(),
    )?;
    write_atomic(
        &out.join("manifest.json"),
        serde_json::to_string_pretty(&manifest(&prep, args, "complete", &models))?.as_bytes(),
    )?;
    error_plot(out, &m)?;
    let mut figs = Vec::new();
    for split in ["train", "validation"] {
        if let Some(s) = summaries.iter().find(|s| s.split == split) {
            figs.push(fig3(out, s.index, split, s.iterations_run)?);
        }
    }
    let text = format!(
        "ILC on {} references x {} iterations ({} plant, nominal {}): eq. (8) mean error first {:.1} mm, \
         final {:.2} mm (max {:.2} mm); within 10 % of final after {} iterations\n  \
         robot time {:.0} s ({:.2} h) for ILC{}; outcomes converged/limit/diverged {:?}\n\
         wrote {}/{{refs/,metrics.json,manifest.json,model.json,config.json,*.png}}",
        m.references,
        k,
        args.plant_name(),
        args.nominal,
        1000.0 * m.ilc_error_first_m,
        1000.0 * m.ilc_error_final_m,
        1000.0 * m.ilc_error_final_max_m,
        m.iterations_to_within_10pct,
        m.robot_time_s,
        m.robot_time_s / 3600.0,
        sysid_time.map_or(String::new(), |t| format!(", plus {t:.0} s for sysid")),
        m.outcomes,
        out.display()
    );
    crate::emit(&text)?;
    let names: Vec<String> = figs.iter().map(|p| p.display().to_string()).collect();
    crate::emit(&format!(
        "plots: {}/error_per_iteration.png, {}",
        out.display(),
        names.join(", ")
    ))?;
    Ok(())
}

impl IlcArgs {
    fn plant_name(&self) -> &'static str {
        match self.plant {
            PlantKind::Sim => "sim",
            PlantKind::SetA => "setA",
            PlantKind::SetB => "setB",
        }
    }
}

/// Speed figures for `lbic bench`: `ilc_update_ms`, one Kalman + input update of all
/// three DoFs at q = 267 (set A models, Table 1 variances).
pub fn benches(reps: usize) -> Result<Vec<(String, f64)>> {
    let q = 267;
    let y_des: Vec<Vec<f64>> = (0..3)
        .map(|d| {
            (0..q)
                .map(|i| {
                    0.3 * (d as f64 + 1.0)
                        * (std::f64::consts::PI * i as f64 / q as f64).sin().powi(2)
                })
                .collect()
        })
        .collect();
    let ilc = Ilc::new(&IlcConfig::default(), &presets::set_a(), &y_des)?;
    let base = ilc.initial_state();
    let y: Vec<Vec<f64>> = y_des
        .iter()
        .map(|v| v.iter().map(|x| 0.9 * x).collect())
        .collect();
    let mut err = None;
    let t = crate::cmd::bench::median_s(reps.clamp(1, 10), || {
        let mut s = base.clone();
        if let Err(e) = ilc.update(&mut s, &y) {
            err = Some(e);
        }
    });
    if let Some(e) = err {
        return Err(e.into());
    }
    Ok(vec![("ilc_update_ms".into(), t * 1e3)])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_limits_match_both_muscles() {
        let (lo, hi) = lbic_arm::PressureLimits::default().u_ranges();
        let c = IlcConfig::default();
        assert_eq!(c.u_min, lo);
        assert_eq!(c.u_max, hi);
    }
}
