//! [`TfPlant`]: the arm as four decoupled transfer functions, one per DoF,
//! behind the [`lbic_core::Plant`] seam.
//!
//! Per DoF `i` and step `k` (100 Hz):
//!
//! ```text
//! u_k^i   = clip(command^i, u_min^i, u_max^i)                    (clipped commands are counted)
//! y_{k+1}^i = TF^i recursion (FACTS convention, rest = zero history)
//! q_{k+1}^i = rest^i + y_{k+1}^i + sigma^i * n,  n ~ N(0, 1)     (rad)
//! ```
//!
//! The noise stream is seeded once at construction (`lbic_core::rng_for(seed,
//! "tf-plant-noise")`) and is not re-seeded by `reset`, so successive
//! experiments see fresh noise while the whole run stays deterministic per seed.

use crate::error::ControlError;
use crate::presets;
use crate::tf::{TfState, TransferFunction};
use lbic_core::plant::check_finite;
use lbic_core::{CONTROL_PERIOD_NS, NUM_DOFS, Observation, Plant, PlantError, PlantStats, TimeNs};
use rand::RngExt;
use rand::rngs::StdRng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// Parameters of a [`TfPlant`] (the transfer functions are passed separately).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TfPlantConfig {
    /// Absolute joint angles of the rest posture, rad (default FACTS rest posture).
    pub rest_q_rad: [f64; NUM_DOFS],
    /// Standard deviation of the white Gaussian output noise per DoF, rad (default 1e-4).
    pub noise_std_rad: [f64; NUM_DOFS],
    /// Lower command limit per DoF, pressure units (default: the ILC limits of FACTS.md;
    /// `lbic-arm` supplies the limits that also respect both muscles).
    pub u_min: [f64; NUM_DOFS],
    /// Upper command limit per DoF, pressure units.
    pub u_max: [f64; NUM_DOFS],
    /// Seed of the output-noise stream.
    pub seed: u64,
}

impl Default for TfPlantConfig {
    fn default() -> Self {
        Self {
            rest_q_rad: [0.0, 0.514884, 0.513349, 0.0],
            noise_std_rad: [1e-4; NUM_DOFS],
            u_min: [-4500.0, -7200.0, -6000.0, -7000.0],
            u_max: [4500.0, 4300.0, 6000.0, 7000.0],
            seed: 0,
        }
    }
}

impl TfPlantConfig {
    /// Checks: all values finite, noise std >= 0, `u_min < u_max` per DoF.
    pub fn validate(&self) -> Result<(), ControlError> {
        for i in 0..NUM_DOFS {
            let checks: [(&str, f64); 4] = [
                ("rest_q_rad", self.rest_q_rad[i]),
                ("noise_std_rad", self.noise_std_rad[i]),
                ("u_min", self.u_min[i]),
                ("u_max", self.u_max[i]),
            ];
            for (name, v) in checks {
                if !v.is_finite() {
                    return Err(ControlError::InvalidParameter {
                        field: format!("{name}[{i}]"),
                        value: v,
                        reason: "must be finite",
                    });
                }
            }
            if self.noise_std_rad[i] < 0.0 {
                return Err(ControlError::InvalidParameter {
                    field: format!("noise_std_rad[{i}]"),
                    value: self.noise_std_rad[i],
                    reason: "must be >= 0",
                });
            }
            if self.u_min[i] >= self.u_max[i] {
                return Err(ControlError::InvalidParameter {
                    field: format!("u_min[{i}]"),
                    value: self.u_min[i],
                    reason: "must be below u_max of the same DoF",
                });
            }
        }
        Ok(())
    }
}

/// A [`Plant`] made of four transfer functions plus rest offset, output noise
/// and command clipping (see the module doc for the equations).
///
/// Not `Clone`: the noise stream (`StdRng`) cannot be duplicated.
#[derive(Debug)]
pub struct TfPlant {
    models: [TransferFunction; NUM_DOFS],
    config: TfPlantConfig,
    states: [TfState; NUM_DOFS],
    y_rad: [f64; NUM_DOFS],
    t_ns: TimeNs,
    stats: PlantStats,
    rng: StdRng,
}

impl TfPlant {
    /// A plant from four transfer functions (DoF0..DoF3) and a validated config.
    pub fn new(
        models: [TransferFunction; NUM_DOFS],
        config: TfPlantConfig,
    ) -> Result<Self, ControlError> {
        config.validate()?;
        let states = [0, 1, 2, 3].map(|i| TfState::rest(&models[i]));
        let rng = lbic_core::rng_for(config.seed, "tf-plant-noise");
        Ok(Self {
            models,
            config,
            states,
            y_rad: [0.0; NUM_DOFS],
            t_ns: 0,
            stats: PlantStats::default(),
            rng,
        })
    }

    /// The plant of set A (FACTS.md) with `config`.
    pub fn set_a(config: TfPlantConfig) -> Result<Self, ControlError> {
        Self::new(presets::set_a(), config)
    }

    /// The plant of set B (FACTS.md) with `config`.
    pub fn set_b(config: TfPlantConfig) -> Result<Self, ControlError> {
        Self::new(presets::set_b(), config)
    }

    /// The four transfer functions.
    pub fn models(&self) -> &[TransferFunction; NUM_DOFS] {
        &self.models
    }

    /// The configuration.
    pub fn config(&self) -> &TfPlantConfig {
        &self.config
    }

    /// Noise-free deviation from rest of the last step, rad.
    pub fn noiseless_output_rad(&self) -> [f64; NUM_DOFS] {
        self.y_rad
    }

    fn observe(&mut self) -> Observation {
        let mut q_rad = [0.0; NUM_DOFS];
        for (i, q) in q_rad.iter_mut().enumerate() {
            let sigma = self.config.noise_std_rad[i];
            let n: f64 = if sigma > 0.0 {
                self.rng.sample(StandardNormal)
            } else {
                0.0
            };
            *q = self.config.rest_q_rad[i] + self.y_rad[i] + sigma * n;
        }
        Observation {
            t_ns: self.t_ns,
            q_rad,
            dq_radps: None,
            pressures: None,
        }
    }
}

impl Plant for TfPlant {
    fn reset(&mut self) -> Result<Observation, PlantError> {
        self.states.iter_mut().for_each(TfState::set_rest);
        self.y_rad = [0.0; NUM_DOFS];
        self.t_ns = 0;
        Ok(self.observe())
    }

    fn step(&mut self, u: &[f64; NUM_DOFS]) -> Result<Observation, PlantError> {
        if let Err(e) = check_finite(u) {
            self.stats.refused += 1;
            return Err(e);
        }
        for i in 0..NUM_DOFS {
            let (lo, hi) = (self.config.u_min[i], self.config.u_max[i]);
            let ui = if u[i] < lo || u[i] > hi {
                self.stats.clipped[i] += 1;
                u[i].clamp(lo, hi)
            } else {
                u[i]
            };
            self.y_rad[i] = self.models[i].step(&mut self.states[i], ui, 0.0);
        }
        self.stats.steps += 1;
        self.t_ns += CONTROL_PERIOD_NS;
        Ok(self.observe())
    }

    fn rest_q_rad(&self) -> [f64; NUM_DOFS] {
        self.config.rest_q_rad
    }

    fn stats(&self) -> PlantStats {
        self.stats
    }

    fn name(&self) -> String {
        "tf-plant".into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quiet() -> TfPlantConfig {
        TfPlantConfig {
            noise_std_rad: [0.0; NUM_DOFS],
            ..TfPlantConfig::default()
        }
    }

    #[test]
    fn noiseless_plant_equals_simulation_plus_rest() {
        let mut p = TfPlant::set_b(quiet()).unwrap();
        let obs0 = p.reset().unwrap();
        assert_eq!(obs0.q_rad, p.rest_q_rad());
        assert_eq!(obs0.t_ns, 0);
        let n = 300;
        let u: Vec<[f64; 4]> = (0..n)
            .map(|k| {
                let s = (k as f64 * 0.05).sin();
                [1000.0 * s, -800.0 * s, 500.0 * s, 300.0 * s]
            })
            .collect();
        let mut q = vec![obs0.q_rad];
        for uk in &u {
            q.push(p.step(uk).unwrap().q_rad);
        }
        let models = p.models().clone();
        for i in 0..4 {
            let ui: Vec<f64> = u.iter().map(|v| v[i]).collect();
            let y = models[i].simulate(&ui);
            for k in 0..n {
                assert!((q[k][i] - p.rest_q_rad()[i] - y[k]).abs() < 1e-12);
            }
        }
        assert_eq!(p.stats().steps, n as u64);
        assert_eq!(p.stats().clipped, [0; 4]);
    }

    #[test]
    fn clipping_counted_and_nan_refused_without_state_change() {
        let mut p = TfPlant::set_a(quiet()).unwrap();
        p.reset().unwrap();
        let a = p.step(&[9000.0, 0.0, -9000.0, 0.0]).unwrap();
        assert_eq!(p.stats().clipped, [1, 0, 1, 0]);
        let mut reference = TfPlant::set_a(quiet()).unwrap();
        reference.reset().unwrap();
        let b = reference.step(&[4500.0, 0.0, -6000.0, 0.0]).unwrap();
        assert_eq!(a.q_rad, b.q_rad);
        let (states_before, t_before, steps_before) = (p.states.clone(), p.t_ns, p.stats().steps);
        let e = p.step(&[0.0, f64::NAN, 0.0, 0.0]).unwrap_err();
        assert!(matches!(e, PlantError::NonFiniteCommand { dof: 1, .. }));
        assert!(p.step(&[f64::INFINITY, 0.0, 0.0, 0.0]).is_err());
        assert_eq!(p.stats().refused, 2);
        assert_eq!(p.states, states_before);
        assert_eq!(p.t_ns, t_before);
        assert_eq!(p.stats().steps, steps_before);
        // The next valid step continues exactly as the untouched reference.
        let c = p.step(&[100.0, 100.0, 100.0, 100.0]).unwrap();
        let d = reference.step(&[100.0, 100.0, 100.0, 100.0]).unwrap();
        assert_eq!(c.q_rad, d.q_rad);
    }

    #[test]
    fn noise_is_deterministic_per_seed() {
        let run = |seed| {
            let cfg = TfPlantConfig {
                seed,
                ..TfPlantConfig::default()
            };
            let mut p = TfPlant::set_a(cfg).unwrap();
            p.reset().unwrap();
            (0..50)
                .map(|_| p.step(&[0.0; 4]).unwrap().q_rad[1])
                .collect::<Vec<_>>()
        };
        assert_eq!(run(3), run(3));
        assert_ne!(run(3), run(4));
        let r = run(3);
        let rms = (r.iter().map(|q| (q - 0.514884).powi(2)).sum::<f64>() / 50.0).sqrt();
        assert!(rms > 3e-5 && rms < 3e-4, "rms {rms}");
    }

    #[test]
    fn config_validation_names_field() {
        let mut c = TfPlantConfig::default();
        c.u_min[2] = 7000.0;
        assert!(c.validate().unwrap_err().to_string().contains("u_min[2]"));
        let mut c = TfPlantConfig::default();
        c.noise_std_rad[0] = -1.0;
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("noise_std_rad[0]")
        );
        let c: TfPlantConfig = serde_json::from_str(r#"{"seed": 9}"#).unwrap();
        assert_eq!(c.seed, 9);
        assert!(serde_json::from_str::<TfPlantConfig>(r#"{"sed": 9}"#).is_err());
    }
}
