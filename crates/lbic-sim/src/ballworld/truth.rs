//! The simulated true flight: the lab's ball model (kd = 0.129 1/m, Magnus with
//! slowly decaying spin), table bounce with a small seeded per-ball variation of
//! Gamma, net, floor and an optional racket, integrated at 1 ms with event-located
//! contacts ([`lbic_ball::contact::World`]).

use lbic_ball::contact::{ContactEvent, ContactParams, RacketMotion, TableBounce, World};
use lbic_ball::{BallState, FlightParams, ImpactModel, ParamError, TableGeometry};
use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// Parameters of the true world.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TruthParams {
    /// Flight physics (default: the lab's ball model, kd = 0.129).
    pub flight: FlightParams,
    /// Table geometry (project world frame).
    pub table: TableGeometry,
    /// Contact laws (default: FACTS Gamma on the table, racket e = 0.78).
    pub contacts: ContactParams,
    /// Standard deviation of the per-ball relative variation of each Gamma
    /// diagonal entry (and absolute variation of the off-diagonal ones), (0.02).
    pub gamma_jitter_sd: f64,
    /// Integration step, s (0.001).
    pub dt_s: f64,
    /// Simulated duration after launch, s (1.6).
    pub duration_s: f64,
}

impl Default for TruthParams {
    fn default() -> Self {
        Self {
            flight: FlightParams::lab_ball_model(),
            table: TableGeometry::default(),
            contacts: ContactParams::default(),
            gamma_jitter_sd: 0.02,
            dt_s: 0.001,
            duration_s: 1.6,
        }
    }
}

impl TruthParams {
    /// Checks every part.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.flight.validate()?;
        self.table.validate()?;
        self.contacts.validate()?;
        let ok = |c: bool, f: &'static str, v: f64, b: &'static str| {
            if c {
                Ok(())
            } else {
                Err(ParamError {
                    field: f,
                    value: v,
                    bound: b,
                })
            }
        };
        ok(
            self.gamma_jitter_sd.is_finite() && (0.0..0.2).contains(&self.gamma_jitter_sd),
            "truth.gamma_jitter_sd",
            self.gamma_jitter_sd,
            "in [0, 0.2)",
        )?;
        ok(
            self.dt_s.is_finite() && self.dt_s > 0.0 && self.dt_s <= 0.01,
            "truth.dt_s",
            self.dt_s,
            "in (0, 0.01]",
        )?;
        ok(
            self.duration_s.is_finite() && self.duration_s > 0.0 && self.duration_s <= 30.0,
            "truth.duration_s",
            self.duration_s,
            "in (0, 30]",
        )
    }

    /// Contact parameters with this ball's seeded Gamma variation.
    pub fn jittered_contacts<R: Rng + ?Sized>(&self, rng: &mut R) -> ContactParams {
        let mut c = self.contacts;
        if let (TableBounce::Linear(m), Ok(n)) =
            (&mut c.table, Normal::new(0.0, self.gamma_jitter_sd))
            && self.gamma_jitter_sd > 0.0
        {
            for i in 0..3 {
                for j in 0..3 {
                    let e: f64 = n.sample(rng);
                    if i == j {
                        m.gamma[i][j] *= 1.0 + e
                    } else {
                        m.gamma[i][j] += 0.5 * e
                    }
                }
            }
            // Keep the bounce physical.
            m.gamma[2][2] = m.gamma[2][2].clamp(-1.0, -0.3);
        }
        c
    }
}

/// A simulated true trajectory, sampled every `dt_s` from launch (t = 0).
#[derive(Debug, Clone, PartialEq)]
pub struct TruthTrajectory {
    /// `(t_s, state)` at every integration step.
    pub samples: Vec<(f64, BallState)>,
    /// Every contact, in time order.
    pub events: Vec<ContactEvent>,
    /// The impact model this ball bounced with (after jitter).
    pub impact: Option<ImpactModel>,
    /// Contact parameters used (with jitter) — needed to re-evaluate states.
    pub contacts: ContactParams,
    /// Flight params used.
    pub flight: FlightParams,
    /// Table used.
    pub table: TableGeometry,
    /// Step used, s.
    pub dt_s: f64,
}

impl TruthTrajectory {
    /// True state at `t_s` (re-integrated from the sample before it, with contacts;
    /// the racket is not re-applied, so use it only before a racket contact).
    /// `None` outside the simulated span.
    pub fn state_at(&self, t_s: f64) -> Option<BallState> {
        let first = self.samples.first()?.0;
        let last = self.samples.last()?.0;
        if !(t_s >= first && t_s <= last) {
            return None;
        }
        let k = (((t_s - first) / self.dt_s).floor() as usize).min(self.samples.len() - 1);
        let (tk, sk) = self.samples[k];
        let world = World {
            flight: self.flight,
            table: self.table,
            contacts: self.contacts,
            racket: None,
        };
        let mut ev = Vec::new();
        Some(if t_s > tk {
            world.step(&sk, tk, t_s - tk, &mut ev)
        } else {
            sk
        })
    }

    /// Whether the ball's first contact is the table on the robot's half (`y` below the
    /// net plane, the table's centre line): a legal incoming ball, one that can be hit
    /// after its bounce.
    pub fn first_contact_on_robot_half(&self) -> bool {
        self.events.first().is_some_and(|e| {
            e.kind == lbic_ball::contact::ContactKind::Table
                && e.before.p.y < self.table.center_xy_m[1]
        })
    }

    /// The first table contact.
    pub fn first_bounce(&self) -> Option<&ContactEvent> {
        self.events
            .iter()
            .find(|e| e.kind == lbic_ball::contact::ContactKind::Table)
    }

    /// The apex after the first table bounce: `(t_s, state)` where vz turns
    /// negative, interpolated linearly in vz between samples
    /// ([`lbic_ball::apex::apex_time_of_samples`]), the state re-integrated there.
    pub fn apex_after_first_bounce(&self) -> Option<(f64, BallState)> {
        let tb = self.first_bounce()?.t_s;
        let t = lbic_ball::apex::apex_time_of_samples(&self.samples, tb, |s| s.v.z)?;
        self.state_at(t).map(|s| (t, s))
    }
}

/// Simulates one ball from `launch` at t = 0 with this ball's seeded Gamma jitter.
pub fn simulate_truth<R: Rng + ?Sized>(
    launch: &BallState,
    params: &TruthParams,
    racket: Option<&dyn RacketMotion>,
    rng: &mut R,
) -> Result<TruthTrajectory, ParamError> {
    params.validate()?;
    let contacts = params.jittered_contacts(rng);
    let world = World {
        flight: params.flight,
        table: params.table,
        contacts,
        racket,
    };
    let (samples, events) = world.propagate(launch, 0.0, params.duration_s, params.dt_s, true);
    let impact = match contacts.table {
        TableBounce::Linear(m) => Some(m),
        TableBounce::Friction { .. } => None,
    };
    Ok(TruthTrajectory {
        samples,
        events,
        impact,
        contacts,
        flight: params.flight,
        table: params.table,
        dt_s: params.dt_s,
    })
}
