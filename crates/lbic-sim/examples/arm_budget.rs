//! Torque budget of a reference: the joint torque the muscles must supply to follow it
//! (inverse dynamics `M q'' + C q' + g` plus friction at the reference rates, the presliding
//! element at its yield torque), against what the muscles can give at the pressure limits
//! at that angle (static force law, pressures settled, hysteresis ignored).
//!
//! `cargo run --release -p lbic-sim --example arm_budget -- DIR/refs/ref_000.csv`
//! (`ARM_CFG=cfg.json` replaces the default configuration). Prints per DoF the largest
//! required torque, the share of samples where the requirement exceeds the limit torque,
//! and the worst deficit.

use lbic_sim::arm::{ArmModel, ArmSimConfig};

fn main() -> Result<(), String> {
    let path = std::env::args().nth(1).ok_or("usage: arm_budget REF.csv")?;
    let cfg: ArmSimConfig = match std::env::var("ARM_CFG") {
        Ok(p) => serde_json::from_str(&std::fs::read_to_string(&p).map_err(|e| e.to_string())?)
            .map_err(|e| e.to_string())?,
        Err(_) => ArmSimConfig::default(),
    };
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{path}: {e}"))?;
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let idx: Vec<usize> = ["ydes_q0_rad", "ydes_q1_rad", "ydes_q2_rad"]
        .iter()
        .filter_map(|c| head.iter().position(|h| h == c))
        .collect();
    let mut y: Vec<[f64; 3]> = vec![[0.0; 3]];
    for l in lines {
        let v: Vec<&str> = l.split(',').collect();
        let mut row = [0.0; 3];
        for d in 0..3 {
            row[d] = v[idx[d]].parse::<f64>().map_err(|e| e.to_string())?;
        }
        y.push(row);
    }
    let model = ArmModel::new(cfg.clone()).map_err(|e| e.to_string())?;
    let rest = cfg.rest_q_rad;
    let dt = 0.01;
    let (lo, hi) = cfg.pressures.u_ranges();
    let mut need_max = [0.0f64; 3];
    let mut short = [0usize; 3];
    let mut deficit = [0.0f64; 3];
    let mut parts_at_worst = [[0.0f64; 4]; 3];
    let n = y.len();
    for k in 1..n - 1 {
        let q: [f64; 4] = std::array::from_fn(|d| if d < 3 { rest[d] + y[k][d] } else { rest[3] });
        let dq: [f64; 4] = std::array::from_fn(|d| {
            if d < 3 {
                (y[k + 1][d] - y[k - 1][d]) / (2.0 * dt)
            } else {
                0.0
            }
        });
        let ddq: [f64; 4] = std::array::from_fn(|d| {
            if d < 3 {
                (y[k + 1][d] - 2.0 * y[k][d] + y[k - 1][d]) / (dt * dt)
            } else {
                0.0
            }
        });
        let inertial = model.chain().rnea(&q, &dq, &ddq);
        let gravity = model.chain().gravity_torques(&q);
        let p_at = |u: [f64; 4]| -> [[f64; 2]; 4] {
            std::array::from_fn(|d| {
                [
                    cfg.pressures.anchor_ago[d] + u[d],
                    cfg.pressures.anchor_ant[d] - u[d],
                ]
            })
        };
        let (t_lo, ten_lo) = model.muscle_torques(&q, &p_at(lo));
        let (t_hi, ten_hi) = model.muscle_torques(&q, &p_at(hi));
        for d in 0..3 {
            let p = &cfg.dofs[d];
            let f = &p.friction;
            let ten = 0.5 * (ten_lo[d] + ten_hi[d]);
            let c = f.coulomb_nm + f.coulomb_per_tension * ten;
            let v = dq[d] / f.smoothing_radps;
            let fric = c * v / (1.0 + v * v).sqrt() + f.viscous_nms * dq[d];
            let slip = if p.creep.yield_nm > 0.0 {
                p.creep.yield_nm * dq[d].signum() * (dq[d].abs() > 0.05) as u8 as f64
            } else {
                0.0
            };
            let need = inertial[d] + fric + slip;
            need_max[d] = need_max[d].max(need.abs());
            let (a, b) = (t_lo[d].min(t_hi[d]), t_lo[d].max(t_hi[d]));
            let miss = if need > b {
                need - b
            } else if need < a {
                a - need
            } else {
                0.0
            };
            if miss > 0.0 {
                short[d] += 1;
            }
            if miss > deficit[d] {
                deficit[d] = miss;
                parts_at_worst[d] = [inertial[d] - gravity[d], gravity[d], fric + slip, b.max(-a)];
            }
        }
    }
    for d in 0..3 {
        println!(
            "DoF{d}: peak required {:.1} N m; short of the limit torque on {} of {} samples, worst by {:.1} N m (there: inertial {:.1}, gravity {:.1}, friction {:.1}, available {:.1})",
            need_max[d],
            short[d],
            n - 2,
            deficit[d],
            parts_at_worst[d][0],
            parts_at_worst[d][1],
            parts_at_worst[d][2],
            parts_at_worst[d][3]
        );
    }
    Ok(())
}
