//! One policy network `pi_i` as a burn module, and its conversion from/to [`NetWeights`].

use crate::config::{CONV_PAD_DOF, IN_CHANNELS, IN_DOFS, NetConfig};
use crate::error::PolicyError;
use crate::weights::{NamedTensor, NetWeights};
use burn::module::{Module, Param};
use burn::nn::conv::Conv2d;
use burn::nn::{Linear, PaddingConfig2d};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor, TensorData};

/// The network of FACTS.md: six `Conv2d` + ReLU, flatten, `Linear` layers with ReLU between
/// them and a linear output. Input `(N, 3, 2h+1, 3)`, output `(N, 1)` (normalised `u_k`).
#[derive(Module, Debug)]
pub struct PolicyNet {
    convs: Vec<Conv2d>,
    fcs: Vec<Linear>,
}

fn param<const D: usize>(t: &NamedTensor, shape: [usize; D], device: &Device) -> Param<Tensor<D>> {
    Param::from_data(TensorData::new(t.values.clone(), shape), device)
}

fn shape4(t: &NamedTensor) -> Result<[usize; 4], PolicyError> {
    t.shape.as_slice().try_into().map_err(|_| {
        PolicyError::InvalidData(format!(
            "tensor {} has rank {}, expected 4",
            t.name,
            t.shape.len()
        ))
    })
}

fn to_vec<const D: usize>(t: Tensor<D>) -> Result<Vec<f32>, PolicyError> {
    t.into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .map_err(|e| PolicyError::Backend(format!("{e:?}")))
}

impl PolicyNet {
    /// Builds the module on `device` from plain weights (shapes checked against the config).
    pub fn from_weights(w: &NetWeights, device: &Device) -> Result<Self, PolicyError> {
        w.config.validate()?;
        let shapes = w.config.tensor_shapes();
        if shapes.len() != w.tensors.len() {
            return Err(PolicyError::InvalidData(format!(
                "{} tensors for an architecture of {}",
                w.tensors.len(),
                shapes.len()
            )));
        }
        for ((name, shape), t) in shapes.iter().zip(&w.tensors) {
            if *name != t.name
                || *shape != t.shape
                || t.values.len() != shape.iter().product::<usize>()
            {
                return Err(PolicyError::InvalidData(format!(
                    "tensor {} {:?} ({} values) where the architecture needs {name} {shape:?}",
                    t.name,
                    t.shape,
                    t.values.len()
                )));
            }
        }
        let mut convs = Vec::with_capacity(6);
        for j in 0..6 {
            let wt = &w.tensors[2 * j];
            let bt = &w.tensors[2 * j + 1];
            let s = shape4(wt)?;
            let pad = CONV_PAD_DOF[j];
            convs.push(Conv2d {
                weight: param(wt, s, device),
                bias: Some(param(bt, [s[0]], device)),
                stride: [1, 1],
                kernel_size: [s[2], s[3]],
                dilation: [1, 1],
                groups: 1,
                padding: PaddingConfig2d::Explicit(0, pad, 0, pad),
            });
        }
        let mut fcs = Vec::new();
        for pair in w.tensors[12..].chunks(2) {
            let (wt, bt) = (&pair[0], &pair[1]);
            let (o, i) = (wt.shape[0], wt.shape[1]);
            // PyTorch [out, in] -> burn [in, out].
            let mut tr = vec![0.0f32; o * i];
            for r in 0..o {
                for c in 0..i {
                    tr[c * o + r] = wt.values[r * i + c];
                }
            }
            fcs.push(Linear {
                weight: Param::from_data(TensorData::new(tr, [i, o]), device),
                bias: Some(param(bt, [o], device)),
            });
        }
        Ok(Self { convs, fcs })
    }

    /// The plain weights (PyTorch layout) of this module; `config` must be the one it was built with.
    pub fn to_weights(&self, config: &NetConfig) -> Result<NetWeights, PolicyError> {
        let shapes = config.tensor_shapes();
        let mut tensors = Vec::with_capacity(shapes.len());
        let mut it = shapes.into_iter();
        let mut next = |values: Vec<f32>| -> Result<(), PolicyError> {
            let (name, shape) = it.next().ok_or_else(|| {
                PolicyError::InvalidData("module has more tensors than its config".into())
            })?;
            if values.len() != shape.iter().product::<usize>() {
                return Err(PolicyError::InvalidData(format!(
                    "module tensor {name} has {} values, config shape {shape:?}",
                    values.len()
                )));
            }
            tensors.push(NamedTensor {
                name,
                shape,
                values,
            });
            Ok(())
        };
        for c in &self.convs {
            next(to_vec(c.weight.val())?)?;
            let b = c
                .bias
                .as_ref()
                .ok_or_else(|| PolicyError::InvalidData("conv without bias".into()))?;
            next(to_vec(b.val())?)?;
        }
        for l in &self.fcs {
            let wv = l.weight.val();
            let [i, o] = wv.dims();
            let v = to_vec(wv)?;
            let mut tr = vec![0.0f32; o * i];
            for c in 0..i {
                for r in 0..o {
                    tr[r * i + c] = v[c * o + r];
                }
            }
            next(tr)?;
            let b = l
                .bias
                .as_ref()
                .ok_or_else(|| PolicyError::InvalidData("linear layer without bias".into()))?;
            next(to_vec(b.val())?)?;
        }
        Ok(NetWeights {
            config: config.clone(),
            tensors,
        })
    }

    /// Forward pass: `(N, 3, 2h+1, 3)` -> `(N, 1)`.
    pub fn forward(&self, input: Tensor<4>) -> Tensor<2> {
        let x = self.forward_conv(input);
        let [n, c, t, w] = x.dims();
        self.forward_fc(x.reshape([n, c * t * w]))
    }

    /// The six convolutions with ReLU: `(N, 3, T, 3)` -> `(N, C6, T - 6(F-1), 1)` (valid along
    /// time, so a long padded sequence gives every window's features at once).
    pub fn forward_conv(&self, input: Tensor<4>) -> Tensor<4> {
        let mut x = input;
        for c in &self.convs {
            x = relu(c.forward(x));
        }
        x
    }

    /// The fully connected layers: `(N, C6 L)` (channel-major flatten) -> `(N, 1)`.
    pub fn forward_fc(&self, input: Tensor<2>) -> Tensor<2> {
        let mut z = input;
        let last = self.fcs.len().saturating_sub(1);
        for (j, fc) in self.fcs.iter().enumerate() {
            z = fc.forward(z);
            if j < last {
                z = relu(z);
            }
        }
        z
    }
}

impl PolicyNet {
    /// All windows' outputs of padded sequences: `x (B, 3, Q + 2h, 3)` (each sequence zero
    /// outside its samples) -> `(B Q, 1)`, row `b Q + k` = the output for window `k` of
    /// sequence `b`. Convolutions run once per sequence; the windows of the last conv
    /// output (`k..k+L`) are gathered (narrow + stack, differentiable) and flattened
    /// channel-major as in [`Self::forward`].
    pub fn forward_sequences(&self, x: Tensor<4>, q: usize, config: &NetConfig) -> Tensor<2> {
        let y = self.forward_conv(x);
        let [b, c, _l_out, _] = y.dims();
        let y3: Tensor<3> = y.reshape([b, c, _l_out]);
        let l = config.conv_out_len();
        let slices: Vec<Tensor<3>> = (0..l).map(|t| y3.clone().narrow(2, t, q)).collect();
        let z: Tensor<4> = Tensor::stack(slices, 3); // (B, C, Q, L)
        let z = z.swap_dims(1, 2); // (B, Q, C, L)
        self.forward_fc(z.reshape([b * q, c * l]))
    }
}

/// A `(N, 3, 2h+1, 3)` input tensor from a window buffer (see [`crate::features`]).
pub fn input_tensor(buf: Vec<f32>, n: usize, half_window: usize, device: &Device) -> Tensor<4> {
    Tensor::from_data(
        TensorData::new(buf, [n, IN_CHANNELS, 2 * half_window + 1, IN_DOFS]),
        device,
    )
}

/// Reads a tensor back as `f32` values.
pub fn tensor_values<const D: usize>(t: Tensor<D>) -> Result<Vec<f32>, PolicyError> {
    to_vec(t)
}

impl PolicyNet {
    /// The gradients of all parameters (PyTorch layout, like [`Self::to_weights`]) from a
    /// backward pass of a loss that used this module on an autodiff device.
    pub fn gradients(
        &self,
        grads: &burn::tensor::Gradients,
        config: &NetConfig,
    ) -> Result<NetWeights, PolicyError> {
        let g = |p: &Param<Tensor<1>>| -> Result<Vec<f32>, PolicyError> {
            p.val()
                .grad(grads)
                .map(to_vec)
                .unwrap_or_else(|| Err(PolicyError::Backend("parameter without gradient".into())))
        };
        let g4 = |p: &Param<Tensor<4>>| -> Result<Vec<f32>, PolicyError> {
            p.val()
                .grad(grads)
                .map(to_vec)
                .unwrap_or_else(|| Err(PolicyError::Backend("parameter without gradient".into())))
        };
        let g2 = |p: &Param<Tensor<2>>| -> Result<Vec<f32>, PolicyError> {
            p.val()
                .grad(grads)
                .map(to_vec)
                .unwrap_or_else(|| Err(PolicyError::Backend("parameter without gradient".into())))
        };
        let mut vals = Vec::new();
        for c in &self.convs {
            vals.push(g4(&c.weight)?);
            vals.push(match &c.bias {
                Some(b) => g(b)?,
                None => return Err(PolicyError::InvalidData("conv without bias".into())),
            });
        }
        for l in &self.fcs {
            let [i, o] = l.weight.val().dims();
            let v = g2(&l.weight)?;
            let mut tr = vec![0.0f32; o * i];
            for c in 0..i {
                for r in 0..o {
                    tr[r * i + c] = v[c * o + r];
                }
            }
            vals.push(tr);
            vals.push(match &l.bias {
                Some(b) => g(b)?,
                None => return Err(PolicyError::InvalidData("linear layer without bias".into())),
            });
        }
        let tensors = config
            .tensor_shapes()
            .into_iter()
            .zip(vals)
            .map(|((name, shape), values)| NamedTensor {
                name,
                shape,
                values,
            })
            .collect();
        Ok(NetWeights {
            config: config.clone(),
            tensors,
        })
    }
}
