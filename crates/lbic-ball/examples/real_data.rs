//! Measurement run on the recorded data of /work/shared/data: fitted Gamma per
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
        .unwrap_or_else(|| {
            PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data"))
        });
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
    let mut all_err = [Vec::new(), Vec::new()];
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
        for gi in 0..3 {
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
                            if gi == 2 {
                                all_err[k].push(d);
                            }
                        }
                        Err(_) => failed[k] += 1,
                    }
                }
            }
            let label = [
                "FACTS Gamma (rotated to heading), FACTS Q",
                "set's regularised Gamma (leave-one-out), FACTS Q",
                "leave-one-out Gamma, tight Q (1e-6, 1e-4)",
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
    println!(
        "\n== all sets, leave-one-out Gamma, tight Q: up to bounce n {} median {:.3} p90 {:.3}; 0.2 s before n {} median {:.3} p90 {:.3}",
        all_err[0].len(),
        pct(&mut all_err[0].clone(), 0.5),
        pct(&mut all_err[0].clone(), 0.9),
        all_err[1].len(),
        pct(&mut all_err[1].clone(), 0.5),
        pct(&mut all_err[1].clone(), 0.9)
    );
}
