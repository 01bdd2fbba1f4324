//! The simulated vision system: time-stamped position measurements of the true
//! ball at a fixed rate (default 180 Hz, as the lab's cameras), with Gaussian
//! noise (1.5 mm per axis), a fixed latency (the stamp is the capture time, the
//! sample becomes available `latency_s` later), independent dropouts, short
//! occlusion gaps and rare outliers.
//!
//! Per frame k at `t_k = t_first + k / rate_hz` (while the ball is simulated):
//! - inside an occlusion gap: nothing; a gap starts with probability
//!   `occlusion_start_prob` per frame and lasts `U{1..occlusion_max_frames}` frames;
//! - else dropped with probability `dropout_prob`;
//! - else `z = p(t_k) + n`, `n ~ N(0, noise_sd_m^2 I)`; with probability
//!   `outlier_prob` it is replaced by `p(t_k) + N(0, outlier_sd_m^2 I)`.

use lbic_ball::ParamError;
use rand::{Rng, RngExt};
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use super::truth::TruthTrajectory;

/// Vision parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VisionParams {
    /// Frame rate, Hz (180).
    pub rate_hz: f64,
    /// Time of the first frame after launch, s (0.02).
    pub first_frame_s: f64,
    /// Measurement noise per axis, m (0.0015).
    pub noise_sd_m: f64,
    /// Delay between capture and availability, s (0.015).
    pub latency_s: f64,
    /// Probability that a single frame is lost (0.03).
    pub dropout_prob: f64,
    /// Probability per frame that an occlusion gap starts (0.01).
    pub occlusion_start_prob: f64,
    /// Longest occlusion gap, frames (8).
    pub occlusion_max_frames: u32,
    /// Probability that a frame is an outlier (0.005).
    pub outlier_prob: f64,
    /// Spread of an outlier around the truth, m (0.3).
    pub outlier_sd_m: f64,
}

impl Default for VisionParams {
    fn default() -> Self {
        Self {
            rate_hz: 180.0,
            first_frame_s: 0.02,
            noise_sd_m: 0.0015,
            latency_s: 0.015,
            dropout_prob: 0.03,
            occlusion_start_prob: 0.01,
            occlusion_max_frames: 8,
            outlier_prob: 0.005,
            outlier_sd_m: 0.3,
        }
    }
}

impl VisionParams {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ParamError> {
        let prob = |v: f64| v.is_finite() && (0.0..=1.0).contains(&v);
        let chk = |c: bool, f: &'static str, v: f64, b: &'static str| {
            if c {
                Ok(())
            } else {
                Err(ParamError {
                    field: f,
                    value: v,
                    bound: b,
                })
            }
        };
        chk(
            self.rate_hz.is_finite() && self.rate_hz > 0.0 && self.rate_hz <= 10_000.0,
            "vision.rate_hz",
            self.rate_hz,
            "in (0, 10000]",
        )?;
        chk(
            self.first_frame_s.is_finite() && self.first_frame_s >= 0.0,
            "vision.first_frame_s",
            self.first_frame_s,
            ">= 0",
        )?;
        chk(
            self.noise_sd_m.is_finite() && self.noise_sd_m >= 0.0,
            "vision.noise_sd_m",
            self.noise_sd_m,
            ">= 0",
        )?;
        chk(
            self.latency_s.is_finite() && self.latency_s >= 0.0,
            "vision.latency_s",
            self.latency_s,
            ">= 0",
        )?;
        chk(
            prob(self.dropout_prob),
            "vision.dropout_prob",
            self.dropout_prob,
            "in [0, 1]",
        )?;
        chk(
            prob(self.occlusion_start_prob),
            "vision.occlusion_start_prob",
            self.occlusion_start_prob,
            "in [0, 1]",
        )?;
        chk(
            prob(self.outlier_prob),
            "vision.outlier_prob",
            self.outlier_prob,
            "in [0, 1]",
        )?;
        chk(
            self.outlier_sd_m.is_finite() && self.outlier_sd_m >= 0.0,
            "vision.outlier_sd_m",
            self.outlier_sd_m,
            ">= 0",
        )
    }
}

/// One vision sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VisionSample {
    /// Capture time stamp, s (launch clock).
    pub t_s: f64,
    /// Time the sample becomes available, s (`t_s + latency_s`).
    pub available_s: f64,
    /// Measured position, m.
    pub p_m: [f64; 3],
    /// True position at `t_s`, m (for evaluation only).
    pub truth_m: [f64; 3],
    /// True when this sample was generated as an outlier.
    pub is_outlier: bool,
}

/// Measures `truth` with the vision model, until `until_s` (or the end of the truth).
pub fn observe<R: Rng + ?Sized>(
    truth: &TruthTrajectory,
    params: &VisionParams,
    until_s: f64,
    rng: &mut R,
) -> Result<Vec<VisionSample>, ParamError> {
    params.validate()?;
    let end = truth.samples.last().map_or(0.0, |s| s.0).min(until_s);
    let dt = 1.0 / params.rate_hz;
    let noise = Normal::new(0.0, params.noise_sd_m).map_err(|_| ParamError {
        field: "vision.noise_sd_m",
        value: params.noise_sd_m,
        bound: ">= 0",
    })?;
    let outl = Normal::new(0.0, params.outlier_sd_m).map_err(|_| ParamError {
        field: "vision.outlier_sd_m",
        value: params.outlier_sd_m,
        bound: ">= 0",
    })?;
    let mut out = Vec::new();
    let mut occluded_left = 0u32;
    let mut k = 0u64;
    loop {
        let t = params.first_frame_s + k as f64 * dt;
        k += 1;
        if t > end {
            break;
        }
        if occluded_left > 0 {
            occluded_left -= 1;
            continue;
        }
        if params.occlusion_max_frames > 0 && rng.random::<f64>() < params.occlusion_start_prob {
            occluded_left = rng.random_range(1..=params.occlusion_max_frames) - 1;
            continue;
        }
        if rng.random::<f64>() < params.dropout_prob {
            continue;
        }
        let Some(s) = truth.state_at(t) else { continue };
        let is_outlier = rng.random::<f64>() < params.outlier_prob;
        let d = if is_outlier { &outl } else { &noise };
        let p = [
            s.p.x + d.sample(rng),
            s.p.y + d.sample(rng),
            s.p.z + d.sample(rng),
        ];
        out.push(VisionSample {
            t_s: t,
            available_s: t + params.latency_s,
            p_m: p,
            truth_m: [s.p.x, s.p.y, s.p.z],
            is_outlier,
        });
    }
    Ok(out)
}
