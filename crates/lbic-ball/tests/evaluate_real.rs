//! `lbic ball evaluate` on the recorded AIMY launcher sets of the shared data folder
//! (`lbic_core::data`; skipped when absent): the spin model predicts the bounce point of
//! the backspin and topspin balls from 0.1 s before the bounce within 2 cm (median,
//! leave-one-out), better than the spin-free linear Gamma, and the apex after the bounce
//! of the no-spin balls; the fitted table is physical.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use lbic_ball::evaluate::{EvalOptions, ModelKind, Protocol, SummaryRow, Target, evaluate};

fn row<'a>(
    rows: &'a [SummaryRow],
    set: &str,
    model: ModelKind,
    target: Target,
    h: f64,
) -> &'a SummaryRow {
    rows.iter()
        .find(|r| {
            r.set == set
                && r.model == model
                && r.protocol == Protocol::LeaveOneOut
                && r.target == target
                && (r.horizon_s - h).abs() < 1e-9
        })
        .unwrap_or_else(|| panic!("no row {set} {model:?} {target:?} {h}"))
}

/// The first `at_most` recorded AIMY arcs whose source names `part`; `None` (and a note)
/// when the shared data folder is absent.
fn aimy_arcs(part: &str, at_most: usize) -> Option<Vec<lbic_ball::Trajectory>> {
    let Some(dir) = lbic_core::data::shared_data_dir() else {
        println!("skipped: real data not found");
        return None;
    };
    let (all, _) = lbic_ball::load_dir(&dir.join("aimy_2023"), None).unwrap();
    Some(
        all.into_iter()
            .filter(|t| t.source.contains(part))
            .take(at_most)
            .collect(),
    )
}

#[test]
fn spin_model_on_the_aimy_launcher_sets() {
    // The three launcher settings of one launcher (40 arcs), to keep the test quick.
    let Some(trs) = aimy_arcs("mn5008_", usize::MAX) else {
        return;
    };
    assert_eq!(trs.len(), 40);
    let opts = EvalOptions {
        horizons_s: vec![0.0, 0.1],
        table_fit_evals: 200,
        examples: 0,
        ..EvalOptions::default()
    };
    let ev = evaluate(trs, &opts, &|_: &str| {});
    let t = &ev.table;
    for set in ["aimy_2023/mn5008_backspin", "aimy_2023/mn5008_topspin"] {
        let spin = row(t, set, ModelKind::Spin, Target::Bounce, 0.1);
        let lin = row(t, set, ModelKind::Linear, Target::Bounce, 0.1);
        assert!(spin.n >= 10 && spin.failed == 0, "{spin:?}");
        assert!(spin.median_m < 0.02, "{spin:?}");
        assert!(spin.median_m < lin.median_m, "{spin:?} vs {lin:?}");
    }
    let top = row(
        t,
        "aimy_2023/mn5008_topspin",
        ModelKind::Spin,
        Target::AfterBounce,
        0.1,
    );
    assert!(top.n >= 5 && top.median_m < 0.02, "{top:?}");
    let apex = row(
        t,
        "aimy_2023/mn5008_no_spin",
        ModelKind::Spin,
        Target::Apex,
        0.0,
    );
    assert!(apex.n == 10 && apex.median_m < 0.04, "{apex:?}");
    for f in &ev.fitted {
        if let Some(m) = f.spin {
            assert!((0.6..=1.0).contains(&m.restitution), "{f:?}");
            assert!((0.0..=1.5).contains(&m.friction), "{f:?}");
            assert!((0.001..=0.01).contains(&m.km), "{f:?}");
            assert!((0.03..0.3).contains(&m.kd_per_m), "{f:?}");
        }
    }
}

/// The spin prior (leave-one-out, weight chosen on the training arcs) on the no-spin set
/// `no_spin_robot_simple`: the spin model's apex after the bounce, predicted at the
/// bounce, is nearer the recorded one with the prior than without (median and p90), and
/// the prior was chosen (weight > 0) for most arcs. 24 of the 48 arcs, to keep it quick.
#[test]
fn spin_prior_cuts_the_no_spin_apex_error() {
    let Some(trs) = aimy_arcs("no_spin_robot_simple", 24) else {
        return;
    };
    assert_eq!(trs.len(), 24);
    let base = EvalOptions {
        horizons_s: vec![0.0],
        models: vec![ModelKind::Spin],
        table_fit_evals: 200,
        examples: 0,
        ..EvalOptions::default()
    };
    let plain = EvalOptions {
        spin_prior_weights: vec![],
        ..base.clone()
    };
    let set = "aimy_2023/no_spin_robot_simple";
    let with = evaluate(trs.clone(), &base, &|_: &str| {});
    let without = evaluate(trs, &plain, &|_: &str| {});
    let a = row(&with.table, set, ModelKind::Spin, Target::Apex, 0.0);
    let b = row(&without.table, set, ModelKind::Spin, Target::Apex, 0.0);
    println!(
        "apex at the bounce, spin LOO: prior median {:.2} p90 {:.2} cm; plain median {:.2} p90 {:.2} cm",
        a.median_m * 100.0,
        a.p90_m * 100.0,
        b.median_m * 100.0,
        b.p90_m * 100.0
    );
    assert!(a.n == 24 && b.n == 24, "{a:?} {b:?}");
    assert!(
        a.median_m < b.median_m && a.p90_m < b.p90_m,
        "{a:?} vs {b:?}"
    );
    assert!(without.priors.is_empty());
    let chosen = with.priors.iter().filter(|p| p.weight > 0.0).count();
    assert!(chosen * 2 > with.priors.len(), "{:?}", with.priors);
}
