//! Robot configuration: address, pressure anchors and per-muscle limits, joint ranges,
//! the map between the wire's fields and `lbic`'s conventions, timing, safety thresholds.
//!
//! [`RobotConfig::pamy2`] holds the Pamy2 defaults (docs/hardware.md says where each value
//! comes from). [`RobotConfig::load`] reads either our own JSON (any subset of the fields,
//! the rest from the defaults, unknown keys refused) or the lab's `pam.json`
//! (`nb_dofs`, `min_pressures_ago`, `max_pressures_ago`, `min_pressures_antago`,
//! `max_pressures_antago`; `control_period`, `sensor_period` and `server_frequency` are
//! accepted and ignored), whose limits replace the defaults' limits and whose anchors are
//! then centred in those limits ([`centred_anchors`]); our own format keeps the anchors
//! it gives.
//!
//! Pressure limits are in `lbic`'s muscle order (the lab's logical order, which is also
//! pam.json's); [`WireMap::swap_muscles`] says on which DoF the telegram's agonist field
//! carries the logical antagonist (DoF3 on Pamy2).

use std::path::Path;

use lbic_arm::{JointLimits, PressureLimits};
use lbic_core::NUM_DOFS;
use serde::{Deserialize, Serialize};

use crate::telegram::{MAX_BAR, MIN_BAR, WireLimits, bar_to_units, units_to_bar};

/// The robot's UDP address in the lab (host and port of its socket).
pub const PAMY2_ADDRESS: &str = "192.168.0.110:4700";

/// Why a configuration was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read robot configuration {path}: {reason}")]
    Read {
        /// The file.
        path: String,
        /// The operating system's message.
        reason: String,
    },
    /// The file is not valid JSON of either accepted format.
    #[error("robot configuration {path} does not parse: {reason}")]
    Parse {
        /// The file.
        path: String,
        /// The parser's message (names the field).
        reason: String,
    },
    /// A value is out of its admissible range.
    #[error("robot configuration{}: `{field}` {reason}", .path.as_deref().map(|p| format!(" {p}")).unwrap_or_default())]
    Invalid {
        /// The file, if the configuration came from one.
        path: Option<String>,
        /// The field's name, with its index.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
}

fn invalid(field: impl Into<String>, reason: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        path: None,
        field: field.into(),
        reason: reason.into(),
    }
}

/// How the telegram's per-DoF fields map to `lbic`'s joint angles and muscles.
///
/// `q_rad = angle_sign * wrap(angle_deg * pi / 180 + angle_offset_deg * pi / 180)`, with
/// `wrap` onto (-pi, pi]; joint rate `dq_radps = angle_sign * speed_degps * pi / 180`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WireMap {
    /// Per DoF: the telegram's agonist field carries `lbic`'s antagonist (and vice versa).
    pub swap_muscles: [bool; NUM_DOFS],
    /// Per DoF: +1 or -1, the sign between the robot's angle and `lbic`'s.
    pub angle_sign: [f64; NUM_DOFS],
    /// Per DoF: added to the robot's angle before the sign, deg.
    pub angle_offset_deg: [f64; NUM_DOFS],
}

impl Default for WireMap {
    fn default() -> Self {
        Self {
            swap_muscles: [false, false, false, true],
            angle_sign: [-1.0, -1.0, -1.0, 1.0],
            angle_offset_deg: [-5.37, 2.5, -0.75, -45.0 + 0.5],
        }
    }
}

/// Wraps an angle onto (-pi, pi], rad.
pub fn wrap_pi(a: f64) -> f64 {
    a.sin().atan2(a.cos())
}

impl WireMap {
    /// The identity map (no swap, sign +1, offset 0): the emulator's tests use it to read
    /// the plant's angles straight off the wire.
    pub fn identity() -> Self {
        Self {
            swap_muscles: [false; NUM_DOFS],
            angle_sign: [1.0; NUM_DOFS],
            angle_offset_deg: [0.0; NUM_DOFS],
        }
    }

    /// Robot angle (deg) to `lbic` joint angle (rad).
    pub fn angle_to_rad(&self, dof: usize, angle_deg: f64) -> f64 {
        self.angle_sign[dof] * wrap_pi((angle_deg + self.angle_offset_deg[dof]).to_radians())
    }

    /// `lbic` joint angle (rad) to robot angle (deg), the inverse of
    /// [`angle_to_rad`](Self::angle_to_rad) for angles in (-pi, pi].
    pub fn rad_to_angle_deg(&self, dof: usize, q_rad: f64) -> f64 {
        wrap_pi(q_rad * self.angle_sign[dof] - self.angle_offset_deg[dof].to_radians()).to_degrees()
    }

    /// Robot speed (deg/s) to `lbic` joint rate (rad/s).
    pub fn speed_to_radps(&self, dof: usize, speed_degps: f64) -> f64 {
        self.angle_sign[dof] * speed_degps.to_radians()
    }

    /// `lbic` joint rate (rad/s) to robot speed (deg/s).
    pub fn radps_to_speed_degps(&self, dof: usize, dq_radps: f64) -> f64 {
        (self.angle_sign[dof] * dq_radps).to_degrees()
    }

    /// Logical `[agonist, antagonist]` values per DoF to the telegram's field order.
    pub fn to_wire<T: Copy>(&self, v: [[T; 2]; NUM_DOFS]) -> [[T; 2]; NUM_DOFS] {
        let mut out = v;
        for d in 0..NUM_DOFS {
            if self.swap_muscles[d] {
                out[d] = [v[d][1], v[d][0]];
            }
        }
        out
    }

    /// Telegram field order to logical `[agonist, antagonist]` (the swap is its own inverse).
    pub fn from_wire<T: Copy>(&self, v: [[T; 2]; NUM_DOFS]) -> [[T; 2]; NUM_DOFS] {
        self.to_wire(v)
    }

    /// Logical pressures (units) to telegram fields (bar).
    pub fn units_to_wire_bar(&self, p: &[[f64; 2]; NUM_DOFS]) -> [[f64; 2]; NUM_DOFS] {
        self.to_wire(p.map(|m| m.map(units_to_bar)))
    }

    /// Telegram fields (bar) to logical pressures (units).
    pub fn wire_bar_to_units(&self, bar: &[[f32; 2]; NUM_DOFS]) -> [[f64; 2]; NUM_DOFS] {
        self.from_wire(bar.map(|m| m.map(|b| bar_to_units(f64::from(b)))))
    }

    fn validate(&self) -> Result<(), ConfigError> {
        for d in 0..NUM_DOFS {
            if self.angle_sign[d] != 1.0 && self.angle_sign[d] != -1.0 {
                return Err(invalid(
                    format!("wire.angle_sign[{d}]"),
                    format!("must be 1 or -1, got {}", self.angle_sign[d]),
                ));
            }
            if !self.angle_offset_deg[d].is_finite() {
                return Err(invalid(
                    format!("wire.angle_offset_deg[{d}]"),
                    "must be finite",
                ));
            }
        }
        Ok(())
    }
}

/// Rates, deadlines and ramp durations of the driver.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Timing {
    /// Period of the telegram exchange, microseconds (2000: 500 Hz).
    pub exchange_period_us: u64,
    /// A stop is triggered when no valid reply arrived for this long, ms.
    pub reply_deadline_ms: f64,
    /// Ramp from the minimum pressures to the anchors at start-up, s.
    pub startup_ramp_s: f64,
    /// Ramp from the current pressures to the anchors in `reset`, s.
    pub reset_ramp_s: f64,
    /// Wait after a ramp to the anchors before the first observation is returned, s.
    pub settle_s: f64,
    /// Ramp from the current pressures to the minimum pressures on every exit, s.
    pub stop_ramp_s: f64,
    /// The stop ramp when the robot stopped replying (`no_reply`), s: the shorter of this
    /// and `stop_ramp_s`. With the link lost nothing confirms that the ramp's telegrams
    /// arrive, and a run that has lost its robot must end within a second (issue 15),
    /// so the ramp is shortened; if only the replies are lost, the robot still gets a
    /// ramp, not a step, to the minimum pressures.
    pub lost_link_ramp_s: f64,
    /// Minimum pressures are held this long after the stop ramp before the exchange ends, s.
    pub hold_min_s: f64,
    /// An exchange tick that starts more than this after its due time counts as late, us.
    pub late_after_us: u64,
    /// Waiting for the robot's first reply at connection, ms.
    pub connect_timeout_ms: f64,
}

impl Default for Timing {
    fn default() -> Self {
        Self {
            exchange_period_us: 2000,
            reply_deadline_ms: 20.0,
            startup_ramp_s: 3.0,
            reset_ramp_s: 2.0,
            settle_s: 1.0,
            stop_ramp_s: 3.0,
            lost_link_ramp_s: 0.5,
            hold_min_s: 0.2,
            late_after_us: 1000,
            connect_timeout_ms: 1000.0,
        }
    }
}

impl Timing {
    /// The duration of the ramp to the minimum pressures, s: `stop_ramp_s`, or the shorter
    /// of it and `lost_link_ramp_s` when the robot stopped replying (`lost_link`).
    pub fn stop_ramp_s_for(&self, lost_link: bool) -> f64 {
        if lost_link {
            self.stop_ramp_s.min(self.lost_link_ramp_s)
        } else {
            self.stop_ramp_s
        }
    }

    fn validate(&self) -> Result<(), ConfigError> {
        if !(500..=100_000).contains(&self.exchange_period_us) {
            return Err(invalid(
                "timing.exchange_period_us",
                format!("must be 500..=100000 us, got {}", self.exchange_period_us),
            ));
        }
        let period_ms = self.exchange_period_us as f64 / 1000.0;
        if !(self.reply_deadline_ms.is_finite() && self.reply_deadline_ms >= 2.0 * period_ms) {
            return Err(invalid(
                "timing.reply_deadline_ms",
                format!(
                    "must be at least two exchange periods ({} ms), got {}",
                    2.0 * period_ms,
                    self.reply_deadline_ms
                ),
            ));
        }
        for (name, v) in [
            ("timing.startup_ramp_s", self.startup_ramp_s),
            ("timing.reset_ramp_s", self.reset_ramp_s),
            ("timing.settle_s", self.settle_s),
            ("timing.stop_ramp_s", self.stop_ramp_s),
            ("timing.lost_link_ramp_s", self.lost_link_ramp_s),
            ("timing.hold_min_s", self.hold_min_s),
            ("timing.connect_timeout_ms", self.connect_timeout_ms),
        ] {
            if !(v.is_finite() && (0.0..=600.0 * 1000.0).contains(&v)) {
                return Err(invalid(name, format!("must be finite and >= 0, got {v}")));
            }
        }
        Ok(())
    }
}

/// Thresholds of the safety supervisor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyThresholds {
    /// Stop after more than this many malformed datagrams in a row.
    pub max_consecutive_malformed: u32,
    /// Stop after more than this many malformed datagrams in total.
    pub max_total_malformed: u32,
    /// Stop when the supply pressure falls below this, bar (must exceed the largest
    /// pressure commanded).
    pub min_supply_bar: f64,
    /// Bits of the joint, system and I/O error words that stop the robot (all by default).
    pub error_mask: u32,
}

impl Default for SafetyThresholds {
    fn default() -> Self {
        Self {
            max_consecutive_malformed: 5,
            max_total_malformed: 50,
            min_supply_bar: 4.0,
            error_mask: u32::MAX,
        }
    }
}

/// Everything the driver needs to know about one robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// The robot's UDP socket, `HOST:PORT`.
    pub address: String,
    /// Anchors (rest pressures) and per-muscle limits, pressure units, logical muscle order.
    pub pressures: PressureLimits,
    /// Joint ranges outside which the supervisor stops, rad.
    pub joint_limits: JointLimits,
    /// Map between telegram fields and `lbic`'s angles and muscles.
    pub wire: WireMap,
    /// Rates, deadlines and ramps.
    pub timing: Timing,
    /// Safety thresholds.
    pub safety: SafetyThresholds,
    /// The posture controller of `reset` (PID move to the rest posture).
    pub posture: crate::posture::PostureParams,
    /// Real-time settings of the exchange thread (priority, pinning; none by default).
    pub realtime: crate::rt::RtRequest,
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self::pamy2()
    }
}

/// The lab's pam.json, as its reader takes it.
#[derive(Debug, Deserialize)]
struct PamJson {
    nb_dofs: i64,
    #[allow(dead_code)]
    control_period: Option<serde_json::Value>,
    #[allow(dead_code)]
    sensor_period: Option<serde_json::Value>,
    #[allow(dead_code)]
    server_frequency: Option<serde_json::Value>,
    min_pressures_ago: Vec<f64>,
    max_pressures_ago: Vec<f64>,
    min_pressures_antago: Vec<f64>,
    max_pressures_antago: Vec<f64>,
}

impl RobotConfig {
    /// The Pamy2 defaults: the lab's address, pam.json limits (ago min 15000, 15000,
    /// 13000, 13000, max 25000, 21500, 21000, 19000; antago min 16000, 16000, 13000,
    /// 13000, max 25000, 25000, 21000, 21900), anchors centred in those limits
    /// ([`centred_anchors`]: agonist 20000, 18250, 17000, 16000, antagonist 20500, 20500,
    /// 17000, 17450), `lbic`'s pressure-difference limits, joint ranges of `lbic-arm`.
    pub fn pamy2() -> Self {
        let pressures = with_centred_anchors(PressureLimits {
            ago_min: [15000.0, 15000.0, 13000.0, 13000.0],
            ago_max: [25000.0, 21500.0, 21000.0, 19000.0],
            ant_min: [16000.0, 16000.0, 13000.0, 13000.0],
            ant_max: [25000.0, 25000.0, 21000.0, 21900.0],
            ..PressureLimits::default()
        });
        Self {
            address: PAMY2_ADDRESS.to_string(),
            pressures,
            joint_limits: JointLimits::default(),
            wire: WireMap::default(),
            timing: Timing::default(),
            safety: SafetyThresholds::default(),
            posture: crate::posture::PostureParams::default(),
            realtime: crate::rt::RtRequest::default(),
        }
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.address.trim().is_empty() {
            return Err(invalid("address", "is empty"));
        }
        if let Err(e) = self.posture.validate() {
            return Err(invalid("posture", e));
        }
        let p = &self.pressures;
        let lo_units = bar_to_units(MIN_BAR);
        let hi_units = bar_to_units(MAX_BAR);
        for (name, arr) in [
            ("ago_min", &p.ago_min),
            ("ago_max", &p.ago_max),
            ("ant_min", &p.ant_min),
            ("ant_max", &p.ant_max),
            ("anchor_ago", &p.anchor_ago),
            ("anchor_ant", &p.anchor_ant),
        ] {
            for (d, &v) in arr.iter().enumerate() {
                if !(v.is_finite() && v >= lo_units - 1e-6 && v <= hi_units + 1e-6) {
                    return Err(invalid(
                        format!("pressures.{name}[{d}]"),
                        format!(
                            "{v} is outside the robot's {MIN_BAR}-{MAX_BAR} bar window ({lo_units:.0}..{hi_units:.0} units)"
                        ),
                    ));
                }
            }
        }
        for d in 0..NUM_DOFS {
            if p.ago_min[d] > p.ago_max[d] {
                return Err(invalid(
                    format!("pressures.ago_min[{d}]"),
                    format!("{} exceeds ago_max {}", p.ago_min[d], p.ago_max[d]),
                ));
            }
            if p.ant_min[d] > p.ant_max[d] {
                return Err(invalid(
                    format!("pressures.ant_min[{d}]"),
                    format!("{} exceeds ant_max {}", p.ant_min[d], p.ant_max[d]),
                ));
            }
        }
        p.validate().map_err(|e| match e {
            lbic_arm::ArmError::InvalidParameter { field, reason } => {
                invalid(format!("pressures.{field}"), reason)
            }
            other => invalid("pressures", other.to_string()),
        })?;
        self.joint_limits
            .validate()
            .map_err(|e| invalid("joint_limits", e.to_string()))?;
        self.wire.validate()?;
        self.timing.validate()?;
        let s = &self.safety;
        if !(s.min_supply_bar.is_finite() && s.min_supply_bar >= 0.0) {
            return Err(invalid(
                "safety.min_supply_bar",
                format!("must be finite and >= 0, got {}", s.min_supply_bar),
            ));
        }
        Ok(())
    }

    /// Minimum pressures per DoF, `[agonist, antagonist]`, units (logical order).
    pub fn min_pressures(&self) -> [[f64; 2]; NUM_DOFS] {
        std::array::from_fn(|d| [self.pressures.ago_min[d], self.pressures.ant_min[d]])
    }

    /// Anchor pressures per DoF, `[agonist, antagonist]`, units (logical order).
    pub fn anchor_pressures(&self) -> [[f64; 2]; NUM_DOFS] {
        std::array::from_fn(|d| [self.pressures.anchor_ago[d], self.pressures.anchor_ant[d]])
    }

    /// The per-field limits of the command telegram (bar, wire order).
    pub fn wire_limits(&self) -> WireLimits {
        let max = std::array::from_fn(|d| [self.pressures.ago_max[d], self.pressures.ant_max[d]]);
        WireLimits::from_units(
            self.wire.to_wire(self.min_pressures()),
            self.wire.to_wire(max),
        )
    }

    /// Parses a configuration from JSON text, either format (see the module doc), and
    /// validates it. `origin` names the source in errors.
    pub fn from_json_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let parse_err = |e: serde_json::Error| ConfigError::Parse {
            path: origin.to_string(),
            reason: e.to_string(),
        };
        let value: serde_json::Value = serde_json::from_str(text).map_err(parse_err)?;
        let is_lab = value.get("min_pressures_ago").is_some() || value.get("nb_dofs").is_some();
        let cfg = if is_lab {
            let pam: PamJson = serde_json::from_value(value).map_err(parse_err)?;
            Self::pamy2().with_pam_json(&pam)
        } else {
            serde_json::from_value::<Self>(value).map_err(parse_err)
        };
        let with_path = |e: ConfigError| match e {
            ConfigError::Invalid { field, reason, .. } => ConfigError::Invalid {
                path: Some(origin.to_string()),
                field,
                reason,
            },
            other => other,
        };
        let cfg = cfg.map_err(with_path)?;
        cfg.validate().map_err(with_path)?;
        Ok(cfg)
    }

    /// Reads and validates a configuration file (our JSON or the lab's pam.json).
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Read {
            path: origin.clone(),
            reason: e.to_string(),
        })?;
        Self::from_json_str(&text, &origin)
    }

    fn with_pam_json(mut self, pam: &PamJson) -> Result<Self, ConfigError> {
        if pam.nb_dofs != NUM_DOFS as i64 {
            return Err(invalid(
                "nb_dofs",
                format!("must be {NUM_DOFS}, got {}", pam.nb_dofs),
            ));
        }
        let lo_units = bar_to_units(MIN_BAR);
        let hi_units = bar_to_units(MAX_BAR);
        let take = |name: &str, v: &[f64]| -> Result<[f64; NUM_DOFS], ConfigError> {
            if v.len() != NUM_DOFS {
                return Err(invalid(
                    name,
                    format!("must have {NUM_DOFS} values, got {}", v.len()),
                ));
            }
            let mut out = [0.0; NUM_DOFS];
            for d in 0..NUM_DOFS {
                let x = v[d];
                if !(x.is_finite() && x.fract() == 0.0) {
                    return Err(invalid(
                        format!("{name}[{d}]"),
                        format!("must be an integer pressure, got {x}"),
                    ));
                }
                if !(lo_units - 1e-6..=hi_units + 1e-6).contains(&x) {
                    return Err(invalid(
                        format!("{name}[{d}]"),
                        format!(
                            "{x} is outside the robot's {MIN_BAR}-{MAX_BAR} bar window ({lo_units:.0}..{hi_units:.0} units)"
                        ),
                    ));
                }
                out[d] = x;
            }
            Ok(out)
        };
        self.pressures.ago_min = take("min_pressures_ago", &pam.min_pressures_ago)?;
        self.pressures.ago_max = take("max_pressures_ago", &pam.max_pressures_ago)?;
        self.pressures.ant_min = take("min_pressures_antago", &pam.min_pressures_antago)?;
        self.pressures.ant_max = take("max_pressures_antago", &pam.max_pressures_antago)?;
        self.pressures = with_centred_anchors(self.pressures);
        Ok(self)
    }
}

/// Anchors (rest pressures) centred in each muscle's limits, units:
/// `anchor = floor((min + max) / 2)` per muscle and DoF (an integer pressure, as pam.json
/// holds).
///
/// With `p_ago = anchor_ago + u` and `p_ant = anchor_ant - u`, DoF d admits
/// `max(ago_min - anchor_ago, anchor_ant - ant_max) <= u <= min(ago_max - anchor_ago,
/// anchor_ant - ant_min)` (then cut by `u_min`/`u_max`). Centring each muscle makes both
/// muscles' intervals symmetric about `u = 0`, so their intersection is `|u| <=
/// min(ago_max - ago_min, ant_max - ant_min) / 2`: centred on rest and as wide as any
/// choice of anchors allows (the intersection of two intervals is never wider than the
/// narrower one). The rule and Pamy2's resulting ranges are in docs/hardware.md.
pub fn centred_anchors(p: &PressureLimits) -> ([f64; NUM_DOFS], [f64; NUM_DOFS]) {
    let mid = |lo: f64, hi: f64| ((lo + hi) / 2.0).floor();
    (
        std::array::from_fn(|d| mid(p.ago_min[d], p.ago_max[d])),
        std::array::from_fn(|d| mid(p.ant_min[d], p.ant_max[d])),
    )
}

/// `p` with its anchors replaced by [`centred_anchors`].
pub fn with_centred_anchors(p: PressureLimits) -> PressureLimits {
    let (anchor_ago, anchor_ant) = centred_anchors(&p);
    PressureLimits {
        anchor_ago,
        anchor_ant,
        ..p
    }
}

/// Parses a robot address given as `udp://HOST:PORT` or `HOST:PORT`.
pub fn parse_robot_url(url: &str) -> Result<String, ConfigError> {
    let rest = url.strip_prefix("udp://").unwrap_or(url);
    match rest.rsplit_once(':') {
        Some((host, port))
            if !host.is_empty() && !host.contains("://") && port.parse::<u16>().is_ok() =>
        {
            Ok(rest.to_string())
        }
        _ => Err(invalid("robot", format!("`{url}` is not udp://HOST:PORT"))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The lab's Pamy2 pam.json as published, key for key, with DoF3's antagonist maximum
    /// as the issue gives it (21900).
    const LAB_PAM_JSON: &str = r#"{
        "control_period": -1,
        "max_pressures_ago": [25000, 21500, 21000, 19000],
        "max_pressures_antago": [25000, 25000, 21000, 21900],
        "min_pressures_ago": [15000, 15000, 13000, 13000],
        "min_pressures_antago": [16000, 16000, 13000, 13000],
        "nb_dofs": 4,
        "sensor_period": -1,
        "server_frequency": -1
    }"#;

    #[test]
    fn pamy2_defaults_validate_and_match_the_issue() {
        let c = RobotConfig::pamy2();
        c.validate().unwrap();
        assert_eq!(c.address, "192.168.0.110:4700");
        assert_eq!(c.pressures.ant_max[3], 21900.0);
        assert_eq!(c.timing.exchange_period_us, 2000);
        assert_eq!(c.min_pressures()[1], [15000.0, 16000.0]);
        // The anchors centred in the limits, and the admissible pressure differences they
        // leave (docs/hardware.md).
        assert_eq!(c.pressures.anchor_ago, [20000.0, 18250.0, 17000.0, 16000.0]);
        assert_eq!(c.pressures.anchor_ant, [20500.0, 20500.0, 17000.0, 17450.0]);
        assert_eq!(
            c.pressures.u_ranges(),
            (
                [-4500.0, -3250.0, -4000.0, -3000.0],
                [4500.0, 3250.0, 4000.0, 3000.0]
            )
        );
        // lbic's simulated-arm anchors in the same limits left DoF1 +300 units one way.
        let lbic_anchors = PressureLimits {
            anchor_ago: PressureLimits::default().anchor_ago,
            anchor_ant: PressureLimits::default().anchor_ant,
            ..c.pressures
        };
        assert_eq!(lbic_anchors.u_range(1), (-5700.0, 300.0));
    }

    /// The half-width of the narrower muscle's range, and the u limits.
    fn best_half_width(p: &PressureLimits, d: usize) -> (f64, f64) {
        let h = ((p.ago_max[d] - p.ago_min[d]).min(p.ant_max[d] - p.ant_min[d]) / 2.0).floor();
        (h.min(-p.u_min[d]), h.min(p.u_max[d]))
    }

    #[test]
    fn centred_anchors_give_the_widest_range_centred_on_rest() {
        // Closed form: with integer limits the range is -h..+h, h the half-width of the
        // narrower muscle (rounded down), cut by u_min/u_max.
        let c = RobotConfig::pamy2();
        for d in 0..NUM_DOFS {
            let (lo, hi) = c.pressures.u_range(d);
            let (hl, hh) = best_half_width(&c.pressures, d);
            assert!(
                lo >= -hl - 0.5 && lo <= -hl + 0.5 && (hi - hh).abs() <= 0.5,
                "DoF{d}"
            );
        }
        // Against a search over anchors: no pair of anchors in the limits gives DoF d a
        // wider range than the centred ones (grid of 250 units).
        for d in 0..NUM_DOFS {
            let p = c.pressures;
            let (lo, hi) = p.u_range(d);
            let mut best: f64 = 0.0;
            let mut a = p.ago_min[d];
            while a <= p.ago_max[d] {
                let mut b = p.ant_min[d];
                while b <= p.ant_max[d] {
                    let mut q = p;
                    q.anchor_ago[d] = a;
                    q.anchor_ant[d] = b;
                    let (l, h) = q.u_range(d);
                    best = best.max(h - l);
                    b += 250.0;
                }
                a += 250.0;
            }
            assert!(hi - lo >= best - 1e-9, "DoF{d}: {} < {best}", hi - lo);
        }
    }

    /// Two later versions of the lab's Pamy2 pam.json (intelligent-soft-robots/
    /// pam_configuration, `config/pam_interface/pamy2/config/pam.json`, commits 282a118
    /// and 60dc1b7): lbic's simulated-arm anchors lie outside both (DoF1's antagonist
    /// anchor 16300 is below the antagonist minimum, 20500 and 16500).
    const LAB_PAM_JSON_282A118: &str = r#"{"control_period": -1,
        "max_pressures_ago": [22000, 22500, 24800, 21500],
        "max_pressures_antago": [22000, 22500, 24800, 20500],
        "min_pressures_ago": [13500, 18500, 12200, 12600],
        "min_pressures_antago": [13700, 20500, 12200, 12600],
        "nb_dofs": 4, "sensor_period": -1, "server_frequency": -1}"#;
    const LAB_PAM_JSON_60DC1B7: &str = r#"{"control_period": -1,
        "max_pressures_ago": [22000, 21000, 24000, 20500],
        "max_pressures_antago": [22000, 21000, 24000, 20500],
        "min_pressures_ago": [12000, 15500, 13500, 13000],
        "min_pressures_antago": [12500, 16500, 13500, 13000],
        "nb_dofs": 4, "sensor_period": -1, "server_frequency": -1}"#;

    #[test]
    fn a_lab_pam_json_gets_anchors_centred_in_its_limits() {
        for (text, ago, ant, half) in [
            (
                LAB_PAM_JSON_282A118,
                [17750.0, 20500.0, 18500.0, 17050.0],
                [17850.0, 21500.0, 18500.0, 16550.0],
                [4150.0, 1000.0, 6000.0, 3950.0],
            ),
            (
                LAB_PAM_JSON_60DC1B7,
                [17000.0, 18250.0, 18750.0, 16750.0],
                [17250.0, 18750.0, 18750.0, 16750.0],
                [4500.0, 2250.0, 5250.0, 3750.0],
            ),
        ] {
            let c = RobotConfig::from_json_str(text, "pam.json").unwrap();
            assert_eq!(c.pressures.anchor_ago, ago);
            assert_eq!(c.pressures.anchor_ant, ant);
            let (lo, hi) = c.pressures.u_ranges();
            assert_eq!(hi, half);
            assert_eq!(lo, half.map(|h| -h));
            // With lbic's simulated-arm anchors the file would not load at all.
            let mut kept = c.clone();
            kept.pressures.anchor_ago = PressureLimits::default().anchor_ago;
            kept.pressures.anchor_ant = PressureLimits::default().anchor_ant;
            assert!(kept.validate().is_err());
        }
        // Our own format keeps the anchors it gives.
        let mut own = RobotConfig::pamy2();
        own.pressures.anchor_ago[0] = 19000.0;
        let text = serde_json::to_string(&own).unwrap();
        let back = RobotConfig::from_json_str(&text, "own.json").unwrap();
        assert_eq!(back.pressures.anchor_ago[0], 19000.0);
    }

    #[test]
    fn lab_pam_json_is_accepted() {
        let c = RobotConfig::from_json_str(LAB_PAM_JSON, "pam.json").unwrap();
        assert_eq!(c, RobotConfig::pamy2());
        let changed = LAB_PAM_JSON.replace(
            "[15000, 15000, 13000, 13000]",
            "[14000, 15000, 13000, 13000]",
        );
        let c = RobotConfig::from_json_str(&changed, "pam.json").unwrap();
        assert_eq!(c.pressures.ago_min[0], 14000.0);
    }

    #[test]
    fn lab_typo_is_refused_with_the_field_named() {
        // The public file's DoF3 antagonist maximum reads 219000 (42 bar).
        let typo = LAB_PAM_JSON.replace("21000, 21900]", "21000, 219000]");
        let e = RobotConfig::from_json_str(&typo, "pam.json")
            .unwrap_err()
            .to_string();
        assert!(e.contains("pam.json"), "{e}");
        assert!(e.contains("max_pressures_antago[3]"), "{e}");
        assert!(e.contains("219000"), "{e}");
        let short = LAB_PAM_JSON.replace("[16000, 16000, 13000, 13000]", "[16000, 16000]");
        let e = RobotConfig::from_json_str(&short, "x.json")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("min_pressures_antago") && e.contains("got 2"),
            "{e}"
        );
        let dofs = LAB_PAM_JSON.replace("\"nb_dofs\": 4", "\"nb_dofs\": 3");
        let e = RobotConfig::from_json_str(&dofs, "x.json")
            .unwrap_err()
            .to_string();
        assert!(e.contains("nb_dofs"), "{e}");
        let frac = LAB_PAM_JSON.replace("[25000, 21500", "[25000.5, 21500");
        let e = RobotConfig::from_json_str(&frac, "x.json")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("max_pressures_ago[0]") && e.contains("integer"),
            "{e}"
        );
    }

    #[test]
    fn own_format_round_trips_and_refuses_unknown_keys() {
        let mut c = RobotConfig::pamy2();
        c.address = "127.0.0.1:4700".into();
        c.timing.reply_deadline_ms = 30.0;
        let text = serde_json::to_string_pretty(&c).unwrap();
        let back = RobotConfig::from_json_str(&text, "own.json").unwrap();
        // serde_json's default float parsing may move a value by one ulp.
        for d in 0..NUM_DOFS {
            assert!((back.joint_limits.min_rad[d] - c.joint_limits.min_rad[d]).abs() < 1e-12);
            assert!((back.joint_limits.max_rad[d] - c.joint_limits.max_rad[d]).abs() < 1e-12);
        }
        assert_eq!(
            RobotConfig {
                joint_limits: c.joint_limits,
                ..back
            },
            c
        );
        // Sections may give some fields only.
        let t = RobotConfig::from_json_str(r#"{"timing": {"reply_deadline_ms": 200.0}}"#, "t.json")
            .unwrap();
        assert_eq!(t.timing.reply_deadline_ms, 200.0);
        assert_eq!(t.timing.stop_ramp_s, Timing::default().stop_ramp_s);
        let partial = r#"{"address": "10.0.0.2:4700", "safety": {"max_consecutive_malformed": 3, "max_total_malformed": 9, "min_supply_bar": 5.0, "error_mask": 255}}"#;
        let p = RobotConfig::from_json_str(partial, "p.json").unwrap();
        assert_eq!(p.safety.min_supply_bar, 5.0);
        assert_eq!(p.pressures, RobotConfig::pamy2().pressures);
        let e = RobotConfig::from_json_str(r#"{"adress": "x:1"}"#, "t.json")
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.json") && e.contains("adress"), "{e}");
    }

    #[test]
    fn bad_values_are_named() {
        let mut c = RobotConfig::pamy2();
        c.pressures.anchor_ant[2] = 22000.0;
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("pressures.anchor_ant[2]"), "{e}");
        let mut c = RobotConfig::pamy2();
        c.wire.angle_sign[1] = 0.5;
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("wire.angle_sign[1]")
        );
        let mut c = RobotConfig::pamy2();
        c.timing.reply_deadline_ms = 1.0;
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("timing.reply_deadline_ms")
        );
        let mut c = RobotConfig::pamy2();
        c.pressures.ago_max[0] = 30000.0;
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("pressures.ago_max[0]")
        );
        let e = RobotConfig::load(Path::new("/nonexistent/robot.json"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nonexistent/robot.json"), "{e}");
    }

    #[test]
    fn a_lost_link_shortens_the_stop_ramp_and_older_files_get_the_default() {
        let t = Timing::default();
        assert_eq!(t.stop_ramp_s_for(false), t.stop_ramp_s);
        assert_eq!(
            t.stop_ramp_s_for(true),
            t.lost_link_ramp_s.min(t.stop_ramp_s)
        );
        assert!(t.stop_ramp_s_for(true) < 1.0);
        let short = Timing {
            stop_ramp_s: 0.2,
            ..t
        };
        assert_eq!(short.stop_ramp_s_for(true), 0.2);
        // A section with some fields only (here one written before the field existed).
        let mut v = serde_json::to_value(t).unwrap();
        v.as_object_mut().unwrap().remove("lost_link_ramp_s");
        let back: Timing = serde_json::from_value(v).unwrap();
        assert_eq!(back, t);
        let mut c = RobotConfig::pamy2();
        c.timing.lost_link_ramp_s = f64::NAN;
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("timing.lost_link_ramp_s"), "{e}");
    }

    #[test]
    fn wire_map_inverts() {
        let w = WireMap::default();
        for d in 0..NUM_DOFS {
            for q in [-2.0, -0.3, 0.0, 0.514884, 1.2, 3.0] {
                let deg = w.rad_to_angle_deg(d, q);
                assert!((w.angle_to_rad(d, deg) - q).abs() < 1e-12, "DoF{d} {q}");
            }
            let s = w.radps_to_speed_degps(d, 1.5);
            assert!((w.speed_to_radps(d, s) - 1.5).abs() < 1e-12);
        }
        // DoF3's muscles swap on the wire; the limits follow.
        let p = [[1.0, 2.0]; NUM_DOFS];
        assert_eq!(w.to_wire(p)[3], [2.0, 1.0]);
        assert_eq!(w.to_wire(p)[0], [1.0, 2.0]);
        let lim = RobotConfig::pamy2().wire_limits();
        assert_eq!(lim.max_bar[3][0], units_to_bar(21900.0) as f32);
        assert_eq!(lim.max_bar[3][1], units_to_bar(19000.0) as f32);
        // The lab's offsets: raw 0 deg on DoF0 reads +5.37 deg.
        assert!((w.angle_to_rad(0, 0.0) - 5.37f64.to_radians()).abs() < 1e-12);
    }

    #[test]
    fn robot_urls() {
        assert_eq!(
            parse_robot_url("udp://127.0.0.1:4700").unwrap(),
            "127.0.0.1:4700"
        );
        assert_eq!(parse_robot_url("localhost:9").unwrap(), "localhost:9");
        assert!(
            parse_robot_url("udp://nohost")
                .unwrap_err()
                .to_string()
                .contains("udp://HOST:PORT")
        );
        assert!(parse_robot_url("tcp://a:99999").is_err());
        assert!(parse_robot_url("tcp://a:99").is_err());
    }
}
