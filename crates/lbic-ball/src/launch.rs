//! What one launcher setting shoots, estimated from its recorded arcs: launch speed,
//! direction and spin with their spreads (the simulator's launcher presets quote these;
//! method and numbers: `docs/ball-spin.md`, "Launcher settings").
//!
//! Per arc (the first flight up to the last sample before the bounce, or the whole first
//! flight when the recording ends before it):
//! 1. the spin arc [`fit_spin_arc`] with the drag free gives the arc's `kd`; the set's `kd`
//!    is the median over its arcs, and every arc is refitted with it: `(p, v, a = km w)` at
//!    the last sample, the spin across the flight heading only (a wheel launcher's);
//! 2. the fitted state is integrated back (RK4, sub-steps of at most 6 ms) to the first
//!    sample: the launch state `(p0, v0)` at first detection;
//! 3. the spin is `w = a / km` with `km` of the table fit [`fit_table`] (restitution,
//!    its slope, friction and `km` against the samples up to 0.3 s after the bounce; the
//!    caller decides which sets are pooled for it: `km` is a property of ball and air).
//!
//! Components are given in the set's heading frame: `lateral = e_z x h`, `along = h`,
//! `vertical = e_z`, with `h` the horizontal unit vector of the mean launch velocity.
//! With this frame `w . lateral > 0` is topspin (the Magnus force `km w x v` points down)
//! and `< 0` backspin; `w . e_z` is side spin. The first-detection position is moved along
//! the flight to the set's median along-coordinate (linearly: a few cm) before its spread
//! is taken, so that the spread is the launcher's and not the camera's first frame.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::data::Trajectory;
use crate::segment::{SegmentParams, find_bounce, first_flight_end};
use crate::spin::{
    BounceArc, SpinArc, SpinFitOptions, SpinModel, SpinState, TableFitFree, fit_spin_arc,
    fit_table, rollout,
};

/// Mean and (population) standard deviation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeanSd {
    /// Mean.
    pub mean: f64,
    /// Standard deviation.
    pub sd: f64,
}

impl MeanSd {
    /// Of `xs` (NaN for an empty slice).
    pub fn of(xs: &[f64]) -> Self {
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let sd = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
        Self { mean, sd }
    }
}

/// One arc's launch estimate (the file's frame).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LaunchArc {
    /// Source file.
    pub source: String,
    /// First detection time, s (trajectory clock).
    pub t0_s: f64,
    /// Position at first detection, m.
    pub p0_m: [f64; 3],
    /// Velocity at first detection, m/s.
    pub v0_mps: [f64; 3],
    /// `km w` of the arc, 1/s.
    pub a_per_s: [f64; 3],
    /// RMS residual of the arc fit, m.
    pub rms_m: f64,
    /// Samples fitted.
    pub samples: usize,
    /// The arc has a bounce with samples after it (used by the table fit).
    pub has_bounce: bool,
    /// Where the fitted arc meets the bounce plane (rolled out with the set's drag and
    /// `km`, so also for recordings that end before it), m; None when it does not.
    pub bounce_m: Option<[f64; 3]>,
}

/// Options of [`estimate_setting`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LaunchFitOptions {
    /// Segmentation (bounce, first flight).
    pub segment: SegmentParams,
    /// Longest stretch of the first flight that is fitted, s (1.0).
    pub window_s: f64,
    /// Samples after the bounce that the table fit uses, s (0.3).
    pub after_bounce_s: f64,
    /// Nelder-Mead evaluations of the table fit (300).
    pub table_fit_evals: usize,
}

impl Default for LaunchFitOptions {
    fn default() -> Self {
        Self {
            segment: SegmentParams::default(),
            window_s: 1.0,
            after_bounce_s: 0.3,
            table_fit_evals: 300,
        }
    }
}

/// A launcher setting's launch distribution (heading frame; module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SettingEstimate {
    /// Set name.
    pub set: String,
    /// Arcs used.
    pub arcs: usize,
    /// Drag: the median of the per-arc drag fits, 1/m.
    pub kd_per_m: f64,
    /// `km` used for `w = a / km`.
    pub km: f64,
    /// Heading of the mean launch velocity in the file's frame, rad.
    pub heading_rad: f64,
    /// Launch speed, m/s.
    pub speed_mps: MeanSd,
    /// Elevation of the launch velocity above the horizontal, rad.
    pub elevation_rad: MeanSd,
    /// Azimuth about the mean heading, rad (mean 0 by construction).
    pub azimuth_rad: MeanSd,
    /// Launch velocity (lateral, along, vertical), m/s.
    pub velocity_mps: [MeanSd; 3],
    /// Launch position spread (lateral, along = 0, vertical) at the median along-coordinate, m.
    pub position_sd_m: [f64; 3],
    /// Spin (lateral = topspin > 0 / backspin < 0, along, vertical = side spin), rad/s.
    pub spin_radps: [MeanSd; 3],
    /// Median RMS residual of the arc fits, m.
    pub median_rms_m: f64,
    /// Bounce plane used (ball centre), m.
    pub plane_z_m: f64,
    /// Height of the first detection above the bounce plane, m.
    pub launch_height_m: MeanSd,
    /// Horizontal distance from the first detection to the bounce, m.
    pub bounce_distance_m: MeanSd,
    /// Time from the first detection to the bounce, s.
    pub bounce_time_s: MeanSd,
    /// The arcs.
    pub per_arc: Vec<LaunchArc>,
}

fn v3(a: [f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    crate::evaluate::median(&mut v)
}

/// The fitted stretch of `tr`: `(first, last)` sample indices (inclusive) and the
/// bounce when there is one with samples after it.
fn stretch(tr: &Trajectory, opts: &LaunchFitOptions) -> Option<(usize, usize, Option<usize>)> {
    let sp = &opts.segment;
    let b = find_bounce(&tr.t_s, &tr.p_m, sp).filter(|b| b.mismatch_m <= 0.05);
    let last = match b {
        Some(b) => b.last_before,
        None => first_flight_end(&tr.t_s, &tr.p_m, sp).checked_sub(1)?,
    };
    if last < 20 {
        return None;
    }
    let t_last = tr.t_s[last];
    let first = (0..=last).find(|&j| tr.t_s[j] >= t_last - opts.window_s)?;
    Some((first, last, b.map(|b| b.first_after)))
}

fn arc_fit(tr: &Trajectory, first: usize, last: usize, kd: f64, fit_kd: bool) -> Option<SpinArc> {
    fit_spin_arc(
        &tr.t_s[first..=last],
        &tr.p_m[first..=last],
        &SpinFitOptions {
            kd_per_m: kd,
            fit_kd,
            ..SpinFitOptions::default()
        },
    )
}

/// The drag of a set: the median of the per-arc drag fits of `trs` (None: no arc fitted).
pub fn set_drag(trs: &[&Trajectory], opts: &LaunchFitOptions) -> Option<f64> {
    let kds: Vec<f64> = trs
        .iter()
        .filter_map(|tr| {
            let (f, l, _) = stretch(tr, opts)?;
            arc_fit(tr, f, l, 0.1062, true).map(|a| a.kd_per_m)
        })
        .filter(|k| (0.0..0.5).contains(k))
        .collect();
    median(kds)
}

/// Bounce arcs of `trs` for the table fit (spin arc at the last sample before the bounce
/// with drag `kd`, the samples up to `after_bounce_s` after it; the bounce plane is the
/// median bounce height of `trs`).
pub fn bounce_arcs(trs: &[&Trajectory], kd: f64, opts: &LaunchFitOptions) -> Vec<BounceArc> {
    let sp = &opts.segment;
    let bounces: Vec<_> = trs
        .iter()
        .map(|tr| find_bounce(&tr.t_s, &tr.p_m, sp).filter(|b| b.mismatch_m <= 0.02))
        .collect();
    let Some(plane) = median(bounces.iter().flatten().map(|b| b.p_m.z).collect()) else {
        return Vec::new();
    };
    trs.iter()
        .zip(&bounces)
        .filter_map(|(tr, b)| {
            let b = (*b)?;
            let after: Vec<usize> = (b.first_after..b.flight_end.min(tr.len()))
                .filter(|&i| tr.t_s[i] <= b.t_s + opts.after_bounce_s)
                .collect();
            if after.len() < 5 {
                return None;
            }
            let (first, last, _) = stretch(tr, opts)?;
            let before = arc_fit(tr, first, last, kd, false)?;
            Some(BounceArc {
                before,
                plane_z_m: plane,
                t_after_s: after.iter().map(|&i| tr.t_s[i]).collect(),
                p_after_m: after.iter().map(|&i| tr.p_m[i]).collect(),
            })
        })
        .collect()
}

/// Fits the table (restitution, its slope, friction: those in `free`) and `km` on the
/// bounces of `trs` ([`fit_table`], from `SpinModel::default()` with the drag `kd`).
/// None with fewer than three usable bounces.
pub fn fit_table_km(
    trs: &[&Trajectory],
    kd: f64,
    free: &TableFitFree,
    opts: &LaunchFitOptions,
) -> Option<SpinModel> {
    let arcs = bounce_arcs(trs, kd, opts);
    if arcs.len() < 3 {
        return None;
    }
    let start = SpinModel {
        kd_per_m: kd,
        ..SpinModel::default()
    };
    Some(fit_table(&arcs, &start, free, opts.table_fit_evals))
}

/// The median bounce height (ball centre) of the bounces found in `trs`, m.
pub fn bounce_plane(trs: &[&Trajectory], opts: &LaunchFitOptions) -> Option<f64> {
    median(
        trs.iter()
            .filter_map(|tr| find_bounce(&tr.t_s, &tr.p_m, &opts.segment))
            .filter(|b| b.mismatch_m <= 0.02)
            .map(|b| b.p_m.z)
            .collect(),
    )
}

/// Estimates the launch distribution of one setting from its arcs `trs` with the
/// table model `table` (its `km` for `w = a / km`, restitution and friction for the
/// roll-out to the bounce plane `plane_z_m`) (module docs). None when fewer than 3 arcs
/// can be fitted or `km` is not positive.
pub fn estimate_setting(
    set: &str,
    trs: &[&Trajectory],
    table: &SpinModel,
    plane_z_m: f64,
    opts: &LaunchFitOptions,
) -> Option<SettingEstimate> {
    let km = table.km;
    if !(km.is_finite() && km > 0.0) {
        return None;
    }
    let kd = set_drag(trs, opts)?;
    let g = SpinFitOptions::default().g_mps2;
    let with_t: Vec<(LaunchArc, Option<f64>)> = trs
        .iter()
        .filter_map(|tr| {
            let (first, last, after) = stretch(tr, opts)?;
            let arc = arc_fit(tr, first, last, kd, false)?;
            let t0 = tr.t_s[first];
            let (p0, v0) = arc.carried_to(t0, g);
            let model = SpinModel {
                kd_per_m: kd,
                ..*table
            };
            let start = SpinState {
                t_s: t0,
                p: [p0.x, p0.y, p0.z],
                v: [v0.x, v0.y, v0.z],
                w: arc.a.map(|x| x / km),
            };
            let bounce_m = rollout(&model, &start, plane_z_m, &[], 0.002, 2.0)
                .bounce
                .map(|b| b.1);
            let bounce_t = rollout(&model, &start, plane_z_m, &[], 0.002, 2.0)
                .bounce
                .map(|b| b.0 - t0);
            Some(LaunchArc {
                source: tr.source.clone(),
                t0_s: t0,
                p0_m: [p0.x, p0.y, p0.z],
                v0_mps: [v0.x, v0.y, v0.z],
                a_per_s: arc.a,
                rms_m: arc.rms_m,
                samples: arc.used,
                has_bounce: after.is_some(),
                bounce_m,
            })
            .map(|a| (a, bounce_t))
        })
        .collect();
    if with_t.len() < 3 {
        return None;
    }
    let bounce_time = MeanSd::of(&with_t.iter().filter_map(|a| a.1).collect::<Vec<_>>());
    let per_arc: Vec<LaunchArc> = with_t.into_iter().map(|a| a.0).collect();
    let launch_height = MeanSd::of(
        &per_arc
            .iter()
            .map(|a| a.p0_m[2] - plane_z_m)
            .collect::<Vec<_>>(),
    );
    let bounce_distance = MeanSd::of(
        &per_arc
            .iter()
            .filter_map(|a| {
                let b = a.bounce_m?;
                Some(((b[0] - a.p0_m[0]).powi(2) + (b[1] - a.p0_m[1]).powi(2)).sqrt())
            })
            .collect::<Vec<_>>(),
    );
    // Mean heading (of the mean horizontal velocity).
    let vm: Vector3<f64> =
        per_arc.iter().map(|a| v3(a.v0_mps)).sum::<Vector3<f64>>() / per_arc.len() as f64;
    let heading = vm.y.atan2(vm.x);
    let h = Vector3::new(heading.cos(), heading.sin(), 0.0);
    let ez = Vector3::z();
    let lat = ez.cross(&h);
    let comps = |x: Vector3<f64>| [x.dot(&lat), x.dot(&h), x.dot(&ez)];
    let col = |f: &dyn Fn(&LaunchArc) -> f64| -> MeanSd {
        MeanSd::of(&per_arc.iter().map(f).collect::<Vec<_>>())
    };
    let speed = col(&|a| v3(a.v0_mps).norm());
    let elevation = col(&|a| {
        let v = v3(a.v0_mps);
        v.z.atan2((v.x * v.x + v.y * v.y).sqrt())
    });
    let azimuth = col(&|a| {
        let v = v3(a.v0_mps);
        let d = v.y.atan2(v.x) - heading;
        d.sin().atan2(d.cos())
    });
    let velocity = [0, 1, 2].map(|k| col(&|a| comps(v3(a.v0_mps))[k]));
    let spin = [0, 1, 2].map(|k| col(&|a| comps(v3(a.a_per_s) / km)[k]));
    // Positions at the median along-coordinate.
    let s_med = median(
        per_arc
            .iter()
            .map(|a| comps(v3(a.p0_m))[1])
            .collect::<Vec<_>>(),
    )
    .unwrap_or(0.0);
    let moved: Vec<[f64; 3]> = per_arc
        .iter()
        .map(|a| {
            let (p, v) = (comps(v3(a.p0_m)), comps(v3(a.v0_mps)));
            let tau = if v[1].abs() > 1e-6 {
                (s_med - p[1]) / v[1]
            } else {
                0.0
            };
            [p[0] + v[0] * tau, s_med, p[2] + v[2] * tau]
        })
        .collect();
    let position_sd_m =
        [0, 1, 2].map(|k| MeanSd::of(&moved.iter().map(|p| p[k]).collect::<Vec<_>>()).sd);
    Some(SettingEstimate {
        set: set.to_string(),
        arcs: per_arc.len(),
        kd_per_m: kd,
        km,
        heading_rad: heading,
        speed_mps: speed,
        elevation_rad: elevation,
        azimuth_rad: azimuth,
        velocity_mps: velocity,
        position_sd_m,
        spin_radps: spin,
        median_rms_m: median(per_arc.iter().map(|a| a.rms_m).collect()).unwrap_or(f64::NAN),
        plane_z_m,
        launch_height_m: launch_height,
        bounce_distance_m: bounce_distance,
        bounce_time_s: bounce_time,
        per_arc,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::Layout;

    /// Seeded synthetic arcs of a known setting: the estimate recovers the spin and
    /// speed (with `km` known).
    #[test]
    fn recovers_a_known_setting_from_synthetic_arcs() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let model = SpinModel {
            km: 0.004,
            kd_per_m: 0.12,
            ..SpinModel::default()
        };
        let mut rng = rand::rngs::StdRng::seed_from_u64(17);
        let n = Normal::new(0.0, 1.0).unwrap();
        let mut bounces = Vec::new();
        let trs: Vec<Trajectory> = (0..8)
            .map(|i| {
                // Flight along +x (as the AIMY frame), backspin -120 rad/s about lateral
                // (+y for heading +x) with 10 rad/s spread.
                let wl = -120.0 + 10.0 * n.sample(&mut rng);
                let s = SpinState {
                    t_s: 0.0,
                    p: [0.0, 0.02 * n.sample(&mut rng), 1.0],
                    v: [5.0 + 0.1 * n.sample(&mut rng), 0.0, 1.0],
                    w: [0.0, wl, 0.0],
                };
                let ts: Vec<f64> = (0..100).map(|k| k as f64 / 180.0).collect();
                // (0.55 s: the recording ends before the bounce at about 0.57 s.)
                let f = rollout(&model, &s, 0.0, &ts, 0.001, 2.0);
                bounces.push(f.bounce.expect("bounce").1);
                Trajectory::from_samples(
                    &format!("synthetic_{i:03}.csv"),
                    Layout::Aimy2023,
                    ts,
                    f.at,
                )
            })
            .collect();
        let refs: Vec<&Trajectory> = trs.iter().collect();
        let est = estimate_setting(
            "synthetic",
            &refs,
            &model,
            0.0,
            &LaunchFitOptions::default(),
        )
        .expect("estimate");
        assert_eq!(est.arcs, 8);
        assert!((est.kd_per_m - 0.12).abs() < 0.01, "{}", est.kd_per_m);
        assert!(est.heading_rad.abs() < 0.01);
        // Heading +x: lateral = e_z x e_x = +y, so backspin about +y... w_y < 0 is
        // backspin for flight along +x (w x v = (-|w| e_y) x (v e_x) = +|w| v e_z: lift).
        assert!(
            (est.spin_radps[0].mean + 120.0).abs() < 5.0,
            "{:?}",
            est.spin_radps
        );
        assert!(
            est.speed_mps.sd > 0.03 && est.speed_mps.sd < 0.2,
            "{:?}",
            est.speed_mps
        );
        assert!(est.median_rms_m < 1e-4);
        // The roll-out to the plane z = 0 from the launch estimate is the true bounce.
        assert!((est.launch_height_m.mean - 1.0).abs() < 1e-3);
        for (arc, truth) in est.per_arc.iter().zip(&bounces) {
            let b = arc.bounce_m.expect("bounce");
            assert!((b[0] - truth[0]).abs() < 0.005, "{b:?} vs {truth:?}");
        }
    }
}
