//! The tennicam stream as the runtime's ball world: [`VisionBallWorld`] implements
//! `lbic_runtime::world::BallWorld`, the seam of the simulated vision, so the same loop
//! runs on either.
//!
//! Time: the round's t = 0 is the wall-clock moment the round starts
//! ([`VisionBallWorld::start_round`]); a frame's capture time in the round is its `time`
//! stamp (Unix ns, the vision host's clock; on one host the same clock) minus that
//! moment, so frames seen before the start have negative times. A frame is delivered to
//! the loop once the loop's time has passed its capture time.
//!
//! With no truth on hardware, the contacts are judged from the vision alone, on the
//! velocity estimated over three frames (`v_i = (p_i - p_{i-3}) / (t_i - t_{i-3})`):
//! the racket contact when the ball, coming towards the robot (`v_y < -1 m/s`), moves
//! away again (`v_y > +0.5 m/s`), at the frame of smallest `y` among the last four; the
//! landing when, after the contact, `v_z` turns from below -0.5 to above +0.5 m/s within
//! 0.15 m above the table top, at the frame of smallest `z` among the last four.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Result, bail};
use lbic_ball::TableGeometry;
use lbic_core::TimeNs;
use lbic_hw::tennicam::{BallSample, BallSourceStats};
use lbic_hw::tennicam_net::{TennicamSubscriber, unix_ns};
use lbic_runtime::messages::Measurement;
use lbic_runtime::world::{BallTruth, Landing, RacketHit, RacketSweep};
use lbic_runtime::{BallSensor, BallWorld};
use serde::Serialize;

use super::VisionSpec;

/// Where a new ball is first seen: farther than this from the robot (y), m (the
/// launcher stands at y = 3 m).
const NEW_BALL_MIN_Y_M: f64 = 2.3;

/// Vision-judged contacts (module doc), fed one ball position at a time.
#[derive(Debug, Clone, Default)]
pub struct ContactJudge {
    track: VecDeque<(TimeNs, [f64; 3])>,
    incoming: bool,
    falling: bool,
    table_z_m: f64,
    /// The racket contact, once seen.
    pub hit: Option<RacketHit>,
    /// The first table contact after it, once seen.
    pub landing: Option<Landing>,
}

impl ContactJudge {
    /// A judge for a table whose top is at `table_z_m`.
    pub fn new(table_z_m: f64) -> Self {
        Self {
            table_z_m,
            ..Self::default()
        }
    }

    /// One ball position at capture time `t_ns` (in capture order).
    pub fn push(&mut self, t_ns: TimeNs, p: [f64; 3]) {
        self.track.push_back((t_ns, p));
        if self.track.len() > 4 {
            self.track.pop_front();
        }
        if self.track.len() < 4 {
            return;
        }
        let (t0, p0) = self.track[0];
        let (t3, p3) = self.track[3];
        let dt = (t3 - t0) as f64 * 1e-9;
        if dt <= 0.0 {
            return;
        }
        let v = [
            (p3[0] - p0[0]) / dt,
            (p3[1] - p0[1]) / dt,
            (p3[2] - p0[2]) / dt,
        ];
        let argmin = |k: usize| {
            self.track
                .iter()
                .copied()
                .min_by(|a, b| a.1[k].total_cmp(&b.1[k]))
                .unwrap_or((t3, p3))
        };
        if self.hit.is_none() {
            if v[1] < -1.0 {
                self.incoming = true;
            } else if self.incoming && v[1] > 0.5 {
                let (t, p) = argmin(1);
                self.hit = Some(RacketHit {
                    t_ns: t,
                    ball_m: p,
                    v_before_mps: [f64::NAN; 3],
                    v_after_mps: v,
                });
            }
            return;
        }
        if self.landing.is_none() {
            if v[2] < -0.5 {
                self.falling = true;
            } else if self.falling && v[2] > 0.5 {
                let (t, p) = argmin(2);
                if p[2] < self.table_z_m + 0.15 {
                    self.landing = Some(Landing { t_ns: t, ball_m: p });
                } else {
                    self.falling = false;
                }
            }
        }
    }
}

/// Figures of the vision over a run (DIR/vision.json): the stream's counters, with the
/// latency over the frames read fresh only (docs/hardware.md, "Vision latency").
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct VisionReport {
    /// The stream's counters (frames, nulls, repeats, drained and stale counts) and the
    /// fresh frames' latency and queue delay.
    pub stream: BallSourceStats,
    /// Mean latency of the fresh frames (arrival at the subscriber minus the frame's
    /// time stamp), ms.
    pub mean_latency_ms: f64,
    /// Largest latency of a fresh frame, ms.
    pub max_latency_ms: f64,
}

/// The tennicam ball world (module doc).
pub struct VisionBallWorld {
    sub: TennicamSubscriber,
    t0_unix_ns: i64,
    pending: VecDeque<Measurement>,
    judge: ContactJudge,
    last: Option<BallTruth>,
}

impl VisionBallWorld {
    /// Subscribes to the vision of `spec`.
    pub fn connect(spec: &VisionSpec) -> Result<Self> {
        let sub = TennicamSubscriber::connect(&spec.endpoint, spec.transform)
            .map_err(|e| anyhow::anyhow!("vision at {}: {e}", spec.endpoint))?;
        Ok(Self {
            sub,
            t0_unix_ns: unix_ns(),
            pending: VecDeque::new(),
            judge: ContactJudge::new(TableGeometry::default().top_z_m),
            last: None,
        })
    }

    /// Waits for a new ball (two frames in a row with a ball beyond y = 2.3 m, moving
    /// towards the robot) for at most `timeout`, watching `stop` and calling `tick` (one
    /// 10 ms period of the robot held at rest) whenever no frame is waiting; then starts a
    /// round at once (t = 0 now) with this ball's frames so far.
    ///
    /// First it drains the subscriber's queue: what queued while nobody read it (the
    /// reset, the posture move, the end of the last round) is discarded and counted
    /// (`drained`), so that neither the search for a new ball nor the latency figures see
    /// frames that are seconds old.
    pub fn wait_for_ball(
        &mut self,
        timeout: Duration,
        stop: &AtomicBool,
        tick: &mut dyn FnMut() -> Result<()>,
    ) -> Result<()> {
        self.sub.drain();
        let end = Instant::now() + timeout;
        let mut seen: Vec<BallSample> = Vec::new();
        loop {
            if stop.load(Ordering::SeqCst) {
                bail!("stopped on request while waiting for a ball");
            }
            let left = end.saturating_duration_since(Instant::now());
            if left.is_zero() {
                bail!(
                    "no ball seen by the vision within {:.0} s ({} frames received): is the launcher on and the vision publishing?",
                    timeout.as_secs_f64(),
                    self.sub.stats().frames
                );
            }
            let s = self
                .sub
                .recv_timeout(left.min(Duration::from_micros(200)))
                .map_err(|e| anyhow::anyhow!("vision: {e}"))?;
            let Some(s) = s else {
                tick()?;
                continue;
            };
            match s.position_m {
                None => seen.clear(),
                Some(p) => {
                    if seen.is_empty() && p[1] < NEW_BALL_MIN_Y_M {
                        // A ball already on its way (or the last one): not new.
                        continue;
                    }
                    seen.push(s);
                    let n = seen.len();
                    if n >= 2 {
                        let (a, b) = (&seen[n - 2], &seen[n - 1]);
                        let (pa, pb) = (a.position_m.unwrap_or(p), b.position_m.unwrap_or(p));
                        if pb[1] < pa[1] {
                            break;
                        }
                    }
                }
            }
        }
        self.start_round(&seen);
        Ok(())
    }

    /// Starts a round now with `frames` already seen of its ball.
    pub fn start_round(&mut self, frames: &[BallSample]) {
        self.t0_unix_ns = unix_ns();
        self.pending.clear();
        self.judge = ContactJudge::new(self.judge.table_z_m);
        self.last = None;
        for s in frames {
            self.take(s);
        }
    }

    fn take(&mut self, s: &BallSample) {
        let Some(p) = s.position_m else { return };
        let t = s.time_ns - self.t0_unix_ns;
        self.pending.push_back(Measurement {
            t_capture_ns: t,
            p_m: p,
        });
        self.judge.push(t, p);
        self.last = Some(BallTruth {
            p_m: p,
            v_mps: [f64::NAN; 3],
        });
    }

    /// Takes the frames received since the last look (the loop reads every period).
    fn read_new(&mut self) {
        while let Some(s) = self.sub.try_recv() {
            self.take(&s);
        }
    }

    /// The vision's figures so far.
    pub fn report(&self) -> VisionReport {
        let st = self.sub.stats();
        VisionReport {
            stream: st,
            mean_latency_ms: st.latency.mean_ms,
            max_latency_ms: st.latency.max_ms,
        }
    }

    /// Messages waiting in the subscriber's queue now.
    pub fn queued(&self) -> usize {
        self.sub.queued()
    }
}

impl BallSensor for VisionBallWorld {
    fn poll(&mut self, t_ns: TimeNs, out: &mut Vec<Measurement>) {
        self.read_new();
        while let Some(m) = self.pending.front() {
            if m.t_capture_ns > t_ns {
                break;
            }
            out.push(*m);
            self.pending.pop_front();
        }
    }
}

impl BallWorld for VisionBallWorld {
    fn advance(&mut self, _t_ns: TimeNs, _sweep: &RacketSweep) -> Result<(), String> {
        self.read_new();
        Ok(())
    }
    /// The latest seen position (velocity unknown): on hardware there is no truth.
    fn truth(&self) -> Option<BallTruth> {
        self.last
    }
    fn racket_hit(&self) -> Option<RacketHit> {
        self.judge.hit
    }
    fn landing(&self) -> Option<Landing> {
        self.judge.landing
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use lbic_core::testing::wait_until;

    /// A ball towards the robot at 5 m/s, hit at t = 0.5 s at y = 0.5 m, back at 4 m/s,
    /// falling onto the table (top at 0.76 m) at the far side.
    fn flight(t: f64) -> [f64; 3] {
        if t < 0.5 {
            [0.6, 3.0 - 5.0 * t, 1.0]
        } else {
            let s = t - 0.5;
            let z = 1.0 + 1.0 * s - 4.905 * s * s;
            let z = if z < 0.78 { 0.78 + (0.78 - z) } else { z };
            [0.6, 0.5 + 4.0 * s, z]
        }
    }

    #[test]
    fn the_judge_finds_the_hit_and_the_landing_from_positions_alone() {
        let mut j = ContactJudge::new(0.76);
        for k in 0..180 {
            let t = k as f64 / 180.0;
            j.push((t * 1e9) as i64, flight(t));
        }
        let h = j.hit.expect("hit seen");
        assert!((h.t_ns as f64 * 1e-9 - 0.5).abs() < 0.012, "{h:?}");
        assert!((h.ball_m[1] - 0.5).abs() < 0.03);
        let l = j.landing.expect("landing seen");
        // 1.0 + s - 4.905 s^2 = 0.78 at s = 0.3423 s: y = 0.5 + 4 s = 1.869 m.
        assert!((l.ball_m[1] - 1.869).abs() < 0.05, "{l:?}");
        // A ball that never comes back: no hit.
        let mut j = ContactJudge::new(0.76);
        for k in 0..100 {
            let t = k as f64 / 180.0;
            j.push((t * 1e9) as i64, [0.6, 3.0 - 5.0 * t, 1.0]);
        }
        assert!(j.hit.is_none() && j.landing.is_none());
    }

    #[test]
    fn the_wait_drains_what_queued_during_the_reset_and_starts_on_the_new_ball() {
        use lbic_hw::tennicam::{Frame, FrameTransform};
        use lbic_hw::tennicam_net::TennicamPublisher;
        let publisher = TennicamPublisher::bind("tcp://127.0.0.1:*").unwrap();
        let spec = VisionSpec {
            endpoint: publisher.endpoint().to_string(),
            transform: FrameTransform::identity(),
        };
        let mut world = VisionBallWorld::connect(&spec).unwrap();
        let frame = |num: i64, time: i64, p: [f64; 3]| Frame {
            num,
            time,
            proc_time: None,
            obs: Some(p),
        };
        // During the reset the vision saw a ball (x = -0.5) leave the launcher towards
        // the robot; its 40 frames queue unread. Their time stamps are 1 ns after the
        // epoch, so that any latency figure counting them would read 56 years.
        let old = |k: i64| [-0.5, 2.9 - 0.03 * k as f64, 1.0];
        wait_until("the subscription", || {
            publisher.publish(&frame(0, 1, old(0))) == 1
        });
        for k in 1..40 {
            assert_eq!(publisher.publish(&frame(k, 1, old(k))), 1);
        }
        wait_until("40 frames queued", || world.queued() == 40);
        // The wait: every tick (a period of the arm held at rest) the vision sees one
        // frame of the next ball (x = +0.4), fresh.
        let mut k = 100i64;
        let mut tick = || -> Result<()> {
            let p = [0.4, 2.9 - 0.03 * (k - 100) as f64, 1.0];
            publisher.publish(&frame(k, unix_ns(), p));
            k += 1;
            Ok(())
        };
        world
            .wait_for_ball(Duration::from_secs(20), &AtomicBool::new(false), &mut tick)
            .unwrap();
        let r = world.report();
        assert_eq!((r.stream.drains, r.stream.drained), (1, 40), "{r:?}");
        assert_eq!(r.stream.latency.samples, r.stream.fresh);
        assert!(r.stream.fresh >= 2, "{r:?}");
        assert!(
            r.max_latency_ms < 3.6e6 && r.mean_latency_ms < 3.6e6,
            "{r:?}"
        );
        // The round starts on the new ball's frames alone (without the drain the queued
        // frames of the old one, beyond y = 2.3 m and incoming, would have started it).
        let mut out = Vec::new();
        world.poll(TimeNs::MAX, &mut out);
        assert!(out.len() >= 2, "{out:?}");
        assert!(out.iter().all(|m| m.p_m[0] == 0.4), "{out:?}");
    }
}
