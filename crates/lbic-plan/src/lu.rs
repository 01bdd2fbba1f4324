//! Dense LU factorisation with partial (row) pivoting for the small boundary
//! systems of the segment solve (3x3 and 6x6).
//!
//! `P A = L U`, solved by forward and back substitution; no explicit inverse is
//! ever formed. The systems are built well scaled (see [`crate::segment`]), so
//! partial pivoting is backward stable here.

/// The matrix was singular to working precision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SingularMatrix {
    /// Elimination step at which the largest remaining pivot was too small.
    pub step: usize,
    /// That pivot's magnitude.
    pub pivot: f64,
}

/// Solves `A x = b` for a square `N x N` system by LU with partial pivoting.
///
/// A pivot smaller than `N * eps * max|A_ij|` (or a non-finite entry) is reported
/// as [`SingularMatrix`].
pub fn lu_solve<const N: usize>(
    mut a: [[f64; N]; N],
    mut b: [f64; N],
) -> Result<[f64; N], SingularMatrix> {
    let scale = a
        .iter()
        .flat_map(|r| r.iter())
        .fold(0.0f64, |m, v| m.max(v.abs()));
    let tiny = scale * f64::EPSILON * N as f64;
    for k in 0..N {
        // Pivot: the largest magnitude in column k at or below row k.
        let mut p = k;
        let mut best = a[k][k].abs();
        for i in k + 1..N {
            let v = a[i][k].abs();
            if v > best {
                best = v;
                p = i;
            }
        }
        if best.is_nan() || best <= tiny || !best.is_finite() {
            return Err(SingularMatrix {
                step: k,
                pivot: best,
            });
        }
        if p != k {
            a.swap(p, k);
            b.swap(p, k);
        }
        let inv = 1.0 / a[k][k];
        for i in k + 1..N {
            let f = a[i][k] * inv;
            if f != 0.0 {
                a[i][k] = f;
                for j in k + 1..N {
                    a[i][j] -= f * a[k][j];
                }
                b[i] -= f * b[k];
            }
        }
    }
    let mut x = [0.0; N];
    for i in (0..N).rev() {
        let mut s = b[i];
        for j in i + 1..N {
            s -= a[i][j] * x[j];
        }
        x[i] = s / a[i][i];
    }
    Ok(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_a_system_needing_pivoting() {
        // a[0][0] = 0 forces a row swap.
        let a = [[0.0, 2.0, 1.0], [1.0, 1.0, 1.0], [4.0, -1.0, 3.0]];
        let x_true = [1.0, -2.0, 0.5];
        let mut b = [0.0; 3];
        for i in 0..3 {
            for j in 0..3 {
                b[i] += a[i][j] * x_true[j];
            }
        }
        let x = lu_solve(a, b).unwrap();
        for i in 0..3 {
            assert!((x[i] - x_true[i]).abs() < 1e-14);
        }
    }

    #[test]
    fn hilbert6_residual_small() {
        let mut a = [[0.0; 6]; 6];
        for i in 0..6 {
            for j in 0..6 {
                a[i][j] = 1.0 / (i + j + 1) as f64;
            }
        }
        let b = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let x = lu_solve(a, b).unwrap();
        for i in 0..6 {
            let r: f64 = (0..6).map(|j| a[i][j] * x[j]).sum::<f64>() - b[i];
            assert!(r.abs() < 1e-8, "residual {r}");
        }
    }

    #[test]
    fn singular_is_reported() {
        let a = [[1.0, 2.0], [2.0, 4.0]];
        assert!(lu_solve(a, [1.0, 1.0]).is_err());
        assert!(lu_solve([[f64::NAN, 0.0], [0.0, 1.0]], [1.0, 1.0]).is_err());
    }
}
