//! Supervised training of the three networks on (reference, ILC input) pairs.
//!
//! Per epoch: shuffle the training windows (seeded), Adam steps on mini-batches of the summed
//! loss `sum_d loss(pi_d(X), u*_d / u_scale_d)` (the networks share no parameters, so this is
//! three independent trainings that share the input batches), learning rate
//! `lr * decay^epoch`; then the validation loss per network. Each network keeps its weights of
//! the epoch with its lowest validation loss (early stopping); training stops when no network
//! improved for `patience` epochs or after `max_epochs`.

use crate::config::{IN_DOFS, Loss, TrainConfig};
use crate::error::PolicyError;
use crate::features::{channels, check_reference, push_windows, window_len};
use crate::net::{PolicyNet, input_tensor, tensor_values};
use crate::policy::Policy;
use crate::weights::NetWeights;
use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Tensor, TensorData};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

/// One labelled reference: the relative reference and the ILC input of DoF0-2.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelledReference {
    /// Name (for reports).
    pub name: String,
    /// `q_des,k - q_rest` of DoF0-2, rad, 100 Hz.
    pub y_rel_rad: Vec<[f64; 3]>,
    /// ILC input `u*_k` of DoF0-2, pressure units (same length).
    pub u_star: Vec<[f64; 3]>,
}

/// Windows and normalised targets of a set of references.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowSet {
    /// `(n, 3, 2h+1, 3)` windows.
    pub windows: Vec<f32>,
    /// Normalised targets `u*_k / u_scale` per window.
    pub targets: Vec<[f32; 3]>,
    /// Half window h.
    pub half_window: usize,
}

impl WindowSet {
    /// Windows of every sample of every reference (checked: non-empty, equal lengths, finite).
    pub fn build(refs: &[LabelledReference], cfg: &TrainConfig) -> Result<Self, PolicyError> {
        let h = cfg.net.half_window;
        let norm = &cfg.normalisation;
        let mut windows = Vec::new();
        let mut targets = Vec::new();
        for r in refs {
            check_reference(&r.y_rel_rad, &r.name)?;
            if r.u_star.len() != r.y_rel_rad.len() {
                return Err(PolicyError::InvalidData(format!(
                    "{}: {} reference samples but {} labels",
                    r.name,
                    r.y_rel_rad.len(),
                    r.u_star.len()
                )));
            }
            if let Some(k) = r
                .u_star
                .iter()
                .position(|u| u.iter().any(|v| !v.is_finite()))
            {
                return Err(PolicyError::InvalidData(format!(
                    "{}: label {k} not finite",
                    r.name
                )));
            }
            let chan = channels(&r.y_rel_rad, norm);
            let ks: Vec<usize> = (0..r.y_rel_rad.len()).collect();
            push_windows(&chan, h, &ks, &mut windows);
            targets.extend(r.u_star.iter().map(|u| {
                [
                    (u[0] / norm.u_scale[0]) as f32,
                    (u[1] / norm.u_scale[1]) as f32,
                    (u[2] / norm.u_scale[2]) as f32,
                ]
            }));
        }
        Ok(Self {
            windows,
            targets,
            half_window: h,
        })
    }

    /// Number of windows.
    pub fn len(&self) -> usize {
        self.targets.len()
    }

    /// `true` without windows.
    pub fn is_empty(&self) -> bool {
        self.targets.is_empty()
    }

    fn gather(&self, idx: &[usize]) -> (Vec<f32>, [Vec<f32>; 3]) {
        let wl = window_len(self.half_window);
        let mut x = Vec::with_capacity(idx.len() * wl);
        let mut t = [
            Vec::with_capacity(idx.len()),
            Vec::with_capacity(idx.len()),
            Vec::with_capacity(idx.len()),
        ];
        for &i in idx {
            x.extend_from_slice(&self.windows[i * wl..(i + 1) * wl]);
            for d in 0..IN_DOFS {
                t[d].push(self.targets[i][d]);
            }
        }
        (x, t)
    }
}

/// Loss of one network's outputs `(N, 1)` against targets `(N, 1)` (mean over the batch).
pub fn loss_tensor(pred: Tensor<2>, target: Tensor<2>, loss: Loss) -> Tensor<1> {
    let e = pred - target;
    match loss {
        Loss::L1 => e.abs().mean(),
        Loss::Mse => e.powi_scalar(2).mean(),
    }
}

/// The training objective of one mini-batch: `sum_d loss(nets[d](x), targets[d])`.
pub fn batch_loss(
    nets: &[PolicyNet],
    x: Tensor<4>,
    targets: &[Tensor<2>],
    loss: Loss,
) -> Tensor<1> {
    let mut total: Option<Tensor<1>> = None;
    for (net, t) in nets.iter().zip(targets) {
        let l = loss_tensor(net.forward(x.clone()), t.clone(), loss);
        total = Some(match total {
            Some(acc) => acc + l,
            None => l,
        });
    }
    total.unwrap_or_else(|| Tensor::zeros([1], &x.device()))
}

fn target_tensor(v: Vec<f32>, device: &Device) -> Tensor<2> {
    let n = v.len();
    Tensor::from_data(TensorData::new(v, [n, 1]), device)
}

/// Loss and autodiff gradients of one network on a batch, exactly as the training loop
/// computes them ([`batch_loss`] with one network); for gradient checks.
pub fn loss_and_gradients(
    weights: &NetWeights,
    windows: Vec<f32>,
    targets: Vec<f32>,
    loss: Loss,
) -> Result<(f64, NetWeights), PolicyError> {
    let device = Device::flex().autodiff();
    let net = PolicyNet::from_weights(weights, &device)?;
    let n = targets.len();
    let x = input_tensor(windows, n, weights.config.half_window, &device);
    let t = target_tensor(targets, &device);
    let l = batch_loss(std::slice::from_ref(&net), x, &[t], loss);
    let value = tensor_values(l.clone())?
        .first()
        .copied()
        .unwrap_or(f32::NAN);
    let grads = l.backward();
    let g = net.gradients(&grads, &weights.config)?;
    Ok((f64::from(value), g))
}

/// Mean loss per network of `policy` on a window set (evaluated in chunks).
pub fn evaluate_loss(
    policy: &Policy,
    set: &WindowSet,
    loss: Loss,
) -> Result<[f64; 3], PolicyError> {
    const CHUNK: usize = 2048;
    let mut sum = [0.0f64; 3];
    let n = set.len();
    let idx: Vec<usize> = (0..n).collect();
    for c in idx.chunks(CHUNK) {
        let (x, t) = set.gather(c);
        let out = policy.forward_windows(x, c.len())?;
        for d in 0..IN_DOFS {
            for (p, y) in out[d].iter().zip(&t[d]) {
                let e = f64::from(*p) - f64::from(*y);
                sum[d] += match loss {
                    Loss::L1 => e.abs(),
                    Loss::Mse => e * e,
                };
            }
        }
    }
    let n = n.max(1) as f64;
    Ok([sum[0] / n, sum[1] / n, sum[2] / n])
}

/// What one epoch reports to the progress callback.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochReport {
    /// Epoch index (0-based).
    pub epoch: usize,
    /// Learning rate of this epoch.
    pub learning_rate: f64,
    /// Mean training loss per network over the epoch's mini-batches.
    pub train_loss: [f64; 3],
    /// Validation loss per network after the epoch.
    pub val_loss: [f64; 3],
    /// Best validation loss per network so far.
    pub best_val_loss: [f64; 3],
    /// Upper bound on epochs.
    pub max_epochs: usize,
}

/// Why training ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// No network improved for `patience` epochs.
    EarlyStopped,
    /// `max_epochs` reached.
    MaxEpochs,
}

/// Result of [`train`]: the best policy (per network, by validation loss) and the history.
#[derive(Debug, Clone)]
pub struct TrainOutcome {
    /// Policy with each network's best-validation weights.
    pub policy: Policy,
    /// Epoch of each network's best validation loss.
    pub best_epoch: [usize; 3],
    /// Each network's best validation loss.
    pub best_val_loss: [f64; 3],
    /// Per-epoch reports.
    pub history: Vec<EpochReport>,
    /// Why training ended.
    pub stop: StopReason,
}

/// Trains the three networks (see the module doc). `progress` is called after every epoch.
pub fn train(
    cfg: &TrainConfig,
    train_refs: &[LabelledReference],
    val_refs: &[LabelledReference],
    progress: &mut dyn FnMut(&EpochReport),
) -> Result<TrainOutcome, PolicyError> {
    cfg.validate()?;
    let train_set = WindowSet::build(train_refs, cfg)?;
    let val_set = WindowSet::build(val_refs, cfg)?;
    if train_set.is_empty() || val_set.is_empty() {
        return Err(PolicyError::InvalidData(format!(
            "need training and validation windows (got {} and {})",
            train_set.len(),
            val_set.len()
        )));
    }
    train_on_sets(cfg, &train_set, &val_set, progress)
}

/// [`train`] on prebuilt window sets.
pub fn train_on_sets(
    cfg: &TrainConfig,
    train_set: &WindowSet,
    val_set: &WindowSet,
    progress: &mut dyn FnMut(&EpochReport),
) -> Result<TrainOutcome, PolicyError> {
    cfg.validate()?;
    let device = Device::flex().autodiff();
    let init: Vec<NetWeights> = (0..IN_DOFS)
        .map(|d| {
            NetWeights::init(
                &cfg.net,
                lbic_core::derive_seed(cfg.seed, &format!("policy-init-{d}")),
            )
        })
        .collect();
    let mut model = Nets {
        nets: init
            .iter()
            .map(|w| PolicyNet::from_weights(w, &device))
            .collect::<Result<Vec<_>, _>>()?,
    };
    let mut optim = AdamConfig::new().with_epsilon(1e-8).init();
    let mut rng = StdRng::seed_from_u64(lbic_core::derive_seed(cfg.seed, "policy-shuffle"));
    let mut order: Vec<usize> = (0..train_set.len()).collect();
    let mut best = init.clone();
    let mut best_val = [f64::INFINITY; 3];
    let mut best_epoch = [0usize; 3];
    let mut since_improved = 0usize;
    let mut history = Vec::new();
    let mut stop = StopReason::MaxEpochs;
    for epoch in 0..cfg.max_epochs {
        let lr = cfg.learning_rate * cfg.lr_decay_per_epoch.powi(epoch as i32);
        order.shuffle(&mut rng);
        let mut tsum = [0.0f64; 3];
        let mut nb = 0usize;
        for idx in order.chunks(cfg.batch_size) {
            let (xb, tb) = train_set.gather(idx);
            let x = input_tensor(xb, idx.len(), cfg.net.half_window, &device);
            let ts: Vec<Tensor<2>> = tb.into_iter().map(|t| target_tensor(t, &device)).collect();
            let mut losses = Vec::with_capacity(IN_DOFS);
            let mut total: Option<Tensor<1>> = None;
            for (net, t) in model.nets.iter().zip(&ts) {
                let l = loss_tensor(net.forward(x.clone()), t.clone(), cfg.loss);
                losses.push(l.clone());
                total = Some(match total {
                    Some(acc) => acc + l,
                    None => l,
                });
            }
            let Some(total) = total else { break };
            for (d, l) in losses.into_iter().enumerate() {
                tsum[d] += f64::from(
                    tensor_values(l.detach())?
                        .first()
                        .copied()
                        .unwrap_or(f32::NAN),
                );
            }
            nb += 1;
            let grads = GradientsParams::from_grads(total.backward(), &model);
            model = optim.step(lr, model, grads);
        }
        let weights = model
            .nets
            .iter()
            .map(|n| n.to_weights(&cfg.net))
            .collect::<Result<Vec<_>, _>>()?;
        let current = Policy::new(weights.clone(), cfg.normalisation.clone())?;
        let val = evaluate_loss(&current, val_set, cfg.loss)?;
        let mut improved = false;
        for d in 0..IN_DOFS {
            if val[d] < best_val[d] {
                best_val[d] = val[d];
                best_epoch[d] = epoch;
                best[d] = weights[d].clone();
                improved = true;
            }
        }
        let nbf = nb.max(1) as f64;
        let report = EpochReport {
            epoch,
            learning_rate: lr,
            train_loss: [tsum[0] / nbf, tsum[1] / nbf, tsum[2] / nbf],
            val_loss: val,
            best_val_loss: best_val,
            max_epochs: cfg.max_epochs,
        };
        progress(&report);
        history.push(report);
        if val.iter().any(|v| !v.is_finite()) {
            return Err(PolicyError::InvalidData(format!(
                "training diverged at epoch {epoch} (validation loss {val:?}); lower the learning rate"
            )));
        }
        since_improved = if improved { 0 } else { since_improved + 1 };
        if since_improved >= cfg.patience.max(1) {
            stop = StopReason::EarlyStopped;
            break;
        }
    }
    Ok(TrainOutcome {
        policy: Policy::new(best, cfg.normalisation.clone())?,
        best_epoch,
        best_val_loss: best_val,
        history,
        stop,
    })
}

/// The three networks as one module, so one optimiser steps them together.
#[derive(Module, Debug)]
struct Nets {
    nets: Vec<PolicyNet>,
}
