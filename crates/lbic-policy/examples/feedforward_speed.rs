//! Speed of the batched feedforward: one whole reference (261 samples at 100 Hz), three
//! networks of the FACTS architecture, for F = 1, 3, 5, 7; median over 200 calls. Then the
//! time of one training epoch (30 references of 261 samples, one reference per batch, plus
//! the validation pass over one reference) for F = 5.
//!
//! `cargo run --release -p lbic-policy --example feedforward_speed`

use std::time::Instant;

use lbic_policy::{LabelledReference, NetConfig, NetWeights, Normalisation, Policy, TrainConfig};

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
    let r = LabelledReference {
        name: "bench".into(),
        y_rel_rad: y.clone(),
        u_star: y
            .iter()
            .map(|v| [3000.0 * v[0], -2000.0 * v[1], 2500.0 * v[2]])
            .collect(),
    };
    let refs = vec![r.clone(); 30];
    let cfg = TrainConfig {
        net: NetConfig {
            kernel_height: 5,
            ..NetConfig::default()
        },
        max_epochs: 1,
        ..TrainConfig::default()
    };
    let t0 = Instant::now();
    lbic_policy::train(&cfg, &refs, std::slice::from_ref(&r), &mut |_| {})?;
    println!(
        "train_epoch_s {:.3} (F = 5, 30 references)",
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}
