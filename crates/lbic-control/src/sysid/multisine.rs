//! Random-phase multisine excitation.
//!
//! One period of `N` samples (100 Hz):
//!
//! ```text
//! s_n = c * sum_{k = k_min}^{k_max} cos(2 pi k n / N + phi_k),   phi_k ~ U[0, 2 pi)
//! ```
//!
//! flat amplitude spectrum on the bins `f_k = k * 100 / N` Hz (0.1 Hz for
//! `N = 1000`), and `c` chosen so that `max_n |s_n| = peak` (pressure units).

use crate::complex::C64;
use rand::Rng;
use rand::RngExt;

/// One period (`period_samples` samples) of a random-phase multisine on the
/// bins `k_min..=k_max`, scaled to the peak amplitude `peak_u` (pressure units).
/// Phases are drawn from `rng`. Returns zeros if the bin range is empty.
pub fn multisine<R: Rng + ?Sized>(
    period_samples: usize,
    k_min: usize,
    k_max: usize,
    peak_u: f64,
    rng: &mut R,
) -> Vec<f64> {
    let n = period_samples;
    let phases: Vec<f64> = (k_min..=k_max)
        .map(|_| 2.0 * std::f64::consts::PI * rng.random::<f64>())
        .collect();
    let mut s = vec![0.0; n];
    for (i, k) in (k_min..=k_max).enumerate() {
        for (t, st) in s.iter_mut().enumerate() {
            let arg = 2.0 * std::f64::consts::PI * ((k * t) % n) as f64 / n as f64 + phases[i];
            *st += arg.cos();
        }
    }
    let peak = s.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if peak > 0.0 {
        let c = peak_u / peak;
        s.iter_mut().for_each(|v| *v *= c);
    }
    s
}

/// DFT of one period `x_0..x_{N-1}` at the bins `bins`:
/// `X(k) = sum_n x_n e^{-j 2 pi k n / N}` with `N = x.len()`; `twiddle[m] = e^{-j 2 pi m / N}`.
pub fn dft_bins(x: &[f64], bins: &[usize], twiddle: &[C64]) -> Vec<C64> {
    let n = x.len();
    bins.iter()
        .map(|&k| {
            let mut acc = C64::ZERO;
            let mut idx = 0usize;
            for &xt in x {
                acc += twiddle[idx].scale(xt);
                idx += k;
                if idx >= n {
                    idx %= n;
                }
            }
            acc
        })
        .collect()
}

/// The table `e^{-j 2 pi m / N}`, `m = 0..N`.
pub fn twiddle_table(n: usize) -> Vec<C64> {
    (0..n)
        .map(|m| C64::cis(-2.0 * std::f64::consts::PI * m as f64 / n as f64))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand::rngs::StdRng;

    #[test]
    fn flat_spectrum_on_the_bins_only() {
        let mut rng = StdRng::seed_from_u64(1);
        let n = 1000;
        let s = multisine(n, 1, 40, 2500.0, &mut rng);
        let peak = s.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!((peak - 2500.0).abs() < 1e-9);
        let tw = twiddle_table(n);
        let bins: Vec<usize> = (0..60).collect();
        let x = dft_bins(&s, &bins, &tw);
        let a1 = x[1].abs();
        for (k, xk) in x.iter().enumerate() {
            if (1..=40).contains(&k) {
                assert!((xk.abs() / a1 - 1.0).abs() < 1e-9, "bin {k}");
            } else {
                assert!(xk.abs() < 1e-9 * a1, "bin {k} not empty");
            }
        }
        // Seeded: same seed, same signal.
        let again = multisine(n, 1, 40, 2500.0, &mut StdRng::seed_from_u64(1));
        assert_eq!(s, again);
    }
}
