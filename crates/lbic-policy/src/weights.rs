//! Plain weights of one network in PyTorch layout, their seeded initialisation and a
//! reference forward pass in `f64` (the exact semantics a PyTorch user rebuilds).

use crate::config::{CONV_KERNEL_WIDTH, CONV_PAD_DOF, IN_CHANNELS, IN_DOFS, NetConfig};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

/// One named tensor: shape (PyTorch layout) and row-major `f32` values.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedTensor {
    /// Name inside one network, e.g. `conv1.weight`, `fc4.bias`.
    pub name: String,
    /// Shape.
    pub shape: Vec<usize>,
    /// Row-major values.
    pub values: Vec<f32>,
}

/// All tensors of one network `pi_i`, in the order of [`NetConfig::tensor_shapes`]:
/// `conv{j}.weight [out, in, F, kw]`, `conv{j}.bias [out]` (PyTorch `nn.Conv2d`), then
/// `fc{j}.weight [out, in]`, `fc{j}.bias [out]` (PyTorch `nn.Linear`).
#[derive(Debug, Clone, PartialEq)]
pub struct NetWeights {
    /// The architecture.
    pub config: NetConfig,
    /// The tensors.
    pub tensors: Vec<NamedTensor>,
}

impl NetWeights {
    /// Seeded initialisation: weights He-uniform `U(-sqrt(6/fan_in), sqrt(6/fan_in))`, biases
    /// `U(-1/sqrt(fan_in), 1/sqrt(fan_in))` (fan_in = in * kh * kw, or in for linear layers).
    /// The output layer's weights are scaled by 0.1 so that the initial outputs are small.
    pub fn init(config: &NetConfig, seed: u64) -> Self {
        let mut rng = StdRng::seed_from_u64(seed);
        let shapes = config.tensor_shapes();
        let n_layers = shapes.len() / 2;
        let mut tensors = Vec::with_capacity(shapes.len());
        for (li, pair) in shapes.chunks(2).enumerate() {
            let (wname, wshape) = &pair[0];
            let (bname, bshape) = &pair[1];
            let fan_in: usize = wshape[1..].iter().product();
            let fan_in = fan_in.max(1) as f64;
            let mut wb = (6.0 / fan_in).sqrt();
            if li + 1 == n_layers {
                wb *= 0.1;
            }
            let bb = 1.0 / fan_in.sqrt();
            let n: usize = wshape.iter().product();
            let w = (0..n).map(|_| rng.random_range(-wb..wb) as f32).collect();
            let b = (0..bshape[0])
                .map(|_| rng.random_range(-bb..bb) as f32)
                .collect();
            tensors.push(NamedTensor {
                name: wname.clone(),
                shape: wshape.clone(),
                values: w,
            });
            tensors.push(NamedTensor {
                name: bname.clone(),
                shape: bshape.clone(),
                values: b,
            });
        }
        Self {
            config: config.clone(),
            tensors,
        }
    }

    /// The tensor called `name`, if any.
    pub fn get(&self, name: &str) -> Option<&NamedTensor> {
        self.tensors.iter().find(|t| t.name == name)
    }

    /// Reference forward pass in `f64` for a `(N, 3, 2h+1, 3)` input buffer: outputs (normalised
    /// u) of the N windows. Plain loops, slow; used by tests and as executable documentation:
    ///
    /// ```text
    /// conv_j: y[o, t, w] = b[o] + sum_{i, r, s} W[o, i, r, s] x_pad[i, t + r, w + s],  ReLU
    ///         (x_pad: zero padding of pad_dof on both sides of the DoF axis; stride 1)
    /// flatten: z[c * L + t] = y6[c, t, 0]               (PyTorch `x.flatten(1)`)
    /// fc_j:    z' = W z + b, ReLU except after the last layer
    /// ```
    pub fn forward_f64(&self, input: &[f32]) -> Vec<f64> {
        let cfg = &self.config;
        let win = cfg.window();
        let per = IN_CHANNELS * win * IN_DOFS;
        let n = input.len() / per.max(1);
        let mut out = Vec::with_capacity(n);
        for s in 0..n {
            // x as [c][t][w]
            let mut c_in = IN_CHANNELS;
            let mut h = win;
            let mut w = IN_DOFS;
            let mut x: Vec<f64> = input[s * per..(s + 1) * per]
                .iter()
                .map(|&v| f64::from(v))
                .collect();
            for j in 0..6 {
                let wt = &self.tensors[2 * j];
                let bt = &self.tensors[2 * j + 1];
                let c_out = wt.shape[0];
                let (kh, kw) = (wt.shape[2], wt.shape[3]);
                let pad = CONV_PAD_DOF[j];
                debug_assert_eq!(kw, CONV_KERNEL_WIDTH[j]);
                let h2 = h + 1 - kh;
                let w2 = w + 2 * pad + 1 - kw;
                let mut y = vec![0.0; c_out * h2 * w2];
                for o in 0..c_out {
                    for t in 0..h2 {
                        for u in 0..w2 {
                            let mut acc = f64::from(bt.values[o]);
                            for i in 0..c_in {
                                for r in 0..kh {
                                    for q in 0..kw {
                                        let col = u as i64 + q as i64 - pad as i64;
                                        if col < 0 || col >= w as i64 {
                                            continue;
                                        }
                                        let wv = wt.values[((o * c_in + i) * kh + r) * kw + q];
                                        let xv = x[(i * h + t + r) * w + col as usize];
                                        acc += f64::from(wv) * xv;
                                    }
                                }
                            }
                            y[(o * h2 + t) * w2 + u] = acc.max(0.0);
                        }
                    }
                }
                x = y;
                c_in = c_out;
                h = h2;
                w = w2;
            }
            let n_fc = (self.tensors.len() - 12) / 2;
            for j in 0..n_fc {
                let wt = &self.tensors[12 + 2 * j];
                let bt = &self.tensors[12 + 2 * j + 1];
                let (o_dim, i_dim) = (wt.shape[0], wt.shape[1]);
                let mut y = vec![0.0; o_dim];
                for o in 0..o_dim {
                    let mut acc = f64::from(bt.values[o]);
                    for i in 0..i_dim {
                        acc += f64::from(wt.values[o * i_dim + i]) * x[i];
                    }
                    y[o] = if j + 1 < n_fc { acc.max(0.0) } else { acc };
                }
                x = y;
            }
            out.push(x[0]);
        }
        out
    }
}
