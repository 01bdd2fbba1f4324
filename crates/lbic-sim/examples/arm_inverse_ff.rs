//! Tracking error of the pure inverse-model feedforward on a paper-like reference:
//! `u = Bu^-1 y_des` with set A (the lifted Toeplitz system solved by forward substitution,
//! i.e. the inverse difference equation; set A is minimum phase), no feedback, applied to the
//! default simulator. Reference: each of DoF0-2 leaves rest with a quintic to a hitting pose
//! in 0.9 s, returns in 1.5 s, holds 0.2 s (q = 260 samples).
//! `cargo run --release -p lbic-sim --example arm_inverse_ff`

use lbic_control::presets::set_a;
use lbic_core::Plant;
use lbic_sim::arm::ArmSim;

fn quintic(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let q = 260;
    // rad from rest (q0 yaw, q1 shoulder, q2 elbow); `arm_inverse_ff a0 a1 a2` overrides.
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .filter_map(|s| s.parse().ok())
        .collect();
    let hit = if args.len() == 3 {
        [args[0], args[1], args[2]]
    } else {
        [0.45, 0.55, -0.35]
    };
    let y_des: Vec<[f64; 3]> = (0..q)
        .map(|k| {
            let t = k as f64 * 0.01;
            let s = if t <= 0.9 {
                quintic(t / 0.9)
            } else {
                1.0 - quintic((t - 0.9) / 1.5)
            };
            [hit[0] * s, hit[1] * s, hit[2] * s]
        })
        .collect();
    let models = set_a();
    let mut u = vec![[0.0; 4]; q];
    for d in 0..3 {
        let (b, a) = (models[d].num(), models[d].den());
        // y_{k} = -sum a_i y_{k-i} + sum b_j u_{k-1-j}  =>  u_{k-1} = (y_k + sum a_i y_{k-i} - sum_{j>0} b_j u_{k-1-j}) / b0
        for k in 1..q {
            let mut acc = y_des[k][d];
            for i in 1..a.len() {
                if k >= i {
                    acc += a[i] * y_des[k - i][d];
                }
            }
            for j in 1..b.len() {
                if k > j {
                    acc -= b[j] * u[k - 1 - j][d];
                }
            }
            u[k - 1][d] = acc / b[0];
        }
    }
    let mut sim = ArmSim::with_seed(1)?;
    let rest = sim.rest_q_rad();
    sim.reset()?;
    let mut se = [0.0; 3];
    let mut emax = [0.0f64; 3];
    let mut ee_err = 0.0;
    let geom = lbic_arm::ArmGeometry::default();
    for k in 0..q - 1 {
        let o = sim.step(&u[k])?;
        for d in 0..3 {
            let e = o.q_rad[d] - rest[d] - y_des[k + 1][d];
            se[d] += e * e;
            emax[d] = emax[d].max(e.abs());
        }
        let qd = [
            rest[0] + y_des[k + 1][0],
            rest[1] + y_des[k + 1][1],
            rest[2] + y_des[k + 1][2],
        ];
        let pd = geom.fk_world(&qd);
        let pm = geom.fk_world(&[o.q_rad[0], o.q_rad[1], o.q_rad[2]]);
        ee_err +=
            ((pd[0] - pm[0]).powi(2) + (pd[1] - pm[1]).powi(2) + (pd[2] - pm[2]).powi(2)).sqrt();
    }
    let n = (q - 1) as f64;
    let umax: Vec<f64> = (0..3)
        .map(|d| u.iter().map(|v| v[d].abs()).fold(0.0, f64::max))
        .collect();
    for d in 0..3 {
        println!(
            "DoF{d}: RMS error {:.4} rad, max {:.4} rad (reference amplitude {:.2} rad), max |u| {:.0}",
            (se[d] / n).sqrt(),
            emax[d],
            hit[d].abs(),
            umax[d]
        );
    }
    println!(
        "mean end-effector error {:.3} m; clipped {:?}",
        ee_err / n,
        sim.stats().clipped
    );
    Ok(())
}
