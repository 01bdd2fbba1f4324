//! Shared-memory slots: two independent mappings of the same file (a faithful stand-in
//! for two processes), header checks, and one real cross-process round trip.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use lbic_runtime::impl_words;
use lbic_runtime::messages::{
    CommandMsg, FeedforwardMsg, Measurement, ObservationMsg, PredictionMsg, ReferenceMsg,
    VisionWindow,
};
use lbic_runtime::shm::{FORMAT_VERSION, MAGIC, ShmError, ShmLayout, ShmMessage, ShmRegion, names};
use lbic_runtime::slot::ReadError;

/// A file path unique to this test process and test, removed on drop.
struct TempRegion(PathBuf);

impl TempRegion {
    fn new(test: &str) -> Self {
        let p = std::env::temp_dir().join(format!("lbic-shm-{}-{test}", std::process::id()));
        let _ = std::fs::remove_file(&p);
        Self(p)
    }
    fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempRegion {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

fn measurement(i: i64) -> Measurement {
    Measurement {
        t_capture_ns: 1_000_000 * i,
        p_m: [0.1 * i as f64, 3.0 - 0.05 * i as f64, 1.0 + 1e-3 * i as f64],
    }
}

fn window(n: i64) -> VisionWindow {
    let mut w = VisionWindow::default();
    for i in 0..n {
        w.push(measurement(i));
    }
    w
}

/// All words derived from `a`: any torn copy breaks one of the relations.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Checked {
    a: u64,
    b: u64,
    c: [u64; 64],
    d: i64,
}
impl_words!(Checked {
    a: u64,
    b: u64,
    c: [u64; 64],
    d: i64
});
impl ShmMessage for Checked {
    const TYPE_ID: u32 = 0x1001;
    const TYPE_NAME: &'static str = "Checked";
}

impl Checked {
    fn new(a: u64) -> Self {
        Self {
            a,
            b: a.wrapping_mul(2),
            c: std::array::from_fn(|i| a.wrapping_mul(31).wrapping_add(i as u64)),
            d: -(a as i64),
        }
    }
    fn consistent(&self) -> bool {
        *self == Self::new(self.a)
    }
}

/// A `CommandMsg` as an older build might have had it: same name and type id, fewer words.
struct OldCommand {
    t_ns: i64,
}
impl_words!(OldCommand { t_ns: i64 });
impl ShmMessage for OldCommand {
    const TYPE_ID: u32 = CommandMsg::TYPE_ID;
    const TYPE_NAME: &'static str = "CommandMsg";
}

#[test]
fn round_trip_between_two_mappings() {
    let tmp = TempRegion::new("round_trip");
    let layout = ShmLayout::loop_layout();
    let producer = ShmRegion::create(tmp.path(), &layout).unwrap();
    let pbus = producer.bus().unwrap();
    let vision_w = pbus.slot::<VisionWindow>(names::VISION).unwrap();
    let w = window(40);
    assert_eq!(vision_w.write(&window(3), 5), 1);
    assert_eq!(vision_w.write(&w, 39_000_000), 2);

    let consumer = ShmRegion::open(tmp.path(), &layout).unwrap();
    let slots = consumer.bus().unwrap().loop_slots().unwrap();
    let l = slots.vision.read().unwrap();
    assert_eq!(l.value, w);
    assert_eq!((l.valid_for_t_ns, l.sequence), (39_000_000, 2));
    assert_eq!(l.value.get(39), Some(measurement(39)));
    assert_eq!(slots.command.read().unwrap_err(), ReadError::Empty);

    // The other direction: the consumer publishes a command, the producer reads it.
    let cmd = CommandMsg {
        t_ns: 7,
        obs_t_ns: 6,
        u: [1.5, -2.0, 0.25, 0.0],
        u_ff: [1.0, -1.0, 0.0, 0.0],
        r_rad: [0.0, 0.51, 0.51, -0.0],
    };
    assert_eq!(slots.command.write(&cmd, 7), 1);
    let back = pbus
        .slot::<CommandMsg>(names::COMMAND)
        .unwrap()
        .read()
        .unwrap();
    assert_eq!((back.value, back.sequence), (cmd, 1));
    assert!(back.value.r_rad[3].is_sign_negative(), "bits preserved");
}

#[test]
fn concurrent_writer_and_readers_on_separate_mappings_see_no_torn_values() {
    let tmp = TempRegion::new("concurrent");
    let layout = ShmLayout::new().with::<Checked>("checked");
    let writer_region = ShmRegion::create(tmp.path(), &layout).unwrap();
    let reader_region = ShmRegion::open(tmp.path(), &layout).unwrap();
    let w = writer_region
        .bus()
        .unwrap()
        .slot::<Checked>("checked")
        .unwrap();
    let rbus = reader_region.bus().unwrap();
    let readers_done = AtomicUsize::new(0);
    let reads_each = 20_000u64;
    let written = std::thread::scope(|sc| {
        let done = &readers_done;
        let writer = sc.spawn(move || {
            let mut i = 0u64;
            while done.load(Ordering::Relaxed) < 2 && i < 50_000_000 {
                i += 1;
                assert_eq!(w.write(&Checked::new(i), i as i64), i);
            }
            i
        });
        let readers: Vec<_> = (0..2)
            .map(|_| {
                let r = rbus.slot::<Checked>("checked").unwrap();
                sc.spawn(move || {
                    let (mut good, mut last_seq) = (0u64, 0u64);
                    while good < reads_each {
                        match r.read() {
                            Ok(l) => {
                                assert!(l.value.consistent(), "torn value {}", l.value.a);
                                assert_eq!(l.valid_for_t_ns, l.value.a as i64, "torn header");
                                assert_eq!(l.sequence, l.value.a, "sequence of another value");
                                assert!(l.sequence >= last_seq, "sequence went back");
                                last_seq = l.sequence;
                                good += 1;
                            }
                            Err(ReadError::Empty | ReadError::Contended) => {}
                            Err(e) => panic!("{e}"),
                        }
                    }
                    done.fetch_add(1, Ordering::Relaxed);
                })
            })
            .collect();
        for r in readers {
            r.join().unwrap();
        }
        writer.join().unwrap()
    });
    let r = rbus.slot::<Checked>("checked").unwrap();
    assert_eq!(r.sequence(), written);
    assert_eq!(r.read().unwrap().value, Checked::new(written));
}

#[test]
fn attaching_keeps_the_values_written_before() {
    let tmp = TempRegion::new("attach_keeps");
    let layout = ShmLayout::loop_layout();
    let producer = ShmRegion::create(tmp.path(), &layout).unwrap();
    let obs = ObservationMsg {
        t_ns: 123,
        q_rad: [0.0, 0.514884, 0.513349, 0.0],
    };
    let pv = producer
        .bus()
        .unwrap()
        .slot::<ObservationMsg>(names::OBSERVATION)
        .unwrap();
    for k in 1..=5 {
        assert_eq!(pv.write(&obs, 100 + k), k as u64);
    }
    for _ in 0..3 {
        let consumer = ShmRegion::open(tmp.path(), &layout).unwrap();
        let l = consumer
            .bus()
            .unwrap()
            .loop_slots()
            .unwrap()
            .observation
            .read();
        let l = l.unwrap();
        assert_eq!((l.value, l.valid_for_t_ns, l.sequence), (obs, 105, 5));
    }
    assert_eq!(pv.sequence(), 5, "opening never re-initialises");
}

#[test]
fn recreating_replaces_the_file_without_disturbing_attached_readers() {
    let tmp = TempRegion::new("recreate");
    let layout = ShmLayout::new().with::<Checked>("checked");
    let first = ShmRegion::create(tmp.path(), &layout).unwrap();
    first
        .bus()
        .unwrap()
        .slot::<Checked>("checked")
        .unwrap()
        .write(&Checked::new(9), 9);
    let old_reader = ShmRegion::open(tmp.path(), &layout).unwrap();
    let _second = ShmRegion::create(tmp.path(), &layout).unwrap();
    let old = old_reader
        .bus()
        .unwrap()
        .slot::<Checked>("checked")
        .unwrap();
    assert_eq!(
        old.read().unwrap().value,
        Checked::new(9),
        "old region intact"
    );
    let new_reader = ShmRegion::open(tmp.path(), &layout).unwrap();
    let new = new_reader
        .bus()
        .unwrap()
        .slot::<Checked>("checked")
        .unwrap();
    assert_eq!(
        new.read().unwrap_err(),
        ReadError::Empty,
        "new region empty"
    );
}

#[test]
fn header_errors_are_distinct_and_named() {
    use std::os::unix::fs::FileExt;
    let tmp = TempRegion::new("header_errors");
    let path = tmp.path();
    let layout = ShmLayout::loop_layout();
    let shown = path.display().to_string();

    let e = ShmRegion::open(path, &layout).unwrap_err();
    assert!(matches!(e, ShmError::Missing { .. }), "{e}");
    assert!(e.to_string().contains(&shown), "{e}");

    std::fs::write(path, [0u8; 10]).unwrap();
    let e = ShmRegion::open(path, &layout).unwrap_err();
    assert!(
        matches!(
            e,
            ShmError::TooShort {
                len_bytes: 10,
                need_bytes: 64,
                ..
            }
        ),
        "{e}"
    );

    std::fs::write(path, vec![0xabu8; 4096]).unwrap();
    let e = ShmRegion::open(path, &layout).unwrap_err();
    assert!(
        matches!(
            e,
            ShmError::BadMagic {
                found: 0xabab_abab_abab_abab,
                expected: MAGIC,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("magic 0xabababababababab"), "{e}");

    drop(ShmRegion::create(path, &layout).unwrap());
    let f = std::fs::OpenOptions::new().write(true).open(path).unwrap();
    f.write_at(&99u64.to_le_bytes(), 8).unwrap();
    let e = ShmRegion::open(path, &layout).unwrap_err();
    assert!(
        matches!(
            e,
            ShmError::Version {
                found: 99,
                expected: FORMAT_VERSION,
                ..
            }
        ),
        "{e}"
    );

    drop(ShmRegion::create(path, &layout).unwrap());
    let f = std::fs::OpenOptions::new().write(true).open(path).unwrap();
    f.set_len(layout.total_bytes() - 8).unwrap();
    let e = ShmRegion::open(path, &layout).unwrap_err();
    assert!(
        matches!(
            e,
            ShmError::TooShort {
                what: "the declared layout",
                ..
            }
        ),
        "{e}"
    );

    // Consumers built with another layout.
    drop(ShmRegion::create(path, &layout).unwrap());
    let fewer = ShmLayout::new().with::<VisionWindow>(names::VISION);
    let e = ShmRegion::open(path, &fewer).unwrap_err();
    assert!(matches!(e, ShmError::LayoutMismatch { .. }), "{e}");
    assert!(
        e.to_string()
            .contains("file has 6 slots, the consumer declares 1"),
        "{e}"
    );

    let old_build_slots = ShmLayout::new()
        .with::<VisionWindow>(names::VISION)
        .with::<PredictionMsg>(names::PREDICTION)
        .with::<ReferenceMsg>(names::REFERENCE)
        .with::<FeedforwardMsg>(names::FEEDFORWARD)
        .with::<ObservationMsg>(names::OBSERVATION)
        .with::<OldCommand>(names::COMMAND);
    let e = ShmRegion::open(path, &old_build_slots).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, ShmError::LayoutMismatch { .. }), "{msg}");
    assert!(
        msg.contains(&format!(
            "slot 5: the file has 'command' (type id 7, {} words",
            <CommandMsg as lbic_runtime::words::Words>::WORDS
        )) && msg.contains("'command' (CommandMsg type id 7, 1 words"),
        "{msg}"
    );

    // Typed access.
    let region = ShmRegion::open(path, &layout).unwrap();
    let bus = region.bus().unwrap();
    let e = bus.slot::<VisionWindow>("camera").err().unwrap();
    assert!(matches!(e, ShmError::UnknownSlot { .. }), "{e}");
    assert!(e.to_string().contains("'camera'") && e.to_string().contains("vision, prediction"));
    let e = bus.slot::<ObservationMsg>(names::COMMAND).err().unwrap();
    assert!(matches!(e, ShmError::WrongType { .. }), "{e}");
    assert!(
        e.to_string()
            .contains("slot 'command' holds CommandMsg (type id 7"),
        "{e}"
    );
    let e = bus.slot::<OldCommand>(names::COMMAND).err().unwrap();
    assert!(
        matches!(
            e,
            ShmError::WrongType {
                requested_words: 1,
                ..
            }
        ),
        "{e}"
    );
}

const CHILD_ENV: &str = "LBIC_SHM_TEST_CHILD_PATH";

/// The child half of `cross_process_round_trip` (a no-op unless that test started it):
/// reads the vision window the parent published and answers with a command.
#[test]
fn cross_process_child() {
    let Some(path) = std::env::var_os(CHILD_ENV) else {
        return;
    };
    let region = ShmRegion::open(&path, &ShmLayout::loop_layout()).unwrap();
    let slots = region.bus().unwrap().loop_slots().unwrap();
    let l = slots.vision.read().unwrap();
    assert_eq!((l.value, l.valid_for_t_ns, l.sequence), (window(35), 34, 1));
    let last = l.value.get(34).unwrap();
    let cmd = CommandMsg {
        t_ns: last.t_capture_ns,
        obs_t_ns: l.sequence as i64,
        u: [last.p_m[0], last.p_m[1], last.p_m[2], l.value.count as f64],
        ..CommandMsg::default()
    };
    slots.command.write(&cmd, last.t_capture_ns);
}

#[test]
fn cross_process_round_trip() {
    if std::env::var_os(CHILD_ENV).is_some() {
        return;
    }
    let tmp = TempRegion::new("cross_process");
    let region = ShmRegion::create(tmp.path(), &ShmLayout::loop_layout()).unwrap();
    let slots = region.bus().unwrap().loop_slots().unwrap();
    slots.vision.write(&window(35), 34);
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args(["cross_process_child", "--exact", "--test-threads=1"])
        .env(CHILD_ENV, tmp.path())
        .output()
        .unwrap();
    assert!(
        out.status.success() && String::from_utf8_lossy(&out.stdout).contains("1 passed"),
        "child failed: {}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let l = slots.command.read().unwrap();
    let m = measurement(34);
    assert_eq!((l.sequence, l.valid_for_t_ns), (1, m.t_capture_ns));
    assert_eq!(l.value.u, [m.p_m[0], m.p_m[1], m.p_m[2], 35.0]);
    assert_eq!((l.value.t_ns, l.value.obs_t_ns), (m.t_capture_ns, 1));
}
