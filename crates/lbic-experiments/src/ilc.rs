//! The label stage (paper Sect. 3.2): references from `p_ydes`, ILC with the Kalman filter
//! on each one, the labelled data set on disk (`labels::store`) and its metrics.
//!
//! Writes DIR/refs/ref_NNN{.csv,_history.csv,.json}, DIR/model.json (the nominal model),
//! DIR/sysid.json (when the nominal model was identified first), DIR/metrics.json,
//! DIR/manifest.json and DIR/config.json. A rerun with the same configuration resumes
//! (finished references are kept); a folder of another configuration is refused before
//! anything in it is touched.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use lbic_control::sysid::SysidConfig;
use lbic_control::{ModelSet, TransferFunction, presets};
use serde::Serialize;

use crate::labels::references::{LabelReference, ReferenceOrigin, references_for};
use crate::labels::store::{self, HISTORY_HEADER, SERIES_HEADER};
use crate::labels::{self, LabelConfig, LabelEvent, Metrics, ReferenceSource};
use crate::plant::PlantKind;
use crate::progress::Progress;

/// The nominal model the ILC learns with.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum NominalSpec {
    /// Identify the plant first, as the paper did (written to DIR/model.json).
    Sysid,
    /// The paper's model set A.
    SetA,
    /// The older model set B.
    SetB,
    /// A `model.json` written by the sysid stage.
    File(PathBuf),
}

impl NominalSpec {
    /// Parses `sysid`, `setA`, `setB` or a path.
    pub fn parse(spec: &str) -> Self {
        match spec {
            "sysid" => NominalSpec::Sysid,
            "setA" => NominalSpec::SetA,
            "setB" => NominalSpec::SetB,
            path => NominalSpec::File(PathBuf::from(path)),
        }
    }

    /// The spec as the user wrote it (in the manifest).
    pub fn spec(&self) -> String {
        match self {
            NominalSpec::Sysid => "sysid".into(),
            NominalSpec::SetA => "setA".into(),
            NominalSpec::SetB => "setB".into(),
            NominalSpec::File(p) => p.display().to_string(),
        }
    }
}

/// Options of the stage.
#[derive(Debug, Clone, PartialEq)]
pub struct IlcOptions {
    /// Output folder (created if missing; a rerun resumes).
    pub out: PathBuf,
    /// The label configuration (from a file or the defaults) before the overrides below.
    pub labels: LabelConfig,
    /// Number of references (overrides `labels.references`).
    pub references: Option<usize>,
    /// ILC iterations per reference (overrides `labels.ilc.iterations`).
    pub iterations: Option<usize>,
    /// Where the references come from (overrides `labels.source`).
    pub source: Option<ReferenceSource>,
    /// Master seed: references, plants and identification derive from it.
    pub seed: u64,
    /// The nominal model.
    pub nominal: NominalSpec,
    /// The plant to learn on.
    pub plant: PlantKind,
    /// Folder with `pamy1_interceptions.csv` (default: the shared data folder, see
    /// `lbic_core::data`).
    pub data: Option<PathBuf>,
    /// Worker threads (0 = one per core; 1 on a robot).
    pub jobs: usize,
    /// The real robot instead of `plant` (on the wall clock), see [`crate::hardware`]:
    /// the references run one after the other, each on its own connection.
    pub robot: Option<crate::hardware::RobotSpec>,
}

impl IlcOptions {
    /// The paper's setting (43 references x 30 trials, recorded interceptions) on `plant`,
    /// with the nominal model `nominal`, written to `out`.
    pub fn new(out: impl Into<PathBuf>, plant: PlantKind, nominal: NominalSpec, seed: u64) -> Self {
        Self {
            out: out.into(),
            labels: LabelConfig::default(),
            references: None,
            iterations: None,
            source: None,
            seed,
            nominal,
            plant,
            data: None,
            jobs: 0,
            robot: None,
        }
    }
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
    /// The robot's address (absent on a simulated plant, so those hashes are unchanged).
    #[serde(skip_serializing_if = "Option::is_none")]
    robot: Option<&'a str>,
}

/// The nominal-model choice, resolved.
enum Nominal {
    Sysid(SysidConfig),
    Fixed(ModelSet, String),
}

/// The identification the label stage runs when the nominal model is `sysid`: the
/// defaults of the sysid stage (`crate::sysid::resolve_sysid_config`) under the seed.
fn sysid_config(seed: u64, limits: &lbic_arm::PressureLimits) -> Result<SysidConfig> {
    crate::sysid::resolve_sysid_config(SysidConfig::default(), false, seed, limits)
}

/// Checks a nominal model before anything is written: three learned DoFs at least, and
/// each of DoF0..DoF2 stable (poles inside the unit circle). `what` names the model (its
/// file) in the error.
fn check_nominal(m: &ModelSet, what: &str) -> Result<()> {
    if m.dofs.len() < 3 {
        bail!(
            "{what}: the nominal model has {} DoFs, the ILC needs DoF0..DoF2",
            m.dofs.len()
        );
    }
    for (d, tf) in m.dofs.iter().take(3).enumerate() {
        let modulus = lbic_control::ilc::pole_max_modulus(tf)
            .with_context(|| format!("{what}: the poles of DoF{d}"))?;
        if modulus.is_nan() || modulus > lbic_control::ilc::UNSTABLE_POLE_MODULUS {
            bail!(
                "{what}: the model of DoF{d} is unstable (a pole of modulus {modulus:.4} lies outside the unit circle)"
            );
        }
    }
    Ok(())
}

/// Checks that the delay of every learned DoF's model is shorter than the shortest
/// horizon of the references (else no input reaches any output: all-zero labels).
fn check_delays(models: &[TransferFunction], refs: &[LabelReference], what: &str) -> Result<()> {
    let Some(q) = refs
        .iter()
        .filter_map(|r| r.y_des.first().map(Vec::len))
        .min()
    else {
        return Ok(());
    };
    for (d, tf) in models.iter().take(3).enumerate() {
        if tf.delay() >= q {
            bail!(
                "{what}: the delay of DoF{d} ({} samples) is not shorter than the horizon of the references ({q} samples): no input would reach the output",
                tf.delay()
            );
        }
    }
    Ok(())
}

/// What names the nominal model in errors.
fn nominal_name(spec: &NominalSpec, out: &Path) -> String {
    match spec {
        NominalSpec::File(p) => format!("nominal model {}", p.display()),
        NominalSpec::Sysid => format!(
            "identified nominal model {}",
            out.join("model.json").display()
        ),
        NominalSpec::SetA | NominalSpec::SetB => format!("nominal model {}", spec.spec()),
    }
}

fn resolve_nominal(
    spec: &NominalSpec,
    seed: u64,
    limits: &lbic_arm::PressureLimits,
) -> Result<Nominal> {
    Ok(match spec {
        NominalSpec::Sysid => Nominal::Sysid(sysid_config(seed, limits)?),
        NominalSpec::SetA => Nominal::Fixed(
            ModelSet {
                dofs: presets::set_a().to_vec(),
            },
            "setA".into(),
        ),
        NominalSpec::SetB => Nominal::Fixed(
            ModelSet {
                dofs: presets::set_b().to_vec(),
            },
            "setB".into(),
        ),
        NominalSpec::File(path) => {
            let what = format!("nominal model {}", path.display());
            let m = ModelSet::load(path).with_context(|| {
                format!(
                    "--nominal {}: not sysid/setA/setB nor a model file",
                    path.display()
                )
            })?;
            check_nominal(&m, &what)?;
            let text = m.to_json()?;
            Nominal::Fixed(m, format!("file:{}", store::fnv1a_hex(&text)))
        }
    })
}

/// Resolves the label configuration: the overrides, the seed, both muscles' pressure
/// limits (and the ILC limits of FACTS.md) from the robot description (the robot's
/// configuration with `--robot`, whose limits the driver enforces: the ILC must know
/// them, or its updates are clamped unseen); validates.
pub fn resolve_label_config(opts: &IlcOptions) -> Result<LabelConfig> {
    let mut cfg = opts.labels.clone();
    if let Some(n) = opts.references {
        cfg.references = n;
    }
    if let Some(k) = opts.iterations {
        cfg.ilc.iterations = k;
    }
    if let Some(s) = opts.source {
        cfg.source = s;
    }
    cfg.seed = opts.seed;
    let (lo, hi) = crate::hardware::pressure_limits(opts.robot.as_ref()).u_ranges();
    for d in 0..lbic_core::NUM_DOFS {
        cfg.ilc.u_min[d] = cfg.ilc.u_min[d].max(lo[d]);
        cfg.ilc.u_max[d] = cfg.ilc.u_max[d].min(hi[d]);
    }
    cfg.validate()?;
    Ok(cfg)
}

/// The recorded interceptions file, `pamy1_interceptions.csv`, if found.
fn interceptions_csv(data: Option<&Path>) -> Option<PathBuf> {
    let name = "pamy1_interceptions.csv";
    match data {
        Some(d) => Some(d.join(name)).filter(|p| p.exists()),
        None => lbic_core::data::shared_data_file(name),
    }
}

/// Everything the stage needs before learning: config, references, hash.
struct Prepared {
    cfg: LabelConfig,
    refs: Vec<LabelReference>,
    origin: ReferenceOrigin,
    hash: String,
}

fn prepare(opts: &IlcOptions, nominal: &Nominal) -> Result<Prepared> {
    let cfg = resolve_label_config(opts)?;
    let csv = interceptions_csv(opts.data.as_deref());
    let (refs, origin) = references_for(&cfg, csv.as_deref())?;
    let (nominal_name, sysid) = match nominal {
        Nominal::Sysid(c) => ("sysid".to_string(), Some(c)),
        Nominal::Fixed(_, name) => (name.clone(), None),
    };
    let hash_text = serde_json::to_string(&HashInput {
        format: 1,
        labels: &cfg,
        plant: opts.plant,
        nominal: nominal_name,
        sysid,
        references_from: &ReferenceOrigin {
            file: None,
            ..origin.clone()
        },
        robot: opts.robot.as_ref().map(|r| r.config.address.as_str()),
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
    let v: serde_json::Value = crate::files::read_json(&p)?;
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

/// The nominal models of DoF0..DoF3: from DIR/model.json on resume, else identified or
/// given; with the identification's robot time when it ran now.
fn nominal_models(
    opts: &IlcOptions,
    nominal: &Nominal,
    progress: &dyn Progress,
) -> Result<(Vec<TransferFunction>, Option<f64>)> {
    let out = &opts.out;
    let path = out.join("model.json");
    match nominal {
        Nominal::Sysid(cfg) => {
            if path.exists() {
                let m = ModelSet::load(&path)?;
                return Ok((m.dofs, None));
            }
            let mut plant = crate::hardware::open_plant(
                opts.plant,
                opts.robot.as_ref(),
                lbic_core::derive_seed(opts.seed, "ilc-sysid"),
            )?;
            let report = crate::sysid::identify_plant(plant.as_mut(), cfg, progress)
                .context("identifying the nominal model")?;
            let models = report.model_set();
            models.save(&path)?;
            let info = serde_json::json!({
                "plant": report.plant,
                "robot_time_s": report.robot_time_s,
                "steps": report.steps,
                "models": models,
            });
            crate::files::write_json(&out.join("sysid.json"), &info)?;
            Ok((models.dofs, Some(report.robot_time_s)))
        }
        Nominal::Fixed(m, _) => {
            m.save(&path)?;
            Ok((m.dofs.clone(), None))
        }
    }
}

fn manifest(
    p: &Prepared,
    opts: &IlcOptions,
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
        "plant": opts.plant,
        "nominal": opts.nominal.spec(),
        "nominal_models_file": "model.json",
        "nominal_models": nominal_dofs,
        "references_from": p.origin,
        "rest_q_rad": p.cfg.scene.arm.rest_q_rad,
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

/// The stage's figures as DIR/metrics.json holds them.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IlcMetrics {
    /// The means over references.
    #[serde(flatten)]
    pub metrics: Metrics,
    /// Robot time of the identification of the nominal model, s (when it was identified).
    pub sysid_robot_time_s: Option<f64>,
    /// Where the references came from.
    pub references_from: ReferenceOrigin,
    /// The configuration hash of the data set.
    pub config_hash: String,
    /// With warm-started labels (`labels::warm`): the rounds' curve of robot time against
    /// the warm-start network's error (also DIR/warm_start.json and .csv).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub warm_start: Option<Vec<labels::warm::WarmRound>>,
}

/// What the stage produced.
#[derive(Debug, Clone)]
pub struct IlcOutcome {
    /// DIR/metrics.json.
    pub metrics: IlcMetrics,
    /// Every finished reference's summary, in index order.
    pub summaries: Vec<store::ReferenceSummary>,
    /// The ILC trials configured per reference.
    pub iterations: usize,
}

/// Translates the label workers' events into progress tasks: `"references"` overall
/// (`done` counts finished and skipped references) and `"ref N"` per reference.
fn report_event(
    progress: &dyn Progress,
    done: &std::sync::atomic::AtomicU64,
    iterations: usize,
    e: LabelEvent,
) {
    use std::sync::atomic::Ordering;
    match e {
        LabelEvent::Skipped { index } => {
            let n = done.fetch_add(1, Ordering::SeqCst) + 1;
            progress.advance("references", n, &format!("ref {index} done earlier"));
        }
        LabelEvent::Started { index } => progress.begin(&format!("ref {index}"), iterations as u64),
        LabelEvent::Iteration {
            index,
            iteration,
            error_rad,
            ..
        } => progress.advance(
            &format!("ref {index}"),
            iteration as u64 + 1,
            &format!("err {error_rad:.2e} rad"),
        ),
        LabelEvent::Finished { index, final_m, .. } => {
            progress.end(&format!("ref {index}"));
            let n = done.fetch_add(1, Ordering::SeqCst) + 1;
            progress.advance(
                "references",
                n,
                &format!("ref {index}: {:.1} mm", 1000.0 * final_m),
            );
        }
    }
}

/// Learns the labels of every unfinished reference of `prep` on fresh plants (the scene's
/// arm, seed `labels::plant_seed`): cold ([`labels::generate`]) or, with `warm_start`, in
/// rounds ([`labels::warm::generate_warm`], writing DIR/warm_start.{json,csv}). Up to
/// `opts.jobs` workers (one on a robot). Returns the finished references' summaries and
/// the warm-start curve.
fn learn_references(
    opts: &IlcOptions,
    prep: &Prepared,
    models: &[TransferFunction],
    progress: &dyn Progress,
) -> Result<(
    Vec<store::ReferenceSummary>,
    Option<Vec<labels::warm::WarmRound>>,
)> {
    let out = &opts.out;
    let jobs = if opts.robot.is_some() {
        1
    } else if opts.jobs == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        opts.jobs
    };
    let k = prep.cfg.ilc.iterations;
    progress.begin("references", prep.refs.len() as u64);
    let done = std::sync::atomic::AtomicU64::new(0);
    let events = |e: LabelEvent| report_event(progress, &done, k, e);
    let plant_kind = opts.plant;
    let master = prep.cfg.seed;
    let robot = opts.robot.clone();
    let arm = prep.cfg.scene.arm;
    let plant_for = move |i: usize| {
        crate::hardware::open_plant_in(
            plant_kind,
            robot.as_ref(),
            labels::plant_seed(master, i),
            &arm,
        )
        .map(|p| p as Box<dyn lbic_core::Plant>)
    };
    let (summaries, warm_rounds) = match &prep.cfg.warm_start {
        None => (
            labels::generate(
                out,
                &prep.cfg,
                &prep.hash,
                models,
                &prep.refs,
                &plant_for,
                jobs,
                None,
                &events,
                &Default::default(),
            )?,
            None,
        ),
        Some(w) => {
            let (s, curve) = labels::warm::generate_warm(
                out, &prep.cfg, w, &prep.hash, models, &prep.refs, &plant_for, jobs, &events,
                progress,
            )?;
            crate::files::write_json(&out.join("warm_start.json"), &curve)?;
            lbic_core::fsio::write_atomic(
                &out.join("warm_start.csv"),
                labels::warm::curve_csv(&curve).as_bytes(),
            )?;
            (s, Some(curve))
        }
    };
    progress.end("references");
    Ok((summaries, warm_rounds))
}

/// Runs the stage (module doc). Progress: `"sysid"` (when identifying), `"references"`
/// and `"ref N"` per reference.
pub fn run_ilc(opts: &IlcOptions, progress: &dyn Progress) -> Result<IlcOutcome> {
    let out = &opts.out;
    let what = nominal_name(&opts.nominal, out);
    // Everything given is checked before the folder is touched.
    let nominal = resolve_nominal(
        &opts.nominal,
        opts.seed,
        &crate::hardware::pressure_limits(opts.robot.as_ref()),
    )?;
    let prep = prepare(opts, &nominal)?;
    if let Nominal::Fixed(m, _) = &nominal {
        check_delays(&m.dofs, &prep.refs, &what)?;
    }
    // One run per folder: the lock is held until the stage returns.
    let _lock = crate::files::lock_output(out, progress)?;
    check_manifest(out, &prep.hash)?;
    // A resume trusts no finished reference it cannot read back whole: checked before the
    // manifest is rewritten, so a corrupted folder is refused untouched.
    for r in &prep.refs {
        store::load_summary(out, r.index, &prep.hash)?;
    }
    lbic_core::fsio::create_dir_all(&out.join(store::REFS_DIR))?;
    // Claim the folder for this configuration before identifying (a killed run then
    // resumes with the same model.json, and another configuration is refused).
    crate::files::write_json(
        &out.join("manifest.json"),
        &manifest(&prep, opts, "identifying", &[]),
    )?;
    let (models, sysid_now) = nominal_models(opts, &nominal, progress)?;
    let set = ModelSet {
        dofs: models.clone(),
    };
    check_nominal(&set, &what)?;
    check_delays(&models, &prep.refs, &what)?;
    for (d, tf) in models.iter().take(3).enumerate() {
        let m = lbic_control::ilc::zero_max_modulus(tf)?;
        if m >= 1.0 {
            progress.note(&format!(
                "warning: nominal model of DoF{d} is non-minimum phase (zero modulus {m:.3}): \
                 pinv(Bu) grows over the horizon and the ILC inputs will mostly be clipped"
            ));
        }
    }
    let resolved = serde_json::json!({
        "plant": opts.plant, "seed": opts.seed, "nominal": opts.nominal.spec(),
        "config_hash": prep.hash, "labels": prep.cfg,
    });
    crate::files::write_json(&out.join("config.json"), &resolved)?;
    crate::files::write_json(
        &out.join("manifest.json"),
        &manifest(&prep, opts, "in_progress", &models),
    )?;
    let k = prep.cfg.ilc.iterations;
    let (summaries, warm_rounds) = learn_references(opts, &prep, &models, progress)?;

    let m = labels::aggregate(&summaries, k);
    let sysid_robot_time_s = match sysid_now {
        Some(t) => Some(t),
        None => crate::files::read_json::<serde_json::Value>(&out.join("sysid.json"))
            .ok()
            .and_then(|v| v.get("robot_time_s").and_then(|x| x.as_f64())),
    };
    let metrics = IlcMetrics {
        metrics: m,
        sysid_robot_time_s,
        references_from: prep.origin.clone(),
        config_hash: prep.hash.clone(),
        warm_start: warm_rounds,
    };
    crate::files::write_json(&out.join("metrics.json"), &metrics)?;
    crate::files::write_json(
        &out.join("manifest.json"),
        &manifest(&prep, opts, "complete", &models),
    )?;
    Ok(IlcOutcome {
        metrics,
        summaries,
        iterations: k,
    })
}

/// ILC speed figures for the benches, at q = 267 (set A models, Table 1 variances; medians
/// over `reps` runs, ms):
/// - `ilc_update_ms`: one Kalman + input update of all three DoFs ([`lbic_control::Ilc::update`],
///   the spectral filter);
/// - `ilc_setup_ms`: building that ILC ([`lbic_control::Ilc::new`]: lifted columns and the
///   eigendecomposition of `Bd Bd^T` per DoF, once per reference);
/// - `ilc_update_direct_ms`: the same update by the direct Joseph-form filter
///   ([`lbic_control::kalman_update`], what `Ilc::update` ran before), the in-process peer.
pub fn bench_ilc_ms(reps: usize) -> Result<Vec<(String, f64)>> {
    use lbic_control::ilc::{input_update, kalman_update, lower_toeplitz_mul};
    use lbic_control::{Ilc, IlcConfig};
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
    let models = presets::set_a();
    let cfg = IlcConfig::default();
    let setup_s = crate::bench::median_s(reps.clamp(1, 5), || {
        let _ = std::hint::black_box(Ilc::new(&cfg, &models, &y_des));
    });
    let ilc = Ilc::new(&cfg, &models, &y_des)?;
    let base = ilc.initial_state();
    let y: Vec<Vec<f64>> = y_des
        .iter()
        .map(|v| v.iter().map(|x| 0.9 * x).collect())
        .collect();
    let mut err = None;
    let t = crate::bench::median_s(reps.clamp(1, 1000), || {
        let mut s = base.clone();
        if let Err(e) = ilc.update(&mut s, &y) {
            err = Some(e);
        }
        std::hint::black_box(&s);
    });
    if let Some(e) = err {
        return Err(e.into());
    }
    let direct: Vec<_> = ilc
        .dofs()
        .iter()
        .map(|d| d.filter.direct())
        .collect::<Result<_, _>>()?;
    let mut derr = None;
    let t_direct = crate::bench::median_s(reps.clamp(1, 5), || {
        for (i, d) in ilc.dofs().iter().enumerate() {
            let f = &direct[i];
            let mut st = f.initial_state();
            let bu_u = lower_toeplitz_mul(&d.bu_col, &base.u[i]);
            let z: Vec<f64> = y[i].iter().zip(&bu_u).map(|(a, b)| a - b).collect();
            if let Err(e) = kalman_update(f, &mut st, &z) {
                derr = Some(e);
            }
            let up = input_update(
                &d.bu_col, d.nd, &f.bd_col, &y_des[i], &st.d_hat, d.u_min, d.u_max,
            );
            std::hint::black_box(up);
        }
    });
    if let Some(e) = derr {
        return Err(e.into());
    }
    Ok(vec![
        ("ilc_update_ms".into(), t * 1e3),
        ("ilc_setup_ms".into(), setup_s * 1e3),
        ("ilc_update_direct_ms".into(), t_direct * 1e3),
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_limits_match_both_muscles() {
        let (lo, hi) = lbic_arm::PressureLimits::default().u_ranges();
        let c = lbic_control::IlcConfig::default();
        assert_eq!(c.u_min, lo);
        assert_eq!(c.u_max, hi);
    }

    #[test]
    fn a_short_nominal_model_is_refused_before_the_folder_is_claimed() {
        let dir = std::env::temp_dir().join(format!("lbic-ilc-nominal-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let model = dir.join("model2.json");
        ModelSet {
            dofs: presets::set_a()[..2].to_vec(),
        }
        .save(&model)
        .unwrap();
        let out = dir.join("out");
        let opts = IlcOptions::new(&out, PlantKind::SetA, NominalSpec::File(model), 0);
        let e = run_ilc(&opts, &crate::progress::Silent).unwrap_err();
        assert!(format!("{e:#}").contains("2 DoFs"), "{e:#}");
        assert!(!out.join("manifest.json").exists());
        let _ = std::fs::remove_dir_all(&dir);
    }

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("lbic-ilc-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn small(out: &Path, nominal: NominalSpec, seed: u64) -> IlcOptions {
        IlcOptions {
            references: Some(2),
            iterations: Some(2),
            jobs: 1,
            ..IlcOptions::new(out, PlantKind::SetA, nominal, seed)
        }
    }

    #[test]
    fn unstable_or_late_nominal_models_are_refused_before_the_folder_exists() {
        let dir = tmp("bad-models");
        let a = presets::set_a();
        let unstable = TransferFunction::new(vec![1e-5], vec![1.0, -2.5], 0).unwrap();
        let late = TransferFunction::new(a[0].num().to_vec(), a[0].den().to_vec(), 1000).unwrap();
        for (name, dofs, needles) in [
            (
                "unstable.json",
                vec![a[0].clone(), a[1].clone(), unstable],
                vec!["unstable.json", "DoF2", "2.5000", "unit circle"],
            ),
            (
                "late.json",
                vec![late, a[1].clone(), a[2].clone()],
                vec!["late.json", "DoF0", "1000 samples", "horizon"],
            ),
        ] {
            let model = dir.join(name);
            ModelSet { dofs }.save(&model).unwrap();
            let out = dir.join("out");
            let opts = small(&out, NominalSpec::File(model), 0);
            let e = format!(
                "{:#}",
                run_ilc(&opts, &crate::progress::Silent).unwrap_err()
            );
            for n in needles {
                assert!(e.contains(n), "{name}: {n:?} missing in {e}");
            }
            assert!(!out.exists(), "{name}: the folder was created");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_locked_folder_is_refused_at_once_and_left_untouched() {
        let dir = tmp("locked");
        let out = dir.join("out");
        let held = lbic_core::fsio::FolderLock::acquire(&out).unwrap();
        let e = run_ilc(&small(&out, NominalSpec::SetA, 0), &crate::progress::Silent).unwrap_err();
        let msg = format!("{e:#}");
        assert!(
            msg.contains("in use by another lbic run") && msg.contains(&out.display().to_string()),
            "{msg}"
        );
        assert!(!out.join("manifest.json").exists());
        drop(held);
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// The configuration hash every file of a finished label folder records, checked to be
    /// one and the same, and the nominal model the manifest names equal to model.json.
    fn consistent_hash(out: &Path) -> String {
        let read = |p: &Path| -> serde_json::Value {
            serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
        };
        let manifest = read(&out.join("manifest.json"));
        assert_eq!(manifest["status"], "complete");
        let hash = manifest["config_hash"].as_str().unwrap().to_string();
        assert_eq!(read(&out.join("config.json"))["config_hash"], hash.as_str());
        assert_eq!(
            read(&out.join("metrics.json"))["config_hash"],
            hash.as_str()
        );
        let model = ModelSet::load(&out.join("model.json")).unwrap();
        assert_eq!(
            manifest["nominal_models"],
            serde_json::to_value(&model.dofs).unwrap()
        );
        let refs = manifest["references"].as_array().unwrap();
        assert_eq!(refs.len(), 2);
        for r in refs {
            let s = read(&out.join(r["summary"].as_str().unwrap()));
            assert_eq!(s["config_hash"], hash.as_str());
        }
        hash
    }

    #[test]
    fn two_runs_started_together_on_one_folder_one_is_refused_the_other_consistent() {
        let dir = tmp("race");
        for round in 0..3 {
            let out = dir.join(format!("out{round}"));
            let a = small(&out, NominalSpec::SetA, 1);
            let b = small(&out, NominalSpec::SetB, 2);
            let start = std::sync::Barrier::new(2);
            let (ra, rb) = std::thread::scope(|s| {
                let ha = s.spawn(|| {
                    start.wait();
                    run_ilc(&a, &crate::progress::Silent)
                });
                let hb = s.spawn(|| {
                    start.wait();
                    run_ilc(&b, &crate::progress::Silent)
                });
                (ha.join().unwrap(), hb.join().unwrap())
            });
            // Exactly one finishes; the other is refused at once by the lock, or, when the
            // first had already finished, as a folder of another configuration.
            let (ok, err) = match (ra, rb) {
                (Ok(o), Err(e)) | (Err(e), Ok(o)) => (o, e),
                (Ok(_), Ok(_)) => panic!("round {round}: both runs wrote into one folder"),
                (Err(x), Err(y)) => panic!("round {round}: both failed: {x:#} / {y:#}"),
            };
            let msg = format!("{err:#}");
            assert!(
                msg.contains("in use by another lbic run") || msg.contains("another configuration"),
                "round {round}: {msg}"
            );
            assert!(msg.contains(&out.display().to_string()), "{msg}");
            assert_eq!(consistent_hash(&out), ok.metrics.config_hash);
            assert!(!out.join(lbic_core::fsio::LOCK_FILE).exists());
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
