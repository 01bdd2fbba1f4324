//! Time as integer nanoseconds, so that periodic rates never drift.
//!
//! A periodic component with period `P` fires at `t_k = k * P` (exact integer
//! arithmetic); the 100 Hz control period is 10 ms.

/// A point in time or a duration, in integer nanoseconds.
pub type TimeNs = i64;

/// Control and reference sample period: 10 ms (100 Hz).
pub const CONTROL_PERIOD_NS: TimeNs = 10_000_000;

/// Control and reference sample period in seconds (0.01 s).
pub const CONTROL_DT_S: f64 = 0.01;

/// Nanoseconds per second.
pub const NS_PER_S: TimeNs = 1_000_000_000;

/// Converts nanoseconds to seconds.
pub fn ns_to_s(t: TimeNs) -> f64 {
    t as f64 * 1e-9
}

/// Converts seconds to the nearest integer nanosecond.
pub fn s_to_ns(t_s: f64) -> TimeNs {
    (t_s * 1e9).round() as TimeNs
}

/// Period in nanoseconds of a rate in hertz, `floor(1e9 / rate_hz)`.
pub fn period_ns(rate_hz: f64) -> TimeNs {
    (1e9 / rate_hz).floor() as TimeNs
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conversions_round_trip() {
        assert_eq!(s_to_ns(ns_to_s(CONTROL_PERIOD_NS)), CONTROL_PERIOD_NS);
        assert_eq!(period_ns(100.0), CONTROL_PERIOD_NS);
        assert_eq!(period_ns(60.0), 16_666_666);
    }
}
