//! The jitter table of a wall-clock run through the emulator: the Pamy2 driver steps at
//! 100 Hz for `--seconds` (default 60) against the emulated robot on loopback (the same
//! UDP telegrams at 500 Hz as the real robot), commanding a slow sine of 500 units on
//! every DoF; then prints the table of docs/hardware.md ("Jitter"): the 100 Hz steps'
//! lateness against their absolute deadlines (p50, p99, max, misses = later than one
//! period) and the 500 Hz exchange ticks' (p99, max, late ticks), with what the system
//! granted of the real-time request and the hypervisor's steal time per CPU during the
//! run (`rt::StealSample`: a stall while the virtual CPU was not running is the machine's).
//! `--out FILE` also writes the driver's `RunReport` as JSON.
//!
//! ```text
//! cargo run --release -p lbic-hw --example jitter -- --seconds 60 [--rt-priority 80] [--out FILE]
//! ```
//!
//! Run it on an otherwise idle machine: the figure is the machine's as much as the code's.
//! `--rt-priority N` asks for SCHED_FIFO N for the control thread and N + 1 for the
//! exchange thread, locks the memory and pins both threads to CPU 0; the emulator's thread
//! (in the same process: the robot) gets SCHED_FIFO N + 2 on CPU 0 too, so that builds
//! running on the machine cannot starve it past the 20 ms reply deadline (without it, a
//! loaded machine stopped a run at 33 s: "no reply from the robot for 32.8 ms"); refusals
//! are printed and the run goes on. `--emulator-cpu C` puts the emulator's thread on CPU C
//! instead (with `--rt-priority`): `--emulator-cpu 1` shows the cross-CPU stall of
//! docs/hardware.md.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::Still;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use lbic_core::{NUM_DOFS, Plant};
use lbic_hw::{Emulator, EmulatorOptions, Pamy2Driver, RobotConfig, rt};

struct Args {
    seconds: f64,
    rt_priority: Option<i32>,
    emulator_cpu: usize,
    out: Option<std::path::PathBuf>,
}

fn args() -> Result<Args, String> {
    let mut a = Args {
        seconds: 60.0,
        rt_priority: None,
        emulator_cpu: 0,
        out: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        let mut val = || it.next().ok_or_else(|| format!("{k} needs a value"));
        match k.as_str() {
            "--seconds" => {
                a.seconds = val()?.parse().map_err(|e| format!("--seconds: {e}"))?;
                if !(a.seconds.is_finite() && a.seconds > 0.0) {
                    return Err("--seconds must be > 0".into());
                }
            }
            "--rt-priority" => {
                a.rt_priority = Some(val()?.parse().map_err(|e| format!("--rt-priority: {e}"))?)
            }
            "--emulator-cpu" => {
                a.emulator_cpu = val()?.parse().map_err(|e| format!("--emulator-cpu: {e}"))?
            }
            "--out" => a.out = Some(val()?.into()),
            "--help" | "-h" => {
                println!(
                    "jitter [--seconds S (60)] [--rt-priority N] [--emulator-cpu C (0)] [--out FILE]: the jitter table of a wall-clock run through the emulator"
                );
                std::process::exit(0);
            }
            other => return Err(format!("unknown option {other} (try --help)")),
        }
    }
    Ok(a)
}

fn main() {
    let a = match args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(2);
        }
    };
    let mut cfg = RobotConfig::pamy2();
    if let Some(p) = a.rt_priority {
        let st = rt::apply(&rt::RtRequest {
            fifo_priority: Some(p),
            lock_memory: true,
            pin_cpu: Some(0),
        });
        eprintln!("control thread {}", st.summary());
        cfg.realtime = rt::RtRequest {
            fifo_priority: Some((p + 1).min(99)),
            lock_memory: false,
            pin_cpu: Some(0),
        };
    }
    let mut eo = EmulatorOptions::new("127.0.0.1:0");
    if let Some(p) = a.rt_priority {
        // The robot is its own machine: the emulator gets SCHED_FIFO too (above the
        // driver's threads), so that other work on this machine cannot starve it past the
        // reply deadline. It shares CPU 0 with the driver: on this project's virtual
        // machine, with the emulator on the other CPU, every run stopped in the start-up
        // ramp with no reply for about 100 ms (docs/hardware.md, "The 60 s jitter table").
        eo.realtime = rt::RtRequest {
            fifo_priority: Some((p + 2).min(99)),
            lock_memory: false,
            pin_cpu: Some(a.emulator_cpu),
        };
    }
    let emu = Emulator::spawn(Box::new(Still), eo).unwrap();
    cfg.address = emu.local_addr().to_string();
    let mut d = Pamy2Driver::connect(cfg, Arc::new(AtomicBool::new(false))).unwrap();
    eprintln!(
        "emulated robot on {}; start-up ramp (3 s)",
        emu.local_addr()
    );
    d.reset().unwrap();
    let steps = (a.seconds * 100.0).round() as u64;
    let steal0 = rt::StealSample::read();
    let t0 = Instant::now();
    let mut done = 0u64;
    for k in 0..steps {
        let t = k as f64 * 0.01;
        let u = [500.0 * (2.0 * std::f64::consts::PI * 0.5 * t).sin(); NUM_DOFS];
        if let Err(e) = d.step(&u) {
            eprintln!("the run stopped after {k} steps: {e}");
            break;
        }
        done = k + 1;
        if done.is_multiple_of(1000) {
            eprintln!("{:.0} s of {:.0} s", done as f64 * 0.01, a.seconds);
        }
    }
    let wall = t0.elapsed().as_secs_f64();
    let steal = steal0.and_then(|s0| rt::StealSample::read().map(|s1| s1.ms_since(&s0)));
    let r = d.finish();
    let emu_report = emu.stop();
    let (s, x) = (r.step_jitter, r.exchange_jitter);
    println!(
        "{done} steps of 10 ms in {wall:.1} s of wall clock; stop: {}; exchange thread {}",
        r.stop,
        r.exchange_rt.summary()
    );
    println!("emulator thread {}", emu_report.realtime.summary());
    println!();
    println!(
        "| run | step p50 | step p99 | step max | step misses | exchange p99 | exchange max | exchange late |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    println!(
        "| {:.0} s ({} steps) | {:.2} ms | {:.2} ms | {:.2} ms | {} | {:.2} ms | {:.2} ms | {} |",
        wall, s.samples, s.p50_ms, s.p99_ms, s.max_ms, s.misses, x.p99_ms, x.max_ms, x.misses
    );
    println!();
    println!(
        "goal (issue 15): step p99 < 0.2 ms and max < 1 ms, no misses: {}",
        if s.p99_ms < 0.2 && s.max_ms < 1.0 && s.misses == 0 {
            "met"
        } else {
            "not met"
        }
    );
    match &steal {
        Ok(ms) => println!(
            "hypervisor steal during the run (/proc/stat), per CPU: {}",
            ms.iter()
                .enumerate()
                .map(|(i, m)| format!(
                    "CPU {i} {m:.0} ms ({:.2} % of the wall clock)",
                    m / (wall * 10.0)
                ))
                .collect::<Vec<_>>()
                .join(", ")
        ),
        Err(e) => println!("hypervisor steal: not read ({e})"),
    }
    if let Some(p) = &a.out {
        std::fs::write(p, serde_json::to_string_pretty(&r).unwrap()).unwrap();
        eprintln!("RunReport written to {}", p.display());
    }
}
