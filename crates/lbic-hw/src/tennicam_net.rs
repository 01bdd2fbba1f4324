//! The tennicam stream over ZeroMQ ([`crate::zmtp`]): a SUB ball source and a PUB
//! emulator of the vision host.
//!
//! Frame time stamps are nanoseconds of the Unix epoch (`SystemTime`) on the publishing
//! host; on one host the subscriber's latency figures are then true latencies.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use lbic_core::derive_seed;

use crate::tennicam::{
    BallSample, BallSourceStats, BallStream, Frame, FrameTransform, TennicamError,
};

use crate::zmtp::{Publisher, Subscriber, ZmtpError};

fn zerr(e: ZmtpError) -> TennicamError {
    TennicamError::Transport(e.to_string())
}

/// Nanoseconds of the Unix epoch now (the clock of the frames' time stamps on one host).
pub fn unix_ns() -> i64 {
    crate::zmtp::unix_now_ns()
}

/// A SUB socket on a tennicam publisher, passing on each new frame once, in the world
/// frame. Each message is stamped with its arrival by the socket's reader thread; the
/// latency figures count the frames read fresh (`tennicam::BallStream::accept`), and
/// [`drain`](Self::drain) discards what queued while nobody read.
pub struct TennicamSubscriber {
    sock: Subscriber,
    stream: BallStream,
}

impl TennicamSubscriber {
    /// Connects to `endpoint` (`tcp://HOST:PORT`; the lab's is `tcp://rodau:7660`) and
    /// subscribes to every message.
    pub fn connect(endpoint: &str, transform: FrameTransform) -> Result<Self, TennicamError> {
        transform.validate()?;
        let sock = Subscriber::connect(endpoint).map_err(zerr)?;
        Ok(Self {
            sock,
            stream: BallStream::new(transform),
        })
    }

    /// Waits up to `timeout` for the next new frame (repeats and malformed messages are
    /// counted and skipped); `Ok(None)` at the timeout.
    pub fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<BallSample>, TennicamError> {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            let Some(msg) = self.sock.recv_stamped_timeout(left) else {
                return Ok(None);
            };
            if let Some(s) = self
                .stream
                .accept(&msg.body, msg.arrival_unix_ns, unix_ns())
            {
                return Ok(Some(s));
            }
        }
    }

    /// The next new frame among the messages already received (no wait).
    pub fn try_recv(&mut self) -> Option<BallSample> {
        while let Some(msg) = self.sock.try_recv_stamped() {
            if let Some(s) = self
                .stream
                .accept(&msg.body, msg.arrival_unix_ns, unix_ns())
            {
                return Some(s);
            }
        }
        None
    }

    /// Discards every message waiting in the queue (they queued while nobody read the
    /// source, e.g. during a reset); returns how many. Their frame ids still count for
    /// the de-duplication; they enter no latency figure (`drained` in the stats).
    pub fn drain(&mut self) -> u64 {
        self.stream.count_drain();
        let mut n = 0;
        while let Some(msg) = self.sock.try_recv_stamped() {
            self.stream.discard(&msg.body);
            n += 1;
        }
        n
    }

    /// Messages waiting in the queue now.
    pub fn queued(&self) -> usize {
        self.sock.queued()
    }

    /// Counters so far (messages, new frames, nulls, repeats, drained and stale counts,
    /// the fresh frames' latency and queue delay).
    pub fn stats(&self) -> BallSourceStats {
        let mut st = self.stream.stats();
        st.queue_full_dropped = self.sock.dropped();
        st
    }
}

/// A PUB socket that sends tennicam frames.
pub struct TennicamPublisher {
    sock: Publisher,
}

impl TennicamPublisher {
    /// Binds `endpoint` (`tcp://HOST:PORT`; port `*` picks a free one).
    pub fn bind(endpoint: &str) -> Result<Self, TennicamError> {
        Ok(Self {
            sock: Publisher::bind(endpoint).map_err(zerr)?,
        })
    }

    /// The bound endpoint, with the port chosen.
    pub fn endpoint(&self) -> &str {
        self.sock.endpoint()
    }

    /// Sends one frame to every subscriber; returns how many got it.
    pub fn publish(&self, f: &Frame) -> usize {
        self.sock.send(f.to_json().as_bytes())
    }

    /// Subscribers connected.
    pub fn subscribers(&self) -> usize {
        self.sock.peers()
    }
}

/// Options of the vision emulator.
#[derive(Debug, Clone, PartialEq)]
pub struct VisionOptions {
    /// Endpoint to bind, `tcp://HOST:PORT`.
    pub bind: String,
    /// Frames per second (the lab's camera: about 180).
    pub rate_hz: f64,
    /// The vision-to-world transform whose inverse puts the source's world positions
    /// into the vision frame.
    pub transform: FrameTransform,
    /// Probability that a frame is sent twice.
    pub duplicate: f64,
    /// Master seed of the duplicate draws.
    pub seed: u64,
}

/// A running vision emulator: publishes `source(t_s)` (world frame, m; `None`: no ball)
/// at `rate_hz`, frame `k` at `t_s = k / rate_hz` from its start (frame id `k`).
pub struct VisionEmulator {
    endpoint: String,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<u64>>,
}

/// The source of ball positions: world frame, m, at `t_s` s from the start.
pub type BallSource = Box<dyn FnMut(f64) -> Option<[f64; 3]> + Send>;

impl VisionEmulator {
    /// Binds and starts publishing in a new thread.
    pub fn spawn(mut source: BallSource, opts: VisionOptions) -> Result<Self, TennicamError> {
        if !(opts.rate_hz.is_finite() && opts.rate_hz > 0.0 && opts.rate_hz <= 10_000.0) {
            return Err(TennicamError::Malformed(format!(
                "vision `rate_hz` must be in (0, 10000], got {}",
                opts.rate_hz
            )));
        }
        opts.transform.validate()?;
        let publisher = TennicamPublisher::bind(&opts.bind)?;
        let endpoint = publisher.endpoint().to_string();
        let stop = Arc::new(AtomicBool::new(false));
        let stop2 = Arc::clone(&stop);
        let period = Duration::from_secs_f64(1.0 / opts.rate_hz);
        let thread = std::thread::Builder::new()
            .name("tennicam-emulator".into())
            .spawn(move || {
                let mut draws = derive_seed(opts.seed, "vision.duplicate");
                let mut uniform = move || {
                    draws = draws.wrapping_add(0x9e37_79b9_7f4a_7c15);
                    let mut z = draws;
                    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
                    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
                    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
                };
                let t0 = Instant::now();
                let mut sent = 0u64;
                let mut k: u32 = 0;
                while !stop2.load(Ordering::SeqCst) {
                    let due = t0 + period * k;
                    if let Some(d) = due.checked_duration_since(Instant::now()) {
                        std::thread::sleep(d);
                    }
                    let t_s = f64::from(k) / opts.rate_hz;
                    let obs = source(t_s).map(|p| opts.transform.invert(p));
                    let f = Frame {
                        num: i64::from(k),
                        time: unix_ns(),
                        proc_time: Some(0.0),
                        obs,
                    };
                    sent += publisher.publish(&f) as u64;
                    if opts.duplicate > 0.0 && uniform() < opts.duplicate {
                        sent += publisher.publish(&f) as u64;
                    }
                    k = k.wrapping_add(1);
                }
                sent
            })
            .map_err(|e| TennicamError::Transport(format!("spawn: {e}")))?;
        Ok(Self {
            endpoint,
            stop,
            thread: Some(thread),
        })
    }

    /// The bound endpoint (`tcp://HOST:PORT`).
    pub fn endpoint(&self) -> &str {
        &self.endpoint
    }

    /// Stops publishing; returns the number of messages sent.
    pub fn stop(mut self) -> u64 {
        self.finish()
    }

    fn finish(&mut self) -> u64 {
        self.stop.store(true, Ordering::SeqCst);
        self.thread.take().and_then(|t| t.join().ok()).unwrap_or(0)
    }
}

impl Drop for VisionEmulator {
    fn drop(&mut self) {
        self.finish();
    }
}
