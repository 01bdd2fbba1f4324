//! Shared-memory slots: two independent mappings of the same file (a faithful stand-in
//! for two processes), header checks, and one real cross-process round trip.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use lbic_runtime::impl_words;
use lbic_runtime::messages::Bus;
use lbic_runtime::messages::{
    CommandMsg, FeedforwardMsg, Measurement, ObservationMsg, PredictionMsg, ReferenceMsg,
    VisionWindow,
};
use lbic_runtime::shm::{
    FORMAT_VERSION, MAGIC, ShmError, ShmLayout, ShmMessage, ShmName, ShmRegion, names,
};
use lbic_runtime::slot::ReadError;

/// A region path in /dev/shm unique to this test process and test, removed on drop.
struct TempRegion(PathBuf);

impl TempRegion {
    fn new(test: &str) -> Self {
        let p = ShmName::new(&format!("lbic-test-{}-{test}", std::process::id()))
            .unwrap()
            .path();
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
    std::fs::remove_file(path).unwrap();

    ShmRegion::create(path, &layout).unwrap().set_keep(true);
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

    std::fs::remove_file(path).unwrap();
    ShmRegion::create(path, &layout).unwrap().set_keep(true);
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
    std::fs::remove_file(path).unwrap();
    ShmRegion::create(path, &layout).unwrap().set_keep(true);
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

/// A scratch directory outside /dev/shm holding a victim file, removed on drop.
struct Victim {
    dir: PathBuf,
    file: PathBuf,
}

const VICTIM_TEXT: &str = "precious data, not a region\n";

impl Victim {
    fn new(test: &str) -> Self {
        let dir =
            std::env::temp_dir().join(format!("lbic-shm-victim-{}-{test}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("victim.txt");
        std::fs::write(&file, VICTIM_TEXT).unwrap();
        Self { dir, file }
    }
    fn untouched(&self) -> bool {
        std::fs::read_to_string(&self.file).ok().as_deref() == Some(VICTIM_TEXT)
            && std::fs::read_dir(&self.dir).unwrap().count() == 1
    }
}

impl Drop for Victim {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

#[test]
fn names_are_plain_names() {
    for ok in ["lbic-loop", "a", "x.y_z-1", &"n".repeat(128)] {
        let n = ShmName::new(ok).unwrap();
        assert_eq!(n.as_str(), ok);
        assert_eq!(n.path(), Path::new("/dev/shm").join(ok));
        assert_eq!(ok.parse::<ShmName>().unwrap(), n);
    }
    for (bad, why) in [
        ("", "empty"),
        ("../../tmp/x/victim.txt", "'/'"),
        ("/tmp/x/victim.txt", "'/'"),
        ("a/b", "'/'"),
        ("..", "starts with '.'"),
        (".", "starts with '.'"),
        (".hidden", "starts with '.'"),
        ("sp ace", "character"),
        ("nul\0", "character"),
        ("ünï", "character"),
        (&"n".repeat(129), "too long"),
    ] {
        let e = ShmName::new(bad).unwrap_err();
        assert!(matches!(e, ShmError::InvalidName { .. }), "{bad:?}: {e}");
        let msg = e.to_string();
        assert!(
            msg.contains(why) && msg.contains(&format!("'{bad}'")),
            "{msg}"
        );
        assert_eq!(msg.lines().count(), 1, "{msg}");
    }
}

#[test]
fn a_name_cannot_escape_dev_shm() {
    let v = Victim::new("escape");
    let layout = ShmLayout::loop_layout();
    // The probe of the issue: a relative escape from /dev/shm onto an existing file, and
    // onto a file that does not exist yet (it must not be created).
    let escape_existing = format!("../..{}", v.file.display());
    let escape_new = format!("../..{}", v.dir.join("new.txt").display());
    for name in [&escape_existing, &escape_new] {
        let e = ShmRegion::create(ShmRegion::default_path(name), &layout).unwrap_err();
        assert!(matches!(e, ShmError::OutsideShmDir { .. }), "{e}");
        assert!(e.to_string().contains("/dev/shm"), "{e}");
        let e = Bus::create_shm(ShmRegion::default_path(name))
            .err()
            .unwrap();
        assert!(matches!(e, ShmError::OutsideShmDir { .. }), "{e}");
        assert!(ShmName::new(name).is_err());
    }
    assert!(v.untouched(), "nothing written outside /dev/shm");
}

#[test]
fn an_absolute_path_is_refused() {
    let v = Victim::new("absolute");
    let layout = ShmLayout::loop_layout();
    let absolute = v.file.display().to_string();
    // `Path::join` with an absolute name replaces the directory: still refused.
    for path in [
        ShmRegion::default_path(&absolute),
        v.file.clone(),
        v.dir.join("new.txt"),
        PathBuf::from("/dev/shm/sub/x"),
        PathBuf::from("/dev/shm//x"),
        PathBuf::from("/dev/shm/x/."),
        PathBuf::from("/dev/shm/.hidden"),
        PathBuf::from("/dev/shm"),
        PathBuf::from("relative-name"),
    ] {
        let e = ShmRegion::create(&path, &layout).unwrap_err();
        assert!(
            matches!(e, ShmError::OutsideShmDir { .. }),
            "{}: {e}",
            path.display()
        );
    }
    assert!(v.untouched());
}

#[test]
fn a_foreign_file_in_dev_shm_is_left_untouched() {
    let tmp = TempRegion::new("foreign");
    let layout = ShmLayout::loop_layout();
    for content in [&b"someone else's data, long enough"[..], b"", b"LBICSH"] {
        std::fs::write(tmp.path(), content).unwrap();
        let e = ShmRegion::create(tmp.path(), &layout).unwrap_err();
        assert!(matches!(e, ShmError::NotARegion { .. }), "{e}");
        let msg = e.to_string();
        assert!(msg.contains(&tmp.path().display().to_string()), "{msg}");
        assert!(msg.contains("refusing to replace"), "{msg}");
        assert_eq!(
            std::fs::read(tmp.path()).unwrap(),
            content,
            "file untouched"
        );
    }
    // No temporary file left behind either.
    let stem = tmp
        .path()
        .file_name()
        .unwrap()
        .to_str()
        .unwrap()
        .to_string();
    let leftovers: Vec<_> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(&stem))
        .map(|e| e.file_name())
        .collect();
    assert_eq!(leftovers.len(), 1, "{leftovers:?}");
    // A symlink is not followed nor replaced.
    std::fs::remove_file(tmp.path()).unwrap();
    let v = Victim::new("symlink");
    std::os::unix::fs::symlink(&v.file, tmp.path()).unwrap();
    let e = ShmRegion::create(tmp.path(), &layout).unwrap_err();
    assert!(e.to_string().contains("symbolic link"), "{e}");
    assert!(
        std::fs::symlink_metadata(tmp.path())
            .unwrap()
            .file_type()
            .is_symlink()
    );
    assert!(v.untouched());
    // An lbic region (a leftover of an earlier run) is replaced.
    std::fs::remove_file(tmp.path()).unwrap();
    ShmRegion::create(tmp.path(), &layout)
        .unwrap()
        .set_keep(true);
    let again = ShmRegion::create(tmp.path(), &layout).unwrap();
    assert!(again.is_owner() && !again.keeps_file());
}

#[test]
fn a_region_removes_its_file_when_dropped() {
    let tmp = TempRegion::new("removal");
    let layout = ShmLayout::loop_layout();
    let region = ShmRegion::create(tmp.path(), &layout).unwrap();
    assert!(tmp.path().exists());
    let reader = ShmRegion::open(tmp.path(), &layout).unwrap();
    assert!(reader.keeps_file() && !reader.is_owner());
    drop(reader);
    assert!(tmp.path().exists(), "an attached reader removes nothing");
    drop(region);
    assert!(!tmp.path().exists(), "the creator removes its file");

    // The bus keeps the region (and its file) while any slot lives.
    let name = ShmName::new(tmp.path().file_name().unwrap().to_str().unwrap()).unwrap();
    let bus = Bus::create_shm_named(&name, false).unwrap();
    let command = bus.command.clone();
    drop(bus);
    assert!(tmp.path().exists());
    drop(command);
    assert!(
        !tmp.path().exists(),
        "removed with the last slot of the bus"
    );

    // A region renamed over ours by another producer is theirs: we leave it.
    let ours = ShmRegion::create(tmp.path(), &layout).unwrap();
    let theirs = ShmRegion::create(tmp.path(), &layout).unwrap();
    drop(ours);
    assert!(tmp.path().exists(), "the newer region stays");
    drop(theirs);
    assert!(!tmp.path().exists());
}

#[test]
fn a_kept_region_stays_for_later_readers() {
    let tmp = TempRegion::new("keep");
    let name = ShmName::new(tmp.path().file_name().unwrap().to_str().unwrap()).unwrap();
    let bus = Bus::create_shm_named(&name, true).unwrap();
    assert!(bus.shm_region().unwrap().keeps_file());
    bus.command.write(&CommandMsg::default(), 42);
    drop(bus);
    let later = ShmRegion::open_named(&name, &ShmLayout::loop_layout()).unwrap();
    let l = later
        .bus()
        .unwrap()
        .loop_slots()
        .unwrap()
        .command
        .read()
        .unwrap();
    assert_eq!((l.valid_for_t_ns, l.sequence), (42, 1));
    // set_keep(false) on a kept region restores the removal.
    let region = ShmRegion::create_named(&name, &ShmLayout::loop_layout()).unwrap();
    region.set_keep(true);
    region.set_keep(false);
    drop(region);
    assert!(!tmp.path().exists());
}
