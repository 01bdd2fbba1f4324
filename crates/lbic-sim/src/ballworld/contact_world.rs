//! The simulated ball world of the online loop: [`ContactBallWorld`] implements the
//! ball-world seam ([`lbic_core::world::BallWorld`]) for a simulated ball. It integrates
//! the true flight with [`lbic_ball::contact::World::step`] (1 ms steps, table, net, floor
//! and the moving racket blade located in time inside each step, so a fast blade cannot
//! pass through the ball unseen) and replays a list of vision samples computed beforehand
//! for the flight without racket ([`super::observe`]), delivering only those captured
//! before the racket contact. [`ContactBallWorld::of_simulated`] builds it from a
//! [`SimulatedBall`] (its launch, truth physics and vision).

use lbic_ball::BallState;
use lbic_ball::contact::{ContactEvent, ContactKind, ContactParams, World};
use lbic_ball::{FlightParams, TableGeometry};
use lbic_core::TimeNs;
use lbic_core::time::{ns_to_s, s_to_ns};
use lbic_core::world::{
    BallSensor, BallTruth, BallWorld, Landing, Measurement, RacketHit, RacketSweep,
    TimedMeasurement,
};

use super::SimulatedBall;

/// The simulated ball of the module doc.
#[derive(Debug, Clone)]
pub struct ContactBallWorld {
    flight: FlightParams,
    table: TableGeometry,
    contacts: ContactParams,
    dt_s: f64,
    state: BallState,
    k: u64,
    pending: Vec<TimedMeasurement>,
    next: usize,
    hit: Option<RacketHit>,
    landing: Option<Landing>,
    events: Vec<ContactEvent>,
    finished: bool,
}

impl ContactBallWorld {
    /// A ball launched at t = 0 from `launch` with the given physics (`dt_s` = integration
    /// step, 0.001 s as the simulator's truth) and the vision samples of its flight
    /// without racket (any order).
    pub fn new(
        launch: BallState,
        flight: FlightParams,
        table: TableGeometry,
        contacts: ContactParams,
        dt_s: f64,
        mut measurements: Vec<TimedMeasurement>,
    ) -> Result<Self, String> {
        flight.validate().map_err(|e| e.to_string())?;
        table.validate().map_err(|e| e.to_string())?;
        contacts.validate().map_err(|e| e.to_string())?;
        if !(dt_s.is_finite() && dt_s > 0.0 && dt_s <= 0.01) {
            return Err(format!("ball world dt_s = {dt_s}: must be in (0, 0.01] s"));
        }
        measurements.sort_by_key(|m| m.available_ns);
        Ok(Self {
            flight,
            table,
            contacts,
            dt_s,
            state: launch,
            k: 0,
            pending: measurements,
            next: 0,
            hit: None,
            landing: None,
            events: Vec::new(),
            finished: false,
        })
    }

    /// The world of a simulated ball: its launch, the physics its truth was integrated with
    /// (flight, table, contacts with their jitter, step) and its vision samples with the
    /// times they become available.
    pub fn of_simulated(ball: &SimulatedBall) -> Result<Self, String> {
        let meas = ball
            .measurements
            .iter()
            .map(|s| TimedMeasurement::from_seconds(s.t_s, s.available_s, s.p_m))
            .collect();
        let t = &ball.truth;
        Self::new(ball.launch, t.flight, t.table, t.contacts, t.dt_s, meas)
    }

    /// Current simulated time of the true ball, s.
    pub fn t_s(&self) -> f64 {
        self.k as f64 * self.dt_s
    }

    /// Every contact so far.
    pub fn events(&self) -> &[ContactEvent] {
        &self.events
    }
}

impl BallSensor for ContactBallWorld {
    fn poll(&mut self, t_ns: TimeNs, out: &mut Vec<Measurement>) {
        let world_t_ns = s_to_ns(self.t_s());
        while let Some(m) = self.pending.get(self.next) {
            // Not yet available, or captured later than the true ball has been simulated
            // (its racket contact would not be known yet).
            if m.available_ns > t_ns || m.m.t_capture_ns > world_t_ns {
                break;
            }
            self.next += 1;
            if self.hit.is_some_and(|h| m.m.t_capture_ns >= h.t_ns) {
                continue;
            }
            out.push(m.m);
        }
    }
}

impl BallWorld for ContactBallWorld {
    fn advance(&mut self, t_ns: TimeNs, sweep: &RacketSweep) -> Result<(), String> {
        let t_end = ns_to_s(t_ns);
        let world = World {
            flight: self.flight,
            table: self.table,
            contacts: self.contacts,
            racket: Some(sweep),
        };
        while !self.finished && (self.k + 1) as f64 * self.dt_s <= t_end + 1e-12 {
            let t = self.t_s();
            let n0 = self.events.len();
            self.state = world.step(&self.state, t, self.dt_s, &mut self.events);
            self.k += 1;
            if !self
                .state
                .p
                .iter()
                .chain(self.state.v.iter())
                .all(|v| v.is_finite())
            {
                return Err(format!("ball state not finite at t = {t:.3} s"));
            }
            for e in &self.events[n0..] {
                match e.kind {
                    ContactKind::Racket if self.hit.is_none() => {
                        self.hit = Some(RacketHit {
                            t_ns: s_to_ns(e.t_s),
                            ball_m: e.before.p.into(),
                            v_before_mps: e.before.v.into(),
                            v_after_mps: e.after.v.into(),
                        });
                    }
                    ContactKind::Table if self.hit.is_some() && self.landing.is_none() => {
                        self.landing = Some(Landing {
                            t_ns: s_to_ns(e.t_s),
                            ball_m: e.before.p.into(),
                        });
                    }
                    ContactKind::Floor => self.finished = true,
                    _ => {}
                }
            }
        }
        Ok(())
    }

    fn truth(&self) -> Option<BallTruth> {
        Some(BallTruth {
            p_m: self.state.p.into(),
            v_mps: self.state.v.into(),
        })
    }

    fn racket_hit(&self) -> Option<RacketHit> {
        self.hit
    }

    fn landing(&self) -> Option<Landing> {
        self.landing
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use lbic_core::world::BladePose;
    use nalgebra::Vector3;

    fn blade(x: f64, z: f64) -> BladePose {
        BladePose {
            centre_m: [x, 0.6, z],
            normal: [-1.0, 0.0, 0.0],
            axis: [0.0, 0.0, 1.0],
        }
    }

    fn world_with_ball() -> ContactBallWorld {
        let launch = BallState::new(Vector3::new(0.0, 0.6, 1.0), Vector3::new(0.0, -0.1, 0.0));
        let m = |t_ms: i64| TimedMeasurement {
            m: Measurement {
                t_capture_ns: t_ms * 1_000_000,
                p_m: [0.0, 0.6, 1.0],
            },
            available_ns: t_ms * 1_000_000 + 15_000_000,
        };
        ContactBallWorld::new(
            launch,
            FlightParams::vacuum(),
            TableGeometry::default(),
            ContactParams::default(),
            0.001,
            vec![m(5), m(12), m(2)],
        )
        .unwrap()
    }

    #[test]
    fn a_fast_blade_sweeping_through_the_ball_in_one_step_hits_it() {
        // The blade moves 0.4 m (40 m/s) in one 10 ms step across the ball.
        let mut w = world_with_ball();
        let sweep = |z: f64| RacketSweep {
            t0_ns: 0,
            t1_ns: 10_000_000,
            pose0: blade(0.2, z),
            pose1: blade(-0.2, z),
            width_m: 0.149,
            height_m: 0.188,
        };
        w.advance(10_000_000, &sweep(1.0)).unwrap();
        let h = w.racket_hit().expect("swept contact found");
        // The contact is when the blade plane is one radius from the ball centre: x_c = +0.02.
        let t_expect = (0.2 - 0.02) / 40.0;
        assert!(
            (h.t_ns as f64 * 1e-9 - t_expect).abs() < 1e-4,
            "hit at {} ns",
            h.t_ns
        );
        assert!(
            h.v_after_mps[0] < -40.0,
            "ball pushed along the sweep: {:?}",
            h.v_after_mps
        );
        // The same sweep 0.2 m above the ball (outside the 0.188 m blade) misses.
        let mut w = world_with_ball();
        w.advance(10_000_000, &sweep(1.2)).unwrap();
        assert!(w.racket_hit().is_none());
    }

    #[test]
    fn vision_delivers_available_samples_in_order_and_none_after_the_hit() {
        let mut w = world_with_ball();
        let still = RacketSweep {
            t0_ns: 0,
            t1_ns: 10_000_000,
            pose0: blade(1.0, 1.0),
            pose1: blade(1.0, 1.0),
            width_m: 0.149,
            height_m: 0.188,
        };
        let mut out = Vec::new();
        w.poll(30_000_000, &mut out);
        // Captures at 2, 5, 12 ms are available by 30 ms, but the true ball is only at 0 ms.
        assert!(out.is_empty());
        w.advance(10_000_000, &still).unwrap();
        w.poll(30_000_000, &mut out);
        let t: Vec<i64> = out.iter().map(|m| m.t_capture_ns / 1_000_000).collect();
        assert_eq!(t, vec![2, 5]);
        w.advance(20_000_000, &still).unwrap();
        out.clear();
        w.poll(30_000_000, &mut out);
        assert_eq!(out.len(), 1);
    }
}
