//! Tests of the policy crate: shapes, normalisation, forward cross-check, gradient check,
//! save/load, training on synthetic labels, bad weight files.

use crate::config::{Loss, NetConfig, Normalisation, TrainConfig};
use crate::error::PolicyError;
use crate::features::{channels, reference_windows, window_len};
use crate::policy::Policy;
use crate::train::{LabelledReference, SequenceSet, loss_and_gradients, train};
use crate::weights::NetWeights;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use std::path::PathBuf;

fn tiny_net(f: usize, h: usize) -> NetConfig {
    NetConfig {
        kernel_height: f,
        half_window: h,
        conv_channels: [3, 3, 3, 2, 2, 2],
        fc_hidden: vec![8, 4],
    }
}

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lbic-policy-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn tiny_policy(f: usize, h: usize, seed: u64) -> Policy {
    let cfg = tiny_net(f, h);
    let w = (0..3).map(|d| NetWeights::init(&cfg, seed + d)).collect();
    Policy::new(w, Normalisation::default()).unwrap()
}

/// A smooth relative reference: bumps `A_d sin^2(pi k / (q-1))^p_d`.
fn bump_reference(q: usize, amp: [f64; 3]) -> Vec<[f64; 3]> {
    (0..q)
        .map(|k| {
            let s = (std::f64::consts::PI * k as f64 / (q - 1) as f64).sin();
            [amp[0] * s * s, amp[1] * s * s * s, amp[2] * s.powi(4)]
        })
        .collect()
}

#[test]
fn architecture_shapes_follow_facts() {
    let c = NetConfig::default();
    c.validate().unwrap();
    assert_eq!(c.window(), 41);
    for (f, l) in [(1, 41), (3, 29), (5, 17), (7, 5)] {
        let c = NetConfig {
            kernel_height: f,
            ..NetConfig::default()
        };
        assert_eq!(c.conv_out_len(), l, "F = {f}");
        let shapes = c.tensor_shapes();
        assert_eq!(shapes[0], ("conv1.weight".to_string(), vec![9, 3, f, 3]));
        assert_eq!(shapes[4], ("conv3.weight".to_string(), vec![9, 9, f, 2]));
        assert_eq!(shapes[10], ("conv6.weight".to_string(), vec![3, 3, f, 1]));
        assert_eq!(shapes[12], ("fc1.weight".to_string(), vec![256, 3 * l]));
        assert_eq!(shapes[18], ("fc4.weight".to_string(), vec![1, 16]));
    }
    // F = 8 leaves no time axis: 41 - 42 < 1.
    let e = NetConfig {
        kernel_height: 8,
        ..NetConfig::default()
    }
    .validate()
    .unwrap_err();
    assert!(e.to_string().contains("net.kernel_height"), "{e}");
}

#[test]
fn channels_and_windows_follow_the_normalisation() {
    let norm = Normalisation::default();
    assert!((norm.pos_scale_rad[0] - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
    let y: Vec<[f64; 3]> = (0..6)
        .map(|k| {
            let t = k as f64;
            [0.1 * t, 0.2 * t * t, -0.05 * t]
        })
        .collect();
    let [p, v, a] = channels(&y, &norm);
    for k in 0..6 {
        for d in 0..3 {
            assert!((p[k][d] - y[k][d] / norm.pos_scale_rad[d]).abs() < 1e-15);
        }
    }
    // backward differences / 0.01 s, first sample 0
    assert_eq!(v[0], [0.0; 3]);
    assert!((v[3][0] - 0.1 / norm.pos_scale_rad[0] / 0.01).abs() < 1e-9);
    assert!((v[3][1] - 0.2 * 5.0 / norm.pos_scale_rad[1] / 0.01).abs() < 1e-9);
    assert!((a[3][1] - 0.2 * 2.0 / norm.pos_scale_rad[1] / 1e-4).abs() < 1e-6);
    assert_eq!(a[0], [0.0; 3]);
    // windows: (q, 3, 2h+1, 3), zero outside the trajectory
    let h = 2;
    let w = reference_windows(&y, &norm, h);
    assert_eq!(w.len(), 6 * window_len(h));
    let at = |n: usize, c: usize, t: usize, d: usize| w[((n * 3 + c) * 5 + t) * 3 + d];
    // window of k = 0: rows t = 0, 1 are samples -2, -1 (zero); row 2 is sample 0
    assert_eq!(at(0, 0, 0, 1), 0.0);
    assert_eq!(at(0, 2, 1, 2), 0.0);
    assert_eq!(at(3, 0, 2, 0), p[3][0] as f32);
    assert_eq!(at(3, 1, 4, 1), v[5][1] as f32);
    assert_eq!(at(3, 2, 0, 2), a[1][2] as f32);
    assert_eq!(at(5, 0, 3, 0), 0.0); // sample 6 is past the end
    assert_eq!(at(5, 0, 1, 0), p[4][0] as f32);
}

#[test]
fn burn_forward_matches_the_reference_forward() {
    let policy = tiny_policy(2, 4, 7);
    let y = bump_reference(30, [0.6, -0.9, 1.0]);
    let u = policy.feedforward(&y).unwrap();
    assert_eq!(u.len(), 30);
    assert!(
        u.iter()
            .all(|r| r[3] == 0.0 && r[..3].iter().all(|v| v.is_finite()))
    );
    let windows = reference_windows(&y, policy.normalisation(), 4);
    for d in 0..3 {
        let reference = policy.weights()[d].forward_f64(&windows);
        for k in 0..30 {
            let want = reference[k] * policy.normalisation().u_scale[d];
            assert!(
                (u[k][d] - want).abs() <= 1e-4 * want.abs().max(1.0),
                "DoF{d} k{k}: burn {} vs reference {want}",
                u[k][d]
            );
        }
    }
    // The full FACTS network runs too: one output per sample.
    let full = NetConfig::default();
    let w = (0..3).map(|d| NetWeights::init(&full, d)).collect();
    let p = Policy::new(w, Normalisation::default()).unwrap();
    assert_eq!(
        p.feedforward(&bump_reference(50, [0.5, 0.5, 0.5]))
            .unwrap()
            .len(),
        50
    );
    assert_eq!(
        full.num_params(),
        p.weights()[0]
            .tensors
            .iter()
            .map(|t| t.values.len())
            .sum::<usize>()
    );
}

#[test]
fn autodiff_gradient_of_the_training_loss_matches_finite_differences() {
    let net = NetConfig {
        kernel_height: 2,
        half_window: 3,
        conv_channels: [2, 2, 2, 2, 2, 2],
        fc_hidden: vec![4],
    };
    let cfg = TrainConfig {
        net: net.clone(),
        ..TrainConfig::default()
    };
    let w = NetWeights::init(&net, 11);
    let mut rng = StdRng::seed_from_u64(3);
    // Two references of different lengths (the batch pads the shorter one and masks it).
    let refs: Vec<LabelledReference> = [9usize, 6]
        .iter()
        .enumerate()
        .map(|(i, &q)| LabelledReference {
            name: format!("r{i}"),
            y_rel_rad: bump_reference(q, std::array::from_fn(|_| rng.random_range(-0.002..0.002))),
            u_star: (0..q)
                .map(|_| std::array::from_fn(|_| rng.random_range(-2000.0..2000.0)))
                .collect(),
        })
        .collect();
    let set = SequenceSet::build(&refs, &cfg).unwrap();
    let dof = 1;
    let norm = Normalisation::default();
    for loss in [Loss::Mse, Loss::L1] {
        let (l_ad, g) = loss_and_gradients(&w, &set, &[0, 1], dof, loss).unwrap();
        // The same loss from the windowed f64 reference forward.
        let loss_f64 = |w: &NetWeights| -> f64 {
            let (mut s, mut n) = (0.0, 0usize);
            for r in &refs {
                let out = w.forward_f64(&reference_windows(&r.y_rel_rad, &norm, 3));
                for (o, u) in out.iter().zip(&r.u_star) {
                    let e = o - u[dof] / norm.u_scale[dof];
                    s += match loss {
                        Loss::Mse => e * e,
                        Loss::L1 => e.abs(),
                    };
                    n += 1;
                }
            }
            s / n as f64
        };
        assert!(
            (l_ad - loss_f64(&w)).abs() < 1e-5 * l_ad.max(1.0),
            "{loss:?}: loss {l_ad} vs {}",
            loss_f64(&w)
        );
        let (mut num, mut den, mut count) = (0.0f64, 0.0f64, 0usize);
        for (ti, tensor) in w.tensors.iter().enumerate() {
            for j in 0..tensor.values.len() {
                let eps = 1e-3f32;
                let mut wp = w.clone();
                wp.tensors[ti].values[j] += eps;
                let mut wm = w.clone();
                wm.tensors[ti].values[j] -= eps;
                let step =
                    f64::from(wp.tensors[ti].values[j]) - f64::from(wm.tensors[ti].values[j]);
                let fd = (loss_f64(&wp) - loss_f64(&wm)) / step;
                let ad = f64::from(g.tensors[ti].values[j]);
                num += (fd - ad).powi(2);
                den += fd.powi(2);
                count += 1;
            }
        }
        let rel = (num / den.max(1e-30)).sqrt();
        assert_eq!(count, net.num_params());
        assert!(den > 1e-8, "{loss:?}: gradient vanishes");
        assert!(rel < 2e-3, "{loss:?}: |g_ad - g_fd| / |g_fd| = {rel}");
    }
}

#[test]
fn save_load_round_trip_gives_identical_outputs() {
    let policy = tiny_policy(3, 7, 21);
    let dir = tmp_dir("roundtrip");
    policy
        .save(&dir, Some(serde_json::json!({"note": "test"})))
        .unwrap();
    let back = Policy::load(&dir).unwrap();
    assert_eq!(back.weights(), policy.weights());
    assert_eq!(back.net_config(), policy.net_config());
    let y = bump_reference(40, [-0.5, 0.8, 0.7]);
    assert_eq!(
        back.feedforward(&y).unwrap(),
        policy.feedforward(&y).unwrap()
    );
    // The JSON names every tensor with its PyTorch shape.
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("policy.json")).unwrap()).unwrap();
    assert_eq!(
        json["tensors"]["pi2.fc1.weight"],
        serde_json::json!([8, 2 * 3])
    );
    assert_eq!(json["net"]["kernel_height"], 3);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_weight_files_give_clear_errors() {
    let dir_a = tmp_dir("bad-a");
    let dir_b = tmp_dir("bad-b");
    tiny_policy(2, 7, 1).save(&dir_a, None).unwrap();
    tiny_policy(3, 7, 1).save(&dir_b, None).unwrap();
    // weights of F = 3 under a JSON saying F = 2
    std::fs::copy(
        dir_b.join("policy.safetensors"),
        dir_a.join("policy.safetensors"),
    )
    .unwrap();
    let e = Policy::load(&dir_a).unwrap_err();
    assert!(matches!(e, PolicyError::ShapeMismatch { .. }), "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("pi0.conv1.weight")
            && msg.contains("[3, 3, 3, 3]")
            && msg.contains("[3, 3, 2, 3]"),
        "{msg}"
    );
    // truncated file
    let bytes = std::fs::read(dir_b.join("policy.safetensors")).unwrap();
    std::fs::write(dir_a.join("policy.safetensors"), &bytes[..bytes.len() / 2]).unwrap();
    let e = Policy::load(&dir_a).unwrap_err();
    assert!(matches!(e, PolicyError::Corrupt { .. }), "{e}");
    assert!(e.to_string().contains("policy.safetensors"), "{e}");
    // garbage header
    std::fs::write(
        dir_a.join("policy.safetensors"),
        b"\x10\x00\x00\x00\x00\x00\x00\x00not json at all!",
    )
    .unwrap();
    assert!(matches!(
        Policy::load(&dir_a).unwrap_err(),
        PolicyError::Corrupt { .. }
    ));
    // a JSON of another format
    let json = std::fs::read_to_string(dir_b.join("policy.json")).unwrap();
    std::fs::write(
        dir_b.join("policy.json"),
        json.replace("lbic-policy-v1", "other"),
    )
    .unwrap();
    let e = Policy::load(&dir_b).unwrap_err();
    assert!(e.to_string().contains("format `other`"), "{e}");
    // missing directory
    let e = Policy::load(&tmp_dir("absent")).unwrap_err();
    assert!(matches!(e, PolicyError::Io { .. }), "{e}");
    let _ = std::fs::remove_dir_all(&dir_a);
    let _ = std::fs::remove_dir_all(&dir_b);
}

/// Synthetic labels: the inverse of the nominal linear model (set A) per DoF, `u = Bu^-1 y`
/// by forward substitution with `y_lift[i] = y_des[i+1]`, clipped to the FACTS u limits.
fn inverse_model_labels(y: &[[f64; 3]]) -> Vec<[f64; 3]> {
    let models = lbic_control::presets::set_a();
    let lim = [(-4500.0, 4500.0), (-7200.0, 4300.0), (-6000.0, 6000.0)];
    let q = y.len();
    let mut u = vec![[0.0; 3]; q];
    for d in 0..3 {
        let g = lbic_control::lifted::input_toeplitz_column(&models[d], q);
        let target: Vec<f64> = (0..q).map(|i| y[(i + 1).min(q - 1)][d]).collect();
        let mut ud = vec![0.0; q];
        for i in 0..q {
            let mut s = target[i];
            for j in 0..i {
                s -= g[i - j] * ud[j];
            }
            ud[i] = s / g[0];
        }
        for i in 0..q {
            u[i][d] = ud[i].clamp(lim[d].0, lim[d].1);
        }
    }
    u
}

#[test]
fn training_lowers_the_validation_loss_on_synthetic_labels() {
    let mut rng = StdRng::seed_from_u64(5);
    let mut make = |i: usize| {
        let amp = [
            rng.random_range(-0.5..0.5),
            rng.random_range(-0.12..0.12),
            rng.random_range(-0.4..0.4),
        ];
        let y = bump_reference(60, amp);
        LabelledReference {
            name: format!("ref{i}"),
            u_star: inverse_model_labels(&y),
            y_rel_rad: y,
        }
    };
    let train_refs: Vec<_> = (0..12).map(&mut make).collect();
    let val_refs: Vec<_> = (12..16).map(&mut make).collect();
    let cfg = TrainConfig {
        net: NetConfig {
            kernel_height: 2,
            half_window: 5,
            conv_channels: [4, 4, 4, 3, 3, 3],
            fc_hidden: vec![16, 8],
        },
        loss: Loss::Mse,
        learning_rate: 3e-3,
        lr_decay_per_epoch: 0.98,
        batch_references: 1,
        max_epochs: 40,
        patience: 40,
        seed: 9,
        ..TrainConfig::default()
    };
    let mut reports = Vec::new();
    let out = train(&cfg, &train_refs, &val_refs, &mut |r| {
        reports.push(r.clone())
    })
    .unwrap();
    assert_eq!(reports.len(), out.history.len());
    let first: f64 = reports[0].val_loss.iter().sum();
    let best: f64 = out.best_val_loss.iter().sum();
    assert!(best < 0.5 * first, "validation loss {first} -> {best}");
    // The returned policy has the best validation loss.
    let again = crate::train::evaluate_loss(&out.policy, &val_refs, Loss::Mse).unwrap();
    for d in 0..3 {
        assert!((again[d] - out.best_val_loss[d]).abs() <= 1e-6 * out.best_val_loss[d].max(1e-9));
    }
    // Same seed, same result.
    let out2 = train(&cfg, &train_refs, &val_refs, &mut |_| {}).unwrap();
    assert_eq!(out2.best_val_loss, out.best_val_loss);
}

#[test]
fn flipped_weight_bytes_fail_the_recorded_checksum_and_old_files_still_load() {
    let dir = tmp_dir("checksum");
    let policy = tiny_policy(3, 7, 5);
    policy.save(&dir, None).unwrap();
    let wpath = dir.join("policy.safetensors");
    let good = std::fs::read(&wpath).unwrap();
    // Flip bytes of the last tensor's values (keeping the header: the file still parses
    // and every value stays finite, as in issue 18's probe).
    let mut bad = good.clone();
    let n = bad.len();
    for b in &mut bad[n - 8..n - 4] {
        *b ^= 0x01;
    }
    std::fs::write(&wpath, &bad).unwrap();
    let e = Policy::load(&dir).unwrap_err();
    assert!(matches!(e, PolicyError::ChecksumMismatch { .. }), "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("policy.safetensors") && msg.contains("policy.json"),
        "{msg}"
    );
    // A policy.json written before the checksum was recorded loads unchecked.
    std::fs::write(&wpath, &good).unwrap();
    let jpath = dir.join("policy.json");
    let mut json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&jpath).unwrap()).unwrap();
    assert_eq!(
        json["weights_fnv1a64"].as_str(),
        Some(lbic_core::fsio::fnv1a64_hex(&good).as_str())
    );
    json.as_object_mut().unwrap().remove("weights_fnv1a64");
    std::fs::write(&jpath, serde_json::to_string_pretty(&json).unwrap()).unwrap();
    assert_eq!(Policy::load(&dir).unwrap().weights(), policy.weights());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn fine_tuning_starts_from_the_given_policy() {
    let mut rng = StdRng::seed_from_u64(8);
    let mut make = |i: usize| {
        let amp = [
            rng.random_range(-0.5..0.5),
            rng.random_range(-0.12..0.12),
            rng.random_range(-0.4..0.4),
        ];
        let y = bump_reference(40, amp);
        LabelledReference {
            name: format!("ref{i}"),
            u_star: inverse_model_labels(&y),
            y_rel_rad: y,
        }
    };
    let train_refs: Vec<_> = (0..6).map(&mut make).collect();
    let val_refs: Vec<_> = (6..8).map(&mut make).collect();
    let cfg = TrainConfig {
        net: tiny_net(2, 5),
        loss: Loss::L1,
        max_epochs: 8,
        patience: 8,
        seed: 3,
        ..TrainConfig::default()
    };
    let cold = train(&cfg, &train_refs, &val_refs, &mut |_| {}).unwrap();
    // None is the cold training itself.
    let none = crate::train::train_from(&cfg, None, &train_refs, &val_refs, &mut |_| {}).unwrap();
    assert_eq!(none.best_val_loss, cold.best_val_loss);
    // A vanishing learning rate leaves the given weights: the first epoch's validation
    // loss is the given policy's.
    let still = TrainConfig {
        learning_rate: 1e-12,
        max_epochs: 1,
        ..cfg.clone()
    };
    let tuned = crate::train::train_from(
        &still,
        Some(&cold.policy),
        &train_refs,
        &val_refs,
        &mut |_| {},
    )
    .unwrap();
    let given = crate::train::evaluate_loss(&cold.policy, &val_refs, Loss::L1).unwrap();
    for d in 0..3 {
        assert!(
            (tuned.history[0].val_loss[d] - given[d]).abs() <= 1e-5 * given[d],
            "DoF{d}: {} vs {}",
            tuned.history[0].val_loss[d],
            given[d]
        );
    }
    // Another architecture is refused.
    let other = TrainConfig {
        net: tiny_net(2, 6),
        ..cfg
    };
    let e = crate::train::train_from(
        &other,
        Some(&cold.policy),
        &train_refs,
        &val_refs,
        &mut |_| {},
    )
    .unwrap_err();
    assert!(e.to_string().contains("architecture"), "{e}");
}
