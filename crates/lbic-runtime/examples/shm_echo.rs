//! An external vision process publishing ball measurements through a shared-memory
//! region with the loop's layout, and another process reading them back.
//!
//! `cargo run -p lbic-runtime --example shm_echo -- producer [NAME] [N]` creates the region
//! `/dev/shm/NAME` (default `lbic-shm-echo`) and publishes N (default 90) measurements of a
//! ballistic flight at 180 Hz into the `vision` slot (a ring of the last 32, so a slower reader
//! misses none), leaving the file in place; `... -- consumer [NAME]` opens it and prints every
//! new measurement until none has arrived for 2 s; `... -- demo` (the default) runs the
//! consumer as a child process of the producer and removes the region at the end.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::{Duration, Instant};

use lbic_runtime::messages::{Measurement, VisionWindow};
use lbic_runtime::shm::{ShmError, ShmLayout, ShmName, ShmRegion};

const PERIOD_NS: i64 = 1_000_000_000 / 180;

fn producer(name: &ShmName, n: i64, keep: bool) {
    let region = ShmRegion::create_named(name, &ShmLayout::loop_layout()).unwrap();
    region.set_keep(keep);
    let vision = region.bus().unwrap().loop_slots().unwrap().vision;
    println!("producer: created {}", region.path().display());
    let mut window = VisionWindow::default();
    let start = Instant::now();
    for i in 0..n {
        let t_ns = i * PERIOD_NS;
        let t = t_ns as f64 * 1e-9;
        let p_m = [0.4, 3.2 - 5.0 * t, 1.0 + 1.5 * t - 0.5 * 9.81 * t * t];
        window.push(Measurement {
            t_capture_ns: t_ns,
            p_m,
        });
        vision.write(&window, t_ns);
        let due = Duration::from_nanos(((i + 1) * PERIOD_NS) as u64);
        std::thread::sleep(due.saturating_sub(start.elapsed()));
    }
    println!("producer: published {n} measurements");
}

fn consumer(name: &ShmName) {
    let layout = ShmLayout::loop_layout();
    let t_open = Instant::now();
    let region = loop {
        match ShmRegion::open_named(name, &layout) {
            Ok(r) => break r,
            Err(ShmError::Missing { .. }) if t_open.elapsed() < Duration::from_secs(5) => {
                std::thread::sleep(Duration::from_millis(50));
            }
            Err(e) => panic!("{e}"),
        }
    };
    let vision = region.bus().unwrap().loop_slots().unwrap().vision;
    let (mut next, mut lost, mut last_change) = (0u64, 0u64, Instant::now());
    while last_change.elapsed() < Duration::from_secs(2) {
        if let Ok(l) = vision.read() {
            for i in next..l.value.count {
                match l.value.get(i) {
                    Some(m) => println!(
                        "consumer: #{i} t = {:.4} s p = ({:.3}, {:.3}, {:.3}) m (write {})",
                        m.t_capture_ns as f64 * 1e-9,
                        m.p_m[0],
                        m.p_m[1],
                        m.p_m[2],
                        l.sequence
                    ),
                    None => lost += 1,
                }
            }
            if l.value.count > next {
                next = l.value.count;
                last_change = Instant::now();
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    println!("consumer: read {next} measurements, {lost} fell out of the window");
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let mode = args.get(1).map_or("demo", String::as_str);
    let name = ShmName::new(args.get(2).map_or("lbic-shm-echo", String::as_str)).unwrap();
    let n: i64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(90);
    match mode {
        "producer" => producer(&name, n, true),
        "consumer" => consumer(&name),
        "demo" => {
            // A region left by an earlier run would be opened (and never written) first.
            let _ = std::fs::remove_file(name.path());
            let mut child = std::process::Command::new(std::env::current_exe().unwrap())
                .arg("consumer")
                .arg(name.as_str())
                .spawn()
                .unwrap();
            producer(&name, n, false);
            child.wait().unwrap();
        }
        other => eprintln!("unknown mode {other}: use producer, consumer or demo"),
    }
}
