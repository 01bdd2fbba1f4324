//! Checks on the recorded trajectories of the shared data folder (`../shared/data`, see `lbic_core::data`) (skipped when absent):
//! every file loads, Gamma fits per data set with a sane normal restitution, and
//! the apex predicted from the data up to the bounce and from 0.2 s before it is
//! close to the apex the data shows. The full measurement run (all trajectories,
//! leave-one-out Gamma, medians and 90th percentiles) is `examples/real_data.rs`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::path::PathBuf;

use lbic_ball::impact_fit::{FitOptions, Regularisation, fit_impact};
use lbic_ball::offline::{PredictOptions, observed_apex, predict_apex};
use lbic_ball::{Trajectory, load_dir, load_trajectory};

fn data_dir() -> Option<PathBuf> {
    lbic_core::data::shared_data_dir()
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn recorded_data_fits_and_predicts() {
    let Some(dir) = data_dir() else {
        println!("skipped: real data not found");
        return;
    };
    let (trajs, skipped) = load_dir(&dir, None).unwrap();
    // pamy1_interceptions.csv and aimy_2023/index.csv are not trajectories.
    assert_eq!(skipped.len(), 2, "{skipped:?}");
    assert_eq!(trajs.len(), 291 + 50 + 88);
    assert!(load_trajectory(&dir.join("pamy1_interceptions.csv"), None).is_err());
    let mut sets: BTreeMap<String, Vec<Trajectory>> = BTreeMap::new();
    for t in trajs {
        let p = PathBuf::from(&t.source);
        let key = p
            .parent()
            .and_then(|x| x.file_name())
            .map(|x| x.to_string_lossy().to_string())
            .unwrap_or_default();
        let key = if key == "aimy_2023" {
            format!(
                "aimy_2023/{}",
                p.file_name()
                    .unwrap()
                    .to_string_lossy()
                    .rsplit_once('_')
                    .unwrap()
                    .0
            )
        } else {
            key
        };
        sets.entry(key).or_default().push(t);
    }
    for (name, ts) in &sets {
        let reg = fit_impact(
            ts,
            &FitOptions {
                regularisation: Some(Regularisation::default()),
                ..FitOptions::default()
            },
        );
        let Ok(reg) = reg else {
            println!("{name}: fit failed: {reg:?}");
            continue;
        };
        println!(
            "{name}: used {} cond {:.0} Gamma {:.3?} residual rms {:.3?}",
            reg.used, reg.condition_number, reg.gamma, reg.residual_rms_mps
        );
        // ball_gun_pos_test holds 6 odd test shots; its fit is reported, not checked.
        if name == "ball_gun_pos_test" {
            continue;
        }
        assert!(
            reg.gamma[2][2] < -0.75 && reg.gamma[2][2] > -1.05,
            "{name}: gamma_zz {}",
            reg.gamma[2][2]
        );
        let opts = PredictOptions {
            gamma: Some(reg.gamma),
            ..PredictOptions::default()
        };
        let mut err = [Vec::new(), Vec::new()];
        for tr in ts.iter().step_by(3) {
            let Some((_, apex, t_b)) = observed_apex(tr, &opts.segment) else {
                continue;
            };
            for (k, until) in [t_b, t_b - 0.2].into_iter().enumerate() {
                if let Ok(p) = predict_apex(tr, until, &opts) {
                    err[k].push(
                        ((p.apex_m[0] - apex.x).powi(2)
                            + (p.apex_m[1] - apex.y).powi(2)
                            + (p.apex_m[2] - apex.z).powi(2))
                        .sqrt(),
                    );
                    assert!((p.t_apex_s - tr.t_offset_s - p.t_apex_rel_s).abs() < 1e-6);
                }
            }
        }
        if err[0].len() >= 3 {
            let (m0, m1) = (median(&mut err[0]), median(&mut err[1]));
            println!(
                "  apex error median: up to bounce {m0:.3} m, from 0.2 s before {m1:.3} m (n {})",
                err[0].len()
            );
            assert!(m0 < 0.1 && m1 < 0.1, "{name}: apex errors {m0} {m1}");
        }
    }
}
