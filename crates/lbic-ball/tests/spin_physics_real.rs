//! The spin model's physics against the recorded AIMY sets (shared data folder via
//! `lbic_core::data`; skipped when absent), cross-setting: the table fitted on the other
//! sets only (`no_spin_robot_simple`'s first 24 arcs, the backspin and topspin sets)
//! predicts the apex after the bounce of the 1200 rpm no-spin set `mn5008_no_spin` from
//! its data up to the bounce. With the lift saturating in the spin, the grip at the
//! contact and the table's tilt (`evaluate::default_spin_start` / `default_spin_free`)
//! the median error is within 3 cm; with the rigid physics of session 8 (linear Magnus
//! with `km` fitted, rolling bounce, level table) it is several times larger, because the
//! no-spin balls' `km` then comes out small and the 1200 rpm balls' slight curvature
//! becomes 100+ rad/s of topspin at the bounce.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use lbic_ball::data::set_name;
use lbic_ball::evaluate::{default_spin_free, default_spin_start};
use lbic_ball::offline::observed_apex;
use lbic_ball::segment::{SegmentParams, find_bounce};
use lbic_ball::spin::{
    BounceArc, SpinArc, SpinFitOptions, SpinModel, TableFitFree, fit_spin_arc, fit_table, rollout,
};

struct Arc {
    set: String,
    before: SpinArc,
    plane: f64,
    apex: Option<[f64; 3]>,
    after: Option<BounceArc>,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The arcs with a clean bounce: the spin arc (own drag) on the last 0.6 s before it,
/// the observed apex after it, and the samples up to 0.3 s after it.
fn arcs() -> Option<Vec<Arc>> {
    let Some(dir) = lbic_core::data::shared_data_dir() else {
        println!("skipped: real data not found");
        return None;
    };
    let (trs, _) = lbic_ball::load_dir(&dir.join("aimy_2023"), None).unwrap();
    let sp = SegmentParams::default();
    let mut robot_simple = 0;
    let mut out = Vec::new();
    for tr in &trs {
        let set = set_name(tr);
        if set.contains("robot_simple") {
            robot_simple += 1;
            if robot_simple > 24 {
                continue;
            }
        }
        let Some(b) = find_bounce(&tr.t_s, &tr.p_m, &sp).filter(|b| b.mismatch_m <= 0.02) else {
            continue;
        };
        let last = b.last_before;
        let s = (0..=last)
            .find(|&j| tr.t_s[j] >= tr.t_s[last] - 0.6)
            .unwrap();
        let o = SpinFitOptions {
            fit_kd: true,
            ..SpinFitOptions::default()
        };
        let before = fit_spin_arc(&tr.t_s[s..=last], &tr.p_m[s..=last], &o).unwrap();
        let after: Vec<usize> = (b.first_after..b.flight_end.min(tr.len()))
            .filter(|&i| tr.t_s[i] <= b.t_s + 0.3)
            .collect();
        out.push(Arc {
            set,
            before,
            plane: b.p_m.z,
            apex: observed_apex(tr, &sp).map(|(_, p, _)| [p.x, p.y, p.z]),
            after: (after.len() >= 5).then(|| BounceArc {
                before,
                plane_z_m: b.p_m.z,
                t_after_s: after.iter().map(|&j| tr.t_s[j]).collect(),
                p_after_m: after.iter().map(|&j| tr.p_m[j]).collect(),
            }),
        });
    }
    Some(out)
}

/// Median apex error (m) on `mn5008_no_spin` with the table fitted on the other sets.
fn cross_setting_apex(arcs: &[Arc], start: &SpinModel, free: &TableFitFree) -> (f64, SpinModel) {
    let test = "mn5008_no_spin";
    let training: Vec<BounceArc> = arcs
        .iter()
        .filter(|a| !a.set.contains(test))
        .filter_map(|a| a.after.clone())
        .collect();
    assert!(training.len() >= 30, "{}", training.len());
    let mut planes: Vec<f64> = arcs
        .iter()
        .filter(|a| !a.set.contains(test))
        .map(|a| a.plane)
        .collect();
    planes.sort_by(f64::total_cmp);
    let plane = planes[planes.len() / 2];
    let m = fit_table(&training, start, free, 500);
    let errs: Vec<f64> = arcs
        .iter()
        .filter(|a| a.set.contains(test))
        .map(|a| {
            let model = SpinModel {
                kd_per_m: a.before.kd_per_m,
                ..m
            };
            let f = rollout(&model, &a.before.state_for(&model), plane, &[], 0.002, 2.0);
            let (p, o) = (f.apex.unwrap().1, a.apex.unwrap());
            ((p[0] - o[0]).powi(2) + (p[1] - o[1]).powi(2) + (p[2] - o[2]).powi(2)).sqrt()
        })
        .collect();
    assert_eq!(errs.len(), 10);
    (median(errs), m)
}

#[test]
fn grip_tilt_and_saturating_lift_predict_the_other_no_spin_setting() {
    let Some(arcs) = arcs() else {
        return;
    };
    let (grip, m) = cross_setting_apex(&arcs, &default_spin_start(), &default_spin_free());
    let (rigid, r) = cross_setting_apex(&arcs, &SpinModel::default(), &TableFitFree::default());
    println!(
        "mn5008_no_spin apex, other sets: grip {:.2} cm ({m:?}); rigid {:.2} cm ({r:?})",
        grip * 100.0,
        rigid * 100.0
    );
    assert!(grip < 0.03, "{grip} {m:?}");
    assert!(grip * 3.0 < rigid, "{grip} vs {rigid}");
    // A physical table: restitution, friction, grip and a tilt under a degree.
    assert!((0.8..=1.0).contains(&m.restitution), "{m:?}");
    assert!((0.1..=0.6).contains(&m.friction), "{m:?}");
    assert!((0.0..=0.8).contains(&m.tangential_restitution), "{m:?}");
    assert!(m.table_normal_xy[1].abs() < 0.02, "{m:?}");
}
