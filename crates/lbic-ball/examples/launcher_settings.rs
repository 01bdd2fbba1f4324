//! The launch distribution of each AIMY launcher setting, estimated from its recorded
//! arcs ([`lbic_ball::launch`]): speed, elevation, azimuth, velocity and position spread
//! and the spin (topspin > 0 about the lateral axis), with `km`, restitution and friction
//! from one table fit pooled over the four sets. The simulator's launcher presets
//! (`lbic-sim`, `ballworld::launcher::LauncherSetting`) quote these numbers.
//!
//! `cargo run --release -p lbic-ball --example launcher_settings` (data folder from
//! `LBIC_DATA` or `../shared/data`; prints "skipped" without it).

use lbic_ball::data::group_by_set;
use lbic_ball::launch::{LaunchFitOptions, bounce_plane, estimate_setting, fit_table_km, set_drag};
use lbic_ball::spin::TableFitFree;

fn main() {
    let Some(dir) = lbic_core::data::shared_data_dir() else {
        println!("skipped: real data not found");
        return;
    };
    let (all, _) = match lbic_ball::load_dir(&dir.join("aimy_2023"), None) {
        Ok(x) => x,
        Err(e) => {
            println!("skipped: {e}");
            return;
        }
    };
    let sets = group_by_set(all);
    let opts = LaunchFitOptions::default();
    // The table and km from the spinning sets (their curvature and bounce identify km;
    // on the no-spin sets km and friction trade against each other), restitution without
    // speed slope (the simulator's friction bounce has none).
    let spinning: Vec<_> = sets
        .iter()
        .filter(|(k, _)| k.contains("backspin") || k.contains("topspin"))
        .flat_map(|(_, v)| v)
        .collect();
    let free = TableFitFree {
        restitution_slope: false,
        ..TableFitFree::default()
    };
    let Some(kd_spin) = set_drag(&spinning, &opts) else {
        println!("no spinning arc could be fitted");
        return;
    };
    let Some(table) = fit_table_km(&spinning, kd_spin, &free, &opts) else {
        println!("too few bounces for the table fit");
        return;
    };
    println!(
        "table fit over the {} backspin and topspin arcs ({} with samples after the bounce): kd {:.4} 1/m, e {:.3}, mu {:.3}, km {:.5}",
        spinning.len(),
        lbic_ball::launch::bounce_arcs(&spinning, kd_spin, &opts).len(),
        kd_spin,
        table.restitution,
        table.friction,
        table.km
    );
    let every: Vec<_> = sets.values().flatten().collect();
    let Some(plane) = bounce_plane(&every, &opts) else {
        println!("no bounce found");
        return;
    };
    println!("bounce plane (median of the bounces of all sets) {plane:.4} m");
    for (name, trs) in &sets {
        let refs: Vec<_> = trs.iter().collect();
        let Some(e) = estimate_setting(name, &refs, &table, plane, &opts) else {
            println!("{name}: too few arcs");
            continue;
        };
        {
            let d = 180.0 / std::f64::consts::PI;
            println!(
                "{name:34} n {:2} kd {:.4} rms {:.2} mm | speed {:.3} sd {:.3} m/s | elev {:.2} sd {:.2} deg | azim sd {:.2} deg | v sd (lat, along, vert) ({:.3}, {:.3}, {:.3}) m/s | p sd ({:.3}, -, {:.3}) m | spin (top {:.1} sd {:.1}, along {:.1} sd {:.1}, side {:.1} sd {:.1}) rad/s",
                e.arcs,
                e.kd_per_m,
                e.median_rms_m * 1000.0,
                e.speed_mps.mean,
                e.speed_mps.sd,
                e.elevation_rad.mean * d,
                e.elevation_rad.sd * d,
                e.azimuth_rad.sd * d,
                e.velocity_mps[0].sd,
                e.velocity_mps[1].sd,
                e.velocity_mps[2].sd,
                e.position_sd_m[0],
                e.position_sd_m[2],
                e.spin_radps[0].mean,
                e.spin_radps[0].sd,
                e.spin_radps[1].mean,
                e.spin_radps[1].sd,
                e.spin_radps[2].mean,
                e.spin_radps[2].sd,
            );
            println!(
                "{:34} launch height above the plane {:.3} sd {:.3} m; to the bounce {:.3} sd {:.3} m, {:.3} sd {:.3} s; elevation {:.4} rad",
                "",
                e.launch_height_m.mean,
                e.launch_height_m.sd,
                e.bounce_distance_m.mean,
                e.bounce_distance_m.sd,
                e.bounce_time_s.mean,
                e.bounce_time_s.sd,
                e.elevation_rad.mean
            );
        }
    }
}
