//! Lifted (trajectory-wide) form of one transfer function over a horizon of `q`
//! samples, the paper's Appendix B and eq. (6):
//!
//! ```text
//! y = A0 x0 + Bu u + Bd d,     y, u, d in R^q,  x0 in R^n
//! ```
//!
//! Index convention: lifted `y[i]` is the output at time `i+1` (the end of step
//! `i`), `u[j]` the input applied during step `j` (time `j`), `d[j]` the
//! disturbance entering the output recursion at time `j+1` (aligned with `y[j]`).
//! With the Markov parameters `g` of `b(z)/a(z)` (`g_0 = b0`) and `g^d` of `1/a(z)`
//! (`g^d_0 = 1`):
//!
//! ```text
//! Bu[i, j] = g_{i-j-nd}   (i - j >= nd, else 0)   lower-triangular Toeplitz, b0 on the nd-th subdiagonal
//! Bd[i, j] = g^d_{i-j}    (i >= j, else 0)         lower-triangular Toeplitz, 1 on the diagonal
//! ```
//!
//! The disturbance is not delayed: it acts on the output, so `Bd` is not `Bu`.
//! `x0 = [y_0, ..., y_{1-na}, u_{-1}, ..., u_{-nd-nb}]` is the recursion state
//! [`TfState`] at time 0; column `l` of `A0` is the free
//! response `y_1..y_q` from `x0 = e_l`. With deviations from rest `x0 = 0`.

use crate::error::ControlError;
use crate::linalg::{self, Matrix};
use crate::tf::{TfState, TransferFunction};

/// Longest lifted horizon, samples (15 s at 100 Hz; an interception reference is about
/// 2.6 s): one `q x q` matrix is then 18 MB, and the ILC holds a few per DoF.
pub const MAX_HORIZON: usize = 1500;

/// Checks `q <= MAX_HORIZON` before `q x q` matrices are allocated.
pub fn check_horizon(q: usize) -> Result<(), ControlError> {
    if q <= MAX_HORIZON {
        Ok(())
    } else {
        let bytes = (q as u128) * (q as u128) * 8;
        Err(ControlError::HorizonTooLong {
            q,
            max: MAX_HORIZON,
            max_s: MAX_HORIZON as f64 / crate::tf::SAMPLE_RATE_HZ,
            mb: u64::try_from(bytes / 1_000_000).unwrap_or(u64::MAX),
        })
    }
}

/// The lifted matrices of one DoF over a horizon `q`.
#[derive(Debug, Clone)]
pub struct LiftedModel {
    /// Horizon `q`, samples.
    pub q: usize,
    /// Free response `q x n` (`n` = [`TransferFunction::state_dim`]).
    pub a0: Matrix,
    /// Input matrix `q x q` (rad per pressure unit).
    pub bu: Matrix,
    /// Disturbance matrix `q x q` (dimensionless).
    pub bd: Matrix,
    /// First column of `Bu`: `nd` zeros, then `g_0..g_{q-1-nd}`. `Bu` is the
    /// lower-triangular Toeplitz matrix of this column.
    pub bu_col: Vec<f64>,
    /// First column of `Bd`: `g^d_0..g^d_{q-1}`.
    pub bd_col: Vec<f64>,
}

impl LiftedModel {
    /// Builds the lifted matrices of `tf` for the horizon `1 <= q <= MAX_HORIZON`.
    pub fn new(tf: &TransferFunction, q: usize) -> Result<Self, ControlError> {
        if q == 0 {
            return Err(ControlError::InvalidParameter {
                field: "q".into(),
                value: 0.0,
                reason: "lifted horizon must be at least 1 sample",
            });
        }
        check_horizon(q)?;
        let bu_col = input_toeplitz_column(tf, q);
        let bd_col = tf.disturbance_markov_parameters(q);
        let n = tf.state_dim();
        let mut a0 = linalg::zeros(q, n);
        let mut x = vec![0.0; n];
        for l in 0..n {
            x.iter_mut().for_each(|v| *v = 0.0);
            x[l] = 1.0;
            let mut state = TfState::from_vector(tf, &x)?;
            for i in 0..q {
                a0[(i, l)] = tf.step(&mut state, 0.0, 0.0);
            }
        }
        Ok(Self {
            q,
            a0,
            bu: linalg::lower_toeplitz(&bu_col),
            bd: linalg::lower_toeplitz(&bd_col),
            bu_col,
            bd_col,
        })
    }

    /// `y = A0 x0 + Bu u + Bd d` (each of length `q`, `x0` of length `n`).
    pub fn predict(&self, x0: &[f64], u: &[f64], d: &[f64]) -> Result<Vec<f64>, ControlError> {
        let mut y = linalg::mat_vec(&self.a0, x0)?;
        for (m, v) in [(&self.bu, u), (&self.bd, d)] {
            for (yi, zi) in y.iter_mut().zip(linalg::mat_vec(m, v)?) {
                *yi += zi;
            }
        }
        Ok(y)
    }
}

/// First column of `Bu` for horizon `q`: `[0; nd]` followed by the Markov
/// parameters `g_0..g_{q-1-nd}` of `b(z)/a(z)`.
pub fn input_toeplitz_column(tf: &TransferFunction, q: usize) -> Vec<f64> {
    let nd = tf.delay().min(q);
    let mut col = vec![0.0; nd];
    col.extend(tf.markov_parameters(q - nd));
    col
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::presets::{set_a, set_b};
    use rand::{RngExt, SeedableRng, rngs::StdRng};

    fn random_seq(rng: &mut StdRng, n: usize, scale: f64) -> Vec<f64> {
        (0..n)
            .map(|_| scale * (rng.random::<f64>() - 0.5))
            .collect()
    }

    #[test]
    fn lifted_matches_direct_simulation_for_sets_a_and_b() {
        let q = 120;
        let mut rng = StdRng::seed_from_u64(11);
        for tf in set_a().iter().chain(set_b().iter()) {
            let lm = LiftedModel::new(tf, q).unwrap();
            let u = random_seq(&mut rng, q, 4000.0);
            let d = random_seq(&mut rng, q, 0.01);
            let zeros = vec![0.0; q];
            let x0 = vec![0.0; tf.state_dim()];
            // Bu u == simulate(u) shifted by one sample (lifted y[i] = y_{i+1}).
            let mut u_ext = u.clone();
            u_ext.push(0.0);
            let y_sim = tf.simulate(&u_ext);
            let y_bu = lm.predict(&x0, &u, &zeros).unwrap();
            let scale = y_sim.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for i in 0..q {
                assert!((y_bu[i] - y_sim[i + 1]).abs() <= 1e-12 * scale.max(1e-30));
            }
            // Bd d == recursion with d injected (lifted d[j] enters at time j+1).
            let mut d_ext = vec![0.0];
            d_ext.extend_from_slice(&d);
            let y_rec = tf.simulate_with_disturbance(&u_ext, &d_ext).unwrap();
            let y_full = lm.predict(&x0, &u, &d).unwrap();
            for i in 0..q {
                assert!((y_full[i] - y_rec[i + 1]).abs() < 1e-11);
            }
            // Bd is not Bu, and the diagonals are b0 (shifted by nd) and 1.
            assert_eq!(lm.bd[(5, 5)], 1.0);
            assert_eq!(lm.bu[(5 + tf.delay(), 5)], tf.num()[0]);
            if tf.delay() > 0 {
                assert_eq!(lm.bu[(5, 5)], 0.0);
            }
        }
    }

    #[test]
    fn a0_is_the_free_response_of_the_recursion() {
        let mut rng = StdRng::seed_from_u64(5);
        let q = 60;
        for tf in set_b().iter() {
            let lm = LiftedModel::new(tf, q).unwrap();
            let x0 = random_seq(&mut rng, tf.state_dim(), 1.0);
            let u = random_seq(&mut rng, q, 1000.0);
            let d = random_seq(&mut rng, q, 0.01);
            let y = lm.predict(&x0, &u, &d).unwrap();
            let mut state = TfState::from_vector(tf, &x0).unwrap();
            for i in 0..q {
                let yi = tf.step(&mut state, u[i], d[i]);
                assert!((yi - y[i]).abs() < 1e-9 * (1.0 + yi.abs()), "i={i}");
            }
        }
    }

    #[test]
    fn bu_conditioning_matches_facts() {
        // FACTS.md: Bu (q = 260) condition numbers about 230, 2.2e3, 142 for DoF0-2.
        let a = set_a();
        for (i, expect) in [230.0, 2.2e3, 142.0].iter().enumerate() {
            let lm = LiftedModel::new(&a[i], 260).unwrap();
            let c = linalg::condition_number(&lm.bu).unwrap();
            assert!((c / expect - 1.0).abs() < 0.05, "DoF{i}: cond {c}");
        }
    }
}
