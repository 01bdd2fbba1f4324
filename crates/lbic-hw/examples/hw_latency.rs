//! Figures of the UDP link on loopback, printed as one JSON object:
//!
//! - `rtt_us`: round trip of a 92-byte command and a 460-byte reply between two threads
//!   (encode, send, receive, decode on both sides), 5000 exchanges paced at 500 Hz;
//! - `stop_latency_ms`: from the emulator going silent to the driver's stop (20 ms reply
//!   deadline), over 10 runs;
//! - `exchange`: the driver's link counters over a 10 s run of 100 Hz steps (it ends
//!   early, with the stop reason, if the 20 ms reply deadline trips: on a loaded machine
//!   a thread can be held back that long without real-time priority).
//!
//! `cargo run --release -p lbic-hw --example hw_latency`

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::Still;
use std::net::UdpSocket;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use lbic_core::{NUM_DOFS, Plant};
use lbic_hw::telegram::{COMMAND_LEN, Command, CommandEncoder, Reply};
use lbic_hw::{Emulator, EmulatorOptions, Pamy2Driver, RobotConfig};

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i]
}

fn rtt() -> serde_json::Value {
    let server = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = server.local_addr().unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let stop2 = Arc::clone(&stop);
    server
        .set_read_timeout(Some(Duration::from_millis(100)))
        .unwrap();
    let h = std::thread::spawn(move || {
        let mut buf = [0u8; 2048];
        while !stop2.load(Ordering::SeqCst) {
            if let Ok((n, src)) = server.recv_from(&mut buf) {
                if n != COMMAND_LEN {
                    continue;
                }
                let c = Command::decode(&buf[..n]).unwrap();
                let r = Reply {
                    set_points: c.joints,
                    telegram_index: u32::from(c.counter),
                    ..Reply::default()
                };
                server.send_to(&r.encode(), src).unwrap();
            }
        }
    });
    let client = UdpSocket::bind("127.0.0.1:0").unwrap();
    client.connect(addr).unwrap();
    client
        .set_read_timeout(Some(Duration::from_millis(100)))
        .unwrap();
    let mut enc = CommandEncoder::new(RobotConfig::pamy2().wire_limits());
    let mut buf = [0u8; 2048];
    let mut us = Vec::new();
    let t0 = Instant::now();
    for k in 0..5000u32 {
        let due = t0 + Duration::from_micros(2000) * k;
        if let Some(d) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
        let t = Instant::now();
        client.send(&enc.encode(&[[1.5; 2]; NUM_DOFS], k)).unwrap();
        let n = client.recv(&mut buf).unwrap();
        let _ = Reply::decode(&buf[..n]).unwrap();
        us.push(t.elapsed().as_secs_f64() * 1e6);
    }
    stop.store(true, Ordering::SeqCst);
    h.join().unwrap();
    us.sort_by(f64::total_cmp);
    serde_json::json!({
        "samples": us.len(),
        "p50": percentile(&us, 0.5),
        "p99": percentile(&us, 0.99),
        "max": us[us.len() - 1],
    })
}

fn config(addr: &str) -> RobotConfig {
    let mut c = RobotConfig::pamy2();
    c.address = addr.to_string();
    c.timing.startup_ramp_s = 0.1;
    c.timing.reset_ramp_s = 0.1;
    c.timing.settle_s = 0.1;
    c.timing.stop_ramp_s = 0.1;
    c.timing.hold_min_s = 0.02;
    c
}

fn stop_latency() -> serde_json::Value {
    let mut ms = Vec::new();
    let mut early = 0;
    for _ in 0..10 {
        let emu = Emulator::spawn(Box::new(Still), EmulatorOptions::new("127.0.0.1:0")).unwrap();
        let mut d = Pamy2Driver::connect(
            config(&emu.local_addr().to_string()),
            Arc::new(AtomicBool::new(false)),
        )
        .unwrap();
        // A stall of the machine before the silence trips the deadline early: counted apart.
        if d.reset().is_err() || (0..20).any(|_| d.step(&[0.0; NUM_DOFS]).is_err()) {
            early += 1;
            continue;
        }
        emu.control().set_silent(true);
        while d.step(&[0.0; NUM_DOFS]).is_ok() {}
        let l = d.stop_instant().unwrap() - emu.control().silenced_at().unwrap();
        ms.push(l.as_secs_f64() * 1e3);
        d.finish();
    }
    ms.sort_by(f64::total_cmp);
    if ms.is_empty() {
        return serde_json::json!({ "runs": 0, "tripped_before_the_silence": early });
    }
    serde_json::json!({
        "runs": ms.len(),
        "tripped_before_the_silence": early,
        "deadline_ms": 20.0,
        "min": ms[0],
        "median": percentile(&ms, 0.5),
        "max": ms[ms.len() - 1],
    })
}

fn exchange() -> serde_json::Value {
    let emu = Emulator::spawn(Box::new(Still), EmulatorOptions::new("127.0.0.1:0")).unwrap();
    let mut d = Pamy2Driver::connect(
        config(&emu.local_addr().to_string()),
        Arc::new(AtomicBool::new(false)),
    )
    .unwrap();
    d.reset().unwrap();
    let t = Instant::now();
    let mut steps = 0;
    while steps < 1000 && d.step(&[0.0; NUM_DOFS]).is_ok() {
        steps += 1;
    }
    let wall = t.elapsed().as_secs_f64();
    let r = d.finish();
    serde_json::json!({ "steps": steps, "wall_s": wall, "stop": r.stop.to_string(), "link": r.link })
}

fn main() {
    let out = serde_json::json!({
        "rtt_us": rtt(),
        "stop_latency_ms": stop_latency(),
        "exchange": exchange(),
    });
    println!("{}", serde_json::to_string_pretty(&out).unwrap());
}
