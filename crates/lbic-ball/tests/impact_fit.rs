//! The impact fit recovers a known Gamma from simulated bounces.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use lbic_ball::contact::{ContactParams, World};
use lbic_ball::data::{Layout, Trajectory};
use lbic_ball::impact_fit::{FitOptions, Regularisation, fit_impact};
use lbic_ball::params::rows_to_mat;
use lbic_ball::{BallState, FlightParams, ImpactModel, TableGeometry};
use nalgebra::{Matrix3, Vector3};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};

fn known_gamma() -> Matrix3<f64> {
    Matrix3::new(0.72, 0.03, -0.02, -0.01, 0.61, 0.06, 0.01, -0.04, -0.93)
}

/// Bounces from launch states spread in direction and speed (so that the v- are
/// not collinear), sampled at 180 Hz with `noise_sd` per axis.
fn trajectories(n: usize, noise_sd: f64, seed: u64) -> Vec<Trajectory> {
    let flight = FlightParams::default();
    let world = World {
        flight,
        table: TableGeometry::default(),
        contacts: ContactParams::table_only(ImpactModel::from_gamma(known_gamma())),
        racket: None,
    };
    let mut rng = StdRng::seed_from_u64(seed);
    let noise = Normal::new(0.0, noise_sd.max(1e-12)).unwrap();
    (0..n)
        .map(|i| {
            let s0 = BallState::new(
                Vector3::new(
                    rng.random_range(-0.2..0.8),
                    rng.random_range(2.2..2.8),
                    rng.random_range(1.0..1.4),
                ),
                Vector3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-5.5..-2.5),
                    rng.random_range(-1.0..1.5),
                ),
            );
            let (samples, _) = world.propagate(&s0, 0.0, 0.8, 1.0 / 180.0, false);
            let t: Vec<f64> = samples.iter().map(|s| s.0).collect();
            let p: Vec<[f64; 3]> = samples
                .iter()
                .map(|s| {
                    [
                        s.1.p.x + noise.sample(&mut rng) * noise_sd.signum(),
                        s.1.p.y + noise.sample(&mut rng) * noise_sd.signum(),
                        s.1.p.z + noise.sample(&mut rng) * noise_sd.signum(),
                    ]
                })
                .collect();
            Trajectory::from_samples(&format!("sim{i}"), Layout::Aimy2023, t, p)
        })
        .collect()
}

#[test]
fn noise_free_bounces_give_gamma_exactly() {
    let trs = trajectories(12, 0.0, 1);
    let rep = fit_impact(&trs, &FitOptions::default()).unwrap();
    let err = (rows_to_mat(&rep.gamma) - known_gamma()).abs().max();
    assert_eq!(rep.used, 12, "skipped: {:?}", rep.skipped);
    assert!(err < 2e-3, "max entry error {err}");
    assert!(rep.residual_rms_norm_mps < 5e-3);
    assert!((rep.bounce_plane_z_m - 0.795).abs() < 1e-3);
}

#[test]
fn noisy_bounces_recover_gamma_and_report_conditioning() {
    let trs = trajectories(60, 0.0015, 2);
    let rep = fit_impact(&trs, &FitOptions::default()).unwrap();
    let err = (rows_to_mat(&rep.gamma) - known_gamma()).abs().max();
    println!(
        "noisy fit: used {}, cond {:.1}, residual rms {:?}, max entry error {err:.4}",
        rep.used, rep.condition_number, rep.residual_rms_mps
    );
    assert!(rep.used >= 55);
    assert!(err < 0.04, "max entry error {err}");
    assert!(rep.condition_number > 1.0 && rep.condition_number < 50.0);
    // The regularised fit stays close as well on well-conditioned data.
    let reg = fit_impact(
        &trs,
        &FitOptions {
            regularisation: Some(Regularisation::default()),
            ..FitOptions::default()
        },
    )
    .unwrap();
    assert!((rows_to_mat(&reg.gamma) - known_gamma()).abs().max() < 0.06);
    assert!(reg.lambda > 0.0);
}
