//! Latest-value slots shared between processes through a memory-mapped file (by default
//! in `/dev/shm`), so that a vision or robot process outside this program can publish
//! or consume the loop's messages.
//!
//! A *region* is one file: a header, a slot directory, then the slots (the seqlocks of
//! [`crate::slot`], unchanged), all in 64-bit little-endian words accessed atomically:
//! ```text
//! word 0            magic  b"LBICSHM\0" (stored last, Release: "region ready")
//! word 1            format version (FORMAT_VERSION)
//! word 2            layout fingerprint (FNV-1a 64 over version, slot count, directory)
//! word 3            slot count n
//! word 4            region length, bytes
//! words 5..8        reserved (0)
//! words 8..8+8n     directory, one 8-word entry per slot:
//!                   [name: 32 bytes NUL-padded, type id, data words, slot tag, offset (words)]
//! then              the slots, each [seq, valid_for_t_ns, tag, data...] (slot.rs),
//!                   each starting on a 64-byte (8-word) boundary
//! ```
//! The fingerprint covers every slot's name, type id ([`ShmMessage::TYPE_ID`]), word
//! count and offset, so a consumer built with a different message layout is refused
//! ([`ShmError::LayoutMismatch`], naming the first slot that differs).
//!
//! Use: the producer calls [`ShmRegion::create`] with a [`ShmLayout`] (it initialises
//! every slot with [`SlotView::init`]); other processes call [`ShmRegion::open`] with
//! the layout they were built with (it checks the header and attaches, never
//! re-initialises). [`ShmRegion::bus`] borrows the mapping as a [`ShmBus`], whose typed
//! [`ShmBus::slot`] views borrow the mapping in turn, so the mapping outlives every view.
//! Owned slots instead: [`crate::slot::Slot::from_shm`] over an `Arc<ShmRegion>` (the
//! slot keeps the mapping alive). Any attached process may write a slot (the seqlock
//! admits several writers); by convention each slot has one writer.
//!
//! The loop over `/dev/shm`: [`ShmLayout::loop_layout`] holds the slots of
//! [`crate::messages::Bus`] under the same names ([`names`]). The program running the
//! loop makes the region and its bus with
//! `Bus::create_shm_named(&ShmName::new(name)?, keep)` (or [`crate::messages::Bus::from_shm`]
//! on a region it created) and passes the bus to [`crate::round::run_round_on`] or
//! [`crate::realtime::run_round_realtime_on`]; every task then reads and writes the
//! mapped file. An external process (vision, robot, a monitor) opens the same file:
//! ```text
//! let region = ShmRegion::open_named(&ShmName::new(name)?, &ShmLayout::loop_layout())?;
//! let slots = region.bus()?.loop_slots()?;
//! slots.command.read()          // the loop's latest command (robot / monitor)
//! slots.vision.write(&window, t_ns) // measurements (vision; the loop's sensor stays silent)
//! ```
//! Its reads and writes are the loop's, with no copy and no lock on either side.
//!
//! Names and places: a region file lives directly in [`DEFAULT_DIR`] (`/dev/shm`) under
//! a plain name ([`ShmName`]: `[A-Za-z0-9._-]`, not starting with '.', at most
//! [`MAX_SHM_NAME_BYTES`] bytes), so a name can never reach a file elsewhere
//! ([`ShmRegion::create`] refuses any other path, [`ShmError::OutsideShmDir`]).
//!
//! Re-creation: [`ShmRegion::create`] writes a fresh file next to the target and renames
//! it over the target, so an opener sees either the old or the new complete region,
//! never a half-written one; processes still attached to the old file keep reading the
//! old (no longer written) region and must re-open (their values go stale). Only an lbic
//! region is ever replaced: an existing file without the region magic (or a symlink, a
//! directory) is left untouched and reported ([`ShmError::NotARegion`]). A program
//! running several rounds over `/dev/shm` creates the region afresh for each round
//! (`Bus::create_shm`): a round must start from empty slots to behave as on the heap.
//!
//! Removal: the region made by [`ShmRegion::create`] removes its file when it is dropped
//! (for a bus, when its last slot is dropped), unless [`ShmRegion::set_keep`] asked to
//! keep it (e.g. for a monitor that reads the last values after the run). It removes only
//! the file it created: one renamed over it since (another producer) stays. Regions
//! attached with [`ShmRegion::open`] never remove anything.
//!
//! Memory ordering across processes: the region is accessed only through `AtomicU64`
//! operations, which are lock-free and address-free on 64-bit targets, so the seqlock's
//! Acquire/Release protocol holds between processes mapping the same pages exactly as
//! between threads.

use std::fs::{File, OpenOptions};
use std::io::{self, Read};
use std::path::{Path, PathBuf};
use std::ptr::NonNull;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use memmap2::MmapMut;

use std::any::Any;
use std::sync::Arc;

use crate::slot::{
    HEADER_WORDS, LayoutError, SharedWords, Slot, SlotView, atomic_words, layout_tag,
};
use crate::words::Words;

/// The loop's slot names and typed views, declared with the loop's messages
/// ([`crate::messages`], the one table of the loop's slots) and re-exported here under
/// their former paths. Nothing else in this module knows the loop's messages: the region
/// format is generic over [`ShmMessage`].
pub use crate::messages::{LoopSlots, names};

/// The directory of shared regions (a tmpfs on Linux); every region file lives directly
/// in it.
pub const DEFAULT_DIR: &str = "/dev/shm";

/// Longest [`ShmName`], bytes (leaves room for the temporary file name of
/// [`ShmRegion::create`] within the 255-byte file-name limit).
pub const MAX_SHM_NAME_BYTES: usize = 128;

/// First word of a region: `b"LBICSHM\0"` little-endian.
pub const MAGIC: u64 = u64::from_le_bytes(*b"LBICSHM\0");

/// Version of the region format described in the module doc.
pub const FORMAT_VERSION: u64 = 1;

/// Words of the region header before the directory.
pub const REGION_HEADER_WORDS: usize = 8;

/// Words of one directory entry.
pub const ENTRY_WORDS: usize = 8;

/// Longest slot name, bytes (UTF-8, no NUL).
pub const MAX_NAME_BYTES: usize = 32;

/// Slots start on multiples of this many words (64 bytes, one cache line), so writers
/// of different slots do not share a cache line.
pub const SLOT_ALIGN_WORDS: usize = 8;

/// A slot value type that can be named in a shared region's layout.
///
/// `TYPE_ID` must differ between types sharing a region; ids below `0x1000` are taken by
/// this crate's messages (their ids are listed in [`crate::messages`]). Together with
/// [`Words::WORDS`] it forms the slot tag
/// ([`layout_tag`]) and enters the layout fingerprint.
pub trait ShmMessage: Words {
    /// Type id stored in the directory and the slot tag.
    const TYPE_ID: u32;
    /// Type name for error messages.
    const TYPE_NAME: &'static str;
}

/// Why a shared region cannot be created, opened or viewed.
#[derive(Debug, thiserror::Error)]
pub enum ShmError {
    /// A file operation failed.
    #[error("shared region {}: {op} failed: {cause}", .path.display())]
    Io {
        /// Region file.
        path: PathBuf,
        /// The operation (create, open, set_len, map, rename, ...).
        op: &'static str,
        /// The OS error.
        cause: io::Error,
    },
    /// The region file does not exist.
    #[error("shared region {} does not exist (is the producer running?)", .path.display())]
    Missing {
        /// Region file.
        path: PathBuf,
    },
    /// The file is shorter than the header or than the layout.
    #[error(
        "shared region {} is {len_bytes} bytes, shorter than the {need_bytes} bytes of {what}",
        .path.display()
    )]
    TooShort {
        /// Region file.
        path: PathBuf,
        /// File length, bytes.
        len_bytes: u64,
        /// Length needed, bytes.
        need_bytes: u64,
        /// What needs it ("the region header" or "the declared layout").
        what: &'static str,
    },
    /// The first word is not [`MAGIC`].
    #[error(
        "shared region {}: magic {found:#018x}, expected {expected:#018x} (not an lbic region)",
        .path.display()
    )]
    BadMagic {
        /// Region file.
        path: PathBuf,
        /// Word found.
        found: u64,
        /// [`MAGIC`].
        expected: u64,
    },
    /// The format version differs from [`FORMAT_VERSION`].
    #[error(
        "shared region {}: format version {found}, this build reads version {expected}",
        .path.display()
    )]
    Version {
        /// Region file.
        path: PathBuf,
        /// Version found.
        found: u64,
        /// [`FORMAT_VERSION`].
        expected: u64,
    },
    /// The region was created with another layout than the consumer's.
    #[error(
        "shared region {}: layout fingerprint {found:#018x} differs from the consumer's {expected:#018x}: {detail}",
        .path.display()
    )]
    LayoutMismatch {
        /// Region file.
        path: PathBuf,
        /// Fingerprint in the file.
        found: u64,
        /// Fingerprint of the consumer's layout.
        expected: u64,
        /// The first difference (slot count, or a slot's name, type id, words or offset).
        detail: String,
    },
    /// No slot of that name.
    #[error("shared region {}: no slot named '{name}' (slots: {available})", .path.display())]
    UnknownSlot {
        /// Region file.
        path: PathBuf,
        /// Requested name.
        name: String,
        /// Names in the layout, comma-separated.
        available: String,
    },
    /// The slot holds another type than the one requested.
    #[error(
        "shared region {}: slot '{name}' holds {found_type} (type id {found_id}, {found_words} words), not the requested {requested_type} (type id {requested_id}, {requested_words} words)",
        .path.display()
    )]
    WrongType {
        /// Region file.
        path: PathBuf,
        /// Slot name.
        name: String,
        /// Type of the slot in the layout.
        found_type: &'static str,
        /// Its type id.
        found_id: u32,
        /// Its data words.
        found_words: usize,
        /// Requested type.
        requested_type: &'static str,
        /// Its type id.
        requested_id: u32,
        /// Its data words.
        requested_words: usize,
    },
    /// The slot's own words do not hold the declared slot (e.g. a wrong tag).
    #[error("shared region {}: slot '{name}': {cause}", .path.display())]
    Slot {
        /// Region file.
        path: PathBuf,
        /// Slot name.
        name: String,
        /// The slot-level error.
        cause: LayoutError,
    },
    /// A shared-memory name is not a plain name ([`ShmName`]).
    #[error(
        "shared-memory name '{name}': {reason} (a region name is a plain file name in {DEFAULT_DIR}: letters, digits, '.', '_', '-', not starting with '.', at most {MAX_SHM_NAME_BYTES} bytes)"
    )]
    InvalidName {
        /// The name as given.
        name: String,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// A region path that is not a plain name directly in [`DEFAULT_DIR`].
    #[error(
        "shared region {}: regions are created only directly in {DEFAULT_DIR} under a plain name: {reason}",
        .path.display()
    )]
    OutsideShmDir {
        /// The path given.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// The file at the region's path exists and is not an lbic region: it is not replaced.
    #[error(
        "{} exists and is not an lbic shared region ({reason}); refusing to replace it (remove it or choose another name)",
        .path.display()
    )]
    NotARegion {
        /// The existing file.
        path: PathBuf,
        /// Why it is not a region (no magic, too short, a symlink, a directory, ...).
        reason: String,
    },
    /// The layout itself is invalid.
    #[error("layout slot {index} '{name}': {reason}")]
    InvalidLayout {
        /// Position in the layout.
        index: usize,
        /// Slot name.
        name: String,
        /// What is wrong (empty, too long, NUL byte, duplicate).
        reason: &'static str,
    },
}

/// A validated shared-memory region name: a plain file name of `[A-Za-z0-9._-]`, not
/// starting with '.', at most [`MAX_SHM_NAME_BYTES`] bytes (so no '/', no `..`, no
/// absolute path, no hidden or temporary file). Its region file is
/// `DEFAULT_DIR/name` ([`Self::path`]).
///
/// ```
/// use lbic_runtime::shm::ShmName;
/// assert_eq!(ShmName::new("lbic-loop").unwrap().path().to_str(), Some("/dev/shm/lbic-loop"));
/// assert!(ShmName::new("../../tmp/victim.txt").is_err());
/// assert!(ShmName::new("/tmp/victim.txt").is_err());
/// ```
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct ShmName(String);

impl ShmName {
    /// Checks `name` (see the type's doc); the error names the name and the rule.
    pub fn new(name: &str) -> Result<Self, ShmError> {
        let invalid = |reason| ShmError::InvalidName {
            name: name.to_string(),
            reason,
        };
        if name.is_empty() {
            return Err(invalid("empty"));
        }
        if name.len() > MAX_SHM_NAME_BYTES {
            return Err(invalid("too long"));
        }
        if name.contains('/') {
            return Err(invalid("contains '/' (a path, not a name)"));
        }
        if name.starts_with('.') {
            return Err(invalid("starts with '.' (hidden, '.' or '..')"));
        }
        if !name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'_' | b'-'))
        {
            return Err(invalid("contains a character other than A-Z a-z 0-9 . _ -"));
        }
        Ok(Self(name.to_string()))
    }

    /// The name.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The region file, `DEFAULT_DIR/name`.
    pub fn path(&self) -> PathBuf {
        Path::new(DEFAULT_DIR).join(&self.0)
    }
}

impl std::fmt::Display for ShmName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::str::FromStr for ShmName {
    type Err = ShmError;

    /// [`ShmName::new`] (e.g. a clap `value_parser`).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::new(s)
    }
}

impl AsRef<Path> for ShmName {
    /// Only the name; use [`ShmName::path`] for the region file.
    fn as_ref(&self) -> &Path {
        Path::new(&self.0)
    }
}

/// Checks that `path` is `DEFAULT_DIR/<plain name>` and returns the name.
fn region_name_of(path: &Path) -> Result<ShmName, ShmError> {
    let outside = |reason: String| ShmError::OutsideShmDir {
        path: path.to_path_buf(),
        reason,
    };
    let parent = path.parent().unwrap_or(Path::new(""));
    if parent != Path::new(DEFAULT_DIR) {
        return Err(outside(format!(
            "the directory is '{}', not {DEFAULT_DIR}",
            parent.display()
        )));
    }
    let file = path
        .file_name()
        .and_then(|f| f.to_str())
        .ok_or_else(|| outside("no file name".to_string()))?;
    // `Path::parent` / `file_name` normalise away a trailing "/." or "/" and repeated
    // separators: only the exact spelling `DEFAULT_DIR/name` is accepted.
    if Path::new(DEFAULT_DIR).join(file).as_os_str() != path.as_os_str() {
        return Err(outside("not a plain file name".to_string()));
    }
    ShmName::new(file).map_err(|e| outside(e.to_string()))
}

/// Refuses to replace anything at `path` that is not an lbic region: a symlink, a
/// directory or other non-regular file, or a regular file without [`MAGIC`] at its start.
fn check_replaceable(path: &Path) -> Result<(), ShmError> {
    let not_region = |reason: String| ShmError::NotARegion {
        path: path.to_path_buf(),
        reason,
    };
    let meta = match std::fs::symlink_metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(io_err(path, "metadata")(e)),
    };
    let ft = meta.file_type();
    if ft.is_symlink() {
        return Err(not_region("a symbolic link".to_string()));
    }
    if !ft.is_file() {
        return Err(not_region("not a regular file".to_string()));
    }
    let mut head = [0u8; 8];
    let mut f = File::open(path).map_err(io_err(path, "open"))?;
    let mut got = 0;
    while got < head.len() {
        match f.read(&mut head[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(io_err(path, "read")(e)),
        }
    }
    if got < head.len() {
        return Err(not_region(format!("{got} bytes, shorter than the magic")));
    }
    let found = u64::from_le_bytes(head);
    if found != MAGIC {
        return Err(not_region(format!(
            "magic {found:#018x}, expected {MAGIC:#018x}"
        )));
    }
    Ok(())
}

/// Device and inode of the file at `path` (`None` where unknown).
fn file_identity(path: &Path) -> Option<(u64, u64)> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        std::fs::symlink_metadata(path)
            .ok()
            .map(|m| (m.dev(), m.ino()))
    }
    #[cfg(not(unix))]
    {
        let _ = path;
        None
    }
}

type SlotFn = fn(&[AtomicU64], u64) -> Result<(), LayoutError>;

/// One named slot of a [`ShmLayout`].
#[derive(Debug, Clone)]
pub struct SlotSpec {
    name: String,
    type_name: &'static str,
    type_id: u32,
    data_words: usize,
    tag: u64,
    init: SlotFn,
    attach: SlotFn,
}

impl SlotSpec {
    /// A slot named `name` holding `T`.
    pub fn of<T: ShmMessage>(name: impl Into<String>) -> Self {
        let init: SlotFn = |w, tag| SlotView::<T>::init(w, tag).map(drop);
        let attach: SlotFn = |w, tag| SlotView::<T>::attach(w, tag).map(drop);
        Self {
            name: name.into(),
            type_name: T::TYPE_NAME,
            type_id: T::TYPE_ID,
            data_words: T::WORDS,
            tag: layout_tag::<T>(T::TYPE_ID),
            init,
            attach,
        }
    }

    /// Slot name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Name of the value type.
    pub fn type_name(&self) -> &'static str {
        self.type_name
    }

    /// [`ShmMessage::TYPE_ID`] of the value type.
    pub fn type_id(&self) -> u32 {
        self.type_id
    }

    /// [`Words::WORDS`] of the value type.
    pub fn data_words(&self) -> usize {
        self.data_words
    }

    /// The slot tag ([`layout_tag`]).
    pub fn tag(&self) -> u64 {
        self.tag
    }

    /// Words of the slot (seqlock header + data).
    pub fn slot_words(&self) -> usize {
        HEADER_WORDS + self.data_words
    }

    fn name_words(&self) -> [u64; MAX_NAME_BYTES / 8] {
        let mut bytes = [0u8; MAX_NAME_BYTES];
        let n = self.name.len().min(MAX_NAME_BYTES);
        bytes[..n].copy_from_slice(&self.name.as_bytes()[..n]);
        std::array::from_fn(|i| {
            let mut w = [0u8; 8];
            w.copy_from_slice(&bytes[8 * i..8 * i + 8]);
            u64::from_le_bytes(w)
        })
    }
}

/// The ordered list of named slots of a region.
#[derive(Debug, Clone, Default)]
pub struct ShmLayout {
    slots: Vec<SlotSpec>,
}

impl ShmLayout {
    /// An empty layout.
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends a slot named `name` holding `T`.
    pub fn with<T: ShmMessage>(mut self, name: impl Into<String>) -> Self {
        self.slots.push(SlotSpec::of::<T>(name));
        self
    }

    /// The slots in order.
    pub fn slots(&self) -> &[SlotSpec] {
        &self.slots
    }

    /// Checks every name: non-empty, at most [`MAX_NAME_BYTES`] bytes, no NUL, unique.
    pub fn validate(&self) -> Result<(), ShmError> {
        for (index, s) in self.slots.iter().enumerate() {
            let reason = if s.name.is_empty() {
                Some("empty name")
            } else if s.name.len() > MAX_NAME_BYTES {
                Some("name longer than 32 bytes")
            } else if s.name.contains('\0') {
                Some("name contains a NUL byte")
            } else if self.slots[..index].iter().any(|o| o.name == s.name) {
                Some("duplicate name")
            } else {
                None
            };
            if let Some(reason) = reason {
                return Err(ShmError::InvalidLayout {
                    index,
                    name: s.name.clone(),
                    reason,
                });
            }
        }
        Ok(())
    }

    /// Word offset of each slot in the region.
    pub fn offsets_words(&self) -> Vec<usize> {
        let mut at = REGION_HEADER_WORDS + ENTRY_WORDS * self.slots.len();
        self.slots
            .iter()
            .map(|s| {
                at = at.next_multiple_of(SLOT_ALIGN_WORDS);
                let off = at;
                at += s.slot_words();
                off
            })
            .collect()
    }

    /// Length of the region, words.
    pub fn total_words(&self) -> usize {
        let header = REGION_HEADER_WORDS + ENTRY_WORDS * self.slots.len();
        match (self.offsets_words().last(), self.slots.last()) {
            (Some(off), Some(s)) => off + s.slot_words(),
            _ => header,
        }
    }

    /// Length of the region, bytes.
    pub fn total_bytes(&self) -> u64 {
        (self.total_words() * 8) as u64
    }

    /// The directory words (module doc), entry after entry.
    pub fn directory_words(&self) -> Vec<u64> {
        let mut out = Vec::with_capacity(ENTRY_WORDS * self.slots.len());
        for (s, off) in self.slots.iter().zip(self.offsets_words()) {
            out.extend_from_slice(&s.name_words());
            out.extend_from_slice(&[u64::from(s.type_id), s.data_words as u64, s.tag, off as u64]);
        }
        out
    }

    /// FNV-1a 64 over [`FORMAT_VERSION`], the slot count and [`Self::directory_words`].
    pub fn fingerprint(&self) -> u64 {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let mut feed = |w: u64| {
            for b in w.to_le_bytes() {
                h ^= u64::from(b);
                h = h.wrapping_mul(0x0000_0100_0000_01b3);
            }
        };
        feed(FORMAT_VERSION);
        feed(self.slots.len() as u64);
        for w in self.directory_words() {
            feed(w);
        }
        h
    }

    fn index_of(&self, name: &str) -> Option<usize> {
        self.slots.iter().position(|s| s.name == name)
    }

    fn names(&self) -> String {
        let v: Vec<&str> = self.slots.iter().map(|s| s.name.as_str()).collect();
        v.join(", ")
    }
}

fn name_from_words(words: &[u64]) -> String {
    let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(&bytes[..end]).into_owned()
}

/// The first difference between the region's directory and `layout`'s.
fn describe_difference(words: &[AtomicU64], layout: &ShmLayout) -> String {
    let load = |i: usize| words.get(i).map(|w| w.load(Ordering::Relaxed));
    let file_n = load(3).unwrap_or(0);
    let mut parts = Vec::new();
    if file_n != layout.slots.len() as u64 {
        parts.push(format!(
            "the file has {file_n} slots, the consumer declares {}",
            layout.slots.len()
        ));
    }
    let mine = layout.directory_words();
    let common = (file_n as usize).min(layout.slots.len());
    for i in 0..common {
        let base = REGION_HEADER_WORDS + ENTRY_WORDS * i;
        let theirs: Option<Vec<u64>> = (base..base + ENTRY_WORDS).map(load).collect();
        let Some(theirs) = theirs else {
            parts.push(format!(
                "directory entry {i} lies beyond the end of the file"
            ));
            break;
        };
        let m = &mine[ENTRY_WORDS * i..ENTRY_WORDS * (i + 1)];
        if theirs.as_slice() != m {
            let s = &layout.slots[i];
            parts.push(format!(
                "slot {i}: the file has '{}' (type id {}, {} words, offset {}), the consumer expects '{}' ({} type id {}, {} words, offset {})",
                name_from_words(&theirs[..4]),
                theirs[4],
                theirs[5],
                theirs[7],
                s.name,
                s.type_name,
                s.type_id,
                s.data_words,
                m[7],
            ));
            break;
        }
    }
    if parts.is_empty() {
        parts.push("the directories agree (corrupted header?)".to_string());
    }
    parts.join("; ")
}

/// An open shared region: the file's mapping plus its layout. Create it in the producer
/// ([`Self::create`]) or open it in a consumer ([`Self::open`]), then view its slots
/// through [`Self::bus`].
#[derive(Debug)]
pub struct ShmRegion {
    path: PathBuf,
    layout: ShmLayout,
    map: Mapping,
    /// `Some` for a region this process created: it removes its file on drop.
    owner: Option<Owner>,
}

/// What the creator of a region needs to remove its file at the end.
#[derive(Debug)]
struct Owner {
    /// Device and inode of the created file (`None` where unknown): a file renamed over
    /// the path since is another producer's and stays.
    identity: Option<(u64, u64)>,
    /// Keep the file when the region is dropped.
    keep: AtomicBool,
}

impl Drop for ShmRegion {
    fn drop(&mut self) {
        let Some(owner) = &self.owner else {
            return;
        };
        if owner.keep.load(Ordering::Relaxed) {
            return;
        }
        let ours = match owner.identity {
            Some(id) => file_identity(&self.path) == Some(id),
            None => true,
        };
        if ours {
            // Best effort: a drop cannot report; a file already gone is fine.
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

/// A read-write mapping and its bytes as atomic words. The word pointer is taken once,
/// when the mapping is made; afterwards the mapped bytes are reached only through it
/// (never through the `MmapMut`'s byte slices), so every access is a 64-bit atomic one
/// and the words can be shared by `&self` between threads.
#[derive(Debug)]
struct Mapping {
    /// Owns the mapping (unmapped on drop); its bytes are not touched through it.
    _map: MmapMut,
    base: NonNull<AtomicU64>,
    len_words: usize,
}

// SAFETY: `base` points into the mapping owned by `_map` (which is itself Send + Sync)
// and lives exactly as long as it; the memory is only accessed through `&AtomicU64`,
// i.e. atomically, which is sound from any thread.
unsafe impl Send for Mapping {}
// SAFETY: as for Send: shared access hands out only `&[AtomicU64]`.
unsafe impl Sync for Mapping {}

impl Mapping {
    /// Checks that the mapping is 8-byte aligned (page-aligned mappings are) and takes
    /// its word pointer.
    fn new(mut map: MmapMut) -> Result<Self, LayoutError> {
        let words = atomic_words(&mut map)?;
        let len_words = words.len();
        let base = NonNull::from(words).cast::<AtomicU64>();
        Ok(Self {
            _map: map,
            base,
            len_words,
        })
    }

    /// The mapped bytes as atomic words.
    #[inline]
    fn words(&self) -> &[AtomicU64] {
        // SAFETY: `base` is aligned and points to `len_words` words inside the mapping
        // owned by `self._map` (checked by `atomic_words` in `new`; moving the `MmapMut`
        // does not move the mapped memory), which stays mapped while `self` lives. The
        // words are only accessed atomically (see `map_file` for other processes).
        unsafe { std::slice::from_raw_parts(self.base.as_ptr().cast_const(), self.len_words) }
    }
}

fn io_err<'a>(path: &'a Path, op: &'static str) -> impl FnOnce(io::Error) -> ShmError + 'a {
    move |cause| ShmError::Io {
        path: path.to_path_buf(),
        op,
        cause,
    }
}

/// Maps `file` read-write.
fn map_file(path: &Path, file: &File) -> Result<MmapMut, ShmError> {
    // SAFETY: memmap2 requires that the mapped file is not modified or truncated by others
    // while mapped in ways that break Rust's aliasing rules. This module (and any process
    // following the region format) accesses the mapped bytes only through `AtomicU64`
    // operations (`atomic_words`), so concurrent modification by other processes is a
    // well-defined atomic access, not a data race. The residual risk is another process
    // truncating the file while it is mapped: accesses past the new end raise SIGBUS.
    // This module never truncates a mapped file (re-creation writes a new file and renames
    // it over the old one); other programs must not truncate it either.
    unsafe { MmapMut::map_mut(file) }.map_err(io_err(path, "map"))
}

impl ShmRegion {
    /// `DEFAULT_DIR/name`, e.g. `/dev/shm/lbic-loop`, without checking `name`: a name
    /// that is not a plain name ([`ShmName`]) gives a path that [`Self::create`] refuses
    /// (prefer [`ShmName::path`], which cannot fail later).
    pub fn default_path(name: &str) -> PathBuf {
        Path::new(DEFAULT_DIR).join(name)
    }

    /// Creates (or replaces) the region `DEFAULT_DIR/name` with `layout`
    /// ([`Self::create`] on [`ShmName::path`]).
    pub fn create_named(name: &ShmName, layout: &ShmLayout) -> Result<Self, ShmError> {
        Self::create(name.path(), layout)
    }

    /// Opens the existing region `DEFAULT_DIR/name` ([`Self::open`] on [`ShmName::path`]).
    pub fn open_named(name: &ShmName, layout: &ShmLayout) -> Result<Self, ShmError> {
        Self::open(name.path(), layout)
    }

    /// Creates (or replaces) the region at `path` with `layout`: writes a new file next to
    /// `path`, initialises every slot ([`SlotView::init`], empty), stores the magic last
    /// and renames the file over `path`.
    ///
    /// `path` must be `DEFAULT_DIR/<name>` with a plain [`ShmName`] (else
    /// [`ShmError::OutsideShmDir`], nothing written); an existing file there is replaced
    /// only when it is an lbic region (else [`ShmError::NotARegion`], the file untouched).
    /// The region removes its file when dropped unless [`Self::set_keep`] says otherwise.
    pub fn create(path: impl AsRef<Path>, layout: &ShmLayout) -> Result<Self, ShmError> {
        let path = path.as_ref().to_path_buf();
        layout.validate()?;
        let name = region_name_of(&path)?;
        check_replaceable(&path)?;
        static COUNTER: AtomicU64 = AtomicU64::new(0);
        let tmp = path.with_file_name(format!(
            ".{name}.{}.{}.tmp",
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        let result = Self::create_at(&tmp, layout).and_then(|map| {
            // Re-checked just before the rename: the window for a foreign file to appear
            // is the region's initialisation only.
            check_replaceable(&path)?;
            std::fs::rename(&tmp, &path).map_err(io_err(&path, "rename"))?;
            Ok(map)
        });
        match result {
            Ok(map) => Ok(Self {
                owner: Some(Owner {
                    identity: file_identity(&path),
                    keep: AtomicBool::new(false),
                }),
                path,
                layout: layout.clone(),
                map,
            }),
            Err(e) => {
                // Best effort: the temporary file is useless after a failure.
                let _ = std::fs::remove_file(&tmp);
                Err(e)
            }
        }
    }

    /// Whether the file is kept when this region (the one that created it) is dropped;
    /// default `false` (removed). No effect on a region attached with [`Self::open`].
    pub fn set_keep(&self, keep: bool) {
        if let Some(o) = &self.owner {
            o.keep.store(keep, Ordering::Relaxed);
        }
    }

    /// True when dropping this region leaves its file in place (attached with
    /// [`Self::open`], or created and asked to keep it).
    pub fn keeps_file(&self) -> bool {
        self.owner
            .as_ref()
            .is_none_or(|o| o.keep.load(Ordering::Relaxed))
    }

    /// True when this process created the region ([`Self::create`]).
    pub fn is_owner(&self) -> bool {
        self.owner.is_some()
    }

    fn create_at(tmp: &Path, layout: &ShmLayout) -> Result<Mapping, ShmError> {
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .create_new(true)
            .open(tmp)
            .map_err(io_err(tmp, "create"))?;
        file.set_len(layout.total_bytes())
            .map_err(io_err(tmp, "set_len"))?;
        let map = Mapping::new(map_file(tmp, &file)?).map_err(|cause| ShmError::Slot {
            path: tmp.to_path_buf(),
            name: "(whole region)".to_string(),
            cause,
        })?;
        let words = map.words();
        let dir = layout.directory_words();
        for (w, v) in words[REGION_HEADER_WORDS..].iter().zip(&dir) {
            w.store(*v, Ordering::Relaxed);
        }
        words[1].store(FORMAT_VERSION, Ordering::Relaxed);
        words[2].store(layout.fingerprint(), Ordering::Relaxed);
        words[3].store(layout.slots.len() as u64, Ordering::Relaxed);
        words[4].store(layout.total_bytes(), Ordering::Relaxed);
        for (s, off) in layout.slots.iter().zip(layout.offsets_words()) {
            (s.init)(&words[off..off + s.slot_words()], s.tag).map_err(|cause| ShmError::Slot {
                path: tmp.to_path_buf(),
                name: s.name.clone(),
                cause,
            })?;
        }
        words[0].store(MAGIC, Ordering::Release);
        Ok(map)
    }

    /// Opens the existing region at `path`, checks its header against `layout` (length,
    /// magic, version, fingerprint) and every slot's tag ([`SlotView::attach`]). Never
    /// writes: values published before stay.
    pub fn open(path: impl AsRef<Path>, layout: &ShmLayout) -> Result<Self, ShmError> {
        let path = path.as_ref().to_path_buf();
        layout.validate()?;
        let file = match OpenOptions::new().read(true).write(true).open(&path) {
            Ok(f) => f,
            Err(e) if e.kind() == io::ErrorKind::NotFound => {
                return Err(ShmError::Missing { path });
            }
            Err(e) => return Err(io_err(&path, "open")(e)),
        };
        let len_bytes = file.metadata().map_err(io_err(&path, "metadata"))?.len();
        let header_bytes = (REGION_HEADER_WORDS * 8) as u64;
        if len_bytes < header_bytes {
            return Err(ShmError::TooShort {
                path,
                len_bytes,
                need_bytes: header_bytes,
                what: "the region header",
            });
        }
        let map = Mapping::new(map_file(&path, &file)?).map_err(|cause| ShmError::Slot {
            path: path.clone(),
            name: "(whole region)".to_string(),
            cause,
        })?;
        let words = map.words();
        // Acquire pairs with the producer's Release store of the magic: the directory and
        // the initialised slots are visible once the magic is.
        let magic = words[0].load(Ordering::Acquire);
        if magic != MAGIC {
            return Err(ShmError::BadMagic {
                path,
                found: magic,
                expected: MAGIC,
            });
        }
        let version = words[1].load(Ordering::Relaxed);
        if version != FORMAT_VERSION {
            return Err(ShmError::Version {
                path,
                found: version,
                expected: FORMAT_VERSION,
            });
        }
        let found = words[2].load(Ordering::Relaxed);
        let expected = layout.fingerprint();
        if found != expected || words[3].load(Ordering::Relaxed) != layout.slots.len() as u64 {
            return Err(ShmError::LayoutMismatch {
                detail: describe_difference(words, layout),
                path,
                found,
                expected,
            });
        }
        if len_bytes < layout.total_bytes() {
            return Err(ShmError::TooShort {
                path,
                len_bytes,
                need_bytes: layout.total_bytes(),
                what: "the declared layout",
            });
        }
        for (s, off) in layout.slots.iter().zip(layout.offsets_words()) {
            (s.attach)(&words[off..off + s.slot_words()], s.tag).map_err(|cause| {
                ShmError::Slot {
                    path: path.clone(),
                    name: s.name.clone(),
                    cause,
                }
            })?;
        }
        Ok(Self {
            path,
            layout: layout.clone(),
            map,
            owner: None,
        })
    }

    /// The region file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The layout the region was created or opened with.
    pub fn layout(&self) -> &ShmLayout {
        &self.layout
    }

    /// The slots, borrowing the region (views cannot outlive the mapping). The bus is
    /// `Copy` and `Sync`: hand it (or its views) to scoped threads. To own the slots
    /// instead (threads that are not scoped, the loop's [`crate::messages::Bus`]), put the
    /// region in an `Arc` and use [`crate::messages::Bus::from_shm`] or
    /// [`crate::slot::Slot::from_shm`]. (Never fails; the `Result` is kept for callers.)
    pub fn bus(&self) -> Result<ShmBus<'_>, ShmError> {
        Ok(ShmBus {
            path: &self.path,
            layout: &self.layout,
            words: self.map.words(),
        })
    }

    /// The mapped region as atomic words (the whole file).
    #[inline]
    pub(crate) fn words(&self) -> &[AtomicU64] {
        self.map.words()
    }
}

/// The slots of a mapped [`ShmRegion`], viewed as atomic words.
#[derive(Clone, Copy)]
pub struct ShmBus<'a> {
    path: &'a Path,
    layout: &'a ShmLayout,
    words: &'a [AtomicU64],
}

impl std::fmt::Debug for ShmBus<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ShmBus")
            .field("path", &self.path)
            .field("slots", &self.layout.names())
            .finish()
    }
}

impl<'a> ShmBus<'a> {
    /// The typed view of the slot `name`; errors if no slot has that name or it holds
    /// another type (type id or word count differ from `T`'s).
    pub fn slot<T: ShmMessage>(&self, name: &str) -> Result<SlotView<'a, T>, ShmError> {
        let range = self.slot_range::<T>(name)?;
        SlotView::attach(&self.words[range], layout_tag::<T>(T::TYPE_ID)).map_err(|cause| {
            ShmError::Slot {
                path: self.path.to_path_buf(),
                name: name.to_string(),
                cause,
            }
        })
    }

    /// The word range of the slot `name` holding `T` in the region, checked like
    /// [`Self::slot`] (name, type, bounds and the slot's tag).
    pub(crate) fn slot_range<T: ShmMessage>(
        &self,
        name: &str,
    ) -> Result<std::ops::Range<usize>, ShmError> {
        let i = self
            .layout
            .index_of(name)
            .ok_or_else(|| ShmError::UnknownSlot {
                path: self.path.to_path_buf(),
                name: name.to_string(),
                available: self.layout.names(),
            })?;
        let s = &self.layout.slots[i];
        if s.type_id != T::TYPE_ID || s.data_words != T::WORDS {
            return Err(ShmError::WrongType {
                path: self.path.to_path_buf(),
                name: name.to_string(),
                found_type: s.type_name,
                found_id: s.type_id,
                found_words: s.data_words,
                requested_type: T::TYPE_NAME,
                requested_id: T::TYPE_ID,
                requested_words: T::WORDS,
            });
        }
        let off = self.layout.offsets_words()[i];
        let slot_err = |cause| ShmError::Slot {
            path: self.path.to_path_buf(),
            name: name.to_string(),
            cause,
        };
        let range = off..off + s.slot_words();
        let words = self
            .words
            .get(range.clone())
            .ok_or(LayoutError::TooShort {
                need: range.end,
                have: self.words.len(),
            })
            .map_err(slot_err)?;
        SlotView::<T>::attach(words, layout_tag::<T>(T::TYPE_ID)).map_err(slot_err)?;
        Ok(range)
    }
}

// The words of a mapped region, for the owned slots that live in it. The owner is the
// `Arc<ShmRegion>` itself (boxed as the trait object), so that `Slot::shm_region` can hand
// the same `Arc` back.
impl SharedWords for Arc<ShmRegion> {
    #[inline]
    fn words(&self) -> &[AtomicU64] {
        ShmRegion::words(self)
    }

    fn as_any(&self) -> &dyn Any {
        self
    }
}

impl<T: ShmMessage> Slot<T> {
    /// The slot `name` of a mapped shared region (created or opened by this process),
    /// holding `T`: reads and writes go straight to the mapped file, so every process
    /// mapping it sees them. The slot keeps the region mapped while it (or a clone)
    /// lives. Errors as [`ShmBus::slot`]: unknown name, another type, or a slot whose tag
    /// does not match.
    pub fn from_shm(region: &Arc<ShmRegion>, name: &str) -> Result<Self, ShmError> {
        let range = region.bus()?.slot_range::<T>(name)?;
        Ok(Self::over_shared(Arc::new(Arc::clone(region)), range))
    }
}

impl<T> Slot<T> {
    /// The shared region the slot lives in (`None`: heap storage).
    pub fn shm_region(&self) -> Option<&Arc<ShmRegion>> {
        self.shared_owner()?
            .as_any()
            .downcast_ref::<Arc<ShmRegion>>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::{CommandMsg, Measurement, ObservationMsg};

    #[test]
    fn layout_offsets_are_aligned_and_disjoint() {
        let l = ShmLayout::loop_layout();
        l.validate().unwrap();
        let offs = l.offsets_words();
        assert_eq!(offs[0], REGION_HEADER_WORDS + ENTRY_WORDS * 6);
        for (i, (s, off)) in l.slots().iter().zip(&offs).enumerate() {
            assert_eq!(off % SLOT_ALIGN_WORDS, 0);
            if let Some(next) = offs.get(i + 1) {
                assert!(off + s.slot_words() <= *next);
            }
        }
        assert_eq!(
            l.total_words(),
            offs[5] + l.slots()[5].slot_words(),
            "region ends with the last slot"
        );
        assert_eq!(name_from_words(&l.slots()[3].name_words()), "feedforward");
    }

    #[test]
    fn fingerprint_covers_names_types_and_order() {
        let a = ShmLayout::new()
            .with::<Measurement>("m")
            .with::<CommandMsg>("c");
        let renamed = ShmLayout::new()
            .with::<Measurement>("n")
            .with::<CommandMsg>("c");
        let retyped = ShmLayout::new()
            .with::<ObservationMsg>("m")
            .with::<CommandMsg>("c");
        let swapped = ShmLayout::new()
            .with::<CommandMsg>("c")
            .with::<Measurement>("m");
        let f = a.fingerprint();
        assert_eq!(f, a.clone().fingerprint());
        for other in [&renamed, &retyped, &swapped] {
            assert_ne!(f, other.fingerprint());
        }
    }

    #[test]
    fn invalid_names_are_refused() {
        let long = "x".repeat(MAX_NAME_BYTES + 1);
        for (layout, reason) in [
            (ShmLayout::new().with::<Measurement>(""), "empty name"),
            (ShmLayout::new().with::<Measurement>(long), "name longer"),
            (ShmLayout::new().with::<Measurement>("a\0b"), "NUL"),
            (
                ShmLayout::new()
                    .with::<Measurement>("a")
                    .with::<CommandMsg>("a"),
                "duplicate",
            ),
        ] {
            let e = layout.validate().unwrap_err();
            assert!(e.to_string().contains(reason), "{e}");
        }
        assert!(
            ShmLayout::new()
                .with::<Measurement>("x".repeat(MAX_NAME_BYTES))
                .validate()
                .is_ok()
        );
    }
}
