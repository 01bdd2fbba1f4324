//! Checks the sample interval of the files without time stamps (launcher_2019):
//! for candidate intervals, fits one drag-model arc (g = 9.802) to the whole flight
//! before the bounce (about 0.6 s, 1.8 m of gravity drop, so the fit is sensitive
//! to the time scale) and prints the median RMS residual per set.
//!
//! `cargo run --release -p lbic-ball --example rate_check`

use lbic_ball::data::group_by_set;
use lbic_ball::segment::{SegmentParams, find_bounce, fit_arc};
use lbic_ball::{FlightParams, load_dir};

fn main() {
    let dir = lbic_core::data::shared_data_dir()
        .unwrap_or_default()
        .join("launcher_2019");
    let Ok((trajs, _)) = load_dir(&dir, None) else {
        println!("skipped: real data not found");
        return;
    };
    let sp = SegmentParams::default();
    for (name, ts) in group_by_set(trajs) {
        let mut line = format!("{name:32}");
        let mut best = (f64::MAX, 0.0);
        for k in 0..13 {
            let dt = 0.0100 + 0.00025 * k as f64;
            let mut rms = Vec::new();
            for tr in &ts {
                let t: Vec<f64> = (0..tr.len()).map(|i| i as f64 * dt).collect();
                let Some(b) = find_bounce(&t, &tr.p_m, &sp) else {
                    continue;
                };
                let s = 2.min(b.last_before);
                if let Some(arc) = fit_arc(
                    &t[s..=b.last_before],
                    &tr.p_m[s..=b.last_before],
                    &FlightParams::default(),
                ) {
                    rms.push(arc.rms_m);
                }
            }
            rms.sort_by(f64::total_cmp);
            if rms.is_empty() {
                continue;
            }
            let med = rms[rms.len() / 2];
            if med < best.0 {
                best = (med, dt);
            }
            line += &format!(" {:.2}", med * 1e3);
        }
        println!(
            "{line}  (mm, dt 0.0100..0.0130 step 0.00025) best dt {:.5} s",
            best.1
        );
        // The same with the README interval and the vertical acceleration free:
        // an effective g below 9.802 means lift (backspin), which the model omits.
        let mut best_g = (f64::MAX, 0.0);
        for k in 0..21 {
            let g = 8.0 + 0.1 * k as f64;
            let fl = FlightParams {
                g_mps2: g,
                ..FlightParams::default()
            };
            let mut rms = Vec::new();
            for tr in &ts {
                let Some(b) = find_bounce(&tr.t_s, &tr.p_m, &sp) else {
                    continue;
                };
                let s = 2.min(b.last_before);
                if let Some(arc) =
                    fit_arc(&tr.t_s[s..=b.last_before], &tr.p_m[s..=b.last_before], &fl)
                {
                    rms.push(arc.rms_m);
                }
            }
            rms.sort_by(f64::total_cmp);
            if let Some(&med) = rms.get(rms.len() / 2)
                && med < best_g.0
            {
                best_g = (med, g);
            }
        }
        println!(
            "{:32} at dt 0.0109 s: best effective g {:.1} m/s^2 (median rms {:.2} mm)",
            "",
            best_g.1,
            best_g.0 * 1e3
        );
    }
}
