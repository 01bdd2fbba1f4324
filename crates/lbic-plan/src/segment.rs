//! Closed-form solve of one penalised minimum-jerk segment (paper eq. 3-4).
//!
//! For one coordinate `tau` (relative to the start of the trajectory) over `[0, T]`:
//!
//! ```text
//! minimise  J = ∫_0^T  tau'''(t)^2 + alpha^6 tau(t)^2  dt
//! s.t.      (tau, tau', tau'')(0) = (p0, v0, a0),   (tau, tau', tau'')(T) = (p1, v1, a1).
//! ```
//!
//! The Euler-Lagrange equation is `tau^(6) = alpha^6 tau`; its characteristic roots are
//! `alpha * w` with `w^6 = 1`, `w in {±1, ±1/2 ± i sqrt(3)/2}`. Two bases are used, both exact
//! solutions of that ODE, so switching between them changes the result only by round-off:
//!
//! * **Exponential basis** (`alpha T >= SERIES_SWITCH`): with `u = alpha t`, `U = alpha T`,
//!   `e^(u-U)`, `e^(-u)`, `e^((u-U)/2) cos(sqrt3 (u-U)/2)`, `e^((u-U)/2) sin(sqrt3 (u-U)/2)`,
//!   `e^(-u/2) cos(sqrt3 u/2)`, `e^(-u/2) sin(sqrt3 u/2)`. The growing exponentials are
//!   referred to the segment end, so every basis function is bounded by 1 on `[0, T]`;
//!   derivatives are taken in `u` and the boundary rows are `tau^(j) / alpha^j`, so the 6x6
//!   system is well scaled for any `alpha T` (tested up to 60).
//! * **Series basis** (`alpha T < SERIES_SWITCH`, including `alpha = 0`): the fundamental
//!   solutions `phi_k(t) = sum_n alpha^(6n) t^(6n+k) / (6n+k)!`, `k = 0..5`, with
//!   `phi_k^(j)(0) = delta_jk`, so `tau = sum_k tau^(k)(0) phi_k`. For `alpha = 0` this is the
//!   quintic exactly, and the solution is analytic in `alpha^6`: continuous as `alpha -> 0`.
//!   The three unknown `tau^(3..5)(0)` solve a 3x3 system in the scaled time `s = t / T`.
//!
//! Both systems are solved by LU with partial pivoting ([`crate::lu`]); no inverse is formed.
//! The optimal cost has the closed form (integration by parts and `tau^(6) = alpha^6 tau`)
//! `J = [tau'' tau''' - tau' tau'''' + tau tau^(5)]_0^T` ([`Segment::cost`]).
//!
//! Units: `t` in s, `alpha` in 1/s, positions in the coordinate's unit (rad or m).

use crate::error::PlanError;
use crate::lu::lu_solve;

/// Samples per block of [`Segment::sample_blocks`].
pub(crate) const BLOCK: usize = 8;

/// The tables of [`Segment::sample_blocks`]: they depend only on `alpha` and the sample
/// period `dt` (not on the segment), so the planner computes them once per configured
/// `alpha` (passing none computes them per call, with the same values).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct BlockTables {
    alpha: f64,
    dt: f64,
    /// Series basis: `rows[j][i][l] = Phi(l dt)[j][i]`, `j < 3`, `l < BLOCK`.
    rows: [[[f64; BLOCK]; 6]; 3],
    /// Series basis: `Phi(BLOCK dt)` by columns, `step_cols[k][j] = Phi[j][k]`.
    step_cols: [[f64; 6]; 6],
    /// Exponential basis: `e^(lambda l dt)` of the modes `g, d` (real) and `E, M`
    /// (`(re, im)` rows), `l < BLOCK`.
    fac: [[f64; BLOCK]; 6],
    /// Exponential basis: the one-block factors `e^(lambda BLOCK dt)`.
    fac_block: (f64, f64, (f64, f64), (f64, f64)),
}

impl BlockTables {
    /// The tables for `alpha` (1/s) and `dt` (s). The transition `Phi(h)[j][k] =
    /// phi_k^(j)(h)` uses the full series length ([`SERIES_TERMS`]; only used for
    /// `alpha h` below ~2, where its first omitted term is below 1e-17).
    pub(crate) fn new(alpha: f64, dt: f64) -> Self {
        const L: usize = BLOCK;
        let a6 = alpha.powi(6);
        // Phi(h)[j][k] = phi_{k-j}(h) for k >= j, else alpha^6 phi_{k+6-j}(h)
        // (series_shift for j < 6).
        let entry = |ph: &[f64; 6], j: usize, k: usize| {
            if k >= j {
                ph[k - j]
            } else {
                a6 * ph[k + 6 - j]
            }
        };
        let mut rows = [[[0.0f64; L]; 6]; 3];
        for l in 0..L {
            let ph = phis(l as f64 * dt, a6, SERIES_TERMS);
            for (j, row) in rows.iter_mut().enumerate() {
                for (i, r) in row.iter_mut().enumerate() {
                    r[l] = entry(&ph, j, i);
                }
            }
        }
        let ph = phis(L as f64 * dt, a6, SERIES_TERMS);
        let step_cols = std::array::from_fn(|k| std::array::from_fn(|j| entry(&ph, j, k)));
        let (gs, ds, es, ms) = exp_basis(alpha * dt, 0.0);
        let mut fac = [[0.0f64; L]; 6];
        let (mut fg, mut fd, mut fe, mut fm) = (1.0, 1.0, (1.0, 0.0), (1.0, 0.0));
        for l in 0..L {
            fac[0][l] = fg;
            fac[1][l] = fd;
            fac[2][l] = fe.0;
            fac[3][l] = fe.1;
            fac[4][l] = fm.0;
            fac[5][l] = fm.1;
            fg *= gs;
            fd *= ds;
            fe = cmul(fe, es);
            fm = cmul(fm, ms);
        }
        Self {
            alpha,
            dt,
            rows,
            step_cols,
            fac,
            fac_block: (fg, fd, fe, fm),
        }
    }
}

impl BlockTables {
    /// `true` if these are the tables of `alpha` (1/s) and `dt` (s).
    pub(crate) fn matches(&self, alpha: f64, dt: f64) -> bool {
        self.alpha == alpha && self.dt == dt
    }
}

/// The running state of a [`BlockSampler`].
#[derive(Debug, Clone, Copy)]
enum SamplerState {
    /// Series basis: `x = (tau, ..., tau^(5))` at the block's first sample.
    Series { x: [f64; 6] },
    /// Exponential basis: the evaluation coefficients of `tau, tau', tau''` and the
    /// four modes at the block's first sample.
    Exp {
        r0: [f64; 3],
        r1: [f64; 3],
        z: [(f64, f64); 3],
        y: [(f64, f64); 3],
        g: f64,
        d: f64,
        e: (f64, f64),
        m: (f64, f64),
    },
}

/// Samples of one segment in blocks of [`BLOCK`] ([`Segment::block_sampler`]): call
/// [`Self::block`] for a block's `[pos, vel, acc]` rows, then [`Self::advance`] to the
/// next block.
#[derive(Debug, Clone, Copy)]
pub(crate) struct BlockSampler<'a> {
    tables: &'a BlockTables,
    state: SamplerState,
}

impl BlockSampler<'_> {
    /// The current block: `out[j][l]` is `tau^(j)` at the block's `l`-th sample
    /// (`out = [pos, vel, acc]`).
    #[inline(always)]
    pub(crate) fn block(&self, out: [&mut [f64; BLOCK]; 3]) {
        const L: usize = BLOCK;
        let tb = self.tables;
        // Computed in a local block (which the compiler keeps in vector registers),
        // then stored.
        let mut blk = [[0.0f64; L]; 3];
        match &self.state {
            SamplerState::Series { x } => {
                let x = *x;
                for (r, o) in tb.rows.iter().zip(blk.iter_mut()) {
                    for l in 0..L {
                        o[l] = r[0][l] * x[0]
                            + r[1][l] * x[1]
                            + r[2][l] * x[2]
                            + r[3][l] * x[3]
                            + r[4][l] * x[4]
                            + r[5][l] * x[5];
                    }
                }
            }
            SamplerState::Exp {
                r0,
                r1,
                z,
                y,
                g,
                d,
                e,
                m,
            } => {
                let (r0, r1, z, y, g, d, e, m) = (*r0, *r1, *z, *y, *g, *d, *e, *m);
                let fac = &tb.fac;
                let mut base = [[0.0f64; L]; 6];
                for l in 0..L {
                    base[0][l] = g * fac[0][l];
                    base[1][l] = d * fac[1][l];
                    base[2][l] = e.0 * fac[2][l] - e.1 * fac[3][l];
                    base[3][l] = e.0 * fac[3][l] + e.1 * fac[2][l];
                    base[4][l] = m.0 * fac[4][l] - m.1 * fac[5][l];
                    base[5][l] = m.0 * fac[5][l] + m.1 * fac[4][l];
                }
                for (j, o) in blk.iter_mut().enumerate() {
                    for l in 0..L {
                        o[l] = r0[j] * base[0][l]
                            + r1[j] * base[1][l]
                            + (z[j].0 * base[2][l] - z[j].1 * base[3][l])
                            + (y[j].0 * base[4][l] - y[j].1 * base[5][l]);
                    }
                }
            }
        }
        for (o, b) in out.into_iter().zip(blk) {
            *o = b;
        }
    }

    /// Moves the state on by one block (`BLOCK dt`).
    #[inline(always)]
    pub(crate) fn advance(&mut self) {
        let tb = self.tables;
        match &mut self.state {
            SamplerState::Series { x } => {
                // x_j = Phi[j][0] x_0 + ... + Phi[j][5] x_5, summed in that order for
                // all six j at once (columns times scalars: vector operations).
                let (cols, v) = (&tb.step_cols, *x);
                let mut acc = [0.0f64; 6];
                for j in 0..6 {
                    acc[j] = cols[0][j] * v[0];
                }
                for k in 1..6 {
                    for j in 0..6 {
                        acc[j] += cols[k][j] * v[k];
                    }
                }
                *x = acc;
            }
            SamplerState::Exp { g, d, e, m, .. } => {
                let (fg, fd, fe, fm) = tb.fac_block;
                *g *= fg;
                *d *= fd;
                *e = cmul(*e, fe);
                *m = cmul(*m, fm);
            }
        }
    }
}

/// Below this `alpha * T` the series basis is used, at and above it the exponential basis.
pub const SERIES_SWITCH: f64 = 2.0;

/// Number of terms `n` of the series basis; the first omitted term is below
/// `2^30 / 30! ≈ 4e-24` relative for `alpha T < 2`.
const SERIES_TERMS: usize = 5;

const SQRT3_2: f64 = 0.866_025_403_784_438_6;

/// `1 / m!` for `m = 0..6 * SERIES_TERMS + 6`.
const INV_FACT: [f64; 6 * SERIES_TERMS + 6] = {
    let mut t = [0.0; 6 * SERIES_TERMS + 6];
    let mut f = 1.0;
    let mut m = 0;
    while m < t.len() {
        if m > 0 {
            f *= m as f64;
        }
        t[m] = 1.0 / f;
        m += 1;
    }
    t
};

/// `e^(i m pi / 3)` for `m = 0..5` as `(re, im)`.
const UNIT6: [(f64, f64); 6] = [
    (1.0, 0.0),
    (0.5, SQRT3_2),
    (-0.5, SQRT3_2),
    (-1.0, 0.0),
    (-0.5, -SQRT3_2),
    (0.5, -SQRT3_2),
];

/// Position, velocity and acceleration of one coordinate.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Kin1 {
    /// Position (rad or m).
    pub pos: f64,
    /// Velocity (per s).
    pub vel: f64,
    /// Acceleration (per s^2).
    pub acc: f64,
}

impl Kin1 {
    /// A state at rest at `pos`.
    pub fn at_rest(pos: f64) -> Self {
        Self {
            pos,
            vel: 0.0,
            acc: 0.0,
        }
    }

    fn get(&self, j: usize) -> f64 {
        match j {
            0 => self.pos,
            1 => self.vel,
            _ => self.acc,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Basis {
    /// `tau(t) = sum_k c[k] phi_k(t)`, `c[k] = tau^(k)(0)`, `terms` the series length for
    /// this `alpha T` (the coefficients of the derivatives, [`series_d`], are computed
    /// where they are used, which keeps a segment small: a plan is moved by value).
    Series { c: [f64; 6], terms: usize },
    /// `tau(t) = sum_i c[i] b_i(alpha t)` with the scaled exponential basis.
    Exp { c: [f64; 6] },
}

/// One solved segment `tau: [0, T] -> R` of the penalised minimum-jerk problem.
///
/// Local time `t` runs from 0 (segment start) to `duration_s`; evaluation outside that
/// interval extrapolates the closed form.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    alpha: f64,
    duration_s: f64,
    basis: Basis,
}

/// Complex multiply of `(re, im)` pairs.
#[inline]
fn cmul(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    (a.0 * b.0 - a.1 * b.1, a.0 * b.1 + a.1 * b.0)
}

/// The values of [`exp_basis`]: `(e^(u-U), e^(-u), E, M)`.
type ExpValues = (f64, f64, (f64, f64), (f64, f64));

/// The six scaled exponential basis values at `u` (segment length `uu` = alpha T):
/// `[e^(u-U), e^(-u), Re E, Im E, Re M, Im M]` with `E = e^(w (u-U))`, `w = e^(i pi/3)`,
/// `M = e^(m u)`, `m = e^(2 i pi/3)`.
#[inline]
fn exp_basis(u: f64, uu: f64) -> ExpValues {
    let g = (u - uu).exp();
    let d = (-u).exp();
    let (se, ce) = (SQRT3_2 * (u - uu)).sin_cos();
    let he = (0.5 * (u - uu)).exp();
    let (sm, cm) = (SQRT3_2 * u).sin_cos();
    let hm = (-0.5 * u).exp();
    (g, d, (he * ce, he * se), (hm * cm, hm * sm))
}

/// Row of `j`-th `u`-derivatives of the exponential basis from its values.
#[inline]
fn exp_row(j: usize, g: f64, d: f64, e: (f64, f64), m: (f64, f64)) -> [f64; 6] {
    let we = cmul(UNIT6[j % 6], e);
    let mm = cmul(UNIT6[(2 * j) % 6], m);
    let sd = if j.is_multiple_of(2) { d } else { -d };
    [g, sd, we.0, we.1, mm.0, mm.1]
}

/// `psi_k(s) = sum_{n < terms} U6^n s^(6n+k) / (6n+k)!` (scaled series basis,
/// `U6 = (alpha T)^6`; with `T = 1`, `U6 = alpha^6` it is `phi_k(t)`).
/// (The solve evaluates it at `s = 1` only, inline; kept as the tests' reference.)
#[cfg(test)]
fn psi(k: usize, s: f64, u6: f64, terms: usize) -> f64 {
    let x = u6 * s.powi(6);
    let mut acc = 0.0;
    for n in (0..terms).rev() {
        acc = acc * x + INV_FACT[6 * n + k];
    }
    acc * s.powi(k as i32)
}

/// All six `phi_r(t)`, `r = 0..5`, for `a6 = alpha^6` (independent short Horner chains).
#[inline]
fn phis(t: f64, a6: f64, terms: usize) -> [f64; 6] {
    let t2 = t * t;
    let t3 = t2 * t;
    let x = a6 * t3 * t3;
    let tk = [1.0, t, t2, t3, t2 * t2, t2 * t3];
    std::array::from_fn(|k| {
        let mut acc = 0.0;
        for n in (0..terms).rev() {
            acc = acc * x + INV_FACT[6 * n + k];
        }
        acc * tk[k]
    })
}

/// Smallest series length whose first omitted term `U^(6N) / (6N)!` is below 1e-18.
fn series_terms(uu: f64) -> usize {
    let u6 = uu.powi(6);
    let mut n = 1;
    while n < SERIES_TERMS && u6.powi(n as i32) * INV_FACT[6 * n] >= 1e-18 {
        n += 1;
    }
    n
}

/// The series basis from `c[k] = tau^(k)(0)`.
fn series_basis(c: [f64; 6], alpha: f64, duration_s: f64) -> Basis {
    Basis::Series {
        c,
        terms: series_terms(alpha * duration_s),
    }
}

/// The derivative coefficient table of the series basis: `tau^(j) = sum_r d[j][r] phi_r`
/// (`j = 0..3`) for `tau = sum_k c[k] phi_k`, `a6 = alpha^6`.
#[inline]
fn series_d(c: &[f64; 6], a6: f64) -> [[f64; 6]; 4] {
    let mut d = [[0.0; 6]; 4];
    for (j, dj) in d.iter_mut().enumerate() {
        for k in 0..6 {
            let (r, f) = series_shift(k, j, a6);
            dj[r] += c[k] * f;
        }
    }
    d
}

/// The exponential basis at both ends of a segment of scaled length `uu = alpha T`:
/// `(exp_basis(0, uu), exp_basis(uu, uu))` with the same values bit for bit (tested),
/// from two `exp` and two `sin_cos` instead of six and four (`e^0 = 1`, `sin_cos(0) =
/// (0, 1)` exactly, and `e^(-U)`, `e^(-U/2)` appear at both ends).
#[inline]
fn exp_basis_ends(uu: f64) -> [ExpValues; 2] {
    let g = (-uu).exp();
    let h = (-0.5 * uu).exp();
    let (se, ce) = (SQRT3_2 * -uu).sin_cos();
    let (sm, cm) = (SQRT3_2 * uu).sin_cos();
    [
        (g, 1.0, (h * ce, h * se), (1.0, 0.0)),
        (1.0, g, (1.0, 0.0), (h * cm, h * sm)),
    ]
}

/// `j`-th derivative of the series basis function `psi_k` in terms of `psi_r` values:
/// returns `(r, factor)` with `psi_k^(j) = factor * psi_r`, `factor = U6^p`.
#[inline]
fn series_shift(k: usize, j: usize, u6: f64) -> (usize, f64) {
    if k >= j {
        (k - j, 1.0)
    } else {
        let p = (j - k).div_ceil(6);
        // p = 1 for every j <= 6 (the derivatives the sampling and solves use): the
        // products powi computes for p <= 3 (the same values), without its call.
        let f = match p {
            1 => u6,
            2 => u6 * u6,
            3 => u6 * u6 * u6,
            _ => u6.powi(p as i32),
        };
        (k + 6 * p - j, f)
    }
}

impl Segment {
    /// Solves the segment: the minimiser of `∫_0^T jerk^2 + alpha^6 tau^2 dt` with
    /// `(tau, tau', tau'')` fixed to `start` at `t = 0` and to `end` at `t = T = duration_s`.
    ///
    /// `alpha` in 1/s (>= 0, finite), `duration_s` > 0, boundary values finite. Rest to
    /// rest (all six boundary values zero) is `tau = 0` without a system to solve.
    pub fn solve(alpha: f64, duration_s: f64, start: Kin1, end: Kin1) -> Result<Self, PlanError> {
        if !(alpha.is_finite() && alpha >= 0.0) {
            return Err(PlanError::invalid(
                "alpha",
                alpha,
                "must be finite and >= 0 (1/s)",
            ));
        }
        if !(duration_s.is_finite() && duration_s > 0.0) {
            return Err(PlanError::invalid(
                "duration_s",
                duration_s,
                "segment duration must be finite and > 0 s",
            ));
        }
        for (name, v) in [
            ("start.pos", start.pos),
            ("start.vel", start.vel),
            ("start.acc", start.acc),
            ("end.pos", end.pos),
            ("end.vel", end.vel),
            ("end.acc", end.acc),
        ] {
            if !v.is_finite() {
                return Err(PlanError::invalid(name, v, "boundary value must be finite"));
            }
        }
        let basis = if [start, end]
            .iter()
            .all(|k| k.pos == 0.0 && k.vel == 0.0 && k.acc == 0.0)
        {
            // Rest to rest (the plan's hold): the minimiser is tau = 0, whose
            // coefficients are zero in either basis (no system to solve).
            Self::zero_basis(alpha, duration_s)
        } else {
            Self::solve_basis(alpha, duration_s, start, end)?
        };
        Ok(Self {
            alpha,
            duration_s,
            basis,
        })
    }

    /// The basis `tau = 0` of a rest-to-rest segment: the basis [`Self::solve`] chooses
    /// for `alpha T`, every coefficient `+0`.
    fn zero_basis(alpha: f64, duration_s: f64) -> Basis {
        let uu = alpha * duration_s;
        if uu < SERIES_SWITCH {
            Basis::Series {
                c: [0.0; 6],
                terms: series_terms(uu),
            }
        } else {
            Basis::Exp { c: [0.0; 6] }
        }
    }

    /// The boundary system of [`Self::solve`] (inputs already checked) and its solution.
    fn solve_basis(
        alpha: f64,
        duration_s: f64,
        start: Kin1,
        end: Kin1,
    ) -> Result<Basis, PlanError> {
        let uu = alpha * duration_s;
        let singular = |e: crate::lu::SingularMatrix| PlanError::SingularBoundarySystem {
            alpha,
            duration_s,
            step: e.step,
            pivot: e.pivot,
        };
        let basis = if uu < SERIES_SWITCH {
            let t = duration_s;
            let u6 = uu.powi(6);
            let terms = series_terms(uu);
            // Scaled known coefficients c~_k = tau^(k)(0) T^k, k = 0..2.
            let known = [start.pos, start.vel * t, start.acc * t * t];
            // psi_r(1), r = 0..5, each used three times below: psi's Horner sum with
            // s = 1 (its products by s^6 = 1 and s^r = 1 are exact, so the same values).
            let mut p1 = [0.0; 6];
            for (r, v) in p1.iter_mut().enumerate() {
                let mut acc = 0.0;
                for n in (0..terms).rev() {
                    acc = acc * u6 + INV_FACT[6 * n + r];
                }
                *v = acc;
            }
            let mut m = [[0.0; 3]; 3];
            let mut rhs = [0.0; 3];
            let mut tj = 1.0;
            for j in 0..3 {
                for k in 3..6 {
                    let (r, f) = series_shift(k, j, u6);
                    m[j][k - 3] = f * p1[r];
                }
                let mut b = end.get(j) * tj;
                for k in 0..3 {
                    let (r, f) = series_shift(k, j, u6);
                    b -= known[k] * f * p1[r];
                }
                rhs[j] = b;
                tj *= t;
            }
            let x = lu_solve(m, rhs).map_err(singular)?;
            series_basis(
                [
                    start.pos,
                    start.vel,
                    start.acc,
                    x[0] / t.powi(3),
                    x[1] / t.powi(4),
                    x[2] / t.powi(5),
                ],
                alpha,
                duration_s,
            )
        } else {
            let [(g0, d0, e0, m0), (g1, d1, e1, m1)] = exp_basis_ends(uu);
            let mut a = [[0.0; 6]; 6];
            let mut b = [0.0; 6];
            let mut aj = 1.0;
            for j in 0..3 {
                a[j] = exp_row(j, g0, d0, e0, m0);
                a[j + 3] = exp_row(j, g1, d1, e1, m1);
                b[j] = start.get(j) / aj;
                b[j + 3] = end.get(j) / aj;
                aj *= alpha;
            }
            let c = lu_solve(a, b).map_err(singular)?;
            Basis::Exp { c }
        };
        Ok(basis)
    }

    /// The penalty weight alpha, 1/s.
    pub fn alpha(&self) -> f64 {
        self.alpha
    }

    /// Segment length T, s.
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// `true` if the series basis (small `alpha T`) is used.
    pub fn uses_series(&self) -> bool {
        matches!(self.basis, Basis::Series { .. })
    }

    /// The `j`-th time derivative `tau^(j)(t)` at local time `t` (s), any order `j`.
    pub fn derivative(&self, t: f64, j: usize) -> f64 {
        match self.basis {
            Basis::Series { c, terms, .. } => {
                // phi_k(t) = T^k psi_k(t/T) with U6 = (alpha T)^6; use T = 1 here:
                // phi_k(t) = psi_k(t) with U6 = alpha^6.
                let a6 = self.alpha.powi(6);
                let phi = phis(t, a6, terms);
                let mut s = 0.0;
                for k in 0..6 {
                    let (r, f) = series_shift(k, j, a6);
                    s += c[k] * f * phi[r];
                }
                s
            }
            Basis::Exp { c } => {
                let (g, d, e, m) = exp_basis(self.alpha * t, self.alpha * self.duration_s);
                let row = exp_row(j, g, d, e, m);
                let s: f64 = row.iter().zip(c.iter()).map(|(r, c)| r * c).sum();
                s * self.alpha.powi(j as i32)
            }
        }
    }

    /// `[tau, ..., tau^(5)](t)` at local time `t` (s), the six derivatives of
    /// [`Self::derivative`] from one evaluation of the basis.
    ///
    /// Series basis: `tau^(j) = sum_k c[k] phi_k^(j)` with `phi_k^(j) = phi_(k-j)` for
    /// `k >= j` and `alpha^6 phi_(k+6-j)` for `k < j` ([`series_shift`] for `j < 6`),
    /// summed over `k` in the same order as [`Self::derivative`] (whose factor 1 for
    /// `k >= j` is an exact product), so the same values bit for bit (tested), in
    /// straight-line code.
    #[inline]
    fn derivatives6(&self, t: f64) -> [f64; 6] {
        match self.basis {
            Basis::Series { c, terms, .. } => {
                let a6 = self.alpha.powi(6);
                let phi = phis(t, a6, terms);
                let mut out = [0.0; 6];
                for (j, o) in out.iter_mut().enumerate() {
                    let mut s = 0.0;
                    for k in 0..j {
                        s += c[k] * a6 * phi[k + 6 - j];
                    }
                    for k in j..6 {
                        s += c[k] * phi[k - j];
                    }
                    *o = s;
                }
                out
            }
            Basis::Exp { c } => {
                let (g, d, e, m) = exp_basis(self.alpha * t, self.alpha * self.duration_s);
                let mut aj = 1.0;
                std::array::from_fn(|j| {
                    let row = exp_row(j, g, d, e, m);
                    let s: f64 = row.iter().zip(c.iter()).map(|(r, c)| r * c).sum();
                    let v = s * aj;
                    aj *= self.alpha;
                    v
                })
            }
        }
    }

    /// Position, velocity and acceleration at local time `t` (s).
    pub fn state(&self, t: f64) -> Kin1 {
        let k = self.kin(t);
        Kin1 {
            pos: k[0],
            vel: k[1],
            acc: k[2],
        }
    }

    /// `[tau, tau', tau'', tau''']` (position, velocity, acceleration, jerk) at local time `t` (s).
    pub fn kin(&self, t: f64) -> [f64; 4] {
        match self.basis {
            Basis::Series { c, terms } => {
                let a6 = self.alpha.powi(6);
                let d = series_d(&c, a6);
                let phi = phis(t, a6, terms);
                std::array::from_fn(|j| (0..6).map(|r| d[j][r] * phi[r]).sum())
            }
            Basis::Exp { c } => {
                let (g, d, e, m) = exp_basis(self.alpha * t, self.alpha * self.duration_s);
                let mut out = [0.0; 4];
                let mut aj = 1.0;
                for (j, o) in out.iter_mut().enumerate() {
                    let row = exp_row(j, g, d, e, m);
                    *o = aj * row.iter().zip(c.iter()).map(|(r, c)| r * c).sum::<f64>();
                    aj *= self.alpha;
                }
                out
            }
        }
    }

    /// Fills `out[k]` with the state at local times `t_first + k * dt` (s).
    ///
    /// Same values as [`Self::state`] (to round-off, ~1e-13 relative over a few hundred
    /// samples), computed by exact one-step recurrences: for the exponential basis each
    /// exponential is advanced by its constant factor `e^(lambda dt)` (two exps and two
    /// sin/cos per call instead of per sample); for the series basis the 6-state
    /// `(tau, ..., tau^(5))` is advanced by the exact transition matrix `Phi(dt)`.
    pub fn sample_into(&self, t_first: f64, dt: f64, out: &mut [Kin1]) {
        match self.basis {
            Basis::Series { terms, .. } => {
                // Exact state transition of tau^(6) = alpha^6 tau over one step:
                // x = (tau, ..., tau^(5)), x_{k+1} = Phi x_k, Phi[j][k] = phi_k^(j)(dt).
                // Its eigenvalues are e^(alpha w dt), |.| <= e^(alpha dt), so over the
                // segment (alpha T < 2) round-off grows by at most e^2.
                let a6 = self.alpha.powi(6);
                let ph = phis(dt, a6, terms);
                let mut phi = [[0.0; 6]; 6];
                for (j, row) in phi.iter_mut().enumerate() {
                    for (k, v) in row.iter_mut().enumerate() {
                        let (r, f) = series_shift(k, j, a6);
                        *v = f * ph[r];
                    }
                }
                let mut x: [f64; 6] = std::array::from_fn(|j| self.derivative(t_first, j));
                for o in out.iter_mut() {
                    *o = Kin1 {
                        pos: x[0],
                        vel: x[1],
                        acc: x[2],
                    };
                    x = std::array::from_fn(|j| {
                        let r = &phi[j];
                        r[0] * x[0]
                            + r[1] * x[1]
                            + r[2] * x[2]
                            + r[3] * x[3]
                            + r[4] * x[4]
                            + r[5] * x[5]
                    });
                }
            }
            Basis::Exp { c } => {
                let a = self.alpha;
                // Evaluation coefficients per derivative order j = 0..2:
                // tau^(j) = r0 g + r1 d + Re(z E) + Re(y M).
                let mut r0 = [0.0; 3];
                let mut r1 = [0.0; 3];
                let mut z = [(0.0, 0.0); 3];
                let mut y = [(0.0, 0.0); 3];
                let mut aj = 1.0;
                for j in 0..3 {
                    r0[j] = aj * c[0];
                    r1[j] = if j.is_multiple_of(2) {
                        aj * c[1]
                    } else {
                        -aj * c[1]
                    };
                    let w = UNIT6[j % 6];
                    let mu = UNIT6[(2 * j) % 6];
                    let zz = cmul(w, (c[2], -c[3]));
                    let yy = cmul(mu, (c[4], -c[5]));
                    z[j] = (aj * zz.0, aj * zz.1);
                    y[j] = (aj * yy.0, aj * yy.1);
                    aj *= a;
                }
                let (mut g, mut d, mut e, mut m) = exp_basis(a * t_first, a * self.duration_s);
                let h = a * dt;
                let (gs, ds, es, ms) = exp_basis(h, 0.0);
                // exp_basis(h, 0) = (e^h, e^-h, e^(w h), e^(m h)).
                for o in out.iter_mut() {
                    let v = |j: usize| {
                        r0[j] * g
                            + r1[j] * d
                            + (z[j].0 * e.0 - z[j].1 * e.1)
                            + (y[j].0 * m.0 - y[j].1 * m.1)
                    };
                    *o = Kin1 {
                        pos: v(0),
                        vel: v(1),
                        acc: v(2),
                    };
                    g *= gs;
                    d *= ds;
                    e = cmul(e, es);
                    m = cmul(m, ms);
                }
            }
        }
    }

    /// [`Self::sample_into`] in structure-of-arrays form and in whole blocks of
    /// [`BLOCK`] samples: `out = [pos, vel, acc]`, `pos[k]`, `vel[k]`, `acc[k]` at local
    /// times `t_first + k dt`
    /// (s) for `k < n.div_ceil(BLOCK) * BLOCK` (the samples past `n` are the closed form
    /// continued; each slice must hold that many, else nothing is written and `false`
    /// is returned).
    ///
    /// The blocks of [`Self::block_sampler`] one after the other (see there for the
    /// algorithm). Equal to [`Self::sample_into`] to round-off (tested).
    #[cfg(test)]
    pub(crate) fn sample_blocks(
        &self,
        tables: Option<&BlockTables>,
        t_first: f64,
        dt: f64,
        n: usize,
        out: [&mut [f64]; 3],
    ) -> bool {
        const L: usize = BLOCK;
        let nb = n.div_ceil(L);
        if out.iter().any(|o| o.len() < nb * L) {
            return false;
        }
        let own;
        let tb = match tables {
            Some(t) if t.matches(self.alpha, dt) => t,
            _ => {
                own = BlockTables::new(self.alpha, dt);
                &own
            }
        };
        let mut smp = self.block_sampler(tb, t_first);
        let [p, v, a] = out;
        let blocks = p[..nb * L]
            .as_chunks_mut::<L>()
            .0
            .iter_mut()
            .zip(v[..nb * L].as_chunks_mut::<L>().0)
            .zip(a[..nb * L].as_chunks_mut::<L>().0);
        for ((p, v), a) in blocks {
            smp.block([p, v, a]);
            smp.advance();
        }
        true
    }

    /// `true` if every coefficient is zero: the segment is `tau = 0` (rest to rest),
    /// so all its samples are equal (zeros).
    pub(crate) fn is_zero(&self) -> bool {
        match &self.basis {
            Basis::Series { c, .. } | Basis::Exp { c } => c.iter().all(|&v| v == 0.0),
        }
    }

    /// The sampler of blocks of [`BLOCK`] samples at local times `t_first + k dt`, `dt`
    /// that of `tables` (which must be this segment's: [`BlockTables::matches`]).
    ///
    /// Per block the segment's state is advanced by the exact one-block transition (the
    /// series basis: the 6-state `x = (tau, ..., tau^(5))` by `Phi(BLOCK dt)`,
    /// `Phi[j][k] = phi_k^(j)`; the exponential basis: each exponential by its factor
    /// `e^(lambda BLOCK dt)`), and the samples inside a block are fixed linear
    /// combinations of that state (`Phi(l dt) x`, `e^(lambda l dt)` per mode,
    /// `l < BLOCK`): straight-line code over the block that the compiler vectorises.
    #[inline(always)]
    pub(crate) fn block_sampler<'a>(
        &self,
        tables: &'a BlockTables,
        t_first: f64,
    ) -> BlockSampler<'a> {
        let state = match self.basis {
            Basis::Series { .. } => SamplerState::Series {
                x: self.derivatives6(t_first),
            },
            Basis::Exp { c } => {
                let a = self.alpha;
                // tau^(j) = r0 g + r1 d + Re(z E) + Re(y M), j = 0..2, as in sample_into.
                let mut r0 = [0.0; 3];
                let mut r1 = [0.0; 3];
                let mut z = [(0.0, 0.0); 3];
                let mut y = [(0.0, 0.0); 3];
                let mut aj = 1.0;
                for j in 0..3 {
                    r0[j] = aj * c[0];
                    r1[j] = if j.is_multiple_of(2) {
                        aj * c[1]
                    } else {
                        -aj * c[1]
                    };
                    let zz = cmul(UNIT6[j % 6], (c[2], -c[3]));
                    let yy = cmul(UNIT6[(2 * j) % 6], (c[4], -c[5]));
                    z[j] = (aj * zz.0, aj * zz.1);
                    y[j] = (aj * yy.0, aj * yy.1);
                    aj *= a;
                }
                let (g, d, e, m) = exp_basis(a * t_first, a * self.duration_s);
                SamplerState::Exp {
                    r0,
                    r1,
                    z,
                    y,
                    g,
                    d,
                    e,
                    m,
                }
            }
        };
        BlockSampler { tables, state }
    }

    /// The optimal cost `J = ∫_0^T jerk^2 + alpha^6 tau^2 dt` in closed form,
    /// `[tau'' tau''' - tau' tau'''' + tau tau^(5)]_0^T`.
    pub fn cost(&self) -> f64 {
        let b = |t: f64| {
            let v: [f64; 6] = std::array::from_fn(|j| self.derivative(t, j));
            v[2] * v[3] - v[1] * v[4] + v[0] * v[5]
        };
        b(self.duration_s) - b(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The plain quintic through the same boundary conditions.
    fn quintic(t: f64, s: Kin1, e: Kin1) -> impl Fn(f64) -> f64 {
        let (c0, c1, c2) = (s.pos, s.vel, 0.5 * s.acc);
        let h = e.pos - c0 - c1 * t - c2 * t * t;
        let hv = e.vel - c1 - 2.0 * c2 * t;
        let ha = e.acc - 2.0 * c2;
        let m = [
            [t.powi(3), t.powi(4), t.powi(5)],
            [3.0 * t * t, 4.0 * t.powi(3), 5.0 * t.powi(4)],
            [6.0 * t, 12.0 * t * t, 20.0 * t.powi(3)],
        ];
        let x = lu_solve(m, [h, hv, ha]).unwrap();
        move |tt: f64| {
            c0 + c1 * tt + c2 * tt * tt + x[0] * tt.powi(3) + x[1] * tt.powi(4) + x[2] * tt.powi(5)
        }
    }

    fn bc() -> (Kin1, Kin1) {
        (
            Kin1 {
                pos: 0.1,
                vel: -0.3,
                acc: 2.0,
            },
            Kin1 {
                pos: 0.7,
                vel: 8.0,
                acc: 0.0,
            },
        )
    }

    fn check_bc(seg: &Segment, s: Kin1, e: Kin1, tol: f64) {
        let a = seg.state(0.0);
        let b = seg.state(seg.duration_s());
        for (got, want, what) in [
            (a.pos, s.pos, "p0"),
            (a.vel, s.vel, "v0"),
            (a.acc, s.acc, "a0"),
            (b.pos, e.pos, "p1"),
            (b.vel, e.vel, "v1"),
            (b.acc, e.acc, "a1"),
        ] {
            let scale = want.abs().max(1.0);
            assert!(
                (got - want).abs() < tol * scale,
                "{what}: got {got}, want {want} (alpha {}, T {})",
                seg.alpha(),
                seg.duration_s()
            );
        }
    }

    #[test]
    fn boundary_conditions_hold_over_alpha_range() {
        let (s, e) = bc();
        for &t in &[0.2, 0.9, 1.5] {
            for &alpha in &[0.0, 1e-6, 0.1, 1.0, 2.0, 2.2, 5.0, 6.0, 10.0, 13.3, 40.0] {
                let seg = Segment::solve(alpha, t, s, e).unwrap();
                check_bc(&seg, s, e, 1e-9);
            }
        }
    }

    #[test]
    fn euler_lagrange_holds_in_the_interior() {
        let (s, e) = bc();
        for &(alpha, t) in &[(1.0, 0.9), (1.5, 1.2), (6.0, 0.9), (10.0, 1.5), (13.0, 1.5)] {
            let seg = Segment::solve(alpha, t, s, e).unwrap();
            let a6 = alpha.powi(6);
            for i in 1..10 {
                let tt = t * i as f64 / 10.0;
                // Analytic: tau^(6) - alpha^6 tau, relative to the terms' size.
                let d6 = seg.derivative(tt, 6);
                let d0 = seg.derivative(tt, 0);
                let scale = d6.abs().max(a6 * d0.abs()).max(1e-12);
                assert!((d6 - a6 * d0).abs() < 1e-8 * scale, "analytic EL at {tt}");
                // Finite differences of the evaluated jerk (central third difference):
                // tau^(6) ≈ δ^3 tau''' / h^3, truncation O(h^2 tau^(8)), round-off O(eps/h^3).
                let h = 5e-3;
                let f = |x: f64| seg.derivative(x, 3);
                let d3 = |h: f64| {
                    (f(tt + 1.5 * h) - 3.0 * f(tt + 0.5 * h) + 3.0 * f(tt - 0.5 * h)
                        - f(tt - 1.5 * h))
                        / h.powi(3)
                };
                // Richardson extrapolation removes the O(h^2) term.
                let fd6 = (4.0 * d3(0.5 * h) - d3(h)) / 3.0;
                assert!(
                    (fd6 - a6 * d0).abs() < 1e-4 * scale.max(1.0),
                    "FD EL at {tt}: fd {fd6} vs {}",
                    a6 * d0
                );
            }
        }
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let (s, e) = bc();
        for &(alpha, t) in &[(0.5, 0.9), (6.0, 0.9), (10.0, 1.5)] {
            let seg = Segment::solve(alpha, t, s, e).unwrap();
            let h = 1e-6;
            for i in 1..10 {
                let tt = t * i as f64 / 10.0;
                for j in 0..5 {
                    let fd = (seg.derivative(tt + h, j) - seg.derivative(tt - h, j)) / (2.0 * h);
                    let an = seg.derivative(tt, j + 1);
                    assert!(
                        (fd - an).abs() < 1e-5 * an.abs().max(1.0),
                        "alpha {alpha} order {j}: fd {fd} an {an}"
                    );
                }
                let k = seg.kin(tt);
                for j in 0..4 {
                    assert!((k[j] - seg.derivative(tt, j)).abs() < 1e-10 * k[j].abs().max(1.0));
                }
            }
        }
    }

    /// A perturbation vanishing with its first two derivatives at 0 and T.
    fn bump(t: f64, tt: f64, n: i32) -> f64 {
        let s = t / tt;
        (s * (1.0 - s)).powi(3) * (std::f64::consts::PI * n as f64 * s).sin()
    }

    /// Numerical cost by Simpson on the given function (jerk by central differences).
    fn cost_numeric(f: &dyn Fn(f64) -> (f64, f64), alpha: f64, tt: f64) -> f64 {
        let n = 4000;
        let h = tt / n as f64;
        let mut acc = 0.0;
        for i in 0..=n {
            let t = i as f64 * h;
            let (p, j) = f(t);
            let w = if i == 0 || i == n {
                1.0
            } else if i % 2 == 1 {
                4.0
            } else {
                2.0
            };
            acc += w * (j * j + alpha.powi(6) * p * p);
        }
        acc * h / 3.0
    }

    #[test]
    fn cost_is_minimal_against_perturbations() {
        let (s, e) = bc();
        for &(alpha, tt) in &[(0.0, 0.9), (1.0, 0.9), (6.0, 0.9), (10.0, 1.5)] {
            let seg = Segment::solve(alpha, tt, s, e).unwrap();
            let base = cost_numeric(&|t| (seg.derivative(t, 0), seg.derivative(t, 3)), alpha, tt);
            // Closed-form cost equals the numerical integral.
            let cf = seg.cost();
            assert!(
                (cf - base).abs() < 1e-6 * base.abs().max(1.0),
                "closed-form {cf} vs numeric {base}"
            );
            for n in 1..4 {
                for &eps in &[1e-3, -1e-3, 0.05, -0.05] {
                    let h = 1e-4;
                    // jerk of the bump by central differences of order 3
                    let pert = |t: f64| {
                        let b = |x: f64| eps * bump(x, tt, n);
                        let j3 = (b(t + 1.5 * h) - 3.0 * b(t + 0.5 * h) + 3.0 * b(t - 0.5 * h)
                            - b(t - 1.5 * h))
                            / h.powi(3);
                        (seg.derivative(t, 0) + b(t), seg.derivative(t, 3) + j3)
                    };
                    let c = cost_numeric(&pert, alpha, tt);
                    assert!(
                        c > base,
                        "alpha {alpha} n {n} eps {eps}: perturbed {c} <= optimal {base}"
                    );
                }
            }
        }
    }

    #[test]
    fn alpha_to_zero_approaches_the_quintic() {
        let (s, e) = bc();
        let tt = 0.9;
        let q = quintic(tt, s, e);
        let mut prev = f64::INFINITY;
        for &alpha in &[1.0, 0.3, 0.1, 0.01, 1e-4, 0.0] {
            let seg = Segment::solve(alpha, tt, s, e).unwrap();
            let err = (0..=20)
                .map(|i| {
                    let t = tt * i as f64 / 20.0;
                    (seg.derivative(t, 0) - q(t)).abs()
                })
                .fold(0.0f64, f64::max);
            assert!(
                err <= prev + 1e-15,
                "not monotone at alpha {alpha}: {err} > {prev}"
            );
            // The deviation is O(alpha^6).
            assert!(err < 1.0 * alpha.powi(6) + 1e-13, "alpha {alpha}: {err}");
            prev = err;
        }
    }

    #[test]
    fn bases_agree_across_the_switch() {
        let (s, e) = bc();
        let tt = 1.0;
        for &u in &[0.5, 1.0, 1.999_999_999, 2.0, 3.0, 4.0] {
            let a = Segment::solve(u / tt, tt, s, e).unwrap();
            let other = solve_with_basis(u / tt, tt, s, e, !a.uses_series());
            assert_ne!(a.uses_series(), other.uses_series());
            for i in 0..=10 {
                let t = tt * i as f64 / 10.0;
                for j in 0..4 {
                    let (x, y) = (a.derivative(t, j), other.derivative(t, j));
                    assert!(
                        (x - y).abs() < 1e-8 * x.abs().max(1.0),
                        "U {u} t {t} order {j}: {x} vs {y}"
                    );
                }
            }
        }
    }

    /// Test helper: solve with a chosen basis regardless of the switch.
    fn solve_with_basis(alpha: f64, tt: f64, s: Kin1, e: Kin1, series: bool) -> Segment {
        let uu = alpha * tt;
        if series == (uu < SERIES_SWITCH) {
            return Segment::solve(alpha, tt, s, e).unwrap();
        }
        if series {
            // Build the series system by hand.
            let u6 = uu.powi(6);
            let known = [s.pos, s.vel * tt, s.acc * tt * tt];
            let mut m = [[0.0; 3]; 3];
            let mut rhs = [0.0; 3];
            for j in 0..3 {
                for k in 3..6 {
                    let (r, f) = series_shift(k, j, u6);
                    m[j][k - 3] = f * psi_long(r, 1.0, u6);
                }
                let mut b = e.get(j) * tt.powi(j as i32);
                for k in 0..3 {
                    let (r, f) = series_shift(k, j, u6);
                    b -= known[k] * f * psi_long(r, 1.0, u6);
                }
                rhs[j] = b;
            }
            let x = lu_solve(m, rhs).unwrap();
            Segment {
                alpha,
                duration_s: tt,
                basis: series_basis(
                    [
                        s.pos,
                        s.vel,
                        s.acc,
                        x[0] / tt.powi(3),
                        x[1] / tt.powi(4),
                        x[2] / tt.powi(5),
                    ],
                    alpha,
                    tt,
                ),
            }
        } else {
            let (g0, d0, e0, m0) = exp_basis(0.0, uu);
            let (g1, d1, e1, m1) = exp_basis(uu, uu);
            let mut a = [[0.0; 6]; 6];
            let mut b = [0.0; 6];
            for j in 0..3 {
                a[j] = exp_row(j, g0, d0, e0, m0);
                a[j + 3] = exp_row(j, g1, d1, e1, m1);
                b[j] = s.get(j) / alpha.powi(j as i32);
                b[j + 3] = e.get(j) / alpha.powi(j as i32);
            }
            Segment {
                alpha,
                duration_s: tt,
                basis: Basis::Exp {
                    c: lu_solve(a, b).unwrap(),
                },
            }
        }
    }

    /// psi with many terms (valid for larger U, used only at s = 1 in the test helper).
    fn psi_long(k: usize, s: f64, u6: f64) -> f64 {
        let mut acc = 0.0;
        let mut term = s.powi(k as i32) * INV_FACT[k];
        let x = u6 * s.powi(6);
        for n in 0..40 {
            acc += term;
            let m = 6 * n + k;
            term *= x / ((m + 1) * (m + 2) * (m + 3) * (m + 4) * (m + 5) * (m + 6)) as f64;
        }
        acc
    }

    #[test]
    fn stable_for_large_alpha_t() {
        let (s, e) = bc();
        for &(alpha, tt) in &[(20.0, 1.0), (13.3, 1.5), (40.0, 1.5), (100.0, 1.0)] {
            let seg = Segment::solve(alpha, tt, s, e).unwrap();
            check_bc(&seg, s, e, 1e-9);
            for i in 0..=100 {
                let k = seg.kin(tt * i as f64 / 100.0);
                assert!(k.iter().all(|v| v.is_finite()));
            }
        }
    }

    #[test]
    fn grid_sampling_matches_direct_evaluation() {
        let (s, e) = bc();
        for &(alpha, tt) in &[
            (0.0, 0.9),
            (1.0, 0.9),
            (6.0, 0.93),
            (10.0, 1.5),
            (25.0, 1.5),
        ] {
            let seg = Segment::solve(alpha, tt, s, e).unwrap();
            let dt = 0.01;
            let t0 = 0.003;
            let n = ((tt - t0) / dt) as usize + 1;
            let mut out = vec![Kin1::default(); n];
            seg.sample_into(t0, dt, &mut out);
            for (k, o) in out.iter().enumerate() {
                let d = seg.state(t0 + k as f64 * dt);
                for (x, y) in [(o.pos, d.pos), (o.vel, d.vel), (o.acc, d.acc)] {
                    assert!(
                        (x - y).abs() < 1e-10 * y.abs().max(1.0),
                        "alpha {alpha} k {k}"
                    );
                }
            }
        }
    }

    #[test]
    fn block_sampling_equals_sample_into() {
        let (s, e) = bc();
        for &(alpha, tt) in &[
            (0.0, 0.9),
            (0.1, 0.2),
            (1.0, 1.5),
            (1.9, 1.0),
            (6.0, 0.93),
            (10.0, 1.5),
            (25.0, 1.5),
        ] {
            let seg = Segment::solve(alpha, tt, s, e).unwrap();
            for (dt, t0) in [(0.01, 0.004), (0.01, 0.0), (0.002, 0.001)] {
                let n = ((tt - t0) / dt) as usize + 1;
                let mut aos = vec![Kin1::default(); n];
                seg.sample_into(t0, dt, &mut aos);
                let m = n.div_ceil(BLOCK) * BLOCK;
                let (mut p, mut v, mut a) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
                assert!(!seg.sample_blocks(None, t0, dt, n, [&mut p[..m - 1], &mut v, &mut a]));
                let tb = BlockTables::new(alpha, dt);
                let (mut p2, mut v2, mut a2) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
                assert!(seg.sample_blocks(Some(&tb), t0, dt, n, [&mut p2, &mut v2, &mut a2]));
                assert!(seg.sample_blocks(None, t0, dt, n, [&mut p, &mut v, &mut a]));
                assert_eq!(
                    (&p, &v, &a),
                    (&p2, &v2, &a2),
                    "cached tables give the same samples"
                );
                // Round-off relative to each quantity's size over the segment.
                let scale =
                    |f: fn(&Kin1) -> f64| aos.iter().map(|k| f(k).abs()).fold(1.0, f64::max);
                let sc = [scale(|k| k.pos), scale(|k| k.vel), scale(|k| k.acc)];
                for k in 0..n {
                    let pairs = [(p[k], aos[k].pos), (v[k], aos[k].vel), (a[k], aos[k].acc)];
                    for (i, (x, y)) in pairs.into_iter().enumerate() {
                        assert!(
                            (x - y).abs() <= 1e-13 * sc[i],
                            "alpha {alpha} dt {dt} k {k}: {x} vs {y}"
                        );
                    }
                }
                // The padding continues the closed form.
                for k in n..m {
                    let d = seg.state(t0 + k as f64 * dt);
                    assert!((p[k] - d.pos).abs() <= 1e-10 * d.pos.abs().max(1.0));
                }
            }
        }
    }

    #[test]
    fn rest_to_rest_is_zero_and_bad_inputs_are_named() {
        let z = Kin1::default();
        let seg = Segment::solve(0.1, 0.2, z, z).unwrap();
        assert_eq!(seg.derivative(0.1, 0), 0.0);
        let err = Segment::solve(-1.0, 1.0, z, z).unwrap_err();
        assert!(err.to_string().contains("alpha"));
        let err = Segment::solve(1.0, 0.0, z, z).unwrap_err();
        assert!(err.to_string().contains("duration_s"));
        let bad = Kin1 { vel: f64::NAN, ..z };
        assert!(
            Segment::solve(1.0, 1.0, bad, z)
                .unwrap_err()
                .to_string()
                .contains("start.vel")
        );
    }

    #[test]
    fn exp_basis_ends_are_exp_basis_bit_for_bit() {
        let bits = |e: ExpValues| [e.0, e.1, e.2.0, e.2.1, e.3.0, e.3.1].map(f64::to_bits);
        let mut x = 0x2545_f491_4f6c_dd1d_u64;
        let mut uus: Vec<f64> = (0..=580).map(|k| 2.0 + 0.1 * k as f64).collect();
        for _ in 0..2000 {
            // A xorshift draw in [2, 62).
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            uus.push(2.0 + 60.0 * (x >> 11) as f64 / (1u64 << 53) as f64);
        }
        for uu in uus {
            let [a, b] = exp_basis_ends(uu);
            assert_eq!(bits(a), bits(exp_basis(0.0, uu)), "start, U = {uu}");
            assert_eq!(bits(b), bits(exp_basis(uu, uu)), "end, U = {uu}");
        }
    }

    #[test]
    fn rest_to_rest_without_a_system_equals_the_solved_system() {
        let z = Kin1::default();
        for &alpha in &[0.0, 0.5, 2.0, 5.0, 9.0, 20.0] {
            for &tt in &[0.05, 0.2, 0.2000000000000002, 0.7, 1.5, 3.0] {
                let fast = Segment::solve(alpha, tt, z, z).unwrap();
                let solved = Segment {
                    alpha,
                    duration_s: tt,
                    basis: Segment::solve_basis(alpha, tt, z, z).unwrap(),
                };
                // Zero coefficients either way (the solved system may give -0).
                assert_eq!(fast, solved, "alpha {alpha} T {tt}");
                assert!(fast.is_zero());
                for j in 0..4 {
                    assert_eq!(fast.derivative(0.3 * tt, j), 0.0);
                }
            }
        }
    }

    #[test]
    fn series_derivatives6_equals_derivative_bit_for_bit() {
        let mut x = 0x9e37_79b9_7f4a_7c15_u64;
        let mut draw = |lo: f64, hi: f64| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            lo + (hi - lo) * (x >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut series = 0;
        for _ in 0..300 {
            let (alpha, tt) = (draw(0.0, 8.0), draw(0.05, 1.6));
            let k = |d: &mut dyn FnMut(f64, f64) -> f64| Kin1 {
                pos: d(-1.0, 1.0),
                vel: d(-5.0, 5.0),
                acc: d(-50.0, 50.0),
            };
            let (s, e) = (k(&mut draw), k(&mut draw));
            let seg = Segment::solve(alpha, tt, s, e).unwrap();
            if !seg.uses_series() {
                continue;
            }
            series += 1;
            for t in [0.0, 0.3 * tt, tt, 1.7 * tt] {
                let d6 = seg.derivatives6(t);
                for (j, v) in d6.iter().enumerate() {
                    assert_eq!(v.to_bits(), seg.derivative(t, j).to_bits(), "j {j} t {t}");
                }
            }
        }
        assert!(series > 50 && series < 300, "{series} series segments");
    }

    #[test]
    fn psi_at_one_is_the_horner_sum() {
        for terms in 1..=SERIES_TERMS {
            for &uu in &[0.0, 0.3, 1.0, 1.7, 1.999] {
                let u6 = f64::powi(uu, 6);
                for r in 0..6 {
                    let mut acc = 0.0;
                    for n in (0..terms).rev() {
                        acc = acc * u6 + INV_FACT[6 * n + r];
                    }
                    assert_eq!(acc.to_bits(), psi(r, 1.0, u6, terms).to_bits());
                }
            }
        }
    }
}
