//! The emulated lab's report on loopback: a driver steps the lab's arm, and the report
//! counts the vision frames the world published while the emulator held it.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use lbic_core::{NUM_DOFS, Plant};
use lbic_experiments::hardware::lab::{LabOptions, start_lab};
use lbic_experiments::intercept::LauncherKind;
use lbic_hw::rt::RtRequest;
use lbic_hw::{Faults, Pamy2Driver, RobotConfig};

#[test]
fn the_lab_report_counts_the_frames_published_while_the_robot_ran() {
    let stop = Arc::new(AtomicBool::new(false));
    let lab = start_lab(
        &LabOptions {
            bind: Some("127.0.0.1:0".into()),
            vision_bind: Some("tcp://127.0.0.1:0".into()),
            seed: 0,
            faults: Faults::default(),
            config: RobotConfig::pamy2(),
            launcher: LauncherKind::Fixed,
            shot_rest_s: 2.5,
            duration_s: None,
            // Carried to the robot's thread: granted, or refused with a note.
            realtime: RtRequest {
                fifo_priority: Some(1),
                lock_memory: false,
                pin_cpu: None,
            },
            plant_clock: Default::default(),
            scene: Default::default(),
        },
        Arc::clone(&stop),
    )
    .unwrap();
    let mut c = RobotConfig::pamy2();
    c.address = lab.robot_addr.unwrap().to_string();
    c.timing.startup_ramp_s = 0.1;
    c.timing.settle_s = 0.1;
    c.timing.stop_ramp_s = 0.1;
    c.timing.reply_deadline_ms = 300.0;
    c.posture.enabled = false;
    let mut d = Pamy2Driver::connect(c, Arc::new(AtomicBool::new(false))).unwrap();
    d.reset().unwrap();
    for _ in 0..30 {
        d.step(&[0.0; NUM_DOFS]).unwrap();
    }
    let _ = d.finish();
    stop.store(true, Ordering::SeqCst);
    let rep = lab.wait(&stop, Some(0.0));
    let robot = rep.robot.as_ref().unwrap();
    let plant_steps = robot.plant_steps;
    assert!(plant_steps > 0);
    let rt = &robot.realtime;
    assert!(
        rt.fifo_priority == Some(1) || rt.notes.iter().any(|n| n.contains("SCHED_FIFO")),
        "the real-time request did not reach the robot's thread: {rt:?}"
    );
    // 180 Hz frames against 100 Hz plant steps, each step publishing the frames of its
    // 10 ms (one or two).
    assert!(
        rep.frames >= plant_steps && rep.frames <= 2 * plant_steps + 2,
        "{} frames over {plant_steps} plant steps",
        rep.frames
    );
}
