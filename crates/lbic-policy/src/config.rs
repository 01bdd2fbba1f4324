//! Architecture, normalisation and training parameters (serde, validated).

use crate::error::PolicyError;
use serde::{Deserialize, Serialize};

/// Number of input channels (normalised position, velocity, acceleration).
pub const IN_CHANNELS: usize = 3;
/// Number of DoFs in the input window and of networks (DoF0-2).
pub const IN_DOFS: usize = 3;

/// Architecture of one network `pi_i` (FACTS.md "Policy network").
///
/// Input `(N, 3 channels, 2h+1 time, 3 DoF)`; six 2-D convolutions, stride 1, ReLU,
/// kernels `(F,3)` pad `(0,1)`, `(F,3)` pad `(0,1)`, `(F,2)`, `(F,2)`, `(F,1)`, `(F,1)` over
/// (time, DoF), so time shrinks to `L = 2h+1 - 6(F-1)` and DoF to 1; then fully connected
/// `C6 L -> fc_hidden... -> 1` with ReLU after every hidden layer, linear output.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetConfig {
    /// Kernel height F along time (1..=7 in the paper's range).
    pub kernel_height: usize,
    /// Half window h (samples before and after k); the window has 2h+1 samples.
    pub half_window: usize,
    /// Output channels of the six convolutions (FACTS: 9, 9, 9, 3, 3, 3).
    pub conv_channels: [usize; 6],
    /// Widths of the hidden fully connected layers (FACTS: 256, 64, 16).
    pub fc_hidden: Vec<usize>,
}

impl Default for NetConfig {
    fn default() -> Self {
        Self {
            kernel_height: 3,
            half_window: 20,
            conv_channels: [9, 9, 9, 3, 3, 3],
            fc_hidden: vec![256, 64, 16],
        }
    }
}

/// Kernel width and DoF padding of the six convolutions (FACTS.md).
pub const CONV_KERNEL_WIDTH: [usize; 6] = [3, 3, 2, 2, 1, 1];
/// DoF padding (each side) of the six convolutions.
pub const CONV_PAD_DOF: [usize; 6] = [1, 1, 0, 0, 0, 0];

impl NetConfig {
    /// Window length `2h+1`, samples.
    pub fn window(&self) -> usize {
        2 * self.half_window + 1
    }

    /// Time length `L = 2h+1 - 6(F-1)` after the convolutions.
    pub fn conv_out_len(&self) -> usize {
        self.window()
            .saturating_sub(6 * self.kernel_height.saturating_sub(1))
    }

    /// Input width of the first fully connected layer, `C6 * L`.
    pub fn fc_in(&self) -> usize {
        self.conv_channels[5] * self.conv_out_len()
    }

    /// Checks F >= 1, channels and widths >= 1, and that the time axis survives (`L >= 1`).
    pub fn validate(&self) -> Result<(), PolicyError> {
        if self.kernel_height == 0 {
            return Err(PolicyError::invalid("net.kernel_height", 0, "must be >= 1"));
        }
        if self.conv_out_len() == 0 || self.window() < 6 * (self.kernel_height - 1) + 1 {
            return Err(PolicyError::invalid(
                "net.kernel_height",
                self.kernel_height,
                &format!(
                    "six convolutions of height F need 2h+1 >= 6(F-1)+1 (h = {})",
                    self.half_window
                ),
            ));
        }
        if let Some(i) = self.conv_channels.iter().position(|&c| c == 0) {
            return Err(PolicyError::invalid(
                &format!("net.conv_channels[{i}]"),
                0,
                "must be >= 1",
            ));
        }
        if let Some(i) = self.fc_hidden.iter().position(|&c| c == 0) {
            return Err(PolicyError::invalid(
                &format!("net.fc_hidden[{i}]"),
                0,
                "must be >= 1",
            ));
        }
        Ok(())
    }

    /// Shapes of all tensors of one network in PyTorch layout, in file order:
    /// `conv{j}.weight [out, in, F, kw]`, `conv{j}.bias [out]` (j = 1..6), then
    /// `fc{j}.weight [out, in]`, `fc{j}.bias [out]` (j = 1..=hidden+1).
    pub fn tensor_shapes(&self) -> Vec<(String, Vec<usize>)> {
        let mut v = Vec::new();
        let mut c_in = IN_CHANNELS;
        for j in 0..6 {
            let c_out = self.conv_channels[j];
            v.push((
                format!("conv{}.weight", j + 1),
                vec![c_out, c_in, self.kernel_height, CONV_KERNEL_WIDTH[j]],
            ));
            v.push((format!("conv{}.bias", j + 1), vec![c_out]));
            c_in = c_out;
        }
        let mut f_in = self.fc_in();
        for (j, &w) in self.fc_hidden.iter().chain(&[1]).enumerate() {
            v.push((format!("fc{}.weight", j + 1), vec![w, f_in]));
            v.push((format!("fc{}.bias", j + 1), vec![w]));
            f_in = w;
        }
        v
    }

    /// Number of trainable parameters of one network.
    pub fn num_params(&self) -> usize {
        self.tensor_shapes()
            .iter()
            .map(|(_, s)| s.iter().product::<usize>())
            .sum()
    }
}

/// Normalisation of inputs and outputs (FACTS.md).
///
/// Input channel 0: `p = q_rel / pos_scale_rad` per DoF; channel 1: `v_k = (p_k - p_{k-1}) / dt_s`;
/// channel 2: `a_k = (v_k - v_{k-1}) / dt_s` (backward differences over the whole
/// reference, `p_{-1} = p_0`, `v_{-1} = v_0`; zero outside the trajectory).
/// Output: `u_k / u_scale` of the network's DoF.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Normalisation {
    /// Position scale per DoF, rad (90, 60, 60 deg).
    pub pos_scale_rad: [f64; 3],
    /// Finite-difference step, s (0.01).
    pub dt_s: f64,
    /// Output scale per DoF, pressure units (4500, 6500, 6000).
    pub u_scale: [f64; 3],
}

impl Default for Normalisation {
    fn default() -> Self {
        Self {
            pos_scale_rad: [90f64.to_radians(), 60f64.to_radians(), 60f64.to_radians()],
            dt_s: 0.01,
            u_scale: [4500.0, 6500.0, 6000.0],
        }
    }
}

impl Normalisation {
    /// Checks that every scale is finite and positive.
    pub fn validate(&self) -> Result<(), PolicyError> {
        let pos = self.pos_scale_rad.iter().map(|v| ("pos_scale_rad", *v));
        let u = self.u_scale.iter().map(|v| ("u_scale", *v));
        for (i, (name, v)) in pos.chain(u).enumerate() {
            if !(v.is_finite() && v > 0.0) {
                return Err(PolicyError::invalid(
                    &format!("normalisation.{name}[{}]", i % 3),
                    v,
                    "must be finite and > 0",
                ));
            }
        }
        if !(self.dt_s.is_finite() && self.dt_s > 0.0) {
            return Err(PolicyError::invalid(
                "normalisation.dt_s",
                self.dt_s,
                "must be finite and > 0",
            ));
        }
        Ok(())
    }
}

/// Training loss on the normalised outputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Loss {
    /// Mean absolute error.
    L1,
    /// Mean squared error.
    Mse,
}

/// Training parameters (Adam, mini-batches, exponential learning-rate decay, early stopping).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Architecture to train.
    pub net: NetConfig,
    /// Normalisation of inputs and outputs.
    pub normalisation: Normalisation,
    /// Loss on the normalised outputs.
    pub loss: Loss,
    /// Initial Adam learning rate.
    pub learning_rate: f64,
    /// Learning-rate factor per epoch (`lr_e = lr * decay^e`, 1 = constant).
    pub lr_decay_per_epoch: f64,
    /// References per batch (each with all its windows).
    pub batch_references: usize,
    /// Upper bound on epochs.
    pub max_epochs: usize,
    /// Stop when no network's validation loss improved for this many epochs.
    pub patience: usize,
    /// Seed of the weight initialisation and the shuffling.
    pub seed: u64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            net: NetConfig::default(),
            normalisation: Normalisation::default(),
            loss: Loss::L1,
            learning_rate: 3e-3,
            lr_decay_per_epoch: 0.98,
            batch_references: 1,
            max_epochs: 150,
            patience: 20,
            seed: 0,
        }
    }
}

impl TrainConfig {
    /// Validates the nested configs and the optimiser settings.
    pub fn validate(&self) -> Result<(), PolicyError> {
        self.net.validate()?;
        self.normalisation.validate()?;
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return Err(PolicyError::invalid(
                "train.learning_rate",
                self.learning_rate,
                "must be finite and > 0",
            ));
        }
        if !(self.lr_decay_per_epoch > 0.0 && self.lr_decay_per_epoch <= 1.0) {
            return Err(PolicyError::invalid(
                "train.lr_decay_per_epoch",
                self.lr_decay_per_epoch,
                "must be in (0, 1]",
            ));
        }
        if self.batch_references == 0 {
            return Err(PolicyError::invalid(
                "train.batch_references",
                0,
                "must be >= 1",
            ));
        }
        if self.max_epochs == 0 {
            return Err(PolicyError::invalid("train.max_epochs", 0, "must be >= 1"));
        }
        Ok(())
    }
}
