//! `lbic emulate`: the robot and its vision, emulated on this machine with the real wire
//! protocols (Pamy2 UDP telegrams, tennicam ZeroMQ frames), for trying the `--robot` and
//! `--vision` options end to end (the library's `lbic_experiments::hardware::lab`).

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, Subcommand};
use lbic_experiments::hardware::lab::{LabOptions, LabReport, start_lab};
use lbic_experiments::intercept::LauncherKind;
use lbic_hw::rt::{RtRequest, RtStatus};
use lbic_hw::{Faults, PlantClock, RobotConfig};

/// Emulate the Pamy2 robot, the tennicam vision, or both from one simulated world.
///
/// The emulated robot serves the PAM arm simulator (seeded as the in-process plant of
/// the same --seed) with the robot's exact 92/460-byte UDP telegrams, one reply per 2 ms;
/// the emulated vision publishes tennicam JSON frames (180 Hz) on a ZeroMQ PUB socket.
/// `lab` runs both from one world: the launcher shoots the intercept stage's balls (same
/// --seed as `lbic intercept`) whenever the arm has rested for --shot-rest-s, the racket
/// of the emulated arm hits them, and the vision sees the result. Runs until Ctrl-C
/// (or --duration-s) and prints what it served; --log FILE writes it as JSON.
#[derive(Debug, Args)]
pub struct EmulateArgs {
    #[command(subcommand)]
    what: What,
}

#[derive(Debug, Subcommand)]
enum What {
    /// The Pamy2 robot alone (UDP): `lbic sysid --robot udp://ADDR` etc.
    Pamy2(Pamy2Args),
    /// The tennicam vision alone (ZeroMQ PUB): balls of the launcher over an arm at rest.
    Tennicam(TennicamArgs),
    /// Both from one simulated world: `lbic intercept --robot udp://ADDR --vision tcp://VADDR`.
    Lab(LabArgs),
}

/// Options every emulator takes.
#[derive(Debug, Args)]
#[command(allow_negative_numbers = true)]
struct Common {
    /// Master seed: arm noise (as the in-process plant of this seed), balls, vision
    /// noise, fault draws.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Launcher setting (the intercept stage's).
    #[arg(long, value_enum, default_value = "fixed")]
    launcher: LauncherKind,
    /// The arm must rest this long before the launcher shoots, s.
    #[arg(long, default_value_t = 2.5)]
    shot_rest_s: f64,
    /// Stop after this long, s (default: run until Ctrl-C).
    #[arg(long)]
    duration_s: Option<f64>,
    /// Write the emulator's report (link counters, faults injected, every shot and its
    /// outcome, the scene) to this JSON file at the end.
    #[arg(long)]
    log: Option<PathBuf>,
    /// The scene as TOML (sections arm, table, flight, launcher; missing ones take the
    /// defaults): the emulated arm's rest posture, joint ranges, geometry and racket, the
    /// table and net, the launcher (--launcher's setting applied to it), as in `lbic
    /// intercept --scene`. See docs/scene.md. In the --log report.
    #[arg(long, value_name = "FILE")]
    scene: Option<PathBuf>,
}

/// Faults of the robot link.
#[derive(Debug, Args)]
struct FaultArgs {
    /// Robot configuration of the emulated robot (wire map, anchors, exchange period).
    #[arg(long, value_name = "FILE")]
    robot_config: Option<PathBuf>,
    /// Probability that a reply is lost, 0..1.
    #[arg(long, default_value_t = 0.0)]
    loss: f64,
    /// Delay of every reply, ms.
    #[arg(long, default_value_t = 0.0)]
    delay_ms: f64,
    /// Probability that a reply is sent twice, 0..1.
    #[arg(long, default_value_t = 0.0)]
    duplicate: f64,
    /// The robot stops replying this long after the first command, s.
    #[arg(long)]
    silent_after_s: Option<f64>,
    /// The quick-stop button is pushed this long after the first command, s.
    #[arg(long)]
    quick_stop_after_s: Option<f64>,
    /// The supply pressure drops to --low-supply-bar this long after the first command, s.
    #[arg(long)]
    low_supply_after_s: Option<f64>,
    /// Supply pressure after the drop, bar.
    #[arg(long, default_value_t = 3.0)]
    low_supply_bar: f64,
    /// Ask for SCHED_FIFO at this priority (1-99) for the emulated robot's thread and lock
    /// the memory, so that other work on this machine cannot delay its replies past the
    /// driver's deadline (a real robot is a machine of its own); what the system grants
    /// is printed at the end and written to --log. Not pinned: on this project's virtual
    /// machine an in-process emulator pinned to another CPU than the driver stalled
    /// (docs/hardware.md, "The 60 s jitter table").
    #[arg(long, value_name = "N")]
    rt_priority: Option<i32>,
    /// When the emulated arm (a plant of 10 ms steps) takes the latest command:
    /// `follow-client` one exchange tick (2 ms) after each step of the client, so that a
    /// command acts within the period as on the continuous arm; `free` on a fixed 10 ms grid
    /// of its own, whose phase against the client's drifts with every late step (a command
    /// then acts one period late, or never, near the boundary: the emulator before session
    /// 10; docs/hardware.md "The plant clock").
    #[arg(long, value_enum, default_value = "follow-client")]
    plant_clock: PlantClockArg,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum PlantClockArg {
    FollowClient,
    Free,
}

impl From<PlantClockArg> for PlantClock {
    fn from(a: PlantClockArg) -> Self {
        match a {
            PlantClockArg::FollowClient => PlantClock::FollowClient,
            PlantClockArg::Free => PlantClock::Free,
        }
    }
}

#[derive(Debug, Args)]
struct Pamy2Args {
    /// UDP address to serve on, HOST:PORT (the robot's own is 192.168.0.110:4700).
    #[arg(long, default_value = "127.0.0.1:4700")]
    bind: String,
    #[command(flatten)]
    faults: FaultArgs,
    #[command(flatten)]
    common: Common,
}

#[derive(Debug, Args)]
struct TennicamArgs {
    /// ZeroMQ endpoint to publish on, tcp://HOST:PORT (the lab's vision: tcp://rodau:7660).
    #[arg(long, default_value = "tcp://127.0.0.1:7660")]
    bind: String,
    #[command(flatten)]
    common: Common,
}

#[derive(Debug, Args)]
struct LabArgs {
    /// UDP address of the emulated robot, HOST:PORT.
    #[arg(long, default_value = "127.0.0.1:4700")]
    bind: String,
    /// ZeroMQ endpoint of the emulated vision, tcp://HOST:PORT.
    #[arg(long, default_value = "tcp://127.0.0.1:7660")]
    vision_bind: String,
    #[command(flatten)]
    faults: FaultArgs,
    #[command(flatten)]
    common: Common,
}

impl FaultArgs {
    fn faults(&self) -> Faults {
        Faults {
            loss: self.loss,
            delay_ms: self.delay_ms,
            duplicate: self.duplicate,
            silent_after_s: self.silent_after_s,
            quick_stop_after_s: self.quick_stop_after_s,
            low_supply_after_s: self.low_supply_after_s,
            low_supply_bar: self.low_supply_bar,
            ..Faults::default()
        }
    }
    fn realtime(&self) -> RtRequest {
        RtRequest {
            fifo_priority: self.rt_priority,
            lock_memory: self.rt_priority.is_some(),
            pin_cpu: None,
        }
    }
    fn config(&self) -> Result<RobotConfig> {
        Ok(match &self.robot_config {
            Some(p) => RobotConfig::load(p)?,
            None => RobotConfig::pamy2(),
        })
    }
}

fn options(
    bind: Option<String>,
    vision_bind: Option<String>,
    faults: Option<&FaultArgs>,
    c: &Common,
) -> Result<LabOptions> {
    Ok(LabOptions {
        bind,
        vision_bind,
        seed: c.seed,
        faults: faults.map(|f| f.faults()).unwrap_or_default(),
        config: match faults {
            Some(f) => f.config()?,
            None => RobotConfig::pamy2(),
        },
        launcher: c.launcher,
        shot_rest_s: c.shot_rest_s,
        duration_s: c.duration_s,
        realtime: faults.map(|f| f.realtime()).unwrap_or_default(),
        plant_clock: faults.map(|f| f.plant_clock.into()).unwrap_or_default(),
        scene: super::scene_arg(c.scene.as_deref())?,
    })
}

/// Runs `lbic emulate`.
pub fn run(args: &EmulateArgs) -> Result<()> {
    let (opts, log) = match &args.what {
        What::Pamy2(a) => (
            options(Some(a.bind.clone()), None, Some(&a.faults), &a.common)?,
            &a.common.log,
        ),
        What::Tennicam(a) => (
            options(None, Some(a.bind.clone()), None, &a.common)?,
            &a.common.log,
        ),
        What::Lab(a) => (
            options(
                Some(a.bind.clone()),
                Some(a.vision_bind.clone()),
                Some(&a.faults),
                &a.common,
            )?,
            &a.common.log,
        ),
    };
    let stop = super::robot::stop_flag()?;
    let lab = start_lab(&opts, stop.clone())?;
    if let Some(a) = lab.robot_addr {
        eprintln!("emulated Pamy2 robot on udp://{a}");
    }
    if let Some(v) = &lab.vision_endpoint {
        eprintln!("emulated tennicam vision on {v}");
    }
    eprintln!("seed {}; Ctrl-C to stop", opts.seed);
    let report = lab.wait(&stop, opts.duration_s);
    print_report(&report);
    if let Some(p) = log {
        lbic_experiments::files::write_json(p, &report)?;
        eprintln!("wrote {}", p.display());
    }
    Ok(())
}

fn print_report(r: &LabReport) {
    if let Some(e) = &r.robot {
        eprintln!(
            "robot: {} commands, {} replies made ({} dropped, {} duplicated, {} silenced), {} plant steps, {} malformed commands",
            e.commands,
            e.replies_made,
            e.dropped,
            e.duplicated,
            e.silenced,
            e.plant_steps,
            e.malformed_commands
        );
        if e.realtime != RtStatus::default() {
            eprintln!("robot thread {}", e.realtime.summary());
        }
        let c = &e.step_clock;
        eprintln!(
            "plant clock {:?}: {} steps of the client seen, {} superseded before the arm used them; {} arm steps following the client, {} on the 10 ms spacing",
            e.plant_clock,
            c.client_steps,
            c.client_steps_superseded,
            c.plant_steps_following,
            c.plant_steps_spaced
        );
    }
    let hits = r.shots.iter().filter(|s| s.intercepted).count();
    let returned = r.shots.iter().filter(|s| s.returned).count();
    eprintln!(
        "vision: {} frames; launcher: {} shots, {hits} intercepted, {returned} returned",
        r.frames,
        r.shots.len()
    );
}
