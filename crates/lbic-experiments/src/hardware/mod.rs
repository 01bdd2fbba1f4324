//! The stages on the real robot: a [`RobotSpec`] (the Pamy2 driver's configuration, the
//! stop flag and, where the ball matters, the tennicam vision) that the plant factory
//! ([`open_plant`]) turns into a [`Pamy2Driver`](lbic_hw::Pamy2Driver) behind the `Plant`
//! seam, running on the wall clock; its run reports (stop reason, link counters, jitter)
//! are collected for the run's outputs ([`RobotSpec::write_report`], DIR/robot.json).
//!
//! - [`vision`]: the tennicam stream as the runtime's ball world ([`vision::VisionBallWorld`],
//!   the same seam as the simulated vision), with interception and landing judged from
//!   the vision alone;
//! - [`lab`]: the emulated lab behind `lbic emulate lab`: one simulated world (arm,
//!   launcher, ball with racket contacts) served as Pamy2 telegrams and tennicam frames.

pub mod lab;
pub mod vision;

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use anyhow::{Context, Result};
use lbic_core::{NUM_DOFS, Observation, Plant, PlantError, PlantStats};
use lbic_hw::tennicam::FrameTransform;
use lbic_hw::{Pamy2Driver, RobotConfig, RunReport};
use serde::Serialize;

use crate::plant::{PlantKind, make_plant};

/// Where the ball vision is.
#[derive(Debug, Clone, PartialEq)]
pub struct VisionSpec {
    /// The tennicam publisher, `tcp://HOST:PORT` (the lab's: `tcp://rodau:7660`).
    pub endpoint: String,
    /// Vision-to-world transform (default: the lab's published one).
    pub transform: FrameTransform,
}

/// Called with a one-line message when the robot stops on its own (a fault), before the
/// ramp down ends: the front end shows it at once.
pub type StopNotice = Arc<dyn Fn(&str) + Send + Sync>;

/// The pressure limits the plant enforces: the robot's configuration, or the simulated
/// arm's (`lbic_arm::PressureLimits::default()`) without a robot.
pub fn pressure_limits(robot: Option<&RobotSpec>) -> lbic_arm::PressureLimits {
    robot.map_or_else(lbic_arm::PressureLimits::default, |r| r.config.pressures)
}

/// The robot a stage runs on (module doc).
#[derive(Clone)]
pub struct RobotSpec {
    /// The driver's configuration (address, limits, timing, safety, posture).
    pub config: RobotConfig,
    /// Set from SIGINT / SIGTERM: every driver of the stage stops and ramps down.
    pub stop: Arc<AtomicBool>,
    /// The ball vision, for the stages where the ball matters.
    pub vision: Option<VisionSpec>,
    /// Shown when a driver stops.
    pub notice: Option<StopNotice>,
    reports: Arc<Mutex<Vec<RunReport>>>,
}

impl std::fmt::Debug for RobotSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RobotSpec")
            .field("address", &self.config.address)
            .field("vision", &self.vision)
            .finish()
    }
}

impl PartialEq for RobotSpec {
    fn eq(&self, other: &Self) -> bool {
        self.config == other.config && self.vision == other.vision
    }
}

/// What DIR/robot.json holds.
#[derive(Debug, Clone, Serialize)]
pub struct RobotRunLog {
    /// The robot's address.
    pub address: String,
    /// The tennicam endpoint, if any.
    pub vision: Option<String>,
    /// How the stage ended: `completed`, `stopped on request`, or the error.
    pub outcome: String,
    /// One report per driver connection (ILC and evaluation: one per reference), in order.
    pub runs: Vec<RunReport>,
    /// The stop reasons of the runs, as text.
    pub stop_reasons: Vec<String>,
    /// The configuration used.
    pub config: RobotConfig,
}

impl RobotSpec {
    /// A robot with this configuration and stop flag, no vision.
    pub fn new(config: RobotConfig, stop: Arc<AtomicBool>) -> Self {
        Self {
            config,
            stop,
            vision: None,
            notice: None,
            reports: Arc::default(),
        }
    }

    /// Connects a driver (start-up: minimum pressures until the first reply).
    pub fn connect(&self) -> Result<Box<dyn Plant + Send>> {
        let driver = Pamy2Driver::connect(self.config.clone(), Arc::clone(&self.stop))
            .with_context(|| format!("connecting to the robot at udp://{}", self.config.address))?;
        Ok(Box::new(ReportingDriver {
            driver: Some(driver),
            reports: Arc::clone(&self.reports),
            notice: self.notice.clone(),
            noticed: false,
        }))
    }

    /// Whether a stop was requested (SIGINT / SIGTERM).
    pub fn stop_requested(&self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }

    /// The reports of the drivers finished so far.
    pub fn reports(&self) -> Vec<RunReport> {
        self.reports.lock().map(|r| r.clone()).unwrap_or_default()
    }

    /// Writes DIR/robot.json ([`RobotRunLog`]) with `outcome`.
    pub fn write_report(&self, dir: &Path, outcome: &str) -> Result<()> {
        let runs = self.reports();
        let log = RobotRunLog {
            address: self.config.address.clone(),
            vision: self.vision.as_ref().map(|v| v.endpoint.clone()),
            outcome: outcome.to_string(),
            stop_reasons: runs.iter().map(|r| r.stop.to_string()).collect(),
            runs,
            config: self.config.clone(),
        };
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        crate::files::write_json(&dir.join("robot.json"), &log)
    }
}

/// The plant of a stage: the robot when one is given, else the simulated plant `kind`
/// seeded with `seed` ([`make_plant`]).
pub fn open_plant(
    kind: PlantKind,
    robot: Option<&RobotSpec>,
    seed: u64,
) -> Result<Box<dyn Plant + Send>> {
    match robot {
        Some(r) => r.connect(),
        None => make_plant(kind, seed),
    }
}

/// [`open_plant`] with the simulated plant in the arm of a scene (its rest posture and
/// joint ranges, [`crate::plant::make_plant_in`]); a robot is its own arm.
pub fn open_plant_in(
    kind: PlantKind,
    robot: Option<&RobotSpec>,
    seed: u64,
    arm: &lbic_arm::ArmScene,
) -> Result<Box<dyn Plant + Send>> {
    match robot {
        Some(r) => r.connect(),
        None => crate::plant::make_plant_in(kind, seed, arm),
    }
}

/// The driver, reporting its run when it ends (shutdown or drop).
struct ReportingDriver {
    driver: Option<Pamy2Driver>,
    reports: Arc<Mutex<Vec<RunReport>>>,
    notice: Option<StopNotice>,
    noticed: bool,
}

impl ReportingDriver {
    fn d(&mut self) -> Result<&mut Pamy2Driver, PlantError> {
        self.driver
            .as_mut()
            .ok_or_else(|| PlantError::InvalidState("the robot link was shut down".into()))
    }

    fn notice_stop(&mut self) {
        if self.noticed {
            return;
        }
        if let (Some(n), Some(d)) = (&self.notice, &self.driver)
            && let Some(r) = d.stop_reason()
        {
            self.noticed = true;
            n(&format!(
                "robot stopped: {r}; ramping down to the minimum pressures over {} s",
                d.config()
                    .timing
                    .stop_ramp_s_for(matches!(r, lbic_hw::StopReason::NoReply { .. }))
            ));
        }
    }

    fn end(&mut self) -> Option<RunReport> {
        let mut d = self.driver.take()?;
        let r = d.finish();
        if let Ok(mut v) = self.reports.lock() {
            v.push(r.clone());
        }
        Some(r)
    }
}

impl Plant for ReportingDriver {
    fn reset(&mut self) -> Result<Observation, PlantError> {
        let r = self.d()?.reset();
        if r.is_err() {
            self.notice_stop();
        }
        r
    }
    fn step(&mut self, u: &[f64; NUM_DOFS]) -> Result<Observation, PlantError> {
        let r = self.d()?.step(u);
        if r.is_err() {
            self.notice_stop();
        }
        r
    }
    fn hold(&mut self) -> Result<Observation, PlantError> {
        let r = self.d()?.hold();
        if r.is_err() {
            self.notice_stop();
        }
        r
    }
    fn rest_q_rad(&self) -> [f64; NUM_DOFS] {
        self.driver
            .as_ref()
            .map_or(lbic_arm::REST_Q_RAD, |d| d.rest_q_rad())
    }
    fn stats(&self) -> PlantStats {
        self.driver.as_ref().map(|d| d.stats()).unwrap_or_default()
    }
    fn name(&self) -> String {
        self.driver
            .as_ref()
            .map_or_else(|| "pamy2 (shut down)".into(), |d| d.name())
    }
    fn shutdown(&mut self) -> Result<(), PlantError> {
        match self.end() {
            Some(r) if !r.reached_minimum => Err(PlantError::Io(format!(
                "exchange ended before the minimum pressures were commanded ({})",
                r.stop
            ))),
            _ => Ok(()),
        }
    }
}

impl Drop for ReportingDriver {
    fn drop(&mut self) {
        self.end();
    }
}

/// A plant whose `reset` returns an observation taken before (the arm already brought to
/// rest and held there while waiting for a ball) and whose steps go to `inner`: the
/// round's reset at t = 0 must not start a posture move while the ball flies.
pub struct HeldPlant<'a> {
    /// The robot.
    pub inner: &'a mut (dyn Plant + Send),
    /// The observation at rest.
    pub at_rest: Observation,
}

impl Plant for HeldPlant<'_> {
    fn reset(&mut self) -> Result<Observation, PlantError> {
        Ok(Observation {
            t_ns: 0,
            ..self.at_rest
        })
    }
    fn step(&mut self, u: &[f64; NUM_DOFS]) -> Result<Observation, PlantError> {
        self.inner.step(u)
    }
    fn rest_q_rad(&self) -> [f64; NUM_DOFS] {
        self.inner.rest_q_rad()
    }
    fn stats(&self) -> PlantStats {
        self.inner.stats()
    }
    fn name(&self) -> String {
        self.inner.name()
    }
}

/// The interception stage on the robot: one connection for the whole stage and the
/// tennicam vision. Per trial: `reset` (ramp to the anchors, posture move to rest), wait
/// for a new ball holding the arm at rest (`Plant::hold` every 10 ms), then one round on the wall clock with the robot held at rest as the
/// round's reset ([`HeldPlant`]) and the vision as its ball world.
pub struct RobotSession {
    plant: Box<dyn Plant + Send>,
    vision: vision::VisionBallWorld,
    stop: Arc<AtomicBool>,
    /// Longest wait for a ball.
    pub ball_timeout: std::time::Duration,
}

impl RobotSession {
    /// Connects the robot and subscribes to its vision (required).
    pub fn open(spec: &RobotSpec) -> Result<Self> {
        let Some(v) = &spec.vision else {
            anyhow::bail!(
                "interception on the robot needs the ball vision: pass --vision tcp://HOST:PORT"
            );
        };
        let vision = vision::VisionBallWorld::connect(v)?;
        Ok(Self {
            plant: spec.connect()?,
            vision,
            stop: Arc::clone(&spec.stop),
            ball_timeout: std::time::Duration::from_secs(60),
        })
    }

    /// One trial (type doc).
    pub fn round(
        &mut self,
        bus: &lbic_runtime::Bus,
        parts: &lbic_runtime::LoopComponents,
        ff: Box<dyn lbic_core::Feedforward + Send>,
    ) -> Result<lbic_runtime::RoundLog> {
        let at_rest = self
            .plant
            .reset()
            .map_err(|e| anyhow::anyhow!("bringing the arm to rest: {e}"))?;
        let rest = self.plant.rest_q_rad();
        let plant = &mut self.plant;
        let mut last = at_rest;
        // The arm is held at rest (the robot's posture controller) while the vision is
        // watched: a held command alone lets it drift.
        self.vision
            .wait_for_ball(self.ball_timeout, &self.stop, &mut || {
                last = plant
                    .hold()
                    .map_err(|e| anyhow::anyhow!("holding the arm at rest: {e}"))?;
                Ok(())
            })
            .with_context(|| {
                let off: Vec<String> = (0..NUM_DOFS)
                    .map(|d| format!("{:+.3}", at_rest.q_rad[d] - rest[d]))
                    .collect();
                format!(
                    "waiting for a ball with the arm at rest (joint offsets from rest after the reset: [{}] rad)",
                    off.join(", ")
                )
            })?;
        let mut held = HeldPlant {
            inner: self.plant.as_mut(),
            at_rest: last,
        };
        lbic_runtime::run_round_on(bus, parts, &mut held, &mut self.vision, ff, None)
            .map_err(|e| anyhow::anyhow!("{e}"))
    }

    /// Ends the run (ramp down) and writes DIR/vision.json (the stream's counters and
    /// latency).
    pub fn finish(mut self, dir: &Path) -> Result<()> {
        crate::files::write_json(&dir.join("vision.json"), &self.vision.report())?;
        self.plant
            .shutdown()
            .map_err(|e| anyhow::anyhow!("ending the run on the robot: {e}"))
    }
}
