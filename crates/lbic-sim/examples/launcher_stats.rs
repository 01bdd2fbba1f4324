//! Where the launcher's balls go: over 300 seeded balls, how many bounce on the robot's half of the table,
//! the apex after the bounce (time, position, q0 and distance from the shoulder) and the
//! share inside the planner's return window (q0 -4..+22 deg, lbic-runtime's
//! `PlanningParams::q0_window_rad`). The numbers of the
//! launcher's module doc come from here.
//!
//! `cargo run --release -p lbic-sim --example launcher_stats -- [PX PY PZ VX VY VZ | SETTING]`
//! (launch position, m, and velocity, m/s; or a launcher setting's name, `lab`, `no-spin`,
//! `no-spin-1200`, `backspin`, `topspin`, with its truth; default: the default launcher).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use lbic_sim::ballworld::{BallWorldParams, LauncherSetting, simulate_truth};

fn main() {
    let raw: Vec<String> = std::env::args().skip(1).collect();
    let mut params = BallWorldParams::default();
    if let [name] = raw.as_slice() {
        let setting: LauncherSetting = name.parse().expect("a launcher setting");
        params.launcher = setting.launcher();
        params.truth = setting.truth(&params.truth);
        println!("setting {setting}: launcher {:?}", params.launcher);
    }
    let args: Vec<f64> = if raw.len() == 6 {
        raw.iter()
            .map(|a| a.parse().expect("numbers: PX PY PZ VX VY VZ"))
            .collect()
    } else {
        Vec::new()
    };
    if args.len() == 6 {
        params.launcher.position_m = [args[0], args[1], args[2]];
        params.launcher.velocity_mps = [args[3], args[4], args[5]];
    }
    let shoulder = [0.0, 0.0, 1.21];
    let n = 300u64;
    let (mut off_table, mut in_window) = (0, 0);
    let (mut t, mut q0, mut d, mut below, mut bounce_y) = (vec![], vec![], vec![], vec![], vec![]);
    let mut mean = [0.0; 3];
    for i in 0..n {
        let mut r_l = lbic_core::rng_for(7, &format!("ball{i}/launcher"));
        let mut r_t = lbic_core::rng_for(7, &format!("ball{i}/truth"));
        let launch = params.launcher.sample(&mut r_l);
        let truth = simulate_truth(&launch, &params.truth, None, &mut r_t).unwrap();
        if !truth.first_contact_on_robot_half() {
            off_table += 1;
            continue;
        }
        bounce_y.push(truth.events[0].before.p.y);
        let Some((ta, s)) = truth.apex_after_first_bounce() else {
            continue;
        };
        let rel = [
            s.p.x - shoulder[0],
            s.p.y - shoulder[1],
            s.p.z - shoulder[2],
        ];
        let q = rel[1].atan2(rel[0]).to_degrees();
        let dist = (rel[0] * rel[0] + rel[1] * rel[1] + rel[2] * rel[2]).sqrt();
        if (-4.0..=22.0).contains(&q) {
            in_window += 1;
        }
        for k in 0..3 {
            mean[k] += s.p[k];
        }
        t.push(ta);
        q0.push(q);
        d.push(dist);
        below.push(-rel[2]);
    }
    let k = t.len();
    for v in [&mut t, &mut q0, &mut d, &mut below, &mut bounce_y] {
        v.sort_by(f64::total_cmp);
    }
    let pct = |v: &[f64], p: usize| v[(v.len() - 1) * p / 100];
    println!(
        "{n} balls: {} bounce on the robot's half of the table (first contact elsewhere: {off_table}), bounce y {:.2}..{:.2} m",
        n - off_table,
        bounce_y[0],
        bounce_y[bounce_y.len() - 1]
    );
    println!(
        "apex after the bounce ({k}): time median {:.3} s, 10-90 % {:.3}..{:.3} s; mean ({:.3}, {:.3}, {:.3}) m",
        pct(&t, 50),
        pct(&t, 10),
        pct(&t, 90),
        mean[0] / k as f64,
        mean[1] / k as f64,
        mean[2] / k as f64
    );
    println!(
        "  q0 {:.1}..{:.1} deg; distance from the shoulder {:.3}..{:.3} m (99 % within {:.3}); below the shoulder {:.3}..{:.3} m",
        q0[0],
        q0[k - 1],
        d[0],
        d[k - 1],
        pct(&d, 99),
        below[0],
        below[k - 1]
    );
    println!(
        "  inside the return window (q0 -4..+22 deg): {in_window} of {n} ({:.0} %)",
        100.0 * in_window as f64 / n as f64
    );
}
