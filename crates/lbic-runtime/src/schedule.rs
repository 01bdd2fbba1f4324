//! Rates, firing instants and the order of the tasks at a shared instant.
//!
//! A periodic task of integer rate `f` Hz fires at `t_k = floor(k * 1e9 / f)` ns,
//! k = 0, 1, 2, ... (exact integer arithmetic, so rates never drift). Tasks firing at
//! the same instant run in the order of [`Task`]:
//!
//! physics (plant step and ball world up to t) -> vision (samples available by t) ->
//! EKF + apex prediction -> planner -> feedforward -> PID -> actuation (latch the
//! command for the next physics step).

use lbic_core::TimeNs;
use lbic_core::time::NS_PER_S;
use serde::{Deserialize, Serialize};

/// The tasks of the interception loop, in their order at a shared instant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum Task {
    /// World physics: the plant's 10 ms step and the ball world up to `t`.
    Physics,
    /// Vision: measurements that became available by `t`.
    Vision,
    /// Ball EKF on the new measurements, then the apex (interception) prediction.
    Predict,
    /// Planning / re-planning of the reference.
    Plan,
    /// Feedforward over the current reference.
    Feedforward,
    /// Low-level PID + feedforward command.
    Control,
    /// Actuation: latch the command for the next physics step.
    Actuate,
}

impl Task {
    /// All tasks in their order at a shared instant.
    pub const ALL: [Task; 7] = [
        Task::Physics,
        Task::Vision,
        Task::Predict,
        Task::Plan,
        Task::Feedforward,
        Task::Control,
        Task::Actuate,
    ];

    /// Index in [`Task::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// Lower-case name (logs, reports).
    pub fn name(self) -> &'static str {
        match self {
            Task::Physics => "physics",
            Task::Vision => "vision",
            Task::Predict => "predict",
            Task::Plan => "plan",
            Task::Feedforward => "feedforward",
            Task::Control => "control",
            Task::Actuate => "actuate",
        }
    }
}

/// Rates of the tasks in Hz (integers). `Default`: FACTS/paper: physics 100 (the plant
/// seam's 10 ms), vision 180, prediction 60, planning 30, feedforward 10, control and
/// actuation 100.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Rates {
    /// Physics (plant + ball world), Hz; must be 100 (the Plant seam's step).
    pub physics_hz: u32,
    /// Vision polling, Hz.
    pub vision_hz: u32,
    /// Ball prediction, Hz.
    pub predict_hz: u32,
    /// Planning, Hz.
    pub plan_hz: u32,
    /// Feedforward, Hz.
    pub feedforward_hz: u32,
    /// Control (PID) and actuation, Hz; must be 100 (the reference's sample rate).
    pub control_hz: u32,
}

impl Default for Rates {
    fn default() -> Self {
        Self {
            physics_hz: 100,
            vision_hz: 180,
            predict_hz: 60,
            plan_hz: 30,
            feedforward_hz: 10,
            control_hz: 100,
        }
    }
}

/// A rate outside its allowed range.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("rates.{field} = {value} Hz: must be {bound}")]
pub struct RateError {
    /// The field.
    pub field: &'static str,
    /// Its value.
    pub value: u32,
    /// The bound.
    pub bound: &'static str,
}

impl Rates {
    /// Checks every rate: physics and control exactly 100 Hz, the others in 1..=10000.
    pub fn validate(&self) -> Result<(), RateError> {
        for (field, value) in [
            ("physics_hz", self.physics_hz),
            ("control_hz", self.control_hz),
        ] {
            if value != 100 {
                return Err(RateError {
                    field,
                    value,
                    bound: "100 (the plant step and the reference are 10 ms)",
                });
            }
        }
        for (field, value) in [
            ("vision_hz", self.vision_hz),
            ("predict_hz", self.predict_hz),
            ("plan_hz", self.plan_hz),
            ("feedforward_hz", self.feedforward_hz),
        ] {
            if !(1..=10_000).contains(&value) {
                return Err(RateError {
                    field,
                    value,
                    bound: "in 1..=10000",
                });
            }
        }
        Ok(())
    }

    /// Rate of `task`, Hz.
    pub fn hz(&self, task: Task) -> u32 {
        match task {
            Task::Physics => self.physics_hz,
            Task::Vision => self.vision_hz,
            Task::Predict => self.predict_hz,
            Task::Plan => self.plan_hz,
            Task::Feedforward => self.feedforward_hz,
            Task::Control | Task::Actuate => self.control_hz,
        }
    }
}

/// `t_k = floor(k * 1e9 / rate_hz)` ns (the k-th firing of a task of rate `rate_hz`).
pub fn instant_ns(k: u64, rate_hz: u32) -> TimeNs {
    ((u128::from(k) * NS_PER_S as u128) / u128::from(rate_hz.max(1))) as TimeNs
}

/// Deterministic merge of the periodic tasks: yields `(t_ns, task)` in time order,
/// ties in the order of [`Task`], up to and including `until_ns`.
#[derive(Debug, Clone)]
pub struct Schedule {
    rates: Rates,
    next_k: [u64; 7],
    until_ns: TimeNs,
}

impl Schedule {
    /// The schedule of `rates` from t = 0 up to `until_ns` (inclusive).
    pub fn new(rates: Rates, until_ns: TimeNs) -> Self {
        Self {
            rates,
            next_k: [0; 7],
            until_ns,
        }
    }

    /// Moves the end of the schedule (e.g. once the round's length is known).
    pub fn set_until(&mut self, until_ns: TimeNs) {
        self.until_ns = until_ns;
    }
}

impl Iterator for Schedule {
    type Item = (TimeNs, Task);

    fn next(&mut self) -> Option<Self::Item> {
        let mut best: Option<(TimeNs, Task)> = None;
        for task in Task::ALL {
            let t = instant_ns(self.next_k[task.index()], self.rates.hz(task));
            // Strict `<` keeps the earlier task of Task::ALL on ties.
            if best.is_none_or(|(bt, _)| t < bt) {
                best = Some((t, task));
            }
        }
        let (t, task) = best?;
        if t > self.until_ns {
            return None;
        }
        self.next_k[task.index()] += 1;
        Some((t, task))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_and_order_over_one_second() {
        let events: Vec<_> = Schedule::new(Rates::default(), NS_PER_S - 1).collect();
        let count = |task: Task| events.iter().filter(|e| e.1 == task).count();
        assert_eq!(count(Task::Physics), 100);
        assert_eq!(count(Task::Vision), 180);
        assert_eq!(count(Task::Predict), 60);
        assert_eq!(count(Task::Plan), 30);
        assert_eq!(count(Task::Feedforward), 10);
        assert_eq!(count(Task::Control), 100);
        assert_eq!(count(Task::Actuate), 100);
        // Time never goes back; at equal times the order of Task::ALL holds.
        for w in events.windows(2) {
            assert!(w[0].0 < w[1].0 || (w[0].0 == w[1].0 && w[0].1 < w[1].1));
        }
        // At t = 0 every task fires, in the documented order.
        let at0: Vec<Task> = events
            .iter()
            .take_while(|e| e.0 == 0)
            .map(|e| e.1)
            .collect();
        assert_eq!(at0, Task::ALL.to_vec());
        // 100 ms: physics, vision (18th frame), predict (6th), plan (3rd), ff, control, actuate.
        let at100: Vec<Task> = events
            .iter()
            .filter(|e| e.0 == 100_000_000)
            .map(|e| e.1)
            .collect();
        assert_eq!(at100, Task::ALL.to_vec());
        // Firing instants are floor(k * 1e9 / f): 60 Hz -> 16_666_666, 33_333_333, 50_000_000.
        let pred: Vec<TimeNs> = events
            .iter()
            .filter(|e| e.1 == Task::Predict)
            .take(4)
            .map(|e| e.0)
            .collect();
        assert_eq!(pred, vec![0, 16_666_666, 33_333_333, 50_000_000]);
        // No drift: the 60th 60-Hz instant is exactly 1 s.
        assert_eq!(instant_ns(60, 60), NS_PER_S);
        assert_eq!(instant_ns(180 * 3600, 180), 3600 * NS_PER_S);
    }

    #[test]
    fn rate_validation_names_the_field() {
        let r = Rates {
            control_hz: 200,
            ..Rates::default()
        };
        assert!(r.validate().unwrap_err().to_string().contains("control_hz"));
        let r = Rates {
            plan_hz: 0,
            ..Rates::default()
        };
        assert!(r.validate().unwrap_err().to_string().contains("plan_hz"));
        assert!(Rates::default().validate().is_ok());
    }
}
