//! Latest-value slots: a seqlock over plain words, lock-free for readers, shareable
//! between threads (and, through [`SlotView`] over a mapped region, between processes).
//!
//! Layout of a slot (64-bit words): `[seq, valid_for_t_ns, tag, data...]`.
//! `seq` is even when the slot is stable and odd while a write is in progress;
//! the number of completed writes (the value's *sequence*) is `seq / 2`.
//!
//! Write (Boehm's seqlock with fences):
//! ```text
//! s = seq, even (CAS s -> s+1, Acquire; a second writer waits while seq is odd)
//! fence(Release); store valid_for_t_ns and the data words (Relaxed)
//! seq.store(s + 2, Release)
//! ```
//! Read:
//! ```text
//! s1 = seq.load(Acquire); odd -> retry
//! load valid_for_t_ns and the data words (Relaxed); fence(Acquire)
//! s2 = seq.load(Relaxed); s1 != s2 -> retry (the copy may be torn; it is discarded)
//! ```
//! All accesses are atomic, so there is no data race in the Rust memory model; a
//! reader never blocks a writer, a writer never waits for a reader. Readers retry at
//! most [`MAX_READ_ATTEMPTS`] times, then report [`ReadError::Contended`].
//!
//! Storage: a [`Slot`] owns its words, either on the heap ([`Slot::new`], one process)
//! or as a window of words that live elsewhere and that the slot keeps alive (a mapped
//! shared region: [`Slot::from_shm`], defined with the region in [`crate::shm`], so that
//! this module knows nothing of files); a [`SlotView`] borrows words from anywhere. Every access of a
//! `Slot` builds a `SlotView` over its words (one branch on the storage kind and a
//! bounds-checked sub-slice, no allocation, no lock), so both storages run the same
//! seqlock code and the loop's tasks cannot tell them apart.
//!
//! Between processes: map a file in `/dev/shm`, turn the bytes into words with
//! [`atomic_words`], then [`SlotView::init`] in the producer and [`SlotView::attach`]
//! (checked length and layout tag) in the consumers. [`crate::shm`] does exactly this
//! with `memmap2`, for a named list of slots behind a checked header; the loop runs
//! over such a region through [`crate::messages::Bus::create_shm`].
//!
//! Staleness: a value carries the time it is valid for; [`Latest::age_ns`] and
//! [`Slot::read_fresh`] let the consumer decide if it is too old.

use std::any::Any;
use std::marker::PhantomData;
use std::ops::Range;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering, fence};

use lbic_core::TimeNs;

use crate::words::{WordReader, WordWriter, Words};

/// Header words before the data: `seq`, `valid_for_t_ns`, `tag`.
pub const HEADER_WORDS: usize = 3;

/// Read attempts before [`ReadError::Contended`].
pub const MAX_READ_ATTEMPTS: u32 = 10_000;

/// A value read from a slot with its validity time and sequence number.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Latest<T> {
    /// The value.
    pub value: T,
    /// Time the value is valid for (the producer's tick or measurement time), ns.
    pub valid_for_t_ns: TimeNs,
    /// Number of writes to the slot up to and including this value (1 = first value).
    pub sequence: u64,
}

impl<T> Latest<T> {
    /// Age of the value at `now_ns`, ns.
    pub fn age_ns(&self, now_ns: TimeNs) -> TimeNs {
        now_ns - self.valid_for_t_ns
    }

    /// True when the value is older than `max_age_ns` at `now_ns`.
    pub fn is_stale(&self, now_ns: TimeNs, max_age_ns: TimeNs) -> bool {
        self.age_ns(now_ns) > max_age_ns
    }
}

/// Why a read returned no value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ReadError {
    /// Nothing was written yet.
    #[error("slot is empty (never written)")]
    Empty,
    /// Writers kept the slot busy for [`MAX_READ_ATTEMPTS`] attempts.
    #[error("slot contended: no consistent copy in {MAX_READ_ATTEMPTS} attempts")]
    Contended,
    /// The value is older than allowed.
    #[error(
        "value valid for {valid_for_t_ns} ns is {age_ns} ns old at {now_ns} ns (max {max_age_ns} ns)"
    )]
    Stale {
        /// Validity time of the value, ns.
        valid_for_t_ns: TimeNs,
        /// Reader's time, ns.
        now_ns: TimeNs,
        /// Age, ns.
        age_ns: TimeNs,
        /// Allowed age, ns.
        max_age_ns: TimeNs,
    },
}

/// Why a region cannot hold a slot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum LayoutError {
    /// The region is shorter than the slot.
    #[error("region of {have} words is shorter than the slot's {need} words")]
    TooShort {
        /// Words needed.
        need: usize,
        /// Words available.
        have: usize,
    },
    /// The region does not start on an 8-byte boundary.
    #[error("region at address offset {offset} is not aligned to {align} bytes")]
    Misaligned {
        /// Bytes to the next aligned address.
        offset: usize,
        /// Required alignment.
        align: usize,
    },
    /// The region was initialised for another type (tag mismatch).
    #[error("region tag {found:#x} does not match the slot's tag {expected:#x}")]
    TagMismatch {
        /// The slot type's tag.
        expected: u64,
        /// The tag found in the region.
        found: u64,
    },
}

/// Views a byte region (e.g. a `/dev/shm` file mapped with `memmap2::MmapMut`) as the
/// atomic words a [`SlotView`] works on: `len / 8` words, the region must be 8-byte
/// aligned (page-aligned mappings are). Other processes must access the region only
/// through 64-bit atomic operations on the same layout (this crate's slots do).
pub fn atomic_words(bytes: &mut [u8]) -> Result<&[AtomicU64], LayoutError> {
    let align = std::mem::align_of::<AtomicU64>();
    let ptr = bytes.as_mut_ptr();
    let offset = ptr.align_offset(align);
    if offset != 0 {
        return Err(LayoutError::Misaligned { offset, align });
    }
    let n = bytes.len() / std::mem::size_of::<AtomicU64>();
    // SAFETY: `ptr` is aligned for AtomicU64 (checked), the `n * 8` bytes lie inside the
    // exclusively borrowed region for the returned lifetime, AtomicU64 has the size and bit
    // validity of u64 (every bit pattern is a valid value), and all further accesses
    // through the returned slice are atomic.
    Ok(unsafe { std::slice::from_raw_parts(ptr.cast::<AtomicU64>().cast_const(), n) })
}

/// Words of a slot holding `T`.
pub const fn slot_words<T: Words>() -> usize {
    HEADER_WORDS + T::WORDS
}

/// A tag identifying the layout of `T` (its word count and a caller's type id).
pub const fn layout_tag<T: Words>(type_id: u32) -> u64 {
    ((type_id as u64) << 32) | (T::WORDS as u64 & 0xffff_ffff)
}

/// A typed view of a seqlock slot over borrowed atomic words (e.g. a shared-memory
/// mapping reinterpreted as `[AtomicU64]`).
pub struct SlotView<'a, T> {
    words: &'a [AtomicU64],
    _t: PhantomData<fn() -> T>,
}

impl<'a, T: Words> SlotView<'a, T> {
    /// Initialises `words` as an empty slot with `tag` (the creating process).
    pub fn init(words: &'a [AtomicU64], tag: u64) -> Result<Self, LayoutError> {
        let need = slot_words::<T>();
        if words.len() < need {
            return Err(LayoutError::TooShort {
                need,
                have: words.len(),
            });
        }
        for w in &words[..need] {
            w.store(0, Ordering::Relaxed);
        }
        words[2].store(tag, Ordering::Release);
        Ok(Self {
            words: &words[..need],
            _t: PhantomData,
        })
    }

    /// Attaches to an initialised slot, checking its length and tag (another process).
    pub fn attach(words: &'a [AtomicU64], tag: u64) -> Result<Self, LayoutError> {
        let need = slot_words::<T>();
        if words.len() < need {
            return Err(LayoutError::TooShort {
                need,
                have: words.len(),
            });
        }
        let found = words[2].load(Ordering::Acquire);
        if found != tag {
            return Err(LayoutError::TagMismatch {
                expected: tag,
                found,
            });
        }
        Ok(Self {
            words: &words[..need],
            _t: PhantomData,
        })
    }

    /// Publishes `value`, valid for `valid_for_t_ns`. Returns its sequence number.
    pub fn write(&self, value: &T, valid_for_t_ns: TimeNs) -> u64 {
        let seq = &self.words[0];
        let mut s = seq.load(Ordering::Relaxed);
        loop {
            if s.is_multiple_of(2) {
                match seq.compare_exchange_weak(s, s + 1, Ordering::Acquire, Ordering::Relaxed) {
                    Ok(_) => break,
                    Err(now) => s = now,
                }
            } else {
                std::hint::spin_loop();
                s = seq.load(Ordering::Relaxed);
            }
        }
        fence(Ordering::Release);
        self.words[1].store(valid_for_t_ns as u64, Ordering::Relaxed);
        value.encode(&mut WordWriter::new(&self.words[HEADER_WORDS..]));
        seq.store(s + 2, Ordering::Release);
        s / 2 + 1
    }

    /// Number of completed writes (0: empty). A cheap check for "changed since".
    pub fn sequence(&self) -> u64 {
        self.words[0].load(Ordering::Acquire) / 2
    }

    /// Reads a consistent copy of the latest value.
    pub fn read(&self) -> Result<Latest<T>, ReadError> {
        let seq = &self.words[0];
        for _ in 0..MAX_READ_ATTEMPTS {
            let s1 = seq.load(Ordering::Acquire);
            if s1 % 2 == 1 {
                std::hint::spin_loop();
                continue;
            }
            if s1 == 0 {
                return Err(ReadError::Empty);
            }
            let t = self.words[1].load(Ordering::Relaxed) as i64;
            let value = T::decode(&mut WordReader::new(&self.words[HEADER_WORDS..]));
            fence(Ordering::Acquire);
            let s2 = seq.load(Ordering::Relaxed);
            if s1 == s2 {
                return Ok(Latest {
                    value,
                    valid_for_t_ns: t,
                    sequence: s1 / 2,
                });
            }
            std::hint::spin_loop();
        }
        Err(ReadError::Contended)
    }

    /// Reads the latest value and checks that it is at most `max_age_ns` old at `now_ns`.
    pub fn read_fresh(&self, now_ns: TimeNs, max_age_ns: TimeNs) -> Result<Latest<T>, ReadError> {
        let l = self.read()?;
        if l.is_stale(now_ns, max_age_ns) {
            return Err(ReadError::Stale {
                valid_for_t_ns: l.valid_for_t_ns,
                now_ns,
                age_ns: l.age_ns(now_ns),
                max_age_ns,
            });
        }
        Ok(l)
    }
}

/// An owned, cloneable (shared) slot; clones share the same words. The words are
/// either the slot's own heap allocation ([`Slot::new`], the default) or a window of a
/// mapped shared region ([`Slot::from_shm`]) that the slot keeps mapped through an
/// `Arc`. Both go through the same [`SlotView`] seqlock code: each access builds the
/// view over the storage's words (a pointer and a length; no allocation, no lock).
pub struct Slot<T> {
    storage: Storage,
    _t: PhantomData<fn() -> T>,
}

/// Words that live outside a [`Slot`] and that the slot keeps alive while it (or a
/// clone) lives: a mapped shared region (`crate::shm` implements it for
/// `Arc<ShmRegion>`). The trait keeps the slot independent of where the words come from.
pub(crate) trait SharedWords: Send + Sync + 'static {
    /// All the words of the storage (a slot uses its range of them).
    fn words(&self) -> &[AtomicU64];
    /// The storage itself, for a downcast to its concrete type.
    fn as_any(&self) -> &dyn Any;
}

/// Where a [`Slot`]'s words live.
#[derive(Clone)]
enum Storage {
    /// The slot's own words.
    Heap(Arc<[AtomicU64]>),
    /// `range` of the words of a shared storage (checked when the slot was made).
    Shared {
        owner: Arc<dyn SharedWords>,
        range: Range<usize>,
    },
}

impl Storage {
    #[inline]
    fn words(&self) -> &[AtomicU64] {
        match self {
            Storage::Heap(w) => w,
            Storage::Shared { owner, range } => &owner.words()[range.clone()],
        }
    }
}

impl<T> Clone for Slot<T> {
    fn clone(&self) -> Self {
        Self {
            storage: self.storage.clone(),
            _t: PhantomData,
        }
    }
}

impl<T: Words> Default for Slot<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T> Slot<T> {
    /// A slot over `range` of `owner`'s words (the caller checked that the range holds an
    /// initialised slot of `T`; see `Slot::from_shm` in `crate::shm`).
    pub(crate) fn over_shared(owner: Arc<dyn SharedWords>, range: Range<usize>) -> Self {
        Self {
            storage: Storage::Shared { owner, range },
            _t: PhantomData,
        }
    }

    /// The shared storage the slot lives in (`None`: heap storage).
    pub(crate) fn shared_owner(&self) -> Option<&dyn SharedWords> {
        match &self.storage {
            Storage::Heap(_) => None,
            Storage::Shared { owner, .. } => Some(&**owner),
        }
    }
}

impl<T: Words> Slot<T> {
    /// An empty slot on the heap (tag 0).
    pub fn new() -> Self {
        let words: Arc<[AtomicU64]> = (0..slot_words::<T>()).map(|_| AtomicU64::new(0)).collect();
        Self {
            storage: Storage::Heap(words),
            _t: PhantomData,
        }
    }

    #[inline]
    fn view(&self) -> SlotView<'_, T> {
        SlotView {
            words: self.storage.words(),
            _t: PhantomData,
        }
    }

    /// See [`SlotView::write`].
    pub fn write(&self, value: &T, valid_for_t_ns: TimeNs) -> u64 {
        self.view().write(value, valid_for_t_ns)
    }

    /// See [`SlotView::read`].
    pub fn read(&self) -> Result<Latest<T>, ReadError> {
        self.view().read()
    }

    /// See [`SlotView::read_fresh`].
    pub fn read_fresh(&self, now_ns: TimeNs, max_age_ns: TimeNs) -> Result<Latest<T>, ReadError> {
        self.view().read_fresh(now_ns, max_age_ns)
    }

    /// See [`SlotView::sequence`].
    pub fn sequence(&self) -> u64 {
        self.view().sequence()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::impl_words;

    /// Fields that must agree: b = 2a, c[i] = a + i, d = -a (any tear breaks one of them).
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

    impl Checked {
        fn new(a: u64) -> Self {
            Self {
                a,
                b: a.wrapping_mul(2),
                c: std::array::from_fn(|i| a.wrapping_add(i as u64)),
                d: -(a as i64),
            }
        }
        fn consistent(&self) -> bool {
            *self == Self::new(self.a)
        }
    }

    #[test]
    fn empty_fresh_and_stale() {
        let s: Slot<Checked> = Slot::new();
        assert_eq!(s.read().unwrap_err(), ReadError::Empty);
        assert_eq!(s.write(&Checked::new(7), 1_000), 1);
        let l = s.read().unwrap();
        assert_eq!((l.value.a, l.valid_for_t_ns, l.sequence), (7, 1_000, 1));
        assert!(s.read_fresh(1_500, 500).is_ok());
        let e = s.read_fresh(1_501, 500).unwrap_err();
        assert!(matches!(e, ReadError::Stale { age_ns: 501, .. }));
        assert!(e.to_string().contains("501 ns old"));
        assert_eq!(s.write(&Checked::new(8), 2_000), 2);
        assert_eq!(s.sequence(), 2);
    }

    #[test]
    fn view_over_a_region_checks_layout() {
        let region: Vec<AtomicU64> = (0..slot_words::<Checked>() + 5)
            .map(|_| AtomicU64::new(0))
            .collect();
        let tag = layout_tag::<Checked>(42);
        let w = SlotView::<Checked>::init(&region, tag).unwrap();
        w.write(&Checked::new(3), 10);
        let r = SlotView::<Checked>::attach(&region, tag).unwrap();
        assert_eq!(r.read().unwrap().value, Checked::new(3));
        assert!(matches!(
            SlotView::<Checked>::attach(&region, tag + 1),
            Err(LayoutError::TagMismatch { .. })
        ));
        assert!(matches!(
            SlotView::<Checked>::init(&region[..10], tag),
            Err(LayoutError::TooShort { .. })
        ));
    }

    #[test]
    fn slots_over_a_byte_region() {
        let words = slot_words::<Checked>();
        let mut backing = vec![0u64; words + 1];
        // SAFETY (test): the u64 buffer is viewed as its bytes, aligned, in bounds.
        let bytes: &mut [u8] = unsafe {
            std::slice::from_raw_parts_mut(backing.as_mut_ptr().cast::<u8>(), (words + 1) * 8)
        };
        assert!(matches!(
            atomic_words(&mut bytes[1..]),
            Err(LayoutError::Misaligned { .. })
        ));
        let region = atomic_words(bytes).unwrap();
        assert_eq!(region.len(), words + 1);
        let tag = layout_tag::<Checked>(7);
        let w = SlotView::<Checked>::init(region, tag).unwrap();
        w.write(&Checked::new(11), 5);
        let r = SlotView::<Checked>::attach(region, tag).unwrap();
        assert_eq!(r.read().unwrap().value, Checked::new(11));
    }

    #[test]
    fn concurrent_writers_and_readers_never_see_torn_values() {
        // Two writers publish values whose fields must agree, until each of two readers
        // has checked 20_000 consistent copies (the writers keep writing meanwhile).
        let slot: Slot<Checked> = Slot::new();
        let readers_done = std::sync::atomic::AtomicUsize::new(0);
        let reads_each = 20_000u64;
        let written = std::thread::scope(|sc| {
            let mut writers = Vec::new();
            for w in 0..2u64 {
                let slot = slot.clone();
                let done = &readers_done;
                writers.push(sc.spawn(move || {
                    let mut i = 0u64;
                    while done.load(Ordering::Relaxed) < 2 && i < 50_000_000 {
                        let a = (w << 40) | i;
                        slot.write(&Checked::new(a), a as i64);
                        i += 1;
                    }
                    i
                }));
            }
            let mut readers = Vec::new();
            for _ in 0..2 {
                let slot = slot.clone();
                let done = &readers_done;
                readers.push(sc.spawn(move || {
                    let (mut good, mut last_seq, mut distinct) = (0u64, 0u64, 0u64);
                    while good < reads_each {
                        match slot.read() {
                            Ok(l) => {
                                assert!(l.value.consistent(), "torn value {:?}", l.value.a);
                                assert_eq!(l.valid_for_t_ns, l.value.a as i64, "torn header");
                                assert!(l.sequence >= last_seq, "sequence went back");
                                distinct += u64::from(l.sequence > last_seq);
                                last_seq = l.sequence;
                                good += 1;
                            }
                            Err(ReadError::Empty | ReadError::Contended) => {}
                            Err(e) => panic!("{e}"),
                        }
                    }
                    done.fetch_add(1, Ordering::Relaxed);
                    distinct
                }));
            }
            for r in readers {
                // Changes seen (scheduling decides how many; the check is the consistency).
                let _distinct = r.join().unwrap();
            }
            writers.into_iter().map(|w| w.join().unwrap()).sum::<u64>()
        });
        assert_eq!(slot.sequence(), written);
        assert!(slot.read().unwrap().value.consistent());
    }
}
