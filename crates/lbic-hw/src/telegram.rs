//! The two Pamy2 UDP telegrams, byte for byte (layouts and origin: `docs/hardware.md`).
//!
//! Datagrams are the robot controller's raw structures: little-endian, no padding, no
//! message id, no checksum. The command (client to robot) is [`COMMAND_LEN`] = 92 bytes,
//! the reply (robot to client) [`REPLY_LEN`] = 460 bytes. Decoding checks the length
//! first and refuses anything else with a [`TelegramError`].
//!
//! Pressures travel in bar; `lbic` works in the robot's integer pressure units `p`,
//! `bar = 0.0002 p - 1.7888` ([`units_to_bar`], [`bar_to_units`]); the robot accepts
//! [`MIN_BAR`]..[`MAX_BAR`] (0.2-4.0 bar, i.e. 9944-28944 units).
//!
//! [`CommandEncoder`] is the only way the driver builds a command: it clamps every muscle
//! into its configured limits (and the bar window) before encoding, so that no telegram it
//! emits carries a pressure outside them.

use lbic_core::NUM_DOFS;

/// Length of a command telegram, bytes.
pub const COMMAND_LEN: usize = 92;
/// Length of a reply telegram, bytes.
pub const REPLY_LEN: usize = 460;
/// Smallest pressure the robot accepts, bar.
pub const MIN_BAR: f64 = 0.2;
/// Largest pressure the robot accepts, bar.
pub const MAX_BAR: f64 = 4.0;
/// Slope of the unit conversion, bar per pressure unit.
pub const BAR_PER_UNIT: f64 = 0.0002;
/// Offset of the unit conversion, bar.
pub const BAR_OFFSET: f64 = -1.7888;
/// Value of the command's `connection` word that keeps the connection open.
pub const CONNECTION_OPEN: u16 = 1;
/// Value of the command's `control` word that selects pressure control.
pub const CONTROL_PRESSURE: u16 = 1;

/// Byte offset of DoF `d`'s block in the command (5 x f32 each).
pub const fn command_joint_offset(d: usize) -> usize {
    12 + 20 * d
}
/// Byte offset of DoF `d`'s echoed set points in the reply (5 x f32 each).
pub const fn reply_set_point_offset(d: usize) -> usize {
    44 + 20 * d
}
/// Byte offset of DoF `d`'s measurements in the reply (32 bytes each).
pub const fn reply_joint_offset(d: usize) -> usize {
    124 + 32 * d
}
/// Byte offset of the 48 PID settings (f32) in the reply.
pub const REPLY_PID_OFFSET: usize = 252;
/// Number of f32 PID settings in the reply.
pub const REPLY_PID_COUNT: usize = 48;
/// Byte offset of the supply pressure (f32, bar) in the reply.
pub const REPLY_SUPPLY_OFFSET: usize = 444;
/// Byte offset of the ring pressure (f32, bar) in the reply.
pub const REPLY_RING_OFFSET: usize = 448;
/// Byte offset of the system error word (u32) in the reply.
pub const REPLY_SYSTEM_ERRORS_OFFSET: usize = 452;
/// Byte offset of the I/O hardware error word (u32) in the reply.
pub const REPLY_IO_ERRORS_OFFSET: usize = 456;

/// Robot pressure units to bar: `bar = 0.0002 p - 1.7888`.
pub fn units_to_bar(p: f64) -> f64 {
    BAR_PER_UNIT * p + BAR_OFFSET
}

/// Bar to robot pressure units, the inverse of [`units_to_bar`].
pub fn bar_to_units(bar: f64) -> f64 {
    (bar - BAR_OFFSET) / BAR_PER_UNIT
}

/// Why a datagram could not be decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TelegramError {
    /// The datagram does not have the telegram's length.
    #[error("{telegram} telegram must be {expected} bytes, got {got}")]
    WrongLength {
        /// Which telegram was expected ("command" or "reply").
        telegram: &'static str,
        /// Its length, bytes.
        expected: usize,
        /// The datagram's length, bytes.
        got: usize,
    },
}

/// One DoF's block of the command, as on the wire (only the two pressures are used by
/// the robot in pressure control; the other fields are sent as 0).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointControl {
    /// Angle set point, deg (unused in pressure control).
    pub angle: f32,
    /// Agonist valve set point (unused).
    pub valve_ago: f32,
    /// Agonist pressure set point, bar.
    pub pressure_ago_bar: f32,
    /// Antagonist valve set point (unused).
    pub valve_ant: f32,
    /// Antagonist pressure set point, bar.
    pub pressure_ant_bar: f32,
}

/// The 92-byte command telegram.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Command {
    /// Telegram counter, +1 per send, wraps at 65536.
    pub counter: u16,
    /// 1 keeps the connection open.
    pub connection: u16,
    /// 1 selects pressure control.
    pub control: u16,
    /// Reserved, 0.
    pub reserve: u16,
    /// Client time stamp, microseconds (truncated to 32 bits).
    pub client_time_us: u32,
    /// Per-DoF set points, in wire order (DoF0..DoF3).
    pub joints: [JointControl; NUM_DOFS],
}

/// One DoF's measurements in the reply.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointData {
    /// Error word of the joint (0: no error).
    pub error_word: u32,
    /// Raw encoder count.
    pub encoder: i32,
    /// Joint angle in the robot's own convention, deg.
    pub angle_deg: f32,
    /// Joint speed in the robot's own convention, deg/s.
    pub speed_degps: f32,
    /// Measured agonist pressure, bar.
    pub pressure_ago_bar: f32,
    /// Agonist valve.
    pub valve_ago: f32,
    /// Measured antagonist pressure, bar.
    pub pressure_ant_bar: f32,
    /// Antagonist valve.
    pub valve_ant: f32,
}

/// The 460-byte reply telegram.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reply {
    /// Index of the robot's control task cycle.
    pub control_task_index: u32,
    /// Index of the set-point cycle.
    pub set_point_cycle_index: u32,
    /// Index of the UDP telegram.
    pub telegram_index: u32,
    /// `not_close_srv` word.
    pub not_close_srv: u32,
    /// Robot time the reply was sent, microseconds.
    pub send_time_us: u32,
    /// Robot time the last command was received, microseconds.
    pub last_receive_time_us: u32,
    /// Time of the sensor data, microseconds.
    pub sensor_time_us: u32,
    /// Time of the actuator data, microseconds.
    pub actuator_time_us: u32,
    /// Time of the set points, microseconds.
    pub set_point_time_us: u32,
    /// Operation word.
    pub operation: u16,
    /// Control word.
    pub control: u16,
    /// Pressure mode word.
    pub pressure_mode: u16,
    /// Non-zero while the quick-stop button is pushed.
    pub quick_stop: u16,
    /// Echoed set points per DoF (same layout as the command's blocks).
    pub set_points: [JointControl; NUM_DOFS],
    /// Measurements per DoF.
    pub joints: [JointData; NUM_DOFS],
    /// PID settings of the robot's controller (48 values).
    pub pid: [f32; REPLY_PID_COUNT],
    /// Supply pressure, bar.
    pub supply_bar: f32,
    /// Ring pressure, bar.
    pub ring_bar: f32,
    /// System error word (0: no error).
    pub system_errors: u32,
    /// I/O hardware error word (0: no error).
    pub io_errors: u32,
}

impl Default for Reply {
    fn default() -> Self {
        Self {
            control_task_index: 0,
            set_point_cycle_index: 0,
            telegram_index: 0,
            not_close_srv: 0,
            send_time_us: 0,
            last_receive_time_us: 0,
            sensor_time_us: 0,
            actuator_time_us: 0,
            set_point_time_us: 0,
            operation: 0,
            control: 0,
            pressure_mode: 0,
            quick_stop: 0,
            set_points: [JointControl::default(); NUM_DOFS],
            joints: [JointData::default(); NUM_DOFS],
            pid: [0.0; REPLY_PID_COUNT],
            supply_bar: 0.0,
            ring_bar: 0.0,
            system_errors: 0,
            io_errors: 0,
        }
    }
}

/// Little-endian writer over a fixed buffer (offsets are compile-time layout facts, so
/// every write is in bounds; the tests check each offset).
struct Writer<'a> {
    buf: &'a mut [u8],
    pos: usize,
}

impl Writer<'_> {
    fn put(&mut self, bytes: &[u8]) {
        self.buf[self.pos..self.pos + bytes.len()].copy_from_slice(bytes);
        self.pos += bytes.len();
    }
    fn u16(&mut self, v: u16) {
        self.put(&v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.put(&v.to_le_bytes());
    }
    fn i32(&mut self, v: i32) {
        self.put(&v.to_le_bytes());
    }
    fn f32(&mut self, v: f32) {
        self.put(&v.to_le_bytes());
    }
    fn joint_control(&mut self, j: &JointControl) {
        self.f32(j.angle);
        self.f32(j.valve_ago);
        self.f32(j.pressure_ago_bar);
        self.f32(j.valve_ant);
        self.f32(j.pressure_ant_bar);
    }
}

/// Little-endian reader over a buffer whose length was checked.
struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0u8; N];
        out.copy_from_slice(&self.buf[self.pos..self.pos + N]);
        self.pos += N;
        out
    }
    fn u16(&mut self) -> u16 {
        u16::from_le_bytes(self.take())
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn i32(&mut self) -> i32 {
        i32::from_le_bytes(self.take())
    }
    fn f32(&mut self) -> f32 {
        f32::from_le_bytes(self.take())
    }
    fn joint_control(&mut self) -> JointControl {
        JointControl {
            angle: self.f32(),
            valve_ago: self.f32(),
            pressure_ago_bar: self.f32(),
            valve_ant: self.f32(),
            pressure_ant_bar: self.f32(),
        }
    }
}

fn check_len(telegram: &'static str, expected: usize, got: usize) -> Result<(), TelegramError> {
    if got == expected {
        Ok(())
    } else {
        Err(TelegramError::WrongLength {
            telegram,
            expected,
            got,
        })
    }
}

impl Command {
    /// The 92 bytes of the telegram.
    pub fn encode(&self) -> [u8; COMMAND_LEN] {
        let mut buf = [0u8; COMMAND_LEN];
        let mut w = Writer {
            buf: &mut buf,
            pos: 0,
        };
        w.u16(self.counter);
        w.u16(self.connection);
        w.u16(self.control);
        w.u16(self.reserve);
        w.u32(self.client_time_us);
        for j in &self.joints {
            w.joint_control(j);
        }
        debug_assert_eq!(w.pos, COMMAND_LEN);
        buf
    }

    /// Decodes a datagram; anything but 92 bytes is refused.
    pub fn decode(bytes: &[u8]) -> Result<Self, TelegramError> {
        check_len("command", COMMAND_LEN, bytes.len())?;
        let mut r = Reader { buf: bytes, pos: 0 };
        let counter = r.u16();
        let connection = r.u16();
        let control = r.u16();
        let reserve = r.u16();
        let client_time_us = r.u32();
        let joints = std::array::from_fn(|_| r.joint_control());
        Ok(Self {
            counter,
            connection,
            control,
            reserve,
            client_time_us,
            joints,
        })
    }
}

impl Reply {
    /// The 460 bytes of the telegram.
    pub fn encode(&self) -> [u8; REPLY_LEN] {
        let mut buf = [0u8; REPLY_LEN];
        let mut w = Writer {
            buf: &mut buf,
            pos: 0,
        };
        for v in [
            self.control_task_index,
            self.set_point_cycle_index,
            self.telegram_index,
            self.not_close_srv,
            self.send_time_us,
            self.last_receive_time_us,
            self.sensor_time_us,
            self.actuator_time_us,
            self.set_point_time_us,
        ] {
            w.u32(v);
        }
        for v in [
            self.operation,
            self.control,
            self.pressure_mode,
            self.quick_stop,
        ] {
            w.u16(v);
        }
        for s in &self.set_points {
            w.joint_control(s);
        }
        for j in &self.joints {
            w.u32(j.error_word);
            w.i32(j.encoder);
            w.f32(j.angle_deg);
            w.f32(j.speed_degps);
            w.f32(j.pressure_ago_bar);
            w.f32(j.valve_ago);
            w.f32(j.pressure_ant_bar);
            w.f32(j.valve_ant);
        }
        for &p in &self.pid {
            w.f32(p);
        }
        w.f32(self.supply_bar);
        w.f32(self.ring_bar);
        w.u32(self.system_errors);
        w.u32(self.io_errors);
        debug_assert_eq!(w.pos, REPLY_LEN);
        buf
    }

    /// Decodes a datagram; anything but 460 bytes is refused.
    pub fn decode(bytes: &[u8]) -> Result<Self, TelegramError> {
        check_len("reply", REPLY_LEN, bytes.len())?;
        let mut r = Reader { buf: bytes, pos: 0 };
        let control_task_index = r.u32();
        let set_point_cycle_index = r.u32();
        let telegram_index = r.u32();
        let not_close_srv = r.u32();
        let send_time_us = r.u32();
        let last_receive_time_us = r.u32();
        let sensor_time_us = r.u32();
        let actuator_time_us = r.u32();
        let set_point_time_us = r.u32();
        let operation = r.u16();
        let control = r.u16();
        let pressure_mode = r.u16();
        let quick_stop = r.u16();
        let set_points = std::array::from_fn(|_| r.joint_control());
        let joints = std::array::from_fn(|_| JointData {
            error_word: r.u32(),
            encoder: r.i32(),
            angle_deg: r.f32(),
            speed_degps: r.f32(),
            pressure_ago_bar: r.f32(),
            valve_ago: r.f32(),
            pressure_ant_bar: r.f32(),
            valve_ant: r.f32(),
        });
        let pid = std::array::from_fn(|_| r.f32());
        let supply_bar = r.f32();
        let ring_bar = r.f32();
        let system_errors = r.u32();
        let io_errors = r.u32();
        Ok(Self {
            control_task_index,
            set_point_cycle_index,
            telegram_index,
            not_close_srv,
            send_time_us,
            last_receive_time_us,
            sensor_time_us,
            actuator_time_us,
            set_point_time_us,
            operation,
            control,
            pressure_mode,
            quick_stop,
            set_points,
            joints,
            pid,
            supply_bar,
            ring_bar,
            system_errors,
            io_errors,
        })
    }
}

/// Per-muscle limits of the telegram fields, bar, in wire order (`[agonist field,
/// antagonist field]` of each DoF's block), each already inside [`MIN_BAR`]..[`MAX_BAR`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WireLimits {
    /// Smallest value per DoF and field, bar (as f32, the wire's precision).
    pub min_bar: [[f32; 2]; NUM_DOFS],
    /// Largest value per DoF and field, bar (as f32).
    pub max_bar: [[f32; 2]; NUM_DOFS],
}

impl WireLimits {
    /// Limits from per-field limits in pressure units, intersected with the robot's
    /// 0.2-4.0 bar window. The caller validates that `min <= max`.
    pub fn from_units(min_units: [[f64; 2]; NUM_DOFS], max_units: [[f64; 2]; NUM_DOFS]) -> Self {
        let to = |u: f64| units_to_bar(u).clamp(MIN_BAR, MAX_BAR) as f32;
        Self {
            min_bar: min_units.map(|m| m.map(to)),
            max_bar: max_units.map(|m| m.map(to)),
        }
    }

    /// Clamps one field's value; NaN maps to the field's minimum.
    pub fn clamp(&self, dof: usize, field: usize, bar: f64) -> f32 {
        let (lo, hi) = (self.min_bar[dof][field], self.max_bar[dof][field]);
        if bar.is_nan() {
            return lo;
        }
        let v = (bar as f32).clamp(lo, hi);
        // `as f32` of an f64 beyond f32's range gives +-inf, which clamp handles.
        if v.is_nan() { lo } else { v }
    }

    /// The minimum pressures of every field, bar.
    pub fn minimum(&self) -> [[f32; 2]; NUM_DOFS] {
        self.min_bar
    }
}

/// Builds command telegrams: keeps the counter (+1 per telegram, wrapping) and clamps
/// every pressure into the [`WireLimits`].
#[derive(Debug, Clone)]
pub struct CommandEncoder {
    limits: WireLimits,
    counter: u16,
}

impl CommandEncoder {
    /// An encoder whose first telegram carries counter 1.
    pub fn new(limits: WireLimits) -> Self {
        Self { limits, counter: 0 }
    }

    /// The limits it enforces.
    pub fn limits(&self) -> &WireLimits {
        &self.limits
    }

    /// The command for wire-order pressures `bar[d] = [agonist field, antagonist field]`,
    /// each clamped into its limits (NaN to its minimum), stamped with `client_time_us`.
    pub fn command(&mut self, bar: &[[f64; 2]; NUM_DOFS], client_time_us: u32) -> Command {
        self.counter = self.counter.wrapping_add(1);
        let mut joints = [JointControl::default(); NUM_DOFS];
        for d in 0..NUM_DOFS {
            joints[d].pressure_ago_bar = self.limits.clamp(d, 0, bar[d][0]);
            joints[d].pressure_ant_bar = self.limits.clamp(d, 1, bar[d][1]);
        }
        Command {
            counter: self.counter,
            connection: CONNECTION_OPEN,
            control: CONTROL_PRESSURE,
            reserve: 0,
            client_time_us,
            joints,
        }
    }

    /// [`command`](Self::command), encoded.
    pub fn encode(&mut self, bar: &[[f64; 2]; NUM_DOFS], client_time_us: u32) -> [u8; COMMAND_LEN] {
        self.command(bar, client_time_us).encode()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

    fn runner(seed: u8, cases: u32) -> TestRunner {
        let cfg = Config {
            cases,
            failure_persistence: None,
            ..Config::default()
        };
        TestRunner::new_with_rng(cfg, TestRng::from_seed(RngAlgorithm::ChaCha, &[seed; 32]))
    }

    fn le_u16(b: &[u8], at: usize) -> u16 {
        u16::from_le_bytes([b[at], b[at + 1]])
    }
    fn le_u32(b: &[u8], at: usize) -> u32 {
        u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
    }
    fn le_f32(b: &[u8], at: usize) -> f32 {
        f32::from_bits(le_u32(b, at))
    }

    /// Every value distinct, so that a field written at the wrong offset shows.
    fn sample_command() -> Command {
        let mut c = Command {
            counter: 0xA1B2,
            connection: 1,
            control: 1,
            reserve: 0x0304,
            client_time_us: 0xDEAD_BEEF,
            joints: [JointControl::default(); NUM_DOFS],
        };
        for d in 0..NUM_DOFS {
            let b = 10.0 * d as f32;
            c.joints[d] = JointControl {
                angle: b + 1.5,
                valve_ago: b + 2.5,
                pressure_ago_bar: b + 3.5,
                valve_ant: b + 4.5,
                pressure_ant_bar: b + 5.5,
            };
        }
        c
    }

    fn sample_reply() -> Reply {
        let mut r = Reply {
            control_task_index: 0x0101_0101,
            set_point_cycle_index: 0x0202_0202,
            telegram_index: 0x0303_0303,
            not_close_srv: 0x0404_0404,
            send_time_us: 0x0505_0505,
            last_receive_time_us: 0x0606_0606,
            sensor_time_us: 0x0707_0707,
            actuator_time_us: 0x0808_0808,
            set_point_time_us: 0x0909_0909,
            operation: 0x0A0A,
            control: 0x0B0B,
            pressure_mode: 0x0C0C,
            quick_stop: 0x0D0D,
            supply_bar: 6.25,
            ring_bar: 5.75,
            system_errors: 0x1111_2222,
            io_errors: 0x3333_4444,
            ..Reply::default()
        };
        for d in 0..NUM_DOFS {
            let b = 100.0 * d as f32;
            r.set_points[d] = JointControl {
                angle: b + 0.25,
                valve_ago: b + 0.5,
                pressure_ago_bar: b + 0.75,
                valve_ant: b + 1.25,
                pressure_ant_bar: b + 1.5,
            };
            r.joints[d] = JointData {
                error_word: 0xE000_0000 + d as u32,
                encoder: -1000 - d as i32,
                angle_deg: b + 11.0,
                speed_degps: b + 12.0,
                pressure_ago_bar: b + 13.0,
                valve_ago: b + 14.0,
                pressure_ant_bar: b + 15.0,
                valve_ant: b + 16.0,
            };
        }
        for (i, p) in r.pid.iter_mut().enumerate() {
            *p = 1000.0 + i as f32;
        }
        r
    }

    #[test]
    fn command_fields_sit_at_their_offsets() {
        let c = sample_command();
        let b = c.encode();
        assert_eq!(b.len(), 92);
        assert_eq!(&b[0..2], &[0xB2, 0xA1], "counter little-endian at 0");
        assert_eq!(le_u16(&b, 2), 1, "connection at 2");
        assert_eq!(le_u16(&b, 4), 1, "control at 4");
        assert_eq!(le_u16(&b, 6), 0x0304, "reserve at 6");
        assert_eq!(&b[8..12], &[0xEF, 0xBE, 0xAD, 0xDE], "client time at 8");
        for d in 0..NUM_DOFS {
            let o = 12 + 20 * d;
            assert_eq!(command_joint_offset(d), o);
            let base = 10.0 * d as f32;
            assert_eq!(le_f32(&b, o), base + 1.5, "DoF{d} angle");
            assert_eq!(le_f32(&b, o + 4), base + 2.5, "DoF{d} agonist valve");
            assert_eq!(le_f32(&b, o + 8), base + 3.5, "DoF{d} agonist pressure");
            assert_eq!(le_f32(&b, o + 12), base + 4.5, "DoF{d} antagonist valve");
            assert_eq!(le_f32(&b, o + 16), base + 5.5, "DoF{d} antagonist pressure");
        }
        // 1.5 f32 is 0x3FC00000: the exact bytes of DoF0's angle.
        assert_eq!(&b[12..16], &[0x00, 0x00, 0xC0, 0x3F]);
        assert_eq!(Command::decode(&b), Ok(c));
    }

    #[test]
    fn reply_fields_sit_at_their_offsets() {
        let r = sample_reply();
        let b = r.encode();
        assert_eq!(b.len(), 460);
        for (i, v) in [
            0x0101_0101u32,
            0x0202_0202,
            0x0303_0303,
            0x0404_0404,
            0x0505_0505,
            0x0606_0606,
            0x0707_0707,
            0x0808_0808,
            0x0909_0909,
        ]
        .into_iter()
        .enumerate()
        {
            assert_eq!(le_u32(&b, 4 * i), v, "u32 word {i} at {}", 4 * i);
        }
        assert_eq!(le_u16(&b, 36), 0x0A0A, "operation at 36");
        assert_eq!(le_u16(&b, 38), 0x0B0B, "control at 38");
        assert_eq!(le_u16(&b, 40), 0x0C0C, "pressure mode at 40");
        assert_eq!(le_u16(&b, 42), 0x0D0D, "quick stop at 42");
        for d in 0..NUM_DOFS {
            let o = 44 + 20 * d;
            assert_eq!(reply_set_point_offset(d), o);
            let base = 100.0 * d as f32;
            for (k, add) in [0.25f32, 0.5, 0.75, 1.25, 1.5].into_iter().enumerate() {
                assert_eq!(le_f32(&b, o + 4 * k), base + add, "DoF{d} set point {k}");
            }
            let o = 124 + 32 * d;
            assert_eq!(reply_joint_offset(d), o);
            assert_eq!(le_u32(&b, o), 0xE000_0000 + d as u32, "DoF{d} error word");
            assert_eq!(
                i32::from_le_bytes([b[o + 4], b[o + 5], b[o + 6], b[o + 7]]),
                -1000 - d as i32,
                "DoF{d} encoder"
            );
            for (k, add) in [11.0f32, 12.0, 13.0, 14.0, 15.0, 16.0]
                .into_iter()
                .enumerate()
            {
                assert_eq!(le_f32(&b, o + 8 + 4 * k), base + add, "DoF{d} field {k}");
            }
        }
        for i in 0..REPLY_PID_COUNT {
            assert_eq!(le_f32(&b, 252 + 4 * i), 1000.0 + i as f32, "PID {i}");
        }
        assert_eq!(REPLY_PID_OFFSET + 4 * REPLY_PID_COUNT, REPLY_SUPPLY_OFFSET);
        assert_eq!(le_f32(&b, 444), 6.25, "supply pressure at 444");
        assert_eq!(le_f32(&b, 448), 5.75, "ring pressure at 448");
        assert_eq!(le_u32(&b, 452), 0x1111_2222, "system errors at 452");
        assert_eq!(le_u32(&b, 456), 0x3333_4444, "I/O errors at 456");
        assert_eq!(Reply::decode(&b), Ok(r));
    }

    #[test]
    fn wrong_lengths_are_refused_and_named() {
        let c = sample_command().encode();
        let r = sample_reply().encode();
        for n in [0, 1, 91, 93, 460] {
            let v = vec![0u8; n];
            let e = Command::decode(&v).unwrap_err();
            assert_eq!(
                e,
                TelegramError::WrongLength {
                    telegram: "command",
                    expected: 92,
                    got: n
                }
            );
        }
        assert!(
            Reply::decode(&r[..459])
                .unwrap_err()
                .to_string()
                .contains("reply telegram must be 460 bytes, got 459")
        );
        assert!(Reply::decode(&c).is_err());
        let mut long = r.to_vec();
        long.push(0);
        assert!(Reply::decode(&long).is_err());
    }

    #[test]
    fn unit_conversion() {
        assert!((units_to_bar(15000.0) - 1.2112).abs() < 1e-12);
        assert!((units_to_bar(9944.0) - MIN_BAR).abs() < 1e-12);
        assert!((units_to_bar(28944.0) - MAX_BAR).abs() < 1e-12);
        assert!((bar_to_units(units_to_bar(17321.0)) - 17321.0).abs() < 1e-9);
        // Agrees with the arm crate's map.
        assert_eq!(
            units_to_bar(21900.0),
            lbic_arm::PressureLimits::pressure_to_bar(21900.0)
        );
    }

    #[test]
    fn encoder_counts_and_wraps() {
        let lim = WireLimits::from_units([[10000.0; 2]; NUM_DOFS], [[20000.0; 2]; NUM_DOFS]);
        let mut e = CommandEncoder::new(lim);
        let p = [[1.0; 2]; NUM_DOFS];
        assert_eq!(e.command(&p, 0).counter, 1);
        assert_eq!(e.command(&p, 0).counter, 2);
        e.counter = u16::MAX - 1;
        assert_eq!(e.command(&p, 0).counter, u16::MAX);
        let c = e.command(&p, 7);
        assert_eq!(c.counter, 0);
        assert_eq!(
            (c.connection, c.control, c.reserve, c.client_time_us),
            (1, 1, 0, 7)
        );
        assert_eq!(c.joints[2].angle, 0.0);
        assert_eq!(c.joints[2].valve_ago, 0.0);
    }

    fn any_f32() -> BoxedStrategy<f32> {
        prop_oneof![
            any::<f32>(),
            -10.0f32..10.0,
            Just(f32::NAN),
            Just(f32::INFINITY)
        ]
        .boxed()
    }

    #[test]
    fn command_round_trips() {
        let jc = (any_f32(), any_f32(), any_f32(), any_f32(), any_f32())
            .prop_map(|(a, b, c, d, e)| JointControl {
                angle: a,
                valve_ago: b,
                pressure_ago_bar: c,
                valve_ant: d,
                pressure_ant_bar: e,
            })
            .boxed();
        let strat = (
            any::<u16>(),
            any::<u16>(),
            any::<u16>(),
            any::<u16>(),
            any::<u32>(),
            [jc.clone(), jc.clone(), jc.clone(), jc],
        );
        runner(11, 2000)
            .run(
                &strat,
                |(counter, connection, control, reserve, t, joints)| {
                    let c = Command {
                        counter,
                        connection,
                        control,
                        reserve,
                        client_time_us: t,
                        joints,
                    };
                    let b = c.encode();
                    let d = Command::decode(&b).map_err(|e| TestCaseError::fail(e.to_string()))?;
                    // Bit-exact, NaN payloads included.
                    prop_assert_eq!(d.encode(), b);
                    prop_assert_eq!(d.counter, counter);
                    prop_assert_eq!(d.client_time_us, t);
                    Ok(())
                },
            )
            .unwrap();
    }

    #[test]
    fn reply_round_trips() {
        // Random bytes of the right length decode, and re-encode to the same bytes.
        let strat = proptest::collection::vec(any::<u8>(), REPLY_LEN);
        runner(12, 1000)
            .run(&strat, |bytes| {
                let r = Reply::decode(&bytes).map_err(|e| TestCaseError::fail(e.to_string()))?;
                prop_assert_eq!(r.encode().to_vec(), bytes);
                Ok(())
            })
            .unwrap();
        let strat = proptest::collection::vec(any::<u8>(), COMMAND_LEN);
        runner(13, 1000)
            .run(&strat, |bytes| {
                let c = Command::decode(&bytes).map_err(|e| TestCaseError::fail(e.to_string()))?;
                prop_assert_eq!(c.encode().to_vec(), bytes);
                Ok(())
            })
            .unwrap();
    }

    #[test]
    fn encoder_never_emits_a_pressure_outside_the_limits() {
        // The Pamy2 limits of the issue, in wire order, with DoF3's muscles swapped.
        let min = [
            [15000.0, 16000.0],
            [15000.0, 16000.0],
            [13000.0, 13000.0],
            [13000.0, 13000.0],
        ];
        let max = [
            [25000.0, 25000.0],
            [21500.0, 25000.0],
            [21000.0, 21000.0],
            [21900.0, 19000.0],
        ];
        let lim = WireLimits::from_units(min, max);
        let any_bar = prop_oneof![
            -1e40f64..1e40,
            -10.0f64..10.0,
            0.0f64..5.0,
            Just(f64::NAN),
            Just(f64::INFINITY),
            Just(f64::NEG_INFINITY),
            Just(f64::MAX),
            Just(f64::MIN_POSITIVE),
        ];
        let pair = [any_bar.clone(), any_bar];
        let strat = [pair.clone(), pair.clone(), pair.clone(), pair];
        runner(14, 5000)
            .run(&strat, |bar| {
                let bytes = CommandEncoder::new(lim).encode(&bar, 0);
                let c = Command::decode(&bytes).map_err(|e| TestCaseError::fail(e.to_string()))?;
                for d in 0..NUM_DOFS {
                    let got = [c.joints[d].pressure_ago_bar, c.joints[d].pressure_ant_bar];
                    for f in 0..2 {
                        let v = got[f];
                        prop_assert!(v.is_finite(), "DoF{} field {} not finite", d, f);
                        prop_assert!(v >= lim.min_bar[d][f] && v <= lim.max_bar[d][f]);
                        prop_assert!(
                            f64::from(v) >= MIN_BAR - 1e-6 && f64::from(v) <= MAX_BAR + 1e-6
                        );
                        // Back in units, within the configured limits (f32 rounding: < 0.1 unit).
                        let u = bar_to_units(f64::from(v));
                        prop_assert!(
                            u >= min[d][f] - 0.1 && u <= max[d][f] + 0.1,
                            "DoF{} field {}: {} units",
                            d,
                            f,
                            u
                        );
                    }
                }
                Ok(())
            })
            .unwrap();
    }
}
