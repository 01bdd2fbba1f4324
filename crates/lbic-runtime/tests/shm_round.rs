//! The loop over a shared-memory bus: a whole round on a mapped region gives the same log
//! as on the heap bus, another mapping of the file sees the loop's last values, and an
//! external "vision process" (a thread with its own mapping) feeds the real-time loop.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use lbic_core::time::s_to_ns;
use lbic_core::{Feedforward, TimeNs};
use lbic_runtime::LoopScene;
use lbic_runtime::messages::{Measurement, VisionWindow};
use lbic_runtime::shm::{ShmError, ShmLayout, ShmName, ShmRegion, names};
use lbic_runtime::world::{BallTruth, Landing, RacketHit, RacketSweep};
use lbic_runtime::{
    BallSensor, BallWorld, Bus, LoopComponents, RealtimeConfig, RoundConfig, run_round,
    run_round_on, run_round_realtime_on,
};
use lbic_sim::ballworld::ContactBallWorld;

/// Region paths in /dev/shm unique to this test process and test, removed on drop.
struct TempDir(String, RefCell<Vec<PathBuf>>);

impl TempDir {
    fn new(test: &str) -> Self {
        Self(
            format!("lbic-test-round-{}-{test}", std::process::id()),
            RefCell::new(Vec::new()),
        )
    }
    fn file(&self, name: &str) -> PathBuf {
        let p = ShmName::new(&format!("{}-{name}", self.0)).unwrap().path();
        let _ = std::fs::remove_file(&p);
        self.1.borrow_mut().push(p.clone());
        p
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        for p in self.1.borrow().iter() {
            let _ = std::fs::remove_file(p);
        }
    }
}

fn ff() -> Box<dyn Feedforward + Send> {
    common::inverse_ff()
}

fn open_loop_region(path: &Path) -> ShmRegion {
    ShmRegion::open(path, &ShmLayout::loop_layout()).unwrap()
}

#[test]
fn a_round_on_a_shared_region_matches_the_heap_round_and_stays_readable() {
    let (seed, index) = (3, 0);
    let parts = LoopComponents::new(RoundConfig::default(), LoopScene::default()).unwrap();
    let heap = run_round(
        &parts,
        &mut common::arm(seed),
        &mut common::ball_world(seed, index),
        ff(),
        None,
    )
    .unwrap();

    let dir = TempDir::new("matches_heap");
    let path = dir.file("loop");
    let bus = Bus::create_shm(&path).unwrap();
    assert_eq!(bus.shm_region().unwrap().path(), path);
    assert!(Bus::new().shm_region().is_none());
    let shm = run_round_on(
        &bus,
        &parts,
        &mut common::arm(seed),
        &mut common::ball_world(seed, index),
        ff(),
        None,
    )
    .unwrap();
    assert!(
        shm.outcome.planned,
        "the round did something: {:?}",
        shm.outcome
    );
    assert_eq!(
        shm.to_json().unwrap(),
        heap.to_json().unwrap(),
        "bit-identical log"
    );
    assert_eq!(shm, heap);

    // Another mapping of the same file, as an outside process would open it.
    let other = open_loop_region(&path);
    let slots = other.bus().unwrap().loop_slots().unwrap();
    let last_cmd = heap.commands.last().unwrap();
    let cmd = slots.command.read().unwrap();
    assert_eq!(cmd.value, *last_cmd);
    assert_eq!(
        cmd.sequence,
        heap.commands.len() as u64,
        "one write per command"
    );
    assert_eq!(cmd.valid_for_t_ns, last_cmd.t_ns);
    let obs = slots.observation.read().unwrap();
    let last_phys = heap.physics.last().unwrap();
    assert_eq!(
        (obs.value.t_ns, obs.value.q_rad),
        (last_phys.t_ns, last_phys.q_rad)
    );
    assert_eq!(obs.sequence, heap.physics.len() as u64);
    let vision = slots.vision.read().unwrap();
    assert_eq!(vision.value.count, heap.vision.len() as u64);
    assert_eq!(
        vision.value.get(vision.value.count - 1).unwrap(),
        heap.vision.last().unwrap().m
    );
    assert_eq!(slots.prediction.sequence(), heap.predictions.len() as u64);
    assert_eq!(
        slots.prediction.read().unwrap().value,
        heap.predictions.last().unwrap().msg
    );
    let plans_written = heap.plans.iter().filter(|p| p.from_index.is_some()).count();
    assert_eq!(slots.reference.sequence(), plans_written as u64);
    assert_eq!(
        slots.feedforward.sequence(),
        heap.feedforward
            .iter()
            .filter(|f| f.error.is_none())
            .count() as u64
    );

    // The bus's own slots read the same words (clones share the storage).
    let clone = bus.clone();
    assert_eq!(clone.command.read().unwrap(), cmd);
    drop(bus);
    assert_eq!(
        clone.command.sequence(),
        cmd.sequence,
        "the clone keeps the mapping"
    );
}

#[test]
fn a_bus_needs_the_loop_layout() {
    let dir = TempDir::new("layout");
    let path = dir.file("vision-only");
    let region =
        ShmRegion::create(&path, &ShmLayout::new().with::<VisionWindow>(names::VISION)).unwrap();
    // Kept for the open below (the failed bus drops the region); the guard removes it.
    region.set_keep(true);
    let e = Bus::from_shm(std::sync::Arc::new(region)).err().unwrap();
    assert!(
        matches!(e, ShmError::UnknownSlot { ref name, .. } if name == names::PREDICTION),
        "{e}"
    );
    let e = Bus::open_shm(&path).err().unwrap();
    assert!(matches!(e, ShmError::LayoutMismatch { .. }), "{e}");
    let e = Bus::open_shm(dir.file("absent")).err().unwrap();
    assert!(matches!(e, ShmError::Missing { .. }), "{e}");
}

/// The simulated ball without its vision: the measurements come from elsewhere (the
/// external vision process), so the runner's vision task never writes the vision slot.
struct SilentWorld(ContactBallWorld);

impl BallSensor for SilentWorld {
    fn poll(&mut self, _t_ns: TimeNs, _out: &mut Vec<Measurement>) {}
}

impl BallWorld for SilentWorld {
    fn advance(&mut self, t_ns: TimeNs, sweep: &RacketSweep) -> Result<(), String> {
        self.0.advance(t_ns, sweep)
    }
    fn truth(&self) -> Option<BallTruth> {
        self.0.truth()
    }
    fn racket_hit(&self) -> Option<RacketHit> {
        self.0.racket_hit()
    }
    fn landing(&self) -> Option<Landing> {
        self.0.landing()
    }
}

#[test]
fn an_external_vision_process_feeds_the_realtime_loop_through_its_own_mapping() {
    let (seed, index) = (5, 0);
    let until_ns = s_to_ns(1.2);
    let dir = TempDir::new("external_vision");
    let path = dir.file("loop");
    let bus = Bus::create_shm(&path).unwrap();
    let parts = LoopComponents::new(RoundConfig::default(), LoopScene::default()).unwrap();
    let meas: Vec<_> = common::measurements(seed, index)
        .into_iter()
        .filter(|m| m.available_ns <= until_ns)
        .collect();
    assert!(meas.len() > 50, "{} measurements", meas.len());
    let stop = AtomicBool::new(false);

    let (run, published, seen_cmds) = std::thread::scope(|sc| {
        // The vision process: its own mapping, publishing each sample when it becomes
        // available on its clock (which starts a little after the loop's).
        let vision = sc.spawn(|| {
            let region = open_loop_region(&path);
            let slot = region.bus().unwrap().loop_slots().unwrap().vision;
            let t0 = Instant::now() + Duration::from_millis(20);
            let mut window = VisionWindow::default();
            let mut written = 0u64;
            for m in &meas {
                let due = t0 + Duration::from_nanos(m.available_ns as u64);
                while Instant::now() < due && !stop.load(Ordering::Acquire) {
                    std::thread::sleep(due.saturating_duration_since(Instant::now()));
                }
                if stop.load(Ordering::Acquire) {
                    break;
                }
                window.push(m.m);
                written = slot.write(&window, m.available_ns);
            }
            written
        });
        // A robot process: its own mapping, reading the commands while the loop runs.
        let robot = sc.spawn(|| {
            let region = open_loop_region(&path);
            let slot = region.bus().unwrap().loop_slots().unwrap().command;
            let mut seen = Vec::new();
            while !stop.load(Ordering::Acquire) {
                if let Ok(l) = slot.read()
                    && seen.last().is_none_or(|&(s, _)| s < l.sequence)
                {
                    assert_eq!(l.value.t_ns, l.valid_for_t_ns, "a consistent command");
                    seen.push((l.sequence, l.value));
                }
                std::thread::sleep(Duration::from_millis(2));
            }
            seen
        });
        let mut plant = common::arm(seed);
        let mut world = SilentWorld(common::ball_world(seed, index));
        let run = run_round_realtime_on(
            &bus,
            &parts,
            &RealtimeConfig::default(),
            &mut plant,
            &mut world,
            ff(),
            Some(until_ns),
        );
        stop.store(true, Ordering::Release);
        (run, vision.join().unwrap(), robot.join().unwrap())
    });
    let log = run.unwrap().log;

    eprintln!(
        "published {published}, commands {}, seen by the robot process {}",
        log.commands.len(),
        seen_cmds.len()
    );
    // The loop's own vision task never wrote: every value of the slot is the process's.
    assert!(log.vision.is_empty());
    assert!(published > 0 && published <= meas.len() as u64);
    assert_eq!(bus.vision.sequence(), published);
    let window = bus.vision.read().unwrap().value;
    assert_eq!(window.count, published);
    assert_eq!(
        window.get(published - 1),
        Some(meas[published as usize - 1].m)
    );
    // The predictor fused the external measurements.
    let fused: u64 = log
        .predictions
        .iter()
        .map(|p| u64::from(p.new_measurements))
        .sum();
    assert!(
        fused > 0 && fused <= published,
        "fused {fused} of {published}"
    );
    eprintln!("fused {fused}, outcome {:?}", log.outcome);
    assert!(log.predictions.last().unwrap().msg.accepted > 0);
    // What the robot process read were the loop's commands, in order.
    assert_eq!(bus.command.sequence(), log.commands.len() as u64);
    for (seq, cmd) in &seen_cmds {
        assert_eq!(*cmd, log.commands[*seq as usize - 1]);
    }
}
