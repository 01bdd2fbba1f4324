//! Configuration of the arm simulator: an immutable, validated parameter set.
//!
//! `Default` gives the calibrated values. "Calibrated" means chosen (Nelder-Mead on the
//! deviation, example `arm_calibrate`) so that `lbic_control::sysid::identify` with its
//! default configuration finds, around rest, a response that matches the real robot's set A
//! (FACTS) within 3 dB and 30 deg from 0.2 to 4 Hz, while a full-range swing still reaches
//! the joint rates logged on the real robot (robot_ball_2022: up to 8.0, 5.1, 7.0, 7.4 rad/s;
//! target 80 % of DoF1's).
//!
//! | parameter | DoF0 | DoF1 | DoF2 | DoF3 | source |
//! |---|---|---|---|---|---|
//! | pulley radius, m | 0.037 | 0.037 | 0.037 | 0.037 | FACTS |
//! | pressure lag, s | 0.0159 | 0.0439 | 0.0439 | 0.0439 | FACTS (lab's MuJoCo model) |
//! | valve delay, ms | 10 | 10 | 0 | 5 | FACTS: 1-3 samples on the robot; DoF2/3 calibrated (set A has nd = 0) |
//! | anchors, limits | FACTS | FACTS | FACTS | FACTS | `lbic_arm::PressureLimits` |
//! | muscle inner radius, mm | 18.35 | 24.3 | 17.35 | 11.4 | calibrated (Festo DMSP-20..40 sizes) |
//! | braid angle, deg | 23 | 23 | 23 | 23 | typical McKibben (20-30 deg) |
//! | muscle rest length, m | 0.272 | 0.230 | 0.310 | 0.511 | calibrated |
//! | mean rest contraction | 0.10 | 0.10 | 0.10 | 0.10 | typical pretension; the split is solved for equilibrium |
//! | Coulomb c0, N m | 0.30 | 24.3 | 1.02 | 0.005 | calibrated |
//! | Coulomb smoothing v_s, rad/s | 0.05 | 0.19 | 0.10 | 0.049 | calibrated (DoF1: saturating damping, see below) |
//! | Coulomb per rope tension | 0.002 | 0.002 | 0.004 | 0 | typical; the largest ratio on DoF2 (FACTS: most rope friction on the elbow), but DoF1's calibrated c0 dominates in absolute terms |
//! | viscous, N m s/rad | 9.65 | 17.2 | 3.66 | 0.096 | calibrated |
//! | creep stiffness, N m/rad | 0.01 | 3.45 | 84 | 229 | calibrated |
//! | creep rate, 1/s | 1.19 | 0.011 | 15.2 | 6.89 | calibrated |
//! | end stop, N m/rad; N m s/rad | 1000; 5 | 1000; 5 | 1000; 5 | 300; 0.5 | numerical (stiff, resolved at 1 kHz) |
//! | process noise, N m | 0.02 | 0.02 | 0.02 | 0.002 | typical (small, non-repeatable) |
//! | encoder quantum, rad | 2 pi / 40000 | same | same | same | typical optical encoder |
//! | angle noise, rad | 5e-5 | 5e-5 | 5e-5 | 5e-5 | typical |
//!
//! Hysteresis: play operators of half-width 100, 300, 600 units, weight 0.15 each (loop
//! width 300 units = 0.06 bar; typical of PAM force-pressure loops). Inertias: FACTS masses
//! ([`ChainParams`]). The physics behind set A's shape: the muscles are stiff (tens of
//! N m/rad) but heavily damped around rest, so the slow real pole is stiffness over damping;
//! on DoF1 gravity's negative stiffness (4.4 N m/rad at rest) lowers it further; the pressure
//! lag and the creep element (a Maxwell spring-dashpot: stiff for fast motion, relaxed at
//! rest) shape the band near 2 Hz. Set A's heavy small-signal damping of DoF1 would, as a
//! viscous term, cap the shoulder at about 1.7 rad/s; a regularised Coulomb term with a wide
//! transition (v_s = 0.19 rad/s) gives the same damping at identification rates and lets
//! full strokes reach 4 rad/s.

use lbic_arm::{JointLimits, PressureLimits, REST_Q_RAD};
use serde::{Deserialize, Serialize};

use super::dynamics::ChainParams;
use super::error::SimError;
use super::muscle::{HysteresisParams, MuscleParams};

/// Largest valve delay, in control periods (FACTS: 1-3 samples at 100 Hz).
pub const MAX_DELAY_PERIODS: u32 = 3;

/// Rope-pulley friction of one DoF: smoothed Coulomb plus viscous,
/// `tau_f = -(c0 + mu r (F_ago + F_ant)) sgn_s(qd / v_s) - d qd`, with the smooth sign
/// `sgn_s(x) = x / sqrt(1 + x^2)` (cheaper than tanh, same slope 1 at 0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrictionParams {
    /// Constant Coulomb friction torque `c0`, N m.
    pub coulomb_nm: f64,
    /// Coulomb friction per rope-tension torque `mu` (the rope presses on the pulley in
    /// proportion to the muscle forces), dimensionless.
    pub coulomb_per_tension: f64,
    /// Velocity scale `v_s` of the smoothing of the Coulomb term, rad/s.
    pub smoothing_radps: f64,
    /// Viscous coefficient `d` (muscle and rope), N m s/rad.
    pub viscous_nms: f64,
}

/// A Maxwell (spring-dashpot) element in parallel with the muscles: the viscoelastic
/// creep of the rubber bladders and ropes, `tau = -k (q - q_c)`, `q_c' = rate (q - q_c)`.
/// Stiff for fast motion, relaxed at rest, so it never shifts an equilibrium.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CreepParams {
    /// Spring stiffness `k`, N m/rad.
    pub stiffness_nm_per_rad: f64,
    /// Relaxation rate `k / c`, 1/s.
    pub rate_per_s: f64,
}

/// Parameters of one DoF: its muscle pair, pressure dynamics, friction, end stops, sensor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DofParams {
    /// +1 if more agonist pressure raises the angle, -1 if it lowers it
    /// (set A: -1 for DoF0-2, +1 for DoF3). Joint torque `tau = s r (F_ago - F_ant)`.
    pub agonist_sign: f64,
    /// Pulley radius `r`, m (FACTS: 0.037).
    pub pulley_radius_m: f64,
    /// The two muscles of this DoF.
    pub muscle: MuscleParams,
    /// First-order pressure lag `tau_p`, s: `p' = (p_cmd(t - delay) - p) / tau_p`
    /// (FACTS: 0.0159 DoF0, 0.0439 others).
    pub pressure_lag_s: f64,
    /// Valve delay in integration substeps (FACTS: 1-3 samples on the real robot).
    pub valve_delay_substeps: u32,
    /// Rope-pulley friction.
    pub friction: FrictionParams,
    /// Viscoelastic creep element.
    pub creep: CreepParams,
    /// End-stop stiffness beyond the joint limits, N m/rad.
    pub stop_stiffness_nm_per_rad: f64,
    /// End-stop damping while in contact, N m s/rad.
    pub stop_damping_nms: f64,
    /// Standard deviation of the process-noise torque, drawn per control step, N m.
    pub process_noise_nm: f64,
    /// Encoder quantum, rad (quantisation of the measured angle).
    pub encoder_resolution_rad: f64,
    /// Standard deviation of the angle-measurement noise (before quantisation), rad.
    pub angle_noise_rad: f64,
}

/// Which physical effects are on (all on by default; tests switch some off).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Switches {
    /// Gravity.
    pub gravity: bool,
    /// Muscle forces (off: the chain is free).
    pub muscles: bool,
    /// Pressure-force hysteresis.
    pub hysteresis: bool,
    /// Friction and creep.
    pub friction: bool,
    /// End stops.
    pub end_stops: bool,
    /// Process and sensor noise, encoder quantisation.
    pub noise: bool,
}

impl Default for Switches {
    fn default() -> Self {
        Self {
            gravity: true,
            muscles: true,
            hysteresis: true,
            friction: true,
            end_stops: true,
            noise: true,
        }
    }
}

/// Full configuration of the arm simulator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmSimConfig {
    /// Master seed of the process- and sensor-noise streams.
    pub seed: u64,
    /// Integration substeps per 10 ms control step (10 = 1 kHz RK4).
    pub substeps: u32,
    /// Rest posture, rad (lbic-arm's `REST_Q_RAD`); an equilibrium at the anchor pressures.
    pub rest_q_rad: [f64; 4],
    /// Inertial parameters.
    pub chain: ChainParams,
    /// Joint ranges (end stops), rad (lbic-arm default: rest +- 85 deg).
    pub joint_limits: JointLimits,
    /// Anchors and muscle limits (lbic-arm default: FACTS).
    pub pressures: PressureLimits,
    /// Per-DoF parameters.
    pub dofs: [DofParams; 4],
    /// Pressure-force hysteresis of all muscles.
    pub hysteresis: HysteresisParams,
    /// Standard deviation of the joint-rate measurement noise, rad/s.
    pub rate_noise_radps: f64,
    /// Standard deviation of the pressure-sensor noise, pressure units.
    pub pressure_noise: f64,
    /// Physical effects on/off.
    pub enable: Switches,
}

/// Calibrated per-DoF defaults (see [`ArmSimConfig`] docs and the module README table).
fn default_dofs() -> [DofParams; 4] {
    #[allow(clippy::too_many_arguments)]
    let dof = |sign: f64,
               r0: f64,
               l0: f64,
               lag: f64,
               delay: u32,
               fr: [f64; 4],
               creep: [f64; 2],
               stop: [f64; 2],
               noise: f64| DofParams {
        agonist_sign: sign,
        pulley_radius_m: 0.037,
        muscle: MuscleParams {
            inner_radius_m: r0,
            braid_angle_deg: 23.0,
            rest_length_m: l0,
            rest_mean_contraction: 0.10,
        },
        pressure_lag_s: lag,
        valve_delay_substeps: delay,
        friction: FrictionParams {
            coulomb_nm: fr[0],
            coulomb_per_tension: fr[1],
            smoothing_radps: fr[2],
            viscous_nms: fr[3],
        },
        creep: CreepParams {
            stiffness_nm_per_rad: creep[0],
            rate_per_s: creep[1],
        },
        stop_stiffness_nm_per_rad: stop[0],
        stop_damping_nms: stop[1],
        process_noise_nm: noise,
        encoder_resolution_rad: 2.0 * std::f64::consts::PI / 40000.0,
        angle_noise_rad: 5e-5,
    };
    [
        dof(
            -1.0,
            0.01835,
            0.2724,
            0.0159,
            10,
            [0.298, 0.002, 0.05, 9.65],
            [0.0107, 1.19],
            [1000.0, 5.0],
            0.02,
        ),
        dof(
            -1.0,
            0.0243,
            0.2302,
            0.0439,
            10,
            [24.27, 0.002, 0.1917, 17.22],
            [3.448, 0.01096],
            [1000.0, 5.0],
            0.02,
        ),
        dof(
            -1.0,
            0.01735,
            0.31,
            0.0439,
            0,
            [1.018, 0.004, 0.1, 3.66],
            [84.0, 15.23],
            [1000.0, 5.0],
            0.02,
        ),
        dof(
            1.0,
            0.0114,
            0.5105,
            0.0439,
            5,
            [0.00503, 0.0, 0.0486, 0.0959],
            [229.2, 6.89],
            [300.0, 0.5],
            0.002,
        ),
    ]
}

impl Default for ArmSimConfig {
    fn default() -> Self {
        Self {
            seed: 0x05ee_da53,
            substeps: 10,
            rest_q_rad: REST_Q_RAD,
            chain: ChainParams::default(),
            joint_limits: JointLimits::default(),
            pressures: PressureLimits::default(),
            dofs: default_dofs(),
            hysteresis: HysteresisParams::default(),
            rate_noise_radps: 0.005,
            pressure_noise: 20.0,
            enable: Switches::default(),
        }
    }
}

fn check_range(field: String, v: f64, lo: f64, hi: f64) -> Result<(), SimError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(SimError::invalid(
            field,
            v,
            format!("must lie in [{lo}, {hi}]"),
        ))
    }
}

impl ArmSimConfig {
    /// Integration step, s (`0.01 / substeps`).
    pub fn dt_s(&self) -> f64 {
        lbic_core::CONTROL_DT_S / f64::from(self.substeps.max(1))
    }

    /// Checks every field against its physical or numerical bound and names the first
    /// offender. Also checks that the explicit RK4 step resolves the end-stop stiffness and
    /// the pressure lag (damping is integrated linearly implicitly).
    pub fn validate(&self) -> Result<(), SimError> {
        if !(1..=100).contains(&self.substeps) {
            return Err(SimError::invalid(
                "substeps",
                f64::from(self.substeps),
                "must lie in [1, 100] (integration at 100 Hz..10 kHz)",
            ));
        }
        self.chain.validate()?;
        self.joint_limits.validate()?;
        self.pressures.validate()?;
        self.hysteresis.validate()?;
        let dt = self.dt_s();
        for (i, r) in self.rest_q_rad.iter().enumerate() {
            let (lo, hi) = (self.joint_limits.min_rad[i], self.joint_limits.max_rad[i]);
            check_range(format!("rest_q_rad[{i}]"), *r, lo, hi)?;
        }
        check_range("rate_noise_radps".into(), self.rate_noise_radps, 0.0, 10.0)?;
        check_range("pressure_noise".into(), self.pressure_noise, 0.0, 2000.0)?;
        // Smallest inertia each DoF can see (armature plus the racket's roll inertia for DoF3);
        // used to bound the explicit step against the stiff elements.
        let j_min = [
            self.chain.armature_kgm2[0] + self.chain.yaw_carriage_izz_kgm2,
            self.chain.armature_kgm2[1] + self.chain.racket_mass_kg * 0.1 * 0.1,
            self.chain.armature_kgm2[2] + self.chain.racket_mass_kg * 0.1 * 0.1,
            self.chain.armature_kgm2[3] + self.chain.racket_inertia_kgm2[2],
        ];
        for (i, d) in self.dofs.iter().enumerate() {
            let f = |name: &str| format!("dofs[{i}].{name}");
            if d.agonist_sign != 1.0 && d.agonist_sign != -1.0 {
                return Err(SimError::invalid(
                    f("agonist_sign"),
                    d.agonist_sign,
                    "must be +1 or -1",
                ));
            }
            check_range(f("pulley_radius_m"), d.pulley_radius_m, 0.005, 0.2)?;
            d.muscle.validate(&f("muscle"))?;
            check_range(f("pressure_lag_s"), d.pressure_lag_s, 2.0 * dt, 1.0)?;
            let max_delay = MAX_DELAY_PERIODS * self.substeps;
            if d.valve_delay_substeps > max_delay {
                return Err(SimError::invalid(
                    f("valve_delay_substeps"),
                    f64::from(d.valve_delay_substeps),
                    format!("must be <= {max_delay} ({MAX_DELAY_PERIODS} control periods)"),
                ));
            }
            check_range(f("friction.coulomb_nm"), d.friction.coulomb_nm, 0.0, 50.0)?;
            check_range(
                f("friction.coulomb_per_tension"),
                d.friction.coulomb_per_tension,
                0.0,
                0.2,
            )?;
            check_range(
                f("friction.smoothing_radps"),
                d.friction.smoothing_radps,
                1e-4,
                10.0,
            )?;
            check_range(
                f("friction.viscous_nms"),
                d.friction.viscous_nms,
                0.0,
                200.0,
            )?;
            check_range(
                f("creep.stiffness_nm_per_rad"),
                d.creep.stiffness_nm_per_rad,
                0.0,
                1e4,
            )?;
            check_range(f("creep.rate_per_s"), d.creep.rate_per_s, 1e-3, 1e3)?;
            check_range(
                f("stop_stiffness_nm_per_rad"),
                d.stop_stiffness_nm_per_rad,
                0.0,
                1e6,
            )?;
            check_range(f("stop_damping_nms"), d.stop_damping_nms, 0.0, 1e4)?;
            check_range(f("process_noise_nm"), d.process_noise_nm, 0.0, 10.0)?;
            check_range(
                f("encoder_resolution_rad"),
                d.encoder_resolution_rad,
                0.0,
                0.01,
            )?;
            check_range(f("angle_noise_rad"), d.angle_noise_rad, 0.0, 0.1)?;
            // Explicit-step resolution of the stiff springs: sqrt(k / J_min) dt <= 1.
            for (name, k) in [
                ("stop_stiffness_nm_per_rad", d.stop_stiffness_nm_per_rad),
                ("creep.stiffness_nm_per_rad", d.creep.stiffness_nm_per_rad),
            ] {
                if (k / j_min[i]).sqrt() * dt > 1.0 {
                    return Err(SimError::invalid(
                        f(name),
                        k,
                        format!(
                            "too stiff for the step {dt} s: need sqrt(k / J_min) dt <= 1 with J_min {:.2e} kg m^2",
                            j_min[i]
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_errors_name_the_field() {
        assert!(ArmSimConfig::default().validate().is_ok());
        let mut c = ArmSimConfig::default();
        c.dofs[2].friction.viscous_nms = -1.0;
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("dofs[2].friction.viscous_nms"), "{e}");
        let mut c = ArmSimConfig::default();
        c.dofs[1].valve_delay_substeps = 1000;
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("valve_delay_substeps")
        );
    }

    #[test]
    fn config_round_trips_and_rejects_unknown_fields() {
        let c = ArmSimConfig::default();
        let s = serde_json::to_string(&c).unwrap();
        let back: ArmSimConfig = serde_json::from_str(&s).unwrap();
        assert!(back.validate().is_ok());
        assert_eq!(back.seed, c.seed);
        assert_eq!(back.enable, c.enable);
        for i in 0..4 {
            let (a, b) = (
                back.dofs[i].muscle.rest_length_m,
                c.dofs[i].muscle.rest_length_m,
            );
            assert!((a - b).abs() <= 1e-15 * b.abs());
        }
        let bad = s.replacen("\"seed\"", "\"seeed\"", 1);
        assert!(serde_json::from_str::<ArmSimConfig>(&bad).is_err());
    }
}
