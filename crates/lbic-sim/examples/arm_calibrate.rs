//! Calibration of the arm simulator against set A (FACTS).
//!
//! `cargo run --release -p lbic-sim --example arm_calibrate -- check [full]`
//!   identifies the default simulator with `lbic_control::sysid` (reduced or default
//!   config) and prints, per DoF, the deviation of the BLA and of the identified model from
//!   set A (gain dB, phase deg) over 0.2-4 Hz.
//! `... -- opt <dof> [evals]` runs a Nelder-Mead search over that DoF's muscle size,
//!   muscle length, viscous and Coulomb friction and creep element, printing the best.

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
    d.muscle.rest_length_m = x[1].exp().clamp(0.06, 1.9);
    d.friction.viscous_nms = x[2].exp().min(190.0);
    d.friction.coulomb_nm = x[3].exp().min(40.0);
    d.creep.stiffness_nm_per_rad = x[4].exp().min(9000.0);
    d.creep.rate_per_s = x[5].exp().clamp(0.01, 900.0);
    if x.len() > 6 {
        d.friction.smoothing_radps = x[6].exp().clamp(0.01, 9.0);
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
    ]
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
            let speed = match swing_peak_rate(&c, dof) {
                Ok(p) => 3.0 * ((RATE_TARGET[dof] - p) / RATE_TARGET[dof]).max(0.0),
                Err(_) => 1e3,
            };
            (d.bla_db / 3.0).max(d.bla_deg / 30.0) + s / d.rows.len() as f64 + speed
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
    let mut cfg = ArmSimConfig::default();
    if let Some(seed) = std::env::var("SIM_SEED").ok().and_then(|s| s.parse().ok()) {
        cfg.seed = seed;
    }
    match mode {
        "opt" => {
            let dof: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0);
            let evals: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(150);
            let x0 = params(&cfg, dof);
            let (x, v) = nelder_mead(&mut |x| cost(&cfg, dof, x), x0, evals);
            let mut c = cfg.clone();
            apply(&mut c, dof, &x);
            println!("DoF{dof} cost {v:.4}: {:#?}", c.dofs[dof]);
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
