//! Property tests (fixed seed) of the trajectory CSV loader and the offline prediction
//! behind `lbic ball predict`: arbitrary bytes and mutations of valid files (every
//! recorded layout) give `Ok` or a clear error, never a panic, an abort or a hang.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use lbic_ball::data::parse_trajectory;
use lbic_ball::offline::{PredictOptions, predict_apex};
use lbic_core::testing::{edits, mutate, seeded_runner};

fn runner(cases: u32) -> proptest::test_runner::TestRunner {
    seeded_runner(cases, 18)
}
use proptest::prelude::*;

/// A ballistic flight with one bounce, 180 Hz: `(t, [x, y, z])`.
fn flight() -> Vec<(f64, [f64; 3])> {
    let (g, zc, e, dt) = (9.81, 0.76, 0.9, 1.0 / 180.0);
    let (mut p, mut v) = ([0.0, 0.4, 1.1], [3.0, 0.0, 0.8]);
    let mut out = Vec::new();
    for k in 0..120 {
        out.push((k as f64 * dt, p));
        for i in 0..3 {
            p[i] += v[i] * dt;
        }
        p[2] -= 0.5 * g * dt * dt;
        v[2] -= g * dt;
        if p[2] < zc && v[2] < 0.0 {
            p[2] = 2.0 * zc - p[2];
            v[2] *= -e;
        }
    }
    out
}

/// The flight in each layout the loader knows.
fn files() -> Vec<String> {
    let f = flight();
    let mut aimy = String::from("t_s,x_m,y_m,z_m,vx_mps,vy_mps,vz_mps\n");
    let mut launcher = String::from("x_m,y_m,z_m,vx_mps,vy_mps,vz_mps\n");
    let mut robot = String::from("robot_t_ns,ball_id,ball_t_ns,ball_x_m,ball_y_m,ball_z_m\n");
    for (k, (t, p)) in f.iter().enumerate() {
        aimy.push_str(&format!("{t},{},{},{},0,0,0\n", p[0], p[1], p[2]));
        launcher.push_str(&format!("{},{},{},0,0,0\n", p[0], p[1], p[2]));
        let ns = (t * 1e9) as i64;
        robot.push_str(&format!("{ns},{k},{ns},{},{},{}\n", p[0], p[1], p[2]));
    }
    vec![aimy, launcher, robot]
}

fn exercise(text: &str, rate_hz: Option<f64>) {
    if let Ok(tr) = parse_trajectory("probe.csv", text, rate_hz) {
        for until in [0.3, f64::INFINITY] {
            if let Err(e) = predict_apex(&tr, until, &PredictOptions::default()) {
                assert!(!e.to_string().is_empty());
            }
        }
    }
}

#[test]
fn valid_files_load_and_predict() {
    for text in files() {
        let tr = parse_trajectory("probe.csv", &text, None).unwrap();
        assert_eq!(tr.len(), 120);
        predict_apex(&tr, 0.3, &PredictOptions::default()).unwrap();
    }
}

#[test]
fn trajectory_csv_arbitrary_bytes_never_panic() {
    runner(256)
        .run(&prop::collection::vec(any::<u8>(), 0..400), |bytes| {
            exercise(&String::from_utf8_lossy(&bytes), None);
            Ok(())
        })
        .unwrap();
}

#[test]
fn trajectory_csv_mutations_never_panic_or_hang() {
    let bases = files();
    let rates = prop_oneof![
        Just(None),
        Just(Some(180.0)),
        Just(Some(1e-300)),
        Just(Some(1e300)),
        Just(Some(f64::NAN)),
        Just(Some(-1.0)),
    ];
    runner(256)
        .run(&(0..bases.len(), edits(), rates), |(i, e, rate)| {
            exercise(&mutate(&bases[i], &e), rate);
            Ok(())
        })
        .unwrap();
}
