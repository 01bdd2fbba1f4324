//! The ball with spin: flight with drag and Magnus, the physical table bounce of
//! Nakashima et al. (ACC 2010), the spin estimated from the curvature of the arc
//! before the bounce, and the roll-out through the bounce to the apex.
//! Equations and sources: `docs/ball-spin.md`.
//!
//! Flight (world frame, SI): `dp/dt = v`, `dv/dt = -kd |v| v + km (w x v) - g e_z`,
//! `w` constant during a flight (the decay is a few % per second, below what one
//! arc shows); optionally with a lift saturating in the spin parameter
//! `S = r |w| / |v|`, `km / (1 + S / S0)` ([`SpinModel::km_at`]). The bounce optionally
//! grips (tangential restitution, [`bounce_gripping`]) on a tilted table ([`bounce_on`]).
//!
//! Bounce (table normal `e_z`, ball a thin shell `I = 2/3 m r^2`, point contact with
//! Coulomb friction `mu`, restitution `e`): with the slip of the contact point
//! `v_s = (v_x - r w_y, v_y + r w_x)` and `alpha = mu (1 + e) |v_z| / |v_s|`,
//! sliding while `alpha < 2/5`, else rolling (`alpha = 2/5`):
//! `v_x+ = v_x - alpha v_sx`, `v_y+ = v_y - alpha v_sy`, `v_z+ = -e v_z`,
//! `w_x+ = w_x - 3 alpha / (2 r) v_sy`, `w_y+ = w_y + 3 alpha / (2 r) v_sx`, `w_z+ = w_z`.
//!
//! Spin estimate ([`fit_spin_arc`]): least squares over the samples of one flight of
//! `(p, v, a)` at the last sample, `a = km w` (1/s), by Gauss-Newton; the flight fixes
//! only `km w` and only its part across `v`, so the spin is `w = a / km` and the part
//! along `v` is held near zero by a small ridge. An optional prior
//! (`SpinFitOptions::prior_weight`, `prior_a`) pulls `a` toward a setting's typical
//! value (the MAP estimate with a Gaussian prior on `a`).

use nalgebra::{SMatrix, SVector, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::ParamError;
use crate::flight::locate_root;

/// Slip ratio at which the contact stops sliding and rolls (thin shell: `2/5`).
pub const ROLLING_ALPHA: f64 = 0.4;

/// Parameters of the spinning-ball model. `Default`: restitution 0.9, friction 0.25
/// (Nakashima et al.), `kd` 0.1062 1/m and `km` 0.0057 (the authors' filter, FACTS).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SpinModel {
    /// Normal restitution `e` at the table.
    pub restitution: f64,
    /// Change of the restitution per m/s of normal impact speed, `e(|v_z|) = e + e_slope (|v_z| - 3)`.
    pub restitution_slope_per_mps: f64,
    /// Coulomb friction `mu` of the ball on the table.
    pub friction: f64,
    /// Quadratic drag `kd`, 1/m.
    pub kd_per_m: f64,
    /// Magnus coefficient `km` (acceleration `km (w x v)`); with `magnus_s0 > 0` its
    /// small-spin limit ([`SpinModel::km_at`]).
    pub km: f64,
    /// Saturation of the Magnus force, spin parameter `S0` (dimensionless; 0, the
    /// default: none, the linear `km (w x v)`). With `S0 > 0` the Magnus coefficient
    /// falls with the spin parameter `S = r |w| / |v|` as `km / (1 + S / S0)`, i.e. the
    /// lift coefficient `C_L = c S / (1 + S / S0)` grows linearly at small spin and
    /// saturates at `c S0` (module docs; docs/ball-spin.md).
    #[serde(default)]
    pub magnus_s0: f64,
    /// Tangential restitution `e_t` of the grip at the contact (0, the default: the
    /// ball leaves rolling when friction stops the slip; Garwin 1969, Cross 2002: a
    /// real ball grips and the slip reverses to `-e_t v_s`). [`bounce_gripping`].
    #[serde(default)]
    pub tangential_restitution: f64,
    /// The table's normal in the frame of the data, its `x` and `y` components over `z`
    /// (`n ~ (n_x, n_y, 1)`; default 0, 0: level). A tilt of a degree moves the lateral
    /// velocity after the bounce by about `(1 + e) |v_z| n_y`.
    #[serde(default)]
    pub table_normal_xy: [f64; 2],
    /// Gravity, m/s^2.
    pub g_mps2: f64,
    /// Ball radius, m.
    pub radius_m: f64,
}

impl Default for SpinModel {
    fn default() -> Self {
        Self {
            restitution: 0.9,
            restitution_slope_per_mps: 0.0,
            friction: 0.25,
            kd_per_m: 0.1062,
            km: 0.0057,
            magnus_s0: 0.0,
            tangential_restitution: 0.0,
            table_normal_xy: [0.0, 0.0],
            g_mps2: 9.802,
            radius_m: 0.02,
        }
    }
}

impl SpinModel {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ParamError> {
        ParamError::check(
            self.restitution.is_finite() && (0.0..=1.0).contains(&self.restitution),
            "spin.restitution",
            self.restitution,
            "in [0, 1]",
        )?;
        ParamError::check(
            self.restitution_slope_per_mps.is_finite()
                && self.restitution_slope_per_mps.abs() < 0.5,
            "spin.restitution_slope_per_mps",
            self.restitution_slope_per_mps,
            "|.| < 0.5",
        )?;
        ParamError::check(
            self.friction.is_finite() && (0.0..=2.0).contains(&self.friction),
            "spin.friction",
            self.friction,
            "in [0, 2]",
        )?;
        ParamError::check(
            self.kd_per_m.is_finite() && (0.0..1.0).contains(&self.kd_per_m),
            "spin.kd_per_m",
            self.kd_per_m,
            "in [0, 1)",
        )?;
        ParamError::check(
            self.km.is_finite() && self.km > 0.0 && self.km < 0.1,
            "spin.km",
            self.km,
            "in (0, 0.1)",
        )?;
        ParamError::check(
            self.tangential_restitution.is_finite()
                && (0.0..=1.0).contains(&self.tangential_restitution),
            "spin.tangential_restitution",
            self.tangential_restitution,
            "in [0, 1]",
        )?;
        ParamError::check(
            self.table_normal_xy
                .iter()
                .all(|x| x.is_finite() && x.abs() < 0.2),
            "spin.table_normal_xy",
            self.table_normal_xy[0]
                .abs()
                .max(self.table_normal_xy[1].abs()),
            "|n_x|, |n_y| < 0.2 (about 11 degrees)",
        )?;
        ParamError::check(
            self.magnus_s0.is_finite() && (0.0..=100.0).contains(&self.magnus_s0),
            "spin.magnus_s0",
            self.magnus_s0,
            "in [0, 100] (0: linear Magnus)",
        )?;
        ParamError::check(
            self.g_mps2.is_finite() && self.g_mps2 > 0.0 && self.g_mps2 < 20.0,
            "spin.g_mps2",
            self.g_mps2,
            "in (0, 20)",
        )?;
        ParamError::check(
            self.radius_m.is_finite() && self.radius_m > 0.0 && self.radius_m < 0.1,
            "spin.radius_m",
            self.radius_m,
            "in (0, 0.1)",
        )
    }

    /// The Magnus coefficient at spin `w_norm` (rad/s) and speed `v_norm` (m/s):
    /// `km / (1 + S / S0)` with `S = r w_norm / v_norm` (`km` when `magnus_s0` is 0).
    pub fn km_at(&self, w_norm: f64, v_norm: f64) -> f64 {
        if self.magnus_s0 <= 0.0 || v_norm <= 1e-9 {
            return self.km;
        }
        self.km / (1.0 + self.radius_m * w_norm / (v_norm * self.magnus_s0))
    }

    /// The spin `w` (rad/s) whose Magnus acceleration at velocity `v` is `a x v`, i.e. the
    /// inverse of `a = km_at(|w|, |v|) w` (`a / km` when `magnus_s0` is 0). With
    /// saturation, `|a| = km |w| / (1 + r |w| / (|v| S0))` gives
    /// `|w| = |a| / (km - |a| r / (|v| S0))`; the curvature can at most reach the
    /// saturated `km |v| S0 / r`, and beyond 90 % of it the spin is taken at that 90 %
    /// (`|w| <= 9 |v| S0 / r`), so that noise near saturation cannot make it infinite.
    pub fn spin_from_a(&self, a: &Vector3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
        let vn = v.norm();
        if self.magnus_s0 <= 0.0 || vn <= 1e-9 {
            return a / self.km;
        }
        let an = a.norm();
        if an <= 0.0 {
            return Vector3::zeros();
        }
        let r = self.radius_m;
        let den = (self.km - an * r / (vn * self.magnus_s0)).max(0.1 * self.km);
        a * (1.0 / den)
    }

    /// Restitution at normal impact speed `vz_abs` (m/s), clamped to [0.3, 1].
    pub fn restitution_at(&self, vz_abs: f64) -> f64 {
        (self.restitution + self.restitution_slope_per_mps * (vz_abs - 3.0)).clamp(0.3, 1.0)
    }
}

/// Which regime the contact ended in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ContactRegime {
    /// The contact point slid throughout (`alpha < 2/5`).
    Sliding,
    /// The contact point stopped slipping: the ball leaves rolling.
    Rolling,
}

/// The physical bounce on a horizontal table (module docs): velocity `v` (m/s) and
/// spin `w` (rad/s) just before the contact, restitution `e`, friction `mu`, radius
/// `r` (m). Returns `(v+, w+, regime)`.
pub fn bounce(
    v: &Vector3<f64>,
    w: &Vector3<f64>,
    e: f64,
    mu: f64,
    r: f64,
) -> (Vector3<f64>, Vector3<f64>, ContactRegime) {
    bounce_gripping(v, w, e, mu, r, 0.0)
}

/// [`bounce`] with a tangential restitution `e_t` in [0, 1] (Garwin 1969; Cross,
/// Am. J. Phys. 70, 2002): where friction suffices, the ball grips and the slip of the
/// contact point reverses to `-e_t v_s`, i.e. `alpha = min(mu (1 + e) |v_z| / |v_s|,
/// 2/5 (1 + e_t))` (Coulomb still bounds the tangential impulse); `e_t = 0` is
/// [`bounce`] (rolling), bit for bit. Same updates of `v` and `w` with that `alpha`.
pub fn bounce_gripping(
    v: &Vector3<f64>,
    w: &Vector3<f64>,
    e: f64,
    mu: f64,
    r: f64,
    e_t: f64,
) -> (Vector3<f64>, Vector3<f64>, ContactRegime) {
    let vs = (v.x - r * w.y, v.y + r * w.x);
    let slip = (vs.0 * vs.0 + vs.1 * vs.1).sqrt();
    let grip_alpha = if e_t > 0.0 {
        ROLLING_ALPHA * (1.0 + e_t.min(1.0))
    } else {
        ROLLING_ALPHA
    };
    let (alpha, regime) = if slip > 1e-12 {
        let a = mu * (1.0 + e) * v.z.abs() / slip;
        if a < grip_alpha {
            (a, ContactRegime::Sliding)
        } else {
            (grip_alpha, ContactRegime::Rolling)
        }
    } else {
        (0.0, ContactRegime::Rolling)
    };
    let k = 1.5 * alpha / r;
    (
        Vector3::new(v.x - alpha * vs.0, v.y - alpha * vs.1, -e * v.z),
        Vector3::new(w.x - k * vs.1, w.y + k * vs.0, w.z),
        regime,
    )
}

/// The table's frame `[e1, e2, n]` (rows: tangent along x, tangent along y, normal)
/// when `model.table_normal_xy` is not zero.
fn table_frame(model: &SpinModel) -> Option<[Vector3<f64>; 3]> {
    let [nx, ny] = model.table_normal_xy;
    if nx == 0.0 && ny == 0.0 {
        return None;
    }
    let n = Vector3::new(nx, ny, 1.0).normalize();
    let e1 = (Vector3::x() - n * n.x).normalize();
    let e2 = n.cross(&e1);
    Some([e1, e2, n])
}

/// The bounce of `model` ([`bounce_gripping`] with its friction, tangential
/// restitution and radius) on its table, tilted by `table_normal_xy`: `v` and `w` in
/// the table's frame, bounced, back; restitution `e`.
pub fn bounce_on(
    model: &SpinModel,
    v: &Vector3<f64>,
    w: &Vector3<f64>,
    e: f64,
) -> (Vector3<f64>, Vector3<f64>, ContactRegime) {
    let (mu, r, et) = (model.friction, model.radius_m, model.tangential_restitution);
    match table_frame(model) {
        None => bounce_gripping(v, w, e, mu, r, et),
        Some(f) => {
            let to = |x: &Vector3<f64>| Vector3::new(x.dot(&f[0]), x.dot(&f[1]), x.dot(&f[2]));
            let back = |x: Vector3<f64>| f[0] * x.x + f[1] * x.y + f[2] * x.z;
            let (vt, wt, regime) = bounce_gripping(&to(v), &to(w), e, mu, r, et);
            (back(vt), back(wt), regime)
        }
    }
}

/// Acceleration of the spinning ball, `-kd |v| v + a x v - g e_z` with `a = km w`.
#[inline]
pub fn acceleration(v: &Vector3<f64>, a: &Vector3<f64>, kd: f64, g: f64) -> Vector3<f64> {
    -kd * v.norm() * v + a.cross(v) - Vector3::new(0.0, 0.0, g)
}

/// One RK4 step of `(p, v)` with constant `a = km w` (any sign of `h`).
#[inline]
pub fn rk4(
    p: &Vector3<f64>,
    v: &Vector3<f64>,
    a: &Vector3<f64>,
    kd: f64,
    g: f64,
    h: f64,
) -> (Vector3<f64>, Vector3<f64>) {
    let k1v = acceleration(v, a, kd, g);
    let v2 = v + k1v * (0.5 * h);
    let k2v = acceleration(&v2, a, kd, g);
    let v3 = v + k2v * (0.5 * h);
    let k3v = acceleration(&v3, a, kd, g);
    let v4 = v + k3v * h;
    let k4v = acceleration(&v4, a, kd, g);
    let pn = p + (v + v2 * 2.0 + v3 * 2.0 + v4) * (h / 6.0);
    let vn = v + (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (h / 6.0);
    (pn, vn)
}

/// State of a spinning ball at time `t_s`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SpinState {
    /// Time, s.
    pub t_s: f64,
    /// Position, m.
    pub p: [f64; 3],
    /// Velocity, m/s.
    pub v: [f64; 3],
    /// Angular velocity, rad/s.
    pub w: [f64; 3],
}

/// What a roll-out found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Forecast {
    /// First table bounce: time s, ball centre m.
    pub bounce: Option<(f64, [f64; 3])>,
    /// Regime of that bounce's contact.
    pub regime: Option<ContactRegime>,
    /// Spin after the bounce, rad/s.
    pub spin_after: Option<[f64; 3]>,
    /// First apex after the bounce (`v_z` = 0 going down): time s, position m.
    pub apex: Option<(f64, [f64; 3])>,
    /// Positions at the requested times (the same order; times before the start give the start).
    pub at: Vec<[f64; 3]>,
}

fn v3(a: [f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

fn arr(v: Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// Rolls the ball `s` forward in steps of `dt_s` over at most `horizon_s`, bouncing
/// once on the plane `z = plane_z_m` (ball centre; infinite plane), up to the apex
/// after the bounce and at least to the last of `times_s` (ascending). The Magnus
/// acceleration is `a x v` with `a = km_at(|w|, |v|) w` ([`SpinModel::km_at`]) taken at
/// the start and again just after the bounce, constant in between (the spin is). Cost:
/// one RK4 step per `dt_s` plus the root searches at the bounce and the apex.
pub fn rollout(
    model: &SpinModel,
    s: &SpinState,
    plane_z_m: f64,
    times_s: &[f64],
    dt_s: f64,
    horizon_s: f64,
) -> Forecast {
    let (kd, g) = (model.kd_per_m, model.g_mps2);
    let mut p = v3(s.p);
    let mut v = v3(s.v);
    let mut w = v3(s.w);
    let mut a = w * model.km_at(w.norm(), v.norm());
    let mut t = s.t_s;
    let mut out = Forecast {
        bounce: None,
        regime: None,
        spin_after: None,
        apex: None,
        at: Vec::with_capacity(times_s.len()),
    };
    let mut qi = 0;
    while qi < times_s.len() && times_s[qi] <= t {
        out.at.push(arr(p));
        qi += 1;
    }
    let t_last_query = times_s.last().copied().unwrap_or(f64::NEG_INFINITY);
    let n = ((horizon_s / dt_s).ceil() as usize).min(1_000_000);
    for _ in 0..n {
        let (mut pn, mut vn) = rk4(&p, &v, &a, kd, g, dt_s);
        let mut step_end = t + dt_s;
        if out.bounce.is_none() && p.z - plane_z_m > -1e-9 && pn.z < plane_z_m && v.z < 0.0 {
            let (p0, v0) = (p, v);
            let g0 = (p.z - plane_z_m).max(f64::MIN_POSITIVE);
            let tau = locate_root(
                |u| rk4(&p0, &v0, &a, kd, g, u).0.z - plane_z_m,
                0.0,
                dt_s,
                g0,
                pn.z - plane_z_m,
                1e-10,
            );
            let (pb, vb) = rk4(&p0, &v0, &a, kd, g, tau);
            // Queries inside [t, t + tau] from the pre-bounce flight.
            while qi < times_s.len() && times_s[qi] <= t + tau {
                out.at
                    .push(arr(rk4(&p0, &v0, &a, kd, g, times_s[qi] - t).0));
                qi += 1;
            }
            let e = model.restitution_at(table_frame(model).map_or(vb.z, |f| vb.dot(&f[2])).abs());
            let (va, wa, regime) = bounce_on(model, &vb, &w, e);
            out.bounce = Some((t + tau, arr(pb)));
            out.regime = Some(regime);
            out.spin_after = Some(arr(wa));
            w = wa;
            a = w * model.km_at(w.norm(), va.norm());
            p = pb;
            v = va;
            t += tau;
            let rest = dt_s - tau;
            let (p2, v2) = rk4(&p, &v, &a, kd, g, rest);
            pn = p2;
            vn = v2;
            step_end = t + rest;
        }
        // Queries inside this (post-bounce part of the) step.
        while qi < times_s.len() && times_s[qi] <= step_end {
            out.at.push(arr(rk4(&p, &v, &a, kd, g, times_s[qi] - t).0));
            qi += 1;
        }
        if out.bounce.is_some() && out.apex.is_none() && v.z > 0.0 && vn.z <= 0.0 {
            let flight = crate::apex::MagnusFlight {
                a,
                kd_per_m: kd,
                g_mps2: g,
            };
            let (tau, (pa, _)) = crate::apex::apex_in_step(&flight, &(p, v), step_end - t, vn.z);
            out.apex = Some((t + tau, arr(pa)));
        }
        p = pn;
        v = vn;
        t = step_end;
        if !(p.iter().all(|x| x.is_finite()) && v.iter().all(|x| x.is_finite())) {
            break;
        }
        let done_queries = qi >= times_s.len() || t > t_last_query;
        if done_queries && (out.apex.is_some() || p.z < plane_z_m - 0.5) {
            break;
        }
    }
    out
}

/// An arc fitted with spin ([`fit_spin_arc`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SpinArc {
    /// Reference time (the last sample used), s.
    pub t_ref_s: f64,
    /// Position at `t_ref_s`, m.
    pub p: [f64; 3],
    /// Velocity at `t_ref_s`, m/s.
    pub v: [f64; 3],
    /// `km w`, 1/s (the Magnus acceleration is `a x v`).
    pub a: [f64; 3],
    /// Drag used or fitted, 1/m.
    pub kd_per_m: f64,
    /// RMS position residual, m.
    pub rms_m: f64,
    /// Samples used.
    pub used: usize,
}

impl SpinArc {
    /// The state at `t_ref_s` with the spin of `model` ([`SpinModel::spin_from_a`]:
    /// `w = a / km` for the linear Magnus force); [`rollout`] then flies the fitted `a`.
    pub fn state_for(&self, model: &SpinModel) -> SpinState {
        let w = model.spin_from_a(&v3(self.a), &v3(self.v));
        SpinState {
            t_s: self.t_ref_s,
            p: self.p,
            v: self.v,
            w: arr(w),
        }
    }

    /// The state at `t_ref_s` with the spin `w = a / km`.
    pub fn state(&self, km: f64) -> SpinState {
        SpinState {
            t_s: self.t_ref_s,
            p: self.p,
            v: self.v,
            w: [self.a[0] / km, self.a[1] / km, self.a[2] / km],
        }
    }
}

/// Options of [`fit_spin_arc`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SpinFitOptions {
    /// Drag, 1/m (the start value when `fit_kd`).
    pub kd_per_m: f64,
    /// Fit the drag too (one more parameter).
    pub fit_kd: bool,
    /// Gravity, m/s^2.
    pub g_mps2: f64,
    /// Ridge on `a` (per sample, m^2 per (1/s)^2): fixes the unobservable part along `v`.
    pub ridge: f64,
    /// Fit the spin at all (false: `a` = 0, the spin-free arc).
    pub with_spin: bool,
    /// Only spin across the horizontal flight heading (top/back spin and side spin about
    /// the vertical; none about the heading): a wheel launcher spins the ball about axes
    /// across its exit direction, and the part about the heading is seen only through the
    /// lateral curvature times `v_z`, too weakly to trust (default true).
    pub across_heading_only: bool,
    /// Prior mean of `a = km w`, 1/s (world frame): the spin the setting usually has.
    pub prior_a: [f64; 3],
    /// Weight of the prior `prior_weight n |a - prior_a|^2` added to the squared position
    /// residuals (per sample, m^2 per (1/s)^2; `n` samples): the MAP estimate of `a` with
    /// a Gaussian prior of variance `sigma_p^2 = sigma_pos^2 / (prior_weight n)` per axis
    /// (`sigma_pos` the position noise per axis). 0 or less (default 0): no prior, the
    /// plain fit bit for bit.
    pub prior_weight: f64,
}

impl Default for SpinFitOptions {
    fn default() -> Self {
        Self {
            kd_per_m: 0.1062,
            fit_kd: false,
            g_mps2: 9.802,
            ridge: 1e-6,
            with_spin: true,
            across_heading_only: true,
            prior_a: [0.0; 3],
            prior_weight: 0.0,
        }
    }
}

const NP: usize = 10;
type Params = SVector<f64, NP>;

/// Positions at `ts` (ascending, all `<= t_ref`) from the parameters at the last time,
/// integrating backwards sample by sample (sub-steps of at most 6 ms).
fn positions_back(
    x: &Params,
    basis: &nalgebra::Matrix3<f64>,
    ts: &[f64],
    g: f64,
    out: &mut Vec<Vector3<f64>>,
) {
    out.clear();
    out.resize(ts.len(), Vector3::zeros());
    let mut p = Vector3::new(x[0], x[1], x[2]);
    let mut v = Vector3::new(x[3], x[4], x[5]);
    let a = basis * Vector3::new(x[6], x[7], x[8]);
    let kd = x[9];
    let n = ts.len();
    let mut t = ts[n - 1];
    out[n - 1] = p;
    for i in (0..n - 1).rev() {
        let dt = ts[i] - t;
        let m = ((-dt / 0.006).ceil() as usize).max(1);
        let h = dt / m as f64;
        for _ in 0..m {
            let s = rk4(&p, &v, &a, kd, g, h);
            p = s.0;
            v = s.1;
        }
        t = ts[i];
        out[i] = p;
    }
}

fn gauss_newton(
    ts: &[f64],
    zs: &[Vector3<f64>],
    x0: Params,
    free: &[bool; NP],
    basis: &nalgebra::Matrix3<f64>,
    opts: &SpinFitOptions,
    max_iter: usize,
) -> Option<Params> {
    let mut x = x0;
    let n = ts.len();
    let mut base = Vec::new();
    let mut pert = Vec::new();
    let lam = opts.ridge * n as f64;
    // The prior on `a` in the coordinates of `basis` (orthonormal columns).
    let with_prior = opts.prior_weight > 0.0;
    let lam_p = opts.prior_weight * n as f64;
    let prior_b = basis.transpose() * v3(opts.prior_a);
    let cost = |x: &Params, buf: &mut Vec<Vector3<f64>>| -> f64 {
        positions_back(x, basis, ts, opts.g_mps2, buf);
        let r: f64 = buf
            .iter()
            .zip(zs)
            .map(|(a, b)| (a - b).norm_squared())
            .sum();
        let c = r + lam * (x[6] * x[6] + x[7] * x[7] + x[8] * x[8]);
        if with_prior {
            let d = Vector3::new(x[6], x[7], x[8]) - prior_b;
            c + lam_p * d.norm_squared()
        } else {
            c
        }
    };
    let mut c = cost(&x, &mut base);
    let mut mu = 1e-6;
    for _ in 0..max_iter {
        positions_back(&x, basis, ts, opts.g_mps2, &mut base);
        let mut jtj = SMatrix::<f64, NP, NP>::zeros();
        let mut jtr = Params::zeros();
        let mut cols: Vec<Vec<Vector3<f64>>> = vec![Vec::new(); NP];
        for k in 0..NP {
            if !free[k] {
                continue;
            }
            let e = match k {
                0..=2 => 1e-6,
                3..=5 => 1e-5,
                9 => 1e-5,
                _ => 1e-5,
            };
            let mut xp = x;
            xp[k] += e;
            positions_back(&xp, basis, ts, opts.g_mps2, &mut pert);
            cols[k] = pert.iter().zip(&base).map(|(a, b)| (a - b) / e).collect();
        }
        for i in 0..n {
            let r = zs[i] - base[i];
            for a in 0..NP {
                if !free[a] {
                    continue;
                }
                jtr[a] += cols[a][i].dot(&r);
                for b in a..NP {
                    if free[b] {
                        let v = cols[a][i].dot(&cols[b][i]);
                        jtj[(a, b)] += v;
                    }
                }
            }
        }
        for a in 0..NP {
            for b in 0..a {
                jtj[(a, b)] = jtj[(b, a)];
            }
            if !free[a] {
                jtj[(a, a)] = 1.0;
                jtr[a] = 0.0;
            }
        }
        for k in 6..9 {
            if free[k] {
                jtj[(k, k)] += lam;
                jtr[k] -= lam * x[k];
                if with_prior {
                    jtj[(k, k)] += lam_p;
                    jtr[k] -= lam_p * (x[k] - prior_b[k - 6]);
                }
            }
        }
        // Levenberg-Marquardt damping on the diagonal, raised until the cost drops.
        let mut accepted = false;
        for _ in 0..8 {
            let mut m = jtj;
            for k in 0..NP {
                m[(k, k)] += mu * jtj[(k, k)].max(1e-12);
            }
            let dx = m.cholesky()?.solve(&jtr);
            let xn = x + dx;
            if !xn.iter().all(|v| v.is_finite()) {
                mu *= 10.0;
                continue;
            }
            let cn = cost(&xn, &mut pert);
            if cn <= c {
                let small = dx.norm() < 1e-10;
                x = xn;
                c = cn;
                mu = (mu * 0.3).max(1e-9);
                accepted = true;
                if small {
                    return Some(x);
                }
                break;
            }
            mu *= 10.0;
        }
        if !accepted {
            break;
        }
    }
    Some(x)
}

/// Gauss-Newton iterations of a fit from scratch (per stage).
const FULL_ITERS: usize = 12;

/// Spin basis: across the horizontal heading of the chord, vertical, along the heading
/// (identity when the spin is free about every axis or the chord is vertical).
fn spin_basis(zs: &[Vector3<f64>], opts: &SpinFitOptions) -> nalgebra::Matrix3<f64> {
    let chord = zs[zs.len() - 1] - zs[0];
    let h = Vector3::new(chord.x, chord.y, 0.0);
    if opts.across_heading_only && h.norm() > 1e-9 {
        let h = h.normalize();
        let ez = Vector3::new(0.0, 0.0, 1.0);
        nalgebra::Matrix3::from_columns(&[ez.cross(&h), ez, h])
    } else {
        nalgebra::Matrix3::identity()
    }
}

impl SpinArc {
    /// `(p, v)` of this arc carried to `t_s` (earlier or later) with its constant
    /// `a = km w` and drag, RK4 sub-steps of at most 6 ms; `g` in m/s^2.
    pub fn carried_to(&self, t_s: f64, g: f64) -> (Vector3<f64>, Vector3<f64>) {
        let (mut p, mut v) = (v3(self.p), v3(self.v));
        let a = v3(self.a);
        let dt = t_s - self.t_ref_s;
        let m = ((dt.abs() / 0.006).ceil() as usize).max(1);
        let h = dt / m as f64;
        for _ in 0..m {
            (p, v) = rk4(&p, &v, &a, self.kd_per_m, g, h);
        }
        (p, v)
    }
}

/// Refits the arc of [`fit_spin_arc`] to `(ts, ps)` (ascending, at least 6 samples of
/// the same flight) starting from `prev`, an earlier fit of that flight carried to the
/// last sample: at most `max_iters` Gauss-Newton/Levenberg-Marquardt steps on
/// `(p, v, a)` with the options' drag and spin axes (`with_spin` false: `prev`'s `a` is
/// held and only `(p, v)` are fitted), no outlier refit. The warm start of
/// the online predictor ([`crate::spin_online`]): with `prev` from the tick before, one
/// or two steps reach the minimum a fit from scratch finds. `None` when it fails.
pub fn refit_spin_arc(
    ts: &[f64],
    ps: &[[f64; 3]],
    prev: &SpinArc,
    opts: &SpinFitOptions,
    max_iters: usize,
) -> Option<SpinArc> {
    let n = ts.len();
    if n < 6 || n != ps.len() || ts[n - 1].partial_cmp(&ts[0]) != Some(std::cmp::Ordering::Greater)
    {
        return None;
    }
    let zs: Vec<Vector3<f64>> = ps.iter().map(|z| v3(*z)).collect();
    let basis = spin_basis(&zs, opts);
    let (p, v) = prev.carried_to(ts[n - 1], opts.g_mps2);
    let a_b = basis.transpose() * v3(prev.a);
    let mut x = Params::zeros();
    for c in 0..3 {
        x[c] = p[c];
        x[3 + c] = v[c];
        x[6 + c] = a_b[c];
    }
    x[9] = opts.kd_per_m;
    let mut free = [true; NP];
    free[9] = false;
    if !opts.with_spin {
        // The spin of `prev` is held (e.g. the spin carried through a bounce).
        free[6] = false;
        free[7] = false;
        free[8] = false;
    } else if opts.across_heading_only && basis != nalgebra::Matrix3::identity() {
        free[8] = false;
        x[8] = 0.0;
    }
    let x = gauss_newton(ts, &zs, x, &free, &basis, opts, max_iters)?;
    Some(arc_of(&x, &basis, ts, &zs, ts[n - 1], opts.g_mps2))
}

/// Fits an arc with spin to the samples `(ts[i], ps[i])` (ascending, at least 6):
/// `(p, v, km w)` at the last sample (and `kd` with `fit_kd`), Gauss-Newton with
/// Levenberg-Marquardt damping; one refit without the samples whose residual exceeds
/// `max(4 median, 5 mm)`. `None` when the fit fails (too few samples, singular).
pub fn fit_spin_arc(ts: &[f64], ps: &[[f64; 3]], opts: &SpinFitOptions) -> Option<SpinArc> {
    let n = ts.len();
    if n < 6 || n != ps.len() {
        return None;
    }
    let zs: Vec<Vector3<f64>> = ps.iter().map(|z| v3(*z)).collect();
    // Start: the spin-free drag arc through the samples, as a chord estimate.
    let dt = ts[n - 1] - ts[0];
    if dt.is_nan() || dt <= 0.0 {
        return None;
    }
    let k = (n / 4).max(1);
    let vel_end = (zs[n - 1] - zs[n - 1 - k]) / (ts[n - 1] - ts[n - 1 - k])
        - Vector3::new(0.0, 0.0, 0.5 * opts.g_mps2 * (ts[n - 1] - ts[n - 1 - k]));
    let mut x = Params::zeros();
    for c in 0..3 {
        x[c] = zs[n - 1][c];
        x[3 + c] = vel_end[c];
    }
    x[9] = opts.kd_per_m;
    let basis = spin_basis(&zs, opts);
    let mut free = [true; NP];
    free[9] = false;
    for f in free.iter_mut().skip(6).take(3) {
        *f = false;
    }
    // Stage 1: no spin (robust start); stage 2: everything asked for.
    x = gauss_newton(ts, &zs, x, &free, &basis, opts, FULL_ITERS)?;
    if opts.with_spin {
        free[6] = true;
        free[7] = true;
        free[8] = !(opts.across_heading_only && basis != nalgebra::Matrix3::identity());
    }
    free[9] = opts.fit_kd;
    x = gauss_newton(ts, &zs, x, &free, &basis, opts, FULL_ITERS)?;
    let mut buf = Vec::new();
    positions_back(&x, &basis, ts, opts.g_mps2, &mut buf);
    let res: Vec<f64> = buf.iter().zip(&zs).map(|(a, b)| (a - b).norm()).collect();
    let mut sorted = res.clone();
    sorted.sort_by(f64::total_cmp);
    let thr = (4.0 * sorted[n / 2]).max(0.005);
    let keep: Vec<usize> = (0..n).filter(|&i| res[i] <= thr).collect();
    let (mut t_used, mut z_used) = (ts.to_vec(), zs.clone());
    // The last sample carries the reference time: keep it.
    if keep.len() < n && keep.len() >= 6 && keep.last() == Some(&(n - 1)) {
        t_used = keep.iter().map(|&i| ts[i]).collect();
        z_used = keep.iter().map(|&i| zs[i]).collect();
        if let Some(x2) = gauss_newton(&t_used, &z_used, x, &free, &basis, opts, FULL_ITERS) {
            x = x2;
        }
    }
    Some(arc_of(&x, &basis, &t_used, &z_used, ts[n - 1], opts.g_mps2))
}

/// The spin arc of the fitted parameters `x` (acceleration in the frame `basis`) at the
/// reference time `t_ref_s`, with its RMS position residual over the samples `ts`, `zs` it
/// was fitted to (the model integrated back from the last sample, [`positions_back`]).
fn arc_of(
    x: &Params,
    basis: &nalgebra::Matrix3<f64>,
    ts: &[f64],
    zs: &[Vector3<f64>],
    t_ref_s: f64,
    g: f64,
) -> SpinArc {
    let mut buf = Vec::new();
    positions_back(x, basis, ts, g, &mut buf);
    let ss: f64 = buf
        .iter()
        .zip(zs)
        .map(|(a, b)| (a - b).norm_squared())
        .sum();
    let a = basis * Vector3::new(x[6], x[7], x[8]);
    SpinArc {
        t_ref_s,
        p: [x[0], x[1], x[2]],
        v: [x[3], x[4], x[5]],
        a: [a.x, a.y, a.z],
        kd_per_m: x[9],
        rms_m: (ss / ts.len() as f64).sqrt(),
        used: ts.len(),
    }
}

/// One arc of a table fit: the spin arc at the last sample before the bounce, the
/// bounce plane, and the recorded samples after the bounce.
#[derive(Debug, Clone, PartialEq)]
pub struct BounceArc {
    /// The arc before the bounce.
    pub before: SpinArc,
    /// Bounce plane (ball centre), m.
    pub plane_z_m: f64,
    /// Times of the samples after the bounce, s (ascending).
    pub t_after_s: Vec<f64>,
    /// Their positions, m.
    pub p_after_m: Vec<[f64; 3]>,
}

/// Sum of squared position residuals after the bounce over `arcs` for `model`, m^2.
/// Each arc flies with its own drag (`before.kd_per_m`, the drag its arc was fitted
/// with), so that sets of different drag can be pooled; `model.kd_per_m` is not used.
pub fn bounce_cost(model: &SpinModel, arcs: &[BounceArc]) -> f64 {
    let mut s = 0.0;
    for arc in arcs {
        let model = &SpinModel {
            kd_per_m: arc.before.kd_per_m,
            ..*model
        };
        let st = arc.before.state_for(model);
        let f = rollout(model, &st, arc.plane_z_m, &arc.t_after_s, 0.002, 1.5);
        if f.at.len() != arc.p_after_m.len() || f.bounce.is_none() {
            s += 1.0 * arc.p_after_m.len() as f64;
            continue;
        }
        for (a, b) in f.at.iter().zip(&arc.p_after_m) {
            s += (v3(*a) - v3(*b)).norm_squared();
        }
    }
    s
}

/// Which parameters [`fit_table`] adjusts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct TableFitFree {
    /// Restitution `e`.
    pub restitution: bool,
    /// Its speed slope.
    pub restitution_slope: bool,
    /// Friction `mu`.
    pub friction: bool,
    /// Magnus `km`.
    pub km: bool,
    /// The Magnus saturation `magnus_s0` (started at 0.5 when the start model has none).
    #[serde(default)]
    pub magnus_s0: bool,
    /// The tangential restitution `tangential_restitution` (started at 0.2 when 0).
    #[serde(default)]
    pub tangential_restitution: bool,
    /// The table's tilt across the flight: the component of `table_normal_xy` across
    /// the arcs' mean horizontal heading (the one along it trades with restitution and
    /// friction and stays at the start's).
    #[serde(default)]
    pub table_tilt: bool,
}

impl Default for TableFitFree {
    fn default() -> Self {
        Self {
            restitution: true,
            restitution_slope: true,
            friction: true,
            km: true,
            magnus_s0: false,
            tangential_restitution: false,
            table_tilt: false,
        }
    }
}

/// Unit vector across the mean horizontal heading of the arcs before their bounces.
fn lateral_of(arcs: &[BounceArc]) -> [f64; 2] {
    let (sx, sy) = arcs.iter().fold((0.0, 0.0), |(x, y), a| {
        let n = (a.before.v[0].powi(2) + a.before.v[1].powi(2))
            .sqrt()
            .max(1e-9);
        (x + a.before.v[0] / n, y + a.before.v[1] / n)
    });
    let h = sy.atan2(sx);
    [-h.sin(), h.cos()]
}

fn pack(m: &SpinModel, free: &TableFitFree, lat: [f64; 2]) -> Vec<f64> {
    let mut v = Vec::new();
    if free.restitution {
        v.push(m.restitution);
    }
    if free.restitution_slope {
        v.push(m.restitution_slope_per_mps * 10.0);
    }
    if free.friction {
        v.push(m.friction);
    }
    if free.km {
        v.push((m.km * 1000.0).ln());
    }
    if free.magnus_s0 {
        let s0 = if m.magnus_s0 > 0.0 { m.magnus_s0 } else { 0.5 };
        v.push(s0.ln());
    }
    if free.tangential_restitution {
        let et = if m.tangential_restitution > 0.0 {
            m.tangential_restitution
        } else {
            0.2
        };
        v.push(et);
    }
    if free.table_tilt {
        let n = m.table_normal_xy;
        v.push((n[0] * lat[0] + n[1] * lat[1]) * 100.0);
    }
    v
}

fn unpack(x: &[f64], base: &SpinModel, free: &TableFitFree, lat: [f64; 2]) -> SpinModel {
    let mut m = *base;
    let mut i = 0;
    let mut next = || {
        let v = x[i];
        i += 1;
        v
    };
    // Bounds: the physical ranges of the literature (e 0.6-1, |de/d|vz|| <= 0.15 s/m,
    // mu <= 1.5, km 0.001-0.01; the sources differ by a factor of 3 in km), so that
    // a set whose arcs barely show spin cannot drive km (and w = a / km) to extremes.
    if free.restitution {
        m.restitution = next().clamp(0.6, 1.0);
    }
    if free.restitution_slope {
        m.restitution_slope_per_mps = (next() / 10.0).clamp(-0.15, 0.15);
    }
    if free.friction {
        m.friction = next().clamp(0.0, 1.5);
    }
    if free.km {
        m.km = (next().exp() / 1000.0).clamp(1e-3, 0.01);
    }
    if free.magnus_s0 {
        // Lift saturating between S 0.05 and 5 (spheres: C_L levels off near S ~ 0.3-1).
        m.magnus_s0 = next().exp().clamp(0.05, 5.0);
    }
    if free.tangential_restitution {
        m.tangential_restitution = next().clamp(0.0, 1.0);
    }
    if free.table_tilt {
        // At most about 3 degrees across; the part along the heading kept.
        let n = base.table_normal_xy;
        let across = n[0] * lat[0] + n[1] * lat[1];
        let t = (next() / 100.0).clamp(-0.05, 0.05);
        m.table_normal_xy = [n[0] + (t - across) * lat[0], n[1] + (t - across) * lat[1]];
    }
    m
}

/// Fits the table's restitution, friction and the Magnus coefficient (those in
/// `free`) to the recorded samples after the bounce of `arcs`
/// (min [`bounce_cost`], Nelder-Mead from `start`, at most `max_evals` evaluations).
pub fn fit_table(
    arcs: &[BounceArc],
    start: &SpinModel,
    free: &TableFitFree,
    max_evals: usize,
) -> SpinModel {
    let lat = lateral_of(arcs);
    let x0 = pack(start, free, lat);
    let d = x0.len();
    if d == 0 || arcs.is_empty() {
        return *start;
    }
    let f = |x: &[f64]| bounce_cost(&unpack(x, start, free, lat), arcs);
    let steps: Vec<f64> = {
        let mut s = Vec::new();
        if free.restitution {
            s.push(0.03);
        }
        if free.restitution_slope {
            s.push(0.2);
        }
        if free.friction {
            s.push(0.05);
        }
        if free.km {
            s.push(0.4);
        }
        if free.magnus_s0 {
            s.push(0.5);
        }
        if free.tangential_restitution {
            s.push(0.15);
        }
        if free.table_tilt {
            s.push(0.5);
        }
        s
    };
    // Nelder-Mead, restarted from the best point (brought back inside the bounds) while
    // a converged round leaves evaluations: a simplex that collapsed against a bound or
    // in a flat direction stalls otherwise.
    let mut xs = x0;
    let mut evals = 0;
    let mut best_cost = f64::INFINITY;
    loop {
        let mut simplex: Vec<(Vec<f64>, f64)> = Vec::with_capacity(d + 1);
        simplex.push((xs.clone(), f(&xs)));
        for k in 0..d {
            let mut x = xs.clone();
            x[k] += steps[k];
            let c = f(&x);
            simplex.push((x, c));
        }
        evals += d + 1;
        while evals < max_evals {
            simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
            let best = simplex[0].1;
            let worst = simplex[d].1;
            if (worst - best).abs() <= 1e-10 * best.abs().max(1e-12) {
                break;
            }
            let centroid: Vec<f64> = (0..d)
                .map(|k| simplex[..d].iter().map(|s| s.0[k]).sum::<f64>() / d as f64)
                .collect();
            let along = |t: f64| -> Vec<f64> {
                (0..d)
                    .map(|k| centroid[k] + t * (simplex[d].0[k] - centroid[k]))
                    .collect()
            };
            let xr = along(-1.0);
            let fr = f(&xr);
            evals += 1;
            if fr < simplex[0].1 {
                let xe = along(-2.0);
                let fe = f(&xe);
                evals += 1;
                simplex[d] = if fe < fr { (xe, fe) } else { (xr, fr) };
            } else if fr < simplex[d - 1].1 {
                simplex[d] = (xr, fr);
            } else {
                let xc = along(0.5);
                let fc = f(&xc);
                evals += 1;
                if fc < simplex[d].1 {
                    simplex[d] = (xc, fc);
                } else {
                    let b = simplex[0].0.clone();
                    for s in simplex.iter_mut().skip(1) {
                        let x: Vec<f64> = (0..d).map(|k| b[k] + 0.5 * (s.0[k] - b[k])).collect();
                        let c = f(&x);
                        *s = (x, c);
                    }
                    evals += d;
                }
            }
        }
        simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
        let (x, c) = simplex.swap_remove(0);
        let improved = c < best_cost * (1.0 - 1e-6);
        best_cost = best_cost.min(c);
        xs = pack(&unpack(&x, start, free, lat), free, lat);
        if !improved || evals + 4 * (d + 1) > max_evals {
            break;
        }
    }
    unpack(&xs, start, free, lat)
}

#[cfg(test)]
mod tests {
    use super::*;

    const R: f64 = 0.02;

    #[test]
    fn no_spin_no_friction_is_plain_restitution() {
        let v = Vector3::new(1.0, -4.0, -3.0);
        let (vp, wp, _) = bounce(&v, &Vector3::zeros(), 0.9, 0.0, R);
        assert!((vp - Vector3::new(1.0, -4.0, 2.7)).norm() < 1e-12);
        assert!(wp.norm() < 1e-12);
    }

    #[test]
    fn rolling_leaves_no_slip_and_keeps_angular_momentum_about_the_contact() {
        // Large friction: rolling. Slip after = 0; the angular momentum about the
        // contact point, m r e_z x v + I w (I = 2/3 m r^2), is conserved horizontally
        // (the friction impulse acts at the contact point).
        let v = Vector3::new(0.5, -4.0, -3.0);
        let w = Vector3::new(80.0, -30.0, 20.0);
        let (vp, wp, reg) = bounce(&v, &w, 0.9, 1.0, R);
        assert_eq!(reg, ContactRegime::Rolling);
        assert!((vp.x - R * wp.y).abs() < 1e-12 && (vp.y + R * wp.x).abs() < 1e-12);
        let ez = Vector3::new(0.0, 0.0, 1.0);
        let l = |v: &Vector3<f64>, w: &Vector3<f64>| {
            let h = Vector3::new(v.x, v.y, 0.0);
            ez.cross(&h) * R + w * (2.0 / 3.0 * R * R)
        };
        let (l0, l1) = (l(&v, &w), l(&vp, &wp));
        assert!((l0.x - l1.x).abs() < 1e-12 && (l0.y - l1.y).abs() < 1e-12);
        assert!((wp.z - w.z).abs() < 1e-15);
        // Rolling in closed form: v_x+ = 3/5 v_x + 2/5 r w_y.
        assert!((vp.x - (0.6 * v.x + 0.4 * R * w.y)).abs() < 1e-12);
    }

    #[test]
    fn sliding_matches_coulomb_impulse_and_loses_energy() {
        let v = Vector3::new(0.0, -5.0, -2.0);
        let w = Vector3::zeros();
        let (e, mu) = (0.9, 0.2);
        let (vp, wp, reg) = bounce(&v, &w, e, mu, R);
        assert_eq!(reg, ContactRegime::Sliding);
        // Tangential impulse per mass = mu (1 + e) |v_z| against the slip.
        assert!((vp.y - (-5.0 + mu * (1.0 + e) * 2.0)).abs() < 1e-12);
        // Angular momentum about the contact conserved (as in the rolling case).
        assert!((-(R * v.y) - (-(R * vp.y) + 2.0 / 3.0 * R * R * wp.x)).abs() < 1e-12);
        let ke = |v: &Vector3<f64>, w: &Vector3<f64>| {
            0.5 * v.norm_squared() + 0.5 * (2.0 / 3.0) * R * R * w.norm_squared()
        };
        assert!(ke(&vp, &wp) < ke(&v, &w));
    }

    #[test]
    fn gripping_reverses_the_slip_and_reduces_to_rolling_at_zero() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(17);
        let ke = |v: &Vector3<f64>, w: &Vector3<f64>| {
            0.5 * v.norm_squared() + 0.5 * (2.0 / 3.0) * R * R * w.norm_squared()
        };
        let ez = Vector3::new(0.0, 0.0, 1.0);
        let l = |v: &Vector3<f64>, w: &Vector3<f64>| {
            let h = Vector3::new(v.x, v.y, 0.0);
            ez.cross(&h) * R + w * (2.0 / 3.0 * R * R)
        };
        for _ in 0..200 {
            let v = Vector3::new(
                rng.random_range(-6.0..6.0),
                rng.random_range(-6.0..6.0),
                rng.random_range(-5.0..-0.5),
            );
            let w = Vector3::new(
                rng.random_range(-300.0..300.0),
                rng.random_range(-300.0..300.0),
                rng.random_range(-100.0..100.0),
            );
            let (e, mu) = (rng.random_range(0.7..1.0), rng.random_range(0.05..1.5));
            // e_t = 0 is the rolling law bit for bit.
            assert_eq!(
                bounce_gripping(&v, &w, e, mu, R, 0.0),
                bounce(&v, &w, e, mu, R)
            );
            let et = rng.random_range(0.0..1.0);
            let (vp, wp, reg) = bounce_gripping(&v, &w, e, mu, R, et);
            let slip0 = Vector3::new(v.x - R * w.y, v.y + R * w.x, 0.0);
            let slip1 = Vector3::new(vp.x - R * wp.y, vp.y + R * wp.x, 0.0);
            if reg == ContactRegime::Rolling {
                // Gripped: the slip reverses to -e_t of itself.
                assert!((slip1 + slip0 * et).norm() < 1e-9 * (1.0 + slip0.norm()));
            } else {
                // Coulomb-limited: the slip scales by 1 - 5/2 alpha along itself, between
                // the grip's -e_t and 1.
                let k = slip1.dot(&slip0) / slip0.norm_squared();
                assert!((slip1 - slip0 * k).norm() < 1e-9 * (1.0 + slip0.norm()));
                assert!(k > -et - 1e-9 && k <= 1.0 + 1e-12, "{k} {et}");
            }
            // Angular momentum about the contact conserved; energy never grows.
            let (l0, l1) = (l(&v, &w), l(&vp, &wp));
            assert!((l0.x - l1.x).abs() < 1e-12 && (l0.y - l1.y).abs() < 1e-12);
            assert!(ke(&vp, &wp) <= ke(&v, &w) + 1e-9);
            assert!((vp.z + e * v.z).abs() < 1e-12 && (wp.z - w.z).abs() < 1e-15);
        }
    }

    #[test]
    fn tilted_table_bounces_about_its_own_normal() {
        let model = SpinModel {
            friction: 0.3,
            tangential_restitution: 0.2,
            table_normal_xy: [0.02, -0.03],
            ..SpinModel::default()
        };
        let n = Vector3::new(0.02, -0.03, 1.0).normalize();
        // Head-on along the normal without spin: straight back, scaled by e.
        let v = -n * 3.0;
        let (vp, wp, _) = bounce_on(&model, &v, &Vector3::zeros(), 0.9);
        assert!((vp - n * 2.7).norm() < 1e-12 && wp.norm() < 1e-12);
        // A level table: bounce_on is bounce_gripping.
        let level = SpinModel {
            table_normal_xy: [0.0, 0.0],
            ..model
        };
        let (v, w) = (Vector3::new(4.0, 0.3, -3.0), Vector3::new(0.0, 120.0, 10.0));
        assert_eq!(
            bounce_on(&level, &v, &w, 0.9),
            bounce_gripping(&v, &w, 0.9, 0.3, R, 0.2)
        );
        // Tilted: the same as bouncing a level table in the rotated frame (normal
        // component reversed and scaled, tangential one as the level law says).
        let (vp, _, _) = bounce_on(&model, &v, &w, 0.9);
        assert!((vp.dot(&n) + 0.9 * v.dot(&n)).abs() < 1e-12);
        // The lateral tilt pushes the ball toward -y here (n_y < 0).
        let (vl, _, _) = bounce_on(&level, &v, &w, 0.9);
        assert!(vp.y < vl.y - 0.1, "{vp:?} {vl:?}");
    }

    #[test]
    fn saturating_magnus_inverts_and_is_linear_without_it() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(17);
        let lin = SpinModel::default();
        let sat = SpinModel {
            km: 0.00559,
            magnus_s0: 0.5,
            ..SpinModel::default()
        };
        for _ in 0..100 {
            let v = Vector3::new(
                rng.random_range(3.0..7.0),
                rng.random_range(-0.5..0.5),
                rng.random_range(-3.0..3.0),
            );
            let a = Vector3::new(
                0.0,
                rng.random_range(-0.6..0.6),
                rng.random_range(-0.2..0.2),
            );
            assert_eq!(lin.spin_from_a(&a, &v), a / lin.km);
            assert_eq!(lin.km_at(200.0, 5.0), lin.km);
            let w = sat.spin_from_a(&a, &v);
            let back = w * sat.km_at(w.norm(), v.norm());
            // Below 90 % of saturation the inverse is exact.
            let sat_a = sat.km * v.norm() * sat.magnus_s0 / R;
            if a.norm() < 0.85 * sat_a {
                assert!(
                    (back - a).norm() < 1e-12 * (1.0 + a.norm()),
                    "{a:?} {back:?}"
                );
            }
            // The lift coefficient C_L = S / (1 + 2 S) (km = rho A r / (2 m)).
            let s_par = R * w.norm() / v.norm();
            let cl = sat.km_at(w.norm(), v.norm()) * s_par / sat.km;
            assert!((cl - s_par / (1.0 + 2.0 * s_par)).abs() < 1e-12);
        }
        // A curvature beyond the saturated lift is held at 90 % of it.
        let v = Vector3::new(5.0, 0.0, 0.0);
        let a = Vector3::new(0.0, 10.0, 0.0);
        let w = sat.spin_from_a(&a, &v);
        assert!(w.norm().is_finite() && (w.norm() - 10.0 / (0.1 * sat.km)).abs() < 1e-6);
    }

    #[test]
    fn contact_friction_law_agrees() {
        // The friction law of `contact.rs` is the same impulse.
        use crate::contact::{ContactKind, ContactParams, TableBounce, World};
        use crate::flight::BallState;
        use crate::params::{FlightParams, TableGeometry};
        let world = World {
            flight: FlightParams::vacuum(),
            table: TableGeometry::default(),
            contacts: ContactParams {
                table: TableBounce::Friction {
                    restitution: 0.9,
                    friction: 0.25,
                },
                ..ContactParams::default()
            },
            racket: None,
        };
        let mut s0 = BallState::new(Vector3::new(0.4, 1.0, 0.9), Vector3::new(0.3, -4.0, -1.0));
        s0.w = Vector3::new(-60.0, 10.0, 5.0);
        let (_, ev) = world.propagate(&s0, 0.0, 0.2, 0.005, false);
        let b = ev.iter().find(|e| e.kind == ContactKind::Table).unwrap();
        let (vp, wp, _) = bounce(&b.before.v, &b.before.w, 0.9, 0.25, R);
        assert!((vp - b.after.v).norm() < 1e-9 && (wp - b.after.w).norm() < 1e-9);
    }

    fn synth(
        model: &SpinModel,
        s: &SpinState,
        plane: f64,
        dt: f64,
        t_end: f64,
    ) -> (Vec<f64>, Vec<[f64; 3]>) {
        let ts: Vec<f64> = (0..)
            .map(|k| s.t_s + k as f64 * dt)
            .take_while(|&t| t <= t_end)
            .collect();
        let f = rollout(model, s, plane, &ts, 0.001, 3.0);
        (ts, f.at)
    }

    #[test]
    fn spin_arc_fit_recovers_magnus_acceleration() {
        let model = SpinModel {
            km: 0.004,
            ..SpinModel::default()
        };
        let s = SpinState {
            t_s: 0.0,
            p: [0.0, 0.0, 1.0],
            v: [5.0, 0.1, 1.5],
            w: [0.0, 150.0, -40.0],
        };
        // 0.4 s of flight above the plane.
        let (ts, ps) = synth(&model, &s, -10.0, 1.0 / 180.0, 0.4);
        let arc = fit_spin_arc(
            &ts,
            &ps,
            &SpinFitOptions {
                ridge: 1e-9,
                across_heading_only: false,
                ..SpinFitOptions::default()
            },
        )
        .unwrap();
        assert!(arc.rms_m < 1e-6, "rms {}", arc.rms_m);
        // The part of km w across v at the end is what the flight shows.
        let v = v3(arc.v);
        let a_true = v3(s.w) * model.km;
        let across = |a: Vector3<f64>| a - v * (a.dot(&v) / v.norm_squared());
        assert!(
            (across(v3(arc.a)) - across(a_true)).norm() < 1e-3,
            "{:?} vs {:?}",
            arc.a,
            a_true
        );
    }

    /// Deterministic Gaussian noise (Box-Muller on a 64-bit LCG), m.
    fn noisy(ps: &[[f64; 3]], sigma: f64, seed: u64) -> Vec<[f64; 3]> {
        let mut st = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let mut uni = || {
            st = st
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((st >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        ps.iter()
            .map(|p| {
                let mut q = *p;
                for c in q.iter_mut() {
                    let (u1, u2) = (uni(), uni());
                    *c += sigma * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                }
                q
            })
            .collect()
    }

    #[test]
    fn spin_prior_pulls_a_noisy_no_spin_arc_toward_the_truth() {
        // A no-spin ball (w = 0) seen for 0.25 s at 180 Hz with 3 mm noise per axis: the
        // plain fit reads curvature out of the noise; the prior toward zero (the truth)
        // with weight 1e-2 (prior sd of `a` = 3 mm / sqrt(1e-2 n), about 0.004 1/s for 45
        // samples) must cut the mean error of `a` over 20 seeds by at least half.
        let model = SpinModel::default();
        let s = SpinState {
            t_s: 0.0,
            p: [0.0, 0.0, 1.0],
            v: [4.5, 0.05, 1.2],
            w: [0.0; 3],
        };
        let (ts, ps) = synth(&model, &s, -10.0, 1.0 / 180.0, 0.25);
        let plain = SpinFitOptions::default();
        let prior = SpinFitOptions {
            prior_weight: 1e-2,
            ..plain
        };
        let (mut e_plain, mut e_prior) = (0.0, 0.0);
        for seed in 0..20 {
            let zs = noisy(&ps, 0.003, seed);
            let a0 = fit_spin_arc(&ts, &zs, &plain).unwrap();
            let a1 = fit_spin_arc(&ts, &zs, &prior).unwrap();
            e_plain += v3(a0.a).norm() / 20.0;
            e_prior += v3(a1.a).norm() / 20.0;
            // Weight 0 (and a prior mean with weight 0) is the plain fit, bit for bit.
            let zero = SpinFitOptions {
                prior_weight: 0.0,
                prior_a: [0.3, -0.2, 0.1],
                ..plain
            };
            assert_eq!(fit_spin_arc(&ts, &zs, &zero).unwrap(), a0);
        }
        assert!(
            e_prior < 0.5 * e_plain,
            "mean |a| with prior {e_prior}, plain {e_plain}"
        );
        // With a prior centred on a wrong spin, the estimate moves toward that centre by
        // less than the centre's distance: the data still pull (MAP, not the prior alone).
        let wrong = SpinFitOptions {
            prior_weight: 1e-2,
            prior_a: [0.0, 0.1, 0.0],
            ..plain
        };
        let zs = noisy(&ps, 0.003, 99);
        let a = fit_spin_arc(&ts, &zs, &wrong).unwrap();
        assert!(a.a[1] > 0.0 && a.a[1] < 0.1, "{:?}", a.a);
    }

    #[test]
    fn table_fit_recovers_known_parameters_from_synthetic_arcs() {
        use rand::{RngExt, SeedableRng};
        let truth = SpinModel {
            restitution: 0.88,
            friction: 0.3,
            km: 0.003,
            ..SpinModel::default()
        };
        let mut rng = rand::rngs::StdRng::seed_from_u64(17);
        let plane = 0.76;
        let mut arcs = Vec::new();
        for _ in 0..6 {
            let s = SpinState {
                t_s: 0.0,
                p: [0.0, rng.random_range(-0.1..0.1), 1.2],
                v: [rng.random_range(4.0..6.0), rng.random_range(-0.2..0.2), 0.5],
                // Spin across the heading (a wheel launcher's), as the fit assumes.
                w: [
                    0.0,
                    rng.random_range(-150.0..150.0),
                    rng.random_range(-30.0..30.0),
                ],
            };
            let (ts, ps) = synth(&truth, &s, plane, 1.0 / 180.0, 1.0);
            let f = rollout(&truth, &s, plane, &[], 0.001, 2.0);
            let tb = f.bounce.unwrap().0;
            let before: Vec<usize> = (0..ts.len()).filter(|&i| ts[i] < tb).collect();
            let after: Vec<usize> = (0..ts.len())
                .filter(|&i| ts[i] > tb && ts[i] < tb + 0.25)
                .collect();
            let tb_ts: Vec<f64> = before.iter().map(|&i| ts[i]).collect();
            let tb_ps: Vec<[f64; 3]> = before.iter().map(|&i| ps[i]).collect();
            let arc = fit_spin_arc(&tb_ts, &tb_ps, &SpinFitOptions::default()).unwrap();
            arcs.push(BounceArc {
                before: arc,
                plane_z_m: plane,
                t_after_s: after.iter().map(|&i| ts[i]).collect(),
                p_after_m: after.iter().map(|&i| ps[i]).collect(),
            });
        }
        let fit = fit_table(
            &arcs,
            &SpinModel::default(),
            &TableFitFree {
                restitution_slope: false,
                ..TableFitFree::default()
            },
            400,
        );
        assert!((fit.restitution - 0.88).abs() < 0.01, "{fit:?}");
        assert!((fit.friction - 0.3).abs() < 0.03, "{fit:?}");
        assert!((fit.km - 0.003).abs() < 0.0005, "{fit:?}");
    }

    #[test]
    fn table_fit_recovers_grip_and_tilt() {
        use rand::{RngExt, SeedableRng};
        // Linear Magnus here (the arc fit's constant `a` is then exact; the saturating
        // lift has its own test above).
        let truth = SpinModel {
            restitution: 0.92,
            friction: 0.3,
            km: 0.003,
            tangential_restitution: 0.3,
            table_normal_xy: [0.0, 0.012],
            ..SpinModel::default()
        };
        let mut rng = rand::rngs::StdRng::seed_from_u64(17);
        let plane = 0.76;
        let mut arcs = Vec::new();
        for _ in 0..10 {
            let s = SpinState {
                t_s: 0.0,
                p: [0.0, rng.random_range(-0.1..0.1), 1.2],
                v: [rng.random_range(4.0..6.0), rng.random_range(-0.2..0.2), 0.5],
                // Spins from none to rolling topspin: the grip needs rolling bounces.
                w: [0.0, rng.random_range(0.0..250.0), 0.0],
            };
            let (ts, ps) = synth(&truth, &s, plane, 1.0 / 180.0, 1.0);
            let tb = rollout(&truth, &s, plane, &[], 0.001, 2.0)
                .bounce
                .unwrap()
                .0;
            let before: Vec<usize> = (0..ts.len()).filter(|&i| ts[i] < tb).collect();
            let after: Vec<usize> = (0..ts.len())
                .filter(|&i| ts[i] > tb && ts[i] < tb + 0.25)
                .collect();
            let tb_ts: Vec<f64> = before.iter().map(|&i| ts[i]).collect();
            let tb_ps: Vec<[f64; 3]> = before.iter().map(|&i| ps[i]).collect();
            let arc = fit_spin_arc(&tb_ts, &tb_ps, &SpinFitOptions::default()).unwrap();
            arcs.push(BounceArc {
                before: arc,
                plane_z_m: plane,
                t_after_s: after.iter().map(|&i| ts[i]).collect(),
                p_after_m: after.iter().map(|&i| ps[i]).collect(),
            });
        }
        let start = SpinModel {
            km: 0.003,
            ..SpinModel::default()
        };
        let free = TableFitFree {
            restitution_slope: false,
            km: false,
            tangential_restitution: true,
            table_tilt: true,
            ..TableFitFree::default()
        };
        let fit = fit_table(&arcs, &start, &free, 1500);
        // At least as good as the truth (whose cost is not zero: the arc fit before the
        // bounce does not see the part of `a` along `v`).
        assert!(bounce_cost(&fit, &arcs) <= 1.001 * bounce_cost(&truth, &arcs));
        assert!((fit.restitution - 0.92).abs() < 0.01, "{fit:?}");
        assert!((fit.friction - 0.3).abs() < 0.03, "{fit:?}");
        assert!((fit.tangential_restitution - 0.3).abs() < 0.05, "{fit:?}");
        assert!((fit.table_normal_xy[1] - 0.012).abs() < 0.004, "{fit:?}");
        // Only the tilt across the mean heading (about y here) is fitted.
        assert!(fit.table_normal_xy[0].abs() < 1e-3, "{fit:?}");
        // Without the grip and the tilt the same arcs fit worse.
        let plain = fit_table(
            &arcs,
            &start,
            &TableFitFree {
                km: false,
                ..TableFitFree::default()
            },
            800,
        );
        assert!(bounce_cost(&fit, &arcs) < 0.2 * bounce_cost(&plain, &arcs));
    }

    #[test]
    fn rollout_without_drag_and_spin_is_the_parabola() {
        let model = SpinModel {
            kd_per_m: 0.0,
            friction: 0.0,
            ..SpinModel::default()
        };
        let s = SpinState {
            t_s: 0.0,
            p: [0.0, 0.0, 1.0],
            v: [3.0, 0.0, 0.0],
            w: [0.0; 3],
        };
        let f = rollout(&model, &s, 0.5, &[0.1], 0.002, 2.0);
        let g = model.g_mps2;
        let tb = (2.0 * 0.5 / g).sqrt();
        let (t, p) = f.bounce.unwrap();
        assert!((t - tb).abs() < 1e-8 && (p[0] - 3.0 * tb).abs() < 1e-8);
        let vz = 0.9 * g * tb;
        let (ta, pa) = f.apex.unwrap();
        assert!((ta - (tb + vz / g)).abs() < 1e-7);
        assert!((pa[2] - (0.5 + vz * vz / (2.0 * g))).abs() < 1e-7);
        assert!((f.at[0][2] - (1.0 - 0.5 * g * 0.01)).abs() < 1e-9);
    }
}
