//! Real-time helpers for the threads that talk to the robot: a deadline sleep on absolute
//! times with a short spin at the end, real-time priority (`SCHED_FIFO`), memory locking
//! (`mlockall`) and thread pinning (`sched_setaffinity`), each reporting whether the
//! system allowed it (an unprivileged process usually gets neither priority nor locking:
//! `ulimit -r` / `ulimit -l`, or `CAP_SYS_NICE` / `CAP_IPC_LOCK`).
//!
//! The sleep: the thread sleeps until `spin` before the deadline (the kernel's timer
//! slack and wake-up latency are then absorbed), then yields in a loop until the
//! deadline. Deadlines are absolute (`Instant`s of a fixed grid), so lateness does not
//! accumulate.

use std::time::{Duration, Instant};

use serde::Serialize;

/// Default spin margin before a deadline, us.
pub const DEFAULT_SPIN_US: u64 = 300;

/// Sleeps until `deadline`: a sleep until `spin` before it, then a yielding spin. Returns
/// at once when the deadline has passed.
pub fn sleep_until(deadline: Instant, spin: Duration) {
    let now = Instant::now();
    if now >= deadline {
        return;
    }
    let left = deadline - now;
    if left > spin {
        std::thread::sleep(left - spin);
    }
    while Instant::now() < deadline {
        std::thread::yield_now();
    }
}

/// What the system allowed of the real-time settings.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct RtStatus {
    /// `SCHED_FIFO` priority in effect on the calling thread, if granted.
    pub fifo_priority: Option<i32>,
    /// Whether `mlockall(MCL_CURRENT | MCL_FUTURE)` succeeded.
    pub memory_locked: bool,
    /// CPU the calling thread is pinned to, if pinned.
    pub pinned_cpu: Option<usize>,
    /// What was refused, and why (the operating system's message).
    pub notes: Vec<String>,
}

impl RtStatus {
    /// One line for a progress note.
    pub fn summary(&self) -> String {
        let mut s = format!(
            "real-time: SCHED_FIFO {}, memory {}, pinned {}",
            self.fifo_priority
                .map_or("not granted".to_string(), |p| format!("priority {p}")),
            if self.memory_locked {
                "locked"
            } else {
                "not locked"
            },
            self.pinned_cpu
                .map_or("no".to_string(), |c| format!("to CPU {c}")),
        );
        if !self.notes.is_empty() {
            s.push_str(&format!(" ({})", self.notes.join("; ")));
        }
        s
    }
}

/// Asks for `SCHED_FIFO` at `priority` (1..=99) for the calling thread.
pub fn set_fifo_priority(priority: i32) -> Result<(), String> {
    if !(1..=99).contains(&priority) {
        return Err(format!("SCHED_FIFO priority {priority} outside 1..=99"));
    }
    #[cfg(target_os = "linux")]
    {
        let param = libc::sched_param {
            sched_priority: priority,
        };
        // SAFETY: `param` is a valid sched_param; pid 0 is the calling thread.
        let r = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        if r == 0 {
            Ok(())
        } else {
            Err(format!(
                "SCHED_FIFO refused: {}",
                std::io::Error::last_os_error()
            ))
        }
    }
    #[cfg(not(target_os = "linux"))]
    {
        Err("SCHED_FIFO is only requested on Linux".into())
    }
}

/// Locks the process's current and future memory (no page faults in the loop).
pub fn lock_memory() -> Result<(), String> {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: mlockall takes flags only.
        let r = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        if r == 0 {
            Ok(())
        } else {
            Err(format!(
                "mlockall refused: {}",
                std::io::Error::last_os_error()
            ))
        }
    }
    #[cfg(not(target_os = "linux"))]
    {
        Err("mlockall is only requested on Linux".into())
    }
}

/// CPUs of the machine that are online (at least 1). Not
/// `std::thread::available_parallelism`: that counts the calling thread's affinity mask, so
/// after a thread pinned itself to one CPU every later pin request (of a thread it spawned,
/// say the driver's exchange thread) was taken modulo 1 and landed on the same CPU.
pub fn cpu_count() -> usize {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: sysconf has no preconditions; it returns -1 on error.
        let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
        if n >= 1 {
            return n as usize;
        }
    }
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Pins the calling thread to CPU `cpu`.
pub fn pin_to_cpu(cpu: usize) -> Result<(), String> {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET stays in its bounds
        // for cpu < CPU_SETSIZE, checked first.
        unsafe {
            if cpu >= libc::CPU_SETSIZE as usize {
                return Err(format!("CPU {cpu} beyond CPU_SETSIZE"));
            }
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(cpu, &mut set);
            let r = libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
            if r == 0 {
                Ok(())
            } else {
                Err(format!(
                    "pinning to CPU {cpu} refused: {}",
                    std::io::Error::last_os_error()
                ))
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    {
        Err(format!("pinning to CPU {cpu} is only done on Linux"))
    }
}

/// Real-time settings of a thread.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RtRequest {
    /// `SCHED_FIFO` priority (1..=99) to ask for; `None`: the normal scheduler.
    pub fifo_priority: Option<i32>,
    /// Lock the process's memory.
    pub lock_memory: bool,
    /// CPU to pin the thread to (taken modulo the CPUs available).
    pub pin_cpu: Option<usize>,
}

/// Applies `req` to the calling thread and reports what the system allowed; never fails
/// (a refusal is a note).
pub fn apply(req: &RtRequest) -> RtStatus {
    let mut st = RtStatus::default();
    if let Some(p) = req.fifo_priority {
        match set_fifo_priority(p) {
            Ok(()) => st.fifo_priority = Some(p),
            Err(e) => st.notes.push(e),
        }
    }
    if req.lock_memory {
        match lock_memory() {
            Ok(()) => st.memory_locked = true,
            Err(e) => st.notes.push(e),
        }
    }
    if let Some(c) = req.pin_cpu {
        let c = c % cpu_count();
        match pin_to_cpu(c) {
            Ok(()) => st.pinned_cpu = Some(c),
            Err(e) => st.notes.push(e),
        }
    }
    st
}

/// Time the hypervisor ran something else while this machine's virtual CPUs were ready to
/// run ("steal"), per CPU, from Linux's `/proc/stat`: the eighth number of each `cpuN`
/// line, in clock ticks of `sysconf(_SC_CLK_TCK)` (see `man 5 proc`, "steal"). A virtual
/// CPU that is not running cannot meet a deadline whatever its priority, so a stall that
/// coincides with steal is the machine's, not the program's.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct StealSample {
    /// Steal ticks of CPU i at index i (CPUs missing from the file are absent).
    pub ticks: Vec<u64>,
    /// Clock ticks per second.
    pub ticks_per_s: u64,
}

impl StealSample {
    /// Reads `/proc/stat` now. Errors name the file and what was wrong in it.
    pub fn read() -> Result<Self, String> {
        let text = std::fs::read_to_string("/proc/stat").map_err(|e| format!("/proc/stat: {e}"))?;
        let ticks = parse_steal(&text).map_err(|e| format!("/proc/stat: {e}"))?;
        Ok(Self {
            ticks,
            ticks_per_s: clock_ticks_per_s(),
        })
    }

    /// Steal per CPU between `earlier` and `self`, ms (CPUs present in both).
    pub fn ms_since(&self, earlier: &Self) -> Vec<f64> {
        self.ticks
            .iter()
            .zip(&earlier.ticks)
            .map(|(now, then)| {
                now.saturating_sub(*then) as f64 * 1000.0 / self.ticks_per_s.max(1) as f64
            })
            .collect()
    }
}

fn clock_ticks_per_s() -> u64 {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: sysconf has no preconditions; it returns -1 on error.
        let n = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
        if n >= 1 {
            return n as u64;
        }
    }
    100
}

/// The steal ticks of each CPU in the text of `/proc/stat`: from the lines `cpuN user nice
/// system idle iowait irq softirq steal ...`, the value after the seventh, at index N.
/// Errors on a `cpuN` line with fewer than eight numbers or a number that does not parse,
/// naming the line; the aggregate `cpu` line and every other line are skipped.
pub fn parse_steal(stat: &str) -> Result<Vec<u64>, String> {
    let mut out: Vec<u64> = Vec::new();
    for (i, line) in stat.lines().enumerate() {
        let mut f = line.split_ascii_whitespace();
        let Some(name) = f.next() else { continue };
        let Some(cpu) = name
            .strip_prefix("cpu")
            .and_then(|n| n.parse::<usize>().ok())
        else {
            continue;
        };
        let steal = f
            .nth(7)
            .ok_or_else(|| format!("line {}: {name} has fewer than 8 values", i + 1))?
            .parse::<u64>()
            .map_err(|e| format!("line {}: {name}'s steal: {e}", i + 1))?;
        if out.len() <= cpu {
            out.resize(cpu + 1, 0);
        }
        out[cpu] = steal;
    }
    Ok(out)
}

/// Lateness of periodic wake-ups against their deadlines: p50, p99, max and misses, in a
/// histogram of 10 us bins up to 100 ms (constant memory over hours of 500 Hz ticks;
/// later wake-ups fall into the last bin, the maximum is kept exactly).
#[derive(Debug, Clone)]
pub struct JitterRecorder {
    bins: Vec<u32>,
    samples: u64,
    max_us: f64,
    misses: u64,
    miss_after_us: f64,
}

const BIN_US: f64 = 10.0;
const BINS: usize = 10_000;

impl Default for JitterRecorder {
    fn default() -> Self {
        Self::new(Duration::from_millis(10))
    }
}

/// The jitter table's row.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct JitterSummary {
    /// Wake-ups recorded.
    pub samples: u64,
    /// Median lateness, ms (upper edge of its 10 us bin).
    pub p50_ms: f64,
    /// 99th percentile of the lateness, ms (upper edge of its 10 us bin).
    pub p99_ms: f64,
    /// Largest lateness, ms.
    pub max_ms: f64,
    /// Wake-ups later than the miss threshold (a whole period for the 100 Hz step).
    pub misses: u64,
    /// The miss threshold, ms.
    pub miss_after_ms: f64,
}

impl JitterRecorder {
    /// A recorder that counts a miss when a wake-up is later than `miss_after`.
    pub fn new(miss_after: Duration) -> Self {
        Self {
            bins: vec![0; BINS],
            samples: 0,
            max_us: 0.0,
            misses: 0,
            miss_after_us: miss_after.as_secs_f64() * 1e6,
        }
    }

    /// Records a wake-up at `woke` for `deadline` (early wake-ups count as 0).
    pub fn record(&mut self, deadline: Instant, woke: Instant) {
        self.record_us(woke.saturating_duration_since(deadline).as_secs_f64() * 1e6);
    }

    /// Records a lateness in us (negative counts as 0).
    pub fn record_us(&mut self, late_us: f64) {
        let late = late_us.max(0.0);
        let bin = ((late / BIN_US).floor() as usize).min(BINS - 1);
        self.bins[bin] += 1;
        self.samples += 1;
        self.max_us = self.max_us.max(late);
        if late > self.miss_after_us {
            self.misses += 1;
        }
    }

    /// The summary (zeros when nothing was recorded).
    pub fn summary(&self) -> JitterSummary {
        let q = |p: f64| -> f64 {
            if self.samples == 0 {
                return 0.0;
            }
            let rank = ((self.samples as f64 * p).ceil() as u64).max(1);
            let mut seen = 0u64;
            for (i, &c) in self.bins.iter().enumerate() {
                seen += u64::from(c);
                if seen >= rank {
                    return (((i + 1) as f64 * BIN_US).min(self.max_us.max(BIN_US))) * 1e-3;
                }
            }
            self.max_us * 1e-3
        };
        JitterSummary {
            samples: self.samples,
            p50_ms: q(0.5),
            p99_ms: q(0.99),
            max_ms: self.max_us * 1e-3,
            misses: self.misses,
            miss_after_ms: self.miss_after_us * 1e-3,
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]

    use super::*;

    #[test]
    fn steal_is_the_eighth_value_of_each_cpu_line() {
        let stat = "cpu  10 20 30 40 50 60 70 999 0 0\n\
                    cpu0 1 2 3 4 5 6 7 17 0 0\n\
                    cpu1 1 2 3 4 5 6 7 23 0 0\n\
                    intr 5 6\nctxt 7\n";
        assert_eq!(parse_steal(stat).unwrap(), vec![17, 23]);
        let a = StealSample {
            ticks: vec![17, 23],
            ticks_per_s: 100,
        };
        let b = StealSample {
            ticks: vec![20, 23],
            ticks_per_s: 100,
        };
        assert_eq!(b.ms_since(&a), vec![30.0, 0.0]);
        let short = "cpu0 1 2 3 4 5 6 7\n";
        assert!(parse_steal(short).unwrap_err().contains("line 1: cpu0"));
        let bad = "cpu0 1 2 3 4 5 6 7 x\n";
        assert!(parse_steal(bad).unwrap_err().contains("steal"));
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn this_machine_reports_steal_for_each_online_cpu() {
        let s = StealSample::read().unwrap();
        assert!(s.ticks.len() >= cpu_count(), "{s:?}");
        assert!(s.ticks_per_s >= 1);
    }

    #[test]
    fn the_cpu_count_does_not_shrink_when_a_thread_pins_itself() {
        // A pinned thread's affinity mask holds one CPU; the count of CPUs that later pin
        // requests are taken modulo must still be the machine's.
        let before = cpu_count();
        let after = std::thread::spawn(|| {
            let pinned = pin_to_cpu(0).is_ok();
            (pinned, cpu_count())
        })
        .join()
        .unwrap();
        assert_eq!(after.1, before, "pinned: {}", after.0);
    }

    #[test]
    fn sleep_until_never_returns_before_the_deadline() {
        for k in 0..20u32 {
            let d = Instant::now() + Duration::from_micros(200 * u64::from(k));
            sleep_until(d, Duration::from_micros(DEFAULT_SPIN_US));
            assert!(Instant::now() >= d);
        }
        // A deadline in the past returns at once (no panic on the subtraction).
        sleep_until(Instant::now() - Duration::from_millis(1), Duration::ZERO);
    }

    #[test]
    fn jitter_summary_matches_the_samples() {
        let mut r = JitterRecorder::new(Duration::from_millis(10));
        let t0 = Instant::now();
        for us in [0u64, 100, 200, 300, 20_000] {
            r.record(t0, t0 + Duration::from_micros(us));
        }
        // An early wake-up counts as on time.
        r.record(t0 + Duration::from_millis(1), t0);
        let s = r.summary();
        assert_eq!(s.samples, 6);
        assert_eq!(s.misses, 1);
        assert!((s.max_ms - 20.0).abs() < 1e-9);
        // Sorted: 0, 0, 100, 200, 300, 20000 us; rank ceil(3) = 3 -> 100 us, in the bin
        // [100, 110) us whose upper edge is reported.
        assert!((s.p50_ms - 0.11).abs() < 1e-9, "{s:?}");
        // rank ceil(5.94) = 6 -> the 20 ms sample.
        assert!((s.p99_ms - 20.0).abs() < 0.011, "{s:?}");
        assert_eq!(JitterRecorder::default().summary().samples, 0);
    }

    #[test]
    fn refusals_are_notes_not_errors() {
        // (No real-time request is made here: a granted SCHED_FIFO would change the
        // test process's scheduling.)
        assert!(set_fifo_priority(0).unwrap_err().contains("1..=99"));
        let st = apply(&RtRequest::default());
        assert_eq!(st, RtStatus::default());
        assert!(st.summary().contains("SCHED_FIFO not granted"));
    }
}
