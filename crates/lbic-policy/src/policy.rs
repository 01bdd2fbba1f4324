//! The trained feedforward policy: three networks, batched over a whole reference.

use std::path::Path;

use crate::config::{IN_DOFS, NetConfig, Normalisation};
use crate::error::PolicyError;
use crate::features::{check_reference, reference_windows};
use crate::net::{PolicyNet, input_tensor, tensor_values};
use crate::store;
use crate::weights::NetWeights;
use burn::tensor::Device;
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
    /// DoF0-2, 100 Hz): all `q` windows in one batch through the three networks,
    /// `u_ff[k][d] = pi_d(X_k) * u_scale[d]` (pressure units) for d = 0..2 and `u_ff[k][3] = 0`.
    pub fn feedforward(&self, y_rel_rad: &[[f64; 3]]) -> Result<Vec<[f64; NUM_DOFS]>, PolicyError> {
        check_reference(y_rel_rad, "feedforward reference")?;
        let q = y_rel_rad.len();
        let windows = reference_windows(y_rel_rad, &self.normalisation, self.net.half_window);
        let out = self.forward_windows(windows, q)?;
        let mut u = vec![[0.0; NUM_DOFS]; q];
        for (d, vals) in out.iter().enumerate() {
            for k in 0..q {
                u[k][d] = f64::from(vals[k]) * self.normalisation.u_scale[d];
            }
        }
        Ok(u)
    }
}
