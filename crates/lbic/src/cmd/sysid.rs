//! `lbic sysid`: multisine identification of the plant, written as `model.json`,
//! `frf.csv`, `frf.png`, `report.json` and the resolved `config.json`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use lbic_control::sysid::{SysidConfig, SysidReport};
use lbic_control::{TfPlant, TfPlantConfig, TransferFunction, presets};
use lbic_core::Plant;
use lbic_core::fsio::write_atomic;
use serde::Serialize;

use crate::plot::{self, Panel, Series, Style};
use crate::progress;

/// Which plant to identify.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PlantKind {
    /// The physical PAM arm simulator (the default plant).
    Sim,
    /// The transfer-function plant made of the paper's identified set A, with output noise.
    #[value(name = "setA")]
    SetA,
    /// The transfer-function plant made of the older set B.
    #[value(name = "setB")]
    SetB,
}

/// Identify the plant (multisine excitation, FRF, parametric model) and write its report.
///
/// Multisine excitation around the rest posture (random phases,
/// 0.1-4 Hz at 0.1 Hz resolution, several signals and periods per DoF), the best linear
/// approximation of the FRF with its noise and nonlinearity variances, and a parametric
/// fit (delay 0-5, orders up to 3, chosen by fit). Writes DIR/model.json (the nominal
/// model for ILC), DIR/frf.csv, DIR/frf.png (Bode plot: measured FRF, identified model
/// and set A), DIR/report.json and DIR/config.json.
#[derive(Debug, Args)]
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
}

/// Everything the run was configured with, written to `config.json`.
#[derive(Debug, Serialize)]
struct ResolvedConfig<'a> {
    plant: PlantKind,
    seed: u64,
    quick: bool,
    sysid: &'a SysidConfig,
}

/// Builds the plant of `kind` with the master seed.
pub fn make_plant(kind: PlantKind, seed: u64) -> Result<Box<dyn Plant + Send>> {
    let (lo, hi) = lbic_arm::PressureLimits::default().u_ranges();
    let cfg = TfPlantConfig {
        rest_q_rad: lbic_arm::REST_Q_RAD,
        u_min: lo,
        u_max: hi,
        seed: lbic_core::derive_seed(seed, "tf-plant-noise"),
        ..TfPlantConfig::default()
    };
    Ok(match kind {
        PlantKind::SetA => Box::new(TfPlant::set_a(cfg)?),
        PlantKind::SetB => Box::new(TfPlant::set_b(cfg)?),
        PlantKind::Sim => crate::cmd::sim_plant(seed)?,
    })
}

/// Loads the sysid configuration (file or defaults), applies `--quick` and the seed.
fn resolve_config(args: &SysidArgs) -> Result<SysidConfig> {
    let mut cfg = match &args.config {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("reading sysid config {}", p.display()))?;
            toml::from_str::<SysidConfig>(&text)
                .with_context(|| format!("parsing sysid config {}", p.display()))?
        }
        None => SysidConfig::default(),
    };
    // Keep the excitation inside both muscles' limits (DoF1 admits only +1800 with the
    // newer anchors): cap each peak at 90 % of the smaller side of the admissible range.
    let limits = lbic_arm::PressureLimits::default();
    for d in 0..lbic_core::NUM_DOFS {
        let (lo, hi) = limits.u_range(d);
        cfg.peak_u[d] = cfg.peak_u[d].min(0.9 * lo.abs().min(hi));
    }
    if args.quick {
        cfg.signals = 3;
        cfg.periods = 3;
        cfg.transient_periods = cfg.transient_periods.min(2);
    }
    cfg.seed = lbic_core::derive_seed(args.seed, "sysid");
    cfg.validate().context("invalid sysid configuration")?;
    Ok(cfg)
}

/// Largest deviation of `model` from `reference` over `f_lo..=f_hi`: (dB, degrees).
pub fn max_deviation(
    model: &TransferFunction,
    reference: &TransferFunction,
    freqs_hz: &[f64],
    f_lo: f64,
    f_hi: f64,
) -> (f64, f64) {
    let mut worst = (0.0f64, 0.0f64);
    for &f in freqs_hz
        .iter()
        .filter(|&&f| f >= f_lo - 1e-9 && f <= f_hi + 1e-9)
    {
        let (g, r) = (model.freq_response(f), reference.freq_response(f));
        let db = (g.mag_db() - r.mag_db()).abs();
        let deg = lbic_control::complex::wrap_angle(g.arg() - r.arg())
            .abs()
            .to_degrees();
        worst = (worst.0.max(db), worst.1.max(deg));
    }
    worst
}

/// Per-DoF comparison of the identified model with set A, for report.json.
#[derive(Debug, Serialize)]
struct Deviation {
    dof: usize,
    max_gain_dev_db: f64,
    max_phase_dev_deg: f64,
    band_hz: [f64; 2],
}

fn frf_csv(report: &SysidReport, set_a: &[TransferFunction; 4]) -> String {
    let mut s = String::from(
        "dof,f_hz,bla_re,bla_im,mag_db,phase_deg,noise_var,total_var,nonlinear_var,model_mag_db,model_phase_deg,setA_mag_db,setA_phase_deg\n",
    );
    for d in &report.dofs {
        for p in &d.frf {
            let a = set_a[d.dof].freq_response(p.f_hz);
            let _ = writeln!(
                s,
                "{},{},{:e},{:e},{},{},{:e},{:e},{:e},{},{},{},{}",
                d.dof,
                p.f_hz,
                p.bla_re,
                p.bla_im,
                p.mag_db,
                p.phase_deg,
                p.noise_var,
                p.total_var,
                p.nonlinear_var,
                p.model_mag_db,
                p.model_phase_deg,
                a.mag_db(),
                a.arg().to_degrees()
            );
        }
    }
    s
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

/// Runs `lbic sysid`.
pub fn run(args: &SysidArgs) -> Result<()> {
    let cfg = resolve_config(args)?;
    let mut plant = make_plant(args.plant, args.seed)?;
    let out = &args.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let resolved = ResolvedConfig {
        plant: args.plant,
        seed: args.seed,
        quick: args.quick,
        sysid: &cfg,
    };
    write_atomic(
        &out.join("config.json"),
        serde_json::to_string_pretty(&resolved)?.as_bytes(),
    )?;

    let pb = progress::bar(cfg.total_steps(), "sysid");
    let report = lbic_control::identify(plant.as_mut(), &cfg, &mut |p| {
        pb.set_position(p.done_steps);
        pb.set_message(format!("DoF{} {:?}", p.dof, p.stage));
    })
    .with_context(|| format!("identifying the {} plant", plant.name()))?;
    pb.finish_and_clear();

    let set_a = presets::set_a();
    let models = report.model_set();
    models.save(&out.join("model.json"))?;
    write_atomic(&out.join("frf.csv"), frf_csv(&report, &set_a).as_bytes())?;

    let mut deviations = Vec::new();
    for d in &report.dofs {
        let f: Vec<f64> = d.frf.iter().map(|p| p.f_hz).collect();
        let (db, deg) = max_deviation(&d.model, &set_a[d.dof], &f, 0.2, 4.0);
        deviations.push(Deviation {
            dof: d.dof,
            max_gain_dev_db: db,
            max_phase_dev_deg: deg,
            band_hz: [0.2, 4.0],
        });
    }
    let json = serde_json::json!({
        "plant": report.plant,
        "robot_time_s": report.robot_time_s,
        "steps": report.steps,
        "deviation_from_set_a": deviations,
        "report": report,
    });
    write_atomic(
        &out.join("report.json"),
        serde_json::to_string_pretty(&json)?.as_bytes(),
    )?;
    bode_png(&out.join("frf.png"), &report, &set_a, &plant.name())?;

    println!(
        "identified {} DoFs of the {} plant in {:.0} s of robot time",
        report.dofs.len(),
        report.plant,
        report.robot_time_s
    );
    for (d, dev) in report.dofs.iter().zip(&deviations) {
        println!(
            "  DoF{}: delay {}, orders {}/{}; vs set A over 0.2-4 Hz: {:.3} dB, {:.3} deg",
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
        out.display()
    );
    for d in report.dofs.iter().filter(|d| d.clipped_commands > 0) {
        eprintln!(
            "warning: {} excitation commands of DoF{} were clipped to the pressure limits; \
             the FRF is biased there (lower peak_u in the sysid config)",
            d.clipped_commands, d.dof
        );
    }
    Ok(())
}

/// Speed figures of this command's hot paths for `lbic bench`:
/// `tf_plant_step_ns` (one 10 ms step of the set-A plant) and
/// `sysid_setA_quick_s` (a 3 x 3 identification of all DoFs of the set-A plant).
pub fn benches(reps: usize) -> Result<Vec<(String, f64)>> {
    let mut plant = make_plant(PlantKind::SetA, 0)?;
    plant.reset()?;
    let u = [100.0, -100.0, 50.0, 0.0];
    let n = 10_000;
    let per_step = crate::cmd::bench::median_s(reps.clamp(1, 20), || {
        for _ in 0..n {
            let _ = plant.step(&u);
        }
    }) / n as f64;
    let cfg = SysidConfig {
        signals: 3,
        periods: 3,
        ..SysidConfig::default()
    };
    let t0 = std::time::Instant::now();
    lbic_control::identify(plant.as_mut(), &cfg, &mut |_| {})?;
    let quick = t0.elapsed().as_secs_f64();
    Ok(vec![
        ("tf_plant_step_ns".into(), per_step * 1e9),
        ("sysid_setA_quick_s".into(), quick),
    ])
}
