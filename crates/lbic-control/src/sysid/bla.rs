//! Best linear approximation (BLA) of a periodically excited plant with the
//! robust method of Pintelon and Schoukens (System Identification, a Frequency
//! Domain Approach, 2nd ed., sec. 4.3).
//!
//! With `M` realisations (random-phase multisines) of `P` steady-state periods
//! each, and the DFTs `U^{[m,p]}(k)`, `Y^{[m,p]}(k)` of period `p` at bin `k`:
//!
//! ```text
//! U^[m] = 1/P sum_p U^[m,p],    Y^[m] = 1/P sum_p Y^[m,p]
//! var_Y^[m] = 1/(P (P-1)) sum_p |Y^[m,p] - Y^[m]|^2           (noise variance of the period mean)
//! G^[m] = Y^[m] / U^[m]
//! G_BLA = 1/M sum_m G^[m]
//! noise_var = 1/M^2 sum_m var_Y^[m] / |U^[m]|^2                (noise variance of G_BLA)
//! total_var = 1/(M (M-1)) sum_m |G^[m] - G_BLA|^2              (noise + nonlinear variance of G_BLA)
//! nonlinear_var = M (total_var - noise_var), clamped at 0      (variance of the stochastic
//!                                                               nonlinear distortion of one realisation)
//! ```
//!
//! The input is the commanded one and known exactly, so its variance is zero.

use super::SysidError;
use super::multisine::{dft_bins, twiddle_table};
use crate::complex::C64;

/// One realisation's steady-state record: `P` whole periods of input and output.
#[derive(Debug, Clone, PartialEq)]
pub struct ExperimentRecord {
    /// Input `u_0..u_{PN-1}` (pressure units).
    pub u: Vec<f64>,
    /// Output deviation from rest `y_0..y_{PN-1}` (rad); `y_n` is measured before `u_n` is applied.
    pub y: Vec<f64>,
}

/// The BLA and its variances at one frequency bin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlaPoint {
    /// DFT bin index `k`.
    pub bin: usize,
    /// Frequency `k * 100 / N`, Hz.
    pub f_hz: f64,
    /// `G_BLA(k)`, rad per pressure unit.
    pub g: C64,
    /// Noise variance of `G_BLA` (period-to-period), (rad / pressure unit)^2.
    pub noise_var: f64,
    /// Total variance of `G_BLA` (realisation-to-realisation), (rad / pressure unit)^2.
    pub total_var: f64,
    /// Variance of the stochastic nonlinear distortion of one realisation, `M (total - noise)`, >= 0.
    pub nonlinear_var: f64,
}

/// Estimates the BLA on `bins` from `records` (each `periods * period_samples`
/// long, `M = records.len() >= 2`, `periods >= 2`), sample rate `fs_hz`.
pub fn estimate_bla(
    records: &[ExperimentRecord],
    period_samples: usize,
    bins: &[usize],
    fs_hz: f64,
) -> Result<Vec<BlaPoint>, SysidError> {
    let m = records.len();
    if m < 2 {
        return Err(SysidError::InvalidConfig {
            field: "signals".into(),
            value: m.to_string(),
            reason: "the BLA variances need at least 2 realisations",
        });
    }
    let n = period_samples;
    let len = records[0].u.len();
    if n == 0 || !len.is_multiple_of(n) || len / n < 2 {
        return Err(SysidError::InvalidConfig {
            field: "periods".into(),
            value: format!("{len} samples of period {n}"),
            reason: "records must hold at least 2 whole periods",
        });
    }
    let p = len / n;
    let tw = twiddle_table(n);
    let nb = bins.len();
    let mut g_r: Vec<Vec<C64>> = Vec::with_capacity(m);
    let mut var_g_r: Vec<Vec<f64>> = Vec::with_capacity(m);
    for (r, rec) in records.iter().enumerate() {
        if rec.u.len() != len || rec.y.len() != len {
            return Err(SysidError::InvalidConfig {
                field: format!("records[{r}]"),
                value: format!("u {} / y {} samples", rec.u.len(), rec.y.len()),
                reason: "every record must have the same length for u and y",
            });
        }
        let mut u_mean = vec![C64::ZERO; nb];
        let mut y_per: Vec<Vec<C64>> = Vec::with_capacity(p);
        for per in 0..p {
            let range = per * n..(per + 1) * n;
            let uk = dft_bins(&rec.u[range.clone()], bins, &tw);
            let yk = dft_bins(&rec.y[range], bins, &tw);
            for (acc, v) in u_mean.iter_mut().zip(uk) {
                *acc += v.scale(1.0 / p as f64);
            }
            y_per.push(yk);
        }
        let mut g = Vec::with_capacity(nb);
        let mut var_g = Vec::with_capacity(nb);
        for b in 0..nb {
            let y_mean = y_per
                .iter()
                .fold(C64::ZERO, |acc, yk| acc + yk[b])
                .scale(1.0 / p as f64);
            let var_y = y_per
                .iter()
                .map(|yk| (yk[b] - y_mean).norm_sqr())
                .sum::<f64>()
                / (p * (p - 1)) as f64;
            let u2 = u_mean[b].norm_sqr();
            if u2 <= 0.0 || !u2.is_finite() {
                return Err(SysidError::NotExcited {
                    bin: bins[b],
                    realisation: r,
                });
            }
            g.push(y_mean / u_mean[b]);
            var_g.push(var_y / u2);
        }
        g_r.push(g);
        var_g_r.push(var_g);
    }
    let mf = m as f64;
    let out = (0..nb)
        .map(|b| {
            let g_bla = g_r
                .iter()
                .fold(C64::ZERO, |acc, g| acc + g[b])
                .scale(1.0 / mf);
            let noise_var = var_g_r.iter().map(|v| v[b]).sum::<f64>() / (mf * mf);
            let total_var =
                g_r.iter().map(|g| (g[b] - g_bla).norm_sqr()).sum::<f64>() / (mf * (mf - 1.0));
            BlaPoint {
                bin: bins[b],
                f_hz: bins[b] as f64 * fs_hz / n as f64,
                g: g_bla,
                noise_var,
                total_var,
                nonlinear_var: (mf * (total_var - noise_var)).max(0.0),
            }
        })
        .collect();
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sysid::multisine::multisine;
    use rand::SeedableRng;
    use rand::rngs::StdRng;
    use rand_distr::{Distribution, StandardNormal};

    /// Records of a static plant `y = g u + c u^3 + noise` (steady state from the start).
    fn records(c: f64, sigma: f64, m: usize, p: usize, seed: u64) -> Vec<ExperimentRecord> {
        let mut rng = StdRng::seed_from_u64(seed);
        (0..m)
            .map(|_| {
                let s = multisine(200, 1, 20, 1.0, &mut rng);
                let u: Vec<f64> = (0..p * 200).map(|t| s[t % 200]).collect();
                let y = u
                    .iter()
                    .map(|&v| {
                        let n: f64 = StandardNormal.sample(&mut rng);
                        0.5 * v + c * v * v * v + sigma * n
                    })
                    .collect();
                ExperimentRecord { u, y }
            })
            .collect()
    }

    #[test]
    fn variances_separate_noise_from_nonlinearity() {
        let bins: Vec<usize> = (1..=20).collect();
        // Linear + noise: BLA = 0.5, total variance ~ noise variance, no nonlinearity.
        let lin = estimate_bla(&records(0.0, 0.01, 20, 8, 3), 200, &bins, 100.0).unwrap();
        let ratio: f64 = lin.iter().map(|b| b.total_var / b.noise_var).sum::<f64>() / 20.0;
        assert!((0.6..1.6).contains(&ratio), "total/noise {ratio}");
        for b in &lin {
            assert!((b.g - C64::new(0.5, 0.0)).abs() < 10.0 * b.total_var.sqrt());
        }
        // Noiseless cubic: zero noise variance, a clear nonlinear variance, BLA gain
        // above 0.5 (the cubic adds 3 c E[u^2] to the linear gain).
        let nl = estimate_bla(&records(0.5, 0.0, 20, 4, 4), 200, &bins, 100.0).unwrap();
        for b in &nl {
            assert!(b.noise_var < 1e-25);
            assert!(b.nonlinear_var > 1e-8 && (b.nonlinear_var - 20.0 * b.total_var).abs() < 1e-20);
            assert!(b.g.re > 0.5);
        }
        assert!((nl[0].f_hz - 0.5).abs() < 1e-12);
        assert!(estimate_bla(&records(0.0, 0.0, 1, 4, 1), 200, &bins, 100.0).is_err());
    }
}
