//! `lbic evaluate`: eq. (8) tracking errors of ILC, the CNN feedforward alone and LBIC on
//! every reference (the library's `lbic_experiments::evaluate`), with the paper's Fig. 4
//! and Fig. 5.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Args;
use lbic_control::tracking::TrackingRun;
use lbic_experiments::PlantKind;
use lbic_experiments::evaluate::{EvaluateOptions, EvaluateOutcome, RefErrors, run_evaluate};
use lbic_experiments::labels::references::LabelSplit;
use lbic_experiments::labels::store::{DataRef, DataSet};
use lbic_experiments::reproduce::report::fmt_num;

use crate::plot::{self, Panel, Series, Style};
use crate::progress::Bars;

/// Evaluate ILC, feedforward only and LBIC (feedforward + PID) on every reference.
///
/// For every reference of the data set, on a fresh plant of the
/// reference's seed, run (a) the ILC input u* replayed open loop, (b) the CNN feedforward
/// alone and (c) LBIC: CNN feedforward + tracking PID (FACTS gains) at 100 Hz; compute the
/// eq. (8) error (mean end-effector distance, m). Writes DIR/metrics.json, DIR/per_reference.csv,
/// DIR/scene.toml, DIR/fig4_errors.png and DIR/fig5_ref_NNN.png.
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
    /// The scene as TOML (sections arm, table, flight, launcher; missing ones take the
    /// defaults); the evaluation reads its arm: the simulated arm (rest posture, joint
    /// ranges) and the geometry of eq. (8). Its rest must be the data set's. See
    /// docs/scene.md. Written to DIR/scene.toml.
    #[arg(long, value_name = "FILE")]
    pub scene: Option<PathBuf>,
    #[command(flatten)]
    pub robot: super::robot::RobotArgs,
}

/// Fig. 4 (DIR/fig4_errors.png) and Fig. 5 of reference `fig5_index` (default: the first
/// validation reference); returns the Fig. 5 path.
pub fn figures(out: &Path, e: &EvaluateOutcome, fig5_index: Option<usize>) -> Result<PathBuf> {
    fig4(&out.join("fig4_errors.png"), &e.metrics.per_reference)?;
    let data = &e.data;
    let fig5_pos = match fig5_index {
        Some(i) => data
            .refs
            .iter()
            .position(|r| r.index == i)
            .with_context(|| format!("--fig5-index {i}: no such reference"))?,
        None => data
            .refs
            .iter()
            .position(|r| r.split == LabelSplit::Validation)
            .unwrap_or(0),
    };
    let (Some(r), Some((ilc, lbic))) = (data.refs.get(fig5_pos), e.runs.get(fig5_pos)) else {
        anyhow::bail!("the data set has no references");
    };
    let fig5_path = out.join(format!("fig5_ref_{:03}.png", r.index));
    fig5(&fig5_path, data, r, ilc, lbic)?;
    Ok(fig5_path)
}

/// Runs `lbic evaluate`.
pub fn run(args: &EvaluateArgs) -> Result<()> {
    let robot = args.robot.spec(None)?;
    let e = super::robot::finish(
        robot.as_ref(),
        &args.out,
        run_evaluate(
            &EvaluateOptions {
                data: args.data.clone(),
                policy: args.policy.clone(),
                out: args.out.clone(),
                plant: args.plant,
                robot: robot.clone(),
                scene: super::scene_arg(args.scene.as_deref())?,
            },
            &Bars::new(),
        ),
    )?;
    let fig5_path = super::under_lock(&args.out, || figures(&args.out, &e, args.fig5_index))?;
    let m = &e.metrics.summary;
    // `-` for an empty split.
    let f = |v: Option<f64>| fmt_num(v, 4);
    crate::emit(&format!(
        "eq. (8) mean error, train / validation: ILC {} / {} m, feedforward only {} / {} m, LBIC {} / {} m{}; wrote {}/{{metrics.json,per_reference.csv,fig4_errors.png,{}}}",
        f(m.ilc_train_m),
        f(m.ilc_validation_m),
        f(m.ff_train_m),
        f(m.ff_validation_m),
        f(m.lbic_train_m),
        f(m.lbic_validation_m),
        if e.data.synthetic {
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
    for (si, split) in LabelSplit::ALL.into_iter().enumerate() {
        let mut sel: Vec<&RefErrors> = rows.iter().filter(|e| e.split == split).collect();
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
