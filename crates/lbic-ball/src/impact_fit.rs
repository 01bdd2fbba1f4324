//! Least-squares fit of the linear table impact `v+ = Gamma v-` (the paper's
//! Sect. 3.4) from trajectories that contain a bounce.
//!
//! With the bounces i = 1..N stacked as rows, `A = [v-_i^T]` (N x 3) and
//! `B = [v+_i^T]` (N x 3), the fit solves
//! `min_Gamma sum_i |v+_i - Gamma v-_i|^2 + lambda |Gamma - Gamma0|_F^2`, i.e.
//! `(A^T A + lambda I) Gamma^T = A^T B + lambda Gamma0^T`, with `lambda = 0`
//! (plain least squares) or `lambda = weight * trace(A^T A) / 3` towards a
//! physical prior `Gamma0 = diag(e_t, e_t, -e_n)` (regularisation; FACTS warns that
//! the balls of one launcher setting arrive with nearly collinear velocities).
//! The report gives `cond(A)` = ratio of the singular values of A (the
//! sensitivity of the plain fit), the per-bounce residuals and their RMS per axis.

use nalgebra::{DMatrix, Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::data::Trajectory;
use crate::params::mat_to_rows;
use crate::segment::{Bounce, SegmentParams, find_bounce};

/// Regularisation towards a prior Gamma.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Regularisation {
    /// Relative weight (lambda = weight * trace(A^T A) / 3); 0.01 is mild.
    pub weight: f64,
    /// Prior Gamma0, row-major.
    pub prior: [[f64; 3]; 3],
}

impl Default for Regularisation {
    /// Mild pull towards `diag(0.7, 0.7, -0.9)` (tangential / normal restitution).
    fn default() -> Self {
        Self {
            weight: 0.01,
            prior: [[0.7, 0.0, 0.0], [0.0, 0.7, 0.0], [0.0, 0.0, -0.9]],
        }
    }
}

/// Options of [`fit_impact`].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FitOptions {
    /// Segmentation and arc-fit settings.
    pub segment: SegmentParams,
    /// Optional regularisation (None = plain least squares).
    pub regularisation: Option<Regularisation>,
    /// Bounces whose arcs miss each other by more than this are skipped, m (0.02).
    pub max_mismatch_m: Option<f64>,
}

/// One bounce used in the fit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BounceRecord {
    /// Index of the trajectory in the input.
    pub trajectory: usize,
    /// Impact time, s (trajectory clock, relative).
    pub t_s: f64,
    /// Impact position (ball centre), m.
    pub p_m: [f64; 3],
    /// v-, m/s.
    pub v_minus: [f64; 3],
    /// v+, m/s.
    pub v_plus: [f64; 3],
    /// `|v+ - Gamma v-|`, m/s.
    pub residual_mps: f64,
}

/// Result of [`fit_impact`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    /// Fitted Gamma, row-major.
    pub gamma: [[f64; 3]; 3],
    /// Bounces used.
    pub used: usize,
    /// Trajectories skipped, with the reason.
    pub skipped: Vec<(usize, String)>,
    /// RMS residual per axis, m/s.
    pub residual_rms_mps: [f64; 3],
    /// RMS of `|v+ - Gamma v-|`, m/s.
    pub residual_rms_norm_mps: f64,
    /// Singular values of A (m/s), descending.
    pub singular_values: [f64; 3],
    /// cond(A) = s_max / s_min (infinite if rank-deficient).
    pub condition_number: f64,
    /// Lambda used (0 = plain least squares), (m/s)^2.
    pub lambda: f64,
    /// Median bounce-plane height (ball centre), m: the table top + radius of the frame.
    pub bounce_plane_z_m: f64,
    /// Every bounce used.
    pub bounces: Vec<BounceRecord>,
}

/// Why the fit failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    /// Fewer than three bounces were usable.
    #[error("only {used} usable bounces ({skipped} trajectories skipped); need at least 3")]
    TooFewBounces {
        /// Usable bounces.
        used: usize,
        /// Skipped trajectories.
        skipped: usize,
    },
    /// The normal equations are singular.
    #[error("normal equations singular (condition number {cond})")]
    Singular {
        /// cond(A).
        cond: f64,
    },
}

/// Solves the (regularised) least-squares problem for given velocity pairs.
pub fn solve_gamma(
    pairs: &[(Vector3<f64>, Vector3<f64>)],
    reg: Option<&Regularisation>,
) -> Result<(Matrix3<f64>, [f64; 3], f64, f64), FitError> {
    let n = pairs.len();
    let mut a = DMatrix::<f64>::zeros(n, 3);
    let mut ata = Matrix3::zeros();
    let mut atb = Matrix3::zeros();
    for (i, (vm, vp)) in pairs.iter().enumerate() {
        for c in 0..3 {
            a[(i, c)] = vm[c];
        }
        ata += vm * vm.transpose();
        atb += vm * vp.transpose();
    }
    let sv = a.singular_values();
    let mut s: Vec<f64> = sv.iter().copied().collect();
    s.sort_by(|x, y| y.total_cmp(x));
    s.resize(3, 0.0);
    let cond = if s[2] > 0.0 {
        s[0] / s[2]
    } else {
        f64::INFINITY
    };
    let (lambda, prior_t) = match reg {
        Some(r) => (
            r.weight * ata.trace() / 3.0,
            crate::params::rows_to_mat(&r.prior).transpose(),
        ),
        None => (0.0, Matrix3::zeros()),
    };
    let lhs = ata + Matrix3::identity() * lambda;
    let rhs = atb + prior_t * lambda;
    let gt = lhs
        .cholesky()
        .map(|c| c.solve(&rhs))
        .ok_or(FitError::Singular { cond })?;
    Ok((gt.transpose(), [s[0], s[1], s[2]], cond, lambda))
}

/// Fits Gamma from every trajectory's first bounce. Trajectories without a
/// usable bounce are skipped (reported with the reason).
pub fn fit_impact(trajectories: &[Trajectory], opts: &FitOptions) -> Result<FitReport, FitError> {
    let mut bounces: Vec<(usize, Bounce)> = Vec::new();
    let mut skipped = Vec::new();
    for (i, tr) in trajectories.iter().enumerate() {
        match find_bounce(&tr.t_s, &tr.p_m, &opts.segment) {
            Some(b) if opts.max_mismatch_m.unwrap_or(0.02) >= b.mismatch_m => bounces.push((i, b)),
            Some(b) => skipped.push((
                i,
                format!(
                    "arcs miss each other by {:.3} m at the bounce",
                    b.mismatch_m
                ),
            )),
            None => skipped.push((i, "no bounce with enough samples on both sides".to_string())),
        }
    }
    fit_bounces(&bounces, skipped, opts.regularisation.as_ref())
}

/// Fits Gamma from already segmented bounces `(trajectory index, bounce)`.
pub fn fit_bounces(
    bounces: &[(usize, Bounce)],
    skipped: Vec<(usize, String)>,
    reg: Option<&Regularisation>,
) -> Result<FitReport, FitError> {
    if bounces.len() < 3 {
        return Err(FitError::TooFewBounces {
            used: bounces.len(),
            skipped: skipped.len(),
        });
    }
    let pairs: Vec<_> = bounces.iter().map(|(_, b)| (b.v_minus, b.v_plus)).collect();
    let (g, s, cond, lambda) = solve_gamma(&pairs, reg)?;
    let mut sq = [0.0; 3];
    let mut sqn = 0.0;
    let mut records = Vec::with_capacity(bounces.len());
    for (i, b) in bounces {
        let r = b.v_plus - g * b.v_minus;
        for c in 0..3 {
            sq[c] += r[c] * r[c];
        }
        sqn += r.norm_squared();
        records.push(BounceRecord {
            trajectory: *i,
            t_s: b.t_s,
            p_m: [b.p_m.x, b.p_m.y, b.p_m.z],
            v_minus: [b.v_minus.x, b.v_minus.y, b.v_minus.z],
            v_plus: [b.v_plus.x, b.v_plus.y, b.v_plus.z],
            residual_mps: r.norm(),
        });
    }
    let n = bounces.len() as f64;
    let mut zs: Vec<f64> = bounces.iter().map(|(_, b)| b.p_m.z).collect();
    zs.sort_by(f64::total_cmp);
    Ok(FitReport {
        gamma: mat_to_rows(&g),
        used: bounces.len(),
        skipped,
        residual_rms_mps: [(sq[0] / n).sqrt(), (sq[1] / n).sqrt(), (sq[2] / n).sqrt()],
        residual_rms_norm_mps: (sqn / n).sqrt(),
        singular_values: s,
        condition_number: cond,
        lambda,
        bounce_plane_z_m: zs[zs.len() / 2],
        bounces: records,
    })
}

/// Fits Gamma separately for every data set ([`crate::data::group_by_set`]):
/// recorded sets have different frames and must not be pooled across frames.
/// This is `lbic ball fit-impact --data DIR` over a folder of several sets.
pub fn fit_impact_per_set(
    trajectories: Vec<Trajectory>,
    opts: &FitOptions,
) -> std::collections::BTreeMap<String, Result<FitReport, FitError>> {
    crate::data::group_by_set(trajectories)
        .into_iter()
        .map(|(name, ts)| (name, fit_impact(&ts, opts)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_pairs_recover_gamma_and_collinear_ones_are_flagged() {
        let g = crate::params::rows_to_mat(&crate::params::FACTS_GAMMA);
        let vs = [
            Vector3::new(0.3, -4.0, -2.5),
            Vector3::new(-0.5, -3.5, -3.0),
            Vector3::new(0.1, -5.0, -2.0),
            Vector3::new(0.8, -4.2, -2.8),
        ];
        let pairs: Vec<_> = vs.iter().map(|v| (*v, g * v)).collect();
        let (gf, _, cond, _) = solve_gamma(&pairs, None).unwrap();
        assert!((gf - g).abs().max() < 1e-12);
        assert!(cond.is_finite());
        let col: Vec<_> = (0..5)
            .map(|k| {
                let v = Vector3::new(0.3, -4.0, -2.5) * (1.0 + 0.01 * k as f64);
                (v, g * v)
            })
            .collect();
        let (_, _, cond2, _) =
            solve_gamma(&col, None).unwrap_or((Matrix3::zeros(), [0.0; 3], f64::INFINITY, 0.0));
        assert!(cond2 > 1e6, "{cond2}");
        let (gr, _, _, lambda) = solve_gamma(&col, Some(&Regularisation::default())).unwrap();
        assert!(lambda > 0.0 && gr.iter().all(|x| x.is_finite()));
    }
}
