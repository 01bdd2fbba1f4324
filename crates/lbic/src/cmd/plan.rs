//! `lbic plan`: one penalised minimum-jerk interception reference, as CSV (and optionally a PNG).

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;
use lbic_plan::{HitTarget, PlanConfig, Planner};

use crate::plot::{self, Panel, Series, Style};

/// Plan one interception reference and write it as CSV.
///
/// From the rest posture to the target at
/// t_hit (radial and vertical velocity zero, tangential velocity --speed), back to rest
/// after 1.5 s, hold 0.2 s. Minimum jerk in the cylinder frame (q0, radius, height) with
/// the authors' penalties, sampled at 100 Hz through the inverse kinematics and checked
/// against the joint ranges. Writes CSV with the columns
/// t_s,q0_rad,q1_rad,q2_rad,dq0_radps,dq1_radps,dq2_radps,ddq0_radps2,ddq1_radps2,ddq2_radps2,theta_rad,eta_m,xi_m
/// (absolute angles). An unreachable target or a plan that leaves the joint ranges
/// prints the reason and exits with status 1.
#[derive(Debug, Args)]
// Negative numbers are values ("--t-hit -1" gets the range error, not "unexpected argument").
#[command(allow_negative_numbers = true)]
pub struct PlanArgs {
    /// Interception point X,Y,Z in the world frame, m (shoulder at 0,0,1.21; the arm faces +x at q0 = 0; the ball flies along -y; e.g. 0.65,0.1,1.07).
    #[arg(
        long,
        required = true,
        value_delimiter = ',',
        allow_hyphen_values = true,
        value_name = "X,Y,Z"
    )]
    pub target: Vec<f64>,
    /// Time of the interception after the start of the plan (the ball's launch), s.
    #[arg(long)]
    pub t_hit: f64,
    /// Tangential racket speed at the interception, m/s (default: the configuration's, 5 m/s as in the paper).
    #[arg(long)]
    pub speed: Option<f64>,
    /// Planner configuration as TOML (fields of `PlanConfig`; missing ones take defaults).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Output CSV file (default: standard output).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also draw the joint reference as a PNG.
    #[arg(long)]
    pub plot: Option<PathBuf>,
}

fn load_config(path: &Option<PathBuf>) -> Result<PlanConfig> {
    Ok(match path {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("reading planner config {}", p.display()))?;
            toml::from_str(&text)
                .with_context(|| format!("parsing planner config {}", p.display()))?
        }
        None => PlanConfig::default(),
    })
}

/// Runs `lbic plan`.
pub fn run(args: &PlanArgs) -> Result<()> {
    let [x, y, z] = args.target[..] else {
        bail!("--target needs exactly three numbers X,Y,Z");
    };
    if [x, y, z, args.t_hit].iter().any(|v| !v.is_finite()) {
        bail!("--target and --t-hit must be finite numbers");
    }
    let mut cfg = load_config(&args.config)?;
    if let Some(v) = args.speed {
        cfg.v_hit_mps = v;
    }
    let planner = Planner::new(cfg).context("invalid planner configuration")?;
    let target = HitTarget {
        point_world_m: [x, y, z],
        t_hit_s: args.t_hit,
    };
    let plan = planner.plan(&target).with_context(|| {
        format!(
            "cannot plan an interception at ({x}, {y}, {z}) m, t = {} s",
            args.t_hit
        )
    })?;
    let csv = plan.reference.to_csv();
    match &args.out {
        Some(p) => {
            // The error of `write_atomic` names the file.
            lbic_core::fsio::write_atomic(p, csv.as_bytes())?;
            eprintln!(
                "wrote {} samples ({:.2} s) to {}",
                plan.reference.len(),
                plan.reference.len() as f64 * plan.reference.dt_s,
                p.display()
            );
        }
        None => crate::emit(csv.trim_end())?,
    }
    if let Some(p) = &args.plot {
        let r = &plan.reference;
        let t: Vec<f64> = r.samples.iter().map(|s| s.t_s).collect();
        let panels: Vec<Panel> = (0..3)
            .map(|d| {
                let q: Vec<f64> = r.samples.iter().map(|s| s.q_rad[d].to_degrees()).collect();
                let dq: Vec<f64> = r.samples.iter().map(|s| s.dq_radps[d]).collect();
                Panel {
                    title: format!("DoF{d}"),
                    x_label: "t (s)".into(),
                    y_label: "angle (deg) / rate (rad/s)".into(),
                    log_x: false,
                    series: vec![
                        Series::new("q (deg)", &t, &q, Style::Line, 0),
                        Series::new("dq (rad/s)", &t, &dq, Style::Dashed, 1),
                    ],
                }
            })
            .collect();
        plot::save_grid(
            p,
            &format!(
                "Interception reference to ({x:.3}, {y:.3}, {z:.3}) m at t = {:.3} s",
                args.t_hit
            ),
            &panels,
            1,
            3,
            (460, 340),
        )?;
    }
    Ok(())
}
