//! `lbic evaluate`: eq. (8) tracking errors of ILC (u* replayed), the CNN feedforward alone
//! and LBIC (CNN feedforward + PID) on every train and validation reference, with the
//! paper's Fig. 4 and Fig. 5.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;
use lbic_control::tracking::{TrackingConfig, TrackingMode, TrackingRun, replay, run_tracking};
use lbic_core::fsio::write_atomic;
use lbic_policy::Policy;
use serde::Serialize;

use crate::cmd::sysid::{PlantKind, make_plant};
use crate::cmd::train::{DataRef, DataSet, load_data};
use crate::plot::{self, Panel, Series, Style};
use crate::progress;

/// Evaluate ILC, feedforward only and LBIC (feedforward + PID) on every reference.
///
/// For every reference of the data set, on a fresh plant of the
/// reference's seed, run (a) the ILC input u* replayed open loop, (b) the CNN feedforward
/// alone and (c) LBIC: CNN feedforward + tracking PID (FACTS gains) at 100 Hz; compute the
/// eq. (8) error (mean end-effector distance, m). Writes DIR/metrics.json, DIR/per_reference.csv,
/// DIR/fig4_errors.png and DIR/fig5_ref_NNN.png.
#[derive(Debug, Args)]
pub struct EvaluateArgs {
    /// The labelled data set (folder with manifest.json).
    #[arg(long)]
    pub data: PathBuf,
    /// The policy folder written by `lbic train`.
    #[arg(long)]
    pub policy: PathBuf,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Plant to run on (default: the plant the data set was learned on).
    #[arg(long, value_enum)]
    pub plant: Option<PlantKind>,
    /// Reference shown in Fig. 5 (default: the first validation reference).
    #[arg(long)]
    pub fig5_index: Option<usize>,
}

/// Errors of one reference, m.
#[derive(Debug, Clone, Serialize)]
struct RefErrors {
    index: usize,
    split: String,
    q: usize,
    ilc_m: f64,
    ff_m: f64,
    lbic_m: f64,
    ilc_recorded_m: Option<f64>,
}

fn plant_kind(name: &str) -> Result<PlantKind> {
    Ok(match name.to_ascii_lowercase().as_str() {
        "sim" => PlantKind::Sim,
        "seta" => PlantKind::SetA,
        "setb" => PlantKind::SetB,
        other => bail!("data set plant `{other}` unknown (sim, seta, setb): pass --plant"),
    })
}

/// Eq. (8) error of a run against its reference, m.
fn ee_error(data: &DataSet, r: &DataRef, run: &TrackingRun) -> f64 {
    let geom = lbic_arm::ArmGeometry::default();
    let rest = data.rest_q_rad;
    let abs = |y: &[f64]| [rest[0] + y[0], rest[1] + y[1], rest[2] + y[2]];
    let q_des: Vec<[f64; 3]> = r.y_des.iter().map(|y| abs(y)).collect();
    let q_meas: Vec<[f64; 3]> = run.y_rad.iter().map(|y| abs(&y[..3])).collect();
    crate::labels::metric::mean_ee_error_m(&geom, &q_des, &q_meas)
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { f64::NAN } else { s / n as f64 }
}

/// Runs `lbic evaluate`.
pub fn run(args: &EvaluateArgs) -> Result<()> {
    let data = load_data(&args.data)?;
    let policy = Policy::load(&args.policy)
        .with_context(|| format!("loading the policy from {}", args.policy.display()))?;
    let kind = match args.plant {
        Some(k) => k,
        None => plant_kind(&data.plant)?,
    };
    let (lo, hi) = lbic_arm::PressureLimits::default().u_ranges();
    let cfg = TrackingConfig {
        u_min: lo,
        u_max: hi,
        ..TrackingConfig::default()
    };
    std::fs::create_dir_all(&args.out)?;
    let pb = progress::bar(data.refs.len() as u64, "evaluate");
    let mut rows = Vec::with_capacity(data.refs.len());
    let mut runs = Vec::with_capacity(data.refs.len());
    let mut ff_ms = Vec::new();
    for r in &data.refs {
        let t0 = std::time::Instant::now();
        let u_ff = policy
            .feedforward(&r.y_des)
            .with_context(|| format!("feedforward of reference {}", r.index))?;
        ff_ms.push(t0.elapsed().as_secs_f64() * 1e3);
        let mut plant = make_plant(kind, r.plant_seed)?;
        let ilc = replay(plant.as_mut(), &r.u_star, &cfg)
            .with_context(|| format!("ILC replay of reference {}", r.index))?;
        let ff = run_tracking(
            plant.as_mut(),
            &r.y_des,
            &u_ff,
            TrackingMode::FeedforwardOnly,
            &cfg,
        )
        .with_context(|| format!("feedforward-only run of reference {}", r.index))?;
        let lbic = run_tracking(
            plant.as_mut(),
            &r.y_des,
            &u_ff,
            TrackingMode::FeedforwardPlusPid,
            &cfg,
        )
        .with_context(|| format!("LBIC run of reference {}", r.index))?;
        rows.push(RefErrors {
            index: r.index,
            split: r.split.clone(),
            q: r.y_des.len(),
            ilc_m: ee_error(&data, r, &ilc),
            ff_m: ee_error(&data, r, &ff),
            lbic_m: ee_error(&data, r, &lbic),
            ilc_recorded_m: r.ilc_recorded_m,
        });
        runs.push((ilc, lbic));
        pb.inc(1);
    }
    pb.finish_and_clear();
    let split_mean = |split: &str, f: &dyn Fn(&RefErrors) -> f64| {
        mean(rows.iter().filter(|e| e.split == split).map(f))
    };
    let metrics = serde_json::json!({
        "ff_train_m": split_mean("train", &|e| e.ff_m),
        "ff_validation_m": split_mean("validation", &|e| e.ff_m),
        "ilc_train_m": split_mean("train", &|e| e.ilc_m),
        "ilc_validation_m": split_mean("validation", &|e| e.ilc_m),
        "lbic_train_m": split_mean("train", &|e| e.lbic_m),
        "lbic_validation_m": split_mean("validation", &|e| e.lbic_m),
        "ilc_recorded_train_m": split_mean("train", &|e| e.ilc_recorded_m.unwrap_or(f64::NAN)),
        "ilc_recorded_validation_m": split_mean("validation", &|e| e.ilc_recorded_m.unwrap_or(f64::NAN)),
        "train_references": rows.iter().filter(|e| e.split == "train").count(),
        "validation_references": rows.iter().filter(|e| e.split == "validation").count(),
        "synthetic_labels": data.synthetic,
        "plant": format!("{kind:?}"),
        "policy": {
            "dir": args.policy.display().to_string(),
            "kernel_height": policy.net_config().kernel_height,
        },
        "feedforward_ms_mean": mean(ff_ms.iter().copied()),
        "metric": "eq. (8): mean Euclidean end-effector distance over the reference, m; ilc = u* replayed open loop on a fresh plant, ff = CNN feedforward alone, lbic = CNN feedforward + tracking PID; ilc_recorded = the ILC run's own figure",
        "per_reference": rows,
    });
    write_atomic(
        &args.out.join("metrics.json"),
        serde_json::to_string_pretty(&metrics)?.as_bytes(),
    )?;
    let mut csv = String::from("index,split,q,ilc_m,ff_m,lbic_m\n");
    for e in &rows {
        csv.push_str(&format!(
            "{},{},{},{},{},{}\n",
            e.index, e.split, e.q, e.ilc_m, e.ff_m, e.lbic_m
        ));
    }
    write_atomic(&args.out.join("per_reference.csv"), csv.as_bytes())?;
    fig4(&args.out.join("fig4_errors.png"), &rows)?;
    let fig5_pos = match args.fig5_index {
        Some(i) => data
            .refs
            .iter()
            .position(|r| r.index == i)
            .with_context(|| format!("--fig5-index {i}: no such reference"))?,
        None => data
            .refs
            .iter()
            .position(|r| r.split == "validation")
            .unwrap_or(0),
    };
    let r = &data.refs[fig5_pos];
    let fig5_path = args.out.join(format!("fig5_ref_{:03}.png", r.index));
    fig5(&fig5_path, &data, r, &runs[fig5_pos].0, &runs[fig5_pos].1)?;
    crate::emit(&format!(
        "eq. (8) mean error, train / validation: ILC {:.4} / {:.4} m, feedforward only {:.4} / {:.4} m, LBIC {:.4} / {:.4} m{}; wrote {}/{{metrics.json,per_reference.csv,fig4_errors.png,{}}}",
        metrics["ilc_train_m"].as_f64().unwrap_or(f64::NAN),
        metrics["ilc_validation_m"].as_f64().unwrap_or(f64::NAN),
        metrics["ff_train_m"].as_f64().unwrap_or(f64::NAN),
        metrics["ff_validation_m"].as_f64().unwrap_or(f64::NAN),
        metrics["lbic_train_m"].as_f64().unwrap_or(f64::NAN),
        metrics["lbic_validation_m"].as_f64().unwrap_or(f64::NAN),
        if data.synthetic {
            " (SYNTHETIC labels)"
        } else {
            ""
        },
        args.out.display(),
        fig5_path
            .file_name()
            .map(|f| f.to_string_lossy().to_string())
            .unwrap_or_default()
    ))
}

/// Fig. 4: error per reference, train left and validation right, each sorted by the ILC error.
fn fig4(path: &std::path::Path, rows: &[RefErrors]) -> Result<()> {
    let mut series: Vec<Series> = Vec::new();
    let mut x0 = 0.0;
    let mut y_max: f64 = 0.0;
    let mut sep = None;
    for (si, split) in ["train", "validation"].iter().enumerate() {
        let mut sel: Vec<&RefErrors> = rows.iter().filter(|e| e.split == *split).collect();
        sel.sort_by(|a, b| a.ilc_m.total_cmp(&b.ilc_m));
        let xs: Vec<f64> = (0..sel.len()).map(|i| x0 + i as f64).collect();
        let label = |name: &str| {
            if si == 0 {
                name.to_string()
            } else {
                String::new()
            }
        };
        for (name, color, f) in [
            (
                "ILC",
                0usize,
                (|e: &RefErrors| e.ilc_m) as fn(&RefErrors) -> f64,
            ),
            ("feedforward only", 1, |e: &RefErrors| e.ff_m),
            ("LBIC", 2, |e: &RefErrors| e.lbic_m),
        ] {
            let ys: Vec<f64> = sel.iter().map(|e| f(e)).collect();
            y_max = ys.iter().fold(y_max, |m, v| m.max(*v));
            series.push(Series::new(&label(name), &xs, &ys, Style::Points, color));
            series.push(Series::new("", &xs, &ys, Style::Line, color));
        }
        x0 += sel.len() as f64;
        if si == 0 {
            sep = Some(x0 - 0.5);
        }
    }
    if let Some(s) = sep {
        series.push(Series::new(
            "train | validation",
            &[s, s],
            &[0.0, y_max * 1.05],
            Style::Dashed,
            5,
        ));
    }
    let panel = Panel {
        title: "Tracking error per reference (eq. 8), sorted by ILC error".into(),
        x_label: "reference (train left, validation right)".into(),
        y_label: "mean end-effector error (m)".into(),
        log_x: false,
        series,
    };
    plot::save_grid(
        path,
        "Fig. 4: ILC vs feedforward only vs LBIC",
        &[panel],
        1,
        1,
        (1000, 520),
    )
}

/// Fig. 5: one reference, the three DoFs: reference (dashed), ILC and LBIC (solid), degrees.
fn fig5(
    path: &std::path::Path,
    data: &DataSet,
    r: &DataRef,
    ilc: &TrackingRun,
    lbic: &TrackingRun,
) -> Result<()> {
    let rest = data.rest_q_rad;
    let panels: Vec<Panel> = (0..3)
        .map(|d| {
            let deg = |v: f64| (v + rest[d]).to_degrees();
            let yd: Vec<f64> = r.y_des.iter().map(|y| deg(y[d])).collect();
            let yi: Vec<f64> = ilc.y_rad.iter().map(|y| deg(y[d])).collect();
            let yl: Vec<f64> = lbic.y_rad.iter().map(|y| deg(y[d])).collect();
            Panel {
                title: format!("DoF{d} (paper's DoF {})", d + 1),
                x_label: "time (s)".into(),
                y_label: "angle (deg)".into(),
                log_x: false,
                series: vec![
                    Series::new("reference", &r.t_s, &yd, Style::Dashed, 5),
                    Series::new("ILC", &r.t_s, &yi, Style::Line, 0),
                    Series::new("LBIC", &r.t_s, &yl, Style::Line, 2),
                ],
            }
        })
        .collect();
    plot::save_grid(
        path,
        &format!("Fig. 5: {} reference {} — ILC vs LBIC", r.split, r.index),
        &panels,
        3,
        1,
        (900, 300),
    )
}
