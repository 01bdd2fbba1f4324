//! Feedforward (10 Hz): any [`lbic_core::Feedforward`] over the current reference, and the
//! inverse of the nominal linear model as one implementation.
//!
//! Index convention (that of the ILC and of the trait): the reference published by the
//! planner holds `q_rel[k]` at `t0 + k 10 ms` with `q_rel[0] = 0` (rest). The feedforward
//! is called on the lifted reference `y_des[i] = q_rel[i + 1]` (the angle wanted after
//! step `i`), and its output `u[i]` is held during step `i`, i.e. on
//! `[t0 + i 10 ms, t0 + (i + 1) 10 ms)`.

use lbic_arm::PressureLimits;
use lbic_control::TransferFunction;
use lbic_control::ilc::pinv_bu_apply;
use lbic_control::lifted::input_toeplitz_column;
use lbic_core::{Feedforward, FeedforwardError, NUM_DOFS, NUM_LEARNED_DOFS, TimeNs};

use crate::messages::{FeedforwardMsg, MAX_REF_SAMPLES, ReferenceMsg};

/// Inverse of the nominal model per DoF0-2: `u_d = clip(pinv(Bu_d) y_des_d)` (the ILC's
/// first iteration without a disturbance estimate, eq. (7) with `d_hat = 0`), `u_3 = 0`.
///
/// `Bu_d` is the lifted lower-triangular Toeplitz matrix of DoF `d`'s transfer function
/// (first column: `nd` zeros then the Markov parameters `g_0 = b0, g_1, ...`); `pinv(Bu)`
/// is applied by forward substitution (O(q^2)). Limits: the admissible range of
/// [`PressureLimits::u_range`] (both muscles and the ILC limits).
#[derive(Debug, Clone)]
pub struct InverseModelFeedforward {
    bu_cols: [Vec<f64>; NUM_LEARNED_DOFS],
    delays: [usize; NUM_LEARNED_DOFS],
    lo: [f64; NUM_DOFS],
    hi: [f64; NUM_DOFS],
    label: String,
}

impl InverseModelFeedforward {
    /// From the models of DoF0-2 (e.g. `lbic_control::presets::set_a()[..3]`), the pressure
    /// limits and a name for reports. Fails if a model has `b0 = 0`.
    pub fn new(
        models: &[TransferFunction],
        limits: &PressureLimits,
        label: &str,
    ) -> Result<Self, FeedforwardError> {
        if models.len() < NUM_LEARNED_DOFS {
            return Err(FeedforwardError::Failed(format!(
                "inverse model needs {NUM_LEARNED_DOFS} transfer functions, got {}",
                models.len()
            )));
        }
        let bu_cols: [Vec<f64>; NUM_LEARNED_DOFS] =
            std::array::from_fn(|d| input_toeplitz_column(&models[d], MAX_REF_SAMPLES));
        let delays = std::array::from_fn(|d| models[d].delay());
        for d in 0..NUM_LEARNED_DOFS {
            let g0 = bu_cols[d].get(delays[d]).copied().unwrap_or(0.0);
            if !(g0.is_finite() && g0 != 0.0) {
                return Err(FeedforwardError::Failed(format!(
                    "DoF{d}: first Markov parameter b0 = {g0} cannot be inverted"
                )));
            }
        }
        let (lo, hi) = limits.u_ranges();
        Ok(Self {
            bu_cols,
            delays,
            lo,
            hi,
            label: label.to_string(),
        })
    }
}

impl Feedforward for InverseModelFeedforward {
    fn feedforward(
        &mut self,
        q_rel_rad: &[[f64; 3]],
    ) -> Result<Vec<[f64; NUM_DOFS]>, FeedforwardError> {
        let q = q_rel_rad.len();
        if q > MAX_REF_SAMPLES {
            return Err(FeedforwardError::InvalidReference(format!(
                "{q} samples exceed MAX_REF_SAMPLES {MAX_REF_SAMPLES}"
            )));
        }
        if let Some((k, _)) = q_rel_rad
            .iter()
            .enumerate()
            .find(|(_, v)| v.iter().any(|x| !x.is_finite()))
        {
            return Err(FeedforwardError::InvalidReference(format!(
                "sample {k} is not finite"
            )));
        }
        let mut u = vec![[0.0; NUM_DOFS]; q];
        let mut y = vec![0.0; q];
        for d in 0..NUM_LEARNED_DOFS {
            for (yi, s) in y.iter_mut().zip(q_rel_rad) {
                *yi = s[d];
            }
            let ud = pinv_bu_apply(&self.bu_cols[d][..q], self.delays[d], &y);
            for (row, v) in u.iter_mut().zip(ud) {
                row[d] = if v.is_nan() {
                    0.0
                } else {
                    v.clamp(self.lo[d], self.hi[d])
                };
            }
        }
        Ok(u)
    }

    fn name(&self) -> String {
        self.label.clone()
    }
}

/// The feedforward component (no parameters: it wraps the implementation in its state).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FeedforwardComponent;

/// State of the feedforward component: the implementation and what it last computed.
pub struct FeedforwardState {
    /// The implementation (CNN, inverse model, zero, ...).
    pub ff: Box<dyn Feedforward + Send>,
    /// Reference version of the last computation (0: none).
    pub last_version: u64,
    /// Failed computations.
    pub failures: u64,
}

impl FeedforwardState {
    /// A state around `ff`.
    pub fn new(ff: Box<dyn Feedforward + Send>) -> Self {
        Self {
            ff,
            last_version: 0,
            failures: 0,
        }
    }
}

/// What one feedforward tick produced.
#[derive(Debug, Clone, PartialEq)]
pub enum FeedforwardOutput {
    /// Nothing new (no reference, or the reference is unchanged since the last computation).
    Unchanged,
    /// A new feedforward was written into the output message.
    Updated,
    /// The implementation failed; the previous feedforward stays.
    Failed(String),
}

impl FeedforwardComponent {
    /// One tick at `_t_ns`: if the reference changed since the last computation, computes
    /// the feedforward over the whole reference (lifted as in the module doc) into `out`.
    pub fn step(
        &self,
        st: &mut FeedforwardState,
        reference: &ReferenceMsg,
        _t_ns: TimeNs,
        out: &mut FeedforwardMsg,
    ) -> FeedforwardOutput {
        if reference.version == 0 || reference.version == st.last_version {
            return FeedforwardOutput::Unchanged;
        }
        let samples = reference.samples();
        if samples.len() < 2 {
            return FeedforwardOutput::Unchanged;
        }
        let lifted = &samples[1..];
        match st.ff.feedforward(lifted) {
            Ok(u) if u.len() == lifted.len() => {
                st.last_version = reference.version;
                out.ref_version = reference.version;
                out.t0_ns = reference.t0_ns;
                out.len = u.len() as u64;
                out.u[..u.len()].copy_from_slice(&u);
                for v in &mut out.u[u.len()..] {
                    *v = [0.0; NUM_DOFS];
                }
                FeedforwardOutput::Updated
            }
            Ok(u) => {
                st.failures += 1;
                st.last_version = reference.version;
                FeedforwardOutput::Failed(format!(
                    "{} returned {} samples for {}",
                    st.ff.name(),
                    u.len(),
                    lifted.len()
                ))
            }
            Err(e) => {
                st.failures += 1;
                st.last_version = reference.version;
                FeedforwardOutput::Failed(e.to_string())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use lbic_control::presets::set_a;

    #[test]
    fn inverse_model_reproduces_the_reference_on_the_nominal_model() {
        let models = set_a();
        let mut ff =
            InverseModelFeedforward::new(&models[..3], &PressureLimits::default(), "inv").unwrap();
        let q = 150;
        let y: Vec<[f64; 3]> = (0..q)
            .map(|i| {
                let s = (i as f64 / q as f64 * std::f64::consts::PI).sin().powi(2);
                [0.2 * s, 0.1 * s, -0.15 * s]
            })
            .collect();
        let u = ff.feedforward(&y).unwrap();
        for d in 0..3 {
            let ud: Vec<f64> = u.iter().map(|r| r[d]).collect();
            // y_sim[i+1] = response after step i (lifted index i).
            let mut ext = ud.clone();
            ext.push(0.0);
            let ysim = models[d].simulate(&ext);
            for i in 0..q {
                assert!((ysim[i + 1] - y[i][d]).abs() < 1e-9, "DoF{d} i={i}");
            }
        }
        assert!(u.iter().all(|r| r[3] == 0.0));
    }
}
