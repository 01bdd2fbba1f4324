//! Hit selection: where on the predicted flight the racket meets the ball. The online
//! planner (`lbic-runtime`'s `PlanningComponent::hit_on_flight`, 30 Hz) and the label
//! sources (`lbic-experiments`' launcher references) call this one function.
//!
//! Input: the apex after the bounce (point m, horizontal velocity m/s; world frame) and
//! the [`HitSelection`] (the return window in q0, the reach bound, the largest shift along
//! the flight, the shoulder and gravity). Output: the hit point (world, m) and its time
//! relative to the apex (s; negative: before the apex).
//!
//! The flight near the apex is the drag-free parabola
//! `p(d) = apex + v_apex d - (0, 0, g d^2 / 2)`, `q0(d) = atan2(p_y - s_y, p_x - s_x)`,
//! `r(d) = |p(d) - s|` (s: the shoulder). The apex itself is taken when it lies inside the
//! window and within the reach bound; else the smallest `|d|` on a 1 ms grid over
//! `[-max, max]` with `q0(d)` in the window and `r(d) <= r_max`, its edge refined by
//! bisection (so the hit lies exactly on the window's edge or at the reach bound). When no
//! `d` is feasible, the `d` of the grid with the least violation
//! `r(d) e_q(d) + max(0, r(d) - r_max)` (`e_q`: q0's distance from the window, rad; the
//! smaller `|d|` on ties) is taken, and a point still beyond `r_max` is pulled towards the
//! shoulder onto it: the blade centre then meets the ball up to `r - r_max` along the
//! forearm, inside the blade's 0.094 m half-height. Drag is neglected:
//! `kd v^2 = 0.1062 x 1.5^2 = 0.24 m/s^2` at the apex speed moves the ball by
//! `0.24 x 0.1^2 / 2 = 1.2 mm` over 0.1 s.

/// The settings of the hit selection (module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HitSelection {
    /// Return window of the hit in q0, rad (`[lo, hi]`).
    pub q0_window_rad: [f64; 2],
    /// Largest shift of the hit from the apex along the flight, s (0: the apex).
    pub max_hit_shift_s: f64,
    /// Largest distance of the hit from the shoulder, m.
    pub max_hit_distance_m: f64,
    /// The shoulder, world frame, m.
    pub shoulder_m: [f64; 3],
    /// Gravity, m/s^2.
    pub g_mps2: f64,
}

/// Grid of the scan along the flight, s.
const GRID_S: f64 = 1e-3;

impl HitSelection {
    /// The hit for the apex `apex_m` (m) with horizontal velocity `apex_v_mps` (m/s; its
    /// z is not used): (point, world m; time from the apex, s).
    pub fn hit(&self, apex_m: &[f64; 3], apex_v_mps: &[f64; 3]) -> ([f64; 3], f64) {
        let g = self.g_mps2;
        let (a, v) = (apex_m, apex_v_mps);
        let s = self.shoulder_m;
        let at = |d: f64| [a[0] + v[0] * d, a[1] + v[1] * d, a[2] - 0.5 * g * d * d];
        let [lo, hi] = self.q0_window_rad;
        let r_max = self.max_hit_distance_m;
        // Violation of the window (as an arc at the hit's distance) and of the reach, m.
        let violation = |d: f64| {
            let p = at(d);
            let q = (p[1] - s[1]).atan2(p[0] - s[0]);
            let r = dist(&p, &s);
            r * (lo - q).max(q - hi).max(0.0) + (r - r_max).max(0.0)
        };
        let feasible = |d: f64| violation(d) <= 0.0;
        let max = self.max_hit_shift_s;
        let steps = (max / GRID_S).floor() as usize;
        let (mut best_d, mut best_v) = (0.0, violation(0.0));
        if best_v > 0.0 {
            'scan: for k in 1..=steps {
                for sign in [1.0, -1.0] {
                    let d1 = sign * k as f64 * GRID_S;
                    let v1 = violation(d1);
                    if v1 < best_v {
                        (best_d, best_v) = (d1, v1);
                    }
                    if v1 > 0.0 {
                        continue;
                    }
                    // The edge between the infeasible grid point before and d1.
                    let (mut x0, mut x1) = (d1 - sign * GRID_S, d1);
                    for _ in 0..40 {
                        let m = 0.5 * (x0 + x1);
                        if feasible(m) {
                            x1 = m;
                        } else {
                            x0 = m;
                        }
                    }
                    best_d = x1;
                    break 'scan;
                }
            }
        }
        let mut p = at(best_d);
        let r = dist(&p, &s);
        if r > r_max {
            for (pk, sk) in p.iter_mut().zip(s) {
                *pk = sk + (*pk - sk) * r_max / r;
            }
        }
        (p, best_d)
    }
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sel() -> HitSelection {
        HitSelection {
            q0_window_rad: [-4f64.to_radians(), 22f64.to_radians()],
            max_hit_shift_s: 0.1,
            max_hit_distance_m: 0.72,
            shoulder_m: [0.0, 0.0, 1.21],
            g_mps2: 9.802,
        }
    }

    /// An apex inside the window and the reach is hit where it is; one beyond the window
    /// is hit on the window's edge, on the parabola through the apex, earlier in time.
    #[test]
    fn the_hit_is_the_apex_or_the_window_edge_on_its_parabola() {
        let h = sel();
        let inside = [0.6, 0.1, 1.1];
        assert_eq!(h.hit(&inside, &[0.0, -1.5, 0.0]), (inside, 0.0));
        // q0 = 30 deg at 0.6 m; the ball flies towards -y, so the window is reached later.
        let q = 30f64.to_radians();
        let apex = [0.6 * q.cos(), 0.6 * q.sin(), 1.1];
        let v = [0.0, -1.5, 0.0];
        let (p, d) = h.hit(&apex, &v);
        assert!(d > 0.0 && d <= 0.1, "{d}");
        let q_hit = (p[1] - h.shoulder_m[1]).atan2(p[0] - h.shoulder_m[0]);
        assert!(
            (q_hit - h.q0_window_rad[1]).abs() < 1e-9,
            "{}",
            q_hit.to_degrees()
        );
        let on_flight = [
            apex[0] + v[0] * d,
            apex[1] + v[1] * d,
            apex[2] - 0.5 * h.g_mps2 * d * d,
        ];
        assert!(dist(&p, &on_flight) < 1e-12);
        // Without a shift the apex is kept even outside the window.
        let fixed = HitSelection {
            max_hit_shift_s: 0.0,
            ..h
        };
        assert_eq!(fixed.hit(&apex, &v), (apex, 0.0));
    }

    /// A point out of reach along the whole shifted flight is pulled onto the reach bound
    /// along the line to the shoulder.
    #[test]
    fn a_point_out_of_reach_is_pulled_onto_the_bound() {
        let h = sel();
        let apex = [0.95, 0.05, 1.21];
        let (p, d) = h.hit(&apex, &[0.0, -0.2, 0.0]);
        assert!(d.abs() <= 0.1);
        assert!((dist(&p, &h.shoulder_m) - h.max_hit_distance_m).abs() < 1e-12);
    }
}
