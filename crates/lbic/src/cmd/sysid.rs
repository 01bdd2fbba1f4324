//! `lbic sysid`: multisine identification of the plant (the library's
//! `lbic_experiments::sysid`), with its Bode plot DIR/frf.png.

use std::path::{Path, PathBuf};

use anyhow::Result;
use clap::Args;
use lbic_control::TransferFunction;
use lbic_control::presets;
use lbic_control::sysid::{SysidConfig, SysidReport};
use lbic_experiments::PlantKind;
use lbic_experiments::sysid::{SysidOptions, SysidOutcome, run_sysid};

use crate::plot::{self, Panel, Series, Style};
use crate::progress::Bars;

/// Identify the plant (multisine excitation, FRF, parametric model) and write its report.
///
/// Multisine excitation around the rest posture (random phases,
/// 0.1-4 Hz at 0.1 Hz resolution, several signals and periods per DoF), the best linear
/// approximation of the FRF with its noise and nonlinearity variances, and a parametric
/// fit (delay 0-5, orders up to 3, chosen by fit). Writes DIR/model.json (the nominal
/// model for ILC), DIR/frf.csv, DIR/frf.png (Bode plot: measured FRF, identified model
/// and set A), DIR/report.json, DIR/config.json and DIR/scene.toml.
#[derive(Debug, Args)]
// Negative numbers are values ("--t-hit -1" gets the range error, not "unexpected argument").
#[command(allow_negative_numbers = true)]
pub struct SysidArgs {
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Plant to identify.
    #[arg(long, value_enum, default_value = "sim")]
    pub plant: PlantKind,
    /// Master seed: multisine phases and plant noise derive from it.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Sysid configuration as TOML (fields of `SysidConfig`; missing ones take defaults).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Few signals and periods (3 x 3): a smoke run in seconds, not the real identification.
    #[arg(long)]
    pub quick: bool,
    /// The scene as TOML (sections arm, table, flight, launcher; missing ones take the
    /// defaults); the identification reads its arm: the simulated arm's rest posture (the
    /// operating point) and joint ranges. See docs/scene.md. Written to DIR/scene.toml.
    #[arg(long, value_name = "FILE")]
    pub scene: Option<PathBuf>,
    #[command(flatten)]
    pub robot: super::robot::RobotArgs,
}

/// Unwraps a phase sequence in degrees so that neighbours differ by less than 180.
fn unwrap_deg(ph: &[f64]) -> Vec<f64> {
    let mut out: Vec<f64> = Vec::with_capacity(ph.len());
    for &p in ph {
        let v = match out.last() {
            Some(&prev) => p + 360.0 * ((prev - p) / 360.0).round(),
            None => p,
        };
        out.push(v);
    }
    out
}

fn bode_png(
    path: &Path,
    report: &SysidReport,
    set_a: &[TransferFunction; 4],
    plant: &str,
) -> Result<()> {
    let mut mags = Vec::new();
    let mut phases = Vec::new();
    for d in &report.dofs {
        let f: Vec<f64> = d.frf.iter().map(|p| p.f_hz).collect();
        let fine: Vec<f64> = (0..200)
            .map(|i| 0.1 * (40.0f64).powf(i as f64 / 199.0))
            .collect();
        let meas_db: Vec<f64> = d.frf.iter().map(|p| p.mag_db).collect();
        // Variances as levels 10 log10(var) (= dB of the standard deviation); levels more
        // than 120 dB below the smallest gain (or zero) are left out so they don't squash the axis.
        let floor = meas_db.iter().copied().fold(f64::INFINITY, f64::min) - 120.0;
        let level = |var: fn(&lbic_control::sysid::FrfPoint) -> f64| -> (Vec<f64>, Vec<f64>) {
            d.frf
                .iter()
                .filter(|p| var(p) > 0.0 && 10.0 * var(p).log10() > floor)
                .map(|p| (p.f_hz, 10.0 * var(p).log10()))
                .unzip()
        };
        let (noise_f, noise_db) = level(|p| p.noise_var);
        let (nl_f, nl_db) = level(|p| p.nonlinear_var);
        let model_db: Vec<f64> = fine
            .iter()
            .map(|&x| d.model.freq_response(x).mag_db())
            .collect();
        let a_db: Vec<f64> = fine
            .iter()
            .map(|&x| set_a[d.dof].freq_response(x).mag_db())
            .collect();
        mags.push(Panel {
            title: format!("DoF{} gain", d.dof),
            x_label: "frequency (Hz)".into(),
            y_label: "gain (dB rad per pressure unit)".into(),
            log_x: true,
            series: vec![
                Series::new("measured BLA", &f, &meas_db, Style::Points, 0),
                Series::new("identified", &fine, &model_db, Style::Line, 1),
                Series::new("set A", &fine, &a_db, Style::Dashed, 5),
                Series::new("noise level", &noise_f, &noise_db, Style::Points, 2),
                Series::new("nonlinear level", &nl_f, &nl_db, Style::Points, 3),
            ],
        });
        let meas_ph = unwrap_deg(&d.frf.iter().map(|p| p.phase_deg).collect::<Vec<_>>());
        let model_ph = unwrap_deg(
            &fine
                .iter()
                .map(|&x| d.model.freq_response(x).arg().to_degrees())
                .collect::<Vec<_>>(),
        );
        let a_ph = unwrap_deg(
            &fine
                .iter()
                .map(|&x| set_a[d.dof].freq_response(x).arg().to_degrees())
                .collect::<Vec<_>>(),
        );
        // Align the unwrapped curves on the same branch as the measurement at 0.1 Hz.
        let shift = |v: Vec<f64>, target: f64| -> Vec<f64> {
            let k = ((target - v[0]) / 360.0).round() * 360.0;
            v.into_iter().map(|x| x + k).collect()
        };
        let t0 = meas_ph.first().copied().unwrap_or(0.0);
        phases.push(Panel {
            title: format!("DoF{} phase", d.dof),
            x_label: "frequency (Hz)".into(),
            y_label: "phase (deg)".into(),
            log_x: true,
            series: vec![
                Series::new("measured BLA", &f, &meas_ph, Style::Points, 0),
                Series::new("identified", &fine, &shift(model_ph, t0), Style::Line, 1),
                Series::new("set A", &fine, &shift(a_ph, t0), Style::Dashed, 5),
            ],
        });
    }
    let cols = report.dofs.len();
    let mut panels = mags;
    panels.extend(phases);
    plot::save_grid(
        path,
        &format!("Frequency response of {plant}: pressure difference -> joint angle"),
        &panels,
        2,
        cols,
        (420, 340),
    )
}

impl SysidArgs {
    /// The library's options.
    pub fn options(&self) -> Result<SysidOptions> {
        let config = match &self.config {
            Some(p) => lbic_experiments::files::read_toml::<SysidConfig>(p, "sysid config")?,
            None => SysidConfig::default(),
        };
        Ok(SysidOptions {
            out: self.out.clone(),
            plant: self.plant,
            seed: self.seed,
            config,
            quick: self.quick,
            robot: self.robot.spec(None)?,
            scene: super::scene_arg(self.scene.as_deref())?,
        })
    }
}

/// DIR/frf.png from the stage's outcome.
pub fn figures(dir: &Path, r: &SysidOutcome) -> Result<()> {
    bode_png(
        &dir.join("frf.png"),
        &r.report,
        &presets::set_a(),
        &r.plant_name,
    )
}

/// Runs `lbic sysid`.
pub fn run(args: &SysidArgs) -> Result<()> {
    let opts = args.options()?;
    let r = super::robot::finish(
        opts.robot.as_ref(),
        &args.out,
        run_sysid(&opts, &Bars::new()),
    )?;
    super::under_lock(&args.out, || figures(&args.out, &r))?;
    let report = &r.report;
    println!(
        "identified {} DoFs of the {} plant in {:.0} s of robot time",
        report.dofs.len(),
        report.plant,
        report.robot_time_s
    );
    for (d, dev) in report.dofs.iter().zip(&r.deviations) {
        let dropped = match d.periods_dropped {
            0 => String::new(),
            n => format!("; {n} periods dropped and run again (time base disturbed)"),
        };
        println!(
            "  DoF{}: delay {}, orders {}/{}; vs set A over 0.2-4 Hz: {:.3} dB, {:.3} deg{dropped}",
            d.dof,
            d.model.delay(),
            d.model.num_order(),
            d.model.den_order(),
            dev.max_gain_dev_db,
            dev.max_phase_dev_deg
        );
    }
    println!(
        "wrote {}/{{model.json,frf.csv,frf.png,report.json,config.json}}",
        args.out.display()
    );
    Ok(())
}
