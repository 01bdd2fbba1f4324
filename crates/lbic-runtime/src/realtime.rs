//! The real-time runner: one thread per task on wall-clock deadlines, sharing only the
//! [`Bus`] slots (lock-free on the 100 Hz path), with per-task timing statistics.
//!
//! Task `i` of rate `f` wakes at `start + phase_i + floor(k 1e9 / f)` (sleeping until the
//! deadline), runs the same tick as the deterministic runner with the simulated time
//! `t_k = floor(k 1e9 / f)`, and records its *jitter* (wake-up time minus deadline), its
//! execution time, and a *deadline miss* when the tick ends after the next deadline (the
//! next tick then starts at once; ticks are never skipped, so `t_k` stays the task's
//! simulated time). Small phase offsets keep the documented order at shared instants
//! (physics first, control last). The simulated ball world is shared by the physics and
//! vision threads behind a mutex (on hardware vision is a separate producer of the
//! vision slot); no lock is taken on the control path.
//!
//! Not deterministic (thread timing decides which latest value a task sees); use
//! [`crate::round::run_round`] for reproducible runs.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::ScopedJoinHandle;
use std::time::{Duration, Instant};

use lbic_core::time::s_to_ns;
use lbic_core::{Feedforward, Plant, TimeNs};
use serde::{Deserialize, Serialize};

use crate::components::LoopComponents;
use crate::error::RoundError;
use crate::log::RoundLog;
use crate::messages::Bus;
use crate::schedule::{Rates, Task, instant_ns};
use crate::tasks::{LoopTasks, RoundEnd};
use crate::world::BallWorld;

/// Timing statistics of one task (bookkeeping only; no policy).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TaskTiming {
    /// Task name.
    pub task: String,
    /// Rate, Hz.
    pub rate_hz: u32,
    /// Ticks run.
    pub ticks: u64,
    /// Mean wake-up jitter (wake - deadline), us.
    pub mean_jitter_us: f64,
    /// 99th percentile of the jitter, us.
    pub p99_jitter_us: f64,
    /// Largest jitter, us.
    pub max_jitter_us: f64,
    /// Mean execution time of a tick, us.
    pub mean_exec_us: f64,
    /// Largest execution time, us.
    pub max_exec_us: f64,
    /// Ticks that ended after the next deadline.
    pub deadline_misses: u64,
}

/// Accumulates the timing of one task's ticks.
#[derive(Debug, Clone, Default)]
pub struct TimingRecorder {
    jitter_ns: Vec<i64>,
    exec_sum_ns: i128,
    exec_max_ns: i64,
    misses: u64,
}

impl TimingRecorder {
    /// A recorder with room for `capacity` ticks.
    pub fn with_capacity(capacity: usize) -> Self {
        Self {
            jitter_ns: Vec::with_capacity(capacity),
            ..Self::default()
        }
    }

    /// Records one tick: its deadline, wake-up and end times and the next deadline (ns on
    /// one monotonic clock).
    pub fn record(&mut self, deadline_ns: i64, woke_ns: i64, done_ns: i64, next_deadline_ns: i64) {
        self.jitter_ns.push(woke_ns - deadline_ns);
        let exec = done_ns - woke_ns;
        self.exec_sum_ns += i128::from(exec);
        self.exec_max_ns = self.exec_max_ns.max(exec);
        if done_ns > next_deadline_ns {
            self.misses += 1;
        }
    }

    /// The statistics so far.
    pub fn summary(&self, task: &str, rate_hz: u32) -> TaskTiming {
        let n = self.jitter_ns.len();
        let mut sorted = self.jitter_ns.clone();
        sorted.sort_unstable();
        let us = |ns: f64| ns * 1e-3;
        let mean = if n == 0 {
            0.0
        } else {
            sorted.iter().map(|&v| v as f64).sum::<f64>() / n as f64
        };
        let p99 = if n == 0 {
            0.0
        } else {
            sorted[((n as f64 * 0.99).ceil() as usize).clamp(1, n) - 1] as f64
        };
        TaskTiming {
            task: task.to_string(),
            rate_hz,
            ticks: n as u64,
            mean_jitter_us: us(mean),
            p99_jitter_us: us(p99),
            max_jitter_us: us(sorted.last().copied().unwrap_or(0) as f64),
            mean_exec_us: if n == 0 {
                0.0
            } else {
                us(self.exec_sum_ns as f64 / n as f64)
            },
            max_exec_us: us(self.exec_max_ns as f64),
            deadline_misses: self.misses,
        }
    }
}

/// Real-time runner settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealtimeConfig {
    /// Wake-up offset per task in the order of [`Task::ALL`], ns (physics 0 ... control
    /// 2.5 ms, actuation with control), so that tasks of a shared instant run in order.
    pub phase_ns: [TimeNs; 7],
}

impl Default for RealtimeConfig {
    fn default() -> Self {
        Self {
            phase_ns: [
                0, 300_000, 600_000, 900_000, 1_200_000, 2_500_000, 2_500_000,
            ],
        }
    }
}

/// What the real-time runner measured, with the round's log.
#[derive(Debug, Clone, PartialEq)]
pub struct RealtimeRun {
    /// The round (the same record types as the deterministic runner).
    pub log: RoundLog,
    /// Timing per task (physics, vision, predict, plan, feedforward, control+actuate).
    pub timing: Vec<TaskTiming>,
}

/// Sleeps until `deadline` on the monotonic clock.
fn sleep_until(deadline: Instant) {
    let now = Instant::now();
    if deadline > now {
        std::thread::sleep(deadline - now);
    }
}

fn ns_since(start: Instant, t: Instant) -> i64 {
    t.saturating_duration_since(start).as_nanos() as i64
}

/// Runs the periodic loop of one task until `stop`: `tick(t_k)` at each deadline.
fn periodic(
    start: Instant,
    phase_ns: TimeNs,
    rate_hz: u32,
    stop: &AtomicBool,
    rec: &mut TimingRecorder,
    mut tick: impl FnMut(TimeNs) -> Result<bool, RoundError>,
) -> Result<(), RoundError> {
    let at =
        |k: u64| start + Duration::from_nanos((phase_ns + instant_ns(k, rate_hz)).max(0) as u64);
    let mut k = 0u64;
    while !stop.load(Ordering::Acquire) {
        let deadline = at(k);
        sleep_until(deadline);
        if stop.load(Ordering::Acquire) {
            break;
        }
        let woke = Instant::now();
        let go_on = tick(instant_ns(k, rate_hz));
        let done = Instant::now();
        rec.record(
            ns_since(start, deadline),
            ns_since(start, woke),
            ns_since(start, done),
            ns_since(start, at(k + 1)),
        );
        match go_on {
            Ok(true) => {}
            Ok(false) => stop.store(true, Ordering::Release),
            Err(e) => {
                stop.store(true, Ordering::Release);
                return Err(e);
            }
        }
        k += 1;
    }
    Ok(())
}

/// The deadlines shared by the task threads of one round.
struct Ticker<'a> {
    /// Wall-clock time of t = 0.
    start: Instant,
    /// Wake-up offset per task of [`Task::ALL`], ns.
    phase_ns: [TimeNs; 7],
    /// Rates.
    rates: Rates,
    /// Set by the thread that ends the round (or fails); every thread then stops.
    stop: &'a AtomicBool,
}

impl<'a> Ticker<'a> {
    /// Spawns the thread of `task`: `tick` at the task's deadlines ([`periodic`]) until the
    /// round stops, its timing into `rec`. Returns the task with the join handle.
    fn spawn<'scope>(
        &self,
        sc: &'scope std::thread::Scope<'scope, '_>,
        task: Task,
        rec: &'scope mut TimingRecorder,
        tick: impl FnMut(TimeNs) -> Result<bool, RoundError> + Send + 'scope,
    ) -> (Task, ScopedJoinHandle<'scope, Result<(), RoundError>>)
    where
        'a: 'scope,
    {
        let (start, stop) = (self.start, self.stop);
        let (phase_ns, rate_hz) = (self.phase_ns[task.index()], self.rates.hz(task));
        let handle = sc.spawn(move || periodic(start, phase_ns, rate_hz, stop, rec, tick));
        (task, handle)
    }
}

/// Runs one round in real time (module doc) over a fresh heap [`Bus`]
/// (`run_round_realtime_on(&Bus::new(), ..)`). The round ends by the deterministic
/// runner's rule ([`RoundEnd`]: when the reference is over, after `max_duration_s`
/// without a plan, or at `until_ns` if given), checked by the physics thread after each
/// of its ticks.
pub fn run_round_realtime(
    parts: &LoopComponents,
    rt: &RealtimeConfig,
    plant: &mut (dyn Plant + Send),
    world: &mut (dyn BallWorld + Send),
    ff: Box<dyn Feedforward + Send>,
    until_ns: Option<TimeNs>,
) -> Result<RealtimeRun, RoundError> {
    run_round_realtime_on(&Bus::new(), parts, rt, plant, world, ff, until_ns)
}

/// [`run_round_realtime`] over the slots of `bus`, e.g. a shared-memory bus
/// ([`Bus::create_shm`]) that other processes map while the round runs: a vision
/// process may publish the `vision` slot (give the runner a world whose sensor stays
/// silent, so that it is the only writer), a robot process may consume `command`.
/// Start from an empty bus (see [`crate::round::run_round_on`]).
pub fn run_round_realtime_on(
    bus: &Bus,
    parts: &LoopComponents,
    rt: &RealtimeConfig,
    plant: &mut (dyn Plant + Send),
    world: &mut (dyn BallWorld + Send),
    ff: Box<dyn Feedforward + Send>,
    until_ns: Option<TimeNs>,
) -> Result<RealtimeRun, RoundError> {
    let rates = parts.config.rates;
    let stop = AtomicBool::new(false);
    let world = Mutex::new(world);
    let mut end = RoundEnd::new(s_to_ns(parts.config.max_duration_s), until_ns);
    let max_ns = end.end_ns();
    let cap = |hz: u32| (max_ns / 1_000_000_000 + 2) as usize * hz as usize;

    let mut tasks = LoopTasks::new(parts, plant, ff);
    // One recorder per thread: the tasks of Task::ALL but actuation (run with control).
    let mut recs: [TimingRecorder; 6] =
        std::array::from_fn(|i| TimingRecorder::with_capacity(cap(rates.hz(Task::ALL[i]))));

    let ticker = Ticker {
        start: Instant::now() + Duration::from_millis(5),
        phase_ns: rt.phase_ns,
        rates,
        stop: &stop,
    };
    let results: Vec<Result<(), RoundError>> = std::thread::scope(|sc| {
        let world = &world;
        let lock_err = |task| RoundError::Thread {
            task,
            reason: "ball world mutex poisoned".into(),
        };
        let LoopTasks {
            physics,
            vision,
            predict,
            plan,
            feedforward,
            control,
            ..
        } = &mut tasks;
        let end = &mut end;
        let [r_phys, r_vis, r_pred, r_plan, r_ff, r_ctl] = &mut recs;
        [
            ticker.spawn(sc, Task::Physics, r_phys, move |t| {
                {
                    let mut w = world.lock().map_err(|_| lock_err("physics"))?;
                    physics.tick(&mut **w, bus, t)?;
                }
                Ok(t < end.follow(&bus.reference))
            }),
            ticker.spawn(sc, Task::Vision, r_vis, move |t| {
                let mut w = world.lock().map_err(|_| lock_err("vision"))?;
                vision.tick(&mut **w, bus, t);
                Ok(true)
            }),
            ticker.spawn(sc, Task::Predict, r_pred, move |t| {
                predict.tick(bus, t);
                Ok(true)
            }),
            ticker.spawn(sc, Task::Plan, r_plan, move |t| {
                plan.tick(bus, t);
                Ok(true)
            }),
            ticker.spawn(sc, Task::Feedforward, r_ff, move |t| {
                feedforward.tick(bus, t);
                Ok(true)
            }),
            ticker.spawn(sc, Task::Control, r_ctl, move |t| {
                control.control(bus, t);
                control.actuate(bus, t);
                Ok(true)
            }),
        ]
        .into_iter()
        .map(|(task, h)| {
            h.join().unwrap_or_else(|_| {
                Err(RoundError::Thread {
                    task: task.name(),
                    reason: "thread panicked".into(),
                })
            })
        })
        .collect()
    });
    for r in results {
        r?;
    }
    let timing = Task::ALL[..6]
        .iter()
        .zip(&recs)
        .map(|(&t, r)| r.summary(t.name(), rates.hz(t)))
        .collect();
    let world = world.into_inner().map_err(|_| RoundError::Thread {
        task: "physics",
        reason: "ball world mutex poisoned".into(),
    })?;
    let log = tasks.into_log(&*world, &parts.scene);
    Ok(RealtimeRun { log, timing })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timing_bookkeeping() {
        let mut r = TimingRecorder::with_capacity(4);
        // deadlines every 10 ms; wake 100/300/200/50 us late; the third tick overruns.
        r.record(0, 100_000, 600_000, 10_000_000);
        r.record(10_000_000, 10_300_000, 10_400_000, 20_000_000);
        r.record(20_000_000, 20_200_000, 31_000_000, 30_000_000);
        r.record(30_000_000, 31_000_050, 31_100_050, 40_000_000);
        let s = r.summary("control", 100);
        assert_eq!(s.ticks, 4);
        assert_eq!(s.deadline_misses, 1);
        assert!((s.max_jitter_us - 1000.05).abs() < 1e-9);
        assert!((s.mean_jitter_us - (100.0 + 300.0 + 200.0 + 1000.05) / 4.0).abs() < 1e-9);
        assert!((s.p99_jitter_us - 1000.05).abs() < 1e-9);
        assert!((s.max_exec_us - 10_800.0).abs() < 1e-9);
        assert!((s.mean_exec_us - (500.0 + 100.0 + 10_800.0 + 100.0) / 4.0).abs() < 1e-9);
        let empty = TimingRecorder::default().summary("x", 1);
        assert_eq!((empty.ticks, empty.deadline_misses), (0, 0));
    }
}
