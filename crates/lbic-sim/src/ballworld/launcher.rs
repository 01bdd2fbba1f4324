//! A seeded ball launcher: launch states drawn around a nominal setting.
//!
//! `p0 ~ N(position_m, diag(position_sd_m^2))`, `v0 ~ N(velocity_mps, diag(velocity_sd_mps^2))`,
//! `w0 ~ N(spin_radps, diag(spin_sd_radps^2))`, world frame, launch at t = 0.
//!
//! Nominal setting (world frame: launcher just beyond the far end of the table,
//! (0.6, 3.0, 0.85) m, shooting towards -y at (0, -4.7, 2.6) m/s) chosen so that with
//! the lab's ball model the balls bounce on the robot's half (298 of 300; the recorded
//! spread puts the last ones before the near edge) and the apex after the bounce comes
//! 0.82-0.94 s after launch (10-90 %, median 0.88), 0.06-0.19 m below the shoulder
//! (0, 0, 1.21), 0.38-0.83 m from it (99 % within 0.79), in front of the arm (q0 = 0
//! points along +x) at q0 -22..+42 deg, mean (0.57, 0.15, 1.09) m; 59 % of the apexes lie
//! in the planner's return window q0 -4..+22 deg, the others are hit up to 0.1 s earlier or
//! later on their flight (`cargo run --release -p lbic-sim --example launcher_stats`).
//! FACTS gives T1 0.85-0.96 s, 0.09-0.19 m below the shoulder, 0.5-0.9 m from it and q0
//! -33..+30 deg for the paper's 43 balls, and the robot_ball_2022 logs show the
//! hits at x 0.6-0.7 m, y 0.2-0.35 m (q0 +10..+25 deg). Centring q0 on 0 as the paper's
//! points are would put the apex at y about 0 and the bounce of many balls of the recorded
//! spread before the table's near edge (y = 0.2): the setting trades the paper's q0 range
//! for balls that land on the table, as the logged hits do. Checked by
//! the tests of this module. The spreads are those of the recorded launchers, from the
//! `launcher_spread` example of lbic-ball (a drag-model arc fitted to the first
//! 0.1 s of every trajectory in the shared data folder (`../shared/data`); within-set standard deviations
//! of the fitted initial velocity, m/s): launcher_2019 ball_gun_pos_1..3
//! (0.07-0.08, 0.10-0.17, 0.13-0.16), new_ball_gun (0.04, 0.25, 0.41),
//! robot_ball_2022 (0.06, 0.20, 0.32), aimy_2023 per setting (0.05-0.10 lateral
//! and along-flight, 0.13-0.22 vertical); first-detection positions vary by
//! 0.01-0.02 m (lateral and vertical). Defaults: the launcher_2019 sets, velocity
//! sd (0.07, 0.15, 0.13) m/s, position sd 0.01 m. Spin is not observed in the data;
//! a moderate backspin with 20 % spread is assumed.

use lbic_ball::{BallState, ParamError};
use nalgebra::Vector3;
use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// Launcher parameters (world frame, SI units).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LauncherParams {
    /// Nominal launch position, m.
    pub position_m: [f64; 3],
    /// Per-axis standard deviation of the launch position, m.
    pub position_sd_m: [f64; 3],
    /// Nominal launch velocity, m/s.
    pub velocity_mps: [f64; 3],
    /// Per-axis standard deviation of the launch velocity, m/s.
    pub velocity_sd_mps: [f64; 3],
    /// Nominal spin, rad/s (backspin for flight along -y points along -x: `w x v` lifts).
    pub spin_radps: [f64; 3],
    /// Per-axis standard deviation of the spin, rad/s.
    pub spin_sd_radps: [f64; 3],
    /// Standard deviation of a random re-aim of the launcher about the vertical,
    /// rad (0: one setting, the recorded spread; see [`LauncherParams::paper_spread`]).
    /// The drawn yaw rotates the launch velocity and spin about z.
    pub aim_yaw_sd_rad: f64,
}

impl Default for LauncherParams {
    fn default() -> Self {
        Self {
            position_m: [0.6, 3.0, 0.85],
            position_sd_m: [0.01, 0.01, 0.01],
            velocity_mps: [0.0, -4.7, 2.6],
            velocity_sd_mps: [0.07, 0.15, 0.13],
            spin_radps: [-80.0, 0.0, 0.0],
            spin_sd_radps: [16.0, 5.0, 5.0],
            aim_yaw_sd_rad: 0.0,
        }
    }
}

impl LauncherParams {
    /// A launcher re-aimed between shots (yaw sd 0.06 rad) so that the apex points
    /// spread over a wider area (laterally: q0 of about -10..+60 deg over 60 balls, more
    /// distances from the shoulder, some out of reach); the other spreads are the
    /// recorded ones.
    pub fn paper_spread() -> Self {
        Self {
            aim_yaw_sd_rad: 0.06,
            ..Self::default()
        }
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), ParamError> {
        let fields: [(&'static str, &[f64; 3], bool); 6] = [
            ("launcher.position_m", &self.position_m, false),
            ("launcher.position_sd_m", &self.position_sd_m, true),
            ("launcher.velocity_mps", &self.velocity_mps, false),
            ("launcher.velocity_sd_mps", &self.velocity_sd_mps, true),
            ("launcher.spin_radps", &self.spin_radps, false),
            ("launcher.spin_sd_radps", &self.spin_sd_radps, true),
        ];
        for (field, v, sd) in fields {
            for &x in v.iter() {
                let ok = x.is_finite() && (!sd || x >= 0.0) && x.abs() < 1000.0;
                if !ok {
                    return Err(ParamError {
                        field,
                        value: x,
                        bound: if sd {
                            "finite, >= 0, < 1000"
                        } else {
                            "finite, |.| < 1000"
                        },
                    });
                }
            }
        }
        if !(self.aim_yaw_sd_rad.is_finite() && (0.0..0.5).contains(&self.aim_yaw_sd_rad)) {
            return Err(ParamError {
                field: "launcher.aim_yaw_sd_rad",
                value: self.aim_yaw_sd_rad,
                bound: "in [0, 0.5)",
            });
        }
        Ok(())
    }

    /// Draws one launch state.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> BallState {
        let draw = |m: &[f64; 3], sd: &[f64; 3], rng: &mut R| -> Vector3<f64> {
            let mut out = Vector3::new(m[0], m[1], m[2]);
            for i in 0..3 {
                if let Ok(n) = Normal::new(0.0, sd[i]) {
                    out[i] += n.sample(rng);
                }
            }
            out
        };
        let p = draw(&self.position_m, &self.position_sd_m, rng);
        let v = draw(&self.velocity_mps, &self.velocity_sd_mps, rng);
        let w = draw(&self.spin_radps, &self.spin_sd_radps, rng);
        let yaw = match Normal::new(0.0, self.aim_yaw_sd_rad) {
            Ok(n) if self.aim_yaw_sd_rad > 0.0 => n.sample(rng),
            _ => 0.0,
        };
        let r = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), yaw);
        BallState {
            p,
            v: r * v,
            w: r * w,
        }
    }
}
