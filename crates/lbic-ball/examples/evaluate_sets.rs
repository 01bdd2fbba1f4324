//! Runs [`lbic_ball::evaluate::evaluate`] on folders of recorded sets and prints the table
//! (the library part of `lbic ball evaluate`, without the figure).
//!
//! `cargo run --release -p lbic-ball --example evaluate_sets -- DIR... [--models linear,spin]
//! [--horizons 0,0.1,0.2] [--prior-weights 0.001,0.01,0.1|none] [--no-prior-in-table-fit]
//! [--spin-physics grip|rigid]`

use lbic_ball::evaluate::{EvalOptions, ModelKind, evaluate};

fn main() {
    let mut dirs = Vec::new();
    let mut opts = EvalOptions::default();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        if a == "--models" {
            let list = args.next().unwrap_or_default();
            opts.models = list
                .split(',')
                .filter_map(|m| match m {
                    "linear" => Some(ModelKind::Linear),
                    "spin" => Some(ModelKind::Spin),
                    _ => None,
                })
                .collect();
        } else if a == "--prior-weights" {
            // Comma-separated weights of the spin prior; "" or "none": no prior.
            let list = args.next().unwrap_or_default();
            opts.spin_prior_weights = list.split(',').filter_map(|w| w.parse().ok()).collect();
        } else if a == "--spin-physics" {
            // grip (default) or rigid (session 8's spin model).
            if args.next().as_deref() == Some("rigid") {
                opts = opts.with_rigid_spin();
            }
        } else if a == "--no-prior-in-table-fit" {
            opts.spin_prior_in_table_fit = false;
        } else if a == "--horizons" {
            let list = args.next().unwrap_or_default();
            opts.horizons_s = list.split(',').filter_map(|h| h.parse().ok()).collect();
        } else {
            dirs.push(a);
        }
    }
    let mut trs = Vec::new();
    for d in &dirs {
        match lbic_ball::load_dir(std::path::Path::new(d), None) {
            Ok((t, _)) => trs.extend(t),
            Err(e) => {
                eprintln!("{d}: {e}");
                return;
            }
        }
    }
    let t0 = std::time::Instant::now();
    let ev = evaluate(trs, &opts, &|m: &str| {
        eprintln!("[{:6.1} s] {m}", t0.elapsed().as_secs_f64())
    });
    for s in &ev.sets {
        println!(
            "{:30} arcs {:3} bounce {:3} extrapolated {:2} apex {:3} plane {:.3} kd {:?}",
            s.set,
            s.arcs,
            s.with_bounce,
            s.bounce_extrapolated,
            s.with_apex,
            s.bounce_plane_z_m,
            s.kd_median_per_m
        );
    }
    for f in &ev.fitted {
        if let Some(m) = f.spin {
            println!(
                "{:30} {:13} e {:.3} slope {:.3} mu {:.3} e_t {:.3} tilt ({:+.4}, {:+.4}) kd {:.4} km {:.5} S0 {:.2} ({} arcs)",
                f.set,
                f.protocol.name(),
                m.restitution,
                m.restitution_slope_per_mps,
                m.friction,
                m.tangential_restitution,
                m.table_normal_xy[0],
                m.table_normal_xy[1],
                m.kd_per_m,
                m.km,
                m.magnus_s0,
                f.arcs
            );
        }
    }
    for s in &ev.sets {
        for h in &opts.horizons_s {
            let w: Vec<String> = ev
                .priors
                .iter()
                .filter(|p| p.set == s.set && (p.horizon_s - h).abs() < 1e-9)
                .map(|p| format!("{}", p.weight))
                .collect();
            if !w.is_empty() {
                println!("{:30} spin prior weights, h {h} s: {}", s.set, w.join(" "));
            }
        }
    }
    for r in &ev.table {
        println!("{}", r.line());
    }
}
