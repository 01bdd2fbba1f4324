//! Supervised training of the three networks on (reference, ILC input) pairs.
//!
//! Per epoch: shuffle the training references (seeded), Adam steps on batches of
//! `batch_references` whole references (all their windows; the convolutions run once per
//! padded sequence, see [`PolicyNet::forward_sequences`]) with the summed loss
//! `sum_d mean_k loss(pi_d(X_k), u*_{k,d} / u_scale_d)` (the networks share no parameters, so
//! this is three independent trainings that share the input batches), learning rate
//! `lr * decay^epoch`; then the validation loss per network. Each network keeps its weights of
//! the epoch with its lowest validation loss (early stopping); training stops when no network
//! improved for `patience` epochs or after `max_epochs`.

use crate::config::{IN_CHANNELS, IN_DOFS, Loss, TrainConfig};
use crate::error::PolicyError;
use crate::features::{channels, check_reference};
use crate::net::{PolicyNet, tensor_values};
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

/// The references of a training or validation set as padded sequences with normalised targets.
#[derive(Debug, Clone, PartialEq)]
pub struct SequenceSet {
    /// Per reference: the channels `(3, q + 2h, 3)` with `h` zero samples at both ends.
    pub inputs: Vec<Vec<f32>>,
    /// Per reference: normalised targets `u*_k / u_scale` per DoF, `[dof][k]`.
    pub targets: Vec<[Vec<f32>; 3]>,
    /// Half window h.
    pub half_window: usize,
}

impl SequenceSet {
    /// Checks the references (non-empty, equal lengths, finite) and builds their sequences.
    pub fn build(refs: &[LabelledReference], cfg: &TrainConfig) -> Result<Self, PolicyError> {
        let h = cfg.net.half_window;
        let norm = &cfg.normalisation;
        let mut inputs = Vec::with_capacity(refs.len());
        let mut targets = Vec::with_capacity(refs.len());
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
            let q = r.y_rel_rad.len();
            let len = q + 2 * h;
            let chan = channels(&r.y_rel_rad, norm);
            let mut buf = vec![0.0f32; IN_CHANNELS * len * IN_DOFS];
            for (c, ch) in chan.iter().enumerate() {
                for (j, row) in ch.iter().enumerate() {
                    for d in 0..IN_DOFS {
                        buf[(c * len + j + h) * IN_DOFS + d] = row[d] as f32;
                    }
                }
            }
            inputs.push(buf);
            targets.push(std::array::from_fn(|d| {
                r.u_star
                    .iter()
                    .map(|u| (u[d] / norm.u_scale[d]) as f32)
                    .collect()
            }));
        }
        Ok(Self {
            inputs,
            targets,
            half_window: h,
        })
    }

    /// Number of references.
    pub fn len(&self) -> usize {
        self.inputs.len()
    }

    /// `true` without references.
    pub fn is_empty(&self) -> bool {
        self.inputs.is_empty()
    }

    /// Number of windows (samples) over all references.
    pub fn windows(&self) -> usize {
        self.targets.iter().map(|t| t[0].len()).sum()
    }

    /// Batch of references `idx` padded to the longest: input `(B, 3, Q + 2h, 3)`, targets
    /// `[dof]` of length `B Q` (row `b Q + k`), mask (1 for real samples, 0 for padding), Q.
    pub fn batch(&self, idx: &[usize]) -> (Vec<f32>, [Vec<f32>; 3], Vec<f32>, usize) {
        let h = self.half_window;
        let qmax = idx
            .iter()
            .map(|&i| self.targets[i][0].len())
            .max()
            .unwrap_or(0);
        let len = qmax + 2 * h;
        let per = IN_CHANNELS * len * IN_DOFS;
        let mut x = vec![0.0f32; idx.len() * per];
        let mut t: [Vec<f32>; 3] = std::array::from_fn(|_| vec![0.0f32; idx.len() * qmax]);
        let mut mask = vec![0.0f32; idx.len() * qmax];
        for (b, &i) in idx.iter().enumerate() {
            let q = self.targets[i][0].len();
            let l_i = q + 2 * h;
            let src = &self.inputs[i];
            for c in 0..IN_CHANNELS {
                let from = c * l_i * IN_DOFS;
                let to = b * per + c * len * IN_DOFS;
                x[to..to + l_i * IN_DOFS].copy_from_slice(&src[from..from + l_i * IN_DOFS]);
            }
            for d in 0..IN_DOFS {
                t[d][b * qmax..b * qmax + q].copy_from_slice(&self.targets[i][d]);
            }
            mask[b * qmax..b * qmax + q]
                .iter_mut()
                .for_each(|m| *m = 1.0);
        }
        (x, t, mask, qmax)
    }
}

/// Masked mean loss of outputs `(N, 1)` against targets `(N, 1)`: `sum(mask l(e)) / n_valid`.
pub fn loss_tensor(
    pred: Tensor<2>,
    target: Tensor<2>,
    mask: Tensor<2>,
    n_valid: usize,
    loss: Loss,
) -> Tensor<1> {
    let e = pred - target;
    let per = match loss {
        Loss::L1 => e.abs(),
        Loss::Mse => e.powi_scalar(2),
    };
    (per * mask).sum().div_scalar(n_valid.max(1) as f32)
}

fn column(v: Vec<f32>, device: &Device) -> Tensor<2> {
    let n = v.len();
    Tensor::from_data(TensorData::new(v, [n, 1]), device)
}

/// The training objective of one batch of references `idx`:
/// `sum_d masked_mean loss(nets[d](windows), targets[d])`, plus the per-network losses.
pub fn batch_loss(
    nets: &[PolicyNet],
    set: &SequenceSet,
    idx: &[usize],
    cfg: &crate::config::NetConfig,
    loss: Loss,
    device: &Device,
) -> (Tensor<1>, Vec<Tensor<1>>) {
    let (xb, tb, mb, qmax) = set.batch(idx);
    let n_valid = mb.iter().filter(|m| **m > 0.0).count();
    let x = Tensor::<4>::from_data(
        TensorData::new(
            xb,
            [idx.len(), IN_CHANNELS, qmax + 2 * set.half_window, IN_DOFS],
        ),
        device,
    );
    let mask = column(mb, device);
    let mut parts = Vec::with_capacity(nets.len());
    let mut total: Option<Tensor<1>> = None;
    for (net, t) in nets.iter().zip(tb) {
        let pred = net.forward_sequences(x.clone(), qmax, cfg);
        let l = loss_tensor(pred, column(t, device), mask.clone(), n_valid, loss);
        parts.push(l.clone());
        total = Some(match total {
            Some(acc) => acc + l,
            None => l,
        });
    }
    let total = total.unwrap_or_else(|| Tensor::zeros([1], device));
    (total, parts)
}

/// Loss and autodiff gradients of one network (trained on DoF `dof`'s labels) on a batch of
/// references, exactly as the training loop computes them ([`batch_loss`]); for gradient checks.
pub fn loss_and_gradients(
    weights: &NetWeights,
    set: &SequenceSet,
    idx: &[usize],
    dof: usize,
    loss: Loss,
) -> Result<(f64, NetWeights), PolicyError> {
    let device = Device::flex().autodiff();
    let net = PolicyNet::from_weights(weights, &device)?;
    let mut one = set.clone();
    for t in &mut one.targets {
        t[0] = t[dof.min(2)].clone();
    }
    let (_, parts) = batch_loss(
        std::slice::from_ref(&net),
        &one,
        idx,
        &weights.config,
        loss,
        &device,
    );
    let l = parts
        .into_iter()
        .next()
        .ok_or_else(|| PolicyError::Backend("no loss".into()))?;
    let value = tensor_values(l.clone())?
        .first()
        .copied()
        .unwrap_or(f32::NAN);
    let grads = l.backward();
    let g = net.gradients(&grads, &weights.config)?;
    Ok((f64::from(value), g))
}

/// Mean loss per network of `policy` over all samples of `refs` (normalised outputs), through
/// [`Policy::feedforward`].
pub fn evaluate_loss(
    policy: &Policy,
    refs: &[LabelledReference],
    loss: Loss,
) -> Result<[f64; 3], PolicyError> {
    let mut sum = [0.0f64; 3];
    let mut n = 0usize;
    let scale = policy.normalisation().u_scale;
    for r in refs {
        let u = policy.feedforward(&r.y_rel_rad)?;
        for (p, y) in u.iter().zip(&r.u_star) {
            for d in 0..IN_DOFS {
                let e = (p[d] - y[d]) / scale[d];
                sum[d] += match loss {
                    Loss::L1 => e.abs(),
                    Loss::Mse => e * e,
                };
            }
            n += 1;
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
    train_from(cfg, None, train_refs, val_refs, progress)
}

/// [`train`] starting from the weights of `init` (fine-tuning; its architecture must be
/// `cfg.net`) instead of the seeded initialisation; `None` is [`train`].
pub fn train_from(
    cfg: &TrainConfig,
    init: Option<&Policy>,
    train_refs: &[LabelledReference],
    val_refs: &[LabelledReference],
    progress: &mut dyn FnMut(&EpochReport),
) -> Result<TrainOutcome, PolicyError> {
    cfg.validate()?;
    if let Some(p) = init
        && (p.net_config() != &cfg.net || p.weights().len() != IN_DOFS)
    {
        return Err(PolicyError::InvalidData(
            "the initial policy's architecture differs from the training configuration's".into(),
        ));
    }
    let train_set = SequenceSet::build(train_refs, cfg)?;
    SequenceSet::build(val_refs, cfg)?;
    if train_set.is_empty() || val_refs.is_empty() {
        return Err(PolicyError::InvalidData(format!(
            "need training and validation references (got {} and {})",
            train_set.len(),
            val_refs.len()
        )));
    }
    let device = Device::flex().autodiff();
    let init: Vec<NetWeights> = match init {
        Some(p) => p.weights().to_vec(),
        None => (0..IN_DOFS)
            .map(|d| {
                NetWeights::init(
                    &cfg.net,
                    lbic_core::derive_seed(cfg.seed, &format!("policy-init-{d}")),
                )
            })
            .collect(),
    };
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
        for idx in order.chunks(cfg.batch_references) {
            let (total, parts) =
                batch_loss(&model.nets, &train_set, idx, &cfg.net, cfg.loss, &device);
            for (d, l) in parts.into_iter().enumerate() {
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
        let val = evaluate_loss(&current, val_refs, cfg.loss)?;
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
            return Err(PolicyError::Diverged {
                epoch,
                val_loss: val,
            });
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
