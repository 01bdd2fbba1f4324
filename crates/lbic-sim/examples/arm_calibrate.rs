//! Calibration of the arm simulator against set A (FACTS).
//!
//! `cargo run --release -p lbic-sim --example arm_calibrate -- check [full]`
//!   identifies the default simulator with `lbic_control::sysid` (reduced or default
//!   config) and prints, per DoF, the deviation of the BLA and of the identified model from
//!   set A (gain dB, phase deg) over 0.2-4 Hz.
//! `... -- dump` prints the configuration as JSON; `ARM_CFG=file.json` (all modes) replaces
//!   the default configuration by that file, `CAL_SET="d:name=value ..."` (all modes) then
//!   overrides fields (see `cli`).
//! `... -- opt <dof> [evals]` runs a Nelder-Mead search over that DoF's muscle size,
//!   muscle length, viscous and Coulomb friction (and its smoothing), creep element and
//!   presliding yield, printing the best and writing it as JSON (`CAL_OUT`, default
//!   `arm_opt_dof<dof>.json`). The cost is the deviation from set A (reduced identification)
//!   with a steep penalty beyond 85 % of the 3 dB / 30 deg bound, plus a large-signal term:
//!   with `CAL_REFS=DIR` (an `lbic ilc` output) the final eq. (8) error of a short ILC on its
//!   first `CAL_REFS_N` references (`CAL_ILC_IT` iterations), 1 per 5 mm; otherwise the
//!   shortfall of a full-range swing's peak rate. `CAL_FIX=l0,r0,visc,c0,vs` keeps those
//!   fields at their `ARM_CFG` values, `CAL_L0_MIN` bounds the muscle length from below,
//!   `CAL_FRIC=rate,max` penalises Coulomb + viscous + yield torque above `max` at `rate`.
//! `... -- cli <seeds> [d:name=value ...]` replays `lbic sysid --seed S` exactly (plant
//!   seed `derive_seed(S, "sim-arm")`, sysid seed `derive_seed(S, "sysid")`, all four DoFs
//!   in order, peaks capped as the CLI does) for each seed of the comma-separated list (two
//!   at a time) and prints, per DoF, the identified model's largest deviation from set A
//!   over 0.2-4 Hz with its frequency, as report.json does. `d:name=value` overrides a field
//!   of DoF `d` (names in [`set_field`]: r0 l0 braid eps visc c0 mu vs ck crate cy lag delay J).
//! `... -- fast <dof> <seeds> [d:name=value ...]` the same for one DoF, with the signals of
//!   the DoFs before it replaced by a cheap stand-in plant (same multisine phases; the noise
//!   streams differ slightly from the CLI's).
//! `... -- ilcsys <seed>` as `lbic ilc --seed S` with its default nominal (`sysid`): identifies
//!   the simulator (plant seed `derive_seed(derive_seed(S, "ilc-sysid"), "sim-arm")`), then
//!   runs the ILC of `CAL_REFS` (`CAL_REFS_N`, `CAL_ILC_IT`) with the identified models and
//!   prints the final eq. (8) error and each DoF's identified model.
//! `... -- optn <dof> <seeds> <evals> name,name,... [d:name=value ...]` Nelder-Mead over the
//!   named fields (log scale) with the cost of `fast` (worst seed, 2.7 dB / 28 deg scale) plus
//!   the swing-rate and `CAL_REFS` ILC terms of `opt` and a steep penalty on identified models
//!   with a zero of modulus above 0.99 (a non-minimum-phase nominal model breaks `lbic ilc`'s
//!   default `--nominal sysid`); prints the best overrides.

use lbic_control::presets::set_a;
use lbic_control::sysid::{SysidConfig, identify};
use lbic_sim::arm::{ArmSim, ArmSimConfig};

struct Dev {
    bla_db: f64,
    bla_deg: f64,
    model_db: f64,
    model_deg: f64,
    rows: Vec<(f64, f64, f64, f64, f64)>,
}

fn deviation(cfg: &ArmSimConfig, dof: usize, full: bool) -> Result<Dev, String> {
    let mut sim = ArmSim::new(cfg.clone()).map_err(|e| e.to_string())?;
    let mut sc = SysidConfig {
        dofs: vec![dof],
        ..SysidConfig::default()
    };
    if let Some(peak) = std::env::var("CAL_PEAK")
        .ok()
        .and_then(|s| s.parse::<f64>().ok())
    {
        sc.peak_u = [peak; 4];
    }
    if !full {
        sc.signals = 4;
        sc.periods = 3;
        sc.transient_periods = 1;
    }
    let rep = identify(&mut sim, &sc, &mut |_| {}).map_err(|e| e.to_string())?;
    let a = &set_a()[dof];
    let r = &rep.dofs[0];
    let mut d = Dev {
        bla_db: 0.0,
        bla_deg: 0.0,
        model_db: 0.0,
        model_deg: 0.0,
        rows: vec![],
    };
    for p in &r.frf {
        if p.f_hz < 0.2 - 1e-9 || p.f_hz > 4.0 + 1e-9 {
            continue;
        }
        let ga = a.freq_response(p.f_hz);
        let wrap = |x: f64| (x + 540.0) % 360.0 - 180.0;
        let db = p.mag_db - ga.mag_db();
        let deg = wrap(p.phase_deg - ga.arg().to_degrees());
        let mdb = p.model_mag_db - ga.mag_db();
        let mdeg = wrap(p.model_phase_deg - ga.arg().to_degrees());
        d.bla_db = d.bla_db.max(db.abs());
        d.bla_deg = d.bla_deg.max(deg.abs());
        d.model_db = d.model_db.max(mdb.abs());
        d.model_deg = d.model_deg.max(mdeg.abs());
        d.rows.push((p.f_hz, db, deg, mdb, mdeg));
    }
    if !full {
        return Ok(d);
    }
    println!(
        "DoF{dof}: model {:?} / {:?} nd {}; clipped commands {} of {}",
        r.model.num(),
        r.model.den(),
        r.model.delay(),
        r.clipped_commands,
        rep.steps
    );
    Ok(d)
}

fn apply(cfg: &mut ArmSimConfig, dof: usize, x: &[f64]) {
    let d = &mut cfg.dofs[dof];
    d.muscle.inner_radius_m = x[0].exp().clamp(0.002, 0.05);
    // CAL_L0_MIN: shortest muscle allowed (a +-85 deg stroke within 0..25 % contraction
    // needs about 0.4 m at r = 0.037 m).
    let l0_min = std::env::var("CAL_L0_MIN")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0.06);
    d.muscle.rest_length_m = x[1].exp().clamp(l0_min, 1.9);
    d.friction.viscous_nms = x[2].exp().min(190.0);
    d.friction.coulomb_nm = x[3].exp().min(40.0);
    d.creep.stiffness_nm_per_rad = x[4].exp().min(9000.0);
    d.creep.rate_per_s = x[5].exp().clamp(0.01, 900.0);
    if x.len() > 6 {
        d.friction.smoothing_radps = x[6].exp().clamp(0.01, 9.0);
    }
    if x.len() > 7 {
        // Keep the presliding element resolved: 20 k / tau_y dt <= 1.
        let k = d.creep.stiffness_nm_per_rad;
        d.creep.yield_nm = x[7].exp().clamp(20.0 * k * 1e-3 + 1e-6, 90.0);
    }
    if let Ok(fixed) = std::env::var("CAL_FIX") {
        // Comma-separated names kept at their ARM_CFG values: l0, visc, c0, vs.
        let base = BASE.with(|b| b.borrow().clone());
        if let Some(b) = base {
            let bd = &b.dofs[dof];
            for name in fixed.split(',') {
                match name {
                    "l0" => d.muscle.rest_length_m = bd.muscle.rest_length_m,
                    "r0" => d.muscle.inner_radius_m = bd.muscle.inner_radius_m,
                    "visc" => d.friction.viscous_nms = bd.friction.viscous_nms,
                    "c0" => d.friction.coulomb_nm = bd.friction.coulomb_nm,
                    "vs" => d.friction.smoothing_radps = bd.friction.smoothing_radps,
                    _ => {}
                }
            }
        }
    }
}

fn params(cfg: &ArmSimConfig, dof: usize) -> Vec<f64> {
    let d = &cfg.dofs[dof];
    vec![
        d.muscle.inner_radius_m.ln(),
        d.muscle.rest_length_m.ln(),
        d.friction.viscous_nms.max(1e-3).ln(),
        d.friction.coulomb_nm.max(1e-3).ln(),
        d.creep.stiffness_nm_per_rad.max(1e-2).ln(),
        d.creep.rate_per_s.ln(),
        d.friction.smoothing_radps.ln(),
        d.creep.yield_nm.max(1e-2).ln(),
    ]
}

thread_local! {
    static BASE: std::cell::RefCell<Option<ArmSimConfig>> = const { std::cell::RefCell::new(None) };
}

/// Large-signal term: mean final eq. (8) error (m) of a short ILC (set A nominal, default
/// limits) on the references of `lbic ilc` in `CAL_REFS` (first `CAL_REFS_N`, default 2).
fn ilc_error_m(cfg: &ArmSimConfig) -> Option<f64> {
    ilc_error_with(cfg, &set_a())
}

/// [`ilc_error_m`] with `models` as the nominal models.
fn ilc_error_with(cfg: &ArmSimConfig, models: &[lbic_control::TransferFunction]) -> Option<f64> {
    use lbic_control::{Ilc, IlcConfig};
    use lbic_core::Plant;
    let dir = std::env::var("CAL_REFS").ok()?;
    let n: usize = std::env::var("CAL_REFS_N")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(2);
    let it: usize = std::env::var("CAL_ILC_IT")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(8);
    let (lo, hi) = lbic_arm::PressureLimits::default().u_ranges();
    let ic = IlcConfig {
        iterations: it,
        u_min: lo,
        u_max: hi,
        ..IlcConfig::default()
    };
    let geom = lbic_arm::ArmGeometry::default();
    let mut total = 0.0;
    for r in 0..n {
        let path = format!("{dir}/refs/ref_{r:03}.csv");
        let text = std::fs::read_to_string(path).ok()?;
        let mut lines = text.lines();
        let head: Vec<&str> = lines.next()?.split(',').collect();
        let idx: Vec<usize> = ["ydes_q0_rad", "ydes_q1_rad", "ydes_q2_rad"]
            .iter()
            .filter_map(|c| head.iter().position(|h| h == c))
            .collect();
        let mut y = vec![Vec::new(); 3];
        for l in lines {
            let v: Vec<&str> = l.split(',').collect();
            for d in 0..3 {
                y[d].push(v.get(idx[d])?.parse::<f64>().ok()?);
            }
        }
        let ilc = Ilc::new(&ic, models, &y).ok()?;
        let mut sim = ArmSim::new(cfg.clone()).ok()?;
        let rest = sim.rest_q_rad();
        let run = ilc.run(&mut sim, &mut |_| {}).ok()?;
        let last = run.iterations.last()?;
        let q = y[0].len();
        let e: f64 = (0..q)
            .map(|k| {
                let a = geom.fk_world(&std::array::from_fn(|d| rest[d] + y[d][k]));
                let b = geom.fk_world(&std::array::from_fn(|d| rest[d] + last.y[d][k]));
                ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
            })
            .sum::<f64>()
            / q as f64;
        total += e;
    }
    Some(total / n as f64)
}

/// Largest rate of `dof` during a full-range swing (0.75 s at the lowest admissible u, then
/// 0.75 s at the highest), rad/s.
fn swing_peak_rate(cfg: &ArmSimConfig, dof: usize) -> Result<f64, String> {
    use lbic_core::Plant;
    let mut sim = ArmSim::new(cfg.clone()).map_err(|e| e.to_string())?;
    let (lo, hi) = cfg.pressures.u_range(dof);
    sim.reset().map_err(|e| e.to_string())?;
    let mut peak: f64 = 0.0;
    for k in 0..150 {
        let mut u = [0.0; 4];
        u[dof] = if k < 75 { lo } else { hi };
        let o = sim.step(&u).map_err(|e| e.to_string())?;
        peak = peak.max(o.dq_radps.map_or(0.0, |d| d[dof].abs()));
    }
    Ok(peak)
}

/// Peak swing rates the real robot reaches (robot_ball_2022 logs: 8.0, 5.1, 7.0, 7.4 rad/s), 80 %.
const RATE_TARGET: [f64; 4] = [6.4, 4.0, 5.6, 5.9];

fn cost(cfg: &ArmSimConfig, dof: usize, x: &[f64]) -> f64 {
    let mut c = cfg.clone();
    apply(&mut c, dof, x);
    let full = std::env::var("CAL_FULL").is_ok();
    match deviation(&c, dof, full) {
        Ok(d) => {
            let mut s = 0.0;
            for r in &d.rows {
                s += (r.1 / 3.0).powi(2) + (r.2 / 30.0).powi(2);
            }
            let speed = if std::env::var("CAL_REFS").is_ok() {
                // 1 per 5 mm of final ILC error.
                ilc_error_m(&c).map_or(1e3, |e| e / 0.005)
            } else {
                match swing_peak_rate(&c, dof) {
                    Ok(p) => 3.0 * ((RATE_TARGET[dof] - p) / RATE_TARGET[dof]).max(0.0),
                    Err(_) => 1e3,
                }
            };
            // CAL_FRIC=rate,max: friction budget at a stroke rate (rad/s), N m: 0.5 per N m by
            // which Coulomb + viscous + presliding yield exceed `max` there.
            let fric = std::env::var("CAL_FRIC")
                .ok()
                .and_then(|s| {
                    let v: Vec<f64> = s.split(',').filter_map(|x| x.parse().ok()).collect();
                    (v.len() == 2).then(|| (v[0], v[1]))
                })
                .map_or(0.0, |(rate, max)| {
                    let p = &c.dofs[dof];
                    let f =
                        p.friction.coulomb_nm + p.friction.viscous_nms * rate + p.creep.yield_nm;
                    0.5 * (f - max).max(0.0)
                });
            let worst = (d.bla_db / 3.0).max(d.bla_deg / 30.0) + fric;
            // Keep a margin to the 3 dB / 30 deg bound (the reduced identification is noisy).
            let bound = 20.0 * (worst - 0.85).max(0.0);
            worst + bound + s / d.rows.len() as f64 + speed
        }
        Err(_) => 1e9,
    }
}

fn nelder_mead(f: &mut dyn FnMut(&[f64]) -> f64, x0: Vec<f64>, evals: usize) -> (Vec<f64>, f64) {
    let n = x0.len();
    let mut pts: Vec<Vec<f64>> = vec![x0.clone()];
    for i in 0..n {
        let mut p = x0.clone();
        p[i] += std::env::var("CAL_STEP")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(0.3);
        pts.push(p);
    }
    let mut vals: Vec<f64> = pts.iter().map(|p| f(p)).collect();
    let mut used = n + 1;
    while used < evals {
        let mut idx: Vec<usize> = (0..=n).collect();
        idx.sort_by(|&a, &b| vals[a].total_cmp(&vals[b]));
        pts = idx.iter().map(|&i| pts[i].clone()).collect();
        vals = idx.iter().map(|&i| vals[i]).collect();
        let c: Vec<f64> = (0..n)
            .map(|j| pts[..n].iter().map(|p| p[j]).sum::<f64>() / n as f64)
            .collect();
        let lerp = |t: f64, p: &Vec<f64>| -> Vec<f64> {
            (0..n).map(|j| c[j] + t * (p[j] - c[j])).collect()
        };
        let xr = lerp(-1.0, &pts[n]);
        let fr = f(&xr);
        used += 1;
        if fr < vals[0] {
            let xe = lerp(-2.0, &pts[n]);
            let fe = f(&xe);
            used += 1;
            if fe < fr {
                pts[n] = xe;
                vals[n] = fe;
            } else {
                pts[n] = xr;
                vals[n] = fr;
            }
        } else if fr < vals[n - 1] {
            pts[n] = xr;
            vals[n] = fr;
        } else {
            let xc = lerp(0.5, &pts[n]);
            let fc = f(&xc);
            used += 1;
            if fc < vals[n] {
                pts[n] = xc;
                vals[n] = fc;
            } else {
                for i in 1..=n {
                    pts[i] = (0..n)
                        .map(|j| pts[0][j] + 0.5 * (pts[i][j] - pts[0][j]))
                        .collect();
                    vals[i] = f(&pts[i]);
                    used += 1;
                }
            }
        }
        eprintln!(
            "evals {used} best {:.4} {:?}",
            vals[0],
            pts[0].iter().map(|v| v.exp()).collect::<Vec<_>>()
        );
    }
    let b = (0..=n)
        .min_by(|&a, &b| vals[a].total_cmp(&vals[b]))
        .unwrap_or(0);
    (pts[b].clone(), vals[b])
}

/// Sets the field `name` of DoF `dof` (`J` adds forearm armature, kg m^2); unknown names are an error.
fn set_field(cfg: &mut ArmSimConfig, dof: usize, name: &str, v: f64) -> Result<(), String> {
    let d = &mut cfg.dofs[dof];
    match name {
        "r0" => d.muscle.inner_radius_m = v,
        "l0" => d.muscle.rest_length_m = v,
        "braid" => d.muscle.braid_angle_deg = v,
        "eps" => d.muscle.rest_mean_contraction = v,
        "visc" => d.friction.viscous_nms = v,
        "c0" => d.friction.coulomb_nm = v,
        "mu" => d.friction.coulomb_per_tension = v,
        "vs" => d.friction.smoothing_radps = v,
        "ck" => d.creep.stiffness_nm_per_rad = v,
        "crate" => d.creep.rate_per_s = v,
        "cy" => d.creep.yield_nm = v,
        "lag" => d.pressure_lag_s = v,
        "delay" => d.valve_delay_substeps = v.round().max(0.0) as u32,
        "J" => cfg.chain.armature_kgm2[dof] = v,
        _ => return Err(format!("unknown field {name}")),
    }
    Ok(())
}

fn get_field(cfg: &ArmSimConfig, dof: usize, name: &str) -> f64 {
    let d = &cfg.dofs[dof];
    match name {
        "r0" => d.muscle.inner_radius_m,
        "l0" => d.muscle.rest_length_m,
        "braid" => d.muscle.braid_angle_deg,
        "eps" => d.muscle.rest_mean_contraction,
        "visc" => d.friction.viscous_nms,
        "c0" => d.friction.coulomb_nm,
        "mu" => d.friction.coulomb_per_tension,
        "vs" => d.friction.smoothing_radps,
        "ck" => d.creep.stiffness_nm_per_rad,
        "crate" => d.creep.rate_per_s,
        "cy" => d.creep.yield_nm,
        "lag" => d.pressure_lag_s,
        "delay" => f64::from(d.valve_delay_substeps),
        "J" => cfg.chain.armature_kgm2[dof],
        _ => f64::NAN,
    }
}

/// Applies `d:name=value` overrides.
fn apply_overrides(cfg: &mut ArmSimConfig, args: &[String]) -> Result<(), String> {
    for a in args {
        let (dn, v) = a.split_once('=').ok_or(format!("bad override {a}"))?;
        let (d, n) = dn.split_once(':').ok_or(format!("bad override {a}"))?;
        let d: usize = d.parse().map_err(|_| format!("bad dof in {a}"))?;
        let v: f64 = v.parse().map_err(|_| format!("bad value in {a}"))?;
        set_field(cfg, d, n, v)?;
    }
    Ok(())
}

fn parse_seeds(s: &str) -> Vec<u64> {
    s.split(',').filter_map(|x| x.parse().ok()).collect()
}

/// Per identified DoF: (dof, max dB, f of max dB, max deg, f of max deg) of the model vs set A,
/// and the largest modulus of the model's zeros (>= 1: non-minimum phase, which the lifted
/// inverse of the ILC cannot use; set A is minimum phase).
type CliDev = Vec<(usize, f64, f64, f64, f64, f64)>;

/// Largest modulus of the roots of `b0 z^n + b1 z^(n-1) + ...` (n <= 2; 0 for n = 0).
fn max_zero_modulus(b: &[f64]) -> f64 {
    match b {
        [b0, b1] => (b1 / b0).abs(),
        [b0, b1, b2] => {
            let disc = b1 * b1 - 4.0 * b0 * b2;
            if disc < 0.0 {
                (b2 / b0).abs().sqrt()
            } else {
                let s = disc.sqrt();
                ((-b1 + s) / (2.0 * b0))
                    .abs()
                    .max(((-b1 - s) / (2.0 * b0)).abs())
            }
        }
        _ => 0.0,
    }
}

/// Stand-in plant: a first-order lag around rest for the DoFs identified before `from_dof`
/// (their signals only advance the multisine generator), the simulator afterwards.
struct Skip {
    sim: ArmSim,
    resets: usize,
    skip_resets: usize,
    y: [f64; 4],
}

impl lbic_core::Plant for Skip {
    fn reset(&mut self) -> Result<lbic_core::Observation, lbic_core::PlantError> {
        self.resets += 1;
        self.y = [0.0; 4];
        self.sim.reset()
    }
    fn step(&mut self, u: &[f64; 4]) -> Result<lbic_core::Observation, lbic_core::PlantError> {
        if self.resets <= self.skip_resets {
            let rest = self.sim.rest_q_rad();
            for d in 0..4 {
                self.y[d] = 0.9 * self.y[d] + 1e-6 * u[d];
            }
            return Ok(lbic_core::Observation {
                t_ns: 0,
                q_rad: std::array::from_fn(|d| rest[d] + self.y[d]),
                dq_radps: None,
                pressures: None,
            });
        }
        self.sim.step(u)
    }
    fn rest_q_rad(&self) -> [f64; 4] {
        self.sim.rest_q_rad()
    }
    fn stats(&self) -> lbic_core::PlantStats {
        self.sim.stats()
    }
    fn name(&self) -> String {
        self.sim.name()
    }
}

/// `lbic sysid --seed seed` on `cfg` (the CLI's seeds and peaks); `only`: identify DoFs up to
/// this one with the stand-in for the earlier ones, report only it.
fn cli_dev(cfg: &ArmSimConfig, seed: u64, only: Option<usize>) -> Result<CliDev, String> {
    use lbic_core::derive_seed;
    let mut c = cfg.clone();
    c.seed = derive_seed(seed, "sim-arm");
    let sim = ArmSim::new(c).map_err(|e| e.to_string())?;
    let mut sc = SysidConfig::default();
    let limits = lbic_arm::PressureLimits::default();
    for d in 0..4 {
        let (lo, hi) = limits.u_range(d);
        sc.peak_u[d] = sc.peak_u[d].min(0.9 * lo.abs().min(hi));
    }
    sc.seed = derive_seed(seed, "sysid");
    let mut plant = Skip {
        sim,
        resets: 0,
        skip_resets: 0,
        y: [0.0; 4],
    };
    if let Some(d) = only {
        sc.dofs = (0..=d).collect();
        plant.skip_resets = d * sc.signals;
    }
    let rep = identify(&mut plant, &sc, &mut |_| {}).map_err(|e| e.to_string())?;
    let a = set_a();
    let mut out = Vec::new();
    for r in &rep.dofs {
        if only.is_some_and(|d| d != r.dof) {
            continue;
        }
        if std::env::var("CAL_ROWS").is_ok() {
            println!(
                "  DoF{} model b {:?} a {:?} nd {}",
                r.dof,
                r.model.num(),
                r.model.den(),
                r.model.delay()
            );
        }
        let (mut db, mut fdb, mut deg, mut fdeg) = (0.0, 0.0, 0.0, 0.0);
        for p in r
            .frf
            .iter()
            .filter(|p| p.f_hz >= 0.2 - 1e-9 && p.f_hz <= 4.0 + 1e-9)
        {
            let (g, ga) = (
                r.model.freq_response(p.f_hz),
                a[r.dof].freq_response(p.f_hz),
            );
            let e_db = (g.mag_db() - ga.mag_db()).abs();
            let e_deg = lbic_control::complex::wrap_angle(g.arg() - ga.arg())
                .abs()
                .to_degrees();
            if std::env::var("CAL_ROWS").is_ok() {
                let bla = lbic_control::C64::new(p.bla_re, p.bla_im);
                println!(
                    "  DoF{} f {:.1}: model {:+.2} dB {:+.1} deg  BLA {:+.2} dB {:+.1} deg",
                    r.dof,
                    p.f_hz,
                    g.mag_db() - ga.mag_db(),
                    lbic_control::complex::wrap_angle(g.arg() - ga.arg()).to_degrees(),
                    bla.mag_db() - ga.mag_db(),
                    lbic_control::complex::wrap_angle(bla.arg() - ga.arg()).to_degrees()
                );
            }
            if e_db > db {
                (db, fdb) = (e_db, p.f_hz);
            }
            if e_deg > deg {
                (deg, fdeg) = (e_deg, p.f_hz);
            }
        }
        out.push((r.dof, db, fdb, deg, fdeg, max_zero_modulus(r.model.num())));
    }
    Ok(out)
}

/// `cli_dev` for several seeds, two threads.
fn cli_devs(cfg: &ArmSimConfig, seeds: &[u64], only: Option<usize>) -> Vec<(u64, CliDev)> {
    let mut out = Vec::new();
    for pair in seeds.chunks(2) {
        std::thread::scope(|s| {
            let h: Vec<_> = pair
                .iter()
                .map(|&sd| s.spawn(move || (sd, cli_dev(cfg, sd, only))))
                .collect();
            for j in h {
                if let Ok((sd, Ok(d))) = j.join() {
                    out.push((sd, d));
                }
            }
        });
    }
    out
}

fn print_devs(devs: &[(u64, CliDev)]) {
    for (sd, d) in devs {
        for (dof, db, fdb, deg, fdeg, zmax) in d {
            println!(
                "seed {sd} DoF{dof}: {db:.2} dB at {fdb:.1} Hz, {deg:.1} deg at {fdeg:.1} Hz; max |zero| {zmax:.3}"
            );
        }
    }
}

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().collect();
    let mode = args.get(1).map(String::as_str).unwrap_or("check");
    let mut cfg = match std::env::var("ARM_CFG") {
        Ok(p) => {
            let s = std::fs::read_to_string(&p).map_err(|e| format!("{p}: {e}"))?;
            serde_json::from_str(&s).map_err(|e| format!("{p}: {e}"))?
        }
        Err(_) => ArmSimConfig::default(),
    };
    if let Some(seed) = std::env::var("SIM_SEED").ok().and_then(|s| s.parse().ok()) {
        cfg.seed = seed;
    }
    if let Ok(set) = std::env::var("CAL_SET") {
        let ov: Vec<String> = set.split_whitespace().map(str::to_string).collect();
        apply_overrides(&mut cfg, &ov)?;
    }
    match mode {
        "cli" | "fast" => {
            let (only, at) = if mode == "fast" {
                (args.get(2).and_then(|s| s.parse().ok()), 3)
            } else {
                (None, 2)
            };
            let seeds = parse_seeds(args.get(at).map_or("0", String::as_str));
            apply_overrides(&mut cfg, args.get(at + 1..).unwrap_or(&[]))?;
            print_devs(&cli_devs(&cfg, &seeds, only));
        }
        "ilcsys" => {
            use lbic_core::derive_seed;
            let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0);
            let mut c = cfg.clone();
            c.seed = derive_seed(derive_seed(seed, "ilc-sysid"), "sim-arm");
            let mut sim = ArmSim::new(c).map_err(|e| e.to_string())?;
            let mut sc = SysidConfig::default();
            let limits = lbic_arm::PressureLimits::default();
            for d in 0..4 {
                let (lo, hi) = limits.u_range(d);
                sc.peak_u[d] = sc.peak_u[d].min(0.9 * lo.abs().min(hi));
            }
            sc.seed = derive_seed(seed, "sysid");
            let rep = identify(&mut sim, &sc, &mut |_| {}).map_err(|e| e.to_string())?;
            let models = rep.model_set().dofs;
            for (d, m) in models.iter().enumerate() {
                println!("DoF{d}: b {:?} a {:?} nd {}", m.num(), m.den(), m.delay());
            }
            match ilc_error_with(&cfg, &models) {
                Some(e) => println!("ILC (sysid nominal) final error {:.1} mm", 1e3 * e),
                None => println!("ILC failed (CAL_REFS unset or unreadable?)"),
            }
        }
        "optn" => {
            let dof: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(2);
            let seeds = parse_seeds(args.get(3).map_or("0", String::as_str));
            let evals: usize = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(60);
            let names: Vec<String> = args
                .get(5)
                .map_or("", String::as_str)
                .split(',')
                .map(str::to_string)
                .collect();
            apply_overrides(&mut cfg, args.get(6..).unwrap_or(&[]))?;
            let x0: Vec<f64> = names.iter().map(|n| get_field(&cfg, dof, n).ln()).collect();
            let base = cfg.clone();
            let make = |x: &[f64]| -> Result<ArmSimConfig, String> {
                let mut c = base.clone();
                for (n, v) in names.iter().zip(x) {
                    set_field(&mut c, dof, n, v.exp())?;
                }
                c.validate().map_err(|e| e.to_string())?;
                Ok(c)
            };
            let mut f = |x: &[f64]| -> f64 {
                let Ok(c) = make(x) else { return 1e9 };
                let devs = cli_devs(&c, &seeds, Some(dof));
                if devs.len() != seeds.len() {
                    return 1e9;
                }
                let worst = devs
                    .iter()
                    .flat_map(|(_, d)| d.iter().map(|e| (e.1 / 2.7).max(e.3 / 28.0)))
                    .fold(0.0, f64::max);
                let mean = devs
                    .iter()
                    .flat_map(|(_, d)| d.iter().map(|e| (e.1 / 2.7).max(e.3 / 28.0)))
                    .sum::<f64>()
                    / devs.len() as f64;
                let speed = if std::env::var("CAL_REFS").is_ok() {
                    ilc_error_m(&c).map_or(1e3, |e| e / 0.005)
                } else {
                    swing_peak_rate(&c, dof).map_or(1e3, |p| {
                        3.0 * ((RATE_TARGET[dof] - p) / RATE_TARGET[dof]).max(0.0)
                    })
                };
                // Minimum phase (as set A): 20 per 0.01 of zero modulus beyond 0.99.
                let zmax = devs
                    .iter()
                    .flat_map(|(_, d)| d.iter().map(|e| e.5))
                    .fold(0.0, f64::max);
                let nmp = 2000.0 * (zmax - 0.99).max(0.0);
                let v = worst + 10.0 * (worst - 1.0).max(0.0) + 0.3 * mean + speed + nmp;
                eprintln!(
                    "  {:?} -> worst {worst:.3} mean {mean:.3} speed {speed:.3} zmax {zmax:.3} cost {v:.4}",
                    x.iter().map(|v| v.exp()).collect::<Vec<_>>()
                );
                v
            };
            let (x, v) = nelder_mead(&mut f, x0, evals);
            let ov: Vec<String> = names
                .iter()
                .zip(&x)
                .map(|(n, v)| format!("{dof}:{n}={:.5}", v.exp()))
                .collect();
            println!("best cost {v:.4}: {}", ov.join(" "));
        }
        "dump" => {
            println!(
                "{}",
                serde_json::to_string_pretty(&cfg).map_err(|e| e.to_string())?
            );
        }
        "opt" => {
            let dof: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0);
            let evals: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(150);
            BASE.with(|b| *b.borrow_mut() = Some(cfg.clone()));
            let x0 = params(&cfg, dof);
            let (x, v) = nelder_mead(&mut |x| cost(&cfg, dof, x), x0, evals);
            let mut c = cfg.clone();
            apply(&mut c, dof, &x);
            println!("DoF{dof} cost {v:.4}: {:#?}", c.dofs[dof]);
            if let Some(e) = ilc_error_m(&c) {
                println!("  ILC final error {:.1} mm", 1e3 * e);
            }
            std::fs::write(
                std::env::var("CAL_OUT").unwrap_or_else(|_| format!("arm_opt_dof{dof}.json")),
                serde_json::to_string_pretty(&c).map_err(|e| e.to_string())?,
            )
            .map_err(|e| e.to_string())?;
            let d = deviation(&c, dof, false)?;
            println!(
                "  BLA max {:.2} dB {:.1} deg, swing peak rate {:.2} rad/s",
                d.bla_db,
                d.bla_deg,
                swing_peak_rate(&c, dof)?
            );
        }
        "eval" => {
            // eval <dof> r0 L0 viscous coulomb creep_k creep_rate delay
            let dof: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(2);
            let v: Vec<f64> = args[3..].iter().filter_map(|s| s.parse().ok()).collect();
            let mut c = cfg.clone();
            if v.len() >= 6 {
                let x: Vec<f64> = v[..6].iter().map(|a| a.max(1e-9).ln()).collect();
                apply(&mut c, dof, &x);
            }
            if v.len() >= 7 {
                c.dofs[dof].valve_delay_substeps = v[6] as u32;
            }
            if v.len() >= 8 {
                c.dofs[dof].friction.smoothing_radps = v[7];
            }
            let d = deviation(&c, dof, true)?;
            println!(
                "BLA {:.2} dB {:.1} deg model {:.2} dB {:.1} deg; swing peak rate {:.2} rad/s",
                d.bla_db,
                d.bla_deg,
                d.model_db,
                d.model_deg,
                swing_peak_rate(&c, dof)?
            );
            for r in d.rows.iter().step_by(5) {
                println!("   f {:.1} Hz  BLA {:+.2} dB {:+.1} deg", r.0, r.1, r.2);
            }
        }
        "pose" => {
            // Identify around another equilibrium (a hitting posture): how far the linear
            // model of rest is from the dynamics elsewhere.
            let mut c = cfg.clone();
            c.rest_q_rad = [0.5, 1.2, 0.6, 0.0];
            for dof in 0..3 {
                let d = deviation(&c, dof, true)?;
                println!(
                    "pose {:?} DoF{dof}: BLA vs set A max {:.2} dB {:.1} deg",
                    c.rest_q_rad, d.bla_db, d.bla_deg
                );
            }
        }
        "grid" => {
            let dof: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(2);
            for delay in [0u32, 3, 10] {
                for lag in [cfg.dofs[dof].pressure_lag_s, 0.03] {
                    let mut c = cfg.clone();
                    c.dofs[dof].valve_delay_substeps = delay;
                    c.dofs[dof].pressure_lag_s = lag;
                    let d = deviation(&c, dof, true)?;
                    println!(
                        "delay {delay} lag {lag}: BLA {:.2} dB {:.1} deg model {:.2} dB {:.1} deg",
                        d.bla_db, d.bla_deg, d.model_db, d.model_deg
                    );
                }
            }
        }
        _ => {
            let full = args.get(2).map(|s| s == "full").unwrap_or(false);
            let dofs: Vec<usize> = if full {
                vec![0, 1, 2, 3]
            } else {
                vec![0, 1, 2]
            };
            for dof in dofs {
                let d = deviation(&cfg, dof, full)?;
                println!(
                    "DoF{dof}: BLA vs set A max {:.2} dB {:.1} deg; identified model vs set A max {:.2} dB {:.1} deg",
                    d.bla_db, d.bla_deg, d.model_db, d.model_deg
                );
                for r in d.rows.iter().step_by(if full { 2 } else { 4 }) {
                    println!(
                        "   f {:.1} Hz  BLA {:+.2} dB {:+.1} deg  model {:+.2} dB {:+.1} deg",
                        r.0, r.1, r.2, r.3, r.4
                    );
                }
            }
        }
    }
    Ok(())
}
