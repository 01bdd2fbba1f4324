//! The plain-data messages that the tasks exchange through latest-value slots, and
//! the [`Bus`] of slots shared by the runners.
//!
//! A bus lives either on the heap ([`Bus::new`], one process) or in a memory-mapped
//! shared region ([`Bus::create_shm`], [`Bus::open_shm`], [`Bus::from_shm`]; the
//! region's layout is [`ShmLayout::loop_layout`]). The tasks cannot tell the two apart:
//! the same [`Slot`] type reads and writes either storage through the same seqlock.
//!
//! The loop's slots are declared once, in the table at the [`Bus`] (`loop_slots!`): a
//! slot's field name (which is also its name in a shared region), the constant of
//! [`names`], its message type and its doc (writer -> readers). The table generates
//! [`Bus`] with [`Bus::from_shm`], [`names`], [`ShmLayout::loop_layout`],
//! [`ShmBus::loop_slots`] and [`LoopSlots`], all in the table's order (which is the
//! order of the region's directory and enters its fingerprint), so adding a slot is one
//! line. A new message type also gets its [`ShmMessage::TYPE_ID`] in the list below its
//! definitions (`shm_message!`). The transport ([`crate::words`], [`crate::slot`],
//! [`crate::shm`]) knows the messages only through [`Words`](crate::words::Words) and
//! [`ShmMessage`].

use std::path::Path;
use std::sync::Arc;

use lbic_core::{NUM_DOFS, TimeNs};

use crate::impl_words;
use crate::shm::{ShmBus, ShmError, ShmLayout, ShmMessage, ShmName, ShmRegion};
use crate::slot::{Slot, SlotView};

/// Longest reference (and feedforward) a slot carries: 400 samples = 4 s at 100 Hz.
pub const MAX_REF_SAMPLES: usize = 400;

/// Measurements kept in the vision window (the predictor reads every new one).
pub const VISION_WINDOW: usize = 32;

/// One ball position measurement (the ball-world seam's, [`lbic_core::world`]).
pub use lbic_core::world::Measurement;
impl_words!(Measurement {
    t_capture_ns: i64,
    p_m: [f64; 3]
});

/// The last [`VISION_WINDOW`] measurements as a ring: measurement number `i`
/// (0-based, in arrival order) sits at `items[i % VISION_WINDOW]` while `i + VISION_WINDOW > count`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VisionWindow {
    /// Measurements published so far.
    pub count: u64,
    /// The ring.
    pub items: [Measurement; VISION_WINDOW],
}
impl_words!(VisionWindow {
    count: u64,
    items: [Measurement; VISION_WINDOW]
});

impl Default for VisionWindow {
    fn default() -> Self {
        Self {
            count: 0,
            items: [Measurement::default(); VISION_WINDOW],
        }
    }
}

impl VisionWindow {
    /// Appends a measurement.
    pub fn push(&mut self, m: Measurement) {
        self.items[(self.count % VISION_WINDOW as u64) as usize] = m;
        self.count += 1;
    }

    /// Measurement number `i`, if still in the window.
    pub fn get(&self, i: u64) -> Option<Measurement> {
        (i < self.count && i + VISION_WINDOW as u64 >= self.count)
            .then(|| self.items[(i % VISION_WINDOW as u64) as usize])
    }
}

/// The latest interception prediction (the apex after the bounce).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct PredictionMsg {
    /// True when the prediction below holds.
    pub valid: bool,
    /// Predicted interception point (ball centre at the apex), world, m.
    pub apex_m: [f64; 3],
    /// Predicted interception time (launch clock), ns.
    pub t_apex_ns: TimeNs,
    /// Ball velocity at the apex, world, m/s (vz = 0).
    #[serde(default)]
    pub apex_v_mps: [f64; 3],
    /// Square root of the trace of the apex covariance, m.
    pub apex_sd_m: f64,
    /// Standard deviation of the apex time, s.
    pub t_apex_sd_s: f64,
    /// Measurements the EKF has accepted so far.
    pub accepted: u64,
    /// Time of the EKF estimate the prediction started from, ns.
    pub t_estimate_ns: TimeNs,
    /// Whether the predictor estimated the ball's spin (`apex_w_radps` holds); false for
    /// the linear-Gamma EKF, which does not.
    #[serde(default)]
    pub spin_known: bool,
    /// The ball's spin at the apex after the bounce (and at a hit near it), world, rad/s,
    /// in the scene's flight model: the spin whose Magnus acceleration `km (w x v)` with
    /// the scene's `km` is the predictor's (see `crate::predictor`).
    #[serde(default)]
    pub apex_w_radps: [f64; 3],
}
impl_words!(PredictionMsg {
    valid: bool,
    apex_m: [f64; 3],
    t_apex_ns: i64,
    apex_v_mps: [f64; 3],
    apex_sd_m: f64,
    t_apex_sd_s: f64,
    accepted: u64,
    t_estimate_ns: i64,
    spin_known: bool,
    apex_w_radps: [f64; 3]
});

/// The current joint reference, from its origin `t0_ns` (at rest) on the 10 ms grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceMsg {
    /// Number of (re-)plans behind this reference (0: none yet, hold rest).
    pub version: u64,
    /// Origin of the reference (sample 0, at rest), ns; a multiple of 10 ms.
    pub t0_ns: TimeNs,
    /// Valid samples in `q_rel_rad`.
    pub len: u64,
    /// Planned interception time, ns.
    pub t_hit_ns: TimeNs,
    /// Planned interception point, world, m.
    pub hit_point_m: [f64; 3],
    /// DoF3 roll added to the controller's held racket roll for this hit, rad.
    pub roll_extra_rad: f64,
    /// `q - q_rest` of DoF0-2 at `t0_ns + k * 10 ms`, rad.
    pub q_rel_rad: [[f64; 3]; MAX_REF_SAMPLES],
}
impl_words!(ReferenceMsg {
    version: u64,
    t0_ns: i64,
    len: u64,
    t_hit_ns: i64,
    hit_point_m: [f64; 3],
    roll_extra_rad: f64,
    q_rel_rad: [[f64; 3]; MAX_REF_SAMPLES]
});

impl Default for ReferenceMsg {
    fn default() -> Self {
        Self {
            version: 0,
            t0_ns: 0,
            len: 0,
            t_hit_ns: 0,
            hit_point_m: [0.0; 3],
            roll_extra_rad: 0.0,
            q_rel_rad: [[0.0; 3]; MAX_REF_SAMPLES],
        }
    }
}

impl ReferenceMsg {
    /// The valid samples.
    pub fn samples(&self) -> &[[f64; 3]] {
        &self.q_rel_rad[..(self.len as usize).min(MAX_REF_SAMPLES)]
    }
}

/// Feedforward inputs for one reference version, indexed like the reference:
/// `u[k]` is held during `[t0 + k 10 ms, t0 + (k+1) 10 ms)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeedforwardMsg {
    /// Version of the reference it was computed for.
    pub ref_version: u64,
    /// Origin of that reference, ns.
    pub t0_ns: TimeNs,
    /// Valid samples in `u`.
    pub len: u64,
    /// Pressure differences, pressure units.
    pub u: [[f64; NUM_DOFS]; MAX_REF_SAMPLES],
}
impl_words!(FeedforwardMsg {
    ref_version: u64,
    t0_ns: i64,
    len: u64,
    u: [[f64; NUM_DOFS]; MAX_REF_SAMPLES]
});

impl Default for FeedforwardMsg {
    fn default() -> Self {
        Self {
            ref_version: 0,
            t0_ns: 0,
            len: 0,
            u: [[0.0; NUM_DOFS]; MAX_REF_SAMPLES],
        }
    }
}

/// The plant's latest observation.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct ObservationMsg {
    /// Measurement time, ns.
    pub t_ns: TimeNs,
    /// Joint angles, rad (absolute).
    pub q_rad: [f64; NUM_DOFS],
}
impl_words!(ObservationMsg {
    t_ns: i64,
    q_rad: [f64; NUM_DOFS]
});

/// The command of the low-level controller.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct CommandMsg {
    /// Control tick, ns.
    pub t_ns: TimeNs,
    /// Clipped pressure difference to apply, pressure units.
    pub u: [f64; NUM_DOFS],
    /// Its feedforward part, pressure units.
    pub u_ff: [f64; NUM_DOFS],
    /// The reference used (absolute angles), rad.
    pub r_rad: [f64; NUM_DOFS],
    /// Time of the observation the command was computed from, ns (staleness = `t_ns - obs_t_ns`).
    pub obs_t_ns: TimeNs,
}
impl_words!(CommandMsg {
    t_ns: i64,
    obs_t_ns: i64,
    u: [f64; NUM_DOFS],
    u_ff: [f64; NUM_DOFS],
    r_rad: [f64; NUM_DOFS]
});

/// The [`ShmMessage`] type ids of the messages (ids below `0x1000` are this crate's; a
/// region's directory stores them, so they must not change).
macro_rules! shm_message {
    ($($ty:ident = $id:expr),* $(,)?) => {
        $(impl ShmMessage for $ty {
            const TYPE_ID: u32 = $id;
            const TYPE_NAME: &'static str = stringify!($ty);
        })*
    };
}

shm_message!(
    Measurement = 1,
    VisionWindow = 2,
    PredictionMsg = 3,
    ReferenceMsg = 4,
    FeedforwardMsg = 5,
    ObservationMsg = 6,
    CommandMsg = 7,
);

/// Generates everything that lists the loop's slots from one table (module doc): each
/// row is `field / NAME_CONST: MessageType, "doc (writer -> readers)"`; the slot's name in
/// a shared region is the field name.
macro_rules! loop_slots {
    ($($field:ident / $name:ident : $ty:ident, $doc:literal;)*) => {
        /// Slot names of [`ShmLayout::loop_layout`] (the fields of [`Bus`], in order).
        pub mod names {
            $(
                #[doc = concat!("[`", stringify!($ty), "`](crate::messages::", stringify!($ty), "): ", $doc)]
                pub const $name: &str = stringify!($field);
            )*
        }

        /// The slots of one interception loop (clones share the same slots).
        #[derive(Clone, Default)]
        pub struct Bus {
            $(
                #[doc = $doc]
                pub $field: Slot<$ty>,
            )*
        }

        impl Bus {
            /// The slots of a shared region made with [`ShmLayout::loop_layout`] (each
            /// field is the region's slot of the same name, see [`names`]): every task
            /// reads and writes straight into the mapped file, so other processes that map
            /// it see (and may feed) the loop. The bus (and its clones) keep the region
            /// mapped. Errors when the region lacks one of the slots or holds another type
            /// under its name (it was made with another layout).
            pub fn from_shm(region: Arc<ShmRegion>) -> Result<Self, ShmError> {
                Ok(Self {
                    $($field: Slot::from_shm(&region, names::$name)?,)*
                })
            }
        }

        /// The loop's slots in a shared region (the shared-memory counterpart of
        /// [`Bus`]).
        pub struct LoopSlots<'a> {
            $(
                #[doc = $doc]
                pub $field: SlotView<'a, $ty>,
            )*
        }

        impl<'a> ShmBus<'a> {
            /// The typed views of [`ShmLayout::loop_layout`]'s slots (the region must have
            /// been opened with that layout).
            pub fn loop_slots(&self) -> Result<LoopSlots<'a>, ShmError> {
                Ok(LoopSlots {
                    $($field: self.slot(names::$name)?,)*
                })
            }
        }

        impl ShmLayout {
            #[doc = concat!(
                "The slots of [`Bus`] under the names of [`names`], in this order: ",
                $("`", stringify!($field), "` ([`", stringify!($ty), "`]), ",)*
                "(the table of the module doc of [`crate::messages`])."
            )]
            pub fn loop_layout() -> Self {
                Self::new()$(.with::<$ty>(names::$name))*
            }
        }
    };
}

// The loop's slots: the one declaration (module doc).
loop_slots! {
    vision / VISION: VisionWindow, "Vision -> predictor.";
    prediction / PREDICTION: PredictionMsg, "Predictor -> planner.";
    reference / REFERENCE: ReferenceMsg, "Planner -> feedforward, controller.";
    feedforward / FEEDFORWARD: FeedforwardMsg, "Feedforward -> controller.";
    observation / OBSERVATION: ObservationMsg, "Plant -> controller.";
    command / COMMAND: CommandMsg, "Controller -> actuation / plant.";
}

impl Bus {
    /// Empty slots on the heap (in-process only).
    pub fn new() -> Self {
        Self::default()
    }

    /// Creates (or replaces, see [`ShmRegion::create`]) the region at `path` with
    /// [`ShmLayout::loop_layout`], every slot empty, and returns its bus. `path` must be
    /// `/dev/shm/<plain name>` (prefer [`Self::create_shm_named`]). The file is removed
    /// when the bus and its clones are dropped, unless
    /// `bus.shm_region().map(|r| r.set_keep(true))` asked to keep it.
    pub fn create_shm(path: impl AsRef<Path>) -> Result<Self, ShmError> {
        let region = ShmRegion::create(path, &ShmLayout::loop_layout())?;
        Self::from_shm(Arc::new(region))
    }

    /// Creates (or replaces) the region `/dev/shm/<name>` with
    /// [`ShmLayout::loop_layout`] and returns its bus; `keep`: leave the file in place
    /// when the bus is dropped (else it is removed then). E.g.
    /// `Bus::create_shm_named(&ShmName::new("lbic-loop")?, false)`.
    pub fn create_shm_named(name: &ShmName, keep: bool) -> Result<Self, ShmError> {
        let region = ShmRegion::create_named(name, &ShmLayout::loop_layout())?;
        region.set_keep(keep);
        Self::from_shm(Arc::new(region))
    }

    /// Opens the existing region at `path` (made with [`ShmLayout::loop_layout`] by
    /// another process; values published before stay) and returns its bus.
    pub fn open_shm(path: impl AsRef<Path>) -> Result<Self, ShmError> {
        let region = ShmRegion::open(path, &ShmLayout::loop_layout())?;
        Self::from_shm(Arc::new(region))
    }

    /// The shared region behind the bus (`None`: heap slots from [`Self::new`]).
    pub fn shm_region(&self) -> Option<&Arc<ShmRegion>> {
        self.command.shm_region()
    }
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::Ordering;

    use super::*;
    use crate::words::Words;

    fn write_times<T: Words + Default>(slot: &Slot<T>, n: u64) {
        for i in 0..n {
            slot.write(&T::default(), i as TimeNs);
        }
    }

    /// What the slot table generates agrees: the layout is the hand-written one of
    /// before the table (names, types, order, hence the fingerprint); each `Bus` field is
    /// the layout's slot at its position; each `LoopSlots` view is the same slot.
    #[test]
    fn bus_layout_and_loop_slots_agree() {
        let layout = ShmLayout::loop_layout();
        let by_hand = ShmLayout::new()
            .with::<VisionWindow>("vision")
            .with::<PredictionMsg>("prediction")
            .with::<ReferenceMsg>("reference")
            .with::<FeedforwardMsg>("feedforward")
            .with::<ObservationMsg>("observation")
            .with::<CommandMsg>("command");
        assert_eq!(layout.fingerprint(), by_hand.fingerprint());
        assert_eq!(layout.directory_words(), by_hand.directory_words());
        let consts = [
            names::VISION,
            names::PREDICTION,
            names::REFERENCE,
            names::FEEDFORWARD,
            names::OBSERVATION,
            names::COMMAND,
        ];
        let in_layout: Vec<&str> = layout.slots().iter().map(|s| s.name()).collect();
        assert_eq!(in_layout, consts);

        // Slot i written i + 1 times through its Bus field; the region's words at the
        // layout's offset i and the LoopSlots view of the same name count as many writes.
        let name = ShmName::new(&format!("lbic-test-slot-table-{}", std::process::id())).unwrap();
        let bus = Bus::create_shm_named(&name, false).unwrap();
        write_times(&bus.vision, 1);
        write_times(&bus.prediction, 2);
        write_times(&bus.reference, 3);
        write_times(&bus.feedforward, 4);
        write_times(&bus.observation, 5);
        write_times(&bus.command, 6);
        let region = bus.shm_region().unwrap();
        for (i, (s, off)) in layout
            .slots()
            .iter()
            .zip(layout.offsets_words())
            .enumerate()
        {
            let seq = region.words()[off].load(Ordering::Acquire) / 2;
            assert_eq!(seq, i as u64 + 1, "slot {i} '{}'", s.name());
        }
        let views = region.bus().unwrap().loop_slots().unwrap();
        let seqs = [
            views.vision.sequence(),
            views.prediction.sequence(),
            views.reference.sequence(),
            views.feedforward.sequence(),
            views.observation.sequence(),
            views.command.sequence(),
        ];
        assert_eq!(seqs, [1, 2, 3, 4, 5, 6]);
    }

    #[test]
    fn vision_window_keeps_the_last_items() {
        let mut w = VisionWindow::default();
        for i in 0..40 {
            w.push(Measurement {
                t_capture_ns: i,
                p_m: [0.0; 3],
            });
        }
        assert_eq!(w.get(7), None);
        assert_eq!(w.get(8).unwrap().t_capture_ns, 8);
        assert_eq!(w.get(39).unwrap().t_capture_ns, 39);
        assert_eq!(w.get(40), None);
    }
}
