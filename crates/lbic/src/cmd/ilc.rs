//! `lbic ilc`: the labelled data set of the paper's Sect. 3.2 (the library's
//! `lbic_experiments::ilc`), with the Fig. 3 plots and the error per iteration.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::Result;
use clap::Args;
use lbic_experiments::PlantKind;
use lbic_experiments::ilc::{IlcOptions, IlcOutcome, NominalSpec, run_ilc};
use lbic_experiments::labels::references::LabelSplit;
use lbic_experiments::labels::store;
use lbic_experiments::labels::{LabelConfig, Metrics, ReferenceSource};

use crate::plot::{self, Panel, Series, Style};
use crate::progress::Bars;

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
// Negative numbers are values ("--t-hit -1" gets the range error, not "unexpected argument").
#[command(allow_negative_numbers = true)]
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
    /// Folder with `pamy1_interceptions.csv` (default: the shared data folder: $LBIC_DATA,
    /// else ../shared/data, else the `shared/data` beside this checkout).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Worker threads (0 = one per core; one on a robot).
    #[arg(long, default_value_t = 0)]
    pub jobs: usize,
    #[command(flatten)]
    pub robot: super::robot::RobotArgs,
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

impl IlcArgs {
    /// The library's options.
    pub fn options(&self) -> Result<IlcOptions> {
        let labels = match &self.config {
            Some(p) => lbic_experiments::files::read_toml::<LabelConfig>(p, "label config")?,
            None => LabelConfig::default(),
        };
        Ok(IlcOptions {
            out: self.out.clone(),
            labels,
            references: self.references,
            iterations: self.iterations,
            source: self.source,
            seed: self.seed,
            nominal: NominalSpec::parse(&self.nominal),
            plant: self.plant,
            data: self.data.clone(),
            jobs: self.jobs,
            robot: self.robot.spec(None)?,
        })
    }
}

/// DIR/error_per_iteration.png and Fig. 3 of the first train and validation reference;
/// returns the Fig. 3 paths.
pub fn figures(out: &Path, r: &IlcOutcome) -> Result<Vec<PathBuf>> {
    error_plot(out, &r.metrics.metrics)?;
    let mut figs = Vec::new();
    for split in LabelSplit::ALL {
        if let Some(s) = r.summaries.iter().find(|s| s.split == split) {
            figs.push(fig3(out, s.index, split.as_str(), s.iterations_run)?);
        }
    }
    Ok(figs)
}

/// Runs `lbic ilc`.
pub fn run(args: &IlcArgs) -> Result<()> {
    let out = &args.out;
    let opts = args.options()?;
    let r = super::robot::finish(opts.robot.as_ref(), out, run_ilc(&opts, &Bars::new()))?;
    let figs = super::under_lock(out, || figures(out, &r))?;
    let m = &r.metrics.metrics;
    let text = format!(
        "ILC on {} references x {} iterations (plant {}, nominal {}): eq. (8) mean error first {:.1} mm, \
         final {:.2} mm (max {:.2} mm); within 10 % of final after {} iterations\n  \
         robot time {:.0} s ({:.2} h) for ILC{}; outcomes converged/limit/diverged {:?}\n\
         wrote {}/{{refs/,metrics.json,manifest.json,model.json,config.json,*.png}}",
        m.references,
        r.iterations,
        args.robot.robot.as_deref().map_or_else(
            || args.plant.cli_name().to_string(),
            |a| format!("robot {a}")
        ),
        args.nominal,
        1000.0 * m.ilc_error_first_m,
        1000.0 * m.ilc_error_final_m,
        1000.0 * m.ilc_error_final_max_m,
        m.iterations_to_within_10pct,
        m.robot_time_s,
        m.robot_time_s / 3600.0,
        r.metrics
            .sysid_robot_time_s
            .map_or(String::new(), |t| format!(", plus {t:.0} s for sysid")),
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
