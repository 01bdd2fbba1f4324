//! The data set on disk: one CSV of time series, one CSV of the error history and one
//! JSON summary per reference under `DIR/refs/`, written atomically (the summary last:
//! it marks the reference as finished), plus `DIR/manifest.json` naming files and units.
//!
//! Numbers are written with Rust's shortest round-trip formatting, so a file read back
//! gives the same `f64` bit for bit and reruns write identical bytes.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use lbic_control::IlcOutcome;
use lbic_core::fsio::write_atomic;
use serde::{Deserialize, Serialize};

/// Sub-folder of the per-reference files.
pub const REFS_DIR: &str = "refs";

/// Header of the per-reference time-series CSV (`refs/ref_NNN.csv`).
pub const SERIES_HEADER: &str = "k,t_s,ydes_q0_rad,ydes_q1_rad,ydes_q2_rad,ustar0_pu,ustar1_pu,ustar2_pu,\
ystar_q0_rad,ystar_q1_rad,ystar_q2_rad,yfirst_q0_rad,yfirst_q1_rad,yfirst_q2_rad,\
ypenult_q0_rad,ypenult_q1_rad,ypenult_q2_rad,ylast_q0_rad,ylast_q1_rad,ylast_q2_rad";

/// Header of the per-reference error history (`refs/ref_NNN_history.csv`).
pub const HISTORY_HEADER: &str = "iteration,ee_error_m,joint_error_rad,rms_q0_rad,rms_q1_rad,rms_q2_rad,\
max_q0_rad,max_q1_rad,max_q2_rad,clipped_samples,max_abs_q3_rad";

/// The summary of one finished reference (`refs/ref_NNN.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceSummary {
    /// Index in the data set.
    pub index: usize,
    /// `"train"` or `"validation"`.
    pub split: String,
    /// Interception point, world frame, m.
    pub interception_m: [f64; 3],
    /// Time from launch to interception, s.
    pub t_hit_s: f64,
    /// Index of the pool interception it was drawn from.
    pub pool_index: usize,
    /// Horizon q (lifted samples).
    pub q: usize,
    /// Seed of this reference's plant.
    pub plant_seed: u64,
    /// How the ILC ended.
    pub outcome: IlcOutcome,
    /// Trials run.
    pub iterations_run: usize,
    /// Trial whose input is the label u*.
    pub star_iteration: usize,
    /// Trial with the lowest joint error.
    pub best_iteration: usize,
    /// Robot time of the trials incl. returns to rest, s.
    pub robot_time_s: f64,
    /// Eq. (8) error of every trial, m.
    pub ee_error_per_iteration_m: Vec<f64>,
    /// Eq. (8) error of the first trial, m.
    pub ee_error_first_m: f64,
    /// Eq. (8) error of the u* trial, m.
    pub ee_error_final_m: f64,
    /// RMS joint error per DoF of the u* trial, rad.
    pub joint_rms_final_rad: [f64; 3],
    /// Samples of u* at a pressure limit (summed over DoF0-2).
    pub clipped_final_samples: usize,
    /// Commands the plant itself had to clip (should be all 0: the ILC clips first).
    pub plant_clipped: [u64; 4],
    /// Hash of the configuration that produced it.
    pub config_hash: String,
}

/// Paths of reference `index`'s files.
pub fn ref_paths(out: &Path, index: usize) -> [PathBuf; 3] {
    let d = out.join(REFS_DIR);
    [
        d.join(format!("ref_{index:03}.csv")),
        d.join(format!("ref_{index:03}_history.csv")),
        d.join(format!("ref_{index:03}.json")),
    ]
}

/// Per-sample series of one reference, per DoF (`[dof][k]`).
pub struct Series<'a> {
    /// Sample times, s.
    pub t_s: &'a [f64],
    /// Reference (deviation from rest), rad.
    pub y_des: &'a [Vec<f64>],
    /// The label u*, pressure units.
    pub u_star: &'a [Vec<f64>],
    /// Outputs of the u* trial.
    pub y_star: &'a [Vec<f64>],
    /// Outputs of the first, second-to-last and last trial.
    pub y_first: &'a [Vec<f64>],
    /// Second-to-last trial.
    pub y_penult: &'a [Vec<f64>],
    /// Last trial.
    pub y_last: &'a [Vec<f64>],
}

/// The time-series CSV text.
pub fn series_csv(s: &Series<'_>) -> String {
    let mut out = String::with_capacity(s.t_s.len() * 400);
    out.push_str(SERIES_HEADER);
    out.push('\n');
    for k in 0..s.t_s.len() {
        let _ = write!(out, "{k},{}", s.t_s[k]);
        for block in [s.y_des, s.u_star, s.y_star, s.y_first, s.y_penult, s.y_last] {
            for d in block.iter().take(3) {
                let _ = write!(out, ",{}", d[k]);
            }
        }
        out.push('\n');
    }
    out
}

/// One row of the error history.
pub struct HistoryRow {
    /// Eq. (8) error, m.
    pub ee_error_m: f64,
    /// Joint error `sqrt(sum rms^2)`, rad.
    pub joint_error_rad: f64,
    /// RMS per DoF, rad.
    pub rms_rad: [f64; 3],
    /// Largest absolute error per DoF, rad.
    pub max_abs_rad: [f64; 3],
    /// Samples the input update clipped.
    pub clipped: usize,
    /// Largest |deviation from rest| of DoF3 (held, not learned), rad.
    pub max_abs_q3_rad: f64,
}

/// The error-history CSV text.
pub fn history_csv(rows: &[HistoryRow]) -> String {
    let mut out = String::from(HISTORY_HEADER);
    out.push('\n');
    for (i, r) in rows.iter().enumerate() {
        let _ = write!(out, "{i},{},{}", r.ee_error_m, r.joint_error_rad);
        for v in r.rms_rad.iter().chain(&r.max_abs_rad) {
            let _ = write!(out, ",{v}");
        }
        let _ = writeln!(out, ",{},{}", r.clipped, r.max_abs_q3_rad);
    }
    out
}

/// Writes one reference: series and history first, the summary last (atomic each).
pub fn write_reference(
    out: &Path,
    summary: &ReferenceSummary,
    series: &str,
    history: &str,
) -> Result<()> {
    let [p_series, p_hist, p_json] = ref_paths(out, summary.index);
    write_atomic(&p_series, series.as_bytes())
        .with_context(|| format!("writing {}", p_series.display()))?;
    write_atomic(&p_hist, history.as_bytes())
        .with_context(|| format!("writing {}", p_hist.display()))?;
    let json = serde_json::to_string_pretty(summary)?;
    write_atomic(&p_json, json.as_bytes()).with_context(|| format!("writing {}", p_json.display()))
}

/// The summary of reference `index` if it finished under `hash` (`None` if absent);
/// an error if it exists but belongs to another configuration or is unreadable.
pub fn load_summary(out: &Path, index: usize, hash: &str) -> Result<Option<ReferenceSummary>> {
    let [p_series, p_hist, p_json] = ref_paths(out, index);
    if !p_json.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&p_json)
        .with_context(|| format!("reading {}", p_json.display()))?;
    let s: ReferenceSummary =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", p_json.display()))?;
    if s.config_hash != hash {
        bail!(
            "{} was made with config hash {}, this run has {hash}: use another --out folder",
            p_json.display(),
            s.config_hash
        );
    }
    if !p_series.exists() || !p_hist.exists() {
        return Ok(None);
    }
    Ok(Some(s))
}

/// Columns of a CSV file by name (all values parsed as f64).
pub fn read_csv_columns(path: &Path) -> Result<Vec<(String, Vec<f64>)>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap_or("")
        .split(',')
        .map(str::to_string)
        .collect();
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); header.len()];
    for (ln, line) in lines.enumerate() {
        for (c, f) in line.split(',').enumerate().take(header.len()) {
            let v: f64 = f
                .parse()
                .with_context(|| format!("{} line {}: `{f}`", path.display(), ln + 2))?;
            cols[c].push(v);
        }
    }
    Ok(header.into_iter().zip(cols).collect())
}

/// Stable 64-bit FNV-1a hash of `text`, as 16 hex digits.
pub fn fnv1a_hex(text: &str) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}
