//! A Pamy2 emulator: a UDP server that serves any [`Plant`] with the robot's telegrams.
//!
//! Every exchange period (2 ms, 500 Hz) it reads the command telegrams that arrived (the
//! sender of the latest valid one is the client) and sends the client one reply (until
//! the client has sent nothing for 1 s); it steps the plant (10 ms a step) with the
//! pressure difference of the latest command, one exchange tick after each step of the
//! client, or every `exchange_ticks_per_step` ticks (5: 10 ms) when the client holds its
//! command or with [`PlantClock::Free`] ([`EmulatorOptions::plant_clock`]; module
//! [`crate::step_clock`] says why). Replies carry the latest observation: angles and
//! speeds in the robot's degrees through the inverse of the configuration's
//! [`WireMap`](crate::config::WireMap), measured pressures in bar (the plant's, or the
//! commanded ones if it reports none), the echoed set points, the supply pressure, a
//! telegram index that counts every reply made (dropped ones included).
//!
//! The pressure difference of a command is `u = ((p_ago - anchor_ago) - (p_ant -
//! anchor_ant)) / 2` in units (the plant seam knows only differences; minimum pressures
//! thus read as the difference of the minima).
//!
//! Faults ([`Faults`]), each drawn from a seeded stream: reply loss, delay, duplication,
//! a silent robot, the quick-stop flag, a low supply pressure (each from a time after the
//! first command, or switched at run time through [`EmulatorControl`]), and raw datagrams
//! injected by the caller (truncated or garbage telegrams).

use std::collections::VecDeque;
use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use lbic_core::{NUM_DOFS, Observation, Plant, derive_seed};
use serde::Serialize;

use crate::config::RobotConfig;
use crate::driver::HwError;
use crate::step_clock::{PlantClock, StepClock, StepClockStats};
use crate::telegram::{COMMAND_LEN, Command, JointData, Reply, units_to_bar};

/// Faults to inject.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Faults {
    /// Probability that a reply is dropped, 0..1.
    pub loss: f64,
    /// Delay of every reply, ms (rounded up to the exchange period).
    pub delay_ms: f64,
    /// Probability that a reply is sent twice, 0..1.
    pub duplicate: f64,
    /// The robot stops replying this long after the first command, s.
    pub silent_after_s: Option<f64>,
    /// The quick-stop flag rises this long after the first command, s.
    pub quick_stop_after_s: Option<f64>,
    /// The supply pressure drops to `low_supply_bar` this long after the first command, s.
    pub low_supply_after_s: Option<f64>,
    /// Normal supply pressure, bar.
    pub supply_bar: f64,
    /// Supply pressure after the drop, bar.
    pub low_supply_bar: f64,
    /// Master seed of the fault draws.
    pub seed: u64,
}

impl Default for Faults {
    fn default() -> Self {
        Self {
            loss: 0.0,
            delay_ms: 0.0,
            duplicate: 0.0,
            silent_after_s: None,
            quick_stop_after_s: None,
            low_supply_after_s: None,
            supply_bar: 6.0,
            low_supply_bar: 3.0,
            seed: 0,
        }
    }
}

impl Faults {
    /// Checks the probabilities (0..=1), delay and times (finite, >= 0) and pressures; the
    /// error names the field.
    pub fn validate(&self) -> Result<(), crate::config::ConfigError> {
        let bad = |field: &str, reason: String| {
            Err(crate::config::ConfigError::Invalid {
                path: None,
                field: format!("faults.{field}"),
                reason,
            })
        };
        for (name, p) in [("loss", self.loss), ("duplicate", self.duplicate)] {
            if !(0.0..=1.0).contains(&p) {
                return bad(name, format!("must be a probability in 0..=1, got {p}"));
            }
        }
        for (name, v) in [
            ("delay_ms", Some(self.delay_ms)),
            ("silent_after_s", self.silent_after_s),
            ("quick_stop_after_s", self.quick_stop_after_s),
            ("low_supply_after_s", self.low_supply_after_s),
            ("supply_bar", Some(self.supply_bar)),
            ("low_supply_bar", Some(self.low_supply_bar)),
        ] {
            if let Some(v) = v
                && !(v.is_finite() && v >= 0.0)
            {
                return bad(name, format!("must be finite and >= 0, got {v}"));
            }
        }
        Ok(())
    }
}

/// How to run the emulator.
#[derive(Debug, Clone, PartialEq)]
pub struct EmulatorOptions {
    /// Address to bind, `HOST:PORT` (port 0: any free port).
    pub bind: String,
    /// The robot configuration whose wire map, anchors and exchange period it uses.
    pub config: RobotConfig,
    /// Faults to inject.
    pub faults: Faults,
    /// Exchange ticks per plant step (5: the plant at 100 Hz with a 2 ms exchange).
    pub exchange_ticks_per_step: u32,
    /// Which clock steps the plant ([`PlantClock::FollowClient`] by default: one tick after
    /// each step of the client; module [`crate::step_clock`]).
    pub plant_clock: PlantClock,
    /// Real-time settings of the emulator's thread (default: none). A robot is its own
    /// machine; an emulator sharing a loaded machine with the driver can be given
    /// `SCHED_FIFO` and a CPU of its own so that the driver's figures are the driver's.
    pub realtime: crate::rt::RtRequest,
}

impl EmulatorOptions {
    /// Options for `bind` with the Pamy2 configuration and no faults.
    pub fn new(bind: &str) -> Self {
        Self {
            bind: bind.to_string(),
            config: RobotConfig::pamy2(),
            faults: Faults::default(),
            exchange_ticks_per_step: 5,
            plant_clock: PlantClock::default(),
            realtime: crate::rt::RtRequest::default(),
        }
    }
}

/// Switches of a running emulator.
#[derive(Debug, Default)]
pub struct EmulatorControl {
    stop: AtomicBool,
    silent: AtomicBool,
    quick_stop: AtomicBool,
    /// f32 bits of an overriding supply pressure (0: none).
    supply_override: AtomicU32,
    inject: Mutex<VecDeque<Vec<u8>>>,
    silenced_at: Mutex<Option<Instant>>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl EmulatorControl {
    /// Asks the emulator to end.
    pub fn request_stop(&self) {
        self.stop.store(true, Ordering::SeqCst);
    }
    /// The robot stops (true) or resumes (false) replying.
    pub fn set_silent(&self, silent: bool) {
        if silent {
            lock(&self.silenced_at).get_or_insert_with(Instant::now);
        }
        self.silent.store(silent, Ordering::SeqCst);
    }
    /// Raises or lowers the quick-stop flag.
    pub fn set_quick_stop(&self, pushed: bool) {
        self.quick_stop.store(pushed, Ordering::SeqCst);
    }
    /// Overrides the supply pressure, bar (`None`: back to the configured one).
    pub fn set_supply_bar(&self, bar: Option<f32>) {
        self.supply_override
            .store(bar.map(|b| b.to_bits()).unwrap_or(0), Ordering::SeqCst);
    }
    /// Sends `bytes` to the client as one datagram at the next tick.
    pub fn inject(&self, bytes: Vec<u8>) {
        lock(&self.inject).push_back(bytes);
    }
    /// When the robot went silent, if it did.
    pub fn silenced_at(&self) -> Option<Instant> {
        *lock(&self.silenced_at)
    }
}

/// What the emulator did.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct EmulatorReport {
    /// Valid command telegrams received.
    pub commands: u64,
    /// Datagrams received that were not a 92-byte command.
    pub malformed_commands: u64,
    /// Replies made (sent, dropped or held back while silent).
    pub replies_made: u64,
    /// Reply datagrams sent (duplicates included).
    pub datagrams_sent: u64,
    /// Replies dropped by the loss fault.
    pub dropped: u64,
    /// Replies sent twice.
    pub duplicated: u64,
    /// Replies not sent because the robot was silent.
    pub silenced: u64,
    /// Plant steps.
    pub plant_steps: u64,
    /// Plant steps that failed, and the last error.
    pub plant_errors: u64,
    /// The last plant error.
    pub last_plant_error: Option<String>,
    /// Commands whose pressures were not finite (the plant kept the last valid one).
    pub non_finite_commands: u64,
    /// What the system granted of [`EmulatorOptions::realtime`].
    pub realtime: crate::rt::RtStatus,
    /// The clock that stepped the plant.
    pub plant_clock: PlantClock,
    /// The steps of the client it saw and how the plant's steps met them.
    pub step_clock: StepClockStats,
}

/// A received command and its arrival.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoggedCommand {
    /// Arrival instant.
    pub at: Instant,
    /// The decoded telegram.
    pub command: Command,
}

/// The commanded pressures of a telegram, bar, per DoF (agonist, antagonist).
fn set_points(c: &Command) -> [[f32; 2]; NUM_DOFS] {
    std::array::from_fn(|d| [c.joints[d].pressure_ago_bar, c.joints[d].pressure_ant_bar])
}

/// A client that sent no command for this long gets no more replies.
const CLIENT_TIMEOUT: Duration = Duration::from_secs(1);

/// Most recent commands kept in the log.
const LOG_CAPACITY: usize = 20_000;

/// A running emulator (its own thread).
pub struct Emulator {
    addr: SocketAddr,
    control: Arc<EmulatorControl>,
    log: Arc<Mutex<VecDeque<LoggedCommand>>>,
    thread: Option<JoinHandle<EmulatorReport>>,
}

/// SplitMix64: the fault draws (every one from the seed).
struct Draws(u64);

impl Draws {
    fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn bind(addr: &str) -> Result<UdpSocket, HwError> {
    let a = addr
        .to_socket_addrs()
        .map_err(|e| HwError::Resolve {
            address: addr.to_string(),
            reason: e.to_string(),
        })?
        .next()
        .ok_or_else(|| HwError::Resolve {
            address: addr.to_string(),
            reason: "no address".into(),
        })?;
    UdpSocket::bind(a).map_err(|e| HwError::Socket {
        what: format!("bind {addr}"),
        reason: e.to_string(),
    })
}

impl Emulator {
    /// Binds `opts.bind` and serves `plant` in a new thread until [`stop`](Self::stop).
    pub fn spawn(plant: Box<dyn Plant + Send>, opts: EmulatorOptions) -> Result<Self, HwError> {
        opts.config.validate()?;
        opts.faults.validate()?;
        if opts.exchange_ticks_per_step == 0 {
            return Err(HwError::Config(crate::config::ConfigError::Invalid {
                path: None,
                field: "exchange_ticks_per_step".into(),
                reason: "must be at least 1".into(),
            }));
        }
        let socket = bind(&opts.bind)?;
        let addr = socket.local_addr().map_err(|e| HwError::Socket {
            what: "local address".into(),
            reason: e.to_string(),
        })?;
        let control = Arc::new(EmulatorControl::default());
        let log = Arc::new(Mutex::new(VecDeque::new()));
        let server = Server {
            socket,
            opts,
            control: Arc::clone(&control),
            log: Arc::clone(&log),
        };
        let thread = std::thread::Builder::new()
            .name("pamy2-emulator".into())
            .spawn(move || server.run(plant))
            .map_err(|e| HwError::Socket {
                what: "spawn emulator thread".into(),
                reason: e.to_string(),
            })?;
        Ok(Self {
            addr,
            control,
            log,
            thread: Some(thread),
        })
    }

    /// Binds `opts.bind` and serves `plant` in the calling thread until `stop` becomes
    /// true (the binary sets it from SIGINT / SIGTERM). For `lbic emulate pamy2`.
    pub fn serve(
        plant: Box<dyn Plant + Send>,
        opts: EmulatorOptions,
        stop: Arc<AtomicBool>,
    ) -> Result<EmulatorReport, HwError> {
        let mut emu = Self::spawn(plant, opts)?;
        while !stop.load(Ordering::SeqCst) && emu.thread.as_ref().is_some_and(|t| !t.is_finished())
        {
            std::thread::sleep(Duration::from_millis(20));
        }
        Ok(emu.finish())
    }

    /// The bound address (the port chosen when bound to port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Run-time switches.
    pub fn control(&self) -> Arc<EmulatorControl> {
        Arc::clone(&self.control)
    }

    /// The most recent commands received (up to 20000), oldest first.
    pub fn commands(&self) -> Vec<LoggedCommand> {
        lock(&self.log).iter().copied().collect()
    }

    /// The latest command received.
    pub fn last_command(&self) -> Option<LoggedCommand> {
        lock(&self.log).back().copied()
    }

    /// Stops the emulator and returns its report.
    pub fn stop(mut self) -> EmulatorReport {
        self.finish()
    }

    fn finish(&mut self) -> EmulatorReport {
        self.control.request_stop();
        self.thread
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default()
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        let _ = self.finish();
    }
}

struct Server {
    socket: UdpSocket,
    opts: EmulatorOptions,
    control: Arc<EmulatorControl>,
    log: Arc<Mutex<VecDeque<LoggedCommand>>>,
}

impl Server {
    fn run(self, mut plant: Box<dyn Plant + Send>) -> EmulatorReport {
        let mut rep = EmulatorReport {
            realtime: crate::rt::apply(&self.opts.realtime),
            ..EmulatorReport::default()
        };
        let cfg = &self.opts.config;
        let f = &self.opts.faults;
        let period = Duration::from_micros(cfg.timing.exchange_period_us);
        let mut clock = StepClock::new(self.opts.plant_clock, self.opts.exchange_ticks_per_step);
        rep.plant_clock = clock.clock();
        // The set points of the latest command at the previous tick (a change is a step of
        // the client, or a ramp).
        let mut prev_set: Option<[[f32; 2]; NUM_DOFS]> = None;
        let delay_ticks = (f.delay_ms * 1000.0 / cfg.timing.exchange_period_us as f64)
            .ceil()
            .max(0.0) as u64;
        let mut loss = Draws(derive_seed(f.seed, "emulator.loss"));
        let mut dup = Draws(derive_seed(f.seed, "emulator.duplicate"));
        let epoch = Instant::now();
        let us = |t: Instant| t.saturating_duration_since(epoch).as_micros() as u32;
        let mut obs: Observation = match plant.reset() {
            Ok(o) => o,
            Err(e) => {
                rep.plant_errors += 1;
                rep.last_plant_error = Some(e.to_string());
                Observation {
                    t_ns: 0,
                    q_rad: plant.rest_q_rad(),
                    dq_radps: None,
                    pressures: None,
                }
            }
        };
        let mut obs_at = epoch;
        let mut client: Option<SocketAddr> = None;
        let mut last_cmd: Option<(Instant, Command)> = None;
        let mut first_cmd: Option<Instant> = None;
        let mut u = [0.0; NUM_DOFS];
        let mut telegram_index: u32 = 0;
        let mut queue: VecDeque<(u64, Vec<u8>)> = VecDeque::new();
        let mut buf = [0u8; 2048];
        let mut tick: u64 = 0;
        if let Err(e) = self.socket.set_nonblocking(true) {
            rep.last_plant_error = Some(format!("socket cannot be set non-blocking: {e}"));
            return rep;
        }
        while !self.control.stop.load(Ordering::SeqCst) {
            let due = epoch + period * tick as u32;
            // Receive until the tick is due.
            loop {
                let now = Instant::now();
                if now + Duration::from_micros(20) >= due {
                    break;
                }
                match self.socket.recv_from(&mut buf) {
                    Ok((n, src)) => {
                        let at = Instant::now();
                        if n != COMMAND_LEN {
                            rep.malformed_commands += 1;
                            continue;
                        }
                        let Ok(c) = Command::decode(&buf[..n]) else {
                            rep.malformed_commands += 1;
                            continue;
                        };
                        rep.commands += 1;
                        client = Some(src);
                        first_cmd.get_or_insert(at);
                        last_cmd = Some((at, c));
                        let mut log = lock(&self.log);
                        if log.len() >= LOG_CAPACITY {
                            log.pop_front();
                        }
                        log.push_back(LoggedCommand { at, command: c });
                    }
                    Err(e) => match e.kind() {
                        // Nothing waiting: look again within 0.2 ms (a socket read
                        // timeout would be rounded up to the kernel's tick).
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut => {
                            std::thread::sleep((due - now).min(Duration::from_micros(200)));
                        }
                        // An earlier reply went to a closed port; wait for the next client.
                        _ => std::thread::sleep(Duration::from_micros(200)),
                    },
                }
            }
            let now = Instant::now();
            // Timed faults, relative to the first command.
            if let Some(t0) = first_cmd {
                let since = now.saturating_duration_since(t0).as_secs_f64();
                if f.silent_after_s.is_some_and(|s| since >= s)
                    && !self.control.silent.load(Ordering::SeqCst)
                {
                    self.control.set_silent(true);
                }
                if f.quick_stop_after_s.is_some_and(|s| since >= s) {
                    self.control.set_quick_stop(true);
                }
                if f.low_supply_after_s.is_some_and(|s| since >= s)
                    && self.control.supply_override.load(Ordering::SeqCst) == 0
                {
                    self.control.set_supply_bar(Some(f.low_supply_bar as f32));
                }
            }
            // The plant at 100 Hz, with the latest command, on the plant clock.
            let set = last_cmd.as_ref().map(|(_, c)| set_points(c));
            let changed = set.is_some() && set != prev_set;
            prev_set = set;
            if client.is_some() && clock.tick(tick, changed) {
                if let Some((_, c)) = &last_cmd {
                    match self.command_u(c) {
                        Some(v) => u = v,
                        None => rep.non_finite_commands += 1,
                    }
                }
                match plant.step(&u) {
                    Ok(o) => {
                        obs = o;
                        obs_at = now;
                        rep.plant_steps += 1;
                    }
                    Err(e) => {
                        rep.plant_errors += 1;
                        rep.last_plant_error = Some(e.to_string());
                    }
                }
            }
            // One reply per tick to the client, while it keeps commanding.
            if last_cmd.is_some_and(|(at, _)| now.saturating_duration_since(at) > CLIENT_TIMEOUT) {
                client = None;
            }
            if let Some(dst) = client {
                telegram_index = telegram_index.wrapping_add(1);
                rep.replies_made += 1;
                let supply = match self.control.supply_override.load(Ordering::SeqCst) {
                    0 => f.supply_bar as f32,
                    bits => f32::from_bits(bits),
                };
                let reply = self.reply(
                    &obs,
                    last_cmd.as_ref().map(|c| &c.1),
                    [
                        tick as u32,
                        rep.commands as u32,
                        telegram_index,
                        us(now),
                        last_cmd.as_ref().map(|c| us(c.0)).unwrap_or(0),
                        us(obs_at),
                    ],
                    supply,
                );
                let bytes = reply.encode().to_vec();
                if self.control.silent.load(Ordering::SeqCst) {
                    rep.silenced += 1;
                } else if f.loss > 0.0 && loss.next_f64() < f.loss {
                    rep.dropped += 1;
                } else {
                    let twice = f.duplicate > 0.0 && dup.next_f64() < f.duplicate;
                    if twice {
                        rep.duplicated += 1;
                        queue.push_back((tick + delay_ticks, bytes.clone()));
                    }
                    queue.push_back((tick + delay_ticks, bytes));
                }
                for raw in lock(&self.control.inject).drain(..) {
                    queue.push_back((tick, raw));
                }
                while queue.front().is_some_and(|(t, _)| *t <= tick) {
                    if let Some((_, b)) = queue.pop_front()
                        && self.socket.send_to(&b, dst).is_ok()
                    {
                        rep.datagrams_sent += 1;
                    }
                }
            }
            // Next tick; skip the ones already past.
            let elapsed =
                Instant::now().saturating_duration_since(epoch).as_nanos() / period.as_nanos();
            tick = (tick + 1).max(elapsed as u64);
        }
        rep.step_clock = clock.stats();
        rep
    }

    /// The pressure difference of a command (units), `None` if a pressure is not finite.
    fn command_u(&self, c: &Command) -> Option<[f64; NUM_DOFS]> {
        let cfg = &self.opts.config;
        let bar =
            std::array::from_fn(|d| [c.joints[d].pressure_ago_bar, c.joints[d].pressure_ant_bar]);
        let p = cfg.wire.wire_bar_to_units(&bar);
        let pr = &cfg.pressures;
        let u: [f64; NUM_DOFS] = std::array::from_fn(|d| {
            ((p[d][0] - pr.anchor_ago[d]) - (p[d][1] - pr.anchor_ant[d])) / 2.0
        });
        u.iter().all(|v| v.is_finite()).then_some(u)
    }

    fn reply(&self, obs: &Observation, cmd: Option<&Command>, idx: [u32; 6], supply: f32) -> Reply {
        let w = &self.opts.config.wire;
        let set_points = cmd.map(|c| c.joints).unwrap_or_default();
        let measured_units = obs.pressures.unwrap_or_else(|| {
            let bar = std::array::from_fn(|d| {
                [
                    set_points[d].pressure_ago_bar,
                    set_points[d].pressure_ant_bar,
                ]
            });
            w.wire_bar_to_units(&bar)
        });
        let wire_bar = w.to_wire(measured_units.map(|m| m.map(units_to_bar)));
        let joints = std::array::from_fn(|d| {
            let angle = w.rad_to_angle_deg(d, obs.q_rad[d]);
            JointData {
                error_word: 0,
                encoder: (angle * 1000.0).round() as i32,
                angle_deg: angle as f32,
                speed_degps: obs
                    .dq_radps
                    .map(|dq| w.radps_to_speed_degps(d, dq[d]) as f32)
                    .unwrap_or(0.0),
                pressure_ago_bar: wire_bar[d][0] as f32,
                valve_ago: 0.0,
                pressure_ant_bar: wire_bar[d][1] as f32,
                valve_ant: 0.0,
            }
        });
        Reply {
            control_task_index: idx[0],
            set_point_cycle_index: idx[1],
            telegram_index: idx[2],
            not_close_srv: 1,
            send_time_us: idx[3],
            last_receive_time_us: idx[4],
            sensor_time_us: idx[5],
            actuator_time_us: idx[5],
            set_point_time_us: idx[4],
            operation: 1,
            control: cmd.map(|c| c.control).unwrap_or(0),
            pressure_mode: 1,
            quick_stop: u16::from(self.control.quick_stop.load(Ordering::SeqCst)),
            set_points,
            joints,
            supply_bar: supply,
            ring_bar: supply,
            ..Reply::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faults_are_checked_by_field() {
        assert!(Faults::default().validate().is_ok());
        let f = Faults {
            loss: 1.5,
            ..Faults::default()
        };
        assert!(
            f.validate()
                .unwrap_err()
                .to_string()
                .contains("faults.loss")
        );
        let f = Faults {
            silent_after_s: Some(-1.0),
            ..Faults::default()
        };
        assert!(
            f.validate()
                .unwrap_err()
                .to_string()
                .contains("faults.silent_after_s")
        );
        let f = Faults {
            delay_ms: f64::NAN,
            ..Faults::default()
        };
        assert!(
            f.validate()
                .unwrap_err()
                .to_string()
                .contains("faults.delay_ms")
        );
        let mut o = EmulatorOptions::new("127.0.0.1:0");
        o.exchange_ticks_per_step = 0;
        let e = Emulator::spawn(Box::new(Zero), o)
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("exchange_ticks_per_step"), "{e}");
    }

    #[test]
    fn draws_repeat_from_the_seed() {
        let mut a = Draws(derive_seed(3, "emulator.loss"));
        let mut b = Draws(derive_seed(3, "emulator.loss"));
        let xs: Vec<f64> = (0..100).map(|_| a.next_f64()).collect();
        assert!(xs.iter().all(|x| (0.0..1.0).contains(x)));
        assert!(
            xs.iter()
                .zip((0..100).map(|_| b.next_f64()))
                .all(|(x, y)| x.to_bits() == y.to_bits())
        );
        let mean = xs.iter().sum::<f64>() / 100.0;
        assert!((mean - 0.5).abs() < 0.15, "{mean}");
    }

    struct Zero;
    impl Plant for Zero {
        fn reset(&mut self) -> Result<Observation, lbic_core::PlantError> {
            self.step(&[0.0; NUM_DOFS])
        }
        fn step(&mut self, _u: &[f64; NUM_DOFS]) -> Result<Observation, lbic_core::PlantError> {
            Ok(Observation {
                t_ns: 0,
                q_rad: lbic_arm::REST_Q_RAD,
                dq_radps: None,
                pressures: None,
            })
        }
        fn rest_q_rad(&self) -> [f64; NUM_DOFS] {
            lbic_arm::REST_Q_RAD
        }
        fn stats(&self) -> lbic_core::PlantStats {
            lbic_core::PlantStats::default()
        }
        fn name(&self) -> String {
            "zero".into()
        }
    }
}
