//! The ball-world seam: what the online loop sees of the ball and, in simulation, of the
//! true ball and its contacts with the racket and the table.
//!
//! - [`BallSensor`]: time-stamped ball positions ([`Measurement`]), possibly none
//!   (occlusion); implemented by the simulated vision, a replay ([`ReplaySensor`]) and the
//!   lab's camera stream.
//! - [`BallWorld`]: a sensor that also advances the true ball over each physics step with
//!   the racket blade's motion ([`RacketSweep`]) and reports the true state
//!   ([`BallTruth`]), the racket contact ([`RacketHit`]) and the landing after it
//!   ([`Landing`]). On hardware these are unknown (`None`).
//!
//! The seam is plain data and lives below both the runtime (which drives it) and the
//! simulator (whose contact ball world, `lbic_sim::ballworld::ContactBallWorld`,
//! implements it). The blade's motion as a contact model reads it is
//! `lbic_ball::contact::RacketMotion`, implemented for [`RacketSweep`] in `lbic-ball`.

use serde::{Deserialize, Serialize};

use crate::TimeNs;
use crate::time::s_to_ns;

/// One ball position measurement.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Measurement {
    /// Capture time stamp (launch clock), ns.
    pub t_capture_ns: TimeNs,
    /// Measured ball centre in the world frame, m.
    pub p_m: [f64; 3],
}

/// A vision sample with the time it becomes available to the program.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TimedMeasurement {
    /// The measurement (capture time and position).
    pub m: Measurement,
    /// Time it becomes available, ns (capture + latency).
    pub available_ns: TimeNs,
}

impl TimedMeasurement {
    /// A measurement captured at `t_capture_s` at `p_m` (world, m) and available at
    /// `available_s` (times in s from the launch, rounded to integer ns).
    pub fn from_seconds(t_capture_s: f64, available_s: f64, p_m: [f64; 3]) -> Self {
        Self {
            m: Measurement {
                t_capture_ns: s_to_ns(t_capture_s),
                p_m,
            },
            available_ns: s_to_ns(available_s),
        }
    }
}

/// Time-stamped ball position measurements.
pub trait BallSensor {
    /// Appends to `out` every measurement that became available by `t_ns` and was not
    /// delivered before, in capture order.
    fn poll(&mut self, t_ns: TimeNs, out: &mut Vec<Measurement>);
}

/// Pose of the racket blade in the world frame (`lbic_arm::racket::Racket::pose` computes
/// it from the joint angles).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BladePose {
    /// Blade centre, m.
    pub centre_m: [f64; 3],
    /// Unit normal of the blade face.
    pub normal: [f64; 3],
    /// Unit vector along the forearm (elbow towards the blade), in the blade plane.
    pub axis: [f64; 3],
}

/// The racket blade's motion over one physics step: poses at both ends (linear in between;
/// the contact model's view of it is `lbic_ball`'s `RacketMotion` impl).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RacketSweep {
    /// Start of the step, ns.
    pub t0_ns: TimeNs,
    /// End of the step, ns.
    pub t1_ns: TimeNs,
    /// Blade pose at the start.
    pub pose0: BladePose,
    /// Blade pose at the end.
    pub pose1: BladePose,
    /// Blade width (across the forearm), m.
    pub width_m: f64,
    /// Blade height (along the forearm), m.
    pub height_m: f64,
}

/// True ball state at a physics tick (simulation only).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BallTruth {
    /// Ball centre, m.
    pub p_m: [f64; 3],
    /// Velocity, m/s.
    pub v_mps: [f64; 3],
}

/// The racket contact.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RacketHit {
    /// Contact time, ns.
    pub t_ns: TimeNs,
    /// Ball centre at contact, m.
    pub ball_m: [f64; 3],
    /// Ball velocity before, m/s.
    pub v_before_mps: [f64; 3],
    /// Ball velocity after, m/s.
    pub v_after_mps: [f64; 3],
}

/// The first table contact after the racket contact.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Landing {
    /// Contact time, ns.
    pub t_ns: TimeNs,
    /// Ball centre at contact, m.
    pub ball_m: [f64; 3],
}

/// A ball world: vision plus (in simulation) the true ball and its contacts.
pub trait BallWorld: BallSensor {
    /// Advances the true ball to `t_ns` (`sweep` covers the step). Hardware: nothing.
    fn advance(&mut self, t_ns: TimeNs, sweep: &RacketSweep) -> Result<(), String>;
    /// The true ball now, if known.
    fn truth(&self) -> Option<BallTruth>;
    /// The racket contact, once it happened.
    fn racket_hit(&self) -> Option<RacketHit>;
    /// The first table contact after the racket contact, once it happened.
    fn landing(&self) -> Option<Landing>;
}

/// A ball world that only replays measurements (no truth, no contacts): hardware logs,
/// replay of a logged round.
#[derive(Debug, Clone, Default)]
pub struct ReplaySensor {
    items: Vec<TimedMeasurement>,
    next: usize,
}

impl ReplaySensor {
    /// Measurements sorted by availability (stable: equal times keep their order).
    pub fn new(mut items: Vec<TimedMeasurement>) -> Self {
        items.sort_by_key(|m| m.available_ns);
        Self { items, next: 0 }
    }
}

impl BallSensor for ReplaySensor {
    fn poll(&mut self, t_ns: TimeNs, out: &mut Vec<Measurement>) {
        while let Some(m) = self.items.get(self.next) {
            if m.available_ns > t_ns {
                break;
            }
            out.push(m.m);
            self.next += 1;
        }
    }
}

impl BallWorld for ReplaySensor {
    fn advance(&mut self, _t_ns: TimeNs, _sweep: &RacketSweep) -> Result<(), String> {
        Ok(())
    }
    fn truth(&self) -> Option<BallTruth> {
        None
    }
    fn racket_hit(&self) -> Option<RacketHit> {
        None
    }
    fn landing(&self) -> Option<Landing> {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replay_delivers_by_availability_in_capture_order_once() {
        let m = |cap_ms: i64, avail_ms: i64| TimedMeasurement {
            m: Measurement {
                t_capture_ns: cap_ms * 1_000_000,
                p_m: [cap_ms as f64, 0.0, 0.0],
            },
            available_ns: avail_ms * 1_000_000,
        };
        let mut r = ReplaySensor::new(vec![m(10, 25), m(2, 17), m(5, 17)]);
        let mut out = Vec::new();
        r.poll(16_000_000, &mut out);
        assert!(out.is_empty());
        r.poll(17_000_000, &mut out);
        let caps: Vec<i64> = out.iter().map(|m| m.t_capture_ns / 1_000_000).collect();
        assert_eq!(caps, vec![2, 5]);
        r.poll(30_000_000, &mut out);
        r.poll(40_000_000, &mut out);
        assert_eq!(out.len(), 3);
        assert_eq!(out[2].t_capture_ns, 10_000_000);
        assert!(r.truth().is_none() && r.racket_hit().is_none() && r.landing().is_none());
    }
}
