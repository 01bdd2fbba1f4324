//! Planner parameters (immutable, validated, serde with `deny_unknown_fields`).
//!
//! Defaults follow FACTS.md (the authors' code values for alpha; the paper's 5 m/s hit
//! speed, T2 = 1.5 s, T3 = 0.2 s). [`PlanConfig::paper`] gives the paper's text variant
//! (alpha = 1 on theta for both motion segments, 0 elsewhere).

use lbic_arm::{ArmGeometry, ArmScene, JointLimits, REST_Q_RAD};
use lbic_core::CONTROL_DT_S;
use serde::{Deserialize, Serialize};

use crate::error::PlanError;

/// Latest interception time a plan accepts, s (plan time from the launch; a ball flight
/// lasts a second or two).
pub const MAX_T_HIT_S: f64 = 10.0;

/// Longest return (`t_back_s`) and hold (`t_hold_s`) segments, s.
pub const MAX_SEGMENT_S: f64 = 10.0;

/// Shortest and longest reference sample period `dt_s`, s (10 kHz .. 10 Hz).
pub const DT_RANGE_S: (f64, f64) = (1e-4, 0.1);

/// Most samples one joint reference may hold (about 130 MB of samples): with the bounds
/// above a plan holds at most 300 001.
pub const MAX_REFERENCE_SAMPLES: usize = 1_000_000;

/// Penalty weights alpha (1/s) per segment and per cylinder coordinate `[theta, eta, xi]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlphaTable {
    /// Rest (or re-plan start) to the interception point, `[theta, eta, xi]`, 1/s.
    pub go: [f64; 3],
    /// Interception point back to rest, `[theta, eta, xi]`, 1/s.
    pub back: [f64; 3],
    /// Hold at rest, `[theta, eta, xi]`, 1/s (irrelevant for rest-to-rest, kept for completeness).
    pub hold: [f64; 3],
}

impl Default for AlphaTable {
    /// The authors' code values (FACTS.md): theta 6 (go) and 10 (back), eta and xi 1.0,
    /// hold segment 0.1.
    fn default() -> Self {
        Self {
            go: [6.0, 1.0, 1.0],
            back: [10.0, 1.0, 1.0],
            hold: [0.1, 0.1, 0.1],
        }
    }
}

impl AlphaTable {
    /// The paper's text: alpha = 1 on theta for both motion segments, 0 elsewhere.
    pub fn paper() -> Self {
        Self {
            go: [1.0, 0.0, 0.0],
            back: [1.0, 0.0, 0.0],
            hold: [0.0, 0.0, 0.0],
        }
    }
}

/// Which way the racket sweeps through the interception point (sign of `dtheta/dt` at T1).
///
/// `theta = q0` is positive from world `+x` towards `+y` (lbic-arm). The racket's velocity
/// at the hit is `eta dtheta/dt (-sin theta, cos theta, 0) = sign v_hit (-sin theta, cos theta, 0)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum SwingDirection {
    /// `sign = +1` for every target: the racket moves towards `+y`, the net, at every
    /// `|theta| < 90 deg` (the paper: `eta(T1) dtheta(T1) = 5 m/s`, positive; the
    /// robot_ball_2022 logs: `dq0 > 0` at every hit).
    #[default]
    TowardsNet,
    /// Sweep towards the centre line `theta = 0`: `sign = +1` for `theta_hit <= 0` and `-1`
    /// for `theta_hit > 0` (a side-dependent rule; with our frame it moves the racket away
    /// from the net for `theta_hit > 0`).
    TowardsCentre,
    /// The opposite of [`SwingDirection::TowardsCentre`].
    AwayFromCentre,
}

impl SwingDirection {
    /// Sign of `dtheta/dt` at the interception for a target at `theta_hit` (rad).
    pub fn sign(self, theta_hit_rad: f64) -> f64 {
        let towards = if theta_hit_rad <= 0.0 { 1.0 } else { -1.0 };
        match self {
            SwingDirection::TowardsNet => 1.0,
            SwingDirection::TowardsCentre => towards,
            SwingDirection::AwayFromCentre => -towards,
        }
    }
}

/// Parameters of the interception planner.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlanConfig {
    /// Tangential racket speed `eta * |dtheta/dt|` at the interception, m/s (paper: 5; the
    /// authors' code used 4).
    pub v_hit_mps: f64,
    /// Direction of the sweep through the interception point.
    pub swing: SwingDirection,
    /// T2: time from the interception back to rest, s.
    pub t_back_s: f64,
    /// T3: hold at rest after the return, s (0 = no hold segment).
    pub t_hold_s: f64,
    /// Penalty weights per segment and coordinate, 1/s.
    pub alpha: AlphaTable,
    /// Sample period of the joint reference, s (100 Hz).
    pub dt_s: f64,
    /// Shortest allowed segment from the (re-)plan start to the interception, s.
    pub min_segment_s: f64,
    /// Smallest allowed interception radius `eta`, m (`dtheta/dt = v_hit / eta`).
    pub min_eta_m: f64,
    /// Rest posture of DoF0-2 (absolute angles), rad.
    pub rest_q_rad: [f64; 3],
    /// Arm geometry (link lengths, shoulder placement).
    pub geometry: ArmGeometry,
    /// Joint ranges the plan must respect (DoF0-2 are checked).
    pub limits: JointLimits,
}

impl Default for PlanConfig {
    fn default() -> Self {
        Self {
            v_hit_mps: 5.0,
            swing: SwingDirection::TowardsNet,
            t_back_s: 1.5,
            t_hold_s: 0.2,
            alpha: AlphaTable::default(),
            dt_s: CONTROL_DT_S,
            min_segment_s: 0.05,
            min_eta_m: 0.1,
            rest_q_rad: [REST_Q_RAD[0], REST_Q_RAD[1], REST_Q_RAD[2]],
            geometry: ArmGeometry::default(),
            limits: JointLimits::default(),
        }
    }
}

impl PlanConfig {
    /// The paper's text variant: defaults with [`AlphaTable::paper`].
    pub fn paper() -> Self {
        Self {
            alpha: AlphaTable::paper(),
            ..Self::default()
        }
    }

    /// Checks every field; the error names the field and the bound it breaks.
    pub fn validate(&self) -> Result<(), PlanError> {
        let pos = |field: &str, v: f64, unit: &str| -> Result<(), PlanError> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(PlanError::invalid(
                    field,
                    v,
                    &format!("must be finite and > 0 {unit}"),
                ))
            }
        };
        let nonneg = |field: &str, v: f64, unit: &str| -> Result<(), PlanError> {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(PlanError::invalid(
                    field,
                    v,
                    &format!("must be finite and >= 0 {unit}"),
                ))
            }
        };
        let at_most = |field: &str, v: f64, max: f64, unit: &str| -> Result<(), PlanError> {
            if v <= max {
                Ok(())
            } else {
                Err(PlanError::invalid(
                    field,
                    v,
                    &format!("must be at most {max} {unit}"),
                ))
            }
        };
        nonneg("v_hit_mps", self.v_hit_mps, "m/s")?;
        at_most("v_hit_mps", self.v_hit_mps, 50.0, "m/s")?;
        pos("t_back_s", self.t_back_s, "s")?;
        at_most("t_back_s", self.t_back_s, MAX_SEGMENT_S, "s")?;
        nonneg("t_hold_s", self.t_hold_s, "s")?;
        at_most("t_hold_s", self.t_hold_s, MAX_SEGMENT_S, "s")?;
        let (dt_lo, dt_hi) = DT_RANGE_S;
        if !(self.dt_s.is_finite() && self.dt_s >= dt_lo && self.dt_s <= dt_hi) {
            return Err(PlanError::invalid(
                "dt_s",
                self.dt_s,
                &format!("must be in [{dt_lo}, {dt_hi}] s (the sample period)"),
            ));
        }
        nonneg("min_segment_s", self.min_segment_s, "s")?;
        at_most("min_segment_s", self.min_segment_s, MAX_T_HIT_S, "s")?;
        pos("min_eta_m", self.min_eta_m, "m")?;
        for (name, row) in [
            ("alpha.go", self.alpha.go),
            ("alpha.back", self.alpha.back),
            ("alpha.hold", self.alpha.hold),
        ] {
            for (i, &a) in row.iter().enumerate() {
                nonneg(&format!("{name}[{i}]"), a, "1/s")?;
            }
        }
        let arm = |e: lbic_arm::ArmError| PlanError::InvalidParameter {
            field: "geometry/limits".into(),
            value: f64::NAN,
            reason: e.to_string(),
        };
        self.geometry.validate().map_err(arm)?;
        self.limits.validate().map_err(arm)?;
        for d in 0..3 {
            let q = self.rest_q_rad[d];
            if !(q.is_finite() && self.limits.check(d, q).is_ok()) {
                return Err(PlanError::invalid(
                    &format!("rest_q_rad[{d}]"),
                    q,
                    &format!(
                        "must lie in the joint range {}..{} rad",
                        self.limits.min_rad[d], self.limits.max_rad[d]
                    ),
                ));
            }
        }
        let [eta, _] = self
            .geometry
            .planar_fk(self.rest_q_rad[1], self.rest_q_rad[2]);
        if eta < self.min_eta_m {
            return Err(PlanError::invalid(
                "rest_q_rad",
                eta,
                "rest end-effector radius must be >= min_eta_m",
            ));
        }
        Ok(())
    }
}

/// The planner's own settings, without the arm: a [`PlanConfig`] is these plus the arm of
/// the scene ([`PlanConfig::for_arm`]). The interception loop and the label generation
/// configure the planner this way, so that its geometry, rest posture and joint ranges are
/// always those of the one scene (`lbic_arm::ArmScene`). Fields and defaults as in
/// [`PlanConfig`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlanTuning {
    /// Tangential racket speed at the interception, m/s (5).
    pub v_hit_mps: f64,
    /// Direction of the sweep through the interception point.
    pub swing: SwingDirection,
    /// T2: time from the interception back to rest, s (1.5).
    pub t_back_s: f64,
    /// T3: hold at rest after the return, s (0.2).
    pub t_hold_s: f64,
    /// Penalty weights per segment and coordinate, 1/s.
    pub alpha: AlphaTable,
    /// Sample period of the joint reference, s (0.01).
    pub dt_s: f64,
    /// Shortest allowed segment from the (re-)plan start to the interception, s (0.05).
    pub min_segment_s: f64,
    /// Smallest allowed interception radius `eta`, m (0.1).
    pub min_eta_m: f64,
}

impl Default for PlanTuning {
    fn default() -> Self {
        PlanConfig::default().tuning()
    }
}

impl PlanTuning {
    /// The paper's text variant ([`PlanConfig::paper`]).
    pub fn paper() -> Self {
        PlanConfig::paper().tuning()
    }
}

impl PlanConfig {
    /// The planner for `arm`: its geometry, the rest posture of DoF0-2 and its joint ranges,
    /// with the settings `tuning`.
    pub fn for_arm(tuning: &PlanTuning, arm: &ArmScene) -> Self {
        let t = *tuning;
        Self {
            v_hit_mps: t.v_hit_mps,
            swing: t.swing,
            t_back_s: t.t_back_s,
            t_hold_s: t.t_hold_s,
            alpha: t.alpha,
            dt_s: t.dt_s,
            min_segment_s: t.min_segment_s,
            min_eta_m: t.min_eta_m,
            rest_q_rad: arm.rest_q3_rad(),
            geometry: arm.geometry,
            limits: arm.joint_limits,
        }
    }

    /// The settings without the arm (the inverse of [`PlanConfig::for_arm`]).
    pub fn tuning(&self) -> PlanTuning {
        PlanTuning {
            v_hit_mps: self.v_hit_mps,
            swing: self.swing,
            t_back_s: self.t_back_s,
            t_hold_s: self.t_hold_s,
            alpha: self.alpha,
            dt_s: self.dt_s,
            min_segment_s: self.min_segment_s,
            min_eta_m: self.min_eta_m,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tuning_and_arm_make_the_config_back() {
        let c = PlanConfig::paper();
        let arm = ArmScene::default();
        assert_eq!(PlanConfig::for_arm(&c.tuning(), &arm), c);
        let mut moved = arm;
        moved.geometry.shoulder_in_world_m[2] = 1.3;
        moved.rest_q_rad[1] = 0.6;
        let m = PlanConfig::for_arm(&PlanTuning::paper(), &moved);
        assert_eq!(m.geometry.shoulder_in_world_m[2], 1.3);
        assert_eq!(m.rest_q_rad, [REST_Q_RAD[0], 0.6, REST_Q_RAD[2]]);
        assert_eq!(m.tuning(), PlanTuning::paper());
    }

    #[test]
    fn defaults_validate_and_bad_fields_are_named() {
        assert!(PlanConfig::default().validate().is_ok());
        assert!(PlanConfig::paper().validate().is_ok());
        let mut c = PlanConfig::default();
        c.alpha.back[0] = -1.0;
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("alpha.back[0]")
        );
        let c = PlanConfig {
            t_back_s: 0.0,
            ..PlanConfig::default()
        };
        assert!(c.validate().unwrap_err().to_string().contains("t_back_s"));
    }

    #[test]
    fn unbounded_times_and_periods_are_refused_with_their_range() {
        for (c, field, range) in [
            (
                PlanConfig {
                    dt_s: 1e-9,
                    ..PlanConfig::default()
                },
                "dt_s",
                "[0.0001, 0.1] s",
            ),
            (
                PlanConfig {
                    dt_s: 1.0,
                    ..PlanConfig::default()
                },
                "dt_s",
                "[0.0001, 0.1] s",
            ),
            (
                PlanConfig {
                    t_back_s: 1e7,
                    ..PlanConfig::default()
                },
                "t_back_s",
                "at most 10 s",
            ),
            (
                PlanConfig {
                    t_hold_s: 1e7,
                    ..PlanConfig::default()
                },
                "t_hold_s",
                "at most 10 s",
            ),
            (
                PlanConfig {
                    v_hit_mps: 1e9,
                    ..PlanConfig::default()
                },
                "v_hit_mps",
                "at most 50 m/s",
            ),
            (
                PlanConfig {
                    min_segment_s: 1e9,
                    ..PlanConfig::default()
                },
                "min_segment_s",
                "at most 10 s",
            ),
        ] {
            let msg = c.validate().unwrap_err().to_string();
            assert!(
                msg.contains(&format!("`{field}`")) && msg.contains(range),
                "{msg}"
            );
        }
    }

    #[test]
    fn serde_round_trip_and_unknown_fields_rejected() {
        let c = PlanConfig::paper();
        let s = serde_json::to_string(&c).unwrap();
        let back: PlanConfig = serde_json::from_str(&s).unwrap();
        // serde_json's default float parsing may differ in the last bit.
        assert_eq!(back.alpha, c.alpha);
        assert_eq!(back.swing, c.swing);
        for d in 0..4 {
            assert!((back.limits.max_rad[d] - c.limits.max_rad[d]).abs() < 1e-15);
        }
        let partial: PlanConfig = serde_json::from_str(r#"{"v_hit_mps": 4.0}"#).unwrap();
        assert_eq!(partial.v_hit_mps, 4.0);
        assert_eq!(partial.alpha, AlphaTable::default());
        assert!(serde_json::from_str::<PlanConfig>(r#"{"v_hit": 4.0}"#).is_err());
    }

    #[test]
    fn swing_sign_rule() {
        let s = SwingDirection::TowardsCentre;
        assert_eq!(s.sign(0.3), -1.0);
        assert_eq!(s.sign(-0.3), 1.0);
        assert_eq!(s.sign(0.0), 1.0);
        assert_eq!(SwingDirection::AwayFromCentre.sign(0.3), 1.0);
        assert_eq!(SwingDirection::TowardsNet.sign(0.3), 1.0);
        assert_eq!(SwingDirection::TowardsNet.sign(-0.3), 1.0);
        assert_eq!(SwingDirection::default(), SwingDirection::TowardsNet);
    }
}
