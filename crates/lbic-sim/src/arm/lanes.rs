//! Four `f64` lanes (one per DoF) for the simulator's fast path: the per-DoF torque loops,
//! the RK4 combinations, the pressure factors and the `sin_cos` of the joint angles are
//! written once over [`Lanes`] and compiled twice:
//! - [`Scalar4`], four scalar operations per lane operation (the baseline build);
//! - `Avx4` (x86-64), one 256-bit AVX instruction per lane operation, used only inside
//!   the simulator's `#[target_feature(enable = "avx2")]` substep loop (the compiler
//!   vectorised the `[f64; 4]` loops as pairs of two-lane operations there).
//!
//! Every lane operation is the same IEEE 754 operation in both (add, subtract, multiply,
//! divide, square root: correctly rounded; negation and absolute value: the sign bit;
//! comparisons: ordered, false with a NaN), so the two builds give the same bits.
//! [`Lanes::max0`] and [`Lanes::min0`] are defined as `maxpd(x, 0)` / `minpd(x, 0)`
//! are: `x` if `x > 0` (`x < 0`), else `+0` (also for a NaN and for `-0`), which is what
//! `f64::max(x, 0.0)` / `f64::min(x, 0.0)` return except possibly the sign of a zero
//! result (IEEE leaves it open there); the simulator only adds such a zero to a non-zero
//! torque or multiplies it, so the sign never reaches the state.

use std::ops::{Add, Div, Mul, Neg, Sub};

// fdlibm's kernel coefficients: the scalar `sin_cos`'s own, so that both give the same bits.
use lbic_arm::fastmath::{COS, SIN};

/// Four `f64` lanes with the IEEE operations of the simulator's fast path.
pub(crate) trait Lanes:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// Per-lane truth values of a comparison.
    type Mask: Copy;
    /// All lanes `v`.
    fn splat(v: f64) -> Self;
    /// Lane `i` = `a[i]`.
    fn from_array(a: [f64; 4]) -> Self;
    /// The lanes as an array.
    fn to_array(self) -> [f64; 4];
    /// Square root per lane.
    fn sqrt(self) -> Self;
    /// Absolute value per lane (clears the sign bit).
    fn abs(self) -> Self;
    /// `x` where `x > 0`, else `+0` (NaN and `-0` too): `maxpd(x, 0)`.
    fn max0(self) -> Self;
    /// `x` where `x < 0`, else `+0` (NaN and `-0` too): `minpd(x, 0)`.
    fn min0(self) -> Self;
    /// `self > o` per lane (false with a NaN).
    fn gt(self, o: Self) -> Self::Mask;
    /// `self < o` per lane (false with a NaN).
    fn lt(self, o: Self) -> Self::Mask;
    /// `self <= o` per lane (false with a NaN).
    fn le(self, o: Self) -> Self::Mask;
    /// Lane-wise or.
    fn or(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    /// Lane-wise exclusive or.
    fn xor(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    /// `a` where `m`, else `b`.
    fn select(m: Self::Mask, a: Self, b: Self) -> Self;
    /// `true` if every lane of `m` is set.
    fn all(m: Self::Mask) -> bool;
    /// `(x.to_bits() & bit) != 0` per lane, for a single-bit `bit`.
    fn bit_set(self, bit: u64) -> Self::Mask;
    /// `[x1, x2, x3, 0]`.
    fn shift_down(self) -> Self;
    /// The mask with lane `i` set iff `m[i]`.
    fn mask(m: [bool; 4]) -> Self::Mask;
}

/// The baseline lanes: an array, each operation a loop over the four values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Scalar4(pub [f64; 4]);

macro_rules! scalar_binop {
    ($tr:ident, $f:ident, $op:tt) => {
        impl $tr for Scalar4 {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                Scalar4(std::array::from_fn(|i| self.0[i] $op o.0[i]))
            }
        }
    };
}
scalar_binop!(Add, add, +);
scalar_binop!(Sub, sub, -);
scalar_binop!(Mul, mul, *);
scalar_binop!(Div, div, /);

impl Neg for Scalar4 {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Scalar4(self.0.map(|v| -v))
    }
}

impl Lanes for Scalar4 {
    type Mask = [bool; 4];
    #[inline(always)]
    fn splat(v: f64) -> Self {
        Scalar4([v; 4])
    }
    #[inline(always)]
    fn from_array(a: [f64; 4]) -> Self {
        Scalar4(a)
    }
    #[inline(always)]
    fn to_array(self) -> [f64; 4] {
        self.0
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        Scalar4(self.0.map(f64::sqrt))
    }
    #[inline(always)]
    fn abs(self) -> Self {
        Scalar4(self.0.map(f64::abs))
    }
    #[inline(always)]
    fn max0(self) -> Self {
        Scalar4(self.0.map(|v| if v > 0.0 { v } else { 0.0 }))
    }
    #[inline(always)]
    fn min0(self) -> Self {
        Scalar4(self.0.map(|v| if v < 0.0 { v } else { 0.0 }))
    }
    #[inline(always)]
    fn gt(self, o: Self) -> [bool; 4] {
        std::array::from_fn(|i| self.0[i] > o.0[i])
    }
    #[inline(always)]
    fn lt(self, o: Self) -> [bool; 4] {
        std::array::from_fn(|i| self.0[i] < o.0[i])
    }
    #[inline(always)]
    fn le(self, o: Self) -> [bool; 4] {
        std::array::from_fn(|i| self.0[i] <= o.0[i])
    }
    #[inline(always)]
    fn or(a: [bool; 4], b: [bool; 4]) -> [bool; 4] {
        std::array::from_fn(|i| a[i] | b[i])
    }
    #[inline(always)]
    fn xor(a: [bool; 4], b: [bool; 4]) -> [bool; 4] {
        std::array::from_fn(|i| a[i] ^ b[i])
    }
    #[inline(always)]
    fn select(m: [bool; 4], a: Self, b: Self) -> Self {
        Scalar4(std::array::from_fn(|i| if m[i] { a.0[i] } else { b.0[i] }))
    }
    #[inline(always)]
    fn all(m: [bool; 4]) -> bool {
        m[0] & m[1] & m[2] & m[3]
    }
    #[inline(always)]
    fn bit_set(self, bit: u64) -> [bool; 4] {
        self.0.map(|v| v.to_bits() & bit != 0)
    }
    #[inline(always)]
    fn shift_down(self) -> Self {
        Scalar4([self.0[1], self.0[2], self.0[3], 0.0])
    }
    #[inline(always)]
    fn mask(m: [bool; 4]) -> [bool; 4] {
        m
    }
}

#[cfg(target_arch = "x86_64")]
pub(crate) use avx::Avx4;

#[cfg(target_arch = "x86_64")]
mod avx {
    use std::arch::x86_64::*;
    use std::ops::{Add, Div, Mul, Neg, Sub};

    use super::Lanes;

    /// The AVX lanes: one `__m256d`.
    ///
    /// Only for code compiled with AVX2 enabled (the simulator's
    /// `#[target_feature(enable = "avx2")]` substep loop, entered after
    /// `is_x86_feature_detected!("avx2")`): every method is `#[inline(always)]` so that it
    /// is compiled inside that function, where the AVX intrinsics are available. Each
    /// `unsafe` block below relies on this (the intrinsics' only requirement is the CPU
    /// feature).
    #[derive(Debug, Clone, Copy)]
    pub(crate) struct Avx4(__m256d);

    macro_rules! avx_binop {
        ($tr:ident, $f:ident, $intr:ident) => {
            impl $tr for Avx4 {
                type Output = Self;
                #[inline(always)]
                fn $f(self, o: Self) -> Self {
                    // SAFETY: used only where AVX2 is enabled (see the type's documentation).
                    Avx4(unsafe { $intr(self.0, o.0) })
                }
            }
        };
    }
    avx_binop!(Add, add, _mm256_add_pd);
    avx_binop!(Sub, sub, _mm256_sub_pd);
    avx_binop!(Mul, mul, _mm256_mul_pd);
    avx_binop!(Div, div, _mm256_div_pd);

    impl Neg for Avx4 {
        type Output = Self;
        #[inline(always)]
        fn neg(self) -> Self {
            // SAFETY: as above.
            Avx4(unsafe { _mm256_xor_pd(self.0, _mm256_set1_pd(-0.0)) })
        }
    }

    impl Lanes for Avx4 {
        type Mask = __m256d;
        #[inline(always)]
        fn splat(v: f64) -> Self {
            // SAFETY: as above.
            Avx4(unsafe { _mm256_set1_pd(v) })
        }
        #[inline(always)]
        fn from_array(a: [f64; 4]) -> Self {
            // SAFETY: as above; the load reads the four values of `a`.
            Avx4(unsafe { _mm256_loadu_pd(a.as_ptr()) })
        }
        #[inline(always)]
        fn to_array(self) -> [f64; 4] {
            let mut out = [0.0; 4];
            // SAFETY: as above; the store writes the four values of `out`.
            unsafe { _mm256_storeu_pd(out.as_mut_ptr(), self.0) };
            out
        }
        #[inline(always)]
        fn sqrt(self) -> Self {
            // SAFETY: as above.
            Avx4(unsafe { _mm256_sqrt_pd(self.0) })
        }
        #[inline(always)]
        fn abs(self) -> Self {
            // SAFETY: as above.
            Avx4(unsafe { _mm256_andnot_pd(_mm256_set1_pd(-0.0), self.0) })
        }
        #[inline(always)]
        fn max0(self) -> Self {
            // maxpd returns its second operand (+0) for a NaN and for two zeros.
            // SAFETY: as above.
            Avx4(unsafe { _mm256_max_pd(self.0, _mm256_setzero_pd()) })
        }
        #[inline(always)]
        fn min0(self) -> Self {
            // SAFETY: as above.
            Avx4(unsafe { _mm256_min_pd(self.0, _mm256_setzero_pd()) })
        }
        #[inline(always)]
        fn gt(self, o: Self) -> __m256d {
            // SAFETY: as above.
            unsafe { _mm256_cmp_pd::<_CMP_GT_OQ>(self.0, o.0) }
        }
        #[inline(always)]
        fn lt(self, o: Self) -> __m256d {
            // SAFETY: as above.
            unsafe { _mm256_cmp_pd::<_CMP_LT_OQ>(self.0, o.0) }
        }
        #[inline(always)]
        fn le(self, o: Self) -> __m256d {
            // SAFETY: as above.
            unsafe { _mm256_cmp_pd::<_CMP_LE_OQ>(self.0, o.0) }
        }
        #[inline(always)]
        fn or(a: __m256d, b: __m256d) -> __m256d {
            // SAFETY: as above.
            unsafe { _mm256_or_pd(a, b) }
        }
        #[inline(always)]
        fn xor(a: __m256d, b: __m256d) -> __m256d {
            // SAFETY: as above.
            unsafe { _mm256_xor_pd(a, b) }
        }
        #[inline(always)]
        fn select(m: __m256d, a: Self, b: Self) -> Self {
            // blendv takes its second operand where the mask's sign bit is set.
            // SAFETY: as above.
            Avx4(unsafe { _mm256_blendv_pd(b.0, a.0, m) })
        }
        #[inline(always)]
        fn all(m: __m256d) -> bool {
            // SAFETY: as above.
            unsafe { _mm256_movemask_pd(m) == 0b1111 }
        }
        #[inline(always)]
        fn bit_set(self, bit: u64) -> __m256d {
            // SAFETY: as above (AVX2 integer compare).
            unsafe {
                let b = _mm256_set1_epi64x(bit as i64);
                let v = _mm256_and_si256(_mm256_castpd_si256(self.0), b);
                _mm256_castsi256_pd(_mm256_cmpeq_epi64(v, b))
            }
        }
        #[inline(always)]
        fn shift_down(self) -> Self {
            // SAFETY: as above (AVX2 lane permutation).
            Avx4(unsafe {
                let p = _mm256_permute4x64_pd::<0b00_11_10_01>(self.0);
                _mm256_blend_pd::<0b1000>(p, _mm256_setzero_pd())
            })
        }
        #[inline(always)]
        fn mask(m: [bool; 4]) -> __m256d {
            let l = |b: bool| -i64::from(b);
            // SAFETY: as above.
            unsafe { _mm256_castsi256_pd(_mm256_set_epi64x(l(m[3]), l(m[2]), l(m[1]), l(m[0]))) }
        }
    }
}

/// `(sin x, cos x)` per lane: `lbic_arm::fastmath::sin_cos_lanes` (Cody-Waite reduction
/// by `pi/2` in three parts, fdlibm's kernels, the quadrant from the two low bits of the
/// shifted `2 x / pi`) as lane operations, the same operations in the same order, so the
/// same bits (tested); lanes with `|x| > 1e5` or a NaN go to libm's `sin_cos`.
#[inline(always)]
pub(crate) fn sin_cos<V: Lanes>(x: V) -> (V, V) {
    #![allow(clippy::excessive_precision)]
    const PIO2_1: f64 = 1.570_796_326_734_125_614_17;
    const PIO2_2: f64 = 6.077_100_506_303_965_976_6e-11;
    const PIO2_3: f64 = 2.022_266_248_711_166_455_8e-21;
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    let c = V::splat;
    let y = x * c(std::f64::consts::FRAC_2_PI) + c(SHIFT);
    let k = y - c(SHIFT);
    let r = ((x - k * c(PIO2_1)) - k * c(PIO2_2)) - k * c(PIO2_3);
    let z = r * r;
    let ps = c(SIN[0])
        + z * (c(SIN[1]) + z * (c(SIN[2]) + z * (c(SIN[3]) + z * (c(SIN[4]) + z * c(SIN[5])))));
    let s = r + r * z * ps;
    let pc = c(COS[0])
        + z * (c(COS[1]) + z * (c(COS[2]) + z * (c(COS[3]) + z * (c(COS[4]) + z * c(COS[5])))));
    let co = c(1.0) - c(0.5) * z + z * z * pc;
    // Quadrant k mod 4 in the two low mantissa bits of y: (s, c), (c, -s), (-s, -c), (-c, s).
    let odd = y.bit_set(1);
    let high = y.bit_set(2);
    let sn = V::select(odd, co, s);
    let cs = V::select(odd, s, co);
    let sn = V::select(high, -sn, sn);
    let cs = V::select(V::xor(odd, high), -cs, cs);
    let in_range = x.abs().le(c(1e5));
    if V::all(in_range) {
        return (sn, cs);
    }
    let (xs, mut s4, mut c4) = (x.to_array(), sn.to_array(), cs.to_array());
    for i in 0..4 {
        let inside = xs[i].abs() <= 1e5;
        if !inside {
            (s4[i], c4[i]) = xs[i].sin_cos();
        }
    }
    (V::from_array(s4), V::from_array(c4))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arguments() -> Vec<[f64; 4]> {
        let mut v = Vec::new();
        use rand::RngExt;
        let mut rng = lbic_core::rng_for(17, "lanes");
        for k in 0..20_000 {
            let scale = [1.0, 4.0, 40.0, 2e5][k % 4];
            v.push(std::array::from_fn(|_| rng.random_range(-scale..scale)));
        }
        v.push([0.0, -0.0, f64::NAN, 1e5]);
        v.push([f64::INFINITY, -1e5, 1e5 + 1.0, std::f64::consts::FRAC_PI_4]);
        v.push([
            -std::f64::consts::FRAC_PI_4,
            std::f64::consts::PI,
            1e-300,
            -3.0,
        ]);
        v
    }

    fn bits(a: [f64; 4]) -> [u64; 4] {
        a.map(|v| if v.is_nan() { u64::MAX } else { v.to_bits() })
    }

    #[test]
    fn lane_sin_cos_is_lbic_arms_bit_for_bit() {
        for x in arguments() {
            let (s, c) = lbic_arm::fastmath::sin_cos_lanes(x);
            let (s4, c4) = sin_cos(Scalar4(x));
            assert_eq!(bits(s4.0), bits(s), "{x:?}");
            assert_eq!(bits(c4.0), bits(c), "{x:?}");
            #[cfg(target_arch = "x86_64")]
            if std::is_x86_feature_detected!("avx2") {
                // SAFETY: AVX2 is present (checked just above).
                let (sa, ca) = unsafe { avx_sin_cos(x) };
                assert_eq!(bits(sa), bits(s), "{x:?}");
                assert_eq!(bits(ca), bits(c), "{x:?}");
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn avx_sin_cos(x: [f64; 4]) -> ([f64; 4], [f64; 4]) {
        let (s, c) = sin_cos(Avx4::from_array(x));
        (s.to_array(), c.to_array())
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn avx_ops(a: [f64; 4], b: [f64; 4]) -> Vec<[f64; 4]> {
        let (x, y) = (Avx4::from_array(a), Avx4::from_array(b));
        let one = Avx4::splat(1.0);
        let m = |m| Avx4::select(m, one, -one).to_array();
        vec![
            (x + y).to_array(),
            (x - y).to_array(),
            (x * y).to_array(),
            (x / y).to_array(),
            (-x).to_array(),
            x.sqrt().to_array(),
            x.abs().to_array(),
            x.max0().to_array(),
            x.min0().to_array(),
            m(x.gt(y)),
            m(x.lt(y)),
            m(x.le(y)),
            m(Avx4::or(x.gt(y), x.lt(Avx4::splat(0.0)))),
            m(Avx4::xor(x.gt(y), x.lt(Avx4::splat(0.0)))),
            m(x.bit_set(1)),
            m(x.bit_set(2)),
            x.shift_down().to_array(),
            [f64::from(u8::from(Avx4::all(x.le(y)))); 4],
            Avx4::select(Avx4::mask([true, false, false, true]), x, y).to_array(),
        ]
    }

    fn scalar_ops(a: [f64; 4], b: [f64; 4]) -> Vec<[f64; 4]> {
        let (x, y) = (Scalar4(a), Scalar4(b));
        let one = Scalar4::splat(1.0);
        let m = |m| Scalar4::select(m, one, -one).0;
        vec![
            (x + y).0,
            (x - y).0,
            (x * y).0,
            (x / y).0,
            (-x).0,
            x.sqrt().0,
            x.abs().0,
            x.max0().0,
            x.min0().0,
            m(x.gt(y)),
            m(x.lt(y)),
            m(x.le(y)),
            m(Scalar4::or(x.gt(y), x.lt(Scalar4::splat(0.0)))),
            m(Scalar4::xor(x.gt(y), x.lt(Scalar4::splat(0.0)))),
            m(x.bit_set(1)),
            m(x.bit_set(2)),
            x.shift_down().0,
            [f64::from(u8::from(Scalar4::all(x.le(y)))); 4],
            Scalar4::select(Scalar4::mask([true, false, false, true]), x, y).0,
        ]
    }

    #[test]
    fn both_lane_types_give_the_same_bits() {
        // Including the edge cases of max0/min0 (signed zeros, NaN) and the comparisons.
        let special = [
            0.0,
            -0.0,
            f64::NAN,
            -1.5,
            2.5,
            f64::INFINITY,
            -f64::INFINITY,
            1e-310,
        ];
        let mut cases = Vec::new();
        for &a in &special {
            for &b in &special {
                cases.push(([a, b, -a, 3.0], [b, a, 1.0, -b]));
            }
        }
        for (a, b) in arguments().into_iter().zip(arguments().into_iter().rev()) {
            cases.push((a, b));
        }
        for (a, b) in cases {
            let s = scalar_ops(a, b);
            // max0/min0: +0 for -0 and NaN.
            assert_eq!(
                bits(Scalar4([-0.0, f64::NAN, 2.0, -2.0]).max0().0),
                bits([0.0, 0.0, 2.0, 0.0])
            );
            assert_eq!(
                bits(Scalar4([-0.0, f64::NAN, 2.0, -2.0]).min0().0),
                bits([0.0, 0.0, 0.0, -2.0])
            );
            #[cfg(target_arch = "x86_64")]
            if std::is_x86_feature_detected!("avx2") {
                // SAFETY: AVX2 is present (checked just above).
                let v = unsafe { avx_ops(a, b) };
                for (k, (p, q)) in s.iter().zip(&v).enumerate() {
                    assert_eq!(bits(*p), bits(*q), "op {k} on {a:?} {b:?}");
                }
            }
            let _ = s;
        }
    }
}
