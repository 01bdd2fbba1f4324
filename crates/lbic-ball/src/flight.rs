//! Free flight of the ball: gravity, quadratic drag and Magnus lift with a slowly
//! decaying spin, integrated with fixed-step RK4, plus the closed-form vacuum parabola.
//!
//! Equations (world frame, SI units):
//! `dp/dt = v`, `dv/dt = -kd |v| v + km (w x v) - g e_z`, `dw/dt = -spin_decay w`.

use nalgebra::Vector3;

use crate::params::FlightParams;

/// Full mechanical state of the ball: position m, velocity m/s, spin rad/s (world frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BallState {
    /// Position of the centre, m.
    pub p: Vector3<f64>,
    /// Velocity, m/s.
    pub v: Vector3<f64>,
    /// Angular velocity, rad/s.
    pub w: Vector3<f64>,
}

impl BallState {
    /// A state without spin.
    pub fn new(p: Vector3<f64>, v: Vector3<f64>) -> Self {
        Self {
            p,
            v,
            w: Vector3::zeros(),
        }
    }

    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.p
            .iter()
            .chain(self.v.iter())
            .chain(self.w.iter())
            .all(|x| x.is_finite())
    }
}

/// Acceleration `-kd |v| v + km (w x v) - g e_z`, m/s^2.
pub fn acceleration(v: &Vector3<f64>, w: &Vector3<f64>, fp: &FlightParams) -> Vector3<f64> {
    -fp.kd_per_m * v.norm() * v + fp.km * w.cross(v) - Vector3::new(0.0, 0.0, fp.g_mps2)
}

/// One classical RK4 step of length `dt_s` (any dt >= 0; local error O(dt^5)).
pub fn rk4_step(s: &BallState, dt_s: f64, fp: &FlightParams) -> BallState {
    let f = |st: &BallState| -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        (
            st.v,
            acceleration(&st.v, &st.w, fp),
            -fp.spin_decay_per_s * st.w,
        )
    };
    let add = |st: &BallState, k: &(Vector3<f64>, Vector3<f64>, Vector3<f64>), h: f64| BallState {
        p: st.p + k.0 * h,
        v: st.v + k.1 * h,
        w: st.w + k.2 * h,
    };
    let k1 = f(s);
    let k2 = f(&add(s, &k1, 0.5 * dt_s));
    let k3 = f(&add(s, &k2, 0.5 * dt_s));
    let k4 = f(&add(s, &k3, dt_s));
    let h6 = dt_s / 6.0;
    BallState {
        p: s.p + (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0) * h6,
        v: s.v + (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1) * h6,
        w: s.w + (k1.2 + 2.0 * k2.2 + 2.0 * k3.2 + k4.2) * h6,
    }
}

/// Closed-form flight without drag: `p(t) = p0 + v0 t - g t^2/2 e_z`, `v(t) = v0 - g t e_z`.
pub fn vacuum_state_at(s0: &BallState, t_s: f64, g_mps2: f64) -> BallState {
    let ez = Vector3::new(0.0, 0.0, 1.0);
    BallState {
        p: s0.p + s0.v * t_s - ez * (0.5 * g_mps2 * t_s * t_s),
        v: s0.v - ez * (g_mps2 * t_s),
        w: s0.w,
    }
}

/// Time at which a drag-free ball starting at height `z0_m` with vertical speed
/// `vz0_mps` descends through `z_m`: the larger root of `z0 + vz0 t - g t^2 / 2 = z`.
/// `None` when it never reaches `z_m` or only before t = 0.
pub fn vacuum_time_to_height(z0_m: f64, vz0_mps: f64, z_m: f64, g_mps2: f64) -> Option<f64> {
    let disc = vz0_mps * vz0_mps + 2.0 * g_mps2 * (z0_m - z_m);
    if disc < 0.0 || g_mps2 <= 0.0 {
        return None;
    }
    let t = (vz0_mps + disc.sqrt()) / g_mps2;
    (t >= 0.0).then_some(t)
}

/// Locates a sign change of `f` on `[a, b]` (with `fa = f(a) >= 0 > fb = f(b)` or
/// the reverse) by the Illinois variant of regula falsi, to `tol` in the argument.
/// Returns the root estimate (always inside `[a, b]`).
pub fn locate_root(
    mut f: impl FnMut(f64) -> f64,
    mut a: f64,
    mut b: f64,
    mut fa: f64,
    mut fb: f64,
    tol: f64,
) -> f64 {
    let mut side = 0i8;
    for _ in 0..100 {
        if (b - a).abs() <= tol {
            break;
        }
        let denom = fb - fa;
        let mut c = if denom != 0.0 {
            b - fb * (b - a) / denom
        } else {
            0.5 * (a + b)
        };
        if !c.is_finite() || c <= a.min(b) || c >= a.max(b) {
            c = 0.5 * (a + b);
        }
        let fc = f(c);
        if fc == 0.0 {
            return c;
        }
        if (fc > 0.0) == (fa > 0.0) {
            a = c;
            fa = fc;
            if side == -1 {
                fb *= 0.5;
            }
            side = -1;
        } else {
            b = c;
            fb = fc;
            if side == 1 {
                fa *= 0.5;
            }
            side = 1;
        }
    }
    0.5 * (a + b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rk4_matches_parabola_without_drag() {
        let fp = FlightParams::vacuum();
        let s0 = BallState::new(Vector3::new(0.1, 3.0, 1.0), Vector3::new(0.5, -4.0, 2.0));
        let mut s = s0;
        for _ in 0..500 {
            s = rk4_step(&s, 0.002, &fp);
        }
        let e = vacuum_state_at(&s0, 1.0, fp.g_mps2);
        assert!((s.p - e.p).norm() < 1e-12 && (s.v - e.v).norm() < 1e-12);
    }

    #[test]
    fn drag_slows_and_magnus_lifts_backspin() {
        let fp = FlightParams::default();
        let v = Vector3::new(0.0, -5.0, 0.0);
        let a = acceleration(&v, &Vector3::zeros(), &fp);
        assert!((a.y - 0.1062 * 25.0).abs() < 1e-12);
        // Backspin for flight along -y: w along -x, w x v = (0, 0, 5 w): lift.
        let lift = acceleration(&v, &Vector3::new(-100.0, 0.0, 0.0), &fp) - a;
        assert!((lift.z - 0.0057 * 500.0).abs() < 1e-9);
    }

    #[test]
    fn root_finder_converges() {
        let r = locate_root(|x| 2.0 - x * x, 0.0, 2.0, 2.0, -2.0, 1e-13);
        assert!((r - 2f64.sqrt()).abs() < 1e-12);
    }
}
