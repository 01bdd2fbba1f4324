//! Offline use on recorded or simulated trajectories: run the EKF over a file up
//! to a time, predict the apex after the bounce, and find the apex the data shows.
//! These are the functions behind `lbic ball predict` and the real-data checks.
//!
//! Frames: every data set has its own frame, so the bounce plane (table top +
//! radius, for the ball centre) is estimated from the data itself (the arcs'
//! crossing at the bounce, [`crate::segment::find_bounce`]), and the default
//! impact model is FACTS' Gamma rotated to the flight heading seen by the filter.

use nalgebra::{Matrix6, Vector6};
use serde::{Deserialize, Serialize};

use crate::data::Trajectory;
use crate::ekf::{Ekf, EkfCounts, EkfParams, EkfState};
use crate::error::BallError;
use crate::model::BallModel;
use crate::params::{ImpactModel, TableGeometry};
use crate::predict::{ApexPrediction, PredictParams, predict_apex as predict_from_state};
use crate::segment::{SegmentParams, find_bounce};

/// The apex a recorded trajectory shows (moved to [`crate::apex`], the apex's one home).
pub use crate::apex::observed_apex;

/// Options of [`predict_apex`].
///
/// Spin is not in the filter's model; a data set's lift (backspin) or dip
/// (topspin) can be absorbed by an effective vertical acceleration in
/// `model.flight.g_mps2`, fitted from the flights before the bounce with
/// [`crate::segment::fit_effective_g`] (on the recorded sets it cut the apex-time
/// error from about 25 ms to 4 ms, `examples/real_data.rs`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PredictOptions {
    /// Filter settings.
    pub ekf: EkfParams,
    /// The filter's motion model (its table and Gamma are replaced as below).
    pub model: BallModel,
    /// Table top height of the frame, m (None: estimated from this trajectory's
    /// bounce, or the layout's measured default when it shows none).
    pub table_top_z_m: Option<f64>,
    /// Whether the table is the bounded world-frame table (true: use `model.table`
    /// as is; false: an infinite plane at the table height, for recorded frames).
    pub bounded_table: bool,
    /// Impact Gamma in this frame, row-major (None: FACTS Gamma rotated to the heading).
    pub gamma: Option<[[f64; 3]; 3]>,
    /// Roll-out settings.
    pub predict: PredictParams,
    /// Segmentation settings (for the table estimate).
    pub segment: SegmentParams,
    /// Longest gap between samples the filter bridges, s, whatever the file's own rate
    /// (default 0.25; at most [`crate::ekf::MAX_GAP_S`]). The filter loses the ball after
    /// `ekf.lost_after_missing` median sample intervals or after this, whichever is
    /// shorter; a file whose median interval is longer is refused.
    pub max_gap_s: f64,
}

impl Default for PredictOptions {
    fn default() -> Self {
        Self {
            ekf: EkfParams::default(),
            model: BallModel::default(),
            table_top_z_m: None,
            bounded_table: false,
            gamma: None,
            predict: PredictParams::default(),
            segment: SegmentParams::default(),
            max_gap_s: 0.25,
        }
    }
}

/// Checks the time stamps of `tr`: as many as positions, finite, strictly increasing.
pub fn check_times(tr: &Trajectory) -> Result<(), BallError> {
    let bad = |index: usize, t_s: f64, reason: &'static str| BallError::BadTimeStamp {
        what: tr.source.clone(),
        index,
        t_s,
        reason,
    };
    if tr.t_s.len() != tr.p_m.len() {
        return Err(bad(
            tr.t_s.len().min(tr.p_m.len()),
            f64::NAN,
            "as many time stamps as positions needed",
        ));
    }
    if !tr.t_offset_s.is_finite() {
        return Err(bad(0, tr.t_offset_s, "the file clock offset is not finite"));
    }
    for (i, &t) in tr.t_s.iter().enumerate() {
        if !t.is_finite() {
            return Err(bad(i, t, "not finite"));
        }
        if i > 0 && t <= tr.t_s[i - 1] {
            return Err(bad(i, t, "not after the previous sample"));
        }
    }
    Ok(())
}

/// A prediction on a trajectory file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryPrediction {
    /// Apex after the first bounce, m (file frame).
    pub apex_m: [f64; 3],
    /// Apex time, s, on the file's clock (`t_offset_s` + relative).
    pub t_apex_s: f64,
    /// Apex time relative to the first sample, s.
    pub t_apex_rel_s: f64,
    /// The full prediction (relative clock).
    pub detail: ApexPrediction,
    /// Measurements the filter used, and what it rejected.
    pub counts: EkfCounts,
    /// Bounce-plane height used (ball centre), m.
    pub bounce_plane_z_m: f64,
    /// Time of the last measurement used, relative s.
    pub t_last_s: f64,
}

/// Bounce-plane height (ball centre) of one trajectory, m, from its bounce.
pub fn estimate_bounce_plane(tr: &Trajectory, sp: &SegmentParams) -> Result<f64, BallError> {
    find_bounce(&tr.t_s, &tr.p_m, sp)
        .map(|b| b.p_m.z)
        .ok_or_else(|| BallError::NoBounce {
            what: tr.source.clone(),
        })
}

/// Runs the EKF over the samples of `tr` with relative time `<= until_s`;
/// returns the final state.
pub fn filter_until(tr: &Trajectory, until_s: f64, ekf: &Ekf) -> EkfState {
    let mut st = EkfState::default();
    for (t, p) in tr.t_s.iter().zip(&tr.p_m) {
        if *t > until_s {
            break;
        }
        ekf.update(&mut st, *t, *p);
    }
    st
}

/// Builds the model of a frame: table plane at `bounce_plane_z - radius`, Gamma.
fn frame_model(opts: &PredictOptions, bounce_plane_z_m: f64, heading_rad: f64) -> BallModel {
    let mut model = opts.model;
    if !opts.bounded_table {
        model.table = TableGeometry::plane(bounce_plane_z_m - model.flight.radius_m);
    }
    model.impact = match opts.gamma {
        Some(g) => ImpactModel {
            gamma: g,
            ..ImpactModel::default()
        },
        None => ImpactModel::default().rotated_to_heading(heading_rad),
    };
    model
}

/// Filters `tr` up to `until_s` seconds after its first sample and predicts the
/// apex after the first bounce (same frame and clock as the file).
/// This is `lbic ball predict`. The ball is lost after a gap of
/// `ekf.lost_after_missing` median sample intervals, but never later than
/// `opts.max_gap_s` (an absolute bound, so scaled time stamps cannot stretch it); the
/// time stamps must be finite and increasing ([`check_times`]) and the median interval
/// at most `opts.max_gap_s`.
pub fn predict_apex(
    tr: &Trajectory,
    until_s: f64,
    opts: &PredictOptions,
) -> Result<TrajectoryPrediction, BallError> {
    let (st, model, zc) = filter_state(tr, until_s, opts)?;
    let detail = predict_from_state(
        &model,
        &st.x,
        &st.p,
        st.t_s,
        st.has_bounced(),
        &opts.predict,
    )
    .map_err(|e| BallError::NoApex(e.to_string()))?;
    Ok(TrajectoryPrediction {
        apex_m: detail.apex_m,
        t_apex_s: tr.t_offset_s + detail.t_apex_s,
        t_apex_rel_s: detail.t_apex_s,
        detail,
        counts: st.counts,
        bounce_plane_z_m: zc,
        t_last_s: st.t_s,
    })
}

/// The filter part of [`predict_apex`]: the EKF state after the samples up to
/// `until_s` (relative s), the frame's model it used, and the bounce-plane height (m).
pub fn filter_state(
    tr: &Trajectory,
    until_s: f64,
    opts: &PredictOptions,
) -> Result<(EkfState, BallModel, f64), BallError> {
    if tr.len() < 3 {
        return Err(BallError::TooFewSamples {
            what: tr.source.clone(),
            got: tr.len(),
            need: 3,
        });
    }
    let zc = match opts.table_top_z_m {
        Some(z) => z + opts.model.flight.radius_m,
        None if opts.bounded_table => opts.model.bounce_plane_z_m(),
        None => estimate_bounce_plane(tr, &opts.segment)
            .unwrap_or_else(|_| tr.layout.default_bounce_plane_z_m()),
    };
    check_times(tr)?;
    if !(opts.max_gap_s.is_finite()
        && opts.max_gap_s > 0.0
        && opts.max_gap_s <= crate::ekf::MAX_GAP_S)
    {
        return Err(BallError::Param(crate::error::ParamError {
            field: "max_gap_s",
            value: opts.max_gap_s,
            bound: "in (0, 1] s",
        }));
    }
    let mut dts: Vec<f64> = tr.t_s.windows(2).map(|w| w[1] - w[0]).collect();
    dts.sort_by(f64::total_cmp);
    let med_dt = dts[dts.len() / 2];
    if med_dt > opts.max_gap_s {
        return Err(BallError::SampleInterval {
            what: tr.source.clone(),
            median_s: med_dt,
            max_gap_s: opts.max_gap_s,
        });
    }
    // First pass with a provisional model to learn the heading, then the real pass.
    let mut ep = opts.ekf;
    // The loss criterion: `lost_after_missing` median intervals, at most `max_gap_s`.
    ep.nominal_rate_hz = (1.0 / med_dt).max(f64::from(ep.lost_after_missing) / opts.max_gap_s);
    let ekf0 = Ekf::new(ep, frame_model(opts, zc, -std::f64::consts::FRAC_PI_2))?;
    let st0 = filter_until(tr, until_s, &ekf0);
    if !st0.is_tracking() {
        return Err(BallError::TooFewSamples {
            what: format!("{} up to {until_s} s (no track)", tr.source),
            got: st0.counts.accepted as usize,
            need: 2,
        });
    }
    let heading = st0.x[4].atan2(st0.x[3]);
    let model = frame_model(opts, zc, heading);
    let ekf = Ekf::new(ep, model)?;
    let st = filter_until(tr, until_s, &ekf);
    if !st.is_tracking() {
        return Err(BallError::TooFewSamples {
            what: format!("{} up to {until_s} s (no track)", tr.source),
            got: st.counts.accepted as usize,
            need: 2,
        });
    }
    Ok((st, model, zc))
}

/// Predicts from an explicit state (for callers with their own filter):
/// thin wrapper over [`crate::predict::predict_apex`].
pub fn predict_from(
    model: &BallModel,
    x: &Vector6<f64>,
    p: &Matrix6<f64>,
    t_s: f64,
    bounced: bool,
    pp: &PredictParams,
) -> Result<ApexPrediction, BallError> {
    predict_from_state(model, x, p, t_s, bounced, pp).map_err(|e| BallError::NoApex(e.to_string()))
}
