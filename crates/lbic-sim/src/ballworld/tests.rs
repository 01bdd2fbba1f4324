//! Tests of the simulated ball world.

use super::*;
use lbic_ball::contact::ContactKind;

/// Statistics of the apex after the bounce for `n` launcher balls.
pub(crate) fn apex_stats(params: &BallWorldParams, n: u64) -> Vec<(f64, [f64; 3], f64, f64)> {
    let mut out = Vec::new();
    for i in 0..n {
        let mut r_l = lbic_core::rng_for(7, &format!("ball{i}/launcher"));
        let mut r_t = lbic_core::rng_for(7, &format!("ball{i}/truth"));
        let launch = params.launcher.sample(&mut r_l);
        let truth = simulate_truth(&launch, &params.truth, None, &mut r_t).unwrap();
        let first = truth.events.first().unwrap();
        assert_eq!(
            first.kind,
            ContactKind::Table,
            "ball {i}: first contact {:?} at {:?}",
            first.kind,
            first.before.p
        );
        assert!(
            first.before.p.y < 1.57 && first.before.p.y > 0.2,
            "ball {i} bounces at y {}",
            first.before.p.y
        );
        let (t, s) = truth.apex_after_first_bounce().unwrap();
        let speed = s.v.norm();
        let rel = s.p - nalgebra::Vector3::new(0.0, 0.0, 1.21);
        let q0 = (-rel.x).atan2(rel.y).to_degrees();
        out.push((t, [s.p.x, s.p.y, s.p.z], speed, q0));
    }
    out
}

#[test]
fn launcher_balls_reach_the_arm_at_the_papers_times() {
    let params = BallWorldParams::default();
    let st = apex_stats(&params, 40);
    let mut ts: Vec<f64> = st.iter().map(|s| s.0).collect();
    ts.sort_by(f64::total_cmp);
    let med = ts[ts.len() / 2];
    let (
        mut dmin,
        mut dmax,
        mut below_min,
        mut below_max,
        mut q0min,
        mut q0max,
        mut vmin,
        mut vmax,
    ) = (
        f64::MAX,
        f64::MIN,
        f64::MAX,
        f64::MIN,
        f64::MAX,
        f64::MIN,
        f64::MAX,
        f64::MIN,
    );
    for (_, p, v, q0) in &st {
        let d = (p[0] * p[0] + p[1] * p[1] + (p[2] - 1.21).powi(2)).sqrt();
        dmin = dmin.min(d);
        dmax = dmax.max(d);
        below_min = below_min.min(1.21 - p[2]);
        below_max = below_max.max(1.21 - p[2]);
        q0min = q0min.min(*q0);
        q0max = q0max.max(*q0);
        vmin = vmin.min(*v);
        vmax = vmax.max(*v);
    }
    println!(
        "apex time {:.3}..{:.3} (median {med:.3}) s; distance {dmin:.3}..{dmax:.3} m; below shoulder {below_min:.3}..{below_max:.3} m; q0 {q0min:.1}..{q0max:.1} deg; speed {vmin:.2}..{vmax:.2} m/s",
        ts[0],
        ts[ts.len() - 1]
    );
    assert!(med > 0.85 && med < 0.96, "median apex time {med}");
    let (p10, p90) = (ts[ts.len() / 10], ts[ts.len() * 9 / 10]);
    assert!(p10 > 0.82 && p90 < 0.99, "apex time p10 {p10} p90 {p90}");
    assert!(dmin > 0.4 && dmax < 1.0, "distance {dmin}..{dmax}");
    assert!(
        below_min > 0.05 && below_max < 0.23,
        "below {below_min}..{below_max}"
    );
    assert!(q0min > -40.0 && q0max < 40.0);
}

#[test]
#[ignore]
fn tune_launcher() {
    for z0 in [0.5, 0.6, 0.7] {
        for vy in [-3.6, -4.0, -4.4] {
            for vz in [2.6, 3.0, 3.4] {
                for wx in [-60.0, -120.0] {
                    let mut p = TruthParams::default();
                    p.gamma_jitter_sd = 0.0;
                    let l = BallState {
                        p: nalgebra::Vector3::new(0.05, 3.3, z0),
                        v: nalgebra::Vector3::new(-0.05, vy, vz),
                        w: nalgebra::Vector3::new(wx, 0.0, 0.0),
                    };
                    let mut rng = lbic_core::rng_for(1, "x");
                    let tr = simulate_truth(&l, &p, None, &mut rng).unwrap();
                    let e = tr.events.first().unwrap();
                    let ap = tr.apex_after_first_bounce();
                    let maxz = tr
                        .samples
                        .iter()
                        .filter(|s| s.0 < e.t_s)
                        .map(|s| s.1.p.z)
                        .fold(0.0, f64::max);
                    if let Some((t, s)) = ap {
                        let d = (s.p.x.powi(2) + s.p.y.powi(2) + (s.p.z - 1.21).powi(2)).sqrt();
                        println!(
                            "z0 {z0} vy {vy} vz {vz} wx {wx}: {:?} at t {:.3} y {:.2} | apex t {t:.3} p ({:.2},{:.2},{:.3}) v {:.2} d {d:.2} | peak {maxz:.2}",
                            e.kind,
                            e.t_s,
                            e.before.p.y,
                            s.p.x,
                            s.p.y,
                            s.p.z,
                            s.v.norm()
                        );
                    }
                }
            }
        }
    }
}
