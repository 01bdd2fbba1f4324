//! Launch-state spread of the recorded launchers: fits a ballistic arc (drag
//! model) to the first 0.1 s of every recorded trajectory and prints, per data
//! set, the mean and the standard deviation of the fitted initial position and
//! velocity. The launcher defaults of `lbic-sim` (ballworld::launcher) quote these.
//!
//! `cargo run --release -p lbic-ball --example launcher_spread`

use std::collections::BTreeMap;
use std::path::PathBuf;

use lbic_ball::segment::fit_arc;
use lbic_ball::{FlightParams, load_dir};

fn main() {
    let dir = lbic_core::data::shared_data_dir().unwrap_or_default();
    let Ok((trajs, _)) = load_dir(&dir, None) else {
        println!("skipped: real data not found");
        return;
    };
    let mut sets: BTreeMap<String, Vec<[f64; 6]>> = BTreeMap::new();
    for t in &trajs {
        let p = PathBuf::from(&t.source);
        let parent = p
            .parent()
            .and_then(|x| x.file_name())
            .map(|x| x.to_string_lossy().to_string())
            .unwrap_or_default();
        let file = p
            .file_name()
            .map(|x| x.to_string_lossy().to_string())
            .unwrap_or_default();
        let key = if parent == "aimy_2023" {
            format!(
                "aimy_2023/{}",
                file.rsplit_once('_').map(|x| x.0).unwrap_or("")
            )
        } else {
            parent
        };
        let n = t.t_s.iter().take_while(|&&x| x <= 0.1).count();
        if let Some(arc) = fit_arc(&t.t_s[..n], &t.p_m[..n], &FlightParams::default()) {
            let x = arc.x0;
            sets.entry(key)
                .or_default()
                .push([x[0], x[1], x[2], x[3], x[4], x[5]]);
        }
    }
    for (k, v) in &sets {
        let n = v.len() as f64;
        let mean: Vec<f64> = (0..6)
            .map(|c| v.iter().map(|r| r[c]).sum::<f64>() / n)
            .collect();
        let sd: Vec<f64> = (0..6)
            .map(|c| (v.iter().map(|r| (r[c] - mean[c]).powi(2)).sum::<f64>() / n).sqrt())
            .collect();
        println!(
            "{k:32} n {:3}  p0 mean ({:.3}, {:.3}, {:.3}) sd ({:.3}, {:.3}, {:.3}) m  v0 mean ({:.2}, {:.2}, {:.2}) sd ({:.3}, {:.3}, {:.3}) m/s",
            v.len(),
            mean[0],
            mean[1],
            mean[2],
            sd[0],
            sd[1],
            sd[2],
            mean[3],
            mean[4],
            mean[5],
            sd[3],
            sd[4],
            sd[5]
        );
    }
}
