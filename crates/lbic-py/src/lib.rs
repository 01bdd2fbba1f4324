//! `lbic._native`: the native module of the Python package `lbic` (PyO3).
//!
//! A front end over the library, as the command line is one (ARCHITECTURE.md, "Rule for the
//! front ends"): each function parses its keyword arguments into the library's options,
//! calls one function of `lbic-experiments` (or the plant, the planner), and hands the
//! outcome back. Arrays cross as NumPy `float64` arrays; structured outcomes (metrics,
//! summaries, models) cross as JSON text that the pure-Python layer (`python/lbic`) turns
//! into dicts. Every error of the library arrives as `lbic.LbicError` with its whole
//! context chain (`format!("{e:#}")`).
//!
//! The pipeline stages run with the interpreter released (`Python::detach`), so that the ILC
//! stage's worker threads can report progress to a Python callback.

use std::path::PathBuf;
use std::sync::Mutex;

use anyhow::{Context, Result, anyhow, bail};
use lbic_control::{TfPlant, TfPlantConfig};
use lbic_core::{NUM_DOFS, Observation, Plant};
use lbic_experiments::evaluate::{EvaluateOptions, run_evaluate};
use lbic_experiments::ilc::{IlcOptions, NominalSpec, run_ilc};
use lbic_experiments::intercept::{InterceptOptions, run_intercept};
use lbic_experiments::labels::{LabelConfig, ReferenceSource};
use lbic_experiments::reproduce::{Reporter, ReproduceOptions, Stage, StageEvent, run_reproduce};
use lbic_experiments::sysid::{SysidOptions, run_sysid};
use lbic_experiments::train::{Skipped, TrainOptions, parse_loss, run_train};
use lbic_experiments::{PlantKind, Progress, make_plant};
use lbic_plan::{HitTarget, PlanConfig, Planner};
use lbic_sim::hysr::{ACTION_DIM, HysrConfig, HysrEnv, OBS_DIM, StepOutcome};
use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use serde::de::DeserializeOwned;
use serde_json::{Value, json};

create_exception!(
    _native,
    LbicError,
    PyException,
    "An error of the lbic library; its message is the library's whole context chain."
);

/// The library's error as `LbicError`, with every context line (`outer: inner: cause`).
fn lbic_err(e: anyhow::Error) -> PyErr {
    LbicError::new_err(format!("{e:#}"))
}

/// Converts a library result into a Python one.
fn lib<T>(r: Result<T>) -> PyResult<T> {
    r.map_err(lbic_err)
}

/// Parses an optional JSON object into a configuration struct (`None`: its defaults).
/// Unknown fields are refused by the structs themselves (`deny_unknown_fields`).
fn parse_config<T: DeserializeOwned + Default>(json: Option<&str>, what: &str) -> Result<T> {
    match json {
        None => Ok(T::default()),
        Some(text) => serde_json::from_str(text).with_context(|| format!("parsing {what}")),
    }
}

/// A scene from JSON of its fields (none: the default scene), validated.
fn parse_scene(json: Option<&str>) -> Result<lbic_experiments::Scene> {
    let scene: lbic_experiments::Scene = parse_config(json, "scene")?;
    scene.validate()?;
    Ok(scene)
}

/// A plant name: `sim`, `setA`, `setB` (any case).
fn plant_kind(name: &str) -> Result<PlantKind> {
    PlantKind::from_name(name)
}

/// A lowercase serde enum (`"cnn"`, `"fixed"`, `"online"`, ...) by its name.
fn serde_enum<T: DeserializeOwned>(name: &str, what: &str, choices: &str) -> Result<T> {
    serde_json::from_value(Value::String(name.to_ascii_lowercase()))
        .map_err(|_| anyhow!("{what} `{name}` unknown ({choices})"))
}

/// JSON text of a serialisable value.
fn to_json<T: serde::Serialize>(v: &T) -> PyResult<String> {
    lib(serde_json::to_string(v).context("serialising the outcome"))
}

// ---------------------------------------------------------------------------------------
// Progress

/// Forwards the library's progress to a Python callable
/// `callback(event: str, task: str, value: int, message: str)`, with `event` one of
/// `begin` (value = total units), `advance` (value = units done), `end`, `note`
/// (message = the remark) and, in `reproduce`, `stage` (task = the stage's name, value = its
/// index, message = `started`, `done_earlier` or `finished <wall seconds>`).
///
/// The first exception the callback raises is kept and raised after the stage returns
/// (the library's `Progress` cannot stop a stage); later calls are skipped.
struct PyProgress {
    callback: Option<Py<PyAny>>,
    error: Mutex<Option<PyErr>>,
}

impl PyProgress {
    fn new(callback: Option<Py<PyAny>>) -> Self {
        Self {
            callback,
            error: Mutex::new(None),
        }
    }

    fn emit(&self, event: &str, task: &str, value: u64, message: &str) {
        let Some(cb) = &self.callback else { return };
        let Ok(mut slot) = self.error.lock() else {
            return;
        };
        if slot.is_some() {
            return;
        }
        Python::attach(|py| {
            if let Err(e) = cb.call1(py, (event, task, value, message)) {
                *slot = Some(e);
            }
        });
    }

    /// The stage's result, or the callback's first exception if it raised one.
    fn finish<T>(self, r: Result<T>) -> PyResult<T> {
        let value = lib(r)?;
        match self.error.into_inner() {
            Ok(Some(e)) => Err(e),
            _ => Ok(value),
        }
    }
}

impl Progress for PyProgress {
    fn begin(&self, task: &str, total: u64) {
        self.emit("begin", task, total, "");
    }
    fn advance(&self, task: &str, done: u64, message: &str) {
        self.emit("advance", task, done, message);
    }
    fn end(&self, task: &str) {
        self.emit("end", task, 0, "");
    }
    fn note(&self, text: &str) {
        self.emit("note", "", 0, text);
    }
}

impl Reporter for PyProgress {
    fn stage(&self, index: usize, stage: Stage, event: StageEvent) {
        let message = match event {
            StageEvent::DoneEarlier => "done_earlier".to_string(),
            StageEvent::Started => "started".to_string(),
            StageEvent::Finished { wall_s } => format!("finished {wall_s}"),
        };
        self.emit("stage", stage.name(), index as u64, &message);
    }
}

// ---------------------------------------------------------------------------------------
// Plants

/// An observation as `(t_ns, q_rad (4,), dq_radps (4,) | None, pressures (4, 2) | None)`.
type PyObservation<'py> = (
    i64,
    Bound<'py, PyArray1<f64>>,
    Option<Bound<'py, PyArray1<f64>>>,
    Option<Bound<'py, PyArray2<f64>>>,
);

fn observation<'py>(py: Python<'py>, o: &Observation) -> PyResult<PyObservation<'py>> {
    let pressures = match o.pressures {
        Some(p) => {
            let a = Array2::from_shape_vec((NUM_DOFS, 2), p.iter().flatten().copied().collect())
                .map_err(|e| lbic_err(anyhow!("pressure array: {e}")))?;
            Some(a.into_pyarray(py))
        }
        None => None,
    };
    Ok((
        o.t_ns,
        PyArray1::from_slice(py, &o.q_rad),
        o.dq_radps.map(|d| PyArray1::from_slice(py, &d)),
        pressures,
    ))
}

/// A command `u` of NUM_DOFS pressure differences from a 1-D array.
fn command(u: &PyReadonlyArray1<'_, f64>) -> Result<[f64; NUM_DOFS]> {
    let view = u.as_array();
    if view.len() != NUM_DOFS {
        bail!(
            "u must hold {NUM_DOFS} pressure differences (one per DoF), got {}",
            view.len()
        );
    }
    let mut out = [0.0; NUM_DOFS];
    for (o, v) in out.iter_mut().zip(view.iter()) {
        *o = *v;
    }
    Ok(out)
}

/// A plant behind the library's `Plant` seam: the PAM arm simulator or a transfer-function
/// plant (set A / set B). Commands are pressure differences (pressure units, one per DoF,
/// 10 ms each); angles are absolute, rad.
#[pyclass(name = "Plant", module = "lbic._native")]
struct PyPlant {
    inner: Mutex<Box<dyn Plant + Send>>,
}

impl PyPlant {
    fn with<T>(&self, f: impl FnOnce(&mut dyn Plant) -> Result<T>) -> PyResult<T> {
        let mut guard = self
            .inner
            .lock()
            .map_err(|_| lbic_err(anyhow!("the plant is poisoned by an earlier panic")))?;
        lib(f(guard.as_mut()))
    }
}

#[pymethods]
impl PyPlant {
    /// The physical PAM arm simulator with its calibrated defaults; its noise is seeded from
    /// `seed` exactly as the pipeline's plant of that seed (`lbic_experiments::sim_plant`).
    #[staticmethod]
    fn sim(seed: u64) -> PyResult<Self> {
        Ok(Self {
            inner: Mutex::new(lib(make_plant(PlantKind::Sim, seed))?),
        })
    }

    /// The transfer-function plant of model set `set` (`"A"` or `"B"`), output noise seeded
    /// from `seed` as the pipeline's plant; `noise_std_rad` (4 values, rad) replaces the
    /// default noise (1e-4 rad per DoF; 0 gives the noiseless model).
    #[staticmethod]
    #[pyo3(signature = (set, seed=0, noise_std_rad=None))]
    fn transfer_function(set: &str, seed: u64, noise_std_rad: Option<[f64; 4]>) -> PyResult<Self> {
        let plant: Box<dyn Plant + Send> = lib((|| {
            let kind = match set.to_ascii_uppercase().as_str() {
                "A" | "SETA" => PlantKind::SetA,
                "B" | "SETB" => PlantKind::SetB,
                other => bail!("model set `{other}` unknown (A, B)"),
            };
            let Some(noise) = noise_std_rad else {
                return make_plant(kind, seed);
            };
            // As `make_plant` builds it, with the given noise.
            let (lo, hi) = lbic_arm::PressureLimits::default().u_ranges();
            let cfg = TfPlantConfig {
                rest_q_rad: lbic_arm::REST_Q_RAD,
                noise_std_rad: noise,
                u_min: lo,
                u_max: hi,
                seed: lbic_core::derive_seed(seed, "tf-plant-noise"),
            };
            Ok(match kind {
                PlantKind::SetB => Box::new(TfPlant::set_b(cfg)?) as Box<dyn Plant + Send>,
                _ => Box::new(TfPlant::set_a(cfg)?),
            })
        })())?;
        Ok(Self {
            inner: Mutex::new(plant),
        })
    }

    /// Back to rest with the anchor pressures; the first observation (`t_ns` = 0).
    fn reset<'py>(&self, py: Python<'py>) -> PyResult<PyObservation<'py>> {
        let o = self.with(|p| Ok(p.reset()?))?;
        observation(py, &o)
    }

    /// Applies `u` (4 pressure differences) for one 10 ms period; the observation at its end.
    /// Out-of-range commands are clipped (and counted); NaN/inf is refused and nothing changes.
    fn step<'py>(
        &self,
        py: Python<'py>,
        u: PyReadonlyArray1<'_, f64>,
    ) -> PyResult<PyObservation<'py>> {
        let u = py_cmd(&u)?;
        let o = self.with(|p| Ok(p.step(&u)?))?;
        observation(py, &o)
    }

    /// Steps through the rows of `u` (shape (N, 4)); returns `(t_ns (N,), q_rad (N, 4),
    /// dq_radps (N, 4) | None, pressures (N, 4, 2) | None)`. Stops at the first refused row
    /// with an error naming it (the rows before it were applied).
    fn run<'py>(
        &self,
        py: Python<'py>,
        u: PyReadonlyArray2<'_, f64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let u = u.as_array();
        if u.ncols() != NUM_DOFS {
            return Err(lbic_err(anyhow!(
                "u must have shape (N, {NUM_DOFS}), got {:?}",
                u.shape()
            )));
        }
        let obs = self.with(|p| {
            let mut out = Vec::with_capacity(u.nrows());
            for (k, row) in u.rows().into_iter().enumerate() {
                let mut c = [0.0; NUM_DOFS];
                for (o, v) in c.iter_mut().zip(row.iter()) {
                    *o = *v;
                }
                out.push(p.step(&c).with_context(|| format!("row {k} of u"))?);
            }
            Ok(out)
        })?;
        let n = obs.len();
        let t: Vec<i64> = obs.iter().map(|o| o.t_ns).collect();
        let q: Vec<f64> = obs.iter().flat_map(|o| o.q_rad).collect();
        let d = PyDict::new(py);
        d.set_item("t_ns", t.into_pyarray(py))?;
        d.set_item("q_rad", shape2(q, n)?.into_pyarray(py))?;
        if obs.iter().all(|o| o.dq_radps.is_some()) {
            let dq: Vec<f64> = obs
                .iter()
                .flat_map(|o| o.dq_radps.unwrap_or_default())
                .collect();
            d.set_item("dq_radps", shape2(dq, n)?.into_pyarray(py))?;
        }
        if obs.iter().all(|o| o.pressures.is_some()) {
            let p: Vec<f64> = obs
                .iter()
                .flat_map(|o| o.pressures.unwrap_or_default())
                .flatten()
                .collect();
            let a = Array3::from_shape_vec((n, NUM_DOFS, 2), p)
                .map_err(|e| lbic_err(anyhow!("pressure array: {e}")))?;
            d.set_item("pressures", a.into_pyarray(py))?;
        }
        Ok(d)
    }

    /// Absolute joint angles of the rest posture, rad (4 values).
    fn rest_q_rad(&self) -> PyResult<[f64; 4]> {
        self.with(|p| Ok(p.rest_q_rad()))
    }

    /// Counters: `steps`, `clipped` (per DoF), `refused`.
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.with(|p| Ok(p.stats()))?;
        let d = PyDict::new(py);
        d.set_item("steps", s.steps)?;
        d.set_item("clipped", s.clipped.to_vec())?;
        d.set_item("refused", s.refused)?;
        Ok(d)
    }

    /// A short human-readable name.
    fn name(&self) -> PyResult<String> {
        self.with(|p| Ok(p.name()))
    }
}

fn py_cmd(u: &PyReadonlyArray1<'_, f64>) -> PyResult<[f64; NUM_DOFS]> {
    lib(command(u))
}

/// `v` (row-major, `n` rows of NUM_DOFS) as an (n, NUM_DOFS) array.
fn shape2(v: Vec<f64>, n: usize) -> PyResult<Array2<f64>> {
    shape2_of(v, n, NUM_DOFS)
}

fn shape2_of(v: Vec<f64>, n: usize, m: usize) -> PyResult<Array2<f64>> {
    Array2::from_shape_vec((n, m), v).map_err(|e| lbic_err(anyhow!("array of ({n}, {m}): {e}")))
}

/// The transfer functions of model set `set` (`"A"` or `"B"`), DoF0..DoF3, as JSON
/// `[{"num": [b0, ...], "den": [1, a1, ...], "delay": nd}, ...]` (y in rad, u in pressure
/// units, both deviations from rest, 100 Hz; `y_k = -a1 y_{k-1} - ... + b0 u_{k-1-nd} + ...`).
#[pyfunction]
fn transfer_functions(set: &str) -> PyResult<String> {
    let tfs = match set.to_ascii_uppercase().as_str() {
        "A" | "SETA" => lbic_control::presets::set_a(),
        "B" | "SETB" => lbic_control::presets::set_b(),
        other => return Err(lbic_err(anyhow!("model set `{other}` unknown (A, B)"))),
    };
    to_json(&tfs)
}

// ---------------------------------------------------------------------------------------
// Planner

/// One 3-vector field of a reference sample.
type SampleField = fn(&lbic_plan::RefSample) -> [f64; 3];

/// A penalised minimum-jerk interception reference from rest to `target` (world frame, m)
/// at `t_hit` s, back to rest, sampled at 100 Hz. `speed`: tangential racket speed at the
/// hit, m/s (default the configuration's); `config`: JSON of `PlanConfig` fields.
///
/// Returns a dict: `t_s` (N,), `q_rad`, `q_rel_rad`, `dq_radps`, `ddq_radps2`, `cyl` (N, 3;
/// cylinder `[theta rad, eta m, xi m]`), `dt_s`, `rest_q_rad` (3,), `t_hit_s`.
#[pyfunction]
#[pyo3(signature = (target, t_hit, speed=None, config=None))]
fn plan<'py>(
    py: Python<'py>,
    target: [f64; 3],
    t_hit: f64,
    speed: Option<f64>,
    config: Option<&str>,
) -> PyResult<Bound<'py, PyDict>> {
    let reference = lib((|| {
        if target.iter().chain([&t_hit]).any(|v| !v.is_finite()) {
            bail!("target and t_hit must be finite numbers");
        }
        let mut cfg: PlanConfig = parse_config(config, "planner config")?;
        if let Some(v) = speed {
            cfg.v_hit_mps = v;
        }
        let planner = Planner::new(cfg).context("invalid planner configuration")?;
        let [x, y, z] = target;
        let plan = planner
            .plan(&HitTarget {
                point_world_m: target,
                t_hit_s: t_hit,
            })
            .with_context(|| {
                format!("cannot plan an interception at ({x}, {y}, {z}) m, t = {t_hit} s")
            })?;
        Ok(plan.reference)
    })())?;
    let n = reference.len();
    let d = PyDict::new(py);
    let s = &reference.samples;
    d.set_item(
        "t_s",
        PyArray1::from_vec(py, s.iter().map(|r| r.t_s).collect()),
    )?;
    let cols: [(&str, SampleField); 5] = [
        ("q_rad", |r| r.q_rad),
        ("q_rel_rad", |r| r.q_rel_rad),
        ("dq_radps", |r| r.dq_radps),
        ("ddq_radps2", |r| r.ddq_radps2),
        ("cyl", |r| r.cyl),
    ];
    for (name, f) in cols {
        let v: Vec<f64> = s.iter().flat_map(f).collect();
        d.set_item(name, shape2_of(v, n, 3)?.into_pyarray(py))?;
    }
    d.set_item("dt_s", reference.dt_s)?;
    d.set_item(
        "rest_q_rad",
        PyArray1::from_slice(py, &reference.rest_q_rad),
    )?;
    d.set_item("t_hit_s", reference.t_hit_s)?;
    Ok(d)
}

// ---------------------------------------------------------------------------------------
// Pipeline stages (each returns JSON text of its outcome)

/// System identification (`lbic_experiments::sysid::run_sysid`); `config`: JSON of
/// `SysidConfig` fields. Returns `{plant, robot_time_s, steps, deviation_from_set_a, models,
/// report}`.
#[pyfunction]
#[pyo3(signature = (out, plant="sim", seed=0, config=None, quick=false, progress=None))]
fn sysid(
    py: Python<'_>,
    out: PathBuf,
    plant: &str,
    seed: u64,
    config: Option<&str>,
    quick: bool,
    progress: Option<Py<PyAny>>,
) -> PyResult<String> {
    let opts = lib((|| {
        Ok(SysidOptions {
            config: parse_config(config, "sysid config")?,
            quick,
            ..SysidOptions::new(out, plant_kind(plant)?, seed)
        })
    })())?;
    let reporter = PyProgress::new(progress);
    let r = py.detach(|| run_sysid(&opts, &reporter));
    let o = reporter.finish(r)?;
    to_json(&json!({
        "plant": o.plant_name,
        "robot_time_s": o.report.robot_time_s,
        "steps": o.report.steps,
        "deviation_from_set_a": o.deviations,
        "models": o.models,
        "report": o.report,
    }))
}

/// ILC labels (`lbic_experiments::ilc::run_ilc`); `labels`: JSON of `LabelConfig` fields.
/// Returns `{metrics, summaries, iterations}`.
#[pyfunction]
#[pyo3(signature = (
    out, plant="sim", nominal="sysid", seed=0, references=None, iterations=None, source=None,
    labels=None, data=None, jobs=0, progress=None
))]
#[allow(clippy::too_many_arguments)]
fn ilc(
    py: Python<'_>,
    out: PathBuf,
    plant: &str,
    nominal: &str,
    seed: u64,
    references: Option<usize>,
    iterations: Option<usize>,
    source: Option<&str>,
    labels: Option<&str>,
    data: Option<PathBuf>,
    jobs: usize,
    progress: Option<Py<PyAny>>,
) -> PyResult<String> {
    let opts = lib((|| {
        let source: Option<ReferenceSource> = match source {
            Some(s) => Some(serde_enum(
                s,
                "reference source",
                "recorded, launcher, online",
            )?),
            None => None,
        };
        Ok(IlcOptions {
            labels: parse_config::<LabelConfig>(labels, "label config")?,
            references,
            iterations,
            source,
            data,
            jobs,
            ..IlcOptions::new(out, plant_kind(plant)?, NominalSpec::parse(nominal), seed)
        })
    })())?;
    let reporter = PyProgress::new(progress);
    let r = py.detach(|| run_ilc(&opts, &reporter));
    let o = reporter.finish(r)?;
    to_json(&json!({
        "metrics": o.metrics,
        "summaries": o.summaries,
        "iterations": o.iterations,
    }))
}

/// CNN training (`lbic_experiments::train::run_train`); `None` keeps the paper's value.
/// Returns `{candidates, chosen, history, skipped, windows, synthetic}`.
#[pyfunction]
#[pyo3(signature = (
    data, out, seed=0, kernel_heights=None, losses=None, learning_rates=None, lr_decays=None,
    epochs=None, patience=None, batch_references=None, synthetic=false, progress=None
))]
#[allow(clippy::too_many_arguments)]
fn train(
    py: Python<'_>,
    data: PathBuf,
    out: PathBuf,
    seed: u64,
    kernel_heights: Option<Vec<usize>>,
    losses: Option<Vec<String>>,
    learning_rates: Option<Vec<f64>>,
    lr_decays: Option<Vec<f64>>,
    epochs: Option<usize>,
    patience: Option<usize>,
    batch_references: Option<usize>,
    synthetic: bool,
    progress: Option<Py<PyAny>>,
) -> PyResult<String> {
    let opts = lib((|| {
        let mut o = TrainOptions::new(data, out, seed);
        if let Some(v) = kernel_heights {
            o.kernel_heights = v;
        }
        if let Some(v) = losses {
            o.losses = v.iter().map(|s| parse_loss(s)).collect::<Result<_>>()?;
        }
        if let Some(v) = learning_rates {
            o.learning_rates = v;
        }
        if let Some(v) = lr_decays {
            o.lr_decays = v;
        }
        o.epochs = epochs.unwrap_or(o.epochs);
        o.patience = patience.unwrap_or(o.patience);
        o.batch_references = batch_references.unwrap_or(o.batch_references);
        o.synthetic = synthetic;
        Ok(o)
    })())?;
    let reporter = PyProgress::new(progress);
    let r = py.detach(|| run_train(&opts, &reporter));
    let o = reporter.finish(r)?;
    let skipped: Vec<Value> = o
        .skipped
        .iter()
        .map(|s| match s {
            Skipped::Diverged { what, epoch } => {
                json!({"reason": "diverged", "what": what, "epoch": epoch})
            }
        })
        .collect();
    to_json(&json!({
        "candidates": o.candidates,
        "chosen": o.chosen,
        "history": o.history,
        "skipped": skipped,
        "windows": o.windows,
        "synthetic": o.synthetic,
    }))
}

/// Evaluation of ILC, feedforward only and LBIC (`lbic_experiments::evaluate::run_evaluate`).
/// Returns the stage's metrics (DIR/metrics.json).
#[pyfunction]
#[pyo3(signature = (data, policy, out, plant=None, progress=None))]
fn evaluate(
    py: Python<'_>,
    data: PathBuf,
    policy: PathBuf,
    out: PathBuf,
    plant: Option<&str>,
    progress: Option<Py<PyAny>>,
) -> PyResult<String> {
    let opts = lib((|| {
        Ok(EvaluateOptions {
            plant: plant.map(plant_kind).transpose()?,
            ..EvaluateOptions::new(data, policy, out)
        })
    })())?;
    let reporter = PyProgress::new(progress);
    let r = py.detach(|| run_evaluate(&opts, &reporter));
    let o = reporter.finish(r)?;
    to_json(&o.metrics)
}

/// Interception trials through the online loop (`lbic_experiments::intercept::run_intercept`);
/// `round`: JSON of `RoundConfig` fields; `scene`: JSON of `Scene` fields (arm, table,
/// flight, launcher). Returns `{metrics, rows, config}`.
#[pyfunction]
#[pyo3(signature = (
    out, policy=None, trials=1, seed=0, realtime=false, feedforward="cnn", launcher="fixed",
    plant="sim", fig_trial=None, fresh=false, round=None, shm=None, shm_keep=false,
    progress=None, scene=None
))]
#[allow(clippy::too_many_arguments)]
fn intercept(
    py: Python<'_>,
    out: PathBuf,
    policy: Option<PathBuf>,
    trials: u64,
    seed: u64,
    realtime: bool,
    feedforward: &str,
    launcher: &str,
    plant: &str,
    fig_trial: Option<u64>,
    fresh: bool,
    round: Option<&str>,
    shm: Option<&str>,
    shm_keep: bool,
    progress: Option<Py<PyAny>>,
    scene: Option<&str>,
) -> PyResult<String> {
    let opts = lib((|| {
        let shm = match shm {
            Some(name) => Some(lbic_runtime::ShmName::new(name)?),
            None => None,
        };
        Ok(InterceptOptions {
            policy,
            trials,
            out,
            seed,
            realtime,
            feedforward: serde_enum(feedforward, "feedforward", "cnn, inverse, zero")?,
            launcher: serde_enum(
                launcher,
                "launcher",
                "fixed, spread, no-spin, no-spin-1200, backspin, topspin",
            )?,
            plant: plant_kind(plant)?,
            fig_trial,
            fresh,
            round: parse_config(round, "round config")?,
            scene: parse_scene(scene)?,
            shm,
            shm_keep,
            robot: None,
        })
    })())?;
    let reporter = PyProgress::new(progress);
    let r = py.detach(|| run_intercept(&opts, &reporter));
    let o = reporter.finish(r)?;
    to_json(&json!({
        "metrics": o.metrics,
        "rows": o.rows,
        "config": o.config,
    }))
}

/// The whole reproduction (`lbic_experiments::reproduce::run_reproduce`). Returns
/// `{metrics, settings}` (metrics: DIR/metrics.json).
#[pyfunction]
#[pyo3(signature = (
    out, seed=0, quick=false, trials=None, realtime_rounds=None, source="online", fresh=false,
    progress=None, scene=None
))]
#[allow(clippy::too_many_arguments)]
fn reproduce(
    py: Python<'_>,
    out: PathBuf,
    seed: u64,
    quick: bool,
    trials: Option<u64>,
    realtime_rounds: Option<u64>,
    source: &str,
    fresh: bool,
    progress: Option<Py<PyAny>>,
    scene: Option<&str>,
) -> PyResult<String> {
    let opts = lib((|| {
        Ok(ReproduceOptions {
            quick,
            trials,
            realtime_rounds,
            source: serde_enum(source, "reference source", "recorded, launcher, online")?,
            fresh,
            scene: parse_scene(scene)?,
            ..ReproduceOptions::new(out, seed)
        })
    })())?;
    let reporter = PyProgress::new(progress);
    let r = py.detach(|| run_reproduce(&opts, &reporter));
    let o = reporter.finish(r)?;
    to_json(&json!({
        "metrics": o.metrics,
        "settings": o.settings,
    }))
}

// ---------------------------------------------------------------------------------------
// The ball world and launcher

/// One simulated ball of the ball world (`lbic_sim::ballworld::simulate_ball`): ball
/// `index` of the master seed `seed` (the same ball the interception trials of that seed
/// play as trial `index`), launched by the `launcher` setting (`"fixed"` or `"spread"`),
/// flying without racket. `params`: JSON of `BallWorldParams` fields (launcher, truth,
/// vision), replacing the setting's.
///
/// Returns a dict: `launch` (`p`, `v`, `w`: 3 values each, m, m/s, rad/s), `t_s` (N,),
/// `p_m` (N, 3), `v_mps` (N, 3) of the true flight at 1 ms, `events` (per contact: `kind`
/// table/net/floor/racket, `t_s`, `p_m`, `v_before_mps`, `v_after_mps`), `measurements`
/// (`t_s`, `available_s` (M,), `p_m` (M, 3): what the cameras saw), `playable` (its first
/// contact is the robot's half of the table) and `apex` (`t_s`, `p_m`, `v_mps` of the apex
/// after the first bounce, or None).
#[pyfunction]
#[pyo3(signature = (seed=0, index=0, launcher="fixed", params=None))]
fn simulate_ball<'py>(
    py: Python<'py>,
    seed: u64,
    index: u64,
    launcher: &str,
    params: Option<&str>,
) -> PyResult<Bound<'py, PyDict>> {
    let ball = lib((|| {
        let kind: lbic_experiments::intercept::LauncherKind = serde_enum(
            launcher,
            "launcher",
            "fixed, spread, no-spin, no-spin-1200, backspin, topspin",
        )?;
        let p = match params {
            Some(text) => serde_json::from_str(text).context("parsing ball world params")?,
            None => lbic_sim::ballworld::BallWorldParams {
                launcher: lbic_experiments::intercept::launcher(kind),
                ..Default::default()
            },
        };
        lbic_sim::ballworld::simulate_ball(&p, seed, index, None)
            .map_err(|e| anyhow!("ball world: {e}"))
    })())?;
    let v3 = |v: &nalgebra::Vector3<f64>| [v.x, v.y, v.z];
    let d = PyDict::new(py);
    let launch = PyDict::new(py);
    launch.set_item("p", v3(&ball.launch.p))?;
    launch.set_item("v", v3(&ball.launch.v))?;
    launch.set_item("w", v3(&ball.launch.w))?;
    d.set_item("launch", launch)?;
    let s = &ball.truth.samples;
    let n = s.len();
    d.set_item(
        "t_s",
        PyArray1::from_vec(py, s.iter().map(|x| x.0).collect()),
    )?;
    let p: Vec<f64> = s.iter().flat_map(|x| v3(&x.1.p)).collect();
    let v: Vec<f64> = s.iter().flat_map(|x| v3(&x.1.v)).collect();
    d.set_item("p_m", shape2_of(p, n, 3)?.into_pyarray(py))?;
    d.set_item("v_mps", shape2_of(v, n, 3)?.into_pyarray(py))?;
    let events = pyo3::types::PyList::empty(py);
    for e in &ball.truth.events {
        let ev = PyDict::new(py);
        let kind = match e.kind {
            lbic_ball::contact::ContactKind::Table => "table",
            lbic_ball::contact::ContactKind::Net => "net",
            lbic_ball::contact::ContactKind::Floor => "floor",
            lbic_ball::contact::ContactKind::Racket => "racket",
        };
        ev.set_item("kind", kind)?;
        ev.set_item("t_s", e.t_s)?;
        ev.set_item("p_m", v3(&e.before.p))?;
        ev.set_item("v_before_mps", v3(&e.before.v))?;
        ev.set_item("v_after_mps", v3(&e.after.v))?;
        events.append(ev)?;
    }
    d.set_item("events", events)?;
    let m = &ball.measurements;
    let meas = PyDict::new(py);
    meas.set_item(
        "t_s",
        PyArray1::from_vec(py, m.iter().map(|x| x.t_s).collect()),
    )?;
    meas.set_item(
        "available_s",
        PyArray1::from_vec(py, m.iter().map(|x| x.available_s).collect()),
    )?;
    let mp: Vec<f64> = m.iter().flat_map(|x| x.p_m).collect();
    meas.set_item("p_m", shape2_of(mp, m.len(), 3)?.into_pyarray(py))?;
    d.set_item("measurements", meas)?;
    d.set_item("playable", ball.truth.first_contact_on_robot_half())?;
    match ball.truth.apex_after_first_bounce() {
        Some((t, st)) => {
            let a = PyDict::new(py);
            a.set_item("t_s", t)?;
            a.set_item("p_m", v3(&st.p))?;
            a.set_item("v_mps", v3(&st.v))?;
            d.set_item("apex", a)?;
        }
        None => d.set_item("apex", py.None())?,
    }
    Ok(d)
}

// ---------------------------------------------------------------------------------------
// The lab's RL task (the Gymnasium environment's core)

/// The lab's "HYSR one ball" task on the simulated arm and ball world
/// (`lbic_sim::hysr::HysrEnv`): the core of the Gymnasium environment
/// `lbic/HysrOneBall-v0` (python/lbic/envs.py). `config`: JSON of `HysrConfig` fields.
#[pyclass(name = "HysrEnv", module = "lbic._native")]
struct PyHysrEnv {
    inner: HysrEnv,
}

/// A step's outcome: `(obs float32 (22,), reward, terminated, truncated, summary JSON | None)`.
type PyStep<'py> = (Bound<'py, PyArray1<f32>>, f64, bool, bool, Option<String>);

fn obs32<'py>(py: Python<'py>, o: &[f64; OBS_DIM]) -> Bound<'py, PyArray1<f32>> {
    let v: Vec<f32> = o.iter().map(|x| *x as f32).collect();
    PyArray1::from_vec(py, v)
}

/// An action of ACTION_DIM numbers from a float32 or float64 NumPy array (or any sequence).
fn action_of(a: &Bound<'_, PyAny>) -> Result<[f64; ACTION_DIM]> {
    let mut out = [0.0; ACTION_DIM];
    let fill = |out: &mut [f64; ACTION_DIM], it: &mut dyn ExactSizeIterator<Item = f64>| {
        if it.len() != ACTION_DIM {
            bail!(
                "the action must hold {ACTION_DIM} numbers, got {}",
                it.len()
            );
        }
        for (o, v) in out.iter_mut().zip(it) {
            *o = v;
        }
        Ok(())
    };
    if let Ok(x) = a.cast::<PyArray1<f32>>() {
        let r = x.readonly();
        let view = r.as_array();
        fill(&mut out, &mut view.iter().map(|v| f64::from(*v)))?;
    } else if let Ok(x) = a.cast::<PyArray1<f64>>() {
        let r = x.readonly();
        let view = r.as_array();
        fill(&mut out, &mut view.iter().copied())?;
    } else {
        let v: Vec<f64> = a
            .extract()
            .map_err(|e| anyhow!("the action must be {ACTION_DIM} numbers: {e}"))?;
        fill(&mut out, &mut v.into_iter())?;
    }
    Ok(out)
}

#[pymethods]
impl PyHysrEnv {
    #[new]
    #[pyo3(signature = (config=None, seed=0))]
    fn new(config: Option<&str>, seed: u64) -> PyResult<Self> {
        let cfg: HysrConfig = lib(parse_config(config, "hysr config"))?;
        Ok(Self {
            inner: lib(HysrEnv::new(cfg, seed))?,
        })
    }

    /// Starts an episode (`seed`: restart from it; None: the next ball); the first observation.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let o = lib(self.inner.reset(seed))?;
        Ok(obs32(py, &o))
    }

    /// One agent step: `(obs, reward, terminated, truncated, summary JSON or None)`.
    fn step<'py>(&mut self, py: Python<'py>, action: &Bound<'py, PyAny>) -> PyResult<PyStep<'py>> {
        let a = lib(action_of(action))?;
        let StepOutcome {
            obs,
            reward,
            terminated,
            truncated,
            summary,
        } = lib(self.inner.step(&a))?;
        let summary = match summary {
            Some(s) => Some(to_json(&s)?),
            None => None,
        };
        Ok((obs32(py, &obs), reward, terminated, truncated, summary))
    }

    /// `(low, high)` of the observation (float32, 22 each).
    fn observation_bounds<'py>(
        &self,
        py: Python<'py>,
    ) -> (Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>) {
        let (lo, hi) = lbic_sim::hysr::observation_bounds(self.inner.config());
        (obs32(py, &lo), obs32(py, &hi))
    }

    /// The resolved configuration as JSON.
    fn config(&self) -> PyResult<String> {
        to_json(self.inner.config())
    }

    /// The muscles' pressure limits as JSON (`ago_min`, `ago_max`, `ant_min`, `ant_max`, anchors).
    fn pressure_limits(&self) -> PyResult<String> {
        to_json(self.inner.pressure_limits())
    }
}

/// The lab's reward (`lbic_sim::hysr::reward`): `min_racket_m` not None (no racket
/// contact) gives `-min_racket_m`; None gives `max(1 - (min_target_m / c)^0.75, cap)` (cap
/// when `min_target_m` is None).
#[pyfunction]
#[pyo3(signature = (min_racket_m, min_target_m, c=3.0, cap=-0.2))]
fn hysr_reward(min_racket_m: Option<f64>, min_target_m: Option<f64>, c: f64, cap: f64) -> f64 {
    lbic_sim::hysr::reward(min_racket_m, min_target_m, c, cap)
}

/// One incremental action step on the normalised pressures
/// (`lbic_sim::hysr::next_normalised`).
#[pyfunction]
#[pyo3(signature = (x, action, pressure_change_range=900.0))]
fn hysr_next_normalised(
    x: [f64; ACTION_DIM],
    action: [f64; ACTION_DIM],
    pressure_change_range: f64,
) -> [f64; ACTION_DIM] {
    lbic_sim::hysr::next_normalised(&x, &action, pressure_change_range)
}

// ---------------------------------------------------------------------------------------
// The trained policy

/// The feedforward of the policy saved in `policy_dir` (policy.safetensors + policy.json)
/// for the reference `y_rel_rad` (shape (N, 3): DoF0-2 angles relative to rest, rad, one row
/// per 10 ms): shape (N, 4), pressure units (DoF3 zero), as the pipeline computes it
/// (`lbic_policy::Policy::feedforward`).
#[pyfunction]
fn policy_feedforward<'py>(
    py: Python<'py>,
    policy_dir: PathBuf,
    y_rel_rad: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let y = y_rel_rad.as_array();
    if y.ncols() != 3 {
        return Err(lbic_err(anyhow!(
            "y_rel_rad must have shape (N, 3), got {:?}",
            y.shape()
        )));
    }
    let rows: Vec<[f64; 3]> = y.rows().into_iter().map(|r| [r[0], r[1], r[2]]).collect();
    let u = lib((|| {
        let policy = lbic_policy::Policy::load(&policy_dir)
            .with_context(|| format!("loading the policy in {}", policy_dir.display()))?;
        Ok(policy.feedforward(&rows)?)
    })())?;
    let n = u.len();
    let flat: Vec<f64> = u.into_iter().flatten().collect();
    Ok(shape2(flat, n)?.into_pyarray(py))
}

/// The module `lbic._native`.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("LbicError", m.py().get_type::<LbicError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<PyPlant>()?;
    m.add_class::<PyHysrEnv>()?;
    m.add_function(wrap_pyfunction!(simulate_ball, m)?)?;
    m.add_function(wrap_pyfunction!(policy_feedforward, m)?)?;
    m.add_function(wrap_pyfunction!(hysr_reward, m)?)?;
    m.add_function(wrap_pyfunction!(hysr_next_normalised, m)?)?;
    m.add_function(wrap_pyfunction!(transfer_functions, m)?)?;
    m.add_function(wrap_pyfunction!(plan, m)?)?;
    m.add_function(wrap_pyfunction!(sysid, m)?)?;
    m.add_function(wrap_pyfunction!(ilc, m)?)?;
    m.add_function(wrap_pyfunction!(train, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(intercept, m)?)?;
    m.add_function(wrap_pyfunction!(reproduce, m)?)?;
    Ok(())
}
