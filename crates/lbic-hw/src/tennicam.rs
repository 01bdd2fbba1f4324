//! The tennicam ball-vision stream: frames, their frame transform, de-duplication.
//!
//! The lab's vision host publishes one JSON message per camera frame (about 180 per
//! second) on a ZeroMQ PUB socket: `{"num": frame id, "time": time stamp (integer ns),
//! "proc_time": processing time, "obs": [x, y, z] or null}`, positions in the vision frame
//! (m), `null` when no ball was detected. A frame id that repeats is the same frame.
//! Positions are brought into the world frame by a configured rotation and translation,
//! `p_world = R p_vision + t`, with `R = Rz(c) Ry(b) Rx(a)` built from the configured
//! angles `(a, b, c)` as the lab's client does (docs/hardware.md).
//!
//! This module is pure (no I/O); the ZeroMQ transport is in `tennicam_net` (over
//! `tennicam`).

use serde::{Deserialize, Serialize};

/// Why a message was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TennicamError {
    /// Not a JSON frame of the expected form (the message names the field).
    #[error("tennicam message is not a frame: {0}")]
    Malformed(String),
    /// The transport failed.
    #[error("tennicam transport: {0}")]
    Transport(String),
}

/// One frame as it travels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    /// Frame id (increases by one per camera frame).
    pub num: i64,
    /// Time stamp of the frame, integer nanoseconds (the vision host's clock).
    pub time: i64,
    /// Processing time reported by the vision host (unit as it sends it).
    #[serde(default)]
    pub proc_time: Option<f64>,
    /// Ball position in the vision frame, m; `None` (JSON null) when no ball was seen.
    pub obs: Option<[f64; 3]>,
}

impl Frame {
    /// Parses one message; refuses non-JSON, missing fields, non-finite positions.
    pub fn parse(bytes: &[u8]) -> Result<Self, TennicamError> {
        let f: Frame =
            serde_json::from_slice(bytes).map_err(|e| TennicamError::Malformed(e.to_string()))?;
        if let Some(p) = f.obs
            && p.iter().any(|v| !v.is_finite())
        {
            return Err(TennicamError::Malformed(format!(
                "`obs` of frame {} is not finite: {p:?}",
                f.num
            )));
        }
        Ok(f)
    }

    /// The JSON text of the frame (what the publisher sends).
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_else(|_| String::from("{}"))
    }
}

/// Rotation and translation from the vision frame to the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrameTransform {
    /// Rotation angles `(a, b, c)` about x, y, z, rad (the lab's `rotation`).
    pub rotation_rad: [f64; 3],
    /// Translation, m (the lab's `translation`).
    pub translation_m: [f64; 3],
}

impl Default for FrameTransform {
    /// The lab's published client configuration: rotation 0, translation
    /// (0.1058, 3.1864, 0.453) m.
    fn default() -> Self {
        Self {
            rotation_rad: [0.0; 3],
            translation_m: [0.1058, 3.1864, 0.453],
        }
    }
}

type Mat3 = [[f64; 3]; 3];

fn mul(a: &Mat3, b: &Mat3) -> Mat3 {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
}

impl FrameTransform {
    /// The identity transform.
    pub fn identity() -> Self {
        Self {
            rotation_rad: [0.0; 3],
            translation_m: [0.0; 3],
        }
    }

    /// The rotation matrix `Rz(c) Ry(b) Rx(a)` with the lab's elementary matrices
    /// (`Rx = [[1,0,0],[0,cos,sin],[0,-sin,cos]]`, likewise for y and z).
    pub fn matrix(&self) -> Mat3 {
        let [a, b, c] = self.rotation_rad;
        let rx = [
            [1.0, 0.0, 0.0],
            [0.0, a.cos(), a.sin()],
            [0.0, -a.sin(), a.cos()],
        ];
        let ry = [
            [b.cos(), 0.0, -b.sin()],
            [0.0, 1.0, 0.0],
            [b.sin(), 0.0, b.cos()],
        ];
        let rz = [
            [c.cos(), c.sin(), 0.0],
            [-c.sin(), c.cos(), 0.0],
            [0.0, 0.0, 1.0],
        ];
        mul(&rz, &mul(&ry, &rx))
    }

    /// `R p + t`, m.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let r = self.matrix();
        std::array::from_fn(|i| (0..3).map(|k| r[i][k] * p[k]).sum::<f64>() + self.translation_m[i])
    }

    /// The inverse map, `R^T (p - t)` (the publisher emulator uses it).
    pub fn invert(&self, p: [f64; 3]) -> [f64; 3] {
        let r = self.matrix();
        let d: [f64; 3] = std::array::from_fn(|i| p[i] - self.translation_m[i]);
        std::array::from_fn(|i| (0..3).map(|k| r[k][i] * d[k]).sum())
    }

    /// Checks that every value is finite.
    pub fn validate(&self) -> Result<(), TennicamError> {
        if self
            .rotation_rad
            .iter()
            .chain(&self.translation_m)
            .all(|v| v.is_finite())
        {
            Ok(())
        } else {
            Err(TennicamError::Malformed(
                "frame transform `rotation_rad`/`translation_m` must be finite".into(),
            ))
        }
    }
}

/// One new camera frame, in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BallSample {
    /// Frame id.
    pub num: i64,
    /// Frame time stamp, ns (the vision host's clock).
    pub time_ns: i64,
    /// Ball position in the world frame, m; `None` when no ball was detected.
    pub position_m: Option<[f64; 3]>,
    /// Latency: arrival at the subscriber minus the frame's time stamp, ns (meaningful
    /// when both clocks agree, as on one host).
    pub latency_ns: i64,
    /// Queue delay: read by the loop minus arrival at the subscriber, ns.
    pub queue_ns: i64,
    /// Whether the frame was read fresh (queue delay at most the stream's
    /// [`stale_after_ns`](BallStream::stale_after_ns)); a stale frame is passed on but
    /// left out of the latency figures.
    pub fresh: bool,
}

/// A queue delay above this marks a frame read as stale, ns: two periods of the 100 Hz
/// loop, which reads the vision at least once per period while it watches.
pub const DEFAULT_STALE_AFTER_NS: i64 = 20_000_000;

/// Summary of a latency distribution, ms (zeros when empty).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct LatencySummary {
    /// Frames counted.
    pub samples: u64,
    /// Mean, ms.
    pub mean_ms: f64,
    /// Smallest, ms (negative when the vision host's clock is ahead).
    pub min_ms: f64,
    /// Median, ms (upper edge of its 10 us bin; values below 0 count as 0, above 100 ms
    /// in the last bin).
    pub p50_ms: f64,
    /// 99th percentile, ms (same bins).
    pub p99_ms: f64,
    /// Largest, ms (exact).
    pub max_ms: f64,
}

/// Latencies in constant memory: a 10 us histogram up to 100 ms
/// ([`crate::rt::JitterRecorder`]) for the quantiles, with the exact sum, minimum and
/// maximum.
#[derive(Debug, Clone, Default)]
pub struct LatencyRecorder {
    hist: crate::rt::JitterRecorder,
    samples: u64,
    sum_ns: i128,
    min_ns: i64,
    max_ns: i64,
}

impl LatencyRecorder {
    /// Records one latency, ns.
    pub fn record(&mut self, ns: i64) {
        // Division, not a product with 1e-3: exact for whole microseconds.
        self.hist.record_us(ns as f64 / 1000.0);
        if self.samples == 0 {
            self.min_ns = ns;
            self.max_ns = ns;
        } else {
            self.min_ns = self.min_ns.min(ns);
            self.max_ns = self.max_ns.max(ns);
        }
        self.samples += 1;
        self.sum_ns += i128::from(ns);
    }

    /// The summary (zeros when nothing was recorded).
    pub fn summary(&self) -> LatencySummary {
        if self.samples == 0 {
            return LatencySummary::default();
        }
        let h = self.hist.summary();
        LatencySummary {
            samples: self.samples,
            mean_ms: self.sum_ns as f64 / self.samples as f64 * 1e-6,
            min_ms: self.min_ns as f64 * 1e-6,
            p50_ms: h.p50_ms,
            p99_ms: h.p99_ms,
            max_ms: self.max_ns as f64 * 1e-6,
        }
    }
}

/// Counters and latencies of a ball source (docs/hardware.md, "Vision latency").
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct BallSourceStats {
    /// Messages received (passed on, dropped as repeats, malformed or drained).
    pub messages: u64,
    /// New frames passed on (`fresh + stale`).
    pub frames: u64,
    /// Frames passed on without a ball (`obs` null).
    pub nulls: u64,
    /// Messages that repeated the previous frame id (dropped).
    pub duplicates: u64,
    /// Messages with a frame id older than the last one (dropped).
    pub out_of_order: u64,
    /// Frame ids skipped between two frames passed on or drained.
    pub skipped: u64,
    /// Messages that were not a frame.
    pub malformed: u64,
    /// Drains of the queue (one before each wait for a ball).
    pub drains: u64,
    /// Messages discarded by the drains: they had queued while nobody read the source.
    pub drained: u64,
    /// Frames passed on fresh: read within the stale threshold of their arrival.
    pub fresh: u64,
    /// Frames passed on stale: they waited in the queue longer than the threshold.
    pub stale: u64,
    /// Messages the subscriber dropped because its queue was full (not received).
    pub queue_full_dropped: u64,
    /// The stale threshold, ms.
    pub stale_after_ms: f64,
    /// Latency of the fresh frames: arrival at the subscriber minus the frame's time
    /// stamp.
    pub latency: LatencySummary,
    /// Queue delay of the fresh frames: read by the loop minus arrival.
    pub queue_delay: LatencySummary,
    /// Largest queue delay of a stale frame, ms (0 without stale frames).
    pub stale_max_queue_ms: f64,
}

/// De-duplication and transform of the stream: feed it every message, it passes on each
/// new frame once, and keeps the latency figures of the frames read fresh.
#[derive(Debug, Clone)]
pub struct BallStream {
    transform: FrameTransform,
    last_num: Option<i64>,
    stats: BallSourceStats,
    stale_after_ns: i64,
    latency: LatencyRecorder,
    queue: LatencyRecorder,
    stale_max_queue_ns: i64,
}

enum Sort {
    New(Frame),
    Repeat,
}

impl BallStream {
    /// A stream with this vision-to-world transform and the default stale threshold
    /// ([`DEFAULT_STALE_AFTER_NS`]).
    pub fn new(transform: FrameTransform) -> Self {
        Self {
            transform,
            last_num: None,
            stats: BallSourceStats::default(),
            stale_after_ns: DEFAULT_STALE_AFTER_NS,
            latency: LatencyRecorder::default(),
            queue: LatencyRecorder::default(),
            stale_max_queue_ns: 0,
        }
    }

    /// The same with another stale threshold, ns (negative counts as 0).
    pub fn with_stale_after_ns(mut self, ns: i64) -> Self {
        self.stale_after_ns = ns.max(0);
        self
    }

    /// The stale threshold, ns.
    pub fn stale_after_ns(&self) -> i64 {
        self.stale_after_ns
    }

    /// Counters and latencies so far.
    pub fn stats(&self) -> BallSourceStats {
        BallSourceStats {
            stale_after_ms: self.stale_after_ns as f64 * 1e-6,
            latency: self.latency.summary(),
            queue_delay: self.queue.summary(),
            stale_max_queue_ms: self.stale_max_queue_ns as f64 * 1e-6,
            ..self.stats
        }
    }

    /// Parses a message and sorts it against the last frame id (counting repeats, older
    /// frames, skipped ids and malformed messages); `None` for a malformed one.
    fn sort(&mut self, bytes: &[u8]) -> Option<Sort> {
        self.stats.messages += 1;
        let f = match Frame::parse(bytes) {
            Ok(f) => f,
            Err(_) => {
                self.stats.malformed += 1;
                return None;
            }
        };
        if let Some(last) = self.last_num {
            if f.num == last {
                self.stats.duplicates += 1;
                return Some(Sort::Repeat);
            }
            if f.num < last {
                self.stats.out_of_order += 1;
                return Some(Sort::Repeat);
            }
            self.stats.skipped += (f.num - last - 1) as u64;
        }
        self.last_num = Some(f.num);
        Some(Sort::New(f))
    }

    /// Processes one message that arrived at the subscriber at `arrival_ns` and was read
    /// at `read_ns` (both on the clock of the frames' time stamps for the latency to mean
    /// anything): the new frame, or `None` for a repeat, an older frame or a malformed
    /// message (each counted). A new frame is fresh when `read_ns - arrival_ns` is at
    /// most the stale threshold; only fresh frames enter the latency figures.
    pub fn accept(&mut self, bytes: &[u8], arrival_ns: i64, read_ns: i64) -> Option<BallSample> {
        let Some(Sort::New(f)) = self.sort(bytes) else {
            return None;
        };
        self.stats.frames += 1;
        if f.obs.is_none() {
            self.stats.nulls += 1;
        }
        let latency_ns = arrival_ns - f.time;
        let queue_ns = read_ns - arrival_ns;
        let fresh = queue_ns <= self.stale_after_ns;
        if fresh {
            self.stats.fresh += 1;
            self.latency.record(latency_ns);
            self.queue.record(queue_ns);
        } else {
            self.stats.stale += 1;
            self.stale_max_queue_ns = self.stale_max_queue_ns.max(queue_ns);
        }
        Some(BallSample {
            num: f.num,
            time_ns: f.time,
            position_m: f.obs.map(|p| self.transform.apply(p)),
            latency_ns,
            queue_ns,
            fresh,
        })
    }

    /// Discards one message of a drain (it queued while nobody read the source): counted
    /// as drained, its frame id still taken as the last one so that the frames after the
    /// drain are sorted against it; it enters no latency figure.
    pub fn discard(&mut self, bytes: &[u8]) {
        self.stats.drained += 1;
        // The message is counted once, as drained, not also as a repeat or malformed.
        let before = self.stats;
        let _ = self.sort(bytes);
        self.stats = BallSourceStats {
            messages: self.stats.messages,
            skipped: self.stats.skipped,
            ..before
        };
    }

    /// Counts one drain of the queue (its messages go to [`discard`](Self::discard)).
    pub fn count_drain(&mut self) {
        self.stats.drains += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

    #[test]
    fn parses_the_lab_format() {
        let f = Frame::parse(br#"{"num": 12, "time": 1700000000123456789, "proc_time": 0.0021, "obs": [0.5, -1.25, 2.0]}"#)
            .unwrap();
        assert_eq!(f.num, 12);
        assert_eq!(f.time, 1_700_000_000_123_456_789);
        assert_eq!(f.obs, Some([0.5, -1.25, 2.0]));
        let n =
            Frame::parse(br#"{"num": 13, "time": 5, "proc_time": 0.001, "obs": null}"#).unwrap();
        assert_eq!(n.obs, None);
        for bad in [
            &br#"{"num": 1, "time": 5, "obs": [1, 2]}"#[..],
            br#"{"time": 5, "obs": null}"#,
            br#"{"num": "x", "time": 5, "obs": null}"#,
            b"not json",
            b"",
        ] {
            assert!(
                Frame::parse(bad).is_err(),
                "{}",
                String::from_utf8_lossy(bad)
            );
        }
        let e = Frame::parse(br#"{"time": 5, "obs": null}"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("num"), "{e}");
        // What the publisher sends parses back.
        let g = Frame {
            num: 7,
            time: 99,
            proc_time: Some(0.5),
            obs: Some([1.0, 2.0, 3.0]),
        };
        assert_eq!(Frame::parse(g.to_json().as_bytes()).unwrap(), g);
    }

    fn msg(num: i64, obs: &str) -> String {
        format!(
            r#"{{"num": {num}, "time": {}, "proc_time": 0, "obs": {obs}}}"#,
            num * 1000
        )
    }

    #[test]
    fn dedup_nulls_order_and_latency() {
        let mut s = BallStream::new(FrameTransform::identity());
        // Read at arrival + 7 ns: every frame fresh.
        let acc = |s: &mut BallStream, m: String, at: i64| s.accept(m.as_bytes(), at, at + 7);
        let a = acc(&mut s, msg(1, "[1, 2, 3]"), 1500).unwrap();
        assert_eq!(
            (a.num, a.position_m, a.latency_ns, a.queue_ns, a.fresh),
            (1, Some([1.0, 2.0, 3.0]), 500, 7, true)
        );
        assert!(
            acc(&mut s, msg(1, "[1, 2, 3]"), 1600).is_none(),
            "a repeat is the same frame"
        );
        assert_eq!(acc(&mut s, msg(2, "null"), 2100).unwrap().position_m, None);
        assert!(
            acc(&mut s, msg(1, "[9, 9, 9]"), 2200).is_none(),
            "older frame"
        );
        assert_eq!(acc(&mut s, msg(5, "[0, 0, 0]"), 5300).unwrap().num, 5);
        assert!(s.accept(b"{garbage", 6000, 6000).is_none());
        let st = s.stats();
        assert_eq!(
            (
                st.messages,
                st.frames,
                st.duplicates,
                st.nulls,
                st.out_of_order,
                st.skipped,
                st.malformed
            ),
            (6, 3, 1, 1, 1, 2, 1)
        );
        assert_eq!((st.fresh, st.stale, st.drained), (3, 0, 0));
        // Latencies 500, 100 and 300 ns.
        assert_eq!(st.latency.samples, 3);
        assert!((st.latency.max_ms - 500e-6).abs() < 1e-15);
        assert!((st.latency.min_ms - 100e-6).abs() < 1e-15);
        assert!((st.latency.mean_ms - 300e-6).abs() < 1e-15);
        assert!((st.queue_delay.max_ms - 7e-6).abs() < 1e-15);
    }

    #[test]
    fn drained_and_stale_frames_stay_out_of_the_latency() {
        // Threshold 20 ms; frames 1 ms apart, each arriving 2 ms after its time stamp.
        let mut s = BallStream::new(FrameTransform::identity());
        assert_eq!(s.stale_after_ns(), DEFAULT_STALE_AFTER_NS);
        let frame = |num: i64| {
            format!(
                r#"{{"num": {num}, "time": {}, "obs": [0, 0, 1]}}"#,
                num * 1_000_000
            )
        };
        let arrival = |num: i64| num * 1_000_000 + 2_000_000;
        // Frames 0..10 read as they arrive (queue delay 0.5 ms).
        for k in 0..10 {
            let f = s
                .accept(frame(k).as_bytes(), arrival(k), arrival(k) + 500_000)
                .unwrap();
            assert!(f.fresh);
        }
        // A reset: frames 10..60 queue unread; the drain discards them, a repeat of the
        // last one and a malformed message among them.
        s.count_drain();
        for k in 10..60 {
            s.discard(frame(k).as_bytes());
        }
        s.discard(frame(59).as_bytes());
        s.discard(b"not a frame");
        // After the drain: an old id is refused, the next frames pass; frame 61 is read
        // 30 ms after its arrival (stale), frames 60 and 62 fresh.
        assert!(
            s.accept(frame(20).as_bytes(), arrival(20), arrival(20))
                .is_none()
        );
        let f60 = s
            .accept(frame(60).as_bytes(), arrival(60), arrival(60) + 1_000_000)
            .unwrap();
        let f61 = s
            .accept(frame(61).as_bytes(), arrival(61), arrival(61) + 30_000_000)
            .unwrap();
        let f62 = s
            .accept(frame(62).as_bytes(), arrival(62), arrival(62) + 20_000_000)
            .unwrap();
        assert!(
            f60.fresh && !f61.fresh && f62.fresh,
            "the threshold is inclusive"
        );
        let st = s.stats();
        assert_eq!((st.drains, st.drained), (1, 52));
        assert_eq!((st.frames, st.fresh, st.stale), (13, 12, 1));
        assert_eq!(st.messages, 10 + 52 + 4);
        assert_eq!((st.duplicates, st.malformed, st.out_of_order), (0, 0, 1));
        assert_eq!(st.skipped, 0);
        // The latency of the fresh frames is 2 ms each, whatever their queue delay.
        assert_eq!(st.latency.samples, 12);
        assert!(
            (st.latency.mean_ms - 2.0).abs() < 1e-12 && (st.latency.max_ms - 2.0).abs() < 1e-12
        );
        // Queue delays: ten of 0.5 ms, 1 ms and 20 ms; the stale one's 30 ms apart.
        assert!((st.queue_delay.max_ms - 20.0).abs() < 1e-12);
        assert!((st.queue_delay.mean_ms - (10.0 * 0.5 + 1.0 + 20.0) / 12.0).abs() < 1e-12);
        assert!((st.stale_max_queue_ms - 30.0).abs() < 1e-12);
        assert!((st.stale_after_ms - 20.0).abs() < 1e-12);
        // With the threshold at 0 every queued frame is stale.
        let mut z = BallStream::new(FrameTransform::identity()).with_stale_after_ns(0);
        assert!(!z.accept(frame(1).as_bytes(), 10, 11).unwrap().fresh);
        assert!(z.accept(frame(2).as_bytes(), 10, 10).unwrap().fresh);
        assert_eq!(z.stats().latency.samples, 1);
    }

    #[test]
    fn latency_summary_against_a_direct_computation() {
        // Latencies of -3 ms .. +96 ms in 1 ms steps, shuffled by a fixed permutation.
        let mut r = LatencyRecorder::default();
        assert_eq!(r.summary(), LatencySummary::default());
        let vals: Vec<i64> = (0..100).map(|k| ((k * 37) % 100 - 3) * 1_000_000).collect();
        for &v in &vals {
            r.record(v);
        }
        let s = r.summary();
        let mean = vals.iter().sum::<i64>() as f64 / 100.0 * 1e-6;
        assert_eq!(s.samples, 100);
        assert!((s.mean_ms - mean).abs() < 1e-12, "{s:?}");
        assert!((s.min_ms + 3.0).abs() < 1e-12 && (s.max_ms - 96.0).abs() < 1e-12);
        // The 50th value is 46 ms, the 99th 95 ms (upper edges of 10 us bins).
        assert!((s.p50_ms - 46.01).abs() < 1e-9, "{s:?}");
        assert!((s.p99_ms - 95.01).abs() < 1e-9, "{s:?}");
    }

    #[test]
    fn transform_matches_the_lab_convention() {
        // Translation only: the lab's default.
        let t = FrameTransform::default();
        let p = t.apply([1.0, 0.0, 0.0]);
        assert!(
            (p[0] - 1.1058).abs() < 1e-12
                && (p[1] - 3.1864).abs() < 1e-12
                && (p[2] - 0.453).abs() < 1e-12
        );
        // c = 90 deg about z with Rz = [[cos, sin, 0], [-sin, cos, 0], [0, 0, 1]]: x -> -y.
        let r = FrameTransform {
            rotation_rad: [0.0, 0.0, std::f64::consts::FRAC_PI_2],
            translation_m: [0.0; 3],
        };
        let q = r.apply([1.0, 0.0, 0.0]);
        assert!(
            (q[0]).abs() < 1e-12 && (q[1] + 1.0).abs() < 1e-12 && q[2].abs() < 1e-12,
            "{q:?}"
        );
        // a = 90 deg about x: y -> -z; b = 90 deg about y: x -> +z.
        let rx = FrameTransform {
            rotation_rad: [std::f64::consts::FRAC_PI_2, 0.0, 0.0],
            translation_m: [0.0; 3],
        };
        let q = rx.apply([0.0, 1.0, 0.0]);
        assert!((q[2] + 1.0).abs() < 1e-12, "{q:?}");
        let ry = FrameTransform {
            rotation_rad: [0.0, std::f64::consts::FRAC_PI_2, 0.0],
            translation_m: [0.0; 3],
        };
        let q = ry.apply([1.0, 0.0, 0.0]);
        assert!((q[2] - 1.0).abs() < 1e-12, "{q:?}");
    }

    #[test]
    fn transform_inverts() {
        let cfg = Config {
            cases: 2000,
            failure_persistence: None,
            ..Config::default()
        };
        let mut runner =
            TestRunner::new_with_rng(cfg, TestRng::from_seed(RngAlgorithm::ChaCha, &[21; 32]));
        let ang = -3.2f64..3.2;
        let pos = -5.0f64..5.0;
        runner
            .run(
                &(
                    [ang.clone(), ang.clone(), ang],
                    [pos.clone(), pos.clone(), pos.clone()],
                    [pos.clone(), pos.clone(), pos],
                ),
                |(rot, tr, p)| {
                    let t = FrameTransform {
                        rotation_rad: rot,
                        translation_m: tr,
                    };
                    let back = t.invert(t.apply(p));
                    for i in 0..3 {
                        prop_assert!((back[i] - p[i]).abs() < 1e-9);
                    }
                    // A rotation keeps lengths.
                    let z = FrameTransform {
                        translation_m: [0.0; 3],
                        ..t
                    }
                    .apply(p);
                    let n = |v: [f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
                    prop_assert!((n(z) - n(p)).abs() < 1e-9);
                    Ok(())
                },
            )
            .unwrap();
    }
}
