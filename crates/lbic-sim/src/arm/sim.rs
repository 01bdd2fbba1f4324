//! The arm simulator: muscles, friction, chain dynamics and sensors, stepped at 100 Hz
//! with a fixed-step RK4 integration inside (default 1 kHz).
//!
//! Per control step (10 ms) with the command `u` (pressure units, per DoF):
//! 1. refuse non-finite `u` ([`PlantError::NonFiniteCommand`]; nothing changes);
//! 2. clip `u` to both muscles' limits and the ILC limits (`PressureLimits::clip`, counted);
//! 3. commanded pressures `p_ago = anchor_ago + u`, `p_ant = anchor_ant - u`, held for the period;
//! 4. a process-noise torque per DoF, `N(0, sigma^2)`, held for the period;
//! 5. per substep `h = 0.01 / substeps`: valve delay `d` substeps, exact first-order lag
//!    `p <- p_cmd + (p - p_cmd) exp(-h / tau_p)`, play-operator hysteresis `p_eff`, then one
//!    RK4 step of `M(q) q'' + C q' + g = tau_muscle + tau_friction + tau_creep + tau_stop + tau_noise`
//!    with `p_eff` interpolated linearly over the substep;
//! 6. measure: `q_meas = res * round((q + n_q) / res)`, `qd + n_qd`, pressures `+ n_p`.
//!
//! Joint torques of DoF i (`s` the agonist sign, `r` the pulley radius, `L0` the muscle length):
//! - contractions `eps_ago = eps_ago0 + s r (q - q_rest) / L0`, `eps_ant = eps_ant0 - s r (q - q_rest) / L0`;
//! - muscles `tau_m = s r (F(p_eff_ago, eps_ago) - F(p_eff_ant, eps_ant))` (McKibben law, [`super::muscle`]);
//! - friction `-(c0 + mu r (F_ago + F_ant)) sgn_s(qd / v_s) - d qd`, `sgn_s(x) = x / sqrt(1 + x^2)`;
//!   creep and presliding friction `-k (q - q_c)`, `q_c' = (rate + |qd| k / tau_y) (q - q_c)`;
//! - end stops `-k_s (q - q_max) - c_s qd` beyond a limit (never pulling back into the stop).
//!
//! The rest contractions `eps_ago0 = e + delta`, `eps_ant0 = e - delta` are solved at
//! construction so that `tau_m(q_rest, anchors) = g(q_rest)`: the rest posture is an exact
//! equilibrium (friction, creep and hysteresis vanish there once settled).

use lbic_core::plant::check_finite;
use lbic_core::{CONTROL_PERIOD_NS, NUM_DOFS, Observation, Plant, PlantError, PlantStats, TimeNs};

use super::config::{ArmSimConfig, MAX_DELAY_PERIODS};
use super::dynamics::{Chain, GRAVITY_MPS2};
use super::error::SimError;
use super::lagrange::LagrangeChain;
#[cfg(target_arch = "x86_64")]
use super::lanes::Avx4;
use super::lanes::{Lanes, Scalar4};
use super::muscle::{McKibben, NUM_PLAYS, gauge_pa};
use super::noise::NoiseStream;

/// Length of the commanded-pressure ring (covers the largest valve delay).
const RING: usize = MAX_DELAY_PERIODS as usize + 1;

/// Pressures per DoF, `[agonist, antagonist]`, pressure units.
pub type MusclePressures = [[f64; 2]; NUM_DOFS];

/// Per-DoF constants of [`ArmModel::deriv_fast`] as one array per quantity (index = DoF),
/// so its loop over the four DoFs is straight-line code on four lanes.
#[derive(Debug, Clone, Copy, Default)]
struct DofLanes {
    radius: [f64; NUM_DOFS],
    q_rest: [f64; NUM_DOFS],
    e_ago: [f64; NUM_DOFS],
    e_ant: [f64; NUM_DOFS],
    law_a: [f64; NUM_DOFS],
    law_b: [f64; NUM_DOFS],
    coulomb: [f64; NUM_DOFS],
    per_tension: [f64; NUM_DOFS],
    viscous: [f64; NUM_DOFS],
    creep_k: [f64; NUM_DOFS],
    creep_rate: [f64; NUM_DOFS],
    /// `1 / L0`, `1 / v_s`, `k / tau_y` (0 without yield): products instead of divisions.
    inv_rest_length: [f64; NUM_DOFS],
    inv_smoothing: [f64; NUM_DOFS],
    k_over_yield: [f64; NUM_DOFS],
    q_max: [f64; NUM_DOFS],
    q_min: [f64; NUM_DOFS],
    stop_k: [f64; NUM_DOFS],
    stop_c: [f64; NUM_DOFS],
    /// `s r` (exact: `s = +-1`) and `-k_s`, products the torques use as their first factor.
    sign_radius: [f64; NUM_DOFS],
    neg_stop_k: [f64; NUM_DOFS],
    /// Effective muscle area `A` of the force law per DoF, m^2.
    area: [f64; NUM_DOFS],
}

impl DofLanes {
    fn new(
        cfg: &ArmSimConfig,
        rest_contraction: &[[f64; 2]; NUM_DOFS],
        laws: &[McKibben; NUM_DOFS],
    ) -> Self {
        let d = &cfg.dofs;
        let f = |g: &dyn Fn(usize) -> f64| -> [f64; NUM_DOFS] { std::array::from_fn(g) };
        Self {
            radius: f(&|i| d[i].pulley_radius_m),
            q_rest: cfg.rest_q_rad,
            e_ago: f(&|i| rest_contraction[i][0]),
            e_ant: f(&|i| rest_contraction[i][1]),
            law_a: f(&|i| laws[i].a),
            law_b: f(&|i| laws[i].b),
            coulomb: f(&|i| d[i].friction.coulomb_nm),
            per_tension: f(&|i| d[i].friction.coulomb_per_tension),
            viscous: f(&|i| d[i].friction.viscous_nms),
            creep_k: f(&|i| d[i].creep.stiffness_nm_per_rad),
            creep_rate: f(&|i| d[i].creep.rate_per_s),
            inv_rest_length: f(&|i| 1.0 / d[i].muscle.rest_length_m),
            inv_smoothing: f(&|i| 1.0 / d[i].friction.smoothing_radps),
            k_over_yield: f(&|i| {
                let c = &d[i].creep;
                if c.yield_nm > 0.0 {
                    c.stiffness_nm_per_rad / c.yield_nm
                } else {
                    0.0
                }
            }),
            q_max: cfg.joint_limits.max_rad,
            q_min: cfg.joint_limits.min_rad,
            stop_k: f(&|i| d[i].stop_stiffness_nm_per_rad),
            stop_c: f(&|i| d[i].stop_damping_nms),
            sign_radius: f(&|i| d[i].agonist_sign * d[i].pulley_radius_m),
            neg_stop_k: f(&|i| -d[i].stop_stiffness_nm_per_rad),
            area: f(&|i| laws[i].area_m2),
        }
    }
}

/// The immutable, validated model: configuration plus derived constants.
#[derive(Debug, Clone)]
pub struct ArmModel {
    cfg: ArmSimConfig,
    chain: Chain,
    fast: LagrangeChain,
    laws: [McKibben; NUM_DOFS],
    rest_contraction: [[f64; 2]; NUM_DOFS],
    lag_decay: [f64; NUM_DOFS],
    dt_s: f64,
    /// Integrate with the reference path (the unoptimised derivative; tests compare).
    reference_path: bool,
    lanes: DofLanes,
    /// Per substep `j` and DoF: `floor((j - delay) / substeps)`, the control period (relative
    /// to the current one) whose command the valve passes (integer divisions once, here).
    delay_shift: Vec<[i64; NUM_DOFS]>,
}

/// The mutable state of one simulated arm.
#[derive(Debug, Clone)]
pub struct ArmState {
    /// Time since the last reset, ns.
    pub t_ns: TimeNs,
    /// Joint angles, rad.
    pub q_rad: [f64; NUM_DOFS],
    /// Joint rates, rad/s.
    pub dq_radps: [f64; NUM_DOFS],
    /// Creep-element positions `q_c`, rad.
    pub creep_q_rad: [f64; NUM_DOFS],
    /// Actual (lagged) muscle pressures, pressure units.
    pub pressure: MusclePressures,
    /// Effective (hysteretic) pressures the force law sees, pressure units.
    pub pressure_eff: MusclePressures,
    /// Last valid clipped command, pressure units.
    pub last_u: [f64; NUM_DOFS],
    plays: [[[f64; NUM_PLAYS]; 2]; NUM_DOFS],
    cmd_ring: [MusclePressures; RING],
    steps_since_reset: u64,
    tau_noise: [f64; NUM_DOFS],
    rng_process: NoiseStream,
    rng_sensor: NoiseStream,
    stats: PlantStats,
}

#[derive(Debug, Clone, Copy)]
struct Ode {
    q: [f64; NUM_DOFS],
    dq: [f64; NUM_DOFS],
    c: [f64; NUM_DOFS],
}

impl Ode {
    /// The RK4 combination `x + h/6 (k1 + 2 k2 + 2 k3 + k4)` (both the fast and the
    /// reference step end with it).
    #[inline(always)]
    fn rk4_combine(&self, h: f64, k1: &Ode, k2: &Ode, k3: &Ode, k4: &Ode) -> Ode {
        let w = h / 6.0;
        let x = self;
        Ode {
            q: std::array::from_fn(|i| {
                x.q[i] + w * (k1.q[i] + 2.0 * k2.q[i] + 2.0 * k3.q[i] + k4.q[i])
            }),
            dq: std::array::from_fn(|i| {
                x.dq[i] + w * (k1.dq[i] + 2.0 * k2.dq[i] + 2.0 * k3.dq[i] + k4.dq[i])
            }),
            c: std::array::from_fn(|i| {
                x.c[i] + w * (k1.c[i] + 2.0 * k2.c[i] + 2.0 * k3.c[i] + k4.c[i])
            }),
        }
    }

    fn axpy(&self, h: f64, k: &Ode) -> Ode {
        Ode {
            q: std::array::from_fn(|i| self.q[i] + h * k.q[i]),
            dq: std::array::from_fn(|i| self.dq[i] + h * k.dq[i]),
            c: std::array::from_fn(|i| self.c[i] + h * k.c[i]),
        }
    }
}

/// [`Ode`] as [`Lanes`] (lane = DoF), the state of the fast path's substep loop.
#[derive(Debug, Clone, Copy)]
struct OdeLanes<V> {
    q: V,
    dq: V,
    c: V,
}

impl<V: Lanes> OdeLanes<V> {
    #[inline(always)]
    fn from_ode(x: &Ode) -> Self {
        Self {
            q: V::from_array(x.q),
            dq: V::from_array(x.dq),
            c: V::from_array(x.c),
        }
    }

    #[inline(always)]
    fn to_ode(self) -> Ode {
        Ode {
            q: self.q.to_array(),
            dq: self.dq.to_array(),
            c: self.c.to_array(),
        }
    }

    /// [`Ode::rk4_combine`] as lane operations (the same sums in the same order).
    #[inline(always)]
    fn rk4_combine(&self, h: f64, k1: &Self, k2: &Self, k3: &Self, k4: &Self) -> Self {
        let w = V::splat(h / 6.0);
        let two = V::splat(2.0);
        let comb = |x: V, a: V, b: V, c: V, d: V| x + w * (a + two * b + two * c + d);
        Self {
            q: comb(self.q, k1.q, k2.q, k3.q, k4.q),
            dq: comb(self.dq, k1.dq, k2.dq, k3.dq, k4.dq),
            c: comb(self.c, k1.c, k2.c, k3.c, k4.c),
        }
    }

    /// [`Ode::axpy`] as lane operations.
    #[inline(always)]
    fn axpy(&self, h: f64, k: &Self) -> Self {
        let h = V::splat(h);
        Self {
            q: self.q + h * k.q,
            dq: self.dq + h * k.dq,
            c: self.c + h * k.c,
        }
    }
}

/// The pressures as lanes `(agonists, antagonists)` over the DoFs.
#[inline(always)]
fn pressure_lanes<V: Lanes>(p: &MusclePressures) -> (V, V) {
    (
        V::from_array(std::array::from_fn(|i| p[i][0])),
        V::from_array(std::array::from_fn(|i| p[i][1])),
    )
}

impl ArmModel {
    /// Validates `cfg` and derives the model (rest contractions solved for equilibrium).
    pub fn new(cfg: ArmSimConfig) -> Result<Self, SimError> {
        cfg.validate()?;
        let g = if cfg.enable.gravity {
            GRAVITY_MPS2
        } else {
            0.0
        };
        let chain = Chain::new(&cfg.chain, g);
        let fast = LagrangeChain::new(&cfg.chain, g);
        let laws = cfg.dofs.map(|d| McKibben::new(&d.muscle));
        let dt_s = cfg.dt_s();
        let lag_decay = cfg.dofs.map(|d| (-dt_s / d.pressure_lag_s).exp());
        let g_rest = chain.gravity_torques(&cfg.rest_q_rad);
        let mut rest_contraction = [[0.0; 2]; NUM_DOFS];
        for i in 0..NUM_DOFS {
            let d = &cfg.dofs[i];
            let pa = [
                gauge_pa(cfg.pressures.anchor_ago[i]),
                gauge_pa(cfg.pressures.anchor_ant[i]),
            ];
            let need = if cfg.enable.muscles { g_rest[i] } else { 0.0 };
            let delta = solve_rest_offset(
                &laws[i],
                d.muscle.rest_mean_contraction,
                d.pulley_radius_m,
                d.agonist_sign,
                pa,
                need,
            )
            .map_err(|reason| SimError::RestNotHoldable {
                dof: i,
                torque_nm: need,
                reason,
            })?;
            let e = d.muscle.rest_mean_contraction;
            rest_contraction[i] = [e + delta, e - delta];
        }
        let n_sub = i64::from(cfg.substeps);
        let delay_shift = (0..n_sub)
            .map(|j| {
                std::array::from_fn(|i| {
                    (j - i64::from(cfg.dofs[i].valve_delay_substeps)).div_euclid(n_sub)
                })
            })
            .collect();
        Ok(Self {
            delay_shift,
            lanes: DofLanes::new(&cfg, &rest_contraction, &laws),
            cfg,
            chain,
            fast,
            laws,
            rest_contraction,
            lag_decay,
            dt_s,
            reference_path: false,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &ArmSimConfig {
        &self.cfg
    }

    /// The rigid-body chain.
    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// Muscle contractions `[agonist, antagonist]` per DoF at the rest posture (solved).
    pub fn rest_contractions(&self) -> [[f64; 2]; NUM_DOFS] {
        self.rest_contraction
    }

    /// Integration step, s.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// The state at rest with the anchor pressures, settled (hysteresis and creep relaxed).
    /// The noise streams are seeded from `cfg.seed`.
    pub fn rest_state(&self) -> ArmState {
        let anchors = self.anchor_pressures();
        let plays = anchors.map(|pp| pp.map(|p| self.cfg.hysteresis.relaxed(p)));
        ArmState {
            t_ns: 0,
            q_rad: self.cfg.rest_q_rad,
            dq_radps: [0.0; NUM_DOFS],
            creep_q_rad: self.cfg.rest_q_rad,
            pressure: anchors,
            pressure_eff: anchors,
            last_u: [0.0; NUM_DOFS],
            plays,
            cmd_ring: [anchors; RING],
            steps_since_reset: 0,
            tau_noise: [0.0; NUM_DOFS],
            rng_process: NoiseStream::new(self.cfg.seed, "arm-process-noise"),
            rng_sensor: NoiseStream::new(self.cfg.seed, "arm-sensor-noise"),
            stats: PlantStats::default(),
        }
    }

    /// Puts `state` back to rest at the anchor pressures (settled), keeping its noise streams
    /// running (noise is not repeatable across resets) and its counters.
    pub fn reset(&self, state: &mut ArmState) {
        let mut fresh = self.rest_state();
        std::mem::swap(&mut fresh.rng_process, &mut state.rng_process);
        std::mem::swap(&mut fresh.rng_sensor, &mut state.rng_sensor);
        fresh.stats = state.stats;
        *state = fresh;
    }

    fn anchor_pressures(&self) -> MusclePressures {
        let p = &self.cfg.pressures;
        std::array::from_fn(|i| [p.anchor_ago[i], p.anchor_ant[i]])
    }

    /// Muscle torques `tau_m = s r (F_ago - F_ant)` per DoF, N m, at the angles `q` for the
    /// effective pressures `p_eff` (pressure units). Also returns the rope-tension torques
    /// `r (F_ago + F_ant)`.
    pub fn muscle_torques(
        &self,
        q: &[f64; NUM_DOFS],
        p_eff: &MusclePressures,
    ) -> ([f64; NUM_DOFS], [f64; NUM_DOFS]) {
        let mut tau = [0.0; NUM_DOFS];
        let mut tension = [0.0; NUM_DOFS];
        if !self.cfg.enable.muscles {
            return (tau, tension);
        }
        for i in 0..NUM_DOFS {
            let d = &self.cfg.dofs[i];
            let s = d.agonist_sign;
            let r = d.pulley_radius_m;
            let de = s * r * (q[i] - self.cfg.rest_q_rad[i]) / d.muscle.rest_length_m;
            let [e_ago, e_ant] = self.rest_contraction[i];
            let f_ago = self.laws[i].force(gauge_pa(p_eff[i][0]), e_ago + de);
            let f_ant = self.laws[i].force(gauge_pa(p_eff[i][1]), e_ant - de);
            tau[i] = s * r * (f_ago - f_ant);
            tension[i] = r * (f_ago + f_ant);
        }
        (tau, tension)
    }

    /// Sum of all joint torques except the chain's own (muscles, friction, creep, stops,
    /// `tau_ext`), and the creep rates.
    fn applied_torques(
        &self,
        x: &Ode,
        p_eff: &MusclePressures,
        tau_ext: &[f64; NUM_DOFS],
    ) -> ([f64; NUM_DOFS], [f64; NUM_DOFS], [f64; NUM_DOFS]) {
        let (tau_m, tension) = self.muscle_torques(&x.q, p_eff);
        let mut tau = [0.0; NUM_DOFS];
        let mut creep_rate = [0.0; NUM_DOFS];
        let mut damping = [0.0; NUM_DOFS];
        let en = &self.cfg.enable;
        let lim = &self.cfg.joint_limits;
        for i in 0..NUM_DOFS {
            let d = &self.cfg.dofs[i];
            let (q, dq) = (x.q[i], x.dq[i]);
            let mut t = tau_m[i] + tau_ext[i];
            if en.friction {
                let f = &d.friction;
                let c = f.coulomb_nm + f.coulomb_per_tension * tension[i];
                let v = dq / f.smoothing_radps;
                t -= c * v / (1.0 + v * v).sqrt() + f.viscous_nms * dq;
                damping[i] += c / f.smoothing_radps + f.viscous_nms;
                let spring = d.creep.stiffness_nm_per_rad * (q - x.c[i]);
                t -= spring;
                // Anchor rate q_c' = (rate + |q'| k / tau_y) z, so z' = q' - (...) z.
                let mut relax = d.creep.rate_per_s;
                if d.creep.yield_nm > 0.0 {
                    relax += dq.abs() * d.creep.stiffness_nm_per_rad / d.creep.yield_nm;
                }
                creep_rate[i] = relax * (q - x.c[i]);
            }
            if en.end_stops {
                if q > lim.max_rad[i] {
                    damping[i] += d.stop_damping_nms;
                    t += (-d.stop_stiffness_nm_per_rad * (q - lim.max_rad[i])
                        - d.stop_damping_nms * dq)
                        .min(0.0);
                } else if q < lim.min_rad[i] {
                    damping[i] += d.stop_damping_nms;
                    t += (d.stop_stiffness_nm_per_rad * (lim.min_rad[i] - q)
                        - d.stop_damping_nms * dq)
                        .max(0.0);
                }
            }
            tau[i] = t;
        }
        (tau, creep_rate, damping)
    }

    /// State derivative. Velocity-dependent torques are treated linearly implicitly (as in
    /// MuJoCo's implicit damping): `qdd = (M + h/2 D)^-1 (tau - C qd - g)`, `D` the diagonal
    /// of their slopes `d + c / v_s (+ c_s in a stop)`, which keeps the explicit step stable
    /// when a large damping meets a small inertia (DoF0 with the arm upright, DoF3). It adds
    /// `h/2 D` of inertia (about 6e-3 kg m^2 for DoF2, 7 % of its own), zero when friction is off.
    fn deriv(
        &self,
        x: &Ode,
        p_eff: &MusclePressures,
        tau_ext: &[f64; NUM_DOFS],
    ) -> Result<Ode, SimError> {
        let (tau, creep_rate, damping) = self.applied_torques(x, p_eff, tau_ext);
        let half_h = 0.5 * self.dt_s;
        let extra = damping.map(|d| half_h * d);
        let qdd = self.fast.forward_dynamics(&x.q, &x.dq, &tau, &extra)?;
        Ok(Ode {
            q: x.dq,
            dq: qdd,
            c: creep_rate,
        })
    }

    /// `gauge_pa(p) * A` per muscle (Pa m^2 = N), the pressure factor of the force law
    /// `F = (P A) (a (1 - eps)^2 - b)`: computed once per pressure set instead of once per
    /// derivative evaluation (the same product, so the same forces bit for bit), as lanes
    /// `[agonists, antagonists]` over the DoFs. `gauge_pa(p) = max(1e5 (2e-4 p - 1.7888), 0)`
    /// with [`Lanes::max0`] (the product is never `-0`: `2e-4 p - 1.7888` is `+0` when zero).
    #[inline(always)]
    fn pressure_forces<V: Lanes>(&self, ago: V, ant: V) -> [V; 2] {
        let c = V::splat;
        let area = V::from_array(self.lanes.area);
        let gauge = |p: V| (c(0.0002) * p - c(1.7888)) * c(1e5);
        [gauge(ago).max0() * area, gauge(ant).max0() * area]
    }

    /// [`Self::deriv`] with the pressure factors `pf` of [`Self::pressure_forces`], the
    /// torques of [`Self::applied_torques`] as lane operations (one lane per DoF; the same
    /// operations in the same order, divisions by constants as products with their
    /// reciprocals) and the fast forward dynamics
    /// ([`LagrangeChain::forward_dynamics_lanes`]): the same model and equations, equal to
    /// the reference path to rounding (trajectories within ~3e-15, tested).
    #[inline(always)]
    fn deriv_fast<V: Lanes>(
        &self,
        x: &OdeLanes<V>,
        pf: &[V; 2],
        tau_ext: V,
    ) -> Result<OdeLanes<V>, SimError> {
        let en = &self.cfg.enable;
        let l = &self.lanes;
        let v = V::from_array;
        let zero = V::splat(0.0);
        let (q, dq) = (x.q, x.dq);
        // The terms of applied_torques in its order; the switches are uniform, the end
        // stops are selects.
        let mut t = zero;
        let mut tension = zero;
        if en.muscles {
            // s r (q - q_rest) / L0 as ((s r) (q - q_rest)) (1 / L0): s r is exact (s = +-1).
            let sr = v(l.sign_radius);
            let de = sr * (q - v(l.q_rest)) * v(l.inv_rest_length);
            let one_ago = V::splat(1.0) - (v(l.e_ago) + de);
            let one_ant = V::splat(1.0) - (v(l.e_ant) - de);
            let (a, b) = (v(l.law_a), v(l.law_b));
            let f_ago = (pf[0] * (a * one_ago * one_ago - b)).max0();
            let f_ant = (pf[1] * (a * one_ant * one_ant - b)).max0();
            t = sr * (f_ago - f_ant);
            tension = v(l.radius) * (f_ago + f_ant);
        }
        t = t + tau_ext;
        let mut damping = zero;
        let mut creep_rate = zero;
        if en.friction {
            let inv_s = v(l.inv_smoothing);
            let visc = v(l.viscous);
            let c = v(l.coulomb) + v(l.per_tension) * tension;
            let vel = dq * inv_s;
            t = t - (c * vel / (V::splat(1.0) + vel * vel).sqrt() + visc * dq);
            damping = damping + (c * inv_s + visc);
            let spring = v(l.creep_k) * (q - x.c);
            t = t - spring;
            let relax = v(l.creep_rate) + dq.abs() * v(l.k_over_yield);
            creep_rate = relax * (q - x.c);
        }
        if en.end_stops {
            let (q_max, q_min, stop_c) = (v(l.q_max), v(l.q_min), v(l.stop_c));
            let above = q.gt(q_max);
            let below = q.lt(q_min);
            let t_above = (v(l.neg_stop_k) * (q - q_max) - stop_c * dq).min0();
            let t_below = (v(l.stop_k) * (q_min - q) - stop_c * dq).max0();
            let t_stop = V::select(above, t_above, t_below);
            let in_stop = V::or(above, below);
            damping = damping + V::select(in_stop, stop_c, zero);
            t = V::select(in_stop, t + t_stop, t);
        }
        let extra = V::splat(0.5 * self.dt_s) * damping;
        let qdd = self.fast.forward_dynamics_lanes(
            q,
            &dq.to_array(),
            &t.to_array(),
            &extra.to_array(),
        )?;
        Ok(OdeLanes {
            q: x.dq,
            dq: V::from_array(qdd),
            c: creep_rate,
        })
    }

    /// [`Self::rk4_fast_forces`] from the pressures (the substep loop passes the forces
    /// it carries instead: [`Self::substeps_fast`]).
    #[cfg(test)]
    #[inline(always)]
    fn rk4_fast_impl<V: Lanes>(
        &self,
        x: &Ode,
        h: f64,
        p0: &MusclePressures,
        p1: &MusclePressures,
        tau_ext: &[f64; NUM_DOFS],
    ) -> Result<Ode, SimError> {
        let (a0, n0) = pressure_lanes::<V>(p0);
        let (a1, n1) = pressure_lanes::<V>(p1);
        let half = V::splat(0.5);
        let (f0, fm, f1) = (
            self.pressure_forces(a0, n0),
            self.pressure_forces(half * (a0 + a1), half * (n0 + n1)),
            self.pressure_forces(a1, n1),
        );
        let x = OdeLanes::from_ode(x);
        let out = self.rk4_fast_forces(&x, h, &f0, &fm, &f1, V::from_array(*tau_ext))?;
        Ok(out.to_ode())
    }

    /// [`Self::rk4_fast_impl`] on [`Avx4`] lanes, compiled with AVX2 enabled (no FMA).
    #[cfg(all(test, target_arch = "x86_64"))]
    #[target_feature(enable = "avx2")]
    fn rk4_fast_avx2(
        &self,
        x: &Ode,
        h: f64,
        p0: &MusclePressures,
        p1: &MusclePressures,
        tau_ext: &[f64; NUM_DOFS],
    ) -> Result<Ode, SimError> {
        self.rk4_fast_impl::<Avx4>(x, h, p0, p1, tau_ext)
    }

    /// [`Self::rk4`] on the fast path ([`Self::deriv_fast`]), with the pressure factors
    /// ([`Self::pressure_forces`]) of the start, the midpoint and the end of the step.
    #[inline(always)]
    fn rk4_fast_forces<V: Lanes>(
        &self,
        x: &OdeLanes<V>,
        h: f64,
        f0: &[V; 2],
        fm: &[V; 2],
        f1: &[V; 2],
        tau_ext: V,
    ) -> Result<OdeLanes<V>, SimError> {
        let k1 = self.deriv_fast(x, f0, tau_ext)?;
        let k2 = self.deriv_fast(&x.axpy(0.5 * h, &k1), fm, tau_ext)?;
        let k3 = self.deriv_fast(&x.axpy(0.5 * h, &k2), fm, tau_ext)?;
        let k4 = self.deriv_fast(&x.axpy(h, &k3), f1, tau_ext)?;
        Ok(x.rk4_combine(h, &k1, &k2, &k3, &k4))
    }

    /// The valve delay, pressure lag and hysteresis of substep `shift` (its per-DoF
    /// control-period offsets, see `delay_shift`): updates `state.pressure`,
    /// `state.pressure_eff` and the plays.
    #[inline(always)]
    fn pressures_substep(&self, state: &mut ArmState, shift: &[i64; NUM_DOFS]) {
        let k = state.steps_since_reset;
        for i in 0..NUM_DOFS {
            // floor((k n_sub + j - delay) / n_sub) = k + floor((j - delay) / n_sub).
            let m = k as i64 + shift[i];
            let cmd = state.cmd_ring[m.rem_euclid(RING as i64) as usize][i];
            for side in 0..2 {
                let p = cmd[side] + (state.pressure[i][side] - cmd[side]) * self.lag_decay[i];
                state.pressure[i][side] = p;
                state.pressure_eff[i][side] = if self.cfg.enable.hysteresis {
                    self.cfg.hysteresis.update(&mut state.plays[i][side], p)
                } else {
                    p
                };
            }
        }
    }

    /// The substeps of one control period on the fast path, from `x`: per substep the
    /// pressures ([`Self::pressures_substep`]) and one RK4 step ([`Self::rk4_fast_forces`]);
    /// the end pressures' factors of a substep are the next one's start factors (the
    /// same values), so each substep computes two sets instead of three. With AVX2
    /// ([`Self::substeps_fast_avx2`], chosen once per control period) on [`Avx4`] lanes,
    /// else on [`Scalar4`]: the same IEEE operations in the same order, so the same results
    /// bit for bit (tested).
    fn substeps_fast(&self, state: &mut ArmState, x: Ode) -> Result<Ode, SimError> {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above), the only requirement
            // of calling a function compiled with that target feature.
            return unsafe { self.substeps_fast_avx2(state, x) };
        }
        self.substeps_fast_impl::<Scalar4>(state, x)
    }

    /// [`Self::substeps_fast_impl`] on [`Avx4`] lanes, compiled with AVX2 enabled (no FMA).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn substeps_fast_avx2(&self, state: &mut ArmState, x: Ode) -> Result<Ode, SimError> {
        self.substeps_fast_impl::<Avx4>(state, x)
    }

    /// The work of [`Self::substeps_fast`]. The pressures, effective pressures and play
    /// states are carried as lanes through the period (read from `state` at its start,
    /// written back at its end, also when a substep fails); per substep the valve's
    /// commands, the lag and the plays as in [`Self::pressures_substep`] (the same
    /// operations: `clamp` as its two selects), then the RK4 step.
    #[inline(always)]
    fn substeps_fast_impl<V: Lanes>(&self, state: &mut ArmState, x: Ode) -> Result<Ode, SimError> {
        let n_sub = self.cfg.substeps as usize;
        let mut x = OdeLanes::<V>::from_ode(&x);
        let tau = V::from_array(state.tau_noise);
        let half = V::splat(0.5);
        let decay = V::from_array(self.lag_decay);
        let hyst = &self.cfg.hysteresis;
        let (p_ago, p_ant) = pressure_lanes::<V>(&state.pressure);
        let mut p = [p_ago, p_ant];
        let (e_ago, e_ant) = pressure_lanes::<V>(&state.pressure_eff);
        let mut pe = [e_ago, e_ant];
        let mut plays = [[V::splat(0.0); NUM_PLAYS]; 2];
        for side in 0..2 {
            for j in 0..NUM_PLAYS {
                let pj = std::array::from_fn(|i| state.plays[i][side][j]);
                plays[side][j] = V::from_array(pj);
            }
        }
        let mut f0 = self.pressure_forces(pe[0], pe[1]);
        let k = state.steps_since_reset as i64;
        let mut result = Ok(());
        for shift in self.delay_shift.iter().take(n_sub) {
            let mut pe1 = pe;
            for side in 0..2 {
                // floor((k n_sub + j - delay) / n_sub) = k + floor((j - delay) / n_sub).
                let cmd = V::from_array(std::array::from_fn(|i| {
                    state.cmd_ring[(k + shift[i]).rem_euclid(RING as i64) as usize][i][side]
                }));
                let pn = cmd + (p[side] - cmd) * decay;
                p[side] = pn;
                pe1[side] = if self.cfg.enable.hysteresis {
                    let mut out = pn;
                    for j in 0..NUM_PLAYS {
                        let r = V::splat(hyst.half_widths[j]);
                        let (lo, hi) = (pn - r, pn + r);
                        let sj = plays[side][j];
                        let sj = V::select(sj.lt(lo), lo, sj);
                        let sj = V::select(sj.gt(hi), hi, sj);
                        plays[side][j] = sj;
                        out = out + V::splat(hyst.weights[j]) * (sj - pn);
                    }
                    out
                } else {
                    pn
                };
            }
            // The midpoint 0.5 (p0 + p1) of the linear ramp.
            let fm = self.pressure_forces(half * (pe[0] + pe1[0]), half * (pe[1] + pe1[1]));
            let f1 = self.pressure_forces(pe1[0], pe1[1]);
            pe = pe1;
            match self.rk4_fast_forces(&x, self.dt_s, &f0, &fm, &f1, tau) {
                Ok(next) => x = next,
                Err(e) => {
                    result = Err(e);
                    break;
                }
            }
            f0 = f1;
        }
        // Plain loops (a closure passed to `map` is a function of its own, compiled
        // without AVX: the lane stores would become calls).
        let mut lanes = [[[0.0; NUM_DOFS]; 2]; 2];
        let mut play_lanes = [[[0.0; NUM_DOFS]; NUM_PLAYS]; 2];
        for side in 0..2 {
            lanes[0][side] = p[side].to_array();
            lanes[1][side] = pe[side].to_array();
            for j in 0..NUM_PLAYS {
                play_lanes[side][j] = plays[side][j].to_array();
            }
        }
        let [p, pe] = lanes;
        let plays = play_lanes;
        for i in 0..NUM_DOFS {
            for side in 0..2 {
                state.pressure[i][side] = p[side][i];
                state.pressure_eff[i][side] = pe[side][i];
                for j in 0..NUM_PLAYS {
                    state.plays[i][side][j] = plays[side][j][i];
                }
            }
        }
        result.map(|()| x.to_ode())
    }

    /// One RK4 step of length `h` with the effective pressures going linearly from `p0` to `p1`.
    fn rk4(
        &self,
        x: &Ode,
        h: f64,
        p0: &MusclePressures,
        p1: &MusclePressures,
        tau_ext: &[f64; NUM_DOFS],
    ) -> Result<Ode, SimError> {
        let pm = midpoint(p0, p1);
        let k1 = self.deriv(x, p0, tau_ext)?;
        let k2 = self.deriv(&x.axpy(0.5 * h, &k1), &pm, tau_ext)?;
        let k3 = self.deriv(&x.axpy(0.5 * h, &k2), &pm, tau_ext)?;
        let k4 = self.deriv(&x.axpy(h, &k3), p1, tau_ext)?;
        Ok(x.rk4_combine(h, &k1, &k2, &k3, &k4))
    }

    /// Advances `state` by one control period under the command `u` (pressure units) and
    /// returns the measurement at the end of the period.
    ///
    /// Errors: [`PlantError::NonFiniteCommand`] (state unchanged, counted as refused);
    /// [`PlantError::InvalidState`] if the integration produced a non-finite state.
    pub fn step(
        &self,
        state: &mut ArmState,
        u: &[f64; NUM_DOFS],
    ) -> Result<Observation, PlantError> {
        if let Err(e) = check_finite(u) {
            state.stats.refused += 1;
            return Err(e);
        }
        let (u_c, clipped) = self.cfg.pressures.clip(u);
        for i in 0..NUM_DOFS {
            if clipped[i] {
                state.stats.clipped[i] += 1;
            }
        }
        state.last_u = u_c;
        let muscles = self.cfg.pressures.muscle_pressures(&u_c);
        self.advance(state, &muscles)
    }

    /// Advances `state` by one control period with each muscle's desired pressure given
    /// directly, `p[dof] = [p_ago, p_ant]` (pressure units), as the lab's RL environment
    /// commands the robot (eight independent pressures). Each pressure is clipped into its
    /// muscle's `[min, max]` of the configuration's [`lbic_arm::PressureLimits`] (a DoF
    /// with a clipped muscle is counted in `clipped`); `last_u` records `p_ago - anchor_ago`.
    ///
    /// Errors: [`PlantError::NonFiniteCommand`] naming the DoF (state unchanged, counted as
    /// refused); [`PlantError::InvalidState`] as [`ArmModel::step`].
    pub fn step_muscles(
        &self,
        state: &mut ArmState,
        p: &MusclePressures,
    ) -> Result<Observation, PlantError> {
        for (dof, pair) in p.iter().enumerate() {
            if let Some(&value) = pair.iter().find(|v| !v.is_finite()) {
                state.stats.refused += 1;
                return Err(PlantError::NonFiniteCommand { dof, value });
            }
        }
        let lim = &self.cfg.pressures;
        let mut muscles = *p;
        for i in 0..NUM_DOFS {
            let ago = p[i][0].clamp(lim.ago_min[i], lim.ago_max[i]);
            let ant = p[i][1].clamp(lim.ant_min[i], lim.ant_max[i]);
            if ago != p[i][0] || ant != p[i][1] {
                state.stats.clipped[i] += 1;
            }
            muscles[i] = [ago, ant];
            state.last_u[i] = ago - lim.anchor_ago[i];
        }
        self.advance(state, &muscles)
    }

    /// One control period with the (already clipped) desired muscle pressures `muscles`.
    fn advance(
        &self,
        state: &mut ArmState,
        muscles: &MusclePressures,
    ) -> Result<Observation, PlantError> {
        let k = state.steps_since_reset;
        state.cmd_ring[(k % RING as u64) as usize] = *muscles;
        if self.cfg.enable.noise {
            for i in 0..NUM_DOFS {
                let n = state.rng_process.normal();
                state.tau_noise[i] = self.cfg.dofs[i].process_noise_nm * n;
            }
        } else {
            state.tau_noise = [0.0; NUM_DOFS];
        }
        let n_sub = self.cfg.substeps as usize;
        let mut x = Ode {
            q: state.q_rad,
            dq: state.dq_radps,
            c: state.creep_q_rad,
        };
        let invalid = |e: SimError| PlantError::InvalidState(e.to_string());
        if self.reference_path {
            for shift in self.delay_shift.iter().take(n_sub) {
                let p_eff0 = state.pressure_eff;
                self.pressures_substep(state, shift);
                x = self
                    .rk4(
                        &x,
                        self.dt_s,
                        &p_eff0,
                        &state.pressure_eff,
                        &state.tau_noise,
                    )
                    .map_err(invalid)?;
            }
        } else {
            x = self.substeps_fast(state, x).map_err(invalid)?;
        }
        let finite =
            x.q.iter()
                .chain(x.dq.iter())
                .chain(x.c.iter())
                .all(|v| v.is_finite());
        if !finite {
            return Err(PlantError::InvalidState(
                SimError::NonFiniteState {
                    step: state.stats.steps,
                }
                .to_string(),
            ));
        }
        state.q_rad = x.q;
        state.dq_radps = x.dq;
        state.creep_q_rad = x.c;
        state.steps_since_reset += 1;
        state.stats.steps += 1;
        state.t_ns += CONTROL_PERIOD_NS;
        Ok(self.measure(state))
    }

    /// The sensor reading of `state` (draws sensor noise from the state's stream).
    pub fn measure(&self, state: &mut ArmState) -> Observation {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above), the only requirement
            // of calling a function compiled with that target feature.
            return unsafe { self.measure_avx2(state) };
        }
        self.measure_impl(state)
    }

    /// [`Self::measure_impl`] compiled with AVX2 (no FMA): the encoder's and the pressures'
    /// `round` becomes inline instructions (the truncation of `x + copysign(0.5 - 2^-54, x)`
    /// by `roundsd`, exact) instead of a libm call; every value is the same (rounding to an
    /// integer is exact, the rest is the same IEEE operations and libm calls).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn measure_avx2(&self, state: &mut ArmState) -> Observation {
        self.measure_impl(state)
    }

    /// The work of [`Self::measure`].
    #[inline(always)]
    fn measure_impl(&self, state: &mut ArmState) -> Observation {
        let mut q = state.q_rad;
        let mut dq = state.dq_radps;
        let mut p = state.pressure;
        if self.cfg.enable.noise {
            let rng = &mut state.rng_sensor;
            for i in 0..NUM_DOFS {
                let d = &self.cfg.dofs[i];
                let nq = rng.normal();
                let v = q[i] + d.angle_noise_rad * nq;
                let res = d.encoder_resolution_rad;
                q[i] = if res > 0.0 {
                    (v / res).round() * res
                } else {
                    v
                };
                let nd = rng.normal();
                dq[i] += self.cfg.rate_noise_radps * nd;
                for side in 0..2 {
                    let np = rng.normal();
                    p[i][side] = (p[i][side] + self.cfg.pressure_noise * np).round();
                }
            }
        }
        Observation {
            t_ns: state.t_ns,
            q_rad: q,
            dq_radps: Some(dq),
            pressures: Some(p),
        }
    }

    /// Counters of `state`.
    pub fn stats(&self, state: &ArmState) -> PlantStats {
        state.stats
    }
}

/// The pressures halfway between `p0` and `p1` (the RK4 midpoint of a linear ramp).
#[inline(always)]
fn midpoint(p0: &MusclePressures, p1: &MusclePressures) -> MusclePressures {
    std::array::from_fn(|i| [0.5 * (p0[i][0] + p1[i][0]), 0.5 * (p0[i][1] + p1[i][1])])
}

/// Solves `s r (F(p_ago, e + delta) - F(p_ant, e - delta)) = need` for the rest offset
/// `delta` by bisection over the admissible contractions `[-0.05, eps_max - 0.01]`.
fn solve_rest_offset(
    law: &McKibben,
    e: f64,
    r: f64,
    s: f64,
    pa: [f64; 2],
    need: f64,
) -> Result<f64, String> {
    let eps_hi = law.max_contraction() - 0.01;
    let eps_lo = -0.05;
    let mut lo = (eps_lo - e).max(e - eps_hi);
    let mut hi = (eps_hi - e).min(e - eps_lo);
    if lo >= hi {
        return Err(format!("no admissible contraction around the mean {e}"));
    }
    let f = |d: f64| s * r * (law.force(pa[0], e + d) - law.force(pa[1], e - d)) - need;
    let (flo, fhi) = (f(lo), f(hi));
    if flo.signum() == fhi.signum() {
        return Err(format!(
            "torque range {:.3}..{:.3} N m over the admissible contractions does not contain it",
            flo + need,
            fhi + need
        ));
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if f(mid).signum() == flo.signum() {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-15 {
            break;
        }
    }
    Ok(0.5 * (lo + hi))
}

/// The PAM arm simulator behind the [`Plant`] seam: an [`ArmModel`] with its [`ArmState`].
#[derive(Debug, Clone)]
pub struct ArmSim {
    model: ArmModel,
    state: ArmState,
}

impl ArmSim {
    /// Builds the simulator from `cfg` (validated), at rest.
    pub fn new(cfg: ArmSimConfig) -> Result<Self, SimError> {
        let model = ArmModel::new(cfg)?;
        let state = model.rest_state();
        Ok(Self { model, state })
    }

    /// The simulator with the calibrated default configuration and the given seed.
    pub fn with_seed(seed: u64) -> Result<Self, SimError> {
        Self::new(ArmSimConfig {
            seed,
            ..ArmSimConfig::default()
        })
    }

    /// The model (parameters and derived constants).
    pub fn model(&self) -> &ArmModel {
        &self.model
    }

    /// The current state.
    pub fn state(&self) -> &ArmState {
        &self.state
    }

    /// One control period with each muscle's desired pressure given directly
    /// ([`ArmModel::step_muscles`]): `p[dof] = [p_ago, p_ant]`, pressure units.
    pub fn step_muscles(&mut self, p: &MusclePressures) -> Result<Observation, PlantError> {
        self.model.step_muscles(&mut self.state, p)
    }

    /// Sets the joint angles and rates (tests, initial conditions), keeping pressures.
    pub fn set_joint_state(&mut self, q_rad: [f64; NUM_DOFS], dq_radps: [f64; NUM_DOFS]) {
        self.state.q_rad = q_rad;
        self.state.dq_radps = dq_radps;
        self.state.creep_q_rad = q_rad;
    }

    /// Mechanical energy of the chain in the current state, J.
    pub fn energy_j(&self) -> f64 {
        self.model
            .chain
            .energy(&self.state.q_rad, &self.state.dq_radps)
    }
}

impl Plant for ArmSim {
    fn reset(&mut self) -> Result<Observation, PlantError> {
        self.model.reset(&mut self.state);
        Ok(self.model.measure(&mut self.state))
    }

    fn step(&mut self, u: &[f64; NUM_DOFS]) -> Result<Observation, PlantError> {
        self.model.step(&mut self.state, u)
    }

    fn rest_q_rad(&self) -> [f64; NUM_DOFS] {
        self.model.cfg.rest_q_rad
    }

    fn stats(&self) -> PlantStats {
        self.state.stats
    }

    fn name(&self) -> String {
        "pam-arm-sim".into()
    }
}

/// A fixed benchmark workload: `seconds` of simulated time (rounded to control steps) of the
/// default arm driven by a deterministic sum of sines on DoF0-3 (about 2000 units).
/// Returns a checksum of the final angles so the work cannot be optimised away. Time it
/// from the caller; `sim_realtime_factor = seconds / wall seconds`.
pub fn bench_workload(cfg: &ArmSimConfig, seconds: f64) -> Result<f64, SimError> {
    workload(&ArmModel::new(cfg.clone())?, seconds)
}

/// [`bench_workload`] integrated with the reference path (the derivative as it was before
/// the fast path of issue 16; same trajectory to ~1e-15), to time the two in one process.
pub fn bench_workload_reference(cfg: &ArmSimConfig, seconds: f64) -> Result<f64, SimError> {
    let mut model = ArmModel::new(cfg.clone())?;
    model.reference_path = true;
    workload(&model, seconds)
}

fn workload(model: &ArmModel, seconds: f64) -> Result<f64, SimError> {
    let mut st = model.rest_state();
    let steps = (seconds / lbic_core::CONTROL_DT_S).round().max(0.0) as u64;
    let mut sum = 0.0;
    for k in 0..steps {
        let t = k as f64 * lbic_core::CONTROL_DT_S;
        let u: [f64; NUM_DOFS] = std::array::from_fn(|i| {
            let f = 0.3 + 0.7 * i as f64;
            1500.0 * (std::f64::consts::TAU * f * t).sin()
                + 500.0 * (std::f64::consts::TAU * 2.3 * f * t).sin()
        });
        let obs = model
            .step(&mut st, &u)
            .map_err(|_| SimError::NonFiniteState { step: k })?;
        sum += obs.q_rad.iter().sum::<f64>();
    }
    Ok(sum)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presliding_element_saturates_at_its_yield_torque() {
        // At a constant rate v the element's torque k z obeys z' = v - (rate + |v| k / tau_y) z,
        // so it settles at k v / (rate + |v| k / tau_y) (-> tau_y for a slow relaxation), and
        // a small stroke dz sees the full stiffness k. Checked through applied_torques.
        let mut cfg = ArmSimConfig::default();
        cfg.enable.muscles = false;
        cfg.enable.end_stops = false;
        cfg.dofs[0].friction.coulomb_nm = 0.0;
        cfg.dofs[0].friction.coulomb_per_tension = 0.0;
        cfg.dofs[0].friction.viscous_nms = 0.0;
        cfg.dofs[0].creep.stiffness_nm_per_rad = 40.0;
        cfg.dofs[0].creep.rate_per_s = 0.01;
        cfg.dofs[0].creep.yield_nm = 4.0;
        let model = ArmModel::new(cfg).unwrap();
        let v = 3.0;
        let mut x = Ode {
            q: lbic_arm::REST_Q_RAD,
            dq: [v, 0.0, 0.0, 0.0],
            c: lbic_arm::REST_Q_RAD,
        };
        let p = [[15000.0; 2]; NUM_DOFS];
        let h = 1e-4;
        let (mut tau_small, mut t) = (0.0f64, 0.0f64);
        while t < 1.0 {
            let (tau, c_rate, _) = model.applied_torques(&x, &p, &[0.0; NUM_DOFS]);
            if t < 0.5 * h {
                assert_eq!(tau[0], 0.0);
            }
            if (t - 1e-3).abs() < 0.5 * h {
                tau_small = tau[0];
            }
            x.q[0] += h * v;
            x.c[0] += h * c_rate[0];
            t += h;
        }
        let (tau, _, _) = model.applied_torques(&x, &p, &[0.0; NUM_DOFS]);
        let k_over_y = 40.0 / 4.0;
        let expect = 40.0 * v / (0.01 + v * k_over_y);
        assert!((-tau[0] - expect).abs() < 1e-3, "{} vs {expect}", -tau[0]);
        assert!(expect < 4.0 && expect > 3.99);
        // After 1 ms (a 3 mrad stroke) the torque is still close to k dz.
        assert!(
            (-tau_small - 40.0 * v * 1e-3).abs() < 0.03 * 40.0 * v * 1e-3,
            "{tau_small}"
        );
    }

    #[test]
    fn muscle_pressures_step_like_the_difference_command_and_are_clipped_per_muscle() {
        // anchor +- u given as eight pressures is the same step as the difference u.
        let lim = lbic_arm::PressureLimits::default();
        let u = [800.0, -1200.0, 500.0, -300.0];
        let p: MusclePressures =
            std::array::from_fn(|i| [lim.anchor_ago[i] + u[i], lim.anchor_ant[i] - u[i]]);
        let mut a = ArmSim::with_seed(4).unwrap();
        let mut b = ArmSim::with_seed(4).unwrap();
        a.reset().unwrap();
        b.reset().unwrap();
        for _ in 0..30 {
            let oa = a.step(&u).unwrap();
            let ob = b.step_muscles(&p).unwrap();
            assert_eq!(oa, ob);
        }
        // Out-of-range muscles are clipped to their own limits and counted.
        let mut c = ArmSim::with_seed(4).unwrap();
        let mut d = ArmSim::with_seed(4).unwrap();
        c.reset().unwrap();
        d.reset().unwrap();
        let mut wild = p;
        wild[1] = [40000.0, 0.0];
        let mut inside = p;
        inside[1] = [lim.ago_max[1], lim.ant_min[1]];
        assert_eq!(
            c.step_muscles(&wild).unwrap(),
            d.step_muscles(&inside).unwrap()
        );
        assert_eq!(c.stats().clipped, [0, 1, 0, 0]);
        // NaN is refused naming the DoF; nothing changes.
        let before = c.state().q_rad;
        let mut bad = p;
        bad[2][1] = f64::NAN;
        let e = c.step_muscles(&bad).unwrap_err();
        assert!(e.to_string().contains("DoF2"), "{e}");
        assert_eq!(c.state().q_rad, before);
        assert_eq!(c.stats().refused, 1);
    }

    /// The fast derivative path against the reference path (the code before issue 16's
    /// rewrite, kept): the same trajectory to rounding over a long, wild run (sum of sines
    /// of +-2000 units on every DoF, with noise, a phase beyond the joint ranges into the
    /// end stops, and direct muscle commands).
    #[test]
    fn fast_path_trajectory_equals_the_reference_path() {
        for cfg_case in 0..3 {
            let mut cfg = ArmSimConfig {
                seed: 9,
                ..ArmSimConfig::default()
            };
            if cfg_case == 1 {
                cfg.enable.hysteresis = false;
                cfg.enable.noise = false;
            }
            if cfg_case == 2 {
                // (Without friction the swinging chain is chaotic: any rounding difference
                // grows without bound, so that case cannot be compared this way.)
                cfg.enable.end_stops = false;
                cfg.enable.gravity = false;
            }
            let fast = ArmModel::new(cfg.clone()).unwrap();
            let mut reference = ArmModel::new(cfg).unwrap();
            reference.reference_path = true;
            let (mut a, mut b) = (fast.rest_state(), reference.rest_state());
            let mut worst = 0.0f64;
            for k in 0..3000u32 {
                let t = f64::from(k) * lbic_core::CONTROL_DT_S;
                // From 12 s on, large commands push DoF0/3 into their end stops.
                let amp = if k > 1200 { 4500.0 } else { 2000.0 };
                let u: [f64; NUM_DOFS] = std::array::from_fn(|i| {
                    let f = 0.4 + 0.6 * i as f64;
                    amp * (std::f64::consts::TAU * f * t).sin()
                        + 600.0 * (std::f64::consts::TAU * 3.1 * f * t).sin()
                });
                if k % 500 == 250 {
                    let p = [[16000.0, 14000.0]; NUM_DOFS];
                    fast.step_muscles(&mut a, &p).unwrap();
                    reference.step_muscles(&mut b, &p).unwrap();
                } else {
                    fast.step(&mut a, &u).unwrap();
                    reference.step(&mut b, &u).unwrap();
                }
                for i in 0..NUM_DOFS {
                    let pairs = [
                        (a.q_rad[i], b.q_rad[i], 1.0),
                        (a.dq_radps[i], b.dq_radps[i], 10.0),
                        (a.creep_q_rad[i], b.creep_q_rad[i], 1.0),
                    ];
                    for (x, y, scale) in pairs {
                        worst = worst.max((x - y).abs() / scale);
                    }
                }
                assert_eq!(a.pressure_eff, b.pressure_eff);
            }
            eprintln!("case {cfg_case}: fast vs reference path, max difference {worst:e}");
            assert!(worst < 1e-12, "case {cfg_case}: max difference {worst:e}");
        }
    }

    #[test]
    fn simd_builds_of_the_fast_step_are_bitwise_equal() {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            let model = ArmModel::new(ArmSimConfig::default()).unwrap();
            let x = Ode {
                q: [0.3, 0.9, 0.2, -0.4],
                dq: [2.0, -1.5, 3.0, 0.5],
                c: [0.29, 0.91, 0.2, -0.41],
            };
            let p0 = [
                [17000.0, 14000.0],
                [15000.0, 16000.0],
                [12000.0, 18000.0],
                [16000.0, 15500.0],
            ];
            let p1 = [
                [17100.0, 13900.0],
                [15050.0, 15900.0],
                [12100.0, 17900.0],
                [16050.0, 15450.0],
            ];
            let tau = [0.01, -0.02, 0.0, 0.003];
            let mut a = x;
            let mut b = x;
            for _ in 0..200 {
                a = model
                    .rk4_fast_impl::<Scalar4>(&a, 1e-3, &p0, &p1, &tau)
                    .unwrap();
                // SAFETY: AVX2 is present (checked above).
                b = unsafe { model.rk4_fast_avx2(&b, 1e-3, &p0, &p1, &tau) }.unwrap();
                for i in 0..NUM_DOFS {
                    assert_eq!(a.q[i].to_bits(), b.q[i].to_bits());
                    assert_eq!(a.dq[i].to_bits(), b.dq[i].to_bits());
                    assert_eq!(a.c[i].to_bits(), b.c[i].to_bits());
                }
            }
        }
    }

    #[test]
    fn simd_builds_of_the_substep_loop_are_bitwise_equal() {
        // Whole control periods (valve delays, lag, hysteresis, ten RK4 substeps with the
        // carried pressure factors) from a swinging state under changing commands: the
        // AVX2 and baseline builds agree bit for bit in the state and the pressures.
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            let model = ArmModel::new(ArmSimConfig::default()).unwrap();
            let mut st = model.rest_state();
            for k in 0..300u32 {
                let t = f64::from(k) * lbic_core::CONTROL_DT_S;
                let u: [f64; NUM_DOFS] = std::array::from_fn(|i| {
                    3000.0 * (std::f64::consts::TAU * (0.5 + 0.8 * i as f64) * t).sin()
                });
                let (mut a, mut b) = (st.clone(), st.clone());
                let x = Ode {
                    q: st.q_rad,
                    dq: st.dq_radps,
                    c: st.creep_q_rad,
                };
                let xa = model.substeps_fast_impl::<Scalar4>(&mut a, x).unwrap();
                // SAFETY: AVX2 is present (checked above).
                let xb = unsafe { model.substeps_fast_avx2(&mut b, x) }.unwrap();
                let bits = |o: &Ode| [o.q, o.dq, o.c].map(|v| v.map(f64::to_bits));
                assert_eq!(bits(&xa), bits(&xb), "step {k}");
                assert_eq!(a.pressure_eff, b.pressure_eff);
                assert_eq!(a.plays, b.plays);
                model.step(&mut st, &u).unwrap();
            }
        }
    }

    #[test]
    fn rest_is_an_equilibrium() {
        let mut cfg = ArmSimConfig::default();
        cfg.enable.noise = false;
        let mut sim = ArmSim::new(cfg).unwrap();
        sim.reset().unwrap();
        for _ in 0..200 {
            sim.step(&[0.0; 4]).unwrap();
        }
        let q = sim.state().q_rad;
        for i in 0..4 {
            assert!(
                (q[i] - lbic_arm::REST_Q_RAD[i]).abs() < 1e-9,
                "DoF{i} drifted to {}",
                q[i]
            );
        }
    }
}
