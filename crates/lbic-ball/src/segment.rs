//! Segmenting a trajectory at its table bounce and fitting short ballistic arcs.
//!
//! Arc fit: the state `x0 = (p0, v0)` at the first sample of a window is found by
//! Gauss-Newton on `sum_i |p(t_i; x0) - z_i|^2`, with `p(t; x0)` from the drag model
//! `dv/dt = -kd |v| v - g e_z` (RK4, no table), numeric Jacobian; one re-fit drops
//! samples whose residual exceeds `max(4 median, 5 mm)` (vision outliers).
//!
//! Bounce: the first local minimum of z whose neighbours fall before it and rise
//! after it by more than a threshold speed; the samples at the minimum are left out,
//! an arc is fitted on each side (windows of `window_s`), and the impact time is
//! the root of `z_before(t) - z_after(t)` between the two windows. The velocities
//! of the two arcs there are v- and v+; the ball-centre height there is the bounce
//! plane (table top + radius) of the data's frame.

use nalgebra::{Matrix6, Vector3, Vector6};

use crate::flight::{locate_root, rk4_step};
use crate::model::{from_state, to_state};
use crate::params::FlightParams;

/// An arc: state at `t0_s` under the flight model `flight` (spin-free).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arc {
    /// Reference time, s.
    pub t0_s: f64,
    /// State `(p, v)` at `t0_s`.
    pub x0: Vector6<f64>,
    /// RMS position residual of the fit, m.
    pub rms_m: f64,
    /// Samples used.
    pub used: usize,
    /// Flight model.
    pub flight: FlightParams,
}

/// Propagates a spin-free state by a signed time `dt_s` without contacts.
pub fn flight_only(x: &Vector6<f64>, dt_s: f64, flight: &FlightParams) -> Vector6<f64> {
    let n = ((dt_s.abs() / 0.002).ceil() as usize).max(1);
    let h = dt_s / n as f64;
    let mut s = to_state(x);
    for _ in 0..n {
        s = rk4_step(&s, h, flight);
    }
    from_state(&s)
}

impl Arc {
    /// State at `t_s`.
    pub fn state_at(&self, t_s: f64) -> Vector6<f64> {
        flight_only(&self.x0, t_s - self.t0_s, &self.flight)
    }
}

fn predict_positions(
    x0: &Vector6<f64>,
    t0: f64,
    ts: &[f64],
    flight: &FlightParams,
) -> Vec<Vector3<f64>> {
    let mut out = Vec::with_capacity(ts.len());
    let mut x = *x0;
    let mut t = t0;
    for &ti in ts {
        x = flight_only(&x, ti - t, flight);
        t = ti;
        out.push(Vector3::new(x[0], x[1], x[2]));
    }
    out
}

fn gauss_newton(
    t0: f64,
    ts: &[f64],
    zs: &[Vector3<f64>],
    x_init: Vector6<f64>,
    flight: &FlightParams,
) -> Option<Vector6<f64>> {
    let mut x = x_init;
    for _ in 0..8 {
        let base = predict_positions(&x, t0, ts, flight);
        let mut jtj = Matrix6::zeros();
        let mut jtr = Vector6::zeros();
        let mut cols: Vec<Vec<Vector3<f64>>> = Vec::with_capacity(6);
        for c in 0..6 {
            let e = if c < 3 { 1e-6 } else { 1e-5 };
            let mut xp = x;
            xp[c] += e;
            let pp = predict_positions(&xp, t0, ts, flight);
            cols.push(pp.iter().zip(&base).map(|(a, b)| (a - b) / e).collect());
        }
        for i in 0..ts.len() {
            let r = zs[i] - base[i];
            for a in 0..6 {
                jtr[a] += cols[a][i].dot(&r);
                for b in 0..6 {
                    jtj[(a, b)] += cols[a][i].dot(&cols[b][i]);
                }
            }
        }
        let dx = jtj.cholesky()?.solve(&jtr);
        x += dx;
        if !x.iter().all(|v| v.is_finite()) {
            return None;
        }
        if dx.norm() < 1e-9 {
            break;
        }
    }
    Some(x)
}

/// Fits an arc to samples `(ts[i], zs[i])` (at least 4), reference time `ts[0]`.
pub fn fit_arc(ts: &[f64], zs: &[[f64; 3]], flight: &FlightParams) -> Option<Arc> {
    if ts.len() < 4 || ts.len() != zs.len() {
        return None;
    }
    let t0 = ts[0];
    let zv: Vec<Vector3<f64>> = zs.iter().map(|z| Vector3::new(z[0], z[1], z[2])).collect();
    let n = ts.len() - 1;
    let dt = ts[n] - t0;
    if dt.is_nan() || dt <= 0.0 {
        return None;
    }
    // Start: chord velocity with the gravity correction.
    let v = (zv[n] - zv[0]) / dt + Vector3::new(0.0, 0.0, 0.5 * flight.g_mps2 * dt);
    let init = Vector6::new(zv[0].x, zv[0].y, zv[0].z, v.x, v.y, v.z);
    let mut x = gauss_newton(t0, ts, &zv, init, flight)?;
    let res = |x: &Vector6<f64>, ts: &[f64], zv: &[Vector3<f64>]| -> Vec<f64> {
        predict_positions(x, t0, ts, flight)
            .iter()
            .zip(zv)
            .map(|(a, b)| (a - b).norm())
            .collect()
    };
    let r = res(&x, ts, &zv);
    let mut sorted = r.clone();
    sorted.sort_by(f64::total_cmp);
    let med = sorted[sorted.len() / 2];
    let thr = (4.0 * med).max(0.005);
    let keep: Vec<usize> = (0..ts.len()).filter(|&i| r[i] <= thr).collect();
    let (mut t_used, mut z_used) = (ts.to_vec(), zv.clone());
    if keep.len() < ts.len() && keep.len() >= 4 {
        t_used = keep.iter().map(|&i| ts[i]).collect();
        z_used = keep.iter().map(|&i| zv[i]).collect();
        // Keep the reference time t0 (the first sample may have been dropped).
        if let Some(x2) = gauss_newton(t0, &t_used, &z_used, x, flight) {
            x = x2;
        }
    }
    let r2 = res(&x, &t_used, &z_used);
    let rms = (r2.iter().map(|v| v * v).sum::<f64>() / r2.len() as f64).sqrt();
    Some(Arc {
        t0_s: t0,
        x0: x,
        rms_m: rms,
        used: t_used.len(),
        flight: *flight,
    })
}

/// Effective vertical acceleration of a flight, m/s^2: the `g` that minimises the
/// RMS residual of one arc fitted to the samples (golden-section search on
/// [6, 12] m/s^2, drag as in `flight`). Below 9.802 the ball has lift (backspin
/// Magnus, which the spin-free filter model omits), above it top spin. Use a long
/// window (the whole flight before the bounce).
pub fn fit_effective_g(ts: &[f64], ps: &[[f64; 3]], flight: &FlightParams) -> Option<f64> {
    let cost = |g: f64| {
        fit_arc(
            ts,
            ps,
            &FlightParams {
                g_mps2: g,
                ..*flight
            },
        )
        .map_or(f64::INFINITY, |a| a.rms_m)
    };
    let (mut a, mut b) = (6.0f64, 12.0f64);
    let r = 0.5 * (5f64.sqrt() - 1.0);
    let (mut c, mut d) = (b - r * (b - a), a + r * (b - a));
    let (mut fc, mut fd) = (cost(c), cost(d));
    for _ in 0..30 {
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - r * (b - a);
            fc = cost(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + r * (b - a);
            fd = cost(d);
        }
    }
    let g = 0.5 * (a + b);
    cost(g).is_finite().then_some(g)
}

/// Segmentation settings.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SegmentParams {
    /// Flight model for the arcs (drag kd, g).
    pub flight: FlightParams,
    /// Length of each arc window next to the bounce, s (0.12).
    pub window_s: f64,
    /// Minimum samples per side (5).
    pub min_samples: usize,
    /// Minimum fall/rise speed around the bounce, m/s (0.5).
    pub min_vz_mps: f64,
    /// A time gap longer than this ends the first flight, s (0.1).
    pub max_gap_s: f64,
    /// A jump between consecutive samples longer than this ends the first flight, m (0.3).
    pub max_jump_m: f64,
}

impl Default for SegmentParams {
    fn default() -> Self {
        Self {
            flight: FlightParams::default(),
            window_s: 0.12,
            min_samples: 5,
            min_vz_mps: 0.5,
            max_gap_s: 0.1,
            max_jump_m: 0.3,
        }
    }
}

/// The bounce of one trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounce {
    /// Impact time, s (trajectory clock).
    pub t_s: f64,
    /// Ball centre at impact, m.
    pub p_m: Vector3<f64>,
    /// Velocity just before, m/s.
    pub v_minus: Vector3<f64>,
    /// Velocity just after, m/s.
    pub v_plus: Vector3<f64>,
    /// Arc before.
    pub before: Arc,
    /// Arc after.
    pub after: Arc,
    /// Index of the last sample before the bounce.
    pub last_before: usize,
    /// Index of the first sample after the bounce.
    pub first_after: usize,
    /// End (exclusive) of the first flight (before a gap, jump or return).
    pub flight_end: usize,
    /// Mismatch of the two arcs' positions at the impact time, m.
    pub mismatch_m: f64,
}

/// End (exclusive) of the first continuous flight: stops at a gap, a jump, or
/// where the horizontal motion reverses (a racket return).
pub fn first_flight_end(ts: &[f64], ps: &[[f64; 3]], sp: &SegmentParams) -> usize {
    let n = ts.len();
    let mut heading: Option<(f64, f64)> = None;
    for i in 1..n {
        let d = [
            ps[i][0] - ps[i - 1][0],
            ps[i][1] - ps[i - 1][1],
            ps[i][2] - ps[i - 1][2],
        ];
        let jump = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        if ts[i] - ts[i - 1] > sp.max_gap_s || jump > sp.max_jump_m {
            return i;
        }
        if i >= 6 {
            let h = (ps[i][0] - ps[i - 6][0], ps[i][1] - ps[i - 6][1]);
            match heading {
                None => heading = Some(h),
                Some(h0) => {
                    if h.0 * h0.0 + h.1 * h0.1 < 0.0 {
                        return i - 3;
                    }
                }
            }
        }
    }
    n
}

/// Finds the first table bounce of a trajectory and fits the arcs around it.
pub fn find_bounce(ts: &[f64], ps: &[[f64; 3]], sp: &SegmentParams) -> Option<Bounce> {
    let end = first_flight_end(ts, ps, sp);
    let z = |i: usize| ps[i][2];
    let k = 3usize;
    if end < 2 * k + 2 {
        return None;
    }
    for i in k..end - k {
        if !(z(i) <= z(i - 1) && z(i) <= z(i + 1)) {
            continue;
        }
        let fall = (z(i - k) - z(i - 1)) / (ts[i - 1] - ts[i - k]);
        let rise = (z(i + k) - z(i + 1)) / (ts[i + k] - ts[i + 1]);
        if fall < sp.min_vz_mps || rise < sp.min_vz_mps {
            continue;
        }
        // Leave out the minimum sample (it may be during contact).
        let last_before = i - 1;
        let first_after = i + 1;
        let b0 = (0..=last_before)
            .find(|&j| ts[j] >= ts[last_before] - sp.window_s)
            .unwrap_or(0);
        let a1 = (first_after..end)
            .rev()
            .find(|&j| ts[j] <= ts[first_after] + sp.window_s)
            .unwrap_or(first_after);
        if last_before + 1 - b0 < sp.min_samples || a1 + 1 - first_after < sp.min_samples {
            return None;
        }
        let before = fit_arc(&ts[b0..=last_before], &ps[b0..=last_before], &sp.flight)?;
        let after = fit_arc(&ts[first_after..=a1], &ps[first_after..=a1], &sp.flight)?;
        let gap = |t: f64| before.state_at(t)[2] - after.state_at(t)[2];
        let (lo, hi) = (ts[last_before], ts[first_after]);
        let (glo, ghi) = (gap(lo), gap(hi));
        let t_b = if glo > 0.0 && ghi < 0.0 {
            locate_root(gap, lo, hi, glo, ghi, 1e-7)
        } else {
            // Arcs do not cross inside the gap: take the sample of the minimum.
            ts[i]
        };
        let xb = before.state_at(t_b);
        let xa = after.state_at(t_b);
        let pb = Vector3::new(xb[0], xb[1], xb[2]);
        let pa = Vector3::new(xa[0], xa[1], xa[2]);
        return Some(Bounce {
            t_s: t_b,
            p_m: 0.5 * (pb + pa),
            v_minus: Vector3::new(xb[3], xb[4], xb[5]),
            v_plus: Vector3::new(xa[3], xa[4], xa[5]),
            before,
            after,
            last_before,
            first_after,
            flight_end: end,
            mismatch_m: (pb - pa).norm(),
        });
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contact::{ContactParams, World};
    use crate::flight::BallState;
    use crate::params::{ImpactModel, TableGeometry};

    #[test]
    fn finds_the_simulated_bounce_and_its_velocities() {
        let flight = FlightParams::default();
        let world = World {
            flight,
            table: TableGeometry::default(),
            contacts: ContactParams::table_only(ImpactModel::default()),
            racket: None,
        };
        let s0 = BallState::new(Vector3::new(0.1, 2.6, 1.2), Vector3::new(0.2, -4.0, 0.8));
        let (samples, events) = world.propagate(&s0, 0.0, 0.9, 1.0 / 180.0, false);
        let ts: Vec<f64> = samples.iter().map(|s| s.0).collect();
        let ps: Vec<[f64; 3]> = samples
            .iter()
            .map(|s| [s.1.p.x, s.1.p.y, s.1.p.z])
            .collect();
        let b = find_bounce(&ts, &ps, &SegmentParams::default()).unwrap();
        let e = events[0];
        assert!((b.t_s - e.t_s).abs() < 1e-5, "{} vs {}", b.t_s, e.t_s);
        assert!((b.v_minus - e.before.v).norm() < 1e-4);
        assert!((b.v_plus - e.after.v).norm() < 1e-4);
        assert!((b.p_m.z - 0.795).abs() < 1e-5);
    }
}
