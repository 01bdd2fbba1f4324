//! ILC on the simulator for references written by `lbic ilc` (its `refs/ref_NNN.csv`,
//! columns `ydes_q0_rad..ydes_q2_rad`), with set A as the nominal model and the default
//! ILC configuration (Table 1, FACTS limits): per reference the eq. (8) end-effector error
//! of the first and last iteration, the share of samples at a pressure limit, and the
//! peak joint rates reached. Lets the simulator be recalibrated without the CLI.
//!
//! `cargo run --release -p lbic-sim --example arm_ilc -- DIR [iterations] [max_refs]`
//! `ARM_ILC_DUMP=prefix` writes `prefix_N.txt` (per sample: y_des, y, u of DoF0-2, last
//! iteration). `ARM_CFG=cfg.json` replaces the default simulator configuration (an `ArmSimConfig`).

use lbic_arm::{ArmGeometry, PressureLimits};
use lbic_control::presets::set_a;
use lbic_control::{Ilc, IlcConfig};
use lbic_core::Plant;
use lbic_sim::arm::{ArmSim, ArmSimConfig};

fn load_cfg() -> Result<ArmSimConfig, String> {
    match std::env::var("ARM_CFG") {
        Ok(p) => {
            let s = std::fs::read_to_string(&p).map_err(|e| format!("{p}: {e}"))?;
            serde_json::from_str(&s).map_err(|e| format!("{p}: {e}"))
        }
        Err(_) => Ok(ArmSimConfig::default()),
    }
}

fn read_ref(path: &std::path::Path) -> Result<Vec<Vec<f64>>, String> {
    let s = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut lines = s.lines();
    let head: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n);
    let idx: Vec<usize> = ["ydes_q0_rad", "ydes_q1_rad", "ydes_q2_rad"]
        .iter()
        .filter_map(|n| col(n))
        .collect();
    if idx.len() != 3 {
        return Err(format!("{}: no ydes columns", path.display()));
    }
    let mut y = vec![Vec::new(); 3];
    for l in lines {
        let v: Vec<&str> = l.split(',').collect();
        for d in 0..3 {
            y[d].push(v[idx[d]].parse::<f64>().map_err(|e| e.to_string())?);
        }
    }
    Ok(y)
}

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().collect();
    let dir = std::path::PathBuf::from(args.get(1).ok_or("usage: arm_ilc DIR [it] [n]")?);
    let iterations: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(30);
    let max_refs: usize = args
        .get(3)
        .and_then(|s| s.parse().ok())
        .unwrap_or(usize::MAX);
    let cfg = load_cfg()?;
    let (lo, hi) = PressureLimits::default().u_ranges();
    let ilc_cfg = IlcConfig {
        iterations,
        u_min: lo,
        u_max: hi,
        ..IlcConfig::default()
    };
    let models = set_a();
    let geom = ArmGeometry::default();
    let mut files: Vec<_> = std::fs::read_dir(dir.join("refs"))
        .map_err(|e| e.to_string())?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let n = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
            n.starts_with("ref_") && n.ends_with(".csv") && !n.contains("history")
        })
        .collect();
    files.sort();
    let (mut first_sum, mut last_sum, mut n) = (0.0, 0.0, 0usize);
    let mut per_it_sum = vec![0.0; iterations];
    for f in files.iter().take(max_refs) {
        let y_des = read_ref(f)?;
        let ilc = Ilc::new(&ilc_cfg, &models, &y_des).map_err(|e| e.to_string())?;
        let mut sim = ArmSim::new(cfg.clone()).map_err(|e| e.to_string())?;
        let rest = sim.rest_q_rad();
        let run = ilc.run(&mut sim, &mut |_| {}).map_err(|e| e.to_string())?;
        let ee = |y: &[Vec<f64>]| -> f64 {
            let q = y_des[0].len();
            (0..q)
                .map(|k| {
                    let a = geom.fk_world(&std::array::from_fn(|d| rest[d] + y_des[d][k]));
                    let b = geom.fk_world(&std::array::from_fn(|d| rest[d] + y[d][k]));
                    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
                })
                .sum::<f64>()
                / q as f64
        };
        let errs: Vec<f64> = run.iterations.iter().map(|r| ee(&r.y)).collect();
        for (i, e) in errs.iter().enumerate() {
            per_it_sum[i] += e;
        }
        let last = &run.iterations[run.iterations.len() - 1];
        let q = y_des[0].len() as f64;
        let sat: Vec<f64> = (0..3)
            .map(|d| {
                last.u[d]
                    .iter()
                    .filter(|&&u| u <= lo[d] + 1.0 || u >= hi[d] - 1.0)
                    .count() as f64
                    / q
            })
            .collect();
        let peak: Vec<f64> = (0..3)
            .map(|d| {
                last.y[d]
                    .windows(2)
                    .map(|w| ((w[1] - w[0]) / 0.01).abs())
                    .fold(0.0, f64::max)
            })
            .collect();
        println!(
            "{}: ee first {:.1} mm best {:.1} last {:.1} mm; joint rms last {:.4?} rad; at limit {:.2?}; peak rate {:.1?} rad/s",
            f.file_name().and_then(|n| n.to_str()).unwrap_or("?"),
            1e3 * errs[0],
            1e3 * errs.iter().copied().fold(f64::INFINITY, f64::min),
            1e3 * errs[errs.len() - 1],
            last.rms_rad,
            sat,
            peak
        );
        if let Ok(dump) = std::env::var("ARM_ILC_DUMP") {
            // k, then per DoF y_des, y, u of the last iteration.
            let mut out = String::new();
            for k in 0..y_des[0].len() {
                out.push_str(&format!("{k}"));
                for d in 0..3 {
                    out.push_str(&format!(
                        " {:.4} {:.4} {:.0}",
                        y_des[d][k], last.y[d][k], last.u[d][k]
                    ));
                }
                out.push('\n');
            }
            std::fs::write(format!("{dump}_{n}.txt"), out).map_err(|e| e.to_string())?;
        }
        first_sum += errs[0];
        last_sum += errs[errs.len() - 1];
        n += 1;
    }
    let nf = n.max(1) as f64;
    println!(
        "mean over {n}: first {:.1} mm, final {:.1} mm; per iteration {:.1?}",
        1e3 * first_sum / nf,
        1e3 * last_sum / nf,
        per_it_sum.iter().map(|s| 1e3 * s / nf).collect::<Vec<_>>()
    );
    Ok(())
}
