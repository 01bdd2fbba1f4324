//! Configuration of the arm simulator: an immutable, validated parameter set.
//!
//! `Default` gives the calibrated values. "Calibrated" means chosen (Nelder-Mead, example
//! `arm_calibrate`) so that two things hold at once:
//! - small signals: `lbic_control::sysid::identify` with its default configuration (multisine
//!   of +-2500 units, +-1620 on DoF1) finds, around rest, a response matching the real robot's
//!   set A (FACTS) within 3 dB and 30 deg from 0.2 to 4 Hz (measured with the default seed:
//!   BLA max 2.3 dB / 19.4 deg, 2.2 / 14.3, 2.5 / 24.9, 1.8 / 18.9 for DoF0-3; `lbic sysid
//!   --seed 0..3`, identified model: DoF0 <= 2.2 dB / 27.9 deg, DoF1 <= 2.1 / 13.4,
//!   DoF2 <= 2.6 / 26.6, DoF3 <= 1.8 / 19.6; `arm_calibrate cli 0,1,2,3`);
//! - large signals: ILC with set A as the nominal model (Table 1, FACTS limits) tracks the
//!   paper's interception references (planner defaults, v_hit = 5 m/s: q0 strokes of
//!   -78..+83 deg at up to 9.8 rad/s) to a few mm (eq. 8) within the pressure limits
//!   (`arm_ilc`, `lbic ilc`), while the first iteration is poor (about 0.3 m).
//!
//! | parameter | DoF0 | DoF1 | DoF2 | DoF3 | source |
//! |---|---|---|---|---|---|
//! | pulley radius, m | 0.037 | 0.037 | 0.037 | 0.037 | FACTS |
//! | pressure lag, s | 0.0159 | 0.0439 | 0.0439 | 0.0439 | FACTS (lab's MuJoCo model) |
//! | valve delay, ms | 5 | 5 | 0 | 5 | FACTS: 1-3 samples on the robot; calibrated (set A has nd = 0) |
//! | anchors, limits | FACTS | FACTS | FACTS | FACTS | `lbic_arm::PressureLimits` |
//! | muscle inner radius, mm | 16.8 | 23.75 | 24.1 | 11.4 | calibrated (Festo DMSP-20..40 sizes; DoF2 see below) |
//! | braid angle, deg | 23 | 23 | 23 | 23 | typical McKibben (20-30 deg) |
//! | muscle rest length, m | 0.70 | 0.45 | 0.2835 | 0.511 | DoF0/1: chosen (see below); DoF2/3 calibrated |
//! | mean rest contraction | 0.10 | 0.10 | 0.10 | 0.10 | typical pretension; the split is solved for equilibrium |
//! | Coulomb c0, N m | 8.57 | 14.6 | 0.388 | 0.005 | calibrated |
//! | Coulomb smoothing v_s, rad/s | 0.81 | 0.150 | 0.568 | 0.049 | calibrated (saturating damping, see below) |
//! | Coulomb per rope tension | 0.002 | 0.002 | 0.0030 | 0 | typical; DoF2 calibrated, the largest ratio (FACTS: most rope friction on the elbow), but the calibrated c0 of DoF0/1 dominate in absolute terms (see below) |
//! | viscous, N m s/rad | 1.48 | 13.5 | 11.2 | 0.096 | calibrated |
//! | creep / presliding stiffness, N m/rad | 50.3 | 202 | 79.9 | 229 | calibrated |
//! | creep rate, 1/s | 0.378 | 0.551 | 12.47 | 6.89 | calibrated |
//! | presliding yield, N m | 7.79 | 4.29 | none | none | calibrated (DoF0/1) |
//! | end stop, N m/rad; N m s/rad | 1000; 5 | 1000; 5 | 1000; 5 | 300; 0.5 | numerical (stiff, resolved at 1 kHz) |
//! | process noise, N m | 0.02 | 0.02 | 0.02 | 0.002 | typical (small, non-repeatable) |
//! | encoder quantum, rad | 2 pi / 40000 | same | same | same | typical optical encoder |
//! | angle noise, rad | 5e-5 | 5e-5 | 5e-5 | 5e-5 | typical |
//!
//! Hysteresis: play operators of half-width 100, 300, 600 units, weight 0.15 each (loop
//! width 300 units = 0.06 bar; typical of PAM force-pressure loops). Inertias: FACTS masses
//! ([`ChainParams`]).
//!
//! The physics behind set A's shape, and why a full stroke is much livelier than the
//! identification suggests (the paper: "our model is a very coarse approximation"):
//! - Small signals see a stiff, heavily damped arm: the slow real pole of set A is
//!   stiffness over damping (on DoF1 gravity's negative stiffness, 4.4 N m/rad at rest,
//!   lowers it further), the pressure lag and the creep element shape the band near 2 Hz.
//! - Both are amplitude dependent, as in real PAMs. The damping is mostly a regularised
//!   Coulomb term (braid and rope friction) with a wide transition `v_s`: it acts as a
//!   damping `c0 / v_s` at identification rates (DoF0 about 1 rad/s, DoF1 0.2 rad/s) but
//!   saturates at `c0` in a stroke at 8-10 rad/s (a viscous term of the same small-signal
//!   damping would cost 100+ N m there, more than the muscles give). Part of the stiffness
//!   is presliding (Dahl) friction of the braid ([`CreepParams`]): stiff for the small
//!   strokes of the identification, yielding at `tau_y` in a full stroke.
//! - The muscles of DoF0 and DoF1 are long (0.70 and 0.45 m; those of the earlier
//!   calibration were 0.27 and 0.23 m): the robot's +-85 deg range moves the rope by
//!   +-0.055 m, which a McKibben muscle covers within 0..25 % contraction only if
//!   `L0 >~ 0.4 m`; and a short muscle's stiffness `~ r^2 / L0` holds DoF0 back at -50 deg
//!   at the pressure limit where the references ask -78 deg. With the long muscles the
//!   presliding element supplies the small-signal stiffness set A shows.
//! - DoF1 can push towards upright (u > 0) only up to +1800 units: its return relies on the
//!   muscle stiffness, so it keeps a stiff pair (the 202 N m/rad creep element relaxes at
//!   0.55 1/s).
//! - DoF2 (elbow; recalibrated with `arm_calibrate optn 2 0,1,2,3 ...` against the identified
//!   model of `lbic sysid --seed 0..3`, DoF0/1/3 unchanged): set A's elbow behaves like a
//!   first-order lag at 0.2 Hz with little extra phase up to 4 Hz (plus a near-cancelling
//!   pole/zero pair at 2.1/2.2 Hz), while the FACTS pressure lag (0.0439 s, kept) alone costs
//!   48 deg at 4 Hz. The match therefore needs an overdamped forearm: a large viscous term
//!   (11.2 N m s/rad; with the 0.095 kg m^2 of forearm and racket at rest the mechanical pole
//!   `d / J` lies near 19 Hz) and the phase lead of the creep element's zero (`rate`
//!   12.5 1/s, 2 Hz), with a larger, shorter muscle pair (24.1 mm, like DoF1's; 0.2835 m)
//!   for the gain and stiffness.
//!   The Coulomb part is small and mostly rope friction (`mu r (F_ago + F_ant)` = 0.40 N m at
//!   the anchors, `c0` 0.39 N m); a Coulomb torque of DoF0/1's size (10-15 N m) would make
//!   DoF2 the joint with the largest friction as FACTS says, but it misses set A by 11 dB
//!   (c0 = 15 N m) and 5 dB (mu = 0.04); the largest friction per rope tension is what
//!   DoF2 keeps. The calibration also requires the identified DoF2 model to stay minimum
//!   phase (as set A): a nearby optimum (identified as 2 zeros / 1 pole, nd 2-3, zeros
//!   outside the unit circle) fitted as well but broke ILC with the identified nominal model
//!   (`lbic ilc`'s default: 150 mm instead of 4 mm).
//!   Large signals: a full-range swing still peaks at 10.4 rad/s (11.5 before, robot 7.0).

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

/// A spring in parallel with the muscles whose anchor `q_c` slides: the viscoelastic creep
/// and the presliding (braid) friction of the muscles and ropes,
///
/// `tau = -k z`, `z = q - q_c`, `z' = q' - rate z - |q'| z k / tau_y`
///
/// (a Maxwell spring-dashpot with relaxation `rate`, and a Dahl friction element of
/// presliding stiffness `k` and yield torque `tau_y`, as in the Maxwell-slip / Dahl models of
/// PAM hysteresis, Vo-Minh et al. 2011). Small motions see the stiffness `k`; strokes longer
/// than `tau_y / k` saturate it at `tau_y` (Coulomb-like), so a small-signal identification
/// finds the arm stiffer than a full stroke does. Relaxed at rest, it never shifts an
/// equilibrium. `tau_y = 0` switches the yield off (a plain linear Maxwell element).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CreepParams {
    /// Spring stiffness `k`, N m/rad.
    pub stiffness_nm_per_rad: f64,
    /// Relaxation rate `k / c`, 1/s.
    pub rate_per_s: f64,
    /// Yield torque `tau_y` of the presliding element, N m (0 = no yield).
    #[serde(default)]
    pub yield_nm: f64,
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
               creep: [f64; 3],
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
            yield_nm: creep[2],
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
            0.01679,
            0.70,
            0.0159,
            5,
            [8.573, 0.002, 0.806, 1.478],
            [50.34, 0.3783, 7.79],
            [1000.0, 5.0],
            0.02,
        ),
        dof(
            -1.0,
            0.02375,
            0.45,
            0.0439,
            5,
            [14.57, 0.002, 0.150, 13.45],
            [201.6, 0.5507, 4.287],
            [1000.0, 5.0],
            0.02,
        ),
        dof(
            -1.0,
            0.0241,
            0.2835,
            0.0439,
            0,
            [0.388, 0.0030, 0.568, 11.20],
            [79.9, 12.47, 0.0],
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
            [229.2, 6.89, 0.0],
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
            check_range(f("creep.yield_nm"), d.creep.yield_nm, 0.0, 100.0)?;
            // The presliding element's rate |q'| k / tau_y must stay resolved by the explicit
            // step up to 20 rad/s: 20 k / tau_y dt <= 1.
            if d.creep.yield_nm > 0.0
                && 20.0 * d.creep.stiffness_nm_per_rad / d.creep.yield_nm * dt > 1.0
            {
                return Err(SimError::invalid(
                    f("creep.yield_nm"),
                    d.creep.yield_nm,
                    format!(
                        "too small for the stiffness {} N m/rad at the step {dt} s: need 20 k / tau_y dt <= 1",
                        d.creep.stiffness_nm_per_rad
                    ),
                ));
            }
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
