//! Measurement run on the recorded data of the shared data folder (`../shared/data`, see `lbic_core::data`): fitted Gamma per
//! data set and apex-prediction errors (from the data up to the bounce and from
//! 0.2 s before it) against the apex the data shows.
//!
//! `cargo run --release -p lbic-ball --example real_data [DATA_DIR]`

use std::collections::BTreeMap;
use std::path::PathBuf;

use lbic_ball::impact_fit::{FitOptions, Regularisation, fit_impact};
use lbic_ball::offline::{PredictOptions, observed_apex, predict_apex};
use lbic_ball::{Trajectory, load_dir};

fn pct(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let i = ((v.len() - 1) as f64 * q).round() as usize;
    v[i]
}

fn set_name(t: &Trajectory) -> String {
    let p = PathBuf::from(&t.source);
    let parent = p
        .parent()
        .and_then(|x| x.file_name())
        .map(|x| x.to_string_lossy().to_string())
        .unwrap_or_default();
    let file = p
        .file_name()
        .map(|x| x.to_string_lossy().to_string())
        .unwrap_or_default();
    match parent.as_str() {
        "aimy_2023" => format!(
            "aimy_2023/{}",
            file.rsplit_once('_')
                .map(|x| x.0.to_string())
                .unwrap_or(file)
        ),
        "robot_ball_2022" => "robot_ball_2022".into(),
        _ => format!("launcher_2019/{parent}"),
    }
}

fn main() {
    let dir = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .or_else(lbic_core::data::shared_data_dir)
        .unwrap_or_default();
    let Ok((trajs, skipped)) = load_dir(&dir, None) else {
        println!("skipped: real data not found");
        return;
    };
    println!(
        "loaded {} trajectories, {} files skipped",
        trajs.len(),
        skipped.len()
    );
    let mut sets: BTreeMap<String, Vec<Trajectory>> = BTreeMap::new();
    for t in trajs {
        sets.entry(set_name(&t)).or_default().push(t);
    }
    // Pooled per frame (FACTS: pool the sets of one frame for conditioning).
    for frame in ["aimy_2023", "launcher_2019"] {
        let pooled: Vec<Trajectory> = sets
            .iter()
            .filter(|(n, _)| n.starts_with(frame))
            .flat_map(|(_, v)| v.iter().cloned())
            .collect();
        if let (Ok(f), Ok(r)) = (
            fit_impact(&pooled, &FitOptions::default()),
            fit_impact(
                &pooled,
                &FitOptions {
                    regularisation: Some(Regularisation::default()),
                    ..FitOptions::default()
                },
            ),
        ) {
            println!(
                "\n== pooled {frame}: used {} skipped {}, cond {:.1}, residual rms {:.3?} m/s",
                f.used,
                f.skipped.len(),
                f.condition_number,
                f.residual_rms_mps
            );
            for (a, b) in f.gamma.iter().zip(&r.gamma) {
                println!(
                    "    plain [{:8.4} {:8.4} {:8.4}]   regularised [{:8.4} {:8.4} {:8.4}]",
                    a[0], a[1], a[2], b[0], b[1], b[2]
                );
            }
        }
    }
    // Pooled errors over all sets: [variant][horizon] = (position m, time s).
    let mut all_err: Vec<[Vec<(f64, f64)>; 2]> = (0..4).map(|_| [Vec::new(), Vec::new()]).collect();
    for (name, ts) in &sets {
        println!("\n== {name}: {} trajectories", ts.len());
        let fit = fit_impact(ts, &FitOptions::default());
        let fit_r = fit_impact(
            ts,
            &FitOptions {
                regularisation: Some(Regularisation::default()),
                ..FitOptions::default()
            },
        );
        let mut gamma_set = None;
        match (&fit, &fit_r) {
            (Ok(f), Ok(r)) => {
                println!(
                    "  plain LS: used {} skipped {}, cond {:.1}, residual rms {:.3?} m/s, bounce plane z {:.3}",
                    f.used,
                    f.skipped.len(),
                    f.condition_number,
                    f.residual_rms_mps,
                    f.bounce_plane_z_m
                );
                for row in &f.gamma {
                    println!("    [{:8.4} {:8.4} {:8.4}]", row[0], row[1], row[2]);
                }
                println!(
                    "  regularised (w 0.01): residual rms {:.3?}",
                    r.residual_rms_mps
                );
                for row in &r.gamma {
                    println!("    [{:8.4} {:8.4} {:8.4}]", row[0], row[1], row[2]);
                }
                gamma_set = Some(r.gamma);
            }
            (Err(e), _) | (_, Err(e)) => println!("  fit failed: {e}"),
        }
        let _ = gamma_set;
        let seg = lbic_ball::segment::SegmentParams::default();
        let bounces: Vec<(usize, lbic_ball::segment::Bounce)> = ts
            .iter()
            .enumerate()
            .filter_map(|(i, tr)| {
                lbic_ball::segment::find_bounce(&tr.t_s, &tr.p_m, &seg)
                    .filter(|b| b.mismatch_m < 0.02)
                    .map(|b| (i, b))
            })
            .collect();
        // Effective vertical acceleration of every pre-bounce flight (lift from spin).
        let g_eff: Vec<Option<f64>> = ts
            .iter()
            .map(|tr| {
                let b = lbic_ball::segment::find_bounce(&tr.t_s, &tr.p_m, &seg)?;
                let s = 2.min(b.last_before);
                lbic_ball::segment::fit_effective_g(
                    &tr.t_s[s..=b.last_before],
                    &tr.p_m[s..=b.last_before],
                    &seg.flight,
                )
            })
            .collect();
        let mut gs: Vec<f64> = g_eff.iter().flatten().copied().collect();
        println!(
            "  effective g before the bounce: median {:.2} m/s^2 (n {})",
            pct(&mut gs, 0.5),
            gs.len()
        );
        for gi in 0..4 {
            let mut errs = [Vec::new(), Vec::new()];
            let mut terrs = [Vec::new(), Vec::new()];
            let mut no_apex = 0;
            let mut failed = [0, 0];
            for (ti, tr) in ts.iter().enumerate() {
                // Leave-one-out Gamma of the set (regularised) for gi == 1.
                let gamma = if gi == 0 {
                    None
                } else {
                    let rest: Vec<_> = bounces.iter().filter(|(i, _)| *i != ti).copied().collect();
                    match lbic_ball::impact_fit::fit_bounces(
                        &rest,
                        vec![],
                        Some(&Regularisation::default()),
                    ) {
                        Ok(r) => Some(r.gamma),
                        Err(_) => continue,
                    }
                };
                let mut opts = PredictOptions {
                    gamma,
                    ..PredictOptions::default()
                };
                if gi == 3 {
                    // Leave-one-out median effective g of the set in the filter's model.
                    let mut others: Vec<f64> = g_eff
                        .iter()
                        .enumerate()
                        .filter(|(i, _)| *i != ti)
                        .filter_map(|(_, g)| *g)
                        .collect();
                    if !others.is_empty() {
                        opts.model.flight.g_mps2 = pct(&mut others, 0.5);
                    }
                }
                if gi == 2 {
                    // A tighter filter: the model is trusted more than FACTS' Q does.
                    opts.ekf.q_pos_m2 = 1e-6;
                    opts.ekf.q_vel_m2ps2 = 1e-4;
                }
                let Some((t_apex, p_apex, t_b)) = observed_apex(tr, &opts.segment) else {
                    no_apex += 1;
                    continue;
                };
                for (k, until) in [t_b, t_b - 0.2].iter().enumerate() {
                    match predict_apex(tr, *until, &opts) {
                        Ok(p) => {
                            let d = ((p.apex_m[0] - p_apex.x).powi(2)
                                + (p.apex_m[1] - p_apex.y).powi(2)
                                + (p.apex_m[2] - p_apex.z).powi(2))
                            .sqrt();
                            errs[k].push(d);
                            terrs[k].push((p.t_apex_rel_s - t_apex).abs());
                            all_err[gi][k].push((d, (p.t_apex_rel_s - t_apex).abs()));
                        }
                        Err(_) => failed[k] += 1,
                    }
                }
            }
            let label = [
                "FACTS Gamma (rotated to heading), FACTS Q",
                "set's regularised Gamma (leave-one-out), FACTS Q",
                "leave-one-out Gamma, tight Q (1e-6, 1e-4)",
                "leave-one-out Gamma and effective g, FACTS Q",
            ][gi];
            println!("  apex prediction with {label}: {no_apex} without visible apex");
            for (k, what) in ["up to bounce", "0.2 s before bounce"].iter().enumerate() {
                let n = errs[k].len();
                println!(
                    "    {what:20}: n {n:3} (failed {}), position error median {:.3} m p90 {:.3} m; time error median {:.4} s p90 {:.4} s",
                    failed[k],
                    pct(&mut errs[k], 0.5),
                    pct(&mut errs[k], 0.9),
                    pct(&mut terrs[k], 0.5),
                    pct(&mut terrs[k], 0.9)
                );
            }
        }
    }
    let names = [
        "FACTS Gamma",
        "LOO Gamma",
        "LOO Gamma + tight Q",
        "LOO Gamma + effective g",
    ];
    for (gi, e) in all_err.iter().enumerate() {
        for (k, what) in ["up to bounce", "0.2 s before"].iter().enumerate() {
            let mut d: Vec<f64> = e[k].iter().map(|x| x.0).collect();
            let mut t: Vec<f64> = e[k].iter().map(|x| x.1).collect();
            println!(
                "== all sets, {:24} {what:13}: n {:3} position median {:.3} p90 {:.3} m; time median {:.4} p90 {:.4} s",
                names[gi],
                d.len(),
                pct(&mut d, 0.5),
                pct(&mut d, 0.9),
                pct(&mut t, 0.5),
                pct(&mut t, 0.9)
            );
        }
    }
}
