//! Launcher settings calibrated from the recorded AIMY sets (the shared data folder's
//! `aimy_2023`, launcher mn5008 and the robot-side no-spin set): per setting the launch
//! speed, its spread, the spread of the launch velocity across and along the flight,
//! and the spin with its spread, as `lbic-ball`'s `launch::estimate_setting` finds them
//! (method and numbers: `docs/ball-spin.md`, "Launcher settings"; re-derived by
//! `cargo run --release -p lbic-ball --example launcher_settings` and checked by this
//! crate's test `launcher_settings_match_the_recorded_sets`).
//!
//! A setting launches as recorded: its speed, elevation and spin, from its recorded
//! height above the table's bounce plane, along -y at the default launcher's lateral
//! position; the recorded frames do not say where the table ends, so the launch point
//! is placed along the flight ([`LauncherSetting::launcher`]) so that the nominal ball
//! (mean launch, no spread) has its apex after the bounce where the default launcher's
//! nominal ball has it (the robot's hitting region). The truth of these settings flies
//! with the setting's drag, the Magnus coefficient of the table fit, and bounces with
//! the physical spin bounce (Coulomb friction and restitution of the same fit; the
//! law of `lbic_ball::spin::bounce`, which `lbic_ball::contact`'s friction table
//! implements), without per-ball jitter (the spread is in the launch).
//!
//! The default setting ([`LauncherSetting::Lab`]) is the default launcher and truth,
//! unchanged.

use lbic_ball::contact::TableBounce;
use lbic_ball::{BallState, FlightParams};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::launcher::LauncherParams;
use super::truth::{TruthParams, simulate_truth};

/// Magnus coefficient of the table fit on the backspin and topspin sets (`km`).
pub const AIMY_KM: f64 = 0.00181;
/// Table restitution of that fit.
pub const AIMY_RESTITUTION: f64 = 0.962;
/// Table friction of that fit.
pub const AIMY_FRICTION: f64 = 0.272;

/// The recorded figures of one setting (heading frame: lateral, along, vertical;
/// spin lateral > 0 is topspin).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SettingFigures {
    /// Recorded set (`aimy_2023/<name>`).
    pub set: &'static str,
    /// Arcs the estimate used.
    pub arcs: usize,
    /// Drag of the set (median of per-arc fits), 1/m.
    pub kd_per_m: f64,
    /// Launch speed mean, m/s.
    pub speed_mps: f64,
    /// Launch elevation mean, rad.
    pub elevation_rad: f64,
    /// Height of the first detection above the bounce plane (ball centre), m.
    pub launch_height_m: f64,
    /// Recorded horizontal distance from the first detection to the bounce, m.
    pub bounce_distance_m: f64,
    /// Standard deviation of the launch velocity (lateral, along, vertical), m/s.
    pub velocity_sd_mps: [f64; 3],
    /// Standard deviation of the launch position (lateral, along, vertical), m.
    pub position_sd_m: [f64; 3],
    /// Spin mean (lateral, along, vertical), rad/s.
    pub spin_radps: [f64; 3],
    /// Spin standard deviation, rad/s.
    pub spin_sd_radps: [f64; 3],
}

/// A named launcher setting.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LauncherSetting {
    /// The default launcher and truth ([`LauncherParams::default`], [`TruthParams::default`]).
    #[default]
    Lab,
    /// AIMY no spin (`no_spin_robot_simple`, wheels 1140/1140/1140 rpm).
    NoSpin,
    /// AIMY no spin at 1200 rpm (`mn5008_no_spin`; the data show some topspin).
    NoSpin1200,
    /// AIMY backspin (`mn5008_backspin`, top wheels 350, bottom 2800 rpm).
    Backspin,
    /// AIMY topspin (`mn5008_topspin`, top wheels 1800, bottom 400 rpm).
    Topspin,
}

impl LauncherSetting {
    /// Every setting.
    pub const ALL: [LauncherSetting; 5] = [
        LauncherSetting::Lab,
        LauncherSetting::NoSpin,
        LauncherSetting::NoSpin1200,
        LauncherSetting::Backspin,
        LauncherSetting::Topspin,
    ];

    /// Name (as on the command line).
    pub fn name(self) -> &'static str {
        match self {
            LauncherSetting::Lab => "lab",
            LauncherSetting::NoSpin => "no-spin",
            LauncherSetting::NoSpin1200 => "no-spin-1200",
            LauncherSetting::Backspin => "backspin",
            LauncherSetting::Topspin => "topspin",
        }
    }

    /// The recorded figures (None for [`LauncherSetting::Lab`]). Output of
    /// `examples/launcher_settings.rs` of lbic-ball on the shared data folder.
    pub fn figures(self) -> Option<SettingFigures> {
        Some(match self {
            LauncherSetting::Lab => return None,
            LauncherSetting::NoSpin => SettingFigures {
                set: "aimy_2023/no_spin_robot_simple",
                arcs: 48,
                kd_per_m: 0.0887,
                speed_mps: 4.580,
                elevation_rad: 0.4230,
                launch_height_m: 0.368,
                bounce_distance_m: 2.003,
                velocity_sd_mps: [0.042, 0.043, 0.168],
                position_sd_m: [0.002, 0.0, 0.003],
                spin_radps: [-11.8, 0.0, 7.1],
                spin_sd_radps: [8.7, 0.1, 10.4],
            },
            LauncherSetting::NoSpin1200 => SettingFigures {
                set: "aimy_2023/mn5008_no_spin",
                arcs: 10,
                kd_per_m: 0.1100,
                speed_mps: 5.084,
                elevation_rad: 0.3102,
                launch_height_m: 0.326,
                bounce_distance_m: 1.881,
                velocity_sd_mps: [0.044, 0.065, 0.223],
                position_sd_m: [0.001, 0.0, 0.005],
                spin_radps: [103.4, -1.0, 23.9],
                spin_sd_radps: [6.4, 0.9, 6.3],
            },
            LauncherSetting::Backspin => SettingFigures {
                set: "aimy_2023/mn5008_backspin",
                arcs: 15,
                kd_per_m: 0.1475,
                speed_mps: 5.367,
                elevation_rad: 0.3860,
                launch_height_m: 0.319,
                bounce_distance_m: 2.544,
                velocity_sd_mps: [0.045, 0.097, 0.130],
                position_sd_m: [0.001, 0.0, 0.003],
                spin_radps: [-262.5, -1.7, -11.7],
                spin_sd_radps: [7.8, 2.1, 10.4],
            },
            LauncherSetting::Topspin => SettingFigures {
                set: "aimy_2023/mn5008_topspin",
                arcs: 15,
                kd_per_m: 0.1455,
                speed_mps: 6.331,
                elevation_rad: 0.3565,
                launch_height_m: 0.329,
                bounce_distance_m: 2.416,
                velocity_sd_mps: [0.022, 0.070, 0.153],
                position_sd_m: [0.001, 0.0, 0.004],
                spin_radps: [180.2, 0.8, -8.5],
                spin_sd_radps: [29.3, 1.2, 15.5],
            },
        })
    }

    /// The truth of this setting from `base` (drag, Magnus and the physical table
    /// bounce of the fit; no Gamma jitter). `Lab`: `base` unchanged.
    pub fn truth(self, base: &TruthParams) -> TruthParams {
        let Some(f) = self.figures() else {
            return *base;
        };
        let mut t = *base;
        t.flight = FlightParams {
            kd_per_m: f.kd_per_m,
            km: AIMY_KM,
            ..base.flight
        };
        t.contacts.table = TableBounce::Friction {
            restitution: AIMY_RESTITUTION,
            friction: AIMY_FRICTION,
        };
        t.gamma_jitter_sd = 0.0;
        t
    }

    /// The launcher of this setting (module docs): launched at the default launcher's
    /// lateral position, `launch_height_m` above the bounce plane, along -y with the
    /// setting's speed, elevation and spin; placed along y so that the nominal ball's apex
    /// after the bounce is at the default nominal ball's apex y ([`nominal_apex`]);
    /// spreads as recorded (position spread at least 1 mm per axis).
    /// `Lab`: [`LauncherParams::default`].
    pub fn launcher(self) -> LauncherParams {
        let lab = LauncherParams::default();
        let Some(f) = self.figures() else {
            return lab;
        };
        // Heading frame (lateral, along, vertical) -> world for flight along -y:
        // lateral = e_z x (-e_y) = +e_x, along = -e_y.
        let to_world = |c: [f64; 3]| [c[0], -c[1], c[2]];
        let abs3 = |c: [f64; 3]| [c[0].abs(), c[1].abs(), c[2].abs()];
        let lab_truth = TruthParams::default();
        let truth = self.truth(&lab_truth);
        let plane = truth.table.top_z_m + truth.flight.radius_m;
        let (s, c) = f.elevation_rad.sin_cos();
        let y0 = lab.position_m[1];
        let pos_sd = f.position_sd_m.map(|x| x.max(0.001));
        let mut out = LauncherParams {
            position_m: [lab.position_m[0], y0, plane + f.launch_height_m],
            position_sd_m: abs3(to_world(pos_sd)),
            velocity_mps: [0.0, -f.speed_mps * c, f.speed_mps * s],
            velocity_sd_mps: abs3(to_world(f.velocity_sd_mps)),
            spin_radps: to_world(f.spin_radps),
            spin_sd_radps: abs3(to_world(f.spin_sd_radps)),
            aim_yaw_sd_rad: 0.0,
        };
        // Place the launch along y (the flight does not depend on y over an unbounded
        // table without net).
        let mut open = truth;
        open.table.bounded = false;
        open.contacts.net_enabled = false;
        if let (Some(target), Some(here)) =
            (nominal_apex(&lab, &lab_truth), nominal_apex(&out, &open))
        {
            out.position_m[1] = y0 + (target.y - here.y);
        }
        out
    }
}

impl std::fmt::Display for LauncherSetting {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for LauncherSetting {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        LauncherSetting::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = LauncherSetting::ALL.iter().map(|k| k.name()).collect();
                format!(
                    "unknown launcher setting `{s}` (one of: {})",
                    names.join(", ")
                )
            })
    }
}

/// The apex after the first table bounce of the nominal ball of `launcher` (mean
/// launch, no spread) under `truth` without Gamma jitter, m. None when it has none.
pub fn nominal_apex(launcher: &LauncherParams, truth: &TruthParams) -> Option<Vector3<f64>> {
    let v = |a: [f64; 3]| Vector3::new(a[0], a[1], a[2]);
    let s = BallState {
        p: v(launcher.position_m),
        v: v(launcher.velocity_mps),
        w: v(launcher.spin_radps),
    };
    let t = TruthParams {
        gamma_jitter_sd: 0.0,
        ..*truth
    };
    // No jitter: the generator is never drawn from.
    let mut rng = lbic_core::rng_for(0, "nominal");
    let tr = simulate_truth(&s, &t, None, &mut rng).ok()?;
    tr.first_bounce()?;
    tr.apex_after_first_bounce().map(|(_, st)| st.p)
}

#[cfg(test)]
mod tests {
    use super::*;
    use lbic_ball::contact::{ContactParams, World};
    use lbic_ball::launch::{LaunchFitOptions, bounce_arcs, bounce_plane, estimate_setting};
    use lbic_ball::spin::SpinModel;

    #[test]
    fn names_round_trip_and_lab_is_the_default() {
        for k in LauncherSetting::ALL {
            assert_eq!(k.name().parse::<LauncherSetting>(), Ok(k));
        }
        assert!("sidespin".parse::<LauncherSetting>().is_err());
        assert_eq!(LauncherSetting::Lab.launcher(), LauncherParams::default());
        let t = TruthParams::default();
        assert_eq!(LauncherSetting::Lab.truth(&t), t);
    }

    /// Every setting's nominal ball bounces on the robot's half and has its apex after
    /// the bounce at the default's apex y (within 1 cm), on the bounded table with net;
    /// the launchers validate; backspin and topspin carry their spin.
    #[test]
    fn settings_put_the_nominal_apex_where_the_default_does() {
        let lab = nominal_apex(&LauncherParams::default(), &TruthParams::default()).unwrap();
        for k in LauncherSetting::ALL {
            let l = k.launcher();
            l.validate().unwrap();
            let t = k.truth(&TruthParams::default());
            t.validate().unwrap();
            let a = nominal_apex(&l, &t).unwrap_or_else(|| panic!("{k}: no apex"));
            assert!((a.y - lab.y).abs() < 0.01, "{k}: apex {a:?} vs {lab:?}");
        }
        assert!(LauncherSetting::Backspin.launcher().spin_radps[0] < -200.0);
        assert!(LauncherSetting::Topspin.launcher().spin_radps[0] > 150.0);
    }

    fn aimy() -> Option<Vec<lbic_ball::Trajectory>> {
        let dir = lbic_core::data::shared_data_dir()?;
        lbic_ball::load_dir(&dir.join("aimy_2023"), None)
            .ok()
            .map(|x| x.0)
    }

    fn table_model() -> SpinModel {
        SpinModel {
            restitution: AIMY_RESTITUTION,
            friction: AIMY_FRICTION,
            km: AIMY_KM,
            ..SpinModel::default()
        }
    }

    /// Re-derives the figures of every AIMY setting from the recorded arcs (the method of
    /// `lbic_ball::launch`, the table fit's `km`), to the digits the presets quote.
    #[test]
    fn launcher_settings_match_the_recorded_sets() {
        let Some(all) = aimy() else {
            println!("skipped: real data not found");
            return;
        };
        let opts = LaunchFitOptions::default();
        let every: Vec<_> = all.iter().collect();
        let plane = bounce_plane(&every, &opts).unwrap();
        for k in LauncherSetting::ALL {
            let Some(f) = k.figures() else { continue };
            let trs: Vec<_> = all
                .iter()
                .filter(|t| lbic_ball::data::set_name(t) == f.set)
                .collect();
            let e = estimate_setting(f.set, &trs, &table_model(), plane, &opts).unwrap();
            let close = |a: f64, b: f64, tol: f64, what: &str| {
                assert!((a - b).abs() <= tol, "{k} {what}: data {a} vs preset {b}");
            };
            assert_eq!(e.arcs, f.arcs, "{k}");
            close(e.kd_per_m, f.kd_per_m, 6e-4, "kd");
            close(e.speed_mps.mean, f.speed_mps, 6e-4, "speed");
            close(e.elevation_rad.mean, f.elevation_rad, 6e-5, "elevation");
            close(e.launch_height_m.mean, f.launch_height_m, 6e-4, "height");
            close(
                e.bounce_distance_m.mean,
                f.bounce_distance_m,
                6e-4,
                "distance",
            );
            for i in 0..3 {
                close(
                    e.velocity_mps[i].sd,
                    f.velocity_sd_mps[i],
                    6e-4,
                    "velocity sd",
                );
                // Spins scale with 1 / km, quoted to 3 digits (0.00181): 1 %.
                let tol = |x: f64| 0.06 + 0.01 * x.abs();
                close(
                    e.spin_radps[i].mean,
                    f.spin_radps[i],
                    tol(f.spin_radps[i]),
                    "spin",
                );
                close(
                    e.spin_radps[i].sd,
                    f.spin_sd_radps[i],
                    tol(f.spin_sd_radps[i]),
                    "spin sd",
                );
            }
        }
    }

    /// The simulator's truth of the spinning settings (its contact world: friction table
    /// with the fitted restitution and friction, Magnus km, drag of the set) reproduces the
    /// recorded flight after the bounce of the backspin and topspin balls: each ball from
    /// its fitted state before the bounce, compared with the recorded samples up to 0.3 s
    /// after it: median RMS within 1.5 cm, every ball within 3 cm.
    #[test]
    fn sim_bounce_reproduces_the_recorded_spinning_bounces() {
        let Some(all) = aimy() else {
            println!("skipped: real data not found");
            return;
        };
        let opts = LaunchFitOptions::default();
        let every: Vec<_> = all.iter().collect();
        let plane = bounce_plane(&every, &opts).unwrap();
        let mut rms_all = Vec::new();
        for k in [LauncherSetting::Backspin, LauncherSetting::Topspin] {
            let f = k.figures().unwrap();
            let trs: Vec<_> = all
                .iter()
                .filter(|t| lbic_ball::data::set_name(t) == f.set)
                .collect();
            let truth = k.truth(&TruthParams::default());
            let mut table = truth.table;
            table.bounded = false;
            table.top_z_m = plane - truth.flight.radius_m;
            let world = World {
                flight: FlightParams {
                    spin_decay_per_s: 0.0,
                    ..truth.flight
                },
                table,
                contacts: ContactParams {
                    net_enabled: false,
                    ..truth.contacts
                },
                racket: None,
            };
            for arc in bounce_arcs(&trs, f.kd_per_m, &opts) {
                let b = &arc.before;
                let v = |a: [f64; 3]| nalgebra::Vector3::new(a[0], a[1], a[2]);
                let s0 = BallState {
                    p: v(b.p),
                    v: v(b.v),
                    w: v(b.a) / AIMY_KM,
                };
                let mut ev = Vec::new();
                let mut ss = 0.0;
                let (mut s, mut t_s) = (s0, b.t_ref_s);
                for (&t, p) in arc.t_after_s.iter().zip(&arc.p_after_m) {
                    let m = ((t - t_s) / 0.001).ceil().max(1.0) as usize;
                    let h = (t - t_s) / m as f64;
                    for _ in 0..m {
                        s = world.step(&s, t_s, h, &mut ev);
                        t_s += h;
                    }
                    t_s = t;
                    ss += (s.p - v(*p)).norm_squared();
                }
                assert_eq!(ev.len(), 1, "{k}: one bounce");
                let rms = (ss / arc.t_after_s.len() as f64).sqrt();
                assert!(rms < 0.03, "{k}: rms {rms}");
                rms_all.push(rms);
            }
        }
        rms_all.sort_by(f64::total_cmp);
        assert!(rms_all.len() >= 10, "{}", rms_all.len());
        let med = rms_all[rms_all.len() / 2];
        println!(
            "after-bounce RMS of {} balls: median {med:.4} m, max {:.4} m",
            rms_all.len(),
            rms_all[rms_all.len() - 1]
        );
        assert!(med < 0.015, "median {med}");
    }
}
