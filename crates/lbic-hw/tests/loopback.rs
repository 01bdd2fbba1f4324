//! End-to-end: the driver against the emulator on loopback (ephemeral ports).
//!
//! The tests run one at a time (a lock): each has two 500 Hz threads, and the machine has
//! two cores. Time bounds are generous (the stop within 50 ms of the robot going silent,
//! with a 20 ms reply deadline).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use lbic_arm::REST_Q_RAD;
use lbic_core::{
    CONTROL_DT_S, CONTROL_PERIOD_NS, NUM_DOFS, Observation, Plant, PlantError, PlantStats,
};
use lbic_hw::emulator::LoggedCommand;
use lbic_hw::telegram::units_to_bar;
use lbic_hw::{Emulator, EmulatorOptions, Faults, HwError, Pamy2Driver, RobotConfig, StopReason};

static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|p| p.into_inner())
}

/// Gain of the test plant, rad per pressure unit.
const GAIN: [f64; NUM_DOFS] = [1e-3, 2e-4, 2e-4, 2e-4];

/// A first-order linear plant: each 10 ms step, `q += 0.2 (rest + GAIN u - q)`.
struct FirstOrder {
    q: [f64; NUM_DOFS],
    steps: u64,
    /// Offset of the equilibrium at u = 0 from rest, rad.
    offset: f64,
}

impl FirstOrder {
    fn new() -> Self {
        Self {
            q: REST_Q_RAD,
            steps: 0,
            offset: 0.0,
        }
    }
    fn steady(u: &[f64; NUM_DOFS]) -> [f64; NUM_DOFS] {
        std::array::from_fn(|d| REST_Q_RAD[d] + GAIN[d] * u[d])
    }
}

impl Plant for FirstOrder {
    fn reset(&mut self) -> Result<Observation, PlantError> {
        self.q = REST_Q_RAD;
        Ok(self.obs(None))
    }
    fn step(&mut self, u: &[f64; NUM_DOFS]) -> Result<Observation, PlantError> {
        lbic_core::plant::check_finite(u)?;
        let prev = self.q;
        let target = Self::steady(u).map(|q| q + self.offset);
        for d in 0..NUM_DOFS {
            self.q[d] += 0.2 * (target[d] - self.q[d]);
        }
        self.steps += 1;
        Ok(self.obs(Some(prev)))
    }
    fn rest_q_rad(&self) -> [f64; NUM_DOFS] {
        REST_Q_RAD
    }
    fn stats(&self) -> PlantStats {
        PlantStats {
            steps: self.steps,
            ..PlantStats::default()
        }
    }
    fn name(&self) -> String {
        "first-order test plant".into()
    }
}

impl FirstOrder {
    fn obs(&self, prev: Option<[f64; NUM_DOFS]>) -> Observation {
        Observation {
            t_ns: self.steps as i64 * CONTROL_PERIOD_NS,
            q_rad: self.q,
            dq_radps: prev.map(|p| std::array::from_fn(|d| (self.q[d] - p[d]) / CONTROL_DT_S)),
            pressures: None,
        }
    }
}

/// Pamy2 configuration with short ramps for the tests.
fn fast_config() -> RobotConfig {
    let mut c = RobotConfig::pamy2();
    c.timing.startup_ramp_s = 0.1;
    c.timing.reset_ramp_s = 0.05;
    c.timing.settle_s = 0.25;
    c.timing.stop_ramp_s = 0.1;
    c.timing.hold_min_s = 0.05;
    c.timing.connect_timeout_ms = 1000.0;
    // Other work on two cores can hold a thread back for tens of ms: tests that are not
    // about the deadline use a long one (the silent-robot test too: the robot's 20 ms
    // deadline is measured by examples/hw_latency.rs, not asserted).
    c.timing.reply_deadline_ms = 200.0;
    // The posture controller's gains are the arm's (negative on DoF0-2); this plant's
    // gains are all positive: it has its own test below.
    c.posture.enabled = false;
    c
}

fn start(faults: Faults) -> (Emulator, Pamy2Driver) {
    start_with(faults, fast_config())
}

fn start_with(faults: Faults, mut cfg: RobotConfig) -> (Emulator, Pamy2Driver) {
    let mut opts = EmulatorOptions::new("127.0.0.1:0");
    opts.config = fast_config();
    opts.faults = faults;
    let emu = Emulator::spawn(Box::new(FirstOrder::new()), opts).unwrap();
    cfg.address = emu.local_addr().to_string();
    let driver = Pamy2Driver::connect(cfg, Arc::new(AtomicBool::new(false))).unwrap();
    (emu, driver)
}

/// Wire-order minimum pressures of the configuration, bar (what the encoder sends).
fn wire_min() -> [[f32; 2]; NUM_DOFS] {
    fast_config().wire_limits().min_bar
}

fn pressures(c: &LoggedCommand) -> [[f32; 2]; NUM_DOFS] {
    std::array::from_fn(|d| {
        [
            c.command.joints[d].pressure_ago_bar,
            c.command.joints[d].pressure_ant_bar,
        ]
    })
}

/// After a stop: the driver ends with the minimum pressures, and the commands after the
/// stop never rise.
fn assert_ramped_down(emu: &Emulator, driver: &mut Pamy2Driver) {
    let stop_at = driver.stop_instant().expect("stopped");
    let report = driver.finish();
    assert!(report.reached_minimum, "{report:?}");
    assert!(driver.is_finished());
    // The emulator's thread logs what it receives: on a loaded machine the last telegrams
    // can still be in its socket when the driver returns, so wait (up to 1 s) for them.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(1);
    let mut log = emu.commands();
    while log.last().map(pressures) != Some(wire_min()) && std::time::Instant::now() < deadline {
        std::thread::sleep(std::time::Duration::from_millis(5));
        log = emu.commands();
    }
    let last = log.last().unwrap();
    assert_eq!(
        pressures(last),
        wire_min(),
        "last command is the minimum pressures"
    );
    let after: Vec<_> = log.iter().filter(|c| c.at > stop_at).collect();
    assert!(
        after.len() >= 10,
        "ramp and hold sent ({} telegrams)",
        after.len()
    );
    for w in after.windows(2) {
        let (a, b) = (pressures(w[0]), pressures(w[1]));
        for d in 0..NUM_DOFS {
            for m in 0..2 {
                assert!(
                    b[d][m] <= a[d][m] + 1e-6,
                    "DoF{d} muscle {m} rose during the ramp down"
                );
            }
        }
    }
}

fn run_until_error(driver: &mut Pamy2Driver, u: &[f64; NUM_DOFS], max_steps: usize) -> PlantError {
    for _ in 0..max_steps {
        if let Err(e) = driver.step(u) {
            return e;
        }
    }
    panic!("no stop within {max_steps} steps");
}

#[test]
fn steps_track_the_plant() {
    let _g = serial();
    let (emu, mut driver) = start(Faults::default());
    let obs0 = driver.reset().unwrap();
    assert_eq!(obs0.t_ns, 0);
    for d in 0..NUM_DOFS {
        assert!(
            (obs0.q_rad[d] - REST_Q_RAD[d]).abs() < 0.02,
            "near rest after the anchors' ramp"
        );
    }
    // After the ramp the robot sees the anchors.
    let anchors = fast_config().anchor_pressures();
    let u = [1000.0, -2000.0, 1500.0, -800.0];
    let mut last_t = 0;
    let t_start = Instant::now();
    for k in 0..150 {
        let sent = Instant::now();
        let obs = driver.step(&u).unwrap();
        // (A period without a new reply repeats the last one's time stamp.)
        assert!(obs.t_ns >= last_t, "time stamps never go back");
        last_t = obs.t_ns;
        if k == 0 {
            // The first step returns at the end of its 10 ms period.
            assert!(sent.elapsed() >= Duration::from_millis(9));
        }
    }
    let elapsed = t_start.elapsed().as_secs_f64();
    assert!(
        elapsed >= 1.49,
        "150 steps take 1.5 s of wall clock, took {elapsed}"
    );
    let obs = driver.step(&u).unwrap();
    let want = FirstOrder::steady(&u);
    for d in 0..NUM_DOFS {
        // f32 degrees on the wire: 1e-6 rad.
        assert!(
            (obs.q_rad[d] - want[d]).abs() < 1e-5,
            "DoF{d}: {} vs {}",
            obs.q_rad[d],
            want[d]
        );
        assert!(obs.dq_radps.unwrap()[d].abs() < 1e-3);
    }
    // The telegrams carry the commanded pressures in bar, DoF3's muscles swapped.
    let last = emu.last_command().unwrap().command;
    for d in 0..3 {
        assert_eq!(
            last.joints[d].pressure_ago_bar,
            units_to_bar(anchors[d][0] + u[d]) as f32
        );
        assert_eq!(
            last.joints[d].pressure_ant_bar,
            units_to_bar(anchors[d][1] - u[d]) as f32
        );
    }
    assert_eq!(
        last.joints[3].pressure_ago_bar,
        units_to_bar(anchors[3][1] - u[3]) as f32
    );
    assert_eq!(
        last.joints[3].pressure_ant_bar,
        units_to_bar(anchors[3][0] + u[3]) as f32
    );
    assert_eq!(
        (last.connection, last.control, last.joints[1].angle),
        (1, 1, 0.0)
    );
    // Observed pressures: the emulator reports the commanded ones.
    let p = obs.pressures.unwrap();
    assert!((p[1][0] - (anchors[1][0] + u[1])).abs() < 0.05, "{p:?}");
    assert!((p[3][1] - (anchors[3][1] - u[3])).abs() < 0.05, "{p:?}");
    // A command beyond the limits is clipped and counted (on DoF2, where the clipped
    // command's steady angle stays inside the joint range: this plant's DoF0 gain would
    // take the arm out of it and the supervisor would stop the run).
    driver.step(&[u[0], u[1], 1e6, u[3]]).unwrap();
    assert_eq!(driver.stats().clipped, [0, 0, 1, 0]);
    let link = driver.link_stats();
    let report = driver.finish();
    assert_eq!(report.stop, StopReason::Shutdown);
    assert!(report.reached_minimum);
    assert_eq!(pressures(&emu.last_command().unwrap()), wire_min());
    let er = emu.stop();
    assert_eq!(
        (link.lost, link.malformed, link.duplicates),
        (0, 0, 0),
        "{link:?}"
    );
    assert!(link.received > 500 && link.sent > 500, "{link:?}");
    assert!(er.commands >= report.link.sent - 5, "{er:?} vs {report:?}");
    eprintln!("steps_track_the_plant: link {link:?}");
}

/// A stall of the whole machine (other work on its two cores holds every thread back,
/// seen here as ~100 ms) shows in the driver's own counters as a late exchange tick.
fn stalled(driver: &Pamy2Driver) -> bool {
    driver.link_stats().max_lateness_us > 10_000
}

#[test]
fn silent_robot_stops_after_the_reply_deadline_and_ramps_down() {
    // The stop must come after the reply deadline, never before, and within a bound loose
    // enough for a loaded test machine (a 200 ms deadline here; the robot's 20 ms deadline
    // and its 19.8-22.5 ms stop latency are measured by examples/hw_latency.rs, not asserted:
    // no timing bound tighter than the machine's stalls goes into the suite).
    let _g = serial();
    let mut cfg = fast_config();
    cfg.timing.reply_deadline_ms = 200.0;
    let u = [200.0, 100.0, -300.0, 50.0];
    // A run is repeated only when the driver itself saw the machine stall (up to 5 runs).
    for attempt in 1..=5 {
        let (emu, mut driver) = start_with(Faults::default(), cfg.clone());
        let warm = driver.reset().is_ok() && (0..20).all(|_| driver.step(&u).is_ok());
        if !warm {
            assert!(
                stalled(&driver),
                "tripped before the silence without a stall: {:?}",
                driver.stop_reason()
            );
            eprintln!("silent robot: run {attempt} stalled before the silence, again");
            continue;
        }
        emu.control().set_silent(true);
        let e = run_until_error(&mut driver, &u, 50);
        assert!(e.to_string().contains("no reply from the robot"), "{e}");
        let reason = driver.stop_reason().unwrap();
        assert_eq!(reason.code(), "no_reply");
        let latency = driver.stop_instant().unwrap() - emu.control().silenced_at().unwrap();
        eprintln!(
            "silent robot: stop {:.1} ms after the robot went silent ({reason}), run {attempt}",
            latency.as_secs_f64() * 1e3
        );
        if latency >= Duration::from_millis(1000) && stalled(&driver) {
            continue;
        }
        assert!(
            latency < Duration::from_millis(1000),
            "stop after {latency:?}"
        );
        assert!(
            latency >= Duration::from_millis(190),
            "not before the deadline: {latency:?}"
        );
        assert_ramped_down(&emu, &mut driver);
        // Further steps fail with the reason.
        let e = driver.step(&u).unwrap_err();
        assert!(e.to_string().contains("no reply"), "{e}");
        assert!(driver.reset().is_err());
        return;
    }
    panic!("the machine stalled in every run");
}

#[test]
fn quick_stop_stops_and_ramps_down() {
    let _g = serial();
    let (emu, mut driver) = start(Faults::default());
    driver.reset().unwrap();
    let u = [0.0; NUM_DOFS];
    for _ in 0..10 {
        driver.step(&u).unwrap();
    }
    emu.control().set_quick_stop(true);
    let e = run_until_error(&mut driver, &u, 20);
    assert!(e.to_string().contains("quick stop"), "{e}");
    assert_eq!(driver.stop_reason(), Some(StopReason::QuickStop));
    assert_ramped_down(&emu, &mut driver);
}

#[test]
fn low_supply_pressure_stops() {
    let _g = serial();
    let (emu, mut driver) = start(Faults::default());
    driver.reset().unwrap();
    emu.control().set_supply_bar(Some(3.2));
    let e = run_until_error(&mut driver, &[0.0; NUM_DOFS], 20);
    assert!(e.to_string().contains("supply pressure 3.200 bar"), "{e}");
    assert_ramped_down(&emu, &mut driver);
}

#[test]
fn joint_out_of_range_stops() {
    let _g = serial();
    let (emu, mut driver) = start(Faults::default());
    driver.reset().unwrap();
    // DoF0's admissible range is -2500..1500 units: 1.5 rad at the top, beyond 85 deg.
    let e = run_until_error(&mut driver, &[1500.0, 0.0, 0.0, 0.0], 200);
    assert!(e.to_string().contains("DoF0 angle"), "{e}");
    assert!(matches!(
        driver.stop_reason(),
        Some(StopReason::JointOutOfRange { dof: 0, .. })
    ));
    assert_ramped_down(&emu, &mut driver);
}

#[test]
fn nan_command_is_refused_and_stops() {
    let _g = serial();
    let (emu, mut driver) = start(Faults::default());
    driver.reset().unwrap();
    driver.step(&[100.0; NUM_DOFS]).unwrap();
    let e = driver.step(&[0.0, f64::NAN, 0.0, 0.0]).unwrap_err();
    assert!(
        matches!(e, PlantError::NonFiniteCommand { dof: 1, .. }),
        "{e:?}"
    );
    assert_eq!(driver.stats().refused, 1);
    assert!(matches!(
        driver.stop_reason(),
        Some(StopReason::NonFiniteCommand { dof: 1, .. })
    ));
    assert_ramped_down(&emu, &mut driver);
}

#[test]
fn truncated_and_garbage_datagrams() {
    let _g = serial();
    let (emu, mut driver) = start(Faults::default());
    driver.reset().unwrap();
    let u = [0.0; NUM_DOFS];
    let good = lbic_hw::telegram::Reply::default().encode();
    // A few are tolerated (limit: 5 in a row, 50 in all).
    let ctl = emu.control();
    ctl.inject(good[..459].to_vec());
    ctl.inject(vec![0xFF; 7]);
    ctl.inject(vec![0x00; 1000]);
    for _ in 0..20 {
        driver.step(&u).unwrap();
    }
    assert_eq!(driver.link_stats().malformed, 3);
    assert!(driver.stop_reason().is_none());
    // A burst is not.
    for n in [0usize, 1, 44, 91, 92, 300, 459, 461, 600, 1500] {
        ctl.inject(vec![0xA5; n]);
    }
    let e = run_until_error(&mut driver, &u, 20);
    assert!(
        e.to_string().contains("malformed datagrams in a row"),
        "{e}"
    );
    assert!(matches!(
        driver.stop_reason(),
        Some(StopReason::Malformed { consecutive: 6, .. })
    ));
    assert_ramped_down(&emu, &mut driver);
}

#[test]
fn ten_percent_loss_completes_and_is_reported() {
    let _g = serial();
    let (emu, mut driver) = start(Faults {
        loss: 0.10,
        seed: 7,
        ..Faults::default()
    });
    driver.reset().unwrap();
    for k in 0..200 {
        let u = [500.0 * (k as f64 * 0.05).sin(), 0.0, 0.0, 0.0];
        driver.step(&u).unwrap();
    }
    let report = driver.finish();
    assert_eq!(report.stop, StopReason::Shutdown);
    let er = emu.stop();
    let l = report.link;
    let frac = l.lost as f64 / (l.received + l.lost) as f64;
    eprintln!(
        "10 % loss: driver {l:?}; emulator dropped {} of {}",
        er.dropped, er.replies_made
    );
    assert!((0.06..0.14).contains(&frac), "lost fraction {frac}");
    // The driver's count (gaps in the telegram index) matches the emulator's drops,
    // up to drops before the first or after the last reply the driver saw.
    assert!(
        l.lost <= er.dropped && er.dropped - l.lost <= 5,
        "{l:?} vs {er:?}"
    );
    assert!(l.missed_periods > 0);
}

#[test]
fn delay_and_duplicates_are_tolerated() {
    let _g = serial();
    let (emu, mut driver) = start(Faults {
        delay_ms: 4.0,
        duplicate: 0.2,
        seed: 3,
        ..Faults::default()
    });
    driver.reset().unwrap();
    for _ in 0..100 {
        driver.step(&[300.0, 0.0, 0.0, 0.0]).unwrap();
    }
    let report = driver.finish();
    assert_eq!(report.stop, StopReason::Shutdown);
    let er = emu.stop();
    assert!(
        report.link.duplicates > 0 && report.link.duplicates <= er.duplicated,
        "{report:?} {er:?}"
    );
    assert_eq!(report.link.lost, 0);
}

#[test]
fn stop_request_mid_run_ramps_down_and_ends_cleanly() {
    let _g = serial();
    let (emu, mut driver) = start(Faults::default());
    driver.reset().unwrap();
    let flag = driver.stop_flag();
    let u = [800.0, -500.0, 400.0, 0.0];
    for _ in 0..30 {
        driver.step(&u).unwrap();
    }
    flag.store(true, Ordering::SeqCst);
    let e = run_until_error(&mut driver, &u, 10);
    assert!(e.to_string().contains("stop requested"), "{e}");
    assert_eq!(driver.stop_reason(), Some(StopReason::StopRequested));
    assert_ramped_down(&emu, &mut driver);
    driver.shutdown().unwrap();
    let report = driver.finish();
    assert_eq!(report.stop, StopReason::StopRequested);
    assert_eq!(report.plant.steps, 30, "the failed step is not counted");
}

#[test]
fn drop_ramps_down() {
    let _g = serial();
    let (emu, mut driver) = start(Faults::default());
    driver.reset().unwrap();
    for _ in 0..10 {
        driver.step(&[1000.0, 0.0, 0.0, 0.0]).unwrap();
    }
    let before = emu.last_command().unwrap();
    drop(driver);
    let log = emu.commands();
    assert_ne!(pressures(&before), wire_min());
    assert_eq!(pressures(log.last().unwrap()), wire_min());
}

#[test]
fn no_robot_fails_at_the_connect_timeout() {
    let _g = serial();
    // A port with nobody behind it.
    let port = std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let mut cfg = fast_config();
    cfg.address = format!("127.0.0.1:{port}");
    cfg.timing.connect_timeout_ms = 200.0;
    let t = Instant::now();
    let e = Pamy2Driver::connect(cfg, Arc::new(AtomicBool::new(false)))
        .err()
        .unwrap();
    assert!(
        matches!(e, HwError::Stopped(StopReason::NoReply { .. })),
        "{e:?}"
    );
    assert!(e.to_string().contains("no reply"), "{e}");
    assert!(t.elapsed() >= Duration::from_millis(200));
    assert!(t.elapsed() < Duration::from_secs(5));
    let bad = RobotConfig {
        address: "nonexistent.invalid:4700".into(),
        ..fast_config()
    };
    assert!(matches!(
        Pamy2Driver::connect(bad, Arc::new(AtomicBool::new(false))),
        Err(HwError::Resolve { .. })
    ));
}

#[test]
fn step_before_reset_is_refused() {
    let _g = serial();
    let (_emu, mut driver) = start(Faults::default());
    let e = driver.step(&[0.0; NUM_DOFS]).unwrap_err();
    assert!(e.to_string().contains("call reset first"), "{e}");
    assert!(driver.stop_reason().is_none());
}

#[test]
fn serve_ends_on_the_stop_flag() {
    let _g = serial();
    let stop = Arc::new(AtomicBool::new(false));
    let s2 = Arc::clone(&stop);
    let mut opts = EmulatorOptions::new("127.0.0.1:0");
    opts.config = fast_config();
    let h = std::thread::spawn(move || Emulator::serve(Box::new(FirstOrder::new()), opts, s2));
    std::thread::sleep(Duration::from_millis(100));
    stop.store(true, Ordering::SeqCst);
    let report = h.join().unwrap().unwrap();
    assert_eq!(report.commands, 0);
    // A bad bind address is an error naming it.
    let e = Emulator::serve(
        Box::new(FirstOrder::new()),
        EmulatorOptions::new("256.0.0.1:0"),
        Arc::new(AtomicBool::new(false)),
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains("256.0.0.1:0"), "{e}");
}

#[test]
fn reset_moves_the_arm_to_rest_with_the_posture_controller() {
    let _s = serial();
    // The plant rests 0.1 rad off the rest posture at u = 0: only a closed loop brings
    // it back. Gains for its positive gains (the arm's are negative on DoF0-2).
    let mut plant = FirstOrder::new();
    plant.offset = 0.1;
    let mut opts = EmulatorOptions::new("127.0.0.1:0");
    opts.config = fast_config();
    let emu = Emulator::spawn(Box::new(plant), opts).unwrap();
    let mut cfg = fast_config();
    cfg.address = emu.local_addr().to_string();
    cfg.posture.enabled = true;
    cfg.posture.kp = GAIN.map(|g| 0.5 / g);
    cfg.posture.ki = GAIN.map(|g| 2.0 / g);
    cfg.posture.kd = [0.0; NUM_DOFS];
    cfg.posture.max_du_per_step = 1000.0;
    cfg.posture.max_integral_units = 2000.0;
    let mut driver = Pamy2Driver::connect(cfg, Arc::new(AtomicBool::new(false))).unwrap();
    let obs = driver.reset().unwrap();
    for d in 0..NUM_DOFS {
        assert!(
            (obs.q_rad[d] - REST_Q_RAD[d]).abs() < 0.03,
            "DoF{d} at {} after reset, rest {}",
            obs.q_rad[d],
            REST_Q_RAD[d]
        );
    }
    let r = driver.finish();
    assert_eq!((r.resets, r.posture_timeouts), (1, 0), "{r:?}");
    assert!(r.reached_minimum);
    drop(emu);
}

#[test]
fn hold_keeps_the_arm_at_rest_after_reset() {
    let _g = serial();
    let (emu, mut driver) = start(Faults::default());
    let first = driver.reset().unwrap();
    let rest = driver.rest_q_rad();
    let mut worst = 0.0f64;
    for _ in 0..150 {
        let o = driver.hold().unwrap();
        for d in 0..NUM_DOFS {
            worst = worst.max((o.q_rad[d] - rest[d]).abs());
        }
    }
    // The posture controller ends within 0.02 rad of rest; held for 1.5 s it stays there.
    let start_off = (0..NUM_DOFS)
        .map(|d| (first.q_rad[d] - rest[d]).abs())
        .fold(0.0, f64::max);
    assert!(
        worst < 0.05,
        "held {worst} rad from rest (after reset {start_off})"
    );
    // Holds are steps of the link, not of the run: the run's step count is unchanged.
    assert_eq!(driver.stats().steps, 0);
    driver.step(&[0.0; NUM_DOFS]).unwrap();
    assert_eq!(driver.stats().steps, 1);
    drop(emu);
}
