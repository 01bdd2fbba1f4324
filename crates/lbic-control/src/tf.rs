//! Discrete single-input single-output transfer functions with an input delay,
//! in the project's linear-model convention (FACTS.md), sampled at 100 Hz:
//!
//! ```text
//! y_k = -a1 y_{k-1} - ... - a_na y_{k-na} + b0 u_{k-1-nd} + b1 u_{k-2-nd} + ... + b_nb u_{k-1-nd-nb} (+ d_k)
//! Y(z) = z^{-(1+nd)} (b0 + b1 z^-1 + ... + b_nb z^-nb) / (1 + a1 z^-1 + ... + a_na z^-na) U(z)
//! ```
//!
//! `y` (rad) and `u` (pressure units) are deviations from rest; `num` holds the
//! real (unscaled) `b`, `den = [1, a1, ..., a_na]`, `delay = nd` samples.
//! `b0` acts with one sample of lag even when `nd = 0`: a command applied during
//! step `k` shows at the end of that step, in `y_{k+1}`. `d_k` is an optional
//! disturbance that enters the output recursion (the lifted `B_d` of the ILC).

use crate::complex::C64;
use crate::error::ControlError;
use crate::linalg;
use serde::{Deserialize, Serialize};

/// Sample rate of every model in this crate, Hz (control period 0.01 s).
pub const SAMPLE_RATE_HZ: f64 = 100.0;

/// Serialised form `{"num": [...], "den": [...], "delay": n}` (validated on load).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct TransferFunctionRaw {
    num: Vec<f64>,
    den: Vec<f64>,
    delay: usize,
}

/// A validated discrete transfer function `z^{-(1+nd)} b(z^-1) / a(z^-1)`
/// (see the module doc for the difference equation).
///
/// Serialises as `{"num": [b0, b1, ...], "den": [1, a1, ...], "delay": nd}`;
/// deserialising validates (`den[0] == 1`, all finite, both non-empty).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "TransferFunctionRaw", into = "TransferFunctionRaw")]
pub struct TransferFunction {
    num: Vec<f64>,
    den: Vec<f64>,
    delay: usize,
}

impl TryFrom<TransferFunctionRaw> for TransferFunction {
    type Error = ControlError;
    fn try_from(r: TransferFunctionRaw) -> Result<Self, ControlError> {
        TransferFunction::new(r.num, r.den, r.delay)
    }
}

impl From<TransferFunction> for TransferFunctionRaw {
    fn from(t: TransferFunction) -> Self {
        TransferFunctionRaw {
            num: t.num,
            den: t.den,
            delay: t.delay,
        }
    }
}

/// Longest input delay of a transfer function, samples (10 s at 100 Hz): the recursion
/// state and the lifted columns hold `delay` entries.
pub const MAX_DELAY: usize = 1000;

/// Most coefficients of a numerator or denominator.
pub const MAX_COEFFICIENTS: usize = 64;

impl TransferFunction {
    /// Builds and validates a transfer function (at most [`MAX_COEFFICIENTS`] coefficients
    /// each, a delay of at most [`MAX_DELAY`] samples).
    ///
    /// `num = [b0, ..., b_nb]` (real values, pressure units -> rad), `den = [1, a1, ..., a_na]`,
    /// `delay = nd` samples. Errors name the offending field and value.
    pub fn new(num: Vec<f64>, den: Vec<f64>, delay: usize) -> Result<Self, ControlError> {
        if num.is_empty() {
            return Err(ControlError::EmptyNumerator);
        }
        let Some(&d0) = den.first() else {
            return Err(ControlError::EmptyDenominator);
        };
        for (field, v) in [("num", &num), ("den", &den)] {
            if let Some((index, &value)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
                return Err(ControlError::NonFiniteCoefficient {
                    field,
                    index,
                    value,
                });
            }
        }
        if d0 != 1.0 {
            return Err(ControlError::DenominatorNotMonic { value: d0 });
        }
        for (field, len) in [("num", num.len()), ("den", den.len())] {
            if len > MAX_COEFFICIENTS {
                return Err(ControlError::InvalidParameter {
                    field: format!("{field} (length)"),
                    value: len as f64,
                    reason: "at most 64 coefficients",
                });
            }
        }
        if delay > MAX_DELAY {
            return Err(ControlError::InvalidParameter {
                field: "delay".into(),
                value: delay as f64,
                reason: "must be at most 1000 samples (10 s at 100 Hz)",
            });
        }
        Ok(Self { num, den, delay })
    }

    /// Crate-internal constructor for constants known to be valid (presets).
    pub(crate) fn from_parts_unchecked(num: Vec<f64>, den: Vec<f64>, delay: usize) -> Self {
        Self { num, den, delay }
    }

    /// Numerator `[b0, b1, ...]` (real values).
    pub fn num(&self) -> &[f64] {
        &self.num
    }

    /// Denominator `[1, a1, ...]`.
    pub fn den(&self) -> &[f64] {
        &self.den
    }

    /// Input delay `nd`, samples (on top of the one-sample lag of `b0`).
    pub fn delay(&self) -> usize {
        self.delay
    }

    /// Denominator order `na = den.len() - 1`.
    pub fn den_order(&self) -> usize {
        self.den.len() - 1
    }

    /// Numerator order `nb = num.len() - 1`.
    pub fn num_order(&self) -> usize {
        self.num.len() - 1
    }

    /// Dimension of the recursion state [`TfState`]: `na + nd + nb`
    /// (past outputs `y_k..y_{k-na+1}` and past inputs `u_{k-1}..u_{k-nd-nb}`).
    pub fn state_dim(&self) -> usize {
        self.den_order() + self.delay + self.num_order()
    }

    /// Frequency response at `f_hz` (sample rate [`SAMPLE_RATE_HZ`]):
    /// `H = e^{-j w (1+nd)} b(e^{-j w}) / a(e^{-j w})`, `w = 2 pi f_hz / 100`.
    /// Units rad per pressure unit. Infinite if `a` vanishes on the unit circle at `w`.
    pub fn freq_response(&self, f_hz: f64) -> C64 {
        let w = 2.0 * std::f64::consts::PI * f_hz / SAMPLE_RATE_HZ;
        let poly = |c: &[f64]| {
            c.iter().enumerate().fold(C64::ZERO, |acc, (m, &cm)| {
                acc + C64::cis(-w * m as f64).scale(cm)
            })
        };
        let lag = C64::cis(-w * (1 + self.delay) as f64);
        lag * poly(&self.num) / poly(&self.den)
    }

    /// DC gain `b(1) / a(1)` (infinite for a pole at z = 1).
    pub fn dc_gain(&self) -> f64 {
        self.num.iter().sum::<f64>() / self.den.iter().sum::<f64>()
    }

    /// Poles: roots of `z^na + a1 z^{na-1} + ... + a_na`, computed as the
    /// eigenvalues of its companion matrix. Empty for `na = 0`.
    pub fn poles(&self) -> Result<Vec<C64>, ControlError> {
        let na = self.den_order();
        if na == 0 {
            return Ok(Vec::new());
        }
        let companion = linalg::from_fn(na, na, |i, j| {
            if i == 0 {
                -self.den[j + 1]
            } else if i == j + 1 {
                1.0
            } else {
                0.0
            }
        });
        linalg::eigenvalues(&companion)
    }

    /// Largest pole modulus (0 for `na = 0`).
    pub fn max_pole_modulus(&self) -> Result<f64, ControlError> {
        Ok(self.poles()?.iter().map(|p| p.abs()).fold(0.0, f64::max))
    }

    /// Asymptotic stability: every pole strictly inside the unit circle.
    pub fn is_stable(&self) -> Result<bool, ControlError> {
        Ok(self.max_pole_modulus()? < 1.0)
    }

    /// Impulse response of `b(z)/a(z)` without lag and delay (Markov parameters):
    /// `g_0 = b0`, `g_k = b_k - sum_{m=1}^{min(k,na)} a_m g_{k-m}` (b_k = 0 past nb),
    /// `n` samples. `g` is the first column of the lifted `B_u` before the delay shift.
    pub fn markov_parameters(&self, n: usize) -> Vec<f64> {
        impulse_of_ratio(&self.num, &self.den, n)
    }

    /// Impulse response of `1/a(z)`: `g_0 = 1`, `g_k = -sum a_m g_{k-m}`, `n` samples
    /// (first column of the lifted `B_d`).
    pub fn disturbance_markov_parameters(&self, n: usize) -> Vec<f64> {
        impulse_of_ratio(&[1.0], &self.den, n)
    }

    /// Output `y_0..y_{n-1}` for the unit impulse `u_0 = 1` (FACTS convention,
    /// rest initial conditions): `h_k = g_{k-1-nd}` (zero for `k <= nd`).
    pub fn impulse_response(&self, n: usize) -> Vec<f64> {
        let mut u = vec![0.0; n];
        if let Some(u0) = u.first_mut() {
            *u0 = 1.0;
        }
        self.simulate(&u)
    }

    /// Simulates the difference equation from rest: returns `y_0..y_{n-1}` (rad)
    /// for the inputs `u_0..u_{n-1}` (pressure units). `y_0 = 0`; `u_{n-1}` first
    /// shows in `y_n`, so it does not affect the result.
    pub fn simulate(&self, u: &[f64]) -> Vec<f64> {
        let mut state = TfState::rest(self);
        let mut y = Vec::with_capacity(u.len());
        if u.is_empty() {
            return y;
        }
        y.push(0.0);
        for &uk in &u[..u.len() - 1] {
            y.push(self.step(&mut state, uk, 0.0));
        }
        y
    }

    /// Simulates with an output-recursion disturbance: `y_0 = 0` and for `k >= 1`
    /// `y_k = -sum a_m y_{k-m} + sum b_m u_{k-1-nd-m} + d_k`; `u` and `d` of equal
    /// length `n`, `d_0` unused (it would act on `y_0`, which is the rest state).
    pub fn simulate_with_disturbance(
        &self,
        u: &[f64],
        d: &[f64],
    ) -> Result<Vec<f64>, ControlError> {
        if d.len() != u.len() {
            return Err(ControlError::LengthMismatch {
                what: "disturbance sequence d",
                got: d.len(),
                expected: u.len(),
            });
        }
        let mut state = TfState::rest(self);
        let mut y = Vec::with_capacity(u.len());
        if u.is_empty() {
            return Ok(y);
        }
        y.push(0.0);
        for k in 1..u.len() {
            y.push(self.step(&mut state, u[k - 1], d[k]));
        }
        Ok(y)
    }

    /// One step of the recursion: with the state at time `k` and the input `u_k`
    /// held during step `k`, returns `y_{k+1} = -sum a_m y_{k+1-m} + sum b_m u_{k-nd-m} + d_{k+1}`
    /// and advances the state to `k+1`. Does not allocate.
    pub fn step(&self, state: &mut TfState, u_k: f64, d_next: f64) -> f64 {
        let nb = self.num_order();
        let nd = self.delay;
        // Inputs u_k, u_{k-1}, ...: index i -> u_{k-i}; the state holds u_{k-1-i}.
        let u_at = |state: &TfState, i: usize| if i == 0 { u_k } else { state.u_past[i - 1] };
        let mut y = d_next;
        for (m, &bm) in self.num.iter().enumerate() {
            y += bm * u_at(state, nd + m);
        }
        for (m, &am) in self.den.iter().enumerate().skip(1) {
            y -= am * state.y_past[m - 1];
        }
        let nu = nd + nb;
        if nu > 0 {
            state.u_past.copy_within(0..nu - 1, 1);
            state.u_past[0] = u_k;
        }
        let na = self.den_order();
        if na > 0 {
            state.y_past.copy_within(0..na - 1, 1);
            state.y_past[0] = y;
        }
        y
    }
}

/// `n` Markov parameters of `num(z^-1)/den(z^-1)` (`den[0] == 1`).
fn impulse_of_ratio(num: &[f64], den: &[f64], n: usize) -> Vec<f64> {
    let mut g = Vec::with_capacity(n);
    for k in 0..n {
        let mut v = num.get(k).copied().unwrap_or(0.0);
        for (m, &am) in den.iter().enumerate().skip(1).take(k) {
            v -= am * g[k - m];
        }
        g.push(v);
    }
    g
}

/// State of the difference equation at time `k` (rest = all zeros):
/// `y_past = [y_k, y_{k-1}, ..., y_{k-na+1}]`, `u_past = [u_{k-1}, ..., u_{k-nd-nb}]`.
///
/// As a vector `x = [y_past, u_past]` (dimension [`TransferFunction::state_dim`])
/// this is the initial state `x0` of the lifted model's `A_0`.
#[derive(Debug, Clone, PartialEq)]
pub struct TfState {
    /// Past outputs, newest first, rad.
    pub y_past: Vec<f64>,
    /// Past inputs, newest first, pressure units.
    pub u_past: Vec<f64>,
}

impl TfState {
    /// The rest state (zero history) of `tf`.
    pub fn rest(tf: &TransferFunction) -> Self {
        Self {
            y_past: vec![0.0; tf.den_order()],
            u_past: vec![0.0; tf.delay() + tf.num_order()],
        }
    }

    /// The state from the stacked vector `x = [y_past, u_past]`.
    pub fn from_vector(tf: &TransferFunction, x: &[f64]) -> Result<Self, ControlError> {
        let na = tf.den_order();
        if x.len() != tf.state_dim() {
            return Err(ControlError::LengthMismatch {
                what: "state vector x0",
                got: x.len(),
                expected: tf.state_dim(),
            });
        }
        Ok(Self {
            y_past: x[..na].to_vec(),
            u_past: x[na..].to_vec(),
        })
    }

    /// Resets to rest (zero history) without reallocating.
    pub fn set_rest(&mut self) {
        self.y_past.iter_mut().for_each(|v| *v = 0.0);
        self.u_past.iter_mut().for_each(|v| *v = 0.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn first_order() -> TransferFunction {
        TransferFunction::new(vec![0.5], vec![1.0, -0.8], 0).unwrap()
    }

    #[test]
    fn validation_names_the_problem() {
        assert_eq!(
            TransferFunction::new(vec![], vec![1.0], 0),
            Err(ControlError::EmptyNumerator)
        );
        assert_eq!(
            TransferFunction::new(vec![1.0], vec![], 0),
            Err(ControlError::EmptyDenominator)
        );
        let e = TransferFunction::new(vec![1.0], vec![2.0, 0.1], 0).unwrap_err();
        assert!(e.to_string().contains("den[0] = 2"));
        let e = TransferFunction::new(vec![1.0, f64::NAN], vec![1.0], 0).unwrap_err();
        assert!(e.to_string().contains("num[1]"));
    }

    #[test]
    fn serde_round_trip_and_validation() {
        let tf = TransferFunction::new(vec![1e-5, -2e-6], vec![1.0, -0.9], 2).unwrap();
        let s = serde_json::to_string(&tf).unwrap();
        assert_eq!(s, r#"{"num":[0.00001,-2e-6],"den":[1.0,-0.9],"delay":2}"#);
        let back: TransferFunction = serde_json::from_str(&s).unwrap();
        assert_eq!(back, tf);
        assert!(
            serde_json::from_str::<TransferFunction>(r#"{"num":[1],"den":[0.5],"delay":0}"#)
                .is_err()
        );
        assert!(
            serde_json::from_str::<TransferFunction>(r#"{"num":[1],"den":[1],"delay":0,"x":1}"#)
                .is_err()
        );
    }

    #[test]
    fn first_order_closed_forms() {
        let tf = first_order();
        // Impulse: h_0 = 0, h_k = 0.5 * 0.8^{k-1}.
        let h = tf.impulse_response(6);
        assert_eq!(h[0], 0.0);
        for (k, hk) in h.iter().enumerate().skip(1) {
            assert!((hk - 0.5 * 0.8f64.powi(k as i32 - 1)).abs() < 1e-15);
        }
        // Step response approaches the DC gain 0.5 / 0.2 = 2.5.
        let y = tf.simulate(&vec![1.0; 400]);
        assert!((y[399] - 2.5).abs() < 1e-9);
        assert!((tf.dc_gain() - 2.5).abs() < 1e-15);
        // Frequency response at 0 Hz is the DC gain; at Nyquist 0.5 * (-1) / 1.8.
        assert!((tf.freq_response(0.0) - C64::new(2.5, 0.0)).abs() < 1e-12);
        assert!((tf.freq_response(50.0) - C64::new(-0.5 / 1.8, 0.0)).abs() < 1e-12);
        let p = tf.poles().unwrap();
        assert_eq!(p.len(), 1);
        assert!((p[0].re - 0.8).abs() < 1e-14 && p[0].im.abs() < 1e-14);
        assert!(tf.is_stable().unwrap());
        let unstable = TransferFunction::new(vec![1.0], vec![1.0, -1.01], 0).unwrap();
        assert!(!unstable.is_stable().unwrap());
    }

    #[test]
    fn delay_shifts_impulse_and_rotates_phase() {
        let tf = TransferFunction::new(vec![0.3, 0.1], vec![1.0, -0.5, 0.06], 3).unwrap();
        let h = tf.impulse_response(10);
        let g = tf.markov_parameters(10);
        for k in 0..10 {
            let expect = if k >= 4 { g[k - 4] } else { 0.0 };
            assert!((h[k] - expect).abs() < 1e-15);
        }
        // Frequency response equals the DTFT of the impulse response.
        let h = tf.impulse_response(400);
        let f_hz = 7.3;
        let w = 2.0 * std::f64::consts::PI * f_hz / SAMPLE_RATE_HZ;
        let dtft = h.iter().enumerate().fold(C64::ZERO, |acc, (k, &hk)| {
            acc + C64::cis(-w * k as f64).scale(hk)
        });
        assert!((dtft - tf.freq_response(f_hz)).abs() < 1e-12);
    }

    #[test]
    fn poles_of_third_order() {
        // (z - 0.9)(z^2 - z + 0.5): a = [1, -1.9, 1.4, -0.45].
        let tf = TransferFunction::new(vec![1.0], vec![1.0, -1.9, 1.4, -0.45], 0).unwrap();
        let mut p = tf.poles().unwrap();
        p.sort_by(|a, b| a.im.total_cmp(&b.im));
        assert!((p[0] - C64::new(0.5, -0.5)).abs() < 1e-12);
        assert!((p[1] - C64::new(0.9, 0.0)).abs() < 1e-12);
        assert!((p[2] - C64::new(0.5, 0.5)).abs() < 1e-12);
    }
}
