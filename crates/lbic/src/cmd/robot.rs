//! The options every stage that moves the arm takes to run on the real robot
//! (`--robot udp://HOST:PORT`, `--robot-config FILE`, `--vision tcp://HOST:PORT`,
//! `--rt-priority N`), the stop flag set from SIGINT / SIGTERM, and the end of such a run
//! (DIR/robot.json, the exit status).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use anyhow::{Context, Result};
use clap::Args;
use lbic_experiments::hardware::{RobotSpec, VisionSpec};
use lbic_hw::RobotConfig;
use lbic_hw::tennicam::FrameTransform;

/// Exit status of a run stopped by SIGINT / SIGTERM (after the ramp down): 128 + SIGINT.
pub const EXIT_STOPPED: u8 = 130;
/// Exit status of a run the robot stopped (a fault: no reply, quick stop, errors, ...).
pub const EXIT_ROBOT_FAULT: u8 = 3;

/// The run was stopped on request (SIGINT / SIGTERM); `main` exits with [`EXIT_STOPPED`].
#[derive(Debug)]
pub struct Interrupted;

impl std::fmt::Display for Interrupted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "stopped on request (SIGINT/SIGTERM); the robot was ramped down to its minimum pressures"
        )
    }
}

impl std::error::Error for Interrupted {}

/// The robot stopped the run with a fault; `main` exits with [`EXIT_ROBOT_FAULT`].
#[derive(Debug)]
pub struct RobotFault(pub String);

impl std::fmt::Display for RobotFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.0)
    }
}

impl std::error::Error for RobotFault {}

/// The robot instead of the simulator.
#[derive(Debug, Clone, Args)]
pub struct RobotArgs {
    /// Run on the Pamy2 robot at this UDP address instead of the in-process simulator
    /// (the lab's robot: udp://192.168.0.110:4700; an emulator: `lbic emulate lab`).
    /// Runs on the wall clock: the start-up ramps the muscles to the anchors over 3 s,
    /// every reset ramps and moves the arm to rest (posture PID), and every end, fault
    /// or Ctrl-C ramps down to the minimum pressures over 3 s. Writes DIR/robot.json
    /// (stop reasons, link counters, step jitter). Exit status 130 when stopped by
    /// SIGINT/SIGTERM, 3 when the robot stopped the run (no reply, quick stop, ...).
    #[arg(long, value_name = "udp://HOST:PORT")]
    pub robot: Option<String>,
    /// Robot configuration (JSON): our format (limits, timing, safety, posture,
    /// realtime) or the lab's pam.json (its pressure limits; the anchors are then centred
    /// in them, docs/hardware.md). Default: Pamy2's.
    #[arg(long, value_name = "FILE", requires = "robot")]
    pub robot_config: Option<PathBuf>,
    /// Ask for SCHED_FIFO at this priority (1-99) for the control thread (and one above
    /// for the robot's exchange thread), lock the memory and pin the threads; refusals
    /// (no privilege) are reported and the run goes on.
    #[arg(long, value_name = "N", requires = "robot")]
    pub rt_priority: Option<i32>,
}

/// Installs the SIGINT / SIGTERM handlers that set the returned flag (the robot driver
/// watches it and ramps down).
pub fn stop_flag() -> Result<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&flag))
            .with_context(|| format!("installing the handler of signal {sig}"))?;
    }
    Ok(flag)
}

impl RobotArgs {
    /// The robot of these options, with the vision at `vision` (None without `--robot`).
    pub fn spec(&self, vision: Option<&str>) -> Result<Option<RobotSpec>> {
        let Some(url) = &self.robot else {
            if vision.is_some() {
                anyhow::bail!("--vision needs --robot (the simulator has its own vision)");
            }
            return Ok(None);
        };
        let mut config = match &self.robot_config {
            Some(p) => RobotConfig::load(p)?,
            None => RobotConfig::pamy2(),
        };
        config.address = lbic_hw::parse_robot_url(url)?;
        if let Some(p) = self.rt_priority {
            let req = lbic_hw::rt::RtRequest {
                fifo_priority: Some(p),
                lock_memory: true,
                pin_cpu: Some(0),
            };
            let st = lbic_hw::rt::apply(&req);
            eprintln!("control thread {}", st.summary());
            config.realtime = lbic_hw::rt::RtRequest {
                fifo_priority: Some((p + 1).min(99)),
                lock_memory: false,
                pin_cpu: Some(1),
            };
        }
        let mut spec = RobotSpec::new(config, stop_flag()?);
        spec.vision = vision.map(|v| VisionSpec {
            endpoint: v.to_string(),
            transform: FrameTransform::default(),
        });
        let notice: lbic_experiments::hardware::StopNotice = Arc::new(|m: &str| eprintln!("{m}"));
        spec.notice = Some(notice);
        Ok(Some(spec))
    }
}

/// Ends a stage run on the robot: writes DIR/robot.json with the outcome and turns a
/// stop on request or a robot fault into the errors that set the exit status.
pub fn finish<T>(spec: Option<&RobotSpec>, out: &Path, result: Result<T>) -> Result<T> {
    let Some(spec) = spec else {
        return result;
    };
    let outcome = match &result {
        Ok(_) => "completed".to_string(),
        Err(_) if spec.stop_requested() => "stopped on request".to_string(),
        Err(e) => format!("error: {e:#}"),
    };
    let written = spec.write_report(out, &outcome);
    let reasons: Vec<String> = spec
        .reports()
        .iter()
        .filter(|r| r.stop.is_fault())
        .map(|r| r.stop.to_string())
        .collect();
    match result {
        Ok(v) => {
            written?;
            eprintln!(
                "robot: {} run(s), log in {}/robot.json",
                spec.reports().len(),
                out.display()
            );
            Ok(v)
        }
        Err(e) if spec.stop_requested() => {
            let _ = written;
            eprintln!("error: {e:#}");
            Err(Interrupted.into())
        }
        Err(e) if !reasons.is_empty() => {
            let _ = written;
            Err(RobotFault(format!(
                "{e:#} (robot stop: {}; log in {}/robot.json)",
                reasons.join("; "),
                out.display()
            ))
            .into())
        }
        Err(e) => Err(e),
    }
}
