//! Issue 15's must-show runs on loopback, through the library (the same code as the
//! `--robot` options): `LBIC_MUSTSHOW_OUT=DIR cargo test -p lbic-experiments --test
//! loopback_mustshow -- --ignored --nocapture` (minutes of wall clock: ignored by default).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use lbic_experiments::PlantKind;
use lbic_experiments::Silent;
use lbic_experiments::hardware::lab::{LabOptions, start_lab};
use lbic_experiments::hardware::{RobotSpec, VisionSpec};
use lbic_experiments::ilc::{IlcOptions, NominalSpec, run_ilc};
use lbic_experiments::intercept::{InterceptOptions, LauncherKind, run_intercept};
use lbic_experiments::sysid::{SysidOptions, max_deviation, run_sysid};
use lbic_hw::tennicam::FrameTransform;
use lbic_hw::{Faults, RobotConfig};

fn lab(
    port: u16,
    vport: u16,
    seed: u64,
) -> (lbic_experiments::hardware::lab::RunningLab, Arc<AtomicBool>) {
    let stop = Arc::new(AtomicBool::new(false));
    let opts = LabOptions {
        bind: Some(format!("127.0.0.1:{port}")),
        vision_bind: Some(format!("tcp://127.0.0.1:{vport}")),
        seed,
        faults: Faults::default(),
        config: RobotConfig::pamy2(),
        launcher: LauncherKind::Fixed,
        shot_rest_s: 2.5,
        duration_s: None,
        realtime: Default::default(),
        plant_clock: Default::default(),
        scene: Default::default(),
    };
    (start_lab(&opts, stop.clone()).unwrap(), stop)
}

fn robot(port: u16, vport: Option<u16>) -> RobotSpec {
    let mut c = RobotConfig::pamy2();
    c.address = format!("127.0.0.1:{port}");
    // The loaded machine stalls threads for tens of ms now and then.
    c.timing.reply_deadline_ms = 200.0;
    let mut r = RobotSpec::new(c, Arc::new(AtomicBool::new(false)));
    r.vision = vport.map(|v| VisionSpec {
        endpoint: format!("tcp://127.0.0.1:{v}"),
        transform: FrameTransform::default(),
    });
    r.notice = Some(Arc::new(|m: &str| eprintln!("{m}")));
    r
}

fn out() -> std::path::PathBuf {
    std::path::PathBuf::from(
        std::env::var("LBIC_MUSTSHOW_OUT").unwrap_or("/tmp/lbic-mustshow".into()),
    )
}

#[test]
#[ignore]
fn mustshow_sysid() {
    let o = out();
    let cfg: lbic_control::sysid::SysidConfig =
        toml::from_str("signals = 2\nperiods = 2\ntransient_periods = 1\n").unwrap();
    let sim = run_sysid(
        &SysidOptions {
            config: cfg.clone(),
            ..SysidOptions::new(o.join("sysid-sim"), PlantKind::Sim, 0)
        },
        &Silent,
    )
    .unwrap();
    let (labh, stop) = lab(4711, 7671, 0);
    let spec = robot(4711, None);
    let t0 = Instant::now();
    let rob = run_sysid(
        &SysidOptions {
            config: cfg,
            robot: Some(spec.clone()),
            ..SysidOptions::new(o.join("sysid-robot"), PlantKind::Sim, 0)
        },
        &Silent,
    );
    spec.write_report(
        &o.join("sysid-robot"),
        if rob.is_ok() { "completed" } else { "error" },
    )
    .unwrap();
    let rob = rob.unwrap();
    eprintln!("robot sysid wall {:.0} s", t0.elapsed().as_secs_f64());
    let freqs: Vec<f64> = (1..=40).map(|k| k as f64 * 0.1).collect();
    for (a, b) in sim.report.dofs.iter().zip(&rob.report.dofs) {
        let (db, deg) = max_deviation(&b.model, &a.model, &freqs, 0.2, 4.0);
        eprintln!(
            "DoF{}: robot vs in-process model over 0.2-4 Hz: {db:.3} dB, {deg:.2} deg; vs set A: sim {:.3} dB / {:.2} deg, robot {:.3} dB / {:.2} deg",
            a.dof,
            sim.deviations[a.dof].max_gain_dev_db,
            sim.deviations[a.dof].max_phase_dev_deg,
            rob.deviations[b.dof].max_gain_dev_db,
            rob.deviations[b.dof].max_phase_dev_deg,
        );
    }
    for r in spec.reports() {
        eprintln!(
            "run: {} after {:.1} s; step jitter {:?}; exchange jitter {:?}; link {:?}; rt {:?}",
            r.stop, r.stopped_after_s, r.step_jitter, r.exchange_jitter, r.link, r.exchange_rt
        );
    }
    stop.store(true, std::sync::atomic::Ordering::SeqCst);
    let rep = labh.wait(&stop, Some(0.0));
    eprintln!("emulator: {:?}", rep.robot);
}

#[test]
#[ignore]
fn mustshow_ilc_and_intercept() {
    let o = out();
    let (labh, stop) = lab(4712, 7672, 0);
    let spec = robot(4712, Some(7672));
    let t0 = Instant::now();
    let r = run_ilc(
        &IlcOptions {
            references: Some(2),
            iterations: Some(5),
            robot: Some(spec.clone()),
            ..IlcOptions::new(o.join("ilc-robot"), PlantKind::Sim, NominalSpec::SetA, 0)
        },
        &Silent,
    );
    spec.write_report(
        &o.join("ilc-robot"),
        if r.is_ok() { "completed" } else { "error" },
    )
    .unwrap();
    let r = r.unwrap();
    let m = &r.metrics.metrics;
    eprintln!(
        "robot ILC ({:.0} s wall): first {:.1} mm, final {:.2} mm, outcomes {:?}",
        t0.elapsed().as_secs_f64(),
        m.ilc_error_first_m * 1e3,
        m.ilc_error_final_m * 1e3,
        m.outcomes
    );
    let s = run_ilc(
        &IlcOptions {
            references: Some(2),
            iterations: Some(5),
            ..IlcOptions::new(o.join("ilc-sim"), PlantKind::Sim, NominalSpec::SetA, 0)
        },
        &Silent,
    )
    .unwrap();
    let m = &s.metrics.metrics;
    eprintln!(
        "in-process ILC: first {:.1} mm, final {:.2} mm, outcomes {:?}",
        m.ilc_error_first_m * 1e3,
        m.ilc_error_final_m * 1e3,
        m.outcomes
    );
    for r in spec.reports() {
        eprintln!(
            "ilc run: {} after {:.1} s; step jitter {:?}",
            r.stop, r.stopped_after_s, r.step_jitter
        );
    }
    let Some(policy) = std::env::var_os("LBIC_MUSTSHOW_POLICY") else {
        eprintln!("LBIC_MUSTSHOW_POLICY is not set: no interception trials");
        stop.store(true, std::sync::atomic::Ordering::SeqCst);
        let _ = labh.wait(&stop, Some(0.0));
        return;
    };
    let spec2 = robot(4712, Some(7672));
    let t0 = Instant::now();
    let ri = run_intercept(
        &InterceptOptions {
            robot: Some(spec2.clone()),
            fresh: true,
            ..InterceptOptions::new(
                std::path::PathBuf::from(policy),
                5,
                o.join("intercept-robot"),
                0,
            )
        },
        &Silent,
    );
    spec2
        .write_report(
            &o.join("intercept-robot"),
            if ri.is_ok() { "completed" } else { "error" },
        )
        .unwrap();
    match ri {
        Ok(ri) => eprintln!(
            "robot intercept ({:.0} s wall): trials {}, planned {}, intercepted {}, returned {}, mean distance {:?}",
            t0.elapsed().as_secs_f64(),
            ri.metrics.trials,
            ri.metrics.planned,
            ri.metrics.intercepted,
            ri.metrics.returned,
            ri.metrics.mean_distance_m
        ),
        Err(e) => eprintln!("robot intercept failed: {e:#}"),
    }
    stop.store(true, std::sync::atomic::Ordering::SeqCst);
    let rep = labh.wait(&stop, Some(0.0));
    eprintln!("emulator shots: {:?}", rep.shots);
}
