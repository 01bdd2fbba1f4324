//! Branch-free elementary functions for loops the compiler vectorises (the planner's
//! inverse kinematics over a reference's samples).
//!
//! [`atan2`] has no data-dependent branch (every case is a select), so a loop calling it
//! over arrays becomes SIMD code; libm's `atan2` is a call with branches per value.
//!
//! Algorithm: with `a = min(|x|, |y|)`, `b = max(|x|, |y|)`, the reduced argument is
//! `z = a / b` if `a <= tan(pi/8) b`, else `z = (a - b) / (a + b)` with an offset `pi/4`
//! (`atan(t) = pi/4 + atan((t - 1)/(t + 1))`), so `|z| <= tan(pi/8) = 0.4142`; then
//! `atan(z) = z - z (z^2 P_odd(z^4) + z^4 P_even(z^4))`, the odd minimax polynomial of
//! degree 23 (11 coefficients) of fdlibm's `s_atan.c` for `|z| < 7/16` (error below one
//! ulp there); the octant is restored by `pi/2 - r` (`|y| > |x|`), `pi - r` (`x < 0`) and
//! the sign of `y`.
//!
//! Accuracy (tested against `f64::atan2` over all four quadrants, magnitudes 1e-3..1e3
//! and the octant edges): maximum absolute error below 1e-15 rad (4.4e-16 measured, one
//! ulp of pi). Not handled: infinite arguments and `atan2(±0, x)` signs (callers pass
//! finite values and check the result for NaN).
//!
//! [`sin_cos`]: `x = k pi/2 + r` with `k = round(2 x / pi)` and `r` by a three-part
//! Cody-Waite reduction (exact to ~1e-32 for `|x| <= 1e5`; larger arguments go to libm),
//! then fdlibm's `__kernel_sin` / `__kernel_cos` minimax polynomials on `|r| <= pi/4`
//! (degree 13 and 14) and the quadrant's swap and signs: no call and no table, about a
//! third of libm's `sincos` here. Error against `f64::sin_cos` below 3e-16 absolute
//! (tested on `[-100, 100]`).

/// fdlibm's minimax coefficients `aT[0..=10]` of `atan(z) = z - z sum_k aT[k] z^(2k+2)`,
/// written with the published digits (each parses to the same `f64`).
#[allow(clippy::excessive_precision)]
const AT: [f64; 11] = [
    3.333_333_333_333_293_2e-1,
    -1.999_999_999_987_648_3e-1,
    1.428_571_427_250_346_6e-1,
    -1.111_111_040_546_235_6e-1,
    9.090_887_133_436_506_6e-2,
    -7.691_876_205_044_83e-2,
    6.661_073_137_387_531_2e-2,
    -5.833_570_133_790_573_5e-2,
    4.976_877_994_615_932_4e-2,
    -3.653_157_274_421_691_6e-2,
    1.628_582_011_536_578_2e-2,
];

/// `tan(pi/8) = sqrt(2) - 1`.
const TAN_PI_8: f64 = 0.414_213_562_373_095_03;

/// `atan(z)` for `|z| <= tan(pi/8)` by the minimax polynomial.
#[inline(always)]
fn atan_reduced(z: f64) -> f64 {
    let z2 = z * z;
    let w = z2 * z2;
    // Odd and even coefficient chains in w (independent, for instruction-level parallelism).
    let s1 = z2 * (AT[0] + w * (AT[2] + w * (AT[4] + w * (AT[6] + w * (AT[8] + w * AT[10])))));
    let s2 = w * (AT[1] + w * (AT[3] + w * (AT[5] + w * (AT[7] + w * AT[9]))));
    z - z * (s1 + s2)
}

/// Branch-free `atan2(y, x)` in rad, `(-pi, pi]`, for finite `x`, `y` not both zero
/// (see the module documentation for the algorithm and its accuracy).
#[inline(always)]
pub fn atan2(y: f64, x: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};
    let (ax, ay) = (x.abs(), y.abs());
    let swap = ay > ax;
    let a = if swap { ax } else { ay };
    let b = if swap { ay } else { ax };
    let big = a > TAN_PI_8 * b;
    let num = if big { a - b } else { a };
    let den = if big { a + b } else { b };
    let off = if big { FRAC_PI_4 } else { 0.0 };
    let r = off + atan_reduced(num / den);
    let r = if swap { FRAC_PI_2 - r } else { r };
    let r = if x < 0.0 { PI - r } else { r };
    if y < 0.0 { -r } else { r }
}

/// fdlibm's `__kernel_sin` coefficients `S1..S6`: `sin r = r + r^3 sum S_k r^(2k-2)`
/// (also the simulator's lane `sin_cos`, which must give the same bits).
#[allow(clippy::excessive_precision)]
pub const SIN: [f64; 6] = [
    -1.666_666_666_666_663_243_48e-1,
    8.333_333_333_322_489_461_24e-3,
    -1.984_126_982_985_794_931_34e-4,
    2.755_731_370_707_006_767_89e-6,
    -2.505_076_025_340_686_341_95e-8,
    1.589_690_995_211_550_102_21e-10,
];

/// fdlibm's `__kernel_cos` coefficients `C1..C6`: `cos r = 1 - r^2/2 + r^4 sum C_k r^(2k-2)`
/// (also the simulator's lane `sin_cos`).
#[allow(clippy::excessive_precision)]
pub const COS: [f64; 6] = [
    4.166_666_666_666_660_190_37e-2,
    -1.388_888_888_887_410_957_49e-3,
    2.480_158_728_947_672_941_78e-5,
    -2.755_731_435_139_066_330_35e-7,
    2.087_572_321_298_174_827_90e-9,
    -1.135_964_755_778_819_482_65e-11,
];

/// `(sin x, cos x)` (see the module documentation for the algorithm and its accuracy);
/// `|x| > 1e5` and non-finite `x` go to `f64::sin_cos`.
#[inline(always)]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if in_range(x) {
        sin_cos_reduced(x)
    } else {
        x.sin_cos()
    }
}

/// [`sin_cos`] of `N` angles at once: the polynomial path for all lanes without a branch
/// (straight-line code the compiler vectorises), then libm for any lane out of its range.
#[inline(always)]
pub fn sin_cos_lanes<const N: usize>(x: [f64; N]) -> ([f64; N], [f64; N]) {
    let mut s = [0.0; N];
    let mut c = [0.0; N];
    for i in 0..N {
        (s[i], c[i]) = sin_cos_reduced(x[i]);
    }
    for i in 0..N {
        if !in_range(x[i]) {
            (s[i], c[i]) = x[i].sin_cos();
        }
    }
    (s, c)
}

/// `|x| <= 1e5` (false for NaN), the range of the three-part reduction.
#[inline(always)]
fn in_range(x: f64) -> bool {
    x.abs() <= 1e5
}

/// The polynomial `sin_cos` for `|x| <= 1e5` (garbage outside; no branch).
#[inline(always)]
fn sin_cos_reduced(x: f64) -> (f64, f64) {
    // pi/2 in three parts (fdlibm's pio2_1, pio2_2, pio2_3): 33 + 33 + 53 bits.
    #![allow(clippy::excessive_precision)]
    const PIO2_1: f64 = 1.570_796_326_734_125_614_17;
    const PIO2_2: f64 = 6.077_100_506_303_965_976_6e-11;
    const PIO2_3: f64 = 2.022_266_248_711_166_455_8e-21;
    const TWO_OVER_PI: f64 = std::f64::consts::FRAC_2_PI;
    // Round to nearest by the 1.5 * 2^52 shift (exact for |y| < 2^51; `f64::round` is a
    // library call without SSE4.1). Ties go to even, which is as good a quadrant.
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    let y = x * TWO_OVER_PI + SHIFT;
    let k = y - SHIFT;
    let r = ((x - k * PIO2_1) - k * PIO2_2) - k * PIO2_3;
    let z = r * r;
    let ps = SIN[0] + z * (SIN[1] + z * (SIN[2] + z * (SIN[3] + z * (SIN[4] + z * SIN[5]))));
    let s = r + r * z * ps;
    let pc = COS[0] + z * (COS[1] + z * (COS[2] + z * (COS[3] + z * (COS[4] + z * COS[5]))));
    let c = 1.0 - 0.5 * z + z * z * pc;
    // Quadrant k mod 4: (s, c), (c, -s), (-s, -c), (-c, s). The shifted y holds
    // 2^51 + k in its mantissa, so its two lowest bits are k mod 4 (also for k < 0):
    // a bit mask instead of a float-to-integer conversion, which has no four-lane
    // instruction before AVX-512.
    let q = (y.to_bits() & 3) as i64;
    let (sn, cs) = if q & 1 == 0 { (s, c) } else { (c, s) };
    let sn = if q & 2 == 0 { sn } else { -sn };
    let cs = if (q + 1) & 2 == 0 { cs } else { -cs };
    (sn, cs)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn sin_cos_matches_std() {
        let mut worst = 0.0f64;
        let n = 400_000;
        for k in 0..=n {
            let x = -100.0 + 200.0 * k as f64 / n as f64;
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            worst = worst.max((s - s0).abs()).max((c - c0).abs());
        }
        // Near multiples of pi/4 and pi/2, where the quadrant and the reduction switch.
        for m in -400..=400 {
            let base = m as f64 * std::f64::consts::FRAC_PI_4;
            for d in [-1e-12, -1e-15, 0.0, 1e-15, 1e-12] {
                let x = base + d;
                let (s, c) = sin_cos(x);
                let (s0, c0) = x.sin_cos();
                worst = worst.max((s - s0).abs()).max((c - c0).abs());
            }
        }
        assert!(worst < 3e-16, "max |sin_cos - std| = {worst:e}");
        assert_eq!(sin_cos(1e6), 1e6f64.sin_cos());
        assert!(sin_cos(f64::NAN).0.is_nan());
        // The lane form: the same values, libm for the lanes out of range.
        let xs = [0.3, -2.9, 1e6, f64::NAN, 77.7];
        let (s, c) = sin_cos_lanes(xs);
        for i in 0..xs.len() {
            let (s1, c1) = sin_cos(xs[i]);
            assert!(s[i].to_bits() == s1.to_bits() || (s[i].is_nan() && s1.is_nan()));
            assert!(c[i].to_bits() == c1.to_bits() || (c[i].is_nan() && c1.is_nan()));
        }
    }

    fn err(y: f64, x: f64) -> f64 {
        (atan2(y, x) - y.atan2(x)).abs()
    }

    #[test]
    fn matches_std_atan2_on_a_dense_circle_and_the_octant_edges() {
        let mut worst = 0.0f64;
        let n = 200_000;
        for k in 0..n {
            let phi = -std::f64::consts::PI + std::f64::consts::TAU * (k as f64 + 0.5) / n as f64;
            for r in [1e-3, 0.7, 1.0, 3.1, 1e3] {
                let (s, c) = phi.sin_cos();
                worst = worst.max(err(r * s, r * c));
            }
        }
        // Octant edges: |y| = |x|, |y| = tan(pi/8) |x| (either side), the axes.
        let t = TAN_PI_8;
        for &(y, x) in &[
            (1.0, 1.0),
            (-1.0, 1.0),
            (1.0, -1.0),
            (-1.0, -1.0),
            (t, 1.0),
            (t * (1.0 + 1e-15), 1.0),
            (t * (1.0 - 1e-15), 1.0),
            (1.0, t),
            (-t, -1.0),
            (0.0, 1.0),
            (1.0, 0.0),
            (-1.0, 0.0),
            (0.0, -1.0),
            (1e-300, 1.0),
            (1.0, 1e-300),
        ] {
            worst = worst.max(err(y, x));
        }
        assert!(worst < 1e-15, "max |atan2 - std| = {worst:e} rad");
    }

    #[test]
    fn proptest_matches_std_atan2_at_random_points() {
        lbic_core::testing::seeded_runner(20_000, 5)
            .run(&(-1e3f64..1e3, -1e3f64..1e3, -6i32..6), |(y, x, e)| {
                let s = 10f64.powi(e);
                prop_assume!(x != 0.0 || y != 0.0);
                prop_assert!(err(y * s, x) < 1e-15, "{y} {x} {s}");
                Ok(())
            })
            .unwrap();
    }
}
