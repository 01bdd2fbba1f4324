//! The emulated lab behind `lbic emulate lab`: one simulated world served over the real
//! wire protocols. [`LabWorld`] is a `Plant` (so the Pamy2 [`Emulator`] serves it with the
//! robot's telegrams at 500 Hz and steps it at 100 Hz) that also holds the launcher and
//! the ball: every 10 ms step it moves the simulated arm, moves the ball (1 ms steps
//! against table, net, floor and the racket blade swept between the arm's poses,
//! `lbic_sim::ballworld::ContactBallWorld`) and publishes the vision's frames of that step
//! (180 Hz, the ball in the vision frame with 1.5 mm of seeded Gaussian noise per axis, or
//! `null` when there is no ball; `time` = the capture's wall-clock Unix ns) on a tennicam
//! PUB socket.
//!
//! The launcher shoots ball `i` of the intercept stage's launcher (`derive_seed(seed,
//! "ball-world")`, so the same balls as `lbic intercept --seed S`) when the arm has been
//! at rest (every joint within 0.05 rad of the rest posture) for `shot_rest_s` and the
//! last ball has ended (floor, or 3.5 s of flight). Every shot and its outcome (racket
//! contact, landing, returned) is kept in [`ShotRecord`]s.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use anyhow::{Context, Result};
use lbic_arm::{ArmGeometry, Racket};
use lbic_core::time::s_to_ns;
use lbic_core::{NUM_DOFS, Observation, Plant, PlantError, PlantStats, TimeNs, derive_seed};
use lbic_hw::tennicam::{Frame, FrameTransform};
use lbic_hw::tennicam_net::{TennicamPublisher, unix_ns};
use lbic_hw::{Emulator, EmulatorOptions, EmulatorReport, Faults, RobotConfig};
use lbic_runtime::BallWorld;
use lbic_runtime::world::RacketSweep;
use lbic_sim::ballworld::{BallWorldParams, ContactBallWorld};
use rand::RngExt;
use serde::Serialize;

use crate::intercept::{LauncherKind, ball_world};
use crate::scene::Scene;

/// Vision frame rate, Hz.
const FRAME_HZ: f64 = 180.0;
/// Vision noise per axis, m.
const NOISE_SD_M: f64 = 0.0015;
/// Longest flight, s.
const MAX_FLIGHT_S: f64 = 3.5;
/// Distance to the rest posture that counts as at rest, rad.
const REST_TOL_RAD: f64 = 0.05;

/// One launched ball and what happened to it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ShotRecord {
    /// Ball index (the launcher's stream).
    pub ball: u64,
    /// World time of the shot, s since the emulator started stepping.
    pub shot_at_s: f64,
    /// The racket touched the ball.
    pub intercepted: bool,
    /// The ball's first table contact after the racket was on the opponent's half.
    pub returned: bool,
    /// The first contact without the racket would have been on the robot's half.
    pub playable: bool,
    /// Ball centre at the racket contact, m.
    pub hit_m: Option<[f64; 3]>,
    /// Ball centre at the landing after the contact, m.
    pub landing_m: Option<[f64; 3]>,
}

struct Ball {
    world: ContactBallWorld,
    t_launch_ns: TimeNs,
    record: usize,
}

/// The simulated lab world (module doc).
pub struct LabWorld {
    arm: Box<dyn Plant + Send>,
    geometry: ArmGeometry,
    racket: Racket,
    net_y_m: f64,
    rest_q_rad: [f64; NUM_DOFS],
    params: BallWorldParams,
    ball_seed: u64,
    next_ball: u64,
    ball: Option<Ball>,
    t_ns: TimeNs,
    last_pose: Option<lbic_arm::racket::BladePose>,
    at_rest_since: Option<TimeNs>,
    shot_rest_ns: TimeNs,
    publisher: Option<TennicamPublisher>,
    transform: FrameTransform,
    rng: rand::rngs::StdRng,
    frame: i64,
    /// Frames published, shared with [`RunningLab`] (the world itself moves into the
    /// emulator's thread).
    published: Arc<std::sync::atomic::AtomicU64>,
    shots: Arc<Mutex<Vec<ShotRecord>>>,
}

impl LabWorld {
    /// The world of master seed `seed` in `scene` (arm `crate::plant::sim_plant_in(seed,
    /// &scene.arm)`, the scene's table and racket, balls of its launcher with the setting
    /// `launcher_kind` applied), publishing its vision on `publisher` (none: no vision).
    pub fn new(
        seed: u64,
        scene: &Scene,
        launcher_kind: LauncherKind,
        shot_rest_s: f64,
        publisher: Option<TennicamPublisher>,
    ) -> Result<Self> {
        scene.validate()?;
        let scene = crate::intercept::scene_with_launcher(scene, launcher_kind);
        let params = scene.ball_world(&BallWorldParams::default());
        params.validate().map_err(|e| anyhow::anyhow!("{e}"))?;
        if !(shot_rest_s.is_finite() && shot_rest_s >= 0.0) {
            anyhow::bail!("--shot-rest-s must be finite and >= 0, got {shot_rest_s}");
        }
        Ok(Self {
            arm: crate::plant::sim_plant_in(seed, &scene.arm)?,
            geometry: scene.arm.geometry,
            racket: scene.arm.racket,
            net_y_m: scene.for_loop().net_y_m(),
            rest_q_rad: scene.arm.rest_q_rad,
            params,
            ball_seed: derive_seed(seed, "ball-world"),
            next_ball: 0,
            ball: None,
            t_ns: 0,
            last_pose: None,
            at_rest_since: None,
            shot_rest_ns: s_to_ns(shot_rest_s),
            publisher,
            transform: FrameTransform::default(),
            rng: lbic_core::rng_for(seed, "lab-vision"),
            frame: 0,
            published: Arc::default(),
            shots: Arc::default(),
        })
    }

    /// The shots so far (shared: readable while the emulator runs).
    pub fn shots(&self) -> Arc<Mutex<Vec<ShotRecord>>> {
        Arc::clone(&self.shots)
    }

    fn gauss(&mut self) -> f64 {
        // Box-Muller on two uniforms in (0, 1].
        let u1: f64 = 1.0 - self.rng.random::<f64>();
        let u2: f64 = self.rng.random::<f64>();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }

    fn shoot(&mut self) -> Result<(), PlantError> {
        let (world, playable) = ball_world(&self.params, self.ball_seed, self.next_ball)
            .map_err(|e| PlantError::InvalidState(format!("launcher: {e:#}")))?;
        let mut shots = self.shots.lock().unwrap_or_else(|p| p.into_inner());
        shots.push(ShotRecord {
            ball: self.next_ball,
            shot_at_s: self.t_ns as f64 * 1e-9,
            intercepted: false,
            returned: false,
            playable,
            hit_m: None,
            landing_m: None,
        });
        self.ball = Some(Ball {
            world,
            t_launch_ns: self.t_ns,
            record: shots.len() - 1,
        });
        self.next_ball += 1;
        Ok(())
    }

    /// Moves the ball over the step (t0, t1] and publishes the frames captured in it.
    fn advance_ball(
        &mut self,
        t0: TimeNs,
        t1: TimeNs,
        sweep: &RacketSweep,
    ) -> Result<(), PlantError> {
        let period_ns = (1e9 / FRAME_HZ) as TimeNs;
        let wall_t1 = unix_ns();
        let mut t = t0;
        while t < t1 {
            let t_next = (t + 1_000_000).min(t1);
            let mut pos = None;
            if let Some(b) = &mut self.ball {
                let rel = t_next - b.t_launch_ns;
                // The sweep's times are the ball's (relative to its launch).
                let rs = RacketSweep {
                    t0_ns: sweep.t0_ns - b.t_launch_ns,
                    t1_ns: sweep.t1_ns - b.t_launch_ns,
                    ..*sweep
                };
                b.world
                    .advance(rel, &rs)
                    .map_err(|e| PlantError::InvalidState(format!("ball: {e}")))?;
                pos = b.world.truth().map(|s| s.p_m);
            }
            // Frames captured in (t, t_next].
            let k0 = t / period_ns + 1;
            let k1 = t_next / period_ns;
            for k in k0..=k1 {
                let cap = k * period_ns;
                let obs = match pos {
                    Some(p) => {
                        let noisy = [
                            p[0] + NOISE_SD_M * self.gauss(),
                            p[1] + NOISE_SD_M * self.gauss(),
                            p[2] + NOISE_SD_M * self.gauss(),
                        ];
                        Some(self.transform.invert(noisy))
                    }
                    None => None,
                };
                if let Some(publ) = &self.publisher {
                    publ.publish(&Frame {
                        num: self.frame,
                        time: wall_t1 - (t1 - cap),
                        proc_time: Some(0.0),
                        obs,
                    });
                    self.published.fetch_add(1, Ordering::Relaxed);
                }
                self.frame += 1;
            }
            t = t_next;
        }
        // The ball's outcome, and its end.
        if let Some(b) = &self.ball {
            let hit = b.world.racket_hit();
            let landing = b.world.landing();
            let ended = b.world.truth().is_some_and(|s| s.p_m[2] < 0.05)
                || (t1 - b.t_launch_ns) as f64 * 1e-9 > MAX_FLIGHT_S;
            let mut shots = self.shots.lock().unwrap_or_else(|p| p.into_inner());
            if let Some(r) = shots.get_mut(b.record) {
                r.intercepted = hit.is_some();
                r.hit_m = hit.map(|h| h.ball_m);
                r.landing_m = landing.map(|l| l.ball_m);
                r.returned = landing.is_some_and(|l| l.ball_m[1] > self.net_y_m);
            }
            drop(shots);
            if ended {
                self.ball = None;
            }
        }
        Ok(())
    }

    fn after_arm_step(&mut self, obs: &Observation) -> Result<(), PlantError> {
        let t0 = self.t_ns;
        let t1 = t0 + lbic_core::CONTROL_PERIOD_NS;
        let pose = self.racket.pose(&self.geometry, &obs.q_rad);
        let sweep = RacketSweep {
            t0_ns: t0,
            t1_ns: t1,
            pose0: self.last_pose.unwrap_or(pose),
            pose1: pose,
            width_m: self.racket.blade_width_m,
            height_m: self.racket.blade_height_m,
        };
        self.advance_ball(t0, t1, &sweep)?;
        self.last_pose = Some(pose);
        self.t_ns = t1;
        let at_rest =
            (0..NUM_DOFS).all(|d| (obs.q_rad[d] - self.rest_q_rad[d]).abs() < REST_TOL_RAD);
        self.at_rest_since = match (at_rest, self.at_rest_since) {
            (false, _) => None,
            (true, None) => Some(t1),
            (true, s) => s,
        };
        if self.ball.is_none()
            && self
                .at_rest_since
                .is_some_and(|s| t1 - s >= self.shot_rest_ns)
        {
            self.shoot()?;
            self.at_rest_since = None;
        }
        Ok(())
    }
}

impl Plant for LabWorld {
    fn reset(&mut self) -> Result<Observation, PlantError> {
        let obs = self.arm.reset()?;
        self.last_pose = Some(self.racket.pose(&self.geometry, &obs.q_rad));
        Ok(obs)
    }
    fn step(&mut self, u: &[f64; NUM_DOFS]) -> Result<Observation, PlantError> {
        let obs = self.arm.step(u)?;
        self.after_arm_step(&obs)?;
        Ok(obs)
    }
    fn rest_q_rad(&self) -> [f64; NUM_DOFS] {
        self.arm.rest_q_rad()
    }
    fn stats(&self) -> PlantStats {
        self.arm.stats()
    }
    fn name(&self) -> String {
        format!("emulated lab ({})", self.arm.name())
    }
}

/// Options of `lbic emulate` (pamy2, tennicam or lab).
#[derive(Debug, Clone, PartialEq)]
pub struct LabOptions {
    /// UDP address of the emulated robot, `HOST:PORT` (None: no robot).
    pub bind: Option<String>,
    /// tennicam endpoint to publish on, `tcp://HOST:PORT` (None: no vision).
    pub vision_bind: Option<String>,
    /// Master seed (arm, balls, vision noise, fault draws).
    pub seed: u64,
    /// Faults of the robot link.
    pub faults: Faults,
    /// Configuration of the emulated robot (wire map, anchors, exchange period).
    pub config: RobotConfig,
    /// Launcher setting.
    pub launcher: LauncherKind,
    /// The arm at rest this long before the launcher shoots, s.
    pub shot_rest_s: f64,
    /// Stop after this long, s (None: until the stop flag).
    pub duration_s: Option<f64>,
    /// Real-time settings of the emulated robot's thread (default: none).
    pub realtime: lbic_hw::rt::RtRequest,
    /// Which clock steps the emulated arm (default: one exchange tick after each step of
    /// the client; `lbic_hw::step_clock`).
    pub plant_clock: lbic_hw::PlantClock,
    /// The world: the simulated arm (rest posture, joint ranges, geometry, racket), the
    /// table and net, and the launcher (before `launcher`'s setting). In the report.
    pub scene: Scene,
}

/// What a finished emulator run reports.
#[derive(Debug, Clone, Serialize)]
pub struct LabReport {
    /// The robot link's counters (commands, replies, faults injected).
    pub robot: Option<EmulatorReport>,
    /// Frames published.
    pub frames: u64,
    /// Every shot with its outcome.
    pub shots: Vec<ShotRecord>,
    /// The scene the world was built in ([`LabOptions::scene`]).
    pub scene: Scene,
}

/// A running emulator (`lbic emulate`): call [`RunningLab::wait`] to serve until stopped.
pub struct RunningLab {
    emulator: Option<Emulator>,
    scene: Scene,
    shots: Arc<Mutex<Vec<ShotRecord>>>,
    published: Arc<std::sync::atomic::AtomicU64>,
    vision_thread: Option<std::thread::JoinHandle<()>>,
    /// The robot's bound UDP address.
    pub robot_addr: Option<std::net::SocketAddr>,
    /// The vision's bound endpoint.
    pub vision_endpoint: Option<String>,
}

/// Starts the emulators of `opts`: the Pamy2 robot serving [`LabWorld`] (whose vision is
/// published when `vision_bind` is set), or the vision alone (a world whose arm stays at
/// rest, stepped at 100 Hz in a thread of its own: the launcher keeps shooting).
pub fn start_lab(opts: &LabOptions, stop: Arc<AtomicBool>) -> Result<RunningLab> {
    opts.faults.validate()?;
    let publisher = match &opts.vision_bind {
        Some(ep) => Some(
            TennicamPublisher::bind(ep).map_err(|e| anyhow::anyhow!("--vision-bind {ep}: {e}"))?,
        ),
        None => None,
    };
    let vision_endpoint = publisher.as_ref().map(|p| p.endpoint().to_string());
    let world = LabWorld::new(
        opts.seed,
        &opts.scene,
        opts.launcher,
        opts.shot_rest_s,
        publisher,
    )?;
    let shots = world.shots();
    let published = Arc::clone(&world.published);
    match &opts.bind {
        Some(bind) => {
            let mut eo = EmulatorOptions::new(bind);
            eo.config = opts.config.clone();
            eo.faults = opts.faults.clone();
            eo.faults.seed = derive_seed(opts.seed, "faults");
            eo.realtime = opts.realtime;
            eo.plant_clock = opts.plant_clock;
            let emu = Emulator::spawn(Box::new(world), eo)
                .with_context(|| format!("emulated robot on {bind}"))?;
            let ctl = emu.control();
            let robot_addr = Some(emu.local_addr());
            // The stop flag ends the emulator.
            let stop2 = Arc::clone(&stop);
            std::thread::spawn(move || {
                while !stop2.load(Ordering::SeqCst) {
                    std::thread::sleep(std::time::Duration::from_millis(20));
                }
                ctl.request_stop();
            });
            Ok(RunningLab {
                emulator: Some(emu),
                scene: opts.scene,
                shots,
                published,
                vision_thread: None,
                robot_addr,
                vision_endpoint,
            })
        }
        None => {
            // Vision only: the arm held at rest (u = 0) at 100 Hz on the wall clock.
            let mut world = world;
            let t = std::thread::Builder::new()
                .name("lab-vision-world".into())
                .spawn(move || {
                    let _ = world.reset();
                    let t0 = std::time::Instant::now();
                    let mut k: u32 = 0;
                    while !stop.load(Ordering::SeqCst) {
                        k += 1;
                        lbic_hw::rt::sleep_until(
                            t0 + std::time::Duration::from_millis(10) * k,
                            std::time::Duration::from_micros(lbic_hw::rt::DEFAULT_SPIN_US),
                        );
                        if world.step(&[0.0; NUM_DOFS]).is_err() {
                            break;
                        }
                    }
                })
                .context("spawning the vision world")?;
            Ok(RunningLab {
                emulator: None,
                scene: opts.scene,
                shots,
                published,
                vision_thread: Some(t),
                robot_addr: None,
                vision_endpoint,
            })
        }
    }
}

impl RunningLab {
    /// The shots so far.
    pub fn shots(&self) -> Vec<ShotRecord> {
        self.shots.lock().map(|s| s.clone()).unwrap_or_default()
    }

    /// Waits until `stop` is set (or `duration_s` passed), then stops and reports.
    pub fn wait(mut self, stop: &AtomicBool, duration_s: Option<f64>) -> LabReport {
        let t0 = std::time::Instant::now();
        while !stop.load(Ordering::SeqCst)
            && duration_s.is_none_or(|d| t0.elapsed().as_secs_f64() < d)
        {
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        stop.store(true, Ordering::SeqCst);
        let robot = self.emulator.take().map(|e| e.stop());
        if let Some(t) = self.vision_thread.take() {
            let _ = t.join();
        }
        let frames = self.published.load(Ordering::Relaxed);
        LabReport {
            robot,
            frames,
            shots: self.shots(),
            scene: self.scene,
        }
    }
}
