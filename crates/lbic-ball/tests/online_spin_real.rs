//! The online spin predictor on the recorded AIMY arcs (shared data folder; skipped when
//! absent): fed at the recorded rate and predicting every third sample with warm starts,
//! its prediction at the last tick before the bounce agrees with the offline prediction
//! (a fit from scratch over the same window, `spin::fit_spin_arc` + `spin::rollout`, as
//! `evaluate` predicts) within 5 mm at the bounce point and 1 cm at the apex.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use lbic_ball::segment::{SegmentParams, find_bounce};
use lbic_ball::spin::{SpinFitOptions, SpinModel, fit_spin_arc, rollout};
use lbic_ball::spin_online::{OnlineSpinParams, OnlineSpinState};

#[test]
fn online_agrees_with_the_offline_fit_on_recorded_arcs() {
    let Some(dir) = lbic_core::data::shared_data_dir() else {
        println!("skipped: real data not found");
        return;
    };
    let (all, _) = lbic_ball::load_dir(&dir.join("aimy_2023"), None).unwrap();
    let model = SpinModel {
        restitution: 0.962,
        friction: 0.272,
        km: 0.00181,
        kd_per_m: 0.1469,
        ..SpinModel::default()
    };
    let p = OnlineSpinParams {
        model,
        plane_z_m: 0.7597,
        ..OnlineSpinParams::default()
    };
    let mut compared = 0;
    for tr in all.iter().filter(|t| t.source.contains("mn5008_")) {
        let Some(b) = find_bounce(&tr.t_s, &tr.p_m, &SegmentParams::default()) else {
            continue;
        };
        let last = b.last_before;
        let mut st = OnlineSpinState::default();
        let mut online = None;
        for k in 0..=last {
            st.push(&p, tr.t_s[k], tr.p_m[k]);
            if (k % 3 == 2 || k == last)
                && let Ok(pr) = st.predict(&p)
            {
                online = Some((k, pr));
            }
        }
        let Some((k, on)) = online else { continue };
        if k != last || st.bounced {
            continue;
        }
        let t_end = tr.t_s[k];
        let s = (0..=k)
            .find(|&j| tr.t_s[j] >= t_end - p.window_s - 1e-12)
            .unwrap();
        let opts = SpinFitOptions {
            kd_per_m: model.kd_per_m,
            ..SpinFitOptions::default()
        };
        let arc = fit_spin_arc(&tr.t_s[s..=k], &tr.p_m[s..=k], &opts).unwrap();
        let f = rollout(
            &model,
            &arc.state(model.km),
            p.plane_z_m,
            &[],
            p.dt_s,
            p.horizon_s,
        );
        let d = |a: [f64; 3], b: [f64; 3]| {
            ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
        };
        let eb = d(on.bounce.unwrap().1, f.bounce.unwrap().1);
        let ea = d(on.apex.1, f.apex.unwrap().1);
        assert!(eb < 0.005, "{}: bounce {eb} m", tr.source);
        assert!(ea < 0.01, "{}: apex {ea} m", tr.source);
        compared += 1;
    }
    println!("compared {compared} arcs");
    assert!(compared >= 10, "{compared}");
}
