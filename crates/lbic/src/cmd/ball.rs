//! `lbic ball`: the table-impact fit and the EKF apex prediction on recorded or
//! simulated ball trajectories (any CSV layout of `../shared/data`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use lbic_ball::impact_fit::{FitOptions, FitReport, Regularisation, fit_impact_per_set};
use lbic_ball::offline::{PredictOptions, predict_apex};
use lbic_ball::{Trajectory, load_dir, load_trajectory};

/// Ball tools: fit the table-impact model, predict the interception point.
#[derive(Debug, Args)]
pub struct BallArgs {
    #[command(subcommand)]
    pub command: BallCommand,
}

/// The `lbic ball` subcommands.
#[derive(Debug, Subcommand)]
pub enum BallCommand {
    FitImpact(FitImpactArgs),
    Predict(PredictArgs),
    Evaluate(EvaluateArgs),
}

/// Evaluate the interception-point prediction on recorded sets. For every arc of every
/// set (grouped by folder and launcher setting), the apex after the bounce is predicted
/// from the data up to the bounce and --horizons-s before it, and compared with the apex
/// the data shows; recordings that end at or just after the bounce score the predicted
/// bounce point (and the recorded samples after the bounce). The model's parameters come
/// from three protocols: leave_one_out (fitted on the other arcs of the set), other_sets
/// (fitted on the other sets only) and defaults. Models: `linear` (the EKF with the
/// linear impact Gamma, today's interception loop) and `spin` (spin from the arc's
/// curvature, Magnus flight, physical bounce with friction; docs/ball-spin.md).
/// Writes table.json/.csv (median, p90, max per set, model, protocol, target and
/// horizon), arcs.csv (every prediction), evaluation.json (all of it, with the fitted
/// parameters) and evaluation.png (error against prediction time; top and side views of
/// a few arcs with their predictions); prints the apex rows on stderr.
#[derive(Debug, Args)]
pub struct EvaluateArgs {
    /// Folders (searched recursively for CSV files) or CSV files.
    #[arg(long, required = true, num_args = 1..)]
    pub data: Vec<PathBuf>,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Models to evaluate.
    #[arg(long, value_delimiter = ',', default_value = "linear,spin")]
    pub models: Vec<String>,
    /// Prediction times before the bounce, s.
    #[arg(long, value_delimiter = ',', default_value = "0,0.1,0.2")]
    pub horizons_s: Vec<f64>,
    /// Sample rate for files without time stamps (launcher_2019), Hz (default: 1/0.0109 s).
    #[arg(long)]
    pub rate_hz: Option<f64>,
    /// Physics of the spin model: `grip` (the default: lift saturating with the spin,
    /// C_L = S / (1 + 2 S); the ball grips the table with a tangential restitution; the
    /// table's tilt across the flight fitted; each arc's own drag) or `rigid` (linear
    /// Magnus with km fitted, rolling bounce, level table, the training arcs' median
    /// drag). docs/ball-spin.md.
    #[arg(long, default_value = "grip")]
    pub spin_physics: String,
}

/// Fit the linear table-impact model v+ = Gamma v- by least squares. Each trajectory is
/// segmented at its bounce, the velocities just before and after are estimated from
/// ballistic arcs fitted on each side, and Gamma is solved per data set (recorded sets
/// have their own frames and launcher spins, so they are never pooled). By default the
/// fit is regularised towards a physical diagonal prior (one launcher setting gives
/// nearly collinear velocities, so plain least squares is ill-conditioned); the plain
/// fit's conditioning is reported beside it. Prints a summary on stderr and the full
/// fits (Gamma, residuals, singular values, every bounce) as JSON on stdout or --out.
#[derive(Debug, Args)]
// Negative numbers are values ("--t-hit -1" gets the range error, not "unexpected argument").
#[command(allow_negative_numbers = true)]
pub struct FitImpactArgs {
    /// Folders (searched recursively for CSV files) or CSV files.
    #[arg(long, required = true, num_args = 1..)]
    pub data: Vec<PathBuf>,
    /// Sample rate for files without time stamps (launcher_2019), Hz (default: 1/0.0109 s).
    #[arg(long)]
    pub rate_hz: Option<f64>,
    /// Plain least squares, without the regularisation towards the diagonal prior.
    #[arg(long)]
    pub plain: bool,
    /// Write the JSON here (atomically) instead of standard output.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Run the ball EKF on a recorded trajectory up to --until-s seconds after its first
/// sample and predict the apex after the first table bounce (the paper's interception
/// point) by rolling the motion and impact models forward. Prints
/// {"apex_m": [x, y, z], "t_apex_s": t, ...} as JSON, in the file's frame and clock.
#[derive(Debug, Args)]
// Negative numbers are values ("--t-hit -1" gets the range error, not "unexpected argument").
#[command(allow_negative_numbers = true)]
pub struct PredictArgs {
    /// Trajectory CSV (aimy_2023, launcher_2019, robot_ball_2022 layouts).
    #[arg(long)]
    pub input: PathBuf,
    /// Use measurements up to this many seconds after the first sample (default: all).
    #[arg(long)]
    pub until_s: Option<f64>,
    /// Sample rate for files without time stamps, Hz.
    #[arg(long)]
    pub rate_hz: Option<f64>,
    /// Gamma to use: a JSON file from `lbic ball fit-impact` (the fit of the set this file
    /// belongs to, or the only fit in it) or a 3x3 row-major JSON array. Default: FACTS'
    /// Gamma rotated to the flight direction.
    #[arg(long)]
    pub gamma: Option<PathBuf>,
}

/// Runs `lbic ball`.
pub fn run(args: &BallArgs) -> Result<()> {
    match &args.command {
        BallCommand::FitImpact(a) => fit(a),
        BallCommand::Predict(a) => predict(a),
        BallCommand::Evaluate(a) => evaluate(a),
    }
}

fn load_all(paths: &[PathBuf], rate_hz: Option<f64>) -> Result<Vec<Trajectory>> {
    let mut out = Vec::new();
    for p in paths {
        if p.is_dir() {
            let (ts, skipped) =
                load_dir(p, rate_hz).with_context(|| format!("reading {}", p.display()))?;
            for (f, why) in skipped {
                eprintln!("skipped {f}: {why}");
            }
            out.extend(ts);
        } else {
            out.push(
                load_trajectory(p, rate_hz).with_context(|| format!("reading {}", p.display()))?,
            );
        }
    }
    if out.is_empty() {
        bail!("no ball trajectories found in {paths:?}");
    }
    Ok(out)
}

fn fit(a: &FitImpactArgs) -> Result<()> {
    let trajectories = load_all(&a.data, a.rate_hz)?;
    let n = trajectories.len();
    let opts = FitOptions {
        regularisation: if a.plain {
            None
        } else {
            Some(Regularisation::default())
        },
        ..FitOptions::default()
    };
    let plain_opts = FitOptions {
        regularisation: None,
        ..opts
    };
    let fits = fit_impact_per_set(trajectories.clone(), &opts);
    let plain = fit_impact_per_set(trajectories, &plain_opts);
    let mut json = serde_json::Map::new();
    let mut failures = Vec::new();
    eprintln!("{n} trajectories, {} data sets", fits.len());
    for (set, r) in &fits {
        match r {
            Ok(f) => {
                let plain_cond = plain
                    .get(set)
                    .and_then(|p| p.as_ref().ok())
                    .map(|p| p.condition_number);
                eprintln!(
                    "{set}: {} bounces used, {} skipped; residual rms {:.3} m/s; plain LS condition number {}",
                    f.used,
                    f.skipped.len(),
                    f.residual_rms_norm_mps,
                    plain_cond.map_or("n/a".into(), |c| format!("{c:.0}"))
                );
                for row in &f.gamma {
                    eprintln!("    [{:8.4} {:8.4} {:8.4}]", row[0], row[1], row[2]);
                }
                let mut v = serde_json::to_value(f)?;
                if let (Some(obj), Some(c)) = (v.as_object_mut(), plain_cond) {
                    obj.insert("plain_condition_number".into(), c.into());
                }
                json.insert(set.clone(), v);
            }
            Err(e) => {
                eprintln!("{set}: no fit: {e}");
                failures.push(format!("{set}: {e}"));
                json.insert(set.clone(), serde_json::json!({ "error": e.to_string() }));
            }
        }
    }
    if failures.len() == fits.len() {
        // Nothing to write: a file without any Gamma would only fail later in `predict`.
        bail!(
            "no impact model could be fitted from {paths}: {}",
            failures.join("; "),
            paths = a
                .data
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let text = serde_json::to_string_pretty(&serde_json::Value::Object(json))?;
    match &a.out {
        // The error of `write_atomic` names the file.
        Some(p) => lbic_core::fsio::write_atomic(p, text.as_bytes())?,
        None => crate::emit(&text)?,
    }
    Ok(())
}

/// Reads a Gamma from a fit-impact JSON (choosing the fit of `set`, or the only one) or a 3x3 array.
fn load_gamma(path: &Path, set: &str) -> Result<[[f64; 3]; 3]> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    if let Ok(g) = serde_json::from_value::<[[f64; 3]; 3]>(v.clone()) {
        return Ok(g);
    }
    let fits: BTreeMap<String, serde_json::Value> =
        serde_json::from_value(v).with_context(|| {
            format!(
                "{}: neither a 3x3 array nor a fit-impact result",
                path.display()
            )
        })?;
    let (name, chosen) = match fits.get_key_value(set) {
        Some(f) => f,
        None if fits.len() == 1 => fits.iter().next().context("empty fit file")?,
        None => bail!(
            "{} holds fits of {:?} but none of this file's set `{set}`",
            path.display(),
            fits.keys().collect::<Vec<_>>()
        ),
    };
    if let Some(e) = chosen.get("error") {
        bail!(
            "{}: `lbic ball fit-impact` could not fit `{name}` ({}): no Gamma to use",
            path.display(),
            e.as_str().unwrap_or("no reason given")
        );
    }
    let report: FitReport = serde_json::from_value(chosen.clone()).with_context(|| {
        format!(
            "{}: the fit of `{name}` is not a valid fit report",
            path.display()
        )
    })?;
    Ok(report.gamma)
}

fn predict(a: &PredictArgs) -> Result<()> {
    let tr = load_trajectory(&a.input, a.rate_hz)
        .with_context(|| format!("reading {}", a.input.display()))?;
    let mut opts = PredictOptions::default();
    if let Some(g) = &a.gamma {
        let set = lbic_ball::data::set_name(&tr);
        opts.gamma = Some(load_gamma(g, &set)?);
    }
    let until = a.until_s.unwrap_or(f64::INFINITY);
    if until.is_nan() {
        bail!("--until-s must be a number");
    }
    let p = predict_apex(&tr, until, &opts)
        .with_context(|| format!("predicting the apex of {}", a.input.display()))?;
    let d = tr.dropped;
    if d.total() > 0 {
        eprintln!(
            "note: {}: {} rows dropped while loading ({} with a NaN/inf time, {} with a NaN/inf position, {} with a time not after the previous one); the filter never saw them",
            a.input.display(),
            d.total(),
            d.non_finite_time,
            d.non_finite_position,
            d.time_not_increasing
        );
    }
    let json = serde_json::json!({
        "apex_m": p.apex_m,
        "t_apex_s": p.t_apex_s,
        "t_apex_from_first_sample_s": p.t_apex_rel_s,
        "t_last_measurement_s": p.t_last_s,
        "bounce_plane_z_m": p.bounce_plane_z_m,
        "measurements": p.counts,
        "dropped_by_loader": d,
        "prediction": p.detail,
    });
    crate::emit(&serde_json::to_string_pretty(&json)?)?;
    Ok(())
}

fn evaluate(a: &EvaluateArgs) -> Result<()> {
    use lbic_ball::evaluate::{EvalOptions, ModelKind, Protocol, Target, arcs_csv, table_csv};
    let mut models = Vec::new();
    for m in &a.models {
        models.push(match m.trim() {
            "linear" => ModelKind::Linear,
            "spin" => ModelKind::Spin,
            other => bail!("--models: unknown model `{other}` (linear, spin)"),
        });
    }
    if a.horizons_s
        .iter()
        .any(|h| !(h.is_finite() && (0.0..=0.5).contains(h)))
    {
        bail!(
            "--horizons-s: every horizon must be in [0, 0.5] s, got {:?}",
            a.horizons_s
        );
    }
    let trajectories = load_all(&a.data, a.rate_hz)?;
    eprintln!("{} trajectories", trajectories.len());
    let opts = EvalOptions {
        horizons_s: a.horizons_s.clone(),
        models,
        ..EvalOptions::default()
    };
    let opts = match a.spin_physics.trim() {
        "grip" => opts,
        "rigid" => opts.with_rigid_spin(),
        other => bail!("--spin-physics: unknown physics `{other}` (grip, rigid)"),
    };
    let started = std::time::Instant::now();
    let ev = lbic_ball::evaluate::evaluate(trajectories, &opts, &|m: &str| {
        eprintln!("[{:6.1} s] {m}", started.elapsed().as_secs_f64())
    });
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let w =
        |name: &str, text: &str| lbic_core::fsio::write_atomic(&a.out.join(name), text.as_bytes());
    w("evaluation.json", &serde_json::to_string_pretty(&ev)?)?;
    w("table.json", &serde_json::to_string_pretty(&ev.table)?)?;
    w("table.csv", &table_csv(&ev.table))?;
    w("arcs.csv", &arcs_csv(&ev.arcs))?;
    for r in &ev.table {
        if r.target == Target::Apex || r.horizon_s > 0.05 {
            eprintln!("{}", r.line());
        }
    }
    figure(&a.out.join("evaluation.png"), &ev, Protocol::LeaveOneOut)?;
    eprintln!("wrote {}", a.out.display());
    Ok(())
}

/// Error against prediction time (apex, leave-one-out; one line per set and model) and
/// the top and side views of the example arcs.
fn figure(
    path: &Path,
    ev: &lbic_ball::evaluate::Evaluation,
    protocol: lbic_ball::evaluate::Protocol,
) -> Result<()> {
    use crate::plot::{self, Panel, Series, Style};
    use lbic_ball::evaluate::Target;
    let mut err_series = Vec::new();
    let mut keys: Vec<(String, lbic_ball::evaluate::ModelKind)> = ev
        .table
        .iter()
        .filter(|r| r.target == Target::Apex && r.protocol == protocol && r.n > 0)
        .map(|r| (r.set.clone(), r.model))
        .collect();
    keys.dedup();
    for (color, (set, model)) in keys.iter().enumerate() {
        let rows: Vec<_> = ev
            .table
            .iter()
            .filter(|r| {
                r.target == Target::Apex
                    && r.protocol == protocol
                    && &r.set == set
                    && r.model == *model
            })
            .collect();
        let xs: Vec<f64> = rows.iter().map(|r| -r.horizon_s).collect();
        let ys: Vec<f64> = rows.iter().map(|r| r.median_m * 100.0).collect();
        let style = if model.name() == "spin" {
            Style::Line
        } else {
            Style::Dashed
        };
        let label = format!("{} {}", set.rsplit('/').next().unwrap_or(set), model.name());
        err_series.push(Series::new(&label, &xs, &ys, style, color / 2));
        err_series.push(Series::new("", &xs, &ys, Style::Points, color / 2));
    }
    let mut panels = vec![Panel {
        title: format!(
            "apex error (median, {}) vs prediction time",
            protocol.name()
        ),
        x_label: "prediction time relative to the bounce (s)".into(),
        y_label: "median apex error (cm)".into(),
        log_x: false,
        series: err_series,
    }];
    let mut top = Vec::new();
    let mut side = Vec::new();
    for (k, e) in ev.examples.iter().enumerate() {
        let c = k % 6;
        // Side view: distance along the flight from the first sample vs height.
        let o = e.recorded_m.first().copied().unwrap_or([0.0; 3]);
        let along = |p: &[f64; 3]| ((p[0] - o[0]).powi(2) + (p[1] - o[1]).powi(2)).sqrt();
        let name = Path::new(&e.source)
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default();
        let rx: Vec<f64> = e.recorded_m.iter().map(|p| p[0]).collect();
        let ry: Vec<f64> = e.recorded_m.iter().map(|p| p[1]).collect();
        let px: Vec<f64> = e.predicted_m.iter().map(|p| p[0]).collect();
        let py: Vec<f64> = e.predicted_m.iter().map(|p| p[1]).collect();
        top.push(Series::new(
            &format!("{name} recorded"),
            &rx,
            &ry,
            Style::Points,
            c,
        ));
        top.push(Series::new(
            &format!("{} prediction", e.model.name()),
            &px,
            &py,
            Style::Line,
            c,
        ));
        let ra: Vec<f64> = e.recorded_m.iter().map(along).collect();
        let rz: Vec<f64> = e.recorded_m.iter().map(|p| p[2]).collect();
        let pa: Vec<f64> = e.predicted_m.iter().map(along).collect();
        let pz: Vec<f64> = e.predicted_m.iter().map(|p| p[2]).collect();
        side.push(Series::new("", &ra, &rz, Style::Points, c));
        side.push(Series::new("", &pa, &pz, Style::Line, c));
    }
    let h = ev.examples.first().map_or(0.2, |e| e.horizon_s);
    panels.push(Panel {
        title: format!(
            "top view: recorded (points), predicted from {h} s before the bounce (lines)"
        ),
        x_label: "x (m)".into(),
        y_label: "y (m)".into(),
        log_x: false,
        series: top,
    });
    panels.push(Panel {
        title: "side view".into(),
        x_label: "horizontal distance from the first sample (m)".into(),
        y_label: "z (m)".into(),
        log_x: false,
        series: side,
    });
    plot::save_grid(path, "lbic ball evaluate", &panels, 3, 1, (1000, 420))
}
