//! Time stamps in a wrong unit, non-finite or out of order: `predict_apex` (behind
//! `lbic ball predict`) answers with a clear error at once, never hangs.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use lbic_ball::contact::{ContactParams, World};
use lbic_ball::data::{Layout, Trajectory, parse_trajectory};
use lbic_ball::ekf::MAX_GAP_S;
use lbic_ball::offline::{PredictOptions, predict_apex};
use lbic_ball::{BallError, BallState, EkfParams, FlightParams, ImpactModel, TableGeometry};
use nalgebra::Vector3;

/// A noise-free flight with a bounce, sampled at 180 Hz, as a file of the aimy layout.
fn flight() -> Trajectory {
    let world = World {
        flight: FlightParams::default(),
        table: TableGeometry::default(),
        contacts: ContactParams::table_only(ImpactModel::default()),
        racket: None,
    };
    let s0 = BallState::new(Vector3::new(0.4, 2.6, 1.2), Vector3::new(0.0, -4.5, 0.5));
    let (samples, _) = world.propagate(&s0, 0.0, 0.9, 1.0 / 180.0, false);
    let t = samples.iter().map(|s| s.0).collect();
    let p = samples
        .iter()
        .map(|s| [s.1.p.x, s.1.p.y, s.1.p.z])
        .collect();
    Trajectory::from_samples("flight.csv", Layout::Aimy2023, t, p)
}

fn scaled(tr: &Trajectory, k: f64) -> Trajectory {
    Trajectory {
        t_s: tr.t_s.iter().map(|t| t * k).collect(),
        ..tr.clone()
    }
}

fn csv(tr: &Trajectory) -> String {
    let mut s = String::from("t_s,x_m,y_m,z_m,vx_mps,vy_mps,vz_mps\n");
    for (t, p) in tr.t_s.iter().zip(&tr.p_m) {
        s.push_str(&format!("{t:e},{},{},{},0,0,0\n", p[0], p[1], p[2]));
    }
    s
}

#[test]
fn a_valid_flight_predicts_and_the_absolute_gap_does_not_change_it() {
    let tr = flight();
    let opts = PredictOptions::default();
    let a = predict_apex(&tr, 0.4, &opts).unwrap();
    // 20 intervals of 5.6 ms (0.11 s) are below the absolute bound: the same numbers
    // with a bound far above it.
    let b = predict_apex(
        &tr,
        0.4,
        &PredictOptions {
            max_gap_s: MAX_GAP_S,
            ..opts
        },
    )
    .unwrap();
    assert_eq!(a, b);
    assert!(a.t_apex_rel_s > 0.4 && a.t_apex_rel_s < 1.5, "{a:?}");
}

#[test]
fn scaled_time_stamps_are_refused_at_once() {
    let tr = flight();
    for k in [1e6, 1e300] {
        let e =
            predict_apex(&scaled(&tr, k), f64::INFINITY, &PredictOptions::default()).unwrap_err();
        assert!(matches!(e, BallError::SampleInterval { .. }), "x{k}: {e}");
        let msg = e.to_string();
        assert!(
            msg.contains("flight.csv") && msg.contains("maximum gap 0.25 s"),
            "{msg}"
        );
        // Through the CSV loader as well (the probe of the issue).
        let text = csv(&scaled(&tr, k));
        let loaded = parse_trajectory("scaled.csv", &text, None).unwrap();
        let e = predict_apex(&loaded, f64::INFINITY, &PredictOptions::default()).unwrap_err();
        assert!(e.to_string().contains("scaled.csv"), "{e}");
    }
}

#[test]
fn a_single_long_gap_loses_the_ball_instead_of_bridging_it() {
    // The first 40 samples, then the rest 1000 s later: the filter must not propagate
    // over the gap (it restarts the track on the samples after it).
    let tr = flight();
    let mut t = tr.t_s.clone();
    for v in &mut t[40..] {
        *v += 1000.0;
    }
    let gapped = Trajectory {
        t_s: t,
        ..tr.clone()
    };
    let p = predict_apex(&gapped, 0.2, &PredictOptions::default()).unwrap();
    assert_eq!(p.counts.restarts_gap, 0, "only up to 0.2 s: before the gap");
    match predict_apex(&gapped, f64::INFINITY, &PredictOptions::default()) {
        Ok(p) => assert!(p.counts.restarts_gap >= 1, "{:?}", p.counts),
        Err(e) => assert!(!e.to_string().is_empty()),
    }
}

#[test]
fn non_finite_or_unordered_time_stamps_are_refused() {
    let tr = flight();
    for (i, v, why) in [
        (5, f64::NAN, "not finite"),
        (5, f64::INFINITY, "not finite"),
        (5, 0.0, "not after the previous sample"),
    ] {
        let mut bad = tr.clone();
        bad.t_s[i] = v;
        let e = predict_apex(&bad, f64::INFINITY, &PredictOptions::default()).unwrap_err();
        assert!(matches!(e, BallError::BadTimeStamp { index: 5, .. }), "{e}");
        assert!(e.to_string().contains(why), "{e}");
    }
    let mut short = tr.clone();
    short.t_s.pop();
    assert!(matches!(
        predict_apex(&short, f64::INFINITY, &PredictOptions::default()),
        Err(BallError::BadTimeStamp { .. })
    ));
}

#[test]
fn gap_options_beyond_the_physical_bound_are_refused() {
    let tr = flight();
    let e = predict_apex(
        &tr,
        f64::INFINITY,
        &PredictOptions {
            max_gap_s: 1e6,
            ..PredictOptions::default()
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("max_gap_s"), "{e}");
    // The filter's own loss criterion is bounded too.
    let p = EkfParams {
        lost_after_missing: u32::MAX,
        ..EkfParams::default()
    };
    let e = p.validate().unwrap_err();
    assert!(e.field.contains("lost_after_missing"), "{e}");
}
