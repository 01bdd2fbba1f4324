//! Pneumatic artificial muscles: McKibben force law, pressure-force hysteresis,
//! pressure lag.
//!
//! Force law (Chou-Hannaford / Tondu-Lopez form), muscle of inner radius `r0`, braid
//! angle `alpha0` at rest length `L0`, contraction `eps = (L0 - L) / L0`:
//!
//! `F = P pi r0^2 (a (1 - eps)^2 - b)`, `a = 3 / tan^2 alpha0`, `b = 1 / sin^2 alpha0`,
//!
//! with `P` the gauge pressure in Pa (`bar = 0.0002 p - 1.7888` from the robot's pressure
//! units, FACTS), clipped at 0 (a muscle only pulls; its rope goes slack). The force vanishes
//! at the maximal contraction `eps_max = 1 - sqrt(b / a)`.
//!
//! Hysteresis (Prandtl-Ishlinskii): the force uses an effective pressure
//! `p_eff = (1 - sum w_i) p + sum w_i P_{r_i}[p]`, where `P_r` is the play (backlash)
//! operator of half-width `r` (pressure units): `y <- clamp(y, p - r, p + r)`. Rising and
//! falling pressure sweeps give different forces; the loop width at mid-range is
//! `2 sum w_i r_i` pressure units. Rate-independent, updated at the integration rate.

use serde::{Deserialize, Serialize};

use super::error::SimError;

/// Number of play operators of the hysteresis model.
pub const NUM_PLAYS: usize = 3;

/// Geometry of the two (identical) muscles of one DoF.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MuscleParams {
    /// Inner radius of the bladder at rest length, m (datasheet-like: Festo DMSP-20 has 10 mm).
    pub inner_radius_m: f64,
    /// Braid angle at rest length, deg (typical 20-30 deg).
    pub braid_angle_deg: f64,
    /// Rest (uncontracted) length `L0`, m.
    pub rest_length_m: f64,
    /// Mean contraction of the two muscles at the rest posture (pretension), dimensionless.
    /// The rope keeps `eps_ago + eps_ant` constant; their difference is solved so that the
    /// rest posture is an equilibrium at the anchor pressures.
    pub rest_mean_contraction: f64,
}

impl MuscleParams {
    /// Checks sizes and angles against physical bounds; `field` prefixes the field names.
    pub fn validate(&self, field: &str) -> Result<(), SimError> {
        let checks = [
            ("inner_radius_m", self.inner_radius_m, 1e-3, 0.05),
            ("braid_angle_deg", self.braid_angle_deg, 10.0, 50.0),
            ("rest_length_m", self.rest_length_m, 0.05, 2.0),
            (
                "rest_mean_contraction",
                self.rest_mean_contraction,
                0.0,
                0.3,
            ),
        ];
        for (name, v, lo, hi) in checks {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return Err(SimError::invalid(
                    format!("{field}.{name}"),
                    v,
                    format!("must lie in [{lo}, {hi}]"),
                ));
            }
        }
        let law = McKibben::new(self);
        if self.rest_mean_contraction >= law.max_contraction() {
            return Err(SimError::invalid(
                format!("{field}.rest_mean_contraction"),
                self.rest_mean_contraction,
                format!(
                    "must be below the maximal contraction {:.3} of this braid angle",
                    law.max_contraction()
                ),
            ));
        }
        Ok(())
    }
}

/// The McKibben force law of one muscle, precomputed constants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct McKibben {
    /// `pi r0^2`, m^2.
    pub area_m2: f64,
    /// `3 / tan^2 alpha0`.
    pub a: f64,
    /// `1 / sin^2 alpha0`.
    pub b: f64,
}

impl McKibben {
    /// Constants of the force law for the muscle geometry `p`.
    pub fn new(p: &MuscleParams) -> Self {
        let alpha = p.braid_angle_deg.to_radians();
        let t = alpha.tan();
        let s = alpha.sin();
        Self {
            area_m2: std::f64::consts::PI * p.inner_radius_m * p.inner_radius_m,
            a: 3.0 / (t * t),
            b: 1.0 / (s * s),
        }
    }

    /// Contraction at which the force vanishes, `1 - sqrt(b / a)`.
    pub fn max_contraction(&self) -> f64 {
        1.0 - (self.b / self.a).sqrt()
    }

    /// Pulling force `F = P A (a (1 - eps)^2 - b)`, clipped at 0, N, for the gauge pressure
    /// `p_pa` (Pa) and the contraction `eps`.
    #[inline]
    pub fn force(&self, p_pa: f64, eps: f64) -> f64 {
        let one = 1.0 - eps;
        (p_pa * self.area_m2 * (self.a * one * one - self.b)).max(0.0)
    }

    /// Force per gauge pressure `dF/dP = A (a (1 - eps)^2 - b)`, m^2 (0 when slack).
    #[inline]
    pub fn force_per_pa(&self, eps: f64) -> f64 {
        let one = 1.0 - eps;
        (self.area_m2 * (self.a * one * one - self.b)).max(0.0)
    }

    /// Force per contraction `dF/deps = -2 P A a (1 - eps)`, N (for a pulling muscle).
    #[inline]
    pub fn dforce_deps(&self, p_pa: f64, eps: f64) -> f64 {
        -2.0 * p_pa * self.area_m2 * self.a * (1.0 - eps)
    }
}

/// Gauge pressure in Pa of a pressure in the robot's units (FACTS: bar = 0.0002 p - 1.7888),
/// clipped at 0 (a muscle cannot be evacuated).
#[inline]
pub fn gauge_pa(p_units: f64) -> f64 {
    (lbic_arm::PressureLimits::pressure_to_bar(p_units) * 1e5).max(0.0)
}

/// Pascal per pressure unit (0.0002 bar = 20 Pa).
pub const PA_PER_UNIT: f64 = 20.0;

/// Prandtl-Ishlinskii pressure-force hysteresis (shared by all muscles).
///
/// Source: PAM force-pressure loops of a few per cent of the force range (Tondu &
/// Lopez 2000; Vo-Minh et al. 2011); widths and weights are typical values, the total
/// loop width `2 sum w_i r_i` = 300 units = 0.06 bar.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HysteresisParams {
    /// Half-widths `r_i` of the play operators, pressure units.
    pub half_widths: [f64; NUM_PLAYS],
    /// Weights `w_i` (sum <= 1; the rest passes through unchanged).
    pub weights: [f64; NUM_PLAYS],
}

impl Default for HysteresisParams {
    fn default() -> Self {
        Self {
            half_widths: [100.0, 300.0, 600.0],
            weights: [0.15, 0.15, 0.15],
        }
    }
}

impl HysteresisParams {
    /// Checks widths >= 0 and weights in [0, 1] with sum <= 1.
    pub fn validate(&self) -> Result<(), SimError> {
        for i in 0..NUM_PLAYS {
            let r = self.half_widths[i];
            if !(r.is_finite() && (0.0..=5000.0).contains(&r)) {
                return Err(SimError::invalid(
                    format!("hysteresis.half_widths[{i}]"),
                    r,
                    "must lie in [0, 5000] pressure units",
                ));
            }
            let w = self.weights[i];
            if !(w.is_finite() && (0.0..=1.0).contains(&w)) {
                return Err(SimError::invalid(
                    format!("hysteresis.weights[{i}]"),
                    w,
                    "must lie in [0, 1]",
                ));
            }
        }
        let s: f64 = self.weights.iter().sum();
        if s > 1.0 {
            return Err(SimError::invalid(
                "hysteresis.weights",
                s,
                "sum must be <= 1",
            ));
        }
        Ok(())
    }

    /// Play-operator state relaxed at the pressure `p` (every play output equals `p`).
    pub fn relaxed(&self, p: f64) -> [f64; NUM_PLAYS] {
        [p; NUM_PLAYS]
    }

    /// Advances the play states with the new pressure `p` and returns `p_eff`, pressure units.
    #[inline]
    pub fn update(&self, state: &mut [f64; NUM_PLAYS], p: f64) -> f64 {
        let mut out = p;
        for i in 0..NUM_PLAYS {
            let r = self.half_widths[i];
            state[i] = state[i].clamp(p - r, p + r);
            out += self.weights[i] * (state[i] - p);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dmsp20() -> MuscleParams {
        MuscleParams {
            inner_radius_m: 0.01,
            braid_angle_deg: 23.0,
            rest_length_m: 0.4,
            rest_mean_contraction: 0.1,
        }
    }

    #[test]
    fn force_law_closed_form() {
        let m = McKibben::new(&dmsp20());
        let p = 2.0e5;
        // At eps = 0: F = P pi r0^2 (3 cot^2 a - 1/sin^2 a) = P pi r0^2 (2 cos^2 a - sin^2 a)/sin^2 a ... check numerically.
        let a = 23f64.to_radians();
        let expect =
            p * std::f64::consts::PI * 1e-4 * (3.0 / a.tan().powi(2) - 1.0 / a.sin().powi(2));
        assert!((m.force(p, 0.0) - expect).abs() < 1e-9);
        assert!(m.force(p, m.max_contraction() + 0.01) == 0.0);
        // derivative by finite differences
        let e = 0.12;
        let fd = (m.force(p, e + 1e-7) - m.force(p, e - 1e-7)) / 2e-7;
        assert!((fd - m.dforce_deps(p, e)).abs() < 1e-3 * fd.abs());
        assert!((gauge_pa(15000.0) - 1.2112e5).abs() < 1e-6);
        assert_eq!(gauge_pa(5000.0), 0.0);
    }

    #[test]
    fn play_operators_make_a_loop() {
        let h = HysteresisParams::default();
        let mut s = h.relaxed(15000.0);
        let mut up = 0.0;
        for k in 0..=100 {
            let p = 13000.0 + 40.0 * k as f64;
            let e = h.update(&mut s, p);
            if k == 50 {
                up = e;
            }
        }
        let mut down = 0.0;
        for k in (0..=100).rev() {
            let p = 13000.0 + 40.0 * k as f64;
            let e = h.update(&mut s, p);
            if k == 50 {
                down = e;
            }
        }
        // Rising lags below, falling stays above: width 2 sum w r.
        let width: f64 = 2.0
            * (0..NUM_PLAYS)
                .map(|i| h.weights[i] * h.half_widths[i])
                .sum::<f64>();
        assert!((down - up - width).abs() < 1e-9, "{down} - {up}");
    }
}
