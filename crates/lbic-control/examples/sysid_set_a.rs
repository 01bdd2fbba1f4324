//! Measures how well `sysid::identify` recovers set A from a `TfPlant(set A)`.
//!
//! `cargo run -p lbic-control --example sysid_set_a -- [signals] [periods] [transient] [noise_std] [weighting] [seed]`
//! (defaults: the default SysidConfig and TfPlantConfig). Prints, per DoF, the
//! chosen structure and the largest gain (dB) and phase (deg) deviations of the
//! identified model from set A over 0.2-4 Hz.

use lbic_control::sysid::{self, FitWeighting, SysidConfig};
use lbic_control::{TfPlant, TfPlantConfig, presets};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut cfg = SysidConfig::default();
    let mut pcfg = TfPlantConfig::default();
    if let Some(v) = args.first() {
        cfg.signals = v.parse()?;
    }
    if let Some(v) = args.get(1) {
        cfg.periods = v.parse()?;
    }
    if let Some(v) = args.get(2) {
        cfg.transient_periods = v.parse()?;
    }
    if let Some(v) = args.get(3) {
        pcfg.noise_std_rad = [v.parse()?; 4];
    }
    if let Some(v) = args.get(4) {
        cfg.fit.weighting = match v.as_str() {
            "iv" => FitWeighting::InverseVariance,
            "rel" => FitWeighting::Relative,
            _ => FitWeighting::Uniform,
        };
    }
    if let Some(v) = args.get(5) {
        cfg.seed = v.parse()?;
        pcfg.seed = v.parse()?;
    }
    let mut plant = TfPlant::set_a(pcfg)?;
    let mut last = 0;
    let report = sysid::identify(&mut plant, &cfg, &mut |p| {
        let pct = p.done_steps * 10 / p.total_steps.max(1);
        if pct != last {
            last = pct;
            eprint!("{}% ", pct * 10);
        }
    })?;
    eprintln!();
    let truth = presets::set_a();
    println!(
        "signals {} periods {} transient {} noise {:e} weighting {:?}: robot time {:.0} s",
        cfg.signals,
        cfg.periods,
        cfg.transient_periods,
        plant.config().noise_std_rad[0],
        cfg.fit.weighting,
        report.robot_time_s
    );
    for d in &report.dofs {
        let (mut max_db, mut max_deg, mut max_bla_db, mut max_bla_deg) =
            (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for k in 2..=40 {
            let f = k as f64 * 0.1;
            let h = d.model.freq_response(f);
            let t = truth[d.dof].freq_response(f);
            let r = h / t;
            max_db = max_db.max(r.mag_db().abs());
            max_deg = max_deg.max(r.arg().to_degrees().abs());
        }
        for p in d.frf.iter().filter(|p| p.f_hz > 0.15) {
            let t = truth[d.dof].freq_response(p.f_hz);
            let r = lbic_control::C64::new(p.bla_re, p.bla_im) / t;
            max_bla_db = max_bla_db.max(r.mag_db().abs());
            max_bla_deg = max_bla_deg.max(r.arg().to_degrees().abs());
        }
        let c = &d.candidates[d.chosen];
        println!(
            "DoF{}: nd {} nb {} na {} cost {:.3e} |p|max {:.6}  model vs setA: {:.2e} dB {:.2e} deg  BLA vs setA: {:.2e} dB {:.2e} deg  clipped {}",
            d.dof,
            c.delay,
            c.num_order,
            c.den_order,
            c.cost,
            c.max_pole_modulus,
            max_db,
            max_deg,
            max_bla_db,
            max_bla_deg,
            d.clipped_commands
        );
        println!("   num {:?}\n   den {:?}", d.model.num(), d.model.den());
        let mut best: Vec<_> = d.candidates.iter().filter(|c| c.stable).collect();
        best.sort_by(|a, b| a.cost.total_cmp(&b.cost));
        for c in best.iter().take(4) {
            println!(
                "   cand nd {} nb {} na {} cost {:.3e}",
                c.delay, c.num_order, c.den_order, c.cost
            );
        }
    }
    Ok(())
}
