//! The Kalman filter across ILC iterations on the repeatable disturbance `d` of one DoF
//! (paper Sect. 3.2.1):
//!
//! ```text
//! process:      d^{k+1} = d^k + n_d,           n_d ~ N(0, Q),  Q  = sigma_d^2 I
//! measurement:  z^k = y^k - A0 x0 - Bu u^k = Bd d^k + n,   n ~ N(0, R),
//!               R = sigma_y^2 I + sigma_w^2 Bd Bd^T,       d^0 ~ N(0, P0), P0 = sigma^2 I
//! ```
//!
//! One update (iteration `k`, prior `d_hat`, `P`; all `q`-vectors in rad, `P` in rad^2):
//!
//! ```text
//! M = Bd P,  S = M Bd^T + R  (Cholesky),  K^T = S^{-1} M       (no explicit inverse)
//! d_hat <- d_hat + M^T S^{-1} (z - Bd d_hat)
//! P <- (I - K Bd) P (I - K Bd)^T + K R K^T                     (Joseph form, symmetrised)
//! P <- P + Q                                                   (prior of iteration k+1)
//! ```
//!
//! Cost: about eight `q x q` products per update (q = 267: tens of ms per DoF).

use crate::error::ControlError;
use crate::linalg::{self, Matrix};

/// Parameters of the filter of one DoF (immutable): the lifted `Bd` and the variances.
#[derive(Debug, Clone)]
pub struct DisturbanceFilter {
    /// Lifted disturbance matrix `Bd` (`q x q`, lower-triangular Toeplitz of `1/a(z)`).
    pub bd: Matrix,
    /// First column of `Bd`.
    pub bd_col: Vec<f64>,
    /// Measurement covariance `R = sigma_y^2 I + sigma_w^2 Bd Bd^T`, rad^2.
    pub r: Matrix,
    /// Random-walk variance `sigma_d^2` per iteration, rad^2.
    pub sigma_d2: f64,
    /// Prior variance `sigma^2`, rad^2.
    pub sigma_02: f64,
}

impl DisturbanceFilter {
    /// Builds the filter from the first column of `Bd` and the variances (rad^2).
    pub fn new(
        bd_col: &[f64],
        sigma_d2: f64,
        sigma_y2: f64,
        sigma_w2: f64,
        sigma_02: f64,
    ) -> Result<Self, ControlError> {
        crate::lifted::check_horizon(bd_col.len())?;
        let bd = linalg::lower_toeplitz(bd_col);
        let mut r = linalg::mat_mul_t(&bd, &bd)?;
        let q = bd_col.len();
        for j in 0..q {
            for i in 0..q {
                r[(i, j)] *= sigma_w2;
            }
            r[(j, j)] += sigma_y2;
        }
        linalg::symmetrize(&mut r);
        Ok(Self {
            bd,
            bd_col: bd_col.to_vec(),
            r,
            sigma_d2,
            sigma_02,
        })
    }

    /// Horizon `q`.
    pub fn horizon(&self) -> usize {
        self.bd_col.len()
    }

    /// The prior of iteration 0: `d_hat = 0`, `P = sigma^2 I`.
    pub fn initial_state(&self) -> KalmanState {
        let q = self.horizon();
        let mut p = linalg::identity(q);
        for i in 0..q {
            p[(i, i)] = self.sigma_02;
        }
        KalmanState {
            d_hat: vec![0.0; q],
            p,
        }
    }
}

/// State of the filter of one DoF: the prior mean and covariance of `d` for the next
/// iteration (rad, rad^2).
#[derive(Debug, Clone, PartialEq)]
pub struct KalmanState {
    /// Mean estimate `d_hat` (length `q`), rad.
    pub d_hat: Vec<f64>,
    /// Covariance `P` (`q x q`, symmetric positive definite), rad^2.
    pub p: Matrix,
}

/// `T x` for the lower-triangular Toeplitz matrix `T` with first column `col` (O(q^2)).
pub fn lower_toeplitz_mul(col: &[f64], x: &[f64]) -> Vec<f64> {
    let n = col.len().min(x.len());
    (0..n)
        .map(|i| (0..=i).map(|j| col[i - j] * x[j]).sum())
        .collect()
}

/// One measurement update and time update (module doc) with the measurement
/// `z = y - Bu u` (rad, length `q`). Fails if `S` is not positive definite (it always
/// is for valid variances) or on a length mismatch.
pub fn kalman_update(
    filter: &DisturbanceFilter,
    state: &mut KalmanState,
    z: &[f64],
) -> Result<(), ControlError> {
    let q = filter.horizon();
    if z.len() != q || state.d_hat.len() != q || state.p.nrows() != q {
        return Err(ControlError::LengthMismatch {
            what: "Kalman measurement z / state",
            got: z.len(),
            expected: q,
        });
    }
    let bd = &filter.bd;
    let pred = lower_toeplitz_mul(&filter.bd_col, &state.d_hat);
    let innovation: Vec<f64> = z.iter().zip(&pred).map(|(a, b)| a - b).collect();
    let m = linalg::mat_mul(bd, &state.p)?; // Bd P
    let mut s = linalg::mat_mul_t(&m, bd)?; // Bd P Bd^T
    for j in 0..q {
        for i in 0..q {
            s[(i, j)] += filter.r[(i, j)];
        }
    }
    linalg::symmetrize(&mut s);
    let chol = linalg::cholesky(&s)?;
    let w = chol.solve_vec(&innovation)?;
    let step = linalg::mat_t_vec(&m, &w)?; // M^T S^{-1} nu = K nu
    for (d, s) in state.d_hat.iter_mut().zip(step) {
        *d += s;
    }
    let k = linalg::transpose(&chol.solve_mat(&m)?); // K = (S^{-1} M)^T
    let mut a = linalg::mat_mul(&k, bd)?; // K Bd
    for j in 0..q {
        for i in 0..q {
            a[(i, j)] = -a[(i, j)];
        }
        a[(j, j)] += 1.0;
    }
    let ap = linalg::mat_mul(&a, &state.p)?;
    let mut p = linalg::mat_mul_t(&ap, &a)?;
    let kr = linalg::mat_mul(&k, &filter.r)?;
    let krk = linalg::mat_mul_t(&kr, &k)?;
    for j in 0..q {
        for i in 0..q {
            p[(i, j)] += krk[(i, j)];
        }
        p[(j, j)] += filter.sigma_d2;
    }
    linalg::symmetrize(&mut p);
    state.p = p;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng, rngs::StdRng};

    /// Batch least squares over the whole random walk d_0..d_{K-1}: minimise
    /// |d_0|^2/s0 + sum |d_k - d_{k-1}|^2/sd + sum (z_k - Bd d_k)^T R^{-1} (z_k - Bd d_k),
    /// whitened with Cholesky factors. Returns the estimate of d_{K-1} and its covariance.
    fn batch(f: &DisturbanceFilter, zs: &[Vec<f64>]) -> (Vec<f64>, Matrix) {
        let q = f.horizon();
        let kk = zs.len();
        let n = q * kk;
        let rows = q * (2 * kk);
        let l_r = linalg::cholesky(&f.r).unwrap().factor();
        // Whitening W_R = L^{-1}: rows of L^{-1} Bd and L^{-1} z by forward substitution.
        let fwd = |b: &[f64]| -> Vec<f64> {
            let mut x = vec![0.0; q];
            for i in 0..q {
                let s: f64 = (0..i).map(|j| l_r[(i, j)] * x[j]).sum();
                x[i] = (b[i] - s) / l_r[(i, i)];
            }
            x
        };
        let wbd: Vec<Vec<f64>> = (0..q)
            .map(|c| fwd(&(0..q).map(|i| f.bd[(i, c)]).collect::<Vec<_>>()))
            .collect(); // columns of L^{-1} Bd
        let mut a = linalg::zeros(rows, n);
        let mut b = vec![0.0; rows];
        let mut row = 0;
        for k in 0..kk {
            // Prior / random-walk block.
            let sd = if k == 0 { f.sigma_02 } else { f.sigma_d2 };
            for i in 0..q {
                a[(row + i, k * q + i)] = 1.0 / sd.sqrt();
                if k > 0 {
                    a[(row + i, (k - 1) * q + i)] = -1.0 / sd.sqrt();
                }
            }
            row += q;
            let wz = fwd(&zs[k]);
            for i in 0..q {
                for c in 0..q {
                    a[(row + i, k * q + c)] = wbd[c][i];
                }
                b[row + i] = wz[i];
            }
            row += q;
        }
        let x = linalg::lstsq(&a, &b).unwrap();
        let info = linalg::mat_t_mul(&a, &a).unwrap();
        let chol = linalg::cholesky(&info).unwrap();
        let cov = chol.solve_mat(&linalg::identity(n)).unwrap();
        let last = (kk - 1) * q;
        let mean = x[last..].to_vec();
        let c = linalg::from_fn(q, q, |i, j| cov[(last + i, last + j)]);
        (mean, c)
    }

    #[test]
    fn kalman_matches_batch_least_squares() {
        let mut rng = StdRng::seed_from_u64(3);
        let q = 6;
        let bd_col: Vec<f64> = (0..q)
            .map(|i| 0.8f64.powi(i as i32) + 0.1 * i as f64)
            .collect();
        let f = DisturbanceFilter::new(&bd_col, 0.3, 0.5, 0.2, 2.0).unwrap();
        let zs: Vec<Vec<f64>> = (0..4)
            .map(|_| (0..q).map(|_| rng.random::<f64>() - 0.5).collect())
            .collect();
        let mut st = f.initial_state();
        for (k, z) in zs.iter().enumerate() {
            // Compare the posterior after measurement k (before its time update).
            kalman_update(&f, &mut st, z).unwrap();
            let (mean, cov) = batch(&f, &zs[..=k]);
            for i in 0..q {
                assert!((st.d_hat[i] - mean[i]).abs() < 1e-10, "k={k} i={i}");
                for j in 0..q {
                    let post = st.p[(i, j)] - if i == j { f.sigma_d2 } else { 0.0 };
                    assert!((post - cov[(i, j)]).abs() < 1e-10, "cov k={k} ({i},{j})");
                }
            }
        }
    }

    #[test]
    fn covariance_stays_symmetric_positive_definite_with_table_1_values() {
        // DoF0 of set A at q = 120, Table 1 variances, many iterations.
        let tf = &crate::presets::set_a()[0];
        let q = 120;
        let f =
            DisturbanceFilter::new(&tf.disturbance_markov_parameters(q), 1e-9, 1e-3, 1e-9, 1e-7)
                .unwrap();
        let mut st = f.initial_state();
        let mut rng = StdRng::seed_from_u64(9);
        for _ in 0..40 {
            let z: Vec<f64> = (0..q).map(|_| 0.01 * (rng.random::<f64>() - 0.5)).collect();
            kalman_update(&f, &mut st, &z).unwrap();
            for i in 0..q {
                for j in 0..q {
                    assert_eq!(st.p[(i, j)], st.p[(j, i)]);
                }
            }
            let ev = linalg::symmetric_eigenvalues(&st.p).unwrap();
            assert!(ev[0] > 0.0, "min eigenvalue {}", ev[0]);
            assert!(linalg::cholesky(&st.p).is_ok());
            assert!(st.d_hat.iter().all(|v| v.is_finite()));
        }
    }

    #[test]
    fn toeplitz_product() {
        let y = lower_toeplitz_mul(&[1.0, 2.0, 3.0], &[1.0, 1.0, 1.0]);
        assert_eq!(y, vec![1.0, 3.0, 6.0]);
    }
}
