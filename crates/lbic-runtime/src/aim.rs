//! Aiming the return (planning, 30 Hz): the DoF3 roll of the blade that sends the ball to
//! a chosen depth on the opponent's half, from a forecast of the hit and the flight after
//! it.
//!
//! For a planned hit at `p` (world, m) and time `t_hit`, with the predicted ball velocity
//! there `v_b` and the plan's racket velocity `v_r = sign v_hit (-sin q0, cos q0, 0)`:
//! 1. the blade normal `n(phi)` for the joint angles `IK(p)` and the roll `phi` about the
//!    forearm (lbic-arm's [`Racket::pose`]);
//! 2. the racket law of the simulated world, [`lbic_ball::contact::racket_response`]
//!    (`u = v_b - v_r`, `u_n+ = -e u_n`, `u_t+ = (1 - mu) u_t`, `v+ = v_r + u+`) with this
//!    module's restitution and friction;
//! 3. the flight from `p` with `v+` and the ball's spin `w` (the racket leaves it as it is;
//!    gravity, drag and the Magnus force `km (w x v)`; RK4 at 5 ms) to the first crossing
//!    of the table plane `z = top + radius`, checking the net plane on the way.
//!
//! The spin `w` is the predictor's estimate at the hit when it has one (the spin model,
//! `PredictionMsg::spin_known`: the spin the physical bounce leaves, in the scene's flight
//! model), else the fixed assumption `spin_radps` (the linear-Gamma EKF estimates no spin);
//! the `*_spinning` functions take it, the others use `spin_radps`.
//!
//! The roll is the centre of the longest run of a grid over `roll_range_rad` (0.01 rad
//! steps) whose forecast returns clear the net and land on the opponent's half: the roll
//! farthest from both failures (into the net, beyond the end). The run is narrow (0.11 rad
//! for the hit of this module's test, 5 m/s, the return leaving at about 8 m/s), so aiming
//! at its centre rather than at a depth keeps the most margin for the errors of the hit.

use lbic_ball::flight::{BallState, rk4_step};

use crate::scene::LoopScene;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Parameters of the return aim.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReturnAim {
    /// Choose the roll by the forecast (true, the default) or by the fall-speed rule
    /// `roll_per_fall_rad_s_per_m` (false).
    pub enabled: bool,
    /// Rolls searched (total, about the forearm), rad ([-0.2, 0.6]).
    pub roll_range_rad: [f64; 2],
    /// Racket restitution of the forecast (0.78, FACTS).
    pub racket_restitution: f64,
    /// Racket tangential friction of the forecast (fraction of the tangential relative
    /// velocity removed; 0.3).
    pub racket_friction: f64,
    /// Spin of the returned ball assumed by the forecast when the predictor gives none,
    /// world, rad/s ([-64, 0, 0]: the default launcher's nominal backspin, -80 rad/s about
    /// x, times the table bounce's `spin_keep` 0.8; the racket leaves the spin as it is).
    /// The linear-Gamma filter does not estimate spin (the paper neglects it in the
    /// prediction); after the racket reverses the flight, this backspin pushes the return
    /// down by `km |w x v|`, about 3 m/s^2 at 8 m/s, which sends forecasts without it into
    /// the net. With the spin predictor the estimated spin replaces it.
    pub spin_radps: [f64; 3],
}

impl Default for ReturnAim {
    fn default() -> Self {
        Self {
            enabled: true,
            roll_range_rad: [-0.2, 0.6],
            racket_restitution: 0.78,
            racket_friction: 0.3,
            spin_radps: [-64.0, 0.0, 0.0],
        }
    }
}

/// Where a forecast return first comes down to the table plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Landing {
    /// Landing point (x, y), m.
    pub xy_m: [f64; 2],
    /// Time of flight from the hit, s.
    pub flight_s: f64,
    /// Whether the ball passed over the net (or never reached the net plane).
    pub clears_net: bool,
    /// Whether the landing point lies on the opponent's half of the table.
    pub on_far_half: bool,
}

/// Longest forecast flight, s.
const MAX_FLIGHT_S: f64 = 2.0;
/// Forecast integration step, s.
const STEP_S: f64 = 0.005;
/// Roll grid step, rad.
const ROLL_STEP_RAD: f64 = 0.01;

impl ReturnAim {
    /// Checks the fields.
    pub fn validate(&self) -> Result<(), (&'static str, f64, &'static str)> {
        let [lo, hi] = self.roll_range_rad;
        if !(lo.is_finite() && hi.is_finite() && lo <= hi && lo >= -1.5 && hi <= 1.5) {
            return Err((
                "aim.roll_range_rad",
                lo,
                "finite, lower <= upper, within +-1.5 rad",
            ));
        }
        for (f, v) in [
            ("aim.racket_restitution", self.racket_restitution),
            ("aim.racket_friction", self.racket_friction),
        ] {
            if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                return Err((f, v, "in [0, 1]"));
            }
        }
        if let Some(w) = self.spin_radps.iter().find(|w| !w.is_finite()) {
            return Err(("aim.spin_radps", *w, "finite"));
        }
        Ok(())
    }

    /// The ball's velocity just after the racket: `v_r + u+` of the module's law, for the
    /// blade normal `n` (unit), the ball's velocity `v_b` and the racket's `v_r`, m/s.
    pub fn after_racket(&self, n: &[f64; 3], v_b: &[f64; 3], v_r: &[f64; 3]) -> [f64; 3] {
        let v = lbic_ball::contact::racket_response(
            &Vector3::from(*n),
            &Vector3::from(*v_b),
            &Vector3::from(*v_r),
            self.racket_restitution,
            self.racket_friction,
        );
        [v.x, v.y, v.z]
    }

    /// The flight from `p` with velocity `v` and the spin `spin_radps` to the table plane,
    /// in the scene's flight model, over its table and net. `None` when it does not come
    /// down within 2 s.
    pub fn landing(&self, scene: &LoopScene, p: &[f64; 3], v: &[f64; 3]) -> Option<Landing> {
        self.landing_spinning(scene, p, v, &self.spin_radps)
    }

    /// [`Self::landing`] with the spin `w` (world, rad/s) instead of `spin_radps`.
    pub fn landing_spinning(
        &self,
        scene: &LoopScene,
        p: &[f64; 3],
        v: &[f64; 3],
        w: &[f64; 3],
    ) -> Option<Landing> {
        let (t, flight) = (&scene.table, &scene.flight);
        let z_land = t.top_z_m + flight.radius_m;
        let net_y = t.center_xy_m[1];
        let net_top = t.top_z_m + t.net_height_m + flight.radius_m;
        let mut s = BallState {
            p: Vector3::new(p[0], p[1], p[2]),
            v: Vector3::new(v[0], v[1], v[2]),
            w: Vector3::new(w[0], w[1], w[2]),
        };
        let mut clears_net = true;
        let mut time = 0.0;
        while time < MAX_FLIGHT_S {
            let next = rk4_step(&s, STEP_S, flight);
            if (s.p.y - net_y) * (next.p.y - net_y) <= 0.0 && next.p.y != s.p.y {
                let f = (net_y - s.p.y) / (next.p.y - s.p.y);
                if s.p.z + f * (next.p.z - s.p.z) < net_top {
                    clears_net = false;
                }
            }
            if next.p.z <= z_land && next.v.z < 0.0 {
                let f = (s.p.z - z_land) / (s.p.z - next.p.z);
                let x = s.p.x + f * (next.p.x - s.p.x);
                let y = s.p.y + f * (next.p.y - s.p.y);
                let half_w = 0.5 * t.width_m;
                let far_end = t.center_xy_m[1] + 0.5 * t.length_m;
                let on_far_half = clears_net
                    && y > net_y
                    && y <= far_end
                    && (x - t.center_xy_m[0]).abs() <= half_w;
                return Some(Landing {
                    xy_m: [x, y],
                    flight_s: time + f * STEP_S,
                    clears_net,
                    on_far_half,
                });
            }
            s = next;
            time += STEP_S;
        }
        None
    }

    /// The forecast landing of a hit at `p` with the ball's velocity `v_b`, the racket's
    /// velocity `v_r` and the total roll `roll` (rad). `None`: `p` out of reach or no
    /// landing. The roll is measured from the rest angle of DoF3; the arm, its racket, the
    /// table and the flight are the scene's.
    pub fn forecast(
        &self,
        scene: &LoopScene,
        p: &[f64; 3],
        v_b: &[f64; 3],
        v_r: &[f64; 3],
        roll: f64,
    ) -> Option<Landing> {
        self.forecast_spinning(scene, p, v_b, v_r, &self.spin_radps, roll)
    }

    /// [`Self::forecast`] for a ball with the spin `w` at the hit (world, rad/s).
    pub fn forecast_spinning(
        &self,
        scene: &LoopScene,
        p: &[f64; 3],
        v_b: &[f64; 3],
        v_r: &[f64; 3],
        w: &[f64; 3],
        roll: f64,
    ) -> Option<Landing> {
        let arm = &scene.arm;
        let q = arm.geometry.ik_world(p).ok()?;
        let n = arm
            .racket
            .pose(&arm.geometry, &[q[0], q[1], q[2], arm.rest_q_rad[3] + roll])
            .normal;
        let v = self.after_racket(&n, v_b, v_r);
        self.landing_spinning(scene, p, &v, w)
    }

    /// The total roll for a hit (see the module doc) and its forecast landing; `None` when
    /// no roll of the range returns the ball onto the opponent's half.
    pub fn best_roll(
        &self,
        scene: &LoopScene,
        p: &[f64; 3],
        v_b: &[f64; 3],
        v_r: &[f64; 3],
    ) -> Option<(f64, Landing)> {
        self.best_roll_spinning(scene, p, v_b, v_r, &self.spin_radps)
    }

    /// [`Self::best_roll`] for a ball with the spin `w` at the hit (world, rad/s).
    pub fn best_roll_spinning(
        &self,
        scene: &LoopScene,
        p: &[f64; 3],
        v_b: &[f64; 3],
        v_r: &[f64; 3],
        w: &[f64; 3],
    ) -> Option<(f64, Landing)> {
        let [lo, hi] = self.roll_range_rad;
        let n = ((hi - lo) / ROLL_STEP_RAD).round() as usize;
        let roll = |k: usize| lo + k as f64 * ROLL_STEP_RAD;
        let good: Vec<bool> = (0..=n)
            .map(|k| {
                self.forecast_spinning(scene, p, v_b, v_r, w, roll(k))
                    .is_some_and(|l| l.on_far_half)
            })
            .collect();
        // The longest run of good rolls: (start, length).
        let (mut best, mut start) = ((0, 0), None);
        for (k, &g) in good.iter().chain([false].iter()).enumerate() {
            match (g, start) {
                (true, None) => start = Some(k),
                (false, Some(s0)) => {
                    if k - s0 > best.1 {
                        best = (s0, k - s0);
                    }
                    start = None;
                }
                _ => {}
            }
        }
        if best.1 == 0 {
            return None;
        }
        let r = lo + (best.0 as f64 + 0.5 * (best.1 - 1) as f64) * ROLL_STEP_RAD;
        let l = self.forecast_spinning(scene, p, v_b, v_r, w, r)?;
        Some((r, l))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use lbic_ball::FlightParams;

    #[test]
    fn the_racket_law_reflects_the_normal_and_damps_the_tangent() {
        let aim = ReturnAim::default();
        // Racket at rest, normal +y: a ball at (1, -2, 0) leaves at (0.7, 1.56, 0).
        let v = aim.after_racket(&[0.0, 1.0, 0.0], &[1.0, -2.0, 0.0], &[0.0; 3]);
        assert!((v[0] - 0.7).abs() < 1e-12 && (v[1] - 1.56).abs() < 1e-12 && v[2] == 0.0);
        // A moving racket: the same law in its frame (relative -2 - 5 = -7 -> +5.46, + 5).
        let v = aim.after_racket(&[0.0, 1.0, 0.0], &[0.0, -2.0, 0.0], &[0.0, 5.0, 0.0]);
        assert!((v[1] - (5.0 + 0.78 * 7.0)).abs() < 1e-12);
    }

    #[test]
    fn a_vacuum_flight_lands_where_the_parabola_does() {
        let aim = ReturnAim::default();
        let flight = FlightParams {
            kd_per_m: 0.0,
            km: 0.0,
            spin_decay_per_s: 0.0,
            ..FlightParams::default()
        };
        let scene = LoopScene {
            flight,
            ..LoopScene::default()
        };
        let (p, v) = ([0.4, 0.3, 1.1], [0.0, 4.0, 1.5]);
        let l = aim.landing(&scene, &p, &v).unwrap();
        let g = flight.g_mps2;
        let dz = p[2] - (scene.table.top_z_m + flight.radius_m);
        let t = (v[2] + (v[2] * v[2] + 2.0 * g * dz).sqrt()) / g;
        // Linear interpolation inside the last 5 ms step: about g dt^2 / 8 = 3e-5 m in z.
        assert!((l.flight_s - t).abs() < 1e-4, "{} vs {t}", l.flight_s);
        assert!((l.xy_m[1] - (p[1] + v[1] * t)).abs() < 5e-4);
        // Apex 1.1 + 1.5^2 / 2g = 1.215 m at y = 0.91, over the net (top 0.9475 + r).
        assert!(l.clears_net && l.on_far_half, "{l:?}");
        // Flat and slow: into the net.
        let low = aim
            .landing(&scene, &[0.4, 0.3, 0.95], &[0.0, 3.0, -0.5])
            .unwrap();
        assert!(!low.on_far_half);
    }

    #[test]
    fn the_best_roll_is_the_centre_of_the_rolls_that_return_the_ball() {
        let aim = ReturnAim::default();
        let scene = LoopScene::default();
        let geom = scene.arm.geometry;
        // A hit in front of the shoulder, ball falling slowly towards the robot.
        let p = [0.6, 0.1, 1.05];
        let q0 = (p[1] - geom.shoulder_in_world_m[1]).atan2(p[0] - geom.shoulder_in_world_m[0]);
        let v_r = [-5.0 * q0.sin(), 5.0 * q0.cos(), 0.0];
        let v_b = [0.0, -3.5, -0.5];
        let good = |r: f64| {
            aim.forecast(&scene, &p, &v_b, &v_r, r)
                .is_some_and(|l| l.on_far_half)
        };
        let (roll, l) = aim.best_roll(&scene, &p, &v_b, &v_r).unwrap();
        assert!(l.on_far_half, "{l:?}");
        // Walk out from the chosen roll to both failures: equally far (within a grid step).
        let walk = |dir: f64| {
            let mut k = 0;
            while good(roll + dir * (k + 1) as f64 * 0.001) {
                k += 1;
            }
            k as f64 * 0.001
        };
        let (down, up) = (walk(-1.0), walk(1.0));
        assert!(down > 0.02 && up > 0.02, "margins {down} / {up}");
        assert!((down - up).abs() <= 0.011, "margins {down} / {up}");
        // Below the run the ball goes into the net, above it beyond the end.
        let low = aim
            .forecast(&scene, &p, &v_b, &v_r, roll - down - 0.01)
            .unwrap();
        let high = aim
            .forecast(&scene, &p, &v_b, &v_r, roll + up + 0.01)
            .unwrap();
        assert!(!low.clears_net || low.xy_m[1] < 1.57, "{low:?}");
        assert!(high.clears_net && high.xy_m[1] > 2.94, "{high:?}");
        // A ball nothing can return (the racket moving away from the net): none.
        let back = [-v_r[0], -v_r[1], 0.0];
        assert!(aim.best_roll(&scene, &p, &[0.0, 3.0, 0.0], &back).is_none());
    }

    /// The landing of the forecast's hit simulated directly: the ball at `p` meets a
    /// blade moving at `v_r` with the normal of the forecast's roll in the contact world
    /// of `lbic_ball::contact` (racket law, flight with the spin `w`, event location),
    /// over a table as the scene's but 20 m long, so that long returns still come down on
    /// its plane. The first table contact's (x, y) and whether the net was touched.
    fn direct_landing(
        scene: &LoopScene,
        aim: &ReturnAim,
        p: &[f64; 3],
        v_b: &[f64; 3],
        v_r: &[f64; 3],
        w: &[f64; 3],
        roll: f64,
    ) -> ([f64; 2], bool) {
        use lbic_ball::contact::{ContactKind, ContactParams, LinearRacket, RacketPose, World};
        let arm = &scene.arm;
        let q = arm.geometry.ik_world(p).unwrap();
        let blade = arm
            .racket
            .pose(&arm.geometry, &[q[0], q[1], q[2], arm.rest_q_rad[3] + roll]);
        let n = Vector3::from(blade.normal);
        let (vb, vr) = (Vector3::from(*v_b), Vector3::from(*v_r));
        // The blade on the side the ball moves to, 1 um beyond touching.
        let side = (vb - vr).dot(&n).signum();
        let r = scene.flight.radius_m;
        let racket = LinearRacket {
            pose0: RacketPose {
                center: Vector3::from(*p) + n * (side * (r + 1e-6)),
                normal: n,
                long_axis: Vector3::from(blade.axis),
                half_long_m: 0.5,
                half_short_m: 0.5,
                velocity: vr,
            },
            t0_s: 0.0,
        };
        let mut table = scene.table;
        table.length_m = 20.0;
        let world = World {
            flight: scene.flight,
            table,
            contacts: ContactParams {
                racket_restitution: aim.racket_restitution,
                racket_friction: aim.racket_friction,
                ..ContactParams::default()
            },
            racket: Some(&racket),
        };
        let s0 = BallState {
            p: Vector3::from(*p),
            v: vb,
            w: Vector3::from(*w),
        };
        let (_, events) = world.propagate(&s0, 0.0, 2.0, 0.001, true);
        assert_eq!(events[0].kind, ContactKind::Racket, "{events:?}");
        let net = events.iter().any(|e| e.kind == ContactKind::Net);
        let land = events
            .iter()
            .find(|e| e.kind == ContactKind::Table)
            .expect("a table contact");
        ([land.before.p.x, land.before.p.y], net)
    }

    /// The forecast with the ball's spin lands where the direct simulation of the racket
    /// law and the flight lands it (within 2 mm, for the true spin and its opposite over
    /// the rolls that return it); a topspin ball forecast with the opposite spin (the
    /// linear predictor's fixed backspin assumption, mirrored) lands short of the truth by
    /// the amount the two direct simulations differ, over 0.2 m; the roll aimed with the
    /// true spin returns the ball in the direct simulation, the roll aimed with the wrong
    /// sign sends it beyond the end.
    #[test]
    fn the_forecast_with_the_balls_spin_matches_a_direct_simulation() {
        let scene = LoopScene::default();
        let geom = scene.arm.geometry;
        let p = [0.6, 0.1, 1.05];
        let q0 = (p[1] - geom.shoulder_in_world_m[1]).atan2(p[0] - geom.shoulder_in_world_m[0]);
        let v_r = [-5.0 * q0.sin(), 5.0 * q0.cos(), 0.0];
        let v_b = [0.0, -3.5, -0.5];
        // Topspin of a ball flying along -y: +x (the default assumption is -64 about x).
        let top = [64.0, 0.0, 0.0];
        let back = [-64.0, 0.0, 0.0];
        let aim = ReturnAim {
            spin_radps: back,
            ..ReturnAim::default()
        };
        let far_end = scene.table.center_xy_m[1] + 0.5 * scene.table.length_m;
        let (roll_top, l_top) = aim
            .best_roll_spinning(&scene, &p, &v_b, &v_r, &top)
            .unwrap();
        let (roll_back, _) = aim.best_roll(&scene, &p, &v_b, &v_r).unwrap();
        assert_eq!(
            aim.best_roll(&scene, &p, &v_b, &v_r),
            aim.best_roll_spinning(&scene, &p, &v_b, &v_r, &back)
        );
        assert!(l_top.on_far_half);
        let mut compared = 0;
        let rolls = (-3..=8).map(|k| roll_top + 0.01 * k as f64);
        for roll in rolls.chain([roll_back]) {
            let mut landed = Vec::new();
            for w in [top, back] {
                let f = aim
                    .forecast_spinning(&scene, &p, &v_b, &v_r, &w, roll)
                    .unwrap();
                let (d, net) = direct_landing(&scene, &aim, &p, &v_b, &v_r, &w, roll);
                // The aim is conservative at the net: its ball clears only with its whole
                // radius above the net's top (the contact world's net stops the ball's
                // centre only), so a ball the world stops is never forecast clear.
                assert!(!net || !f.clears_net, "roll {roll}, spin {w:?}");
                if !f.clears_net {
                    continue;
                }
                let e = ((f.xy_m[0] - d[0]).powi(2) + (f.xy_m[1] - d[1]).powi(2)).sqrt();
                assert!(e < 0.002, "roll {roll}, spin {w:?}: {f:?} vs {d:?}");
                compared += 1;
                landed.push((f.xy_m[1], d[1]));
            }
            // The miss of the wrong sign, forecast and simulated.
            if let [(f_top, d_top), (f_back, d_back)] = landed[..] {
                let miss = f_top - f_back;
                assert!(miss > 0.2, "roll {roll}: miss {miss} m");
                assert!(((d_top - d_back) - miss).abs() < 0.003, "roll {roll}");
            }
        }
        assert!(compared >= 12, "{compared} landings compared");
        // Aimed with the true spin: returned; aimed with the wrong sign: beyond the end.
        let (d, net) = direct_landing(&scene, &aim, &p, &v_b, &v_r, &top, roll_top);
        assert!(!net && d[1] > scene.net_y_m() && d[1] <= far_end, "{d:?}");
        let (d, _) = direct_landing(&scene, &aim, &p, &v_b, &v_r, &top, roll_back);
        assert!(d[1] > far_end, "the wrong sign's roll: {d:?}");
    }
}
