//! The system-identification stage (paper Sect. 3.1): multisine excitation of a plant, the
//! best linear approximation of its FRF and a parametric fit per DoF (`lbic-control`'s
//! `identify`), written as DIR/model.json (the nominal model of the ILC), DIR/frf.csv,
//! DIR/report.json and DIR/config.json.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use lbic_control::sysid::{SysidConfig, SysidReport};
use lbic_control::{ModelSet, TransferFunction, presets};
use lbic_core::fsio::write_atomic;
use serde::{Deserialize, Serialize};

use crate::plant::PlantKind;
use crate::progress::Progress;

/// The band over which the identified model is compared with set A, Hz.
pub const COMPARISON_BAND_HZ: [f64; 2] = [0.2, 4.0];

/// Options of the stage.
#[derive(Debug, Clone, PartialEq)]
pub struct SysidOptions {
    /// Output folder (created if missing).
    pub out: PathBuf,
    /// Plant to identify.
    pub plant: PlantKind,
    /// Master seed: multisine phases and plant noise derive from it.
    pub seed: u64,
    /// The identification's configuration before [`resolve_sysid_config`] (file or defaults).
    pub config: SysidConfig,
    /// Few signals and periods (3 x 3): a smoke run, not the real identification.
    pub quick: bool,
    /// The real robot instead of `plant` (on the wall clock), see [`crate::hardware`].
    pub robot: Option<crate::hardware::RobotSpec>,
    /// The world: the simulated arm's rest posture (the identification's operating point)
    /// and joint ranges are its arm's (a robot is its own arm). Written to DIR/scene.toml.
    pub scene: crate::scene::Scene,
}

impl SysidOptions {
    /// The defaults of the paper for `plant`, written to `out`.
    pub fn new(out: impl Into<PathBuf>, plant: PlantKind, seed: u64) -> Self {
        Self {
            out: out.into(),
            plant,
            seed,
            config: SysidConfig::default(),
            quick: false,
            robot: None,
            scene: crate::scene::Scene::default(),
        }
    }
}

/// Everything the run was configured with, written to `config.json`.
#[derive(Debug, Serialize)]
struct ResolvedConfig<'a> {
    plant: PlantKind,
    seed: u64,
    quick: bool,
    sysid: &'a SysidConfig,
}

/// Per-DoF comparison of the identified model with set A (in report.json).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Deviation {
    /// DoF index.
    pub dof: usize,
    /// Largest gain deviation over the band, dB.
    pub max_gain_dev_db: f64,
    /// Largest phase deviation over the band, degrees.
    pub max_phase_dev_deg: f64,
    /// The band, Hz.
    pub band_hz: [f64; 2],
}

/// What the stage found.
#[derive(Debug, Clone)]
pub struct SysidOutcome {
    /// The identification report (FRF points, models, robot time).
    pub report: SysidReport,
    /// The identified models (also in DIR/model.json).
    pub models: ModelSet,
    /// The comparison with set A over [`COMPARISON_BAND_HZ`].
    pub deviations: Vec<Deviation>,
    /// The plant's name.
    pub plant_name: String,
}

/// Resolves the configuration: keeps the excitation inside both muscles' `limits` (the
/// simulated arm's, or a robot's: DoF1 admits only +1800 with the newer anchors, Pamy2's
/// pam.json DoF0 only -2500..+1500: each peak at most 90 % of the smaller side of the
/// admissible range), applies `quick` (3 signals x 3 periods) and the seed
/// (`derive_seed(seed, "sysid")`), and validates.
pub fn resolve_sysid_config(
    mut cfg: SysidConfig,
    quick: bool,
    seed: u64,
    limits: &lbic_arm::PressureLimits,
) -> Result<SysidConfig> {
    for d in 0..lbic_core::NUM_DOFS {
        let (lo, hi) = limits.u_range(d);
        // `f64::min` would replace a NaN peak by the bound: keep it for `validate` to name.
        if cfg.peak_u[d].is_finite() {
            cfg.peak_u[d] = cfg.peak_u[d].min(0.9 * lo.abs().min(hi));
        }
    }
    if quick {
        cfg.signals = 3;
        cfg.periods = 3;
        cfg.transient_periods = cfg.transient_periods.min(2);
        // A variance-chosen length (`short`) still fits in the 3 signals.
        cfg.min_signals = cfg.min_signals.min(cfg.signals);
    }
    cfg.seed = lbic_core::derive_seed(seed, "sysid");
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

/// The comparison of every identified DoF with set A over [`COMPARISON_BAND_HZ`].
pub fn deviations_from_set_a(report: &SysidReport) -> Vec<Deviation> {
    let set_a = presets::set_a();
    let [lo, hi] = COMPARISON_BAND_HZ;
    report
        .dofs
        .iter()
        .map(|d| {
            let f: Vec<f64> = d.frf.iter().map(|p| p.f_hz).collect();
            let (db, deg) = max_deviation(&d.model, &set_a[d.dof], &f, lo, hi);
            Deviation {
                dof: d.dof,
                max_gain_dev_db: db,
                max_phase_dev_deg: deg,
                band_hz: COMPARISON_BAND_HZ,
            }
        })
        .collect()
}

/// DIR/frf.csv: one row per DoF and frequency (measured BLA, variances, model, set A).
pub fn frf_csv(report: &SysidReport) -> String {
    let set_a = presets::set_a();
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

/// Identifies `plant` with `cfg` (already resolved), reporting progress as task `"sysid"`.
pub fn identify_plant(
    plant: &mut dyn lbic_core::Plant,
    cfg: &SysidConfig,
    progress: &dyn Progress,
) -> Result<SysidReport> {
    progress.begin("sysid", cfg.total_steps());
    let report = lbic_control::identify(plant, cfg, &mut |p| {
        progress.advance(
            "sysid",
            p.done_steps,
            &format!("DoF{} {:?}", p.dof, p.stage),
        );
    })
    .with_context(|| format!("identifying the {} plant", plant.name()));
    progress.end("sysid");
    report
}

/// Runs the stage: resolves the configuration, identifies the plant (the simulator in the
/// scene's arm) and writes DIR/config.json, DIR/scene.toml, DIR/model.json, DIR/frf.csv and
/// DIR/report.json (under the folder's lock, [`crate::files::lock_output`]).
pub fn run_sysid(opts: &SysidOptions, progress: &dyn Progress) -> Result<SysidOutcome> {
    opts.scene.validate()?;
    let cfg = resolve_sysid_config(
        opts.config.clone(),
        opts.quick,
        opts.seed,
        &crate::hardware::pressure_limits(opts.robot.as_ref()),
    )?;
    let mut plant = crate::hardware::open_plant_in(
        opts.plant,
        opts.robot.as_ref(),
        opts.seed,
        &opts.scene.arm,
    )?;
    let out = &opts.out;
    // One run per folder: the lock is held until the stage returns.
    let _lock = crate::files::lock_output(out, progress)?;
    opts.scene.write_beside(out)?;
    let resolved = ResolvedConfig {
        plant: opts.plant,
        seed: opts.seed,
        quick: opts.quick,
        sysid: &cfg,
    };
    write_atomic(
        &out.join("config.json"),
        serde_json::to_string_pretty(&resolved)?.as_bytes(),
    )?;
    let report = identify_plant(plant.as_mut(), &cfg, progress)?;
    // A robot ramps down to its minimum pressures here.
    plant
        .shutdown()
        .map_err(|e| anyhow::anyhow!("ending the run on {}: {e}", plant.name()))?;
    let models = report.model_set();
    models.save(&out.join("model.json"))?;
    write_atomic(&out.join("frf.csv"), frf_csv(&report).as_bytes())?;
    let deviations = deviations_from_set_a(&report);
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
    for d in report.dofs.iter().filter(|d| d.clipped_commands > 0) {
        progress.note(&format!(
            "warning: {} excitation commands of DoF{} were clipped to the pressure limits; \
             the FRF is biased there (lower peak_u in the sysid config)",
            d.clipped_commands, d.dof
        ));
    }
    Ok(SysidOutcome {
        report,
        models,
        deviations,
        plant_name: plant.name(),
    })
}

/// The figures of DIR/report.json that the reproduction collects.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SysidSummary {
    /// Robot (simulated) time of the identification, s.
    pub robot_time_s: f64,
    /// The comparison with set A.
    pub deviation_from_set_a: Vec<Deviation>,
}

/// Reads the summary of a finished stage from `dir/report.json`.
pub fn load_sysid_summary(dir: &Path) -> Result<SysidSummary> {
    crate::files::read_json(&dir.join("report.json"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_nan_peak_is_refused_by_name_not_replaced_by_the_bound() {
        let mut cfg = SysidConfig::default();
        cfg.peak_u[1] = f64::NAN;
        let sim = lbic_arm::PressureLimits::default();
        let e = resolve_sysid_config(cfg, true, 0, &sim).unwrap_err();
        assert!(format!("{e:#}").contains("peak_u[1]"), "{e:#}");
        // Large finite peaks are still kept inside both muscles' limits.
        let mut cfg = SysidConfig::default();
        cfg.peak_u[1] = 1e9;
        let r = resolve_sysid_config(cfg.clone(), true, 0, &sim).unwrap();
        assert!(r.peak_u[1] < 1800.0);
        // A robot's narrower limits (Pamy2's pam.json: DoF1 -3250..+3250) narrow the peaks.
        let pamy2 = lbic_hw::RobotConfig::pamy2().pressures;
        let r = resolve_sysid_config(SysidConfig::default(), false, 0, &pamy2).unwrap();
        for d in 0..lbic_core::NUM_DOFS {
            let (lo, hi) = pamy2.u_range(d);
            assert!(r.peak_u[d] <= 0.9 * lo.abs().min(hi) + 1e-9, "DoF{d}");
        }
        assert!(r.peak_u[1] <= 0.9 * 3250.0 + 1e-9, "{:?}", r.peak_u);
    }

    #[test]
    fn a_locked_folder_is_refused_at_once_and_left_untouched() {
        let dir = std::env::temp_dir().join(format!("lbic-sysid-lock-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let held = lbic_core::fsio::FolderLock::acquire(&dir).unwrap();
        let opts = SysidOptions {
            quick: true,
            ..SysidOptions::new(&dir, PlantKind::SetA, 0)
        };
        let e = run_sysid(&opts, &crate::progress::Silent).unwrap_err();
        assert!(
            format!("{e:#}").contains("in use by another lbic run"),
            "{e:#}"
        );
        let names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![lbic_core::fsio::LOCK_FILE]);
        drop(held);
        assert!(!dir.exists(), "the folder the lock created is removed");
    }
}
