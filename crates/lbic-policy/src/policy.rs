//! The trained feedforward policy: three networks, batched over a whole reference.

use std::path::Path;

use crate::config::{IN_CHANNELS, IN_DOFS, NetConfig, Normalisation};
use crate::error::PolicyError;
use crate::features::{channels, check_reference};
use crate::net::{PolicyNet, input_tensor, tensor_values};
use crate::store;
use crate::weights::NetWeights;
use burn::tensor::{Device, Tensor, TensorData};
use lbic_core::NUM_DOFS;

/// The CNN feedforward policy `pi_ff = (pi_0, pi_1, pi_2)` for inference on the flex (CPU) device.
#[derive(Debug, Clone)]
pub struct Policy {
    net: NetConfig,
    normalisation: Normalisation,
    nets: Vec<PolicyNet>,
    weights: Vec<NetWeights>,
    device: Device,
}

impl Policy {
    /// A policy from three networks' weights (all of one architecture) and the normalisation.
    pub fn new(
        weights: Vec<NetWeights>,
        normalisation: Normalisation,
    ) -> Result<Self, PolicyError> {
        normalisation.validate()?;
        if weights.len() != IN_DOFS {
            return Err(PolicyError::InvalidData(format!(
                "a policy needs {IN_DOFS} networks (DoF0-2), got {}",
                weights.len()
            )));
        }
        let net = weights[0].config.clone();
        let device = Device::flex();
        let nets = weights
            .iter()
            .map(|w| {
                if w.config != net {
                    return Err(PolicyError::InvalidData(
                        "the three networks have different architectures".into(),
                    ));
                }
                PolicyNet::from_weights(w, &device)
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            net,
            normalisation,
            nets,
            weights,
            device,
        })
    }

    /// Loads a policy directory written by [`Policy::save`] (see [`store::load`] for the checks).
    pub fn load(dir: &Path) -> Result<Self, PolicyError> {
        let (file, weights) = store::load(dir)?;
        if file.dofs != [0, 1, 2] {
            return Err(PolicyError::BadJson {
                path: dir.join(store::JSON_FILE).display().to_string(),
                reason: format!("dofs {:?}, expected [0, 1, 2]", file.dofs),
            });
        }
        Self::new(weights, file.normalisation)
    }

    /// Writes `dir/policy.safetensors` and `dir/policy.json` with an optional training summary.
    pub fn save(&self, dir: &Path, training: Option<serde_json::Value>) -> Result<(), PolicyError> {
        store::save(dir, &self.weights, &self.normalisation, training)
    }

    /// The architecture.
    pub fn net_config(&self) -> &NetConfig {
        &self.net
    }

    /// The normalisation.
    pub fn normalisation(&self) -> &Normalisation {
        &self.normalisation
    }

    /// The plain weights of the three networks.
    pub fn weights(&self) -> &[NetWeights] {
        &self.weights
    }

    /// Normalised outputs of the three networks for a `(N, 3, 2h+1, 3)` window buffer:
    /// `out[d][n]`.
    pub fn forward_windows(
        &self,
        windows: Vec<f32>,
        n: usize,
    ) -> Result<Vec<Vec<f32>>, PolicyError> {
        let x = input_tensor(windows, n, self.net.half_window, &self.device);
        self.nets
            .iter()
            .map(|net| tensor_values(net.forward(x.clone())))
            .collect()
    }

    /// Feedforward for a whole relative reference `y_rel_rad[k] = q_des,k - q_rest` (rad,
    /// DoF0-2, 100 Hz): `u_ff[k][d] = pi_d(X_k) * u_scale[d]` (pressure units) for d = 0..2 and
    /// `u_ff[k][3] = 0`, all `q` windows in one batch per network.
    ///
    /// The convolutions are valid along time, so they run once over the zero-padded sequence
    /// `(1, 3, q + 2h, 3)`; window `k`'s features are the conv outputs at `k..k+L` (exactly the
    /// windowed computation, about 40x cheaper); the fully connected layers then take all `q`
    /// windows as one `(q, C6 L)` batch.
    pub fn feedforward(&self, y_rel_rad: &[[f64; 3]]) -> Result<Vec<[f64; NUM_DOFS]>, PolicyError> {
        check_reference(y_rel_rad, "feedforward reference")?;
        let q = y_rel_rad.len();
        let h = self.net.half_window;
        let len = q + 2 * h;
        let chan = channels(y_rel_rad, &self.normalisation);
        let mut buf = vec![0.0f32; IN_CHANNELS * len * IN_DOFS];
        for (c, ch) in chan.iter().enumerate() {
            for (j, row) in ch.iter().enumerate() {
                for d in 0..IN_DOFS {
                    buf[(c * len + j + h) * IN_DOFS + d] = row[d] as f32;
                }
            }
        }
        let x = Tensor::<4>::from_data(
            TensorData::new(buf, [1, IN_CHANNELS, len, IN_DOFS]),
            &self.device,
        );
        let l = self.net.conv_out_len();
        let c6 = self.net.conv_channels[5];
        let mut u = vec![[0.0; NUM_DOFS]; q];
        for (d, net) in self.nets.iter().enumerate() {
            let y = net.forward_conv(x.clone());
            let [_, c_out, l_out, _] = y.dims();
            if c_out != c6 || l_out != q + l - 1 {
                return Err(PolicyError::Backend(format!(
                    "conv output ({c_out}, {l_out}), expected ({c6}, {})",
                    q + l - 1
                )));
            }
            let v = tensor_values(y)?;
            let mut z = vec![0.0f32; q * c6 * l];
            for k in 0..q {
                for c in 0..c6 {
                    let src = &v[c * l_out + k..c * l_out + k + l];
                    z[k * c6 * l + c * l..k * c6 * l + (c + 1) * l].copy_from_slice(src);
                }
            }
            let zt = Tensor::<2>::from_data(TensorData::new(z, [q, c6 * l]), &self.device);
            let out = tensor_values(net.forward_fc(zt))?;
            for k in 0..q {
                u[k][d] = f64::from(out[k]) * self.normalisation.u_scale[d];
            }
        }
        Ok(u)
    }
}

impl lbic_core::Feedforward for Policy {
    /// [`Policy::feedforward`]; an invalid reference maps to `InvalidReference`, anything else
    /// to `Failed`.
    fn feedforward(
        &mut self,
        q_rel_rad: &[[f64; 3]],
    ) -> Result<Vec<[f64; NUM_DOFS]>, lbic_core::FeedforwardError> {
        Policy::feedforward(self, q_rel_rad).map_err(|e| match e {
            PolicyError::InvalidData(m) => lbic_core::FeedforwardError::InvalidReference(m),
            other => lbic_core::FeedforwardError::Failed(other.to_string()),
        })
    }

    fn name(&self) -> String {
        format!("cnn (F = {})", self.net.kernel_height)
    }
}
