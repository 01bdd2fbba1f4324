//! Speed of the batched feedforward: one whole reference (261 samples at 100 Hz), three
//! networks of the FACTS architecture, for F = 1, 3, 5, 7; median over 200 calls.
//!
//! `cargo run --release -p lbic-policy --example feedforward_speed`

use std::time::Instant;

use lbic_policy::{NetConfig, NetWeights, Normalisation, Policy};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let q = 261;
    let y: Vec<[f64; 3]> = (0..q)
        .map(|k| {
            let s = (std::f64::consts::PI * k as f64 / (q - 1) as f64).sin();
            [0.8 * s * s, 0.5 * s * s * s, 0.7 * s.powi(4)]
        })
        .collect();
    for f in [1, 3, 5, 7] {
        let net = NetConfig {
            kernel_height: f,
            ..NetConfig::default()
        };
        let w = (0..3).map(|d| NetWeights::init(&net, d)).collect();
        let policy = Policy::new(w, Normalisation::default())?;
        policy.feedforward(&y)?;
        let mut t: Vec<f64> = (0..200)
            .map(|_| {
                let t0 = Instant::now();
                let _ = std::hint::black_box(policy.feedforward(std::hint::black_box(&y)));
                t0.elapsed().as_secs_f64()
            })
            .collect();
        t.sort_by(f64::total_cmp);
        println!(
            "F = {f}: cnn_feedforward_ms {:.3} (median), {:.3} (90th percentile); {} parameters per network",
            t[t.len() / 2] * 1e3,
            t[t.len() * 9 / 10] * 1e3,
            net.num_params()
        );
    }
    Ok(())
}
