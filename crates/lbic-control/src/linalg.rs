//! The one module that talks to the dense linear-algebra backend (`faer`, pinned
//! to `=0.24.0`). Everything else in the crate uses these few functions, so
//! that an API change of the backend stays local.

use crate::complex::C64;
use crate::error::ControlError;
use faer::linalg::solvers::SolveLstsq;

/// Dense column-major real matrix (the backend's type).
pub type Matrix = faer::Mat<f64>;

/// `rows x cols` matrix of zeros.
pub fn zeros(rows: usize, cols: usize) -> Matrix {
    Matrix::zeros(rows, cols)
}

/// Matrix with entries `f(i, j)`.
pub fn from_fn(rows: usize, cols: usize, f: impl FnMut(usize, usize) -> f64) -> Matrix {
    Matrix::from_fn(rows, cols, f)
}

/// Lower-triangular Toeplitz matrix `T[i, j] = col[i - j]` for `i >= j`, 0 above
/// the diagonal; square of size `col.len()`.
pub fn lower_toeplitz(col: &[f64]) -> Matrix {
    let n = col.len();
    Matrix::from_fn(n, n, |i, j| if i >= j { col[i - j] } else { 0.0 })
}

/// Matrix-vector product `m * x`.
pub fn mat_vec(m: &Matrix, x: &[f64]) -> Result<Vec<f64>, ControlError> {
    if x.len() != m.ncols() {
        return Err(ControlError::LengthMismatch {
            what: "vector for matrix-vector product",
            got: x.len(),
            expected: m.ncols(),
        });
    }
    let mut y = vec![0.0; m.nrows()];
    for (j, &xj) in x.iter().enumerate() {
        if xj == 0.0 {
            continue;
        }
        let col = m.col(j);
        for (i, yi) in y.iter_mut().enumerate() {
            *yi += col[i] * xj;
        }
    }
    Ok(y)
}

/// Eigenvalues of a square real matrix (unsorted).
pub fn eigenvalues(m: &Matrix) -> Result<Vec<C64>, ControlError> {
    if m.nrows() != m.ncols() {
        return Err(ControlError::Linalg {
            op: "eigenvalues",
            detail: format!("matrix is {}x{}, not square", m.nrows(), m.ncols()),
        });
    }
    if m.nrows() == 0 {
        return Ok(Vec::new());
    }
    let ev = m.eigenvalues().map_err(|e| ControlError::Linalg {
        op: "eigenvalues",
        detail: format!("{e:?}"),
    })?;
    Ok(ev.into_iter().map(|z| C64::new(z.re, z.im)).collect())
}

/// Singular values in non-increasing order.
pub fn singular_values(m: &Matrix) -> Result<Vec<f64>, ControlError> {
    m.singular_values().map_err(|e| ControlError::Linalg {
        op: "singular_values",
        detail: format!("{e:?}"),
    })
}

/// 2-norm condition number `sigma_max / sigma_min` (infinite when singular).
pub fn condition_number(m: &Matrix) -> Result<f64, ControlError> {
    let s = singular_values(m)?;
    match (s.first(), s.last()) {
        (Some(&hi), Some(&lo)) if lo > 0.0 => Ok(hi / lo),
        (Some(_), Some(_)) => Ok(f64::INFINITY),
        _ => Ok(f64::NAN),
    }
}

/// Least-squares solution `argmin_x |a x - b|_2` by column-pivoted QR
/// (`a` must have at least as many rows as columns).
pub fn lstsq(a: &Matrix, b: &[f64]) -> Result<Vec<f64>, ControlError> {
    if b.len() != a.nrows() {
        return Err(ControlError::LengthMismatch {
            what: "right-hand side of least squares",
            got: b.len(),
            expected: a.nrows(),
        });
    }
    if a.nrows() < a.ncols() {
        return Err(ControlError::Linalg {
            op: "lstsq",
            detail: format!("underdetermined system {}x{}", a.nrows(), a.ncols()),
        });
    }
    let rhs = Matrix::from_fn(b.len(), 1, |i, _| b[i]);
    let x = a.col_piv_qr().solve_lstsq(&rhs);
    let out: Vec<f64> = (0..a.ncols()).map(|i| x[(i, 0)]).collect();
    if out.iter().any(|v| !v.is_finite()) {
        return Err(ControlError::Linalg {
            op: "lstsq",
            detail: "solution is not finite (rank-deficient system)".into(),
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn toeplitz_matvec_and_lstsq() {
        let t = lower_toeplitz(&[1.0, 2.0, 3.0]);
        assert_eq!(t[(2, 0)], 3.0);
        assert_eq!(t[(0, 2)], 0.0);
        let y = mat_vec(&t, &[1.0, 1.0, 1.0]).unwrap();
        assert_eq!(y, vec![1.0, 3.0, 6.0]);
        // Overdetermined fit of y = 2 + 3 x.
        let xs = [0.0, 1.0, 2.0, 3.0];
        let a = from_fn(4, 2, |i, j| if j == 0 { 1.0 } else { xs[i] });
        let b: Vec<f64> = xs.iter().map(|x| 2.0 + 3.0 * x).collect();
        let th = lstsq(&a, &b).unwrap();
        assert!((th[0] - 2.0).abs() < 1e-12 && (th[1] - 3.0).abs() < 1e-12);
    }

    #[test]
    fn eigen_and_condition() {
        // Companion matrix of z^2 - 3z + 2 = (z-1)(z-2).
        let m = from_fn(2, 2, |i, j| match (i, j) {
            (0, 0) => 3.0,
            (0, 1) => -2.0,
            (1, 0) => 1.0,
            _ => 0.0,
        });
        let mut ev: Vec<f64> = eigenvalues(&m).unwrap().iter().map(|z| z.re).collect();
        ev.sort_by(f64::total_cmp);
        assert!((ev[0] - 1.0).abs() < 1e-12 && (ev[1] - 2.0).abs() < 1e-12);
        let d = from_fn(2, 2, |i, j| if i == j { [4.0, 0.5][i] } else { 0.0 });
        assert!((condition_number(&d).unwrap() - 8.0).abs() < 1e-12);
    }
}
