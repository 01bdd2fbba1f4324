//! The sampled joint reference `y_des` (100 Hz) and its CSV form.

use std::fmt::Write as _;

/// One sample of the joint reference.
///
/// Laid out as 16 consecutive `f64` in the field order (`repr(C)`: `t_s`, `q_rad`,
/// `q_rel_rad`, `dq_radps`, `ddq_radps2`, `cyl`), which the planner's vectorised row
/// writer relies on.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C)]
pub struct RefSample {
    /// Plan time (from the launch, i.e. the start of the first plan), s.
    pub t_s: f64,
    /// Absolute joint angles q0..q2, rad.
    pub q_rad: [f64; 3],
    /// Joint angles relative to the rest posture, `q - q_rest`, rad (the ILC's `y_des`).
    pub q_rel_rad: [f64; 3],
    /// Joint rates, rad/s.
    pub dq_radps: [f64; 3],
    /// Joint accelerations, rad/s^2.
    pub ddq_radps2: [f64; 3],
    /// Cylinder coordinates `[theta rad, eta m, xi m]` of the end effector.
    pub cyl: [f64; 3],
}

/// A joint reference of DoF0-2 on the grid `t_k = k * dt_s` covering a plan's span.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct JointReference {
    /// Sample period, s.
    pub dt_s: f64,
    /// Rest posture of DoF0-2, rad (absolute).
    pub rest_q_rad: [f64; 3],
    /// Interception time of the plan, s (None for a return-only re-plan).
    pub t_hit_s: Option<f64>,
    /// The samples in time order.
    pub samples: Vec<RefSample>,
}

/// Header of [`JointReference::to_csv`].
pub const CSV_HEADER: &str = "t_s,q0_rad,q1_rad,q2_rad,dq0_radps,dq1_radps,dq2_radps,ddq0_radps2,ddq1_radps2,ddq2_radps2,theta_rad,eta_m,xi_m";

impl JointReference {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// `true` if there are no samples.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// The reference as CSV: header [`CSV_HEADER`], one row per sample (absolute angles,
    /// 9 decimals). Pure: the caller writes it (e.g. with `lbic_core::fsio::write_atomic`).
    pub fn to_csv(&self) -> String {
        let mut s = String::with_capacity(CSV_HEADER.len() + 1 + self.samples.len() * 160);
        s.push_str(CSV_HEADER);
        s.push('\n');
        for r in &self.samples {
            let _ = write!(s, "{:.9}", r.t_s);
            for v in r
                .q_rad
                .iter()
                .chain(&r.dq_radps)
                .chain(&r.ddq_radps2)
                .chain(&r.cyl)
            {
                // Values that round to zero are written as 0 (no "-0.000000000").
                let v = if v.abs() < 5e-10 { 0.0 } else { *v };
                let _ = write!(s, ",{v:.9}");
            }
            s.push('\n');
        }
        s
    }

    /// Relative positions `q - q_rest` of one DoF (0..3) over time, rad.
    pub fn dof_rel_rad(&self, dof: usize) -> Vec<f64> {
        self.samples.iter().map(|r| r.q_rel_rad[dof]).collect()
    }

    /// Smallest and largest absolute angle per DoF over the reference, rad.
    pub fn q_range_rad(&self) -> ([f64; 3], [f64; 3]) {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for r in &self.samples {
            for d in 0..3 {
                lo[d] = lo[d].min(r.q_rad[d]);
                hi[d] = hi[d].max(r.q_rad[d]);
            }
        }
        (lo, hi)
    }

    /// Largest `|dq|` per DoF over the reference, rad/s.
    pub fn peak_rate_radps(&self) -> [f64; 3] {
        let mut m = [0.0f64; 3];
        for r in &self.samples {
            for d in 0..3 {
                m[d] = m[d].max(r.dq_radps[d].abs());
            }
        }
        m
    }

    /// Largest `|ddq|` per DoF over the reference, rad/s^2.
    pub fn peak_acc_radps2(&self) -> [f64; 3] {
        let mut m = [0.0f64; 3];
        for r in &self.samples {
            for d in 0..3 {
                m[d] = m[d].max(r.ddq_radps2[d].abs());
            }
        }
        m
    }
}
