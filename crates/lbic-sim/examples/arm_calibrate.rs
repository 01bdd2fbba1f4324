//! Calibration of the arm simulator against set A (FACTS).
//!
//! `cargo run --release -p lbic-sim --example arm_calibrate -- check [full]`
//!   identifies the default simulator with `lbic_control::sysid` (reduced or default
//!   config) and prints, per DoF, the deviation of the BLA and of the identified model from
//!   set A (gain dB, phase deg) over 0.2-4 Hz.
//! `... -- dump` prints the configuration as JSON; `ARM_CFG=file.json` (all modes) replaces
//!   the default configuration by that file.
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
        let ilc = Ilc::new(&ic, &set_a(), &y).ok()?;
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
    match mode {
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
