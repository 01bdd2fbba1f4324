//! Input windows of the policy networks (pure Rust, no NN framework).
//!
//! For a relative reference `y_des,k = q_des,k - q_rest` (rad, DoF0-2, 100 Hz, `k = 0..q`):
//!
//! ```text
//! p_k = y_des,k / pos_scale            v_k = (p_k - p_{k-1}) / dt      a_k = (v_k - v_{k-1}) / dt
//! (p_{-1} = p_0, v_{-1} = v_0: backward differences over the whole reference)
//! X_k[c, t, d] = channel c (p, v, a) of DoF d at sample k - h + t   (t = 0..2h),  0 outside 0..q
//! ```
//!
//! A batch of windows is a row-major `f32` buffer of shape `(N, 3, 2h+1, 3)` (PyTorch's NCHW with
//! H = time, W = DoF).

use crate::config::{IN_CHANNELS, IN_DOFS, Normalisation};
use crate::error::PolicyError;

/// The three normalised channels `[p, v, a]` of a whole reference, each `q` samples of 3 DoFs.
pub fn channels(y_rel_rad: &[[f64; 3]], norm: &Normalisation) -> [Vec<[f64; 3]>; 3] {
    let q = y_rel_rad.len();
    let mut p = vec![[0.0; 3]; q];
    let mut v = vec![[0.0; 3]; q];
    let mut a = vec![[0.0; 3]; q];
    for k in 0..q {
        for d in 0..IN_DOFS {
            p[k][d] = y_rel_rad[k][d] / norm.pos_scale_rad[d];
        }
    }
    for k in 0..q {
        let km = k.saturating_sub(1);
        for d in 0..IN_DOFS {
            v[k][d] = (p[k][d] - p[km][d]) / norm.dt_s;
        }
    }
    for k in 0..q {
        let km = k.saturating_sub(1);
        for d in 0..IN_DOFS {
            a[k][d] = (v[k][d] - v[km][d]) / norm.dt_s;
        }
    }
    [p, v, a]
}

/// Checks a reference: at least one sample, every value finite.
pub fn check_reference(y_rel_rad: &[[f64; 3]], what: &str) -> Result<(), PolicyError> {
    if y_rel_rad.is_empty() {
        return Err(PolicyError::InvalidData(format!("{what}: empty reference")));
    }
    if let Some(k) = y_rel_rad
        .iter()
        .position(|r| r.iter().any(|v| !v.is_finite()))
    {
        return Err(PolicyError::InvalidData(format!(
            "{what}: sample {k} is not finite"
        )));
    }
    Ok(())
}

/// Floats per window: `3 * (2h+1) * 3`.
pub fn window_len(half_window: usize) -> usize {
    IN_CHANNELS * (2 * half_window + 1) * IN_DOFS
}

/// Appends the windows of the samples `ks` of one reference (channels from [`channels`]) to `out`.
pub fn push_windows(
    chan: &[Vec<[f64; 3]>; 3],
    half_window: usize,
    ks: &[usize],
    out: &mut Vec<f32>,
) {
    let q = chan[0].len() as i64;
    let w = 2 * half_window + 1;
    let start = out.len();
    out.resize(start + ks.len() * window_len(half_window), 0.0);
    let buf = &mut out[start..];
    for (n, &k) in ks.iter().enumerate() {
        for (c, ch) in chan.iter().enumerate() {
            for t in 0..w {
                let j = k as i64 - half_window as i64 + t as i64;
                if j < 0 || j >= q {
                    continue; // zero outside the trajectory
                }
                let row = &ch[j as usize];
                let base = ((n * IN_CHANNELS + c) * w + t) * IN_DOFS;
                for d in 0..IN_DOFS {
                    buf[base + d] = row[d] as f32;
                }
            }
        }
    }
}

/// All `q` windows of a reference as a `(q, 3, 2h+1, 3)` buffer.
pub fn reference_windows(
    y_rel_rad: &[[f64; 3]],
    norm: &Normalisation,
    half_window: usize,
) -> Vec<f32> {
    let chan = channels(y_rel_rad, norm);
    let ks: Vec<usize> = (0..y_rel_rad.len()).collect();
    let mut out = Vec::new();
    push_windows(&chan, half_window, &ks, &mut out);
    out
}
