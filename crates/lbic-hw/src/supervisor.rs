//! The safety supervisor: a pure state machine (no I/O, no clock) that the driver's
//! exchange thread consults on every datagram, every tick and every command.
//!
//! `Supervisor::step(&self, &mut state, event, t_ns)` returns [`Decision::Run`] while all
//! is well, [`Decision::Stop`] once, with the [`StopReason`], when a check fails, and
//! [`Decision::Stopped`] ever after (a trip is final). On a stop the driver ramps every
//! muscle down to its minimum pressure.
//!
//! Checks, in order of precedence within one event: the external stop request, the reply
//! deadline (no valid reply for longer than `reply_deadline_ns`, judged on the exchange
//! tick), malformed datagrams
//! (more than `max_consecutive_malformed` in a row or `max_total_malformed` in all), the
//! quick-stop flag, the joint / system / I/O error words (under `error_mask`), the supply
//! pressure (below `min_supply_bar`), the joint angles (non-finite or outside the
//! ranges), and non-finite commands.

use lbic_arm::JointLimits;
use lbic_core::{NUM_DOFS, TimeNs};
use serde::Serialize;

use crate::config::{RobotConfig, WireMap};
use crate::telegram::Reply;

/// Why the robot was stopped. Every exit of the driver carries one.
#[derive(Debug, Clone, PartialEq, Serialize, thiserror::Error)]
#[serde(tag = "reason")]
pub enum StopReason {
    /// No valid reply for longer than the deadline.
    #[error("no reply from the robot for {silent_ms:.1} ms (deadline {deadline_ms:.1} ms)")]
    NoReply {
        /// Time since the last valid reply (or since the start), ms.
        silent_ms: f64,
        /// The deadline, ms.
        deadline_ms: f64,
    },
    /// Too many datagrams that are not a reply telegram.
    #[error(
        "{consecutive} malformed datagrams in a row, {total} in all (limits {max_consecutive} and {max_total}); last one {last_len} bytes, a reply is 460"
    )]
    Malformed {
        /// Malformed datagrams in a row.
        consecutive: u32,
        /// Malformed datagrams since the start.
        total: u32,
        /// Limit in a row.
        max_consecutive: u32,
        /// Limit in all.
        max_total: u32,
        /// Length of the last malformed datagram, bytes.
        last_len: usize,
    },
    /// The robot reports its quick-stop button pushed.
    #[error("quick stop pushed on the robot")]
    QuickStop,
    /// A joint's error word is set.
    #[error("DoF{dof} reports error word {word:#010x}")]
    JointError {
        /// The DoF.
        dof: usize,
        /// The error word.
        word: u32,
    },
    /// The robot's system error word is set.
    #[error("robot reports system error word {word:#010x}")]
    SystemError {
        /// The error word.
        word: u32,
    },
    /// The robot's I/O hardware error word is set.
    #[error("robot reports I/O hardware error word {word:#010x}")]
    IoHardwareError {
        /// The error word.
        word: u32,
    },
    /// The supply pressure is below the threshold.
    #[error("supply pressure {bar:.3} bar below the minimum {min_bar:.3} bar")]
    LowSupply {
        /// Measured supply pressure, bar.
        bar: f64,
        /// Threshold, bar.
        min_bar: f64,
    },
    /// A joint angle is outside its range or not finite.
    #[error(
        "DoF{dof} angle {q_rad:.4} rad ({:.2} deg) outside its range {min_rad:.4}..{max_rad:.4} rad",
        q_rad.to_degrees()
    )]
    JointOutOfRange {
        /// The DoF.
        dof: usize,
        /// The measured angle, rad (NaN if the robot sent a non-number).
        q_rad: f64,
        /// Lower bound, rad.
        min_rad: f64,
        /// Upper bound, rad.
        max_rad: f64,
    },
    /// A command component was NaN or infinite.
    #[error("command for DoF{dof} is not finite ({value})")]
    NonFiniteCommand {
        /// The DoF.
        dof: usize,
        /// The value.
        value: f64,
    },
    /// The process was asked to stop (SIGINT / SIGTERM or the stop flag).
    #[error("stop requested (signal or stop flag)")]
    StopRequested,
    /// The socket failed.
    #[error("UDP socket failure: {message}")]
    Io {
        /// The operating system's message.
        message: String,
    },
    /// The program ended the run (shutdown or drop of the driver): not a fault.
    #[error("run ended by the program")]
    Shutdown,
}

impl StopReason {
    /// A short stable name for logs and outputs (`"no_reply"`, `"quick_stop"`, ...).
    pub fn code(&self) -> &'static str {
        match self {
            Self::NoReply { .. } => "no_reply",
            Self::Malformed { .. } => "malformed",
            Self::QuickStop => "quick_stop",
            Self::JointError { .. } => "joint_error",
            Self::SystemError { .. } => "system_error",
            Self::IoHardwareError { .. } => "io_hardware_error",
            Self::LowSupply { .. } => "low_supply",
            Self::JointOutOfRange { .. } => "joint_out_of_range",
            Self::NonFiniteCommand { .. } => "non_finite_command",
            Self::StopRequested => "stop_requested",
            Self::Io { .. } => "io",
            Self::Shutdown => "shutdown",
        }
    }

    /// Whether this stop is a fault (anything but [`StopReason::Shutdown`]).
    pub fn is_fault(&self) -> bool {
        !matches!(self, Self::Shutdown)
    }
}

/// What the supervisor looks at in a reply, in `lbic`'s conventions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    /// Joint angles, rad.
    pub q_rad: [f64; NUM_DOFS],
    /// Supply pressure, bar.
    pub supply_bar: f64,
    /// Quick-stop button pushed.
    pub quick_stop: bool,
    /// Error words of the joints.
    pub joint_errors: [u32; NUM_DOFS],
    /// System error word.
    pub system_errors: u32,
    /// I/O hardware error word.
    pub io_errors: u32,
}

impl Reading {
    /// The reading of a decoded reply under a wire map.
    pub fn from_reply(r: &Reply, wire: &WireMap) -> Self {
        Self {
            q_rad: std::array::from_fn(|d| wire.angle_to_rad(d, f64::from(r.joints[d].angle_deg))),
            supply_bar: f64::from(r.supply_bar),
            quick_stop: r.quick_stop != 0,
            joint_errors: std::array::from_fn(|d| r.joints[d].error_word),
            system_errors: r.system_errors,
            io_errors: r.io_errors,
        }
    }
}

/// Something the supervisor is told about.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event<'a> {
    /// A valid reply arrived.
    Reply(&'a Reading),
    /// A datagram that is not a reply arrived (its length, bytes).
    Malformed {
        /// Length of the datagram, bytes.
        len: usize,
    },
    /// Time passed (the exchange tick, after it read the datagrams waiting): the only
    /// event that checks the reply deadline.
    Tick,
    /// The caller issued a command (pressure differences, units).
    Command(&'a [f64; NUM_DOFS]),
    /// The process was asked to stop.
    StopRequested,
    /// The socket failed.
    IoFailure(&'a str),
    /// The program ends the run.
    Shutdown,
}

/// The supervisor's verdict on one event.
#[derive(Debug, Clone, PartialEq)]
pub enum Decision {
    /// Keep going.
    Run,
    /// Stop now and ramp down; the reason is also kept in the state.
    Stop(StopReason),
    /// Already stopped earlier.
    Stopped,
}

/// Parameters of the supervisor.
#[derive(Debug, Clone, PartialEq)]
pub struct SupervisorParams {
    /// Longest admissible time without a valid reply, ns.
    pub reply_deadline_ns: TimeNs,
    /// Stop after more than this many malformed datagrams in a row.
    pub max_consecutive_malformed: u32,
    /// Stop after more than this many malformed datagrams in all.
    pub max_total_malformed: u32,
    /// Smallest admissible supply pressure, bar.
    pub min_supply_bar: f64,
    /// Bits of the error words that stop the robot.
    pub error_mask: u32,
    /// Joint ranges, rad.
    pub joint_limits: JointLimits,
}

impl SupervisorParams {
    /// The parameters of a robot configuration.
    pub fn from_config(c: &RobotConfig) -> Self {
        Self {
            reply_deadline_ns: (c.timing.reply_deadline_ms * 1e6).round() as TimeNs,
            max_consecutive_malformed: c.safety.max_consecutive_malformed,
            max_total_malformed: c.safety.max_total_malformed,
            min_supply_bar: c.safety.min_supply_bar,
            error_mask: c.safety.error_mask,
            joint_limits: c.joint_limits,
        }
    }
}

/// The supervisor's mutable state.
#[derive(Debug, Clone, PartialEq)]
pub struct SupervisorState {
    last_valid_ns: TimeNs,
    consecutive_malformed: u32,
    total_malformed: u32,
    tripped: Option<(TimeNs, StopReason)>,
}

impl SupervisorState {
    /// A fresh state; the reply deadline counts from `t0_ns`.
    pub fn new(t0_ns: TimeNs) -> Self {
        Self {
            last_valid_ns: t0_ns,
            consecutive_malformed: 0,
            total_malformed: 0,
            tripped: None,
        }
    }

    /// The stop reason and the time of the trip, if tripped.
    pub fn tripped(&self) -> Option<(TimeNs, &StopReason)> {
        self.tripped.as_ref().map(|(t, r)| (*t, r))
    }

    /// Time of the last valid reply (or of the start), ns.
    pub fn last_valid_ns(&self) -> TimeNs {
        self.last_valid_ns
    }

    /// Malformed datagrams since the start.
    pub fn total_malformed(&self) -> u32 {
        self.total_malformed
    }
}

/// The supervisor: parameters and the pure transition function.
#[derive(Debug, Clone, PartialEq)]
pub struct Supervisor {
    /// Its parameters.
    pub params: SupervisorParams,
}

impl Supervisor {
    /// A supervisor with these parameters.
    pub fn new(params: SupervisorParams) -> Self {
        Self { params }
    }

    /// Processes one event at time `t_ns` (same clock as the state's `t0_ns`).
    pub fn step(&self, state: &mut SupervisorState, event: Event<'_>, t_ns: TimeNs) -> Decision {
        if state.tripped.is_some() {
            return Decision::Stopped;
        }
        match self.check(state, event, t_ns) {
            None => Decision::Run,
            Some(reason) => {
                state.tripped = Some((t_ns, reason.clone()));
                Decision::Stop(reason)
            }
        }
    }

    fn check(
        &self,
        state: &mut SupervisorState,
        event: Event<'_>,
        t_ns: TimeNs,
    ) -> Option<StopReason> {
        let p = &self.params;
        match event {
            Event::StopRequested => return Some(StopReason::StopRequested),
            Event::Shutdown => return Some(StopReason::Shutdown),
            Event::IoFailure(msg) => {
                return Some(StopReason::Io {
                    message: msg.to_string(),
                });
            }
            Event::Reply(reading) => {
                state.last_valid_ns = t_ns;
                state.consecutive_malformed = 0;
                return self.check_reading(reading);
            }
            Event::Command(u) => {
                if let Some((dof, &value)) = u.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                    return Some(StopReason::NonFiniteCommand { dof, value });
                }
            }
            Event::Malformed { len } => {
                state.consecutive_malformed = state.consecutive_malformed.saturating_add(1);
                state.total_malformed = state.total_malformed.saturating_add(1);
                if state.consecutive_malformed > p.max_consecutive_malformed
                    || state.total_malformed > p.max_total_malformed
                {
                    return Some(StopReason::Malformed {
                        consecutive: state.consecutive_malformed,
                        total: state.total_malformed,
                        max_consecutive: p.max_consecutive_malformed,
                        max_total: p.max_total_malformed,
                        last_len: len,
                    });
                }
            }
            Event::Tick => {}
        }
        if event != Event::Tick {
            return None;
        }
        // Only the exchange tick, after it has read every datagram waiting, judges the
        // deadline (a caller's command may come while replies wait unread).
        let silent = t_ns - state.last_valid_ns;
        if silent > p.reply_deadline_ns {
            return Some(StopReason::NoReply {
                silent_ms: silent as f64 * 1e-6,
                deadline_ms: p.reply_deadline_ns as f64 * 1e-6,
            });
        }
        None
    }

    fn check_reading(&self, r: &Reading) -> Option<StopReason> {
        let p = &self.params;
        if r.quick_stop {
            return Some(StopReason::QuickStop);
        }
        for (dof, &w) in r.joint_errors.iter().enumerate() {
            if w & p.error_mask != 0 {
                return Some(StopReason::JointError { dof, word: w });
            }
        }
        if r.system_errors & p.error_mask != 0 {
            return Some(StopReason::SystemError {
                word: r.system_errors,
            });
        }
        if r.io_errors & p.error_mask != 0 {
            return Some(StopReason::IoHardwareError { word: r.io_errors });
        }
        // NaN counts as low.
        if r.supply_bar.is_nan() || r.supply_bar < p.min_supply_bar {
            return Some(StopReason::LowSupply {
                bar: r.supply_bar,
                min_bar: p.min_supply_bar,
            });
        }
        let l = &p.joint_limits;
        for dof in 0..NUM_DOFS {
            let q = r.q_rad[dof];
            if !(q >= l.min_rad[dof] && q <= l.max_rad[dof]) {
                return Some(StopReason::JointOutOfRange {
                    dof,
                    q_rad: q,
                    min_rad: l.min_rad[dof],
                    max_rad: l.max_rad[dof],
                });
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use lbic_arm::REST_Q_RAD;

    const MS: TimeNs = 1_000_000;

    fn sup() -> Supervisor {
        Supervisor::new(SupervisorParams::from_config(&RobotConfig::pamy2()))
    }

    fn good() -> Reading {
        Reading {
            q_rad: REST_Q_RAD,
            supply_bar: 6.0,
            quick_stop: false,
            joint_errors: [0; NUM_DOFS],
            system_errors: 0,
            io_errors: 0,
        }
    }

    /// Runs a good reply then `bad`; expects a run, then the stop, then stopped.
    fn trips_on(bad: Reading) -> StopReason {
        let s = sup();
        let mut st = SupervisorState::new(0);
        assert_eq!(s.step(&mut st, Event::Reply(&good()), MS), Decision::Run);
        let d = s.step(&mut st, Event::Reply(&bad), 2 * MS);
        let Decision::Stop(reason) = d else {
            panic!("expected a stop, got {d:?}")
        };
        // (Compared by text: a NaN field is not equal to itself.)
        let (t, kept) = st.tripped().unwrap();
        assert_eq!((t, kept.to_string()), (2 * MS, reason.to_string()));
        assert_eq!(
            s.step(&mut st, Event::Reply(&good()), 3 * MS),
            Decision::Stopped
        );
        assert_eq!(s.step(&mut st, Event::Tick, 4 * MS), Decision::Stopped);
        assert!(reason.is_fault());
        reason
    }

    #[test]
    fn good_replies_run() {
        let s = sup();
        let mut st = SupervisorState::new(0);
        for k in 1..1000 {
            assert_eq!(
                s.step(&mut st, Event::Reply(&good()), 2 * k * MS),
                Decision::Run
            );
            assert_eq!(s.step(&mut st, Event::Tick, 2 * k * MS + MS), Decision::Run);
            assert_eq!(
                s.step(&mut st, Event::Command(&[100.0; 4]), 2 * k * MS + MS),
                Decision::Run
            );
        }
        assert!(st.tripped().is_none());
    }

    #[test]
    fn no_reply_within_the_deadline() {
        let s = sup(); // 20 ms
        let mut st = SupervisorState::new(0);
        assert_eq!(
            s.step(&mut st, Event::Tick, 20 * MS),
            Decision::Run,
            "exactly the deadline is fine"
        );
        let d = s.step(&mut st, Event::Tick, 20 * MS + 1);
        assert!(
            matches!(d, Decision::Stop(StopReason::NoReply { .. })),
            "{d:?}"
        );
        // After replies, the deadline counts from the last valid one.
        let mut st = SupervisorState::new(0);
        s.step(&mut st, Event::Reply(&good()), 15 * MS);
        assert_eq!(s.step(&mut st, Event::Tick, 34 * MS), Decision::Run);
        // Malformed datagrams do not refresh it.
        assert_eq!(
            s.step(&mut st, Event::Malformed { len: 3 }, 35 * MS),
            Decision::Run
        );
        let Decision::Stop(r) = s.step(&mut st, Event::Tick, 36 * MS) else {
            panic!()
        };
        assert_eq!(r.code(), "no_reply");
        assert_eq!(
            r.to_string(),
            "no reply from the robot for 21.0 ms (deadline 20.0 ms)"
        );
        // Commands and malformed datagrams never judge the deadline.
        let mut st = SupervisorState::new(0);
        assert_eq!(
            s.step(&mut st, Event::Command(&[0.0; 4]), 500 * MS),
            Decision::Run
        );
        assert_eq!(
            s.step(&mut st, Event::Malformed { len: 1 }, 500 * MS),
            Decision::Run
        );
    }

    #[test]
    fn malformed_beyond_the_counts() {
        let s = sup(); // 5 in a row, 50 in all
        let mut st = SupervisorState::new(0);
        for k in 0..5 {
            assert_eq!(
                s.step(&mut st, Event::Malformed { len: 12 }, k),
                Decision::Run
            );
        }
        let d = s.step(&mut st, Event::Malformed { len: 12 }, 6);
        let Decision::Stop(
            r @ StopReason::Malformed {
                consecutive: 6,
                total: 6,
                last_len: 12,
                ..
            },
        ) = d
        else {
            panic!("{d:?}")
        };
        assert!(
            r.to_string().contains("6 malformed datagrams in a row"),
            "{r}"
        );
        // A valid reply resets the run, not the total.
        let mut st = SupervisorState::new(0);
        let mut t = 0;
        for _ in 0..10 {
            for _ in 0..5 {
                t += 1;
                assert_eq!(
                    s.step(&mut st, Event::Malformed { len: 500 }, t),
                    Decision::Run
                );
            }
            t += 1;
            assert_eq!(s.step(&mut st, Event::Reply(&good()), t), Decision::Run);
        }
        assert_eq!(st.total_malformed(), 50);
        let d = s.step(&mut st, Event::Malformed { len: 500 }, t + 1);
        assert!(
            matches!(
                d,
                Decision::Stop(StopReason::Malformed {
                    consecutive: 1,
                    total: 51,
                    ..
                })
            ),
            "{d:?}"
        );
    }

    #[test]
    fn quick_stop() {
        let r = trips_on(Reading {
            quick_stop: true,
            ..good()
        });
        assert_eq!(r, StopReason::QuickStop);
        assert_eq!(r.to_string(), "quick stop pushed on the robot");
    }

    #[test]
    fn error_words() {
        let mut bad = good();
        bad.joint_errors[2] = 0x40;
        let r = trips_on(bad);
        assert_eq!(r, StopReason::JointError { dof: 2, word: 0x40 });
        assert_eq!(r.to_string(), "DoF2 reports error word 0x00000040");
        assert_eq!(
            trips_on(Reading {
                system_errors: 1,
                ..good()
            }),
            StopReason::SystemError { word: 1 }
        );
        assert_eq!(
            trips_on(Reading {
                io_errors: 0x8000_0000,
                ..good()
            })
            .code(),
            "io_hardware_error"
        );
        // Masked bits do not stop.
        let mut p = SupervisorParams::from_config(&RobotConfig::pamy2());
        p.error_mask = 0x0F;
        let s = Supervisor::new(p);
        let mut st = SupervisorState::new(0);
        let mut r = good();
        r.joint_errors[0] = 0xF0;
        assert_eq!(s.step(&mut st, Event::Reply(&r), 1), Decision::Run);
    }

    #[test]
    fn low_supply() {
        let r = trips_on(Reading {
            supply_bar: 3.5,
            ..good()
        });
        assert_eq!(
            r,
            StopReason::LowSupply {
                bar: 3.5,
                min_bar: 4.0
            }
        );
        assert!(
            r.to_string()
                .contains("3.500 bar below the minimum 4.000 bar")
        );
        assert_eq!(
            trips_on(Reading {
                supply_bar: f64::NAN,
                ..good()
            })
            .code(),
            "low_supply"
        );
    }

    #[test]
    fn joint_angles_outside_the_ranges() {
        let lim = JointLimits::default();
        let mut bad = good();
        bad.q_rad[1] = lim.max_rad[1] + 0.01;
        let r = trips_on(bad);
        assert!(
            matches!(r, StopReason::JointOutOfRange { dof: 1, .. }),
            "{r:?}"
        );
        assert!(r.to_string().starts_with("DoF1 angle"), "{r}");
        let mut bad = good();
        bad.q_rad[3] = f64::NAN;
        assert!(matches!(
            trips_on(bad),
            StopReason::JointOutOfRange { dof: 3, .. }
        ));
        let mut edge = good();
        edge.q_rad[0] = lim.min_rad[0];
        let s = sup();
        let mut st = SupervisorState::new(0);
        assert_eq!(s.step(&mut st, Event::Reply(&edge), 1), Decision::Run);
    }

    #[test]
    fn nan_commands() {
        let s = sup();
        let mut st = SupervisorState::new(0);
        let d = s.step(&mut st, Event::Command(&[0.0, 0.0, f64::NAN, 0.0]), 1);
        let Decision::Stop(r) = d else {
            panic!("{d:?}")
        };
        assert!(matches!(r, StopReason::NonFiniteCommand { dof: 2, .. }));
        assert_eq!(r.to_string(), "command for DoF2 is not finite (NaN)");
        let mut st = SupervisorState::new(0);
        assert!(matches!(
            s.step(
                &mut st,
                Event::Command(&[f64::NEG_INFINITY, 0.0, 0.0, 0.0]),
                1
            ),
            Decision::Stop(StopReason::NonFiniteCommand { dof: 0, .. })
        ));
    }

    #[test]
    fn stop_request_io_and_shutdown() {
        let s = sup();
        let mut st = SupervisorState::new(0);
        assert_eq!(
            s.step(&mut st, Event::StopRequested, 5),
            Decision::Stop(StopReason::StopRequested)
        );
        assert_eq!(
            StopReason::StopRequested.to_string(),
            "stop requested (signal or stop flag)"
        );
        let mut st = SupervisorState::new(0);
        let d = s.step(&mut st, Event::IoFailure("connection refused"), 5);
        assert_eq!(
            d,
            Decision::Stop(StopReason::Io {
                message: "connection refused".into()
            })
        );
        let mut st = SupervisorState::new(0);
        let Decision::Stop(r) = s.step(&mut st, Event::Shutdown, 5) else {
            panic!()
        };
        assert!(!r.is_fault());
        // Reasons serialise with their fields for the run's outputs.
        let j = serde_json::to_string(&StopReason::LowSupply {
            bar: 3.0,
            min_bar: 4.0,
        })
        .unwrap();
        assert_eq!(j, r#"{"reason":"LowSupply","bar":3.0,"min_bar":4.0}"#);
    }

    #[test]
    fn reading_of_a_reply() {
        let mut rep = Reply {
            quick_stop: 1,
            supply_bar: 5.5,
            system_errors: 2,
            ..Reply::default()
        };
        rep.joints[3].error_word = 9;
        rep.joints[0].angle_deg = 30.0;
        let r = Reading::from_reply(&rep, &WireMap::identity());
        assert!(r.quick_stop);
        assert_eq!(r.supply_bar, 5.5);
        assert_eq!(r.joint_errors, [0, 0, 0, 9]);
        assert!((r.q_rad[0] - 30f64.to_radians()).abs() < 1e-6);
        assert_eq!(r.system_errors, 2);
    }
}
