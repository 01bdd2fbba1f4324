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

use super::references::LabelSplit;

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
    /// The split (`"train"` or `"validation"` in the file).
    pub split: LabelSplit,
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
    /// FNV-1a 64 checksum of the series CSV's bytes (16 hex digits), recorded by
    /// [`write_reference`] and verified by [`load_summary`] and [`load_data`]; absent in
    /// files written before it was recorded (those are checked by their row counts only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub series_fnv1a64: Option<String>,
    /// FNV-1a 64 checksum of the history CSV's bytes, as `series_fnv1a64`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub history_fnv1a64: Option<String>,
    /// The warm-start round whose network gave the first trial (`labels::warm`); absent
    /// when the reference started from the model inverse (the paper's start).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub warm_start_round: Option<usize>,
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

/// Writes one reference: series and history first, the summary last (atomic each), with
/// the checksums of the two CSVs recorded in the summary (`summary` is updated to what was
/// written).
pub fn write_reference(
    out: &Path,
    summary: &mut ReferenceSummary,
    series: &str,
    history: &str,
) -> Result<()> {
    let [p_series, p_hist, p_json] = ref_paths(out, summary.index);
    summary.series_fnv1a64 = Some(fnv1a_hex(series));
    summary.history_fnv1a64 = Some(fnv1a_hex(history));
    // The errors of `write_atomic` name the file.
    write_atomic(&p_series, series.as_bytes())?;
    write_atomic(&p_hist, history.as_bytes())?;
    let json = serde_json::to_string_pretty(summary)?;
    Ok(write_atomic(&p_json, json.as_bytes())?)
}

/// The summary of reference `index` if it finished under `hash` (`None` if absent);
/// an error if it exists but belongs to another configuration, is unreadable, or if its
/// series does not hold `q` rows or its history `iterations_run` rows (a file cut short or
/// corrupted is never trusted by a resume).
pub fn load_summary(out: &Path, index: usize, hash: &str) -> Result<Option<ReferenceSummary>> {
    let [p_series, p_hist, p_json] = ref_paths(out, index);
    if !p_json.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&p_json)
        .with_context(|| format!("reading {}", p_json.display()))?;
    let s: ReferenceSummary = serde_json::from_str(&text).with_context(|| {
        format!(
            "parsing {} (cut short or corrupted? delete it to learn reference {index} again)",
            p_json.display()
        )
    })?;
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
    for (path, header, rows, what, recorded) in [
        (
            &p_series,
            SERIES_HEADER,
            s.q,
            "its horizon q",
            &s.series_fnv1a64,
        ),
        (
            &p_hist,
            HISTORY_HEADER,
            s.iterations_run,
            "its iterations_run",
            &s.history_fnv1a64,
        ),
    ] {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let got = data_rows(path, &text, header)?;
        if got != rows {
            bail!(
                "{}: {got} rows, but {} records {what} = {rows} (file cut short or corrupted? \
                 delete {} to learn reference {index} again)",
                path.display(),
                p_json.display(),
                p_json.display()
            );
        }
        check_fnv(path, &text, recorded.as_deref(), &p_json, index)?;
    }
    Ok(Some(s))
}

/// An error naming `path` if `text`'s checksum differs from the one its summary `summary`
/// recorded (`None`: nothing recorded, nothing to check).
fn check_fnv(
    path: &Path,
    text: &str,
    recorded: Option<&str>,
    summary: &Path,
    index: usize,
) -> Result<()> {
    if let Some(want) = recorded {
        let got = fnv1a_hex(text);
        if got != want {
            bail!(
                "{}: checksum {got}, but {} records {want} (file changed or corrupted after it \
                 was written? delete {} to learn reference {index} again)",
                path.display(),
                summary.display(),
                summary.display()
            );
        }
    }
    Ok(())
}

/// Data rows of a CSV written by this module (non-empty lines after `header`), each with as
/// many fields as the header; an error naming the file otherwise.
fn data_rows(path: &Path, text: &str, header: &str) -> Result<usize> {
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    if lines.next() != Some(header) {
        bail!("{}: not the expected header", path.display());
    }
    let fields = header.split(',').count();
    let mut n = 0;
    for line in lines {
        if line.split(',').count() != fields {
            bail!(
                "{} row {}: {} fields, the header has {fields} (file cut short or corrupted?)",
                path.display(),
                n + 1,
                line.split(',').count()
            );
        }
        n += 1;
    }
    Ok(n)
}

/// Columns of a CSV file by name (all values parsed as f64; blank lines skipped). A row
/// with another number of fields than the header (a file cut short, say) is an error that
/// names the file and the line.
pub fn read_csv_columns(path: &Path) -> Result<Vec<(String, Vec<f64>)>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    parse_csv_columns(path, &text)
}

/// [`read_csv_columns`] of a file's text already read (`path` names it in errors).
pub fn parse_csv_columns(path: &Path, text: &str) -> Result<Vec<(String, Vec<f64>)>> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let header: Vec<String> = lines
        .next()
        .map(|(_, l)| l)
        .unwrap_or("")
        .split(',')
        .map(|s| s.trim().to_string())
        .collect();
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); header.len()];
    for (ln, line) in lines {
        let fields: Vec<&str> = line.split(',').collect();
        if fields.len() != header.len() {
            bail!(
                "{} line {}: {} fields, the header has {} (file cut short or corrupted?)",
                path.display(),
                ln + 1,
                fields.len(),
                header.len()
            );
        }
        for (c, f) in fields.into_iter().enumerate() {
            let v: f64 = f
                .trim()
                .parse()
                .with_context(|| format!("{} line {}: `{f}`", path.display(), ln + 1))?;
            cols[c].push(v);
        }
    }
    Ok(header.into_iter().zip(cols).collect())
}

/// Stable 64-bit FNV-1a hash of `text`, as 16 hex digits.
pub fn fnv1a_hex(text: &str) -> String {
    lbic_core::fsio::fnv1a64_hex(text.as_bytes())
}

/// One reference of a labelled data set, as the training and the evaluation read it.
#[derive(Debug, Clone, PartialEq)]
pub struct DataRef {
    /// Index in the data set.
    pub index: usize,
    /// The split.
    pub split: LabelSplit,
    /// Sample times, s (`y_des[k]` is wanted at `t_s[k]`).
    pub t_s: Vec<f64>,
    /// Reference, deviation from rest, rad (DoF0-2).
    pub y_des: Vec<[f64; 3]>,
    /// The ILC input u*, pressure units (DoF0-2).
    pub u_star: Vec<[f64; 3]>,
    /// Seed of the plant the labels were learned on.
    pub plant_seed: u64,
    /// Eq. (8) error of u* as recorded by the ILC run, m (if recorded).
    pub ilc_recorded_m: Option<f64>,
}

/// A labelled data set read through its manifest.
#[derive(Debug, Clone, PartialEq)]
pub struct DataSet {
    /// The folder.
    pub dir: PathBuf,
    /// Plant the labels were learned on (`sim`, `seta`, `setb`).
    pub plant: String,
    /// Rest posture, rad.
    pub rest_q_rad: [f64; 4],
    /// `true` for a synthetic data set (inverse-model labels).
    pub synthetic: bool,
    /// The references in index order.
    pub refs: Vec<DataRef>,
}

impl DataSet {
    /// References of one split.
    pub fn split(&self, split: LabelSplit) -> Vec<&DataRef> {
        self.refs.iter().filter(|r| r.split == split).collect()
    }
}

/// Reads a data set written by the label stage (or [`write_synthetic`]) through
/// `manifest.json`: per reference the series CSV (`t_s`, `ydes_q{d}_rad`, `ustar{d}_pu`) and
/// the summary JSON (`plant_seed`, `ee_error_final_m`, `q`). A summary that cannot be read,
/// or a series whose length differs from the summary's horizon `q`, is an error naming the
/// file: nothing half-written is trusted.
pub fn load_data(dir: &Path) -> Result<DataSet> {
    let mpath = dir.join("manifest.json");
    let m: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(&mpath)
            .with_context(|| format!("reading {} (is --data a data set?)", mpath.display()))?,
    )
    .with_context(|| format!("parsing {}", mpath.display()))?;
    if let Some(s) = m.get("status").and_then(|s| s.as_str())
        && s != "complete"
    {
        bail!(
            "{}: status `{s}`: the data set is not finished",
            mpath.display()
        );
    }
    let plant = m
        .get("plant")
        .and_then(|p| p.as_str())
        .unwrap_or("sim")
        .to_string();
    let rest: Vec<f64> = m
        .get("rest_q_rad")
        .and_then(|r| serde_json::from_value(r.clone()).ok())
        .unwrap_or_else(|| lbic_arm::REST_Q_RAD.to_vec());
    if rest.len() != 4 {
        bail!("{}: rest_q_rad needs 4 values", mpath.display());
    }
    let entries = m
        .get("references")
        .and_then(|r| r.as_array())
        .with_context(|| format!("{}: no `references` list", mpath.display()))?;
    let mut refs = entries
        .iter()
        .map(|e| load_ref(dir, &mpath, e))
        .collect::<Result<Vec<_>>>()?;
    refs.sort_by_key(|r| r.index);
    Ok(DataSet {
        dir: dir.to_path_buf(),
        plant,
        rest_q_rad: [rest[0], rest[1], rest[2], rest[3]],
        synthetic: m
            .get("synthetic")
            .and_then(|v| v.as_bool())
            .unwrap_or(false),
        refs,
    })
}

/// One entry `e` of the manifest `mpath` of the data set in `dir` ([`load_data`]): its
/// series (checksum, columns, values, horizon) and its summary's seed and figure.
fn load_ref(dir: &Path, mpath: &Path, e: &serde_json::Value) -> Result<DataRef> {
    let index = e
        .get("index")
        .and_then(|v| v.as_u64())
        .with_context(|| format!("{}: a reference without `index`", mpath.display()))?
        as usize;
    // A reference without a split is a training reference (older manifests).
    let split = match e.get("split").and_then(|v| v.as_str()) {
        None => LabelSplit::Train,
        Some(s) => s
            .parse::<LabelSplit>()
            .map_err(|why| anyhow::anyhow!("{}: reference {index}: {why}", mpath.display()))?,
    };
    let series = match e.get("series").and_then(|v| v.as_str()) {
        Some(f) if !f.trim().is_empty() => dir.join(f),
        _ => bail!(
            "{}: reference {index} names no `series` file",
            mpath.display()
        ),
    };
    let summary_path = e
        .get("summary")
        .and_then(|v| v.as_str())
        .map(|p| dir.join(p));
    for named in std::iter::once(&series).chain(&summary_path) {
        if !named.is_file() {
            bail!(
                "{}: reference {index} names {}, which is not a file",
                mpath.display(),
                named.display()
            );
        }
    }
    let summary: Option<serde_json::Value> = match &summary_path {
        Some(p) => Some(crate::files::read_json(p)?),
        None => None,
    };
    let field = |name: &str| summary.as_ref().and_then(|s| s.get(name));
    let series_text = std::fs::read_to_string(&series)
        .with_context(|| format!("reading {}", series.display()))?;
    if let Some(p) = &summary_path {
        let recorded = field("series_fnv1a64").and_then(|v| v.as_str());
        check_fnv(&series, &series_text, recorded, p, index)?;
    }
    let cols: std::collections::HashMap<String, Vec<f64>> =
        parse_csv_columns(&series, &series_text)?
            .into_iter()
            .collect();
    let col = |name: &str| -> Result<&Vec<f64>> {
        cols.get(name)
            .with_context(|| format!("{}: column `{name}` missing", series.display()))
    };
    let t_s = col("t_s")?.clone();
    let yd = [
        col("ydes_q0_rad")?,
        col("ydes_q1_rad")?,
        col("ydes_q2_rad")?,
    ];
    let us = [col("ustar0_pu")?, col("ustar1_pu")?, col("ustar2_pu")?];
    let q = t_s.len();
    if q == 0 || yd.iter().chain(&us).any(|c| c.len() != q) {
        bail!("{}: empty or ragged columns", series.display());
    }
    check_series_values(&series, &t_s, &yd, &us)?;
    let y_des = (0..q).map(|k| [yd[0][k], yd[1][k], yd[2][k]]).collect();
    let u_star = (0..q).map(|k| [us[0][k], us[1][k], us[2][k]]).collect();
    if let Some(sq) = field("q").and_then(|v| v.as_u64())
        && sq as usize != q
    {
        bail!(
            "{}: {q} samples, its summary records a horizon of {sq} (file cut short?)",
            series.display()
        );
    }
    let plant_seed = match field("plant_seed").and_then(|v| v.as_u64()) {
        Some(s) => s,
        None if summary.is_none() => index as u64,
        None => bail!(
            "{}: the summary of reference {index} has no `plant_seed`",
            summary_path.as_deref().unwrap_or(mpath).display()
        ),
    };
    let ilc_recorded_m = field("ee_error_final_m").and_then(|v| v.as_f64());
    Ok(DataRef {
        index,
        split,
        t_s,
        y_des,
        u_star,
        plant_seed,
        ilc_recorded_m,
    })
}

/// Every value of a label series finite and its times strictly increasing; an error naming
/// the file, the column and the row otherwise (a NaN parses as a number: it must not train).
fn check_series_values(
    series: &Path,
    t_s: &[f64],
    y_des: &[&Vec<f64>; 3],
    u_star: &[&Vec<f64>; 3],
) -> Result<()> {
    let named = [
        ("t_s", t_s),
        ("ydes_q0_rad", y_des[0].as_slice()),
        ("ydes_q1_rad", y_des[1].as_slice()),
        ("ydes_q2_rad", y_des[2].as_slice()),
        ("ustar0_pu", u_star[0].as_slice()),
        ("ustar1_pu", u_star[1].as_slice()),
        ("ustar2_pu", u_star[2].as_slice()),
    ];
    for (name, col) in named {
        if let Some(k) = col.iter().position(|v| !v.is_finite()) {
            bail!(
                "{}: column `{name}` row {k} is {} (labels must be finite)",
                series.display(),
                col[k]
            );
        }
    }
    if let Some(k) = t_s.windows(2).position(|w| w[1] <= w[0]) {
        bail!(
            "{}: t_s is not increasing at row {} ({} then {})",
            series.display(),
            k + 1,
            t_s[k],
            t_s[k + 1]
        );
    }
    Ok(())
}

/// Inverse of the nominal model set A per DoF, `u = pinv(Bu) y_des` (lifted, x0 = 0),
/// clipped to the pressure limits of both muscles: the labels of a synthetic set.
pub fn inverse_model_labels(y_des: &[[f64; 3]]) -> Vec<[f64; 3]> {
    let models = lbic_control::presets::set_a();
    let limits = lbic_arm::PressureLimits::default();
    let q = y_des.len();
    let mut u = vec![[0.0; 3]; q];
    for d in 0..3 {
        let col = lbic_control::lifted::input_toeplitz_column(&models[d], q);
        let r: Vec<f64> = y_des.iter().map(|y| y[d]).collect();
        let ud = lbic_control::ilc::pinv_bu_apply(&col, models[d].delay(), &r);
        let (lo, hi) = limits.u_range(d);
        for k in 0..q {
            u[k][d] = ud[k].clamp(lo, hi);
        }
    }
    u
}

/// Writes a synthetic data set into `dir` in the format of the label stage: 43 references
/// drawn as the label stage draws them (30 train, 13 validation), labels from
/// [`inverse_model_labels`], plant `seta` (on which these labels are nearly what ILC would
/// learn).
pub fn write_synthetic(dir: &Path, seed: u64) -> Result<()> {
    let cfg = crate::labels::LabelConfig {
        seed,
        ..crate::labels::LabelConfig::default()
    };
    let csv = lbic_core::data::shared_data_file("pamy1_interceptions.csv");
    let (refs, origin) = crate::labels::references::sample_references(
        &cfg.plan_config(),
        &cfg.sampler,
        cfg.references,
        cfg.n_train(),
        seed,
        csv.as_deref(),
    )?;
    std::fs::create_dir_all(dir.join(REFS_DIR))
        .with_context(|| format!("creating {}", dir.join(REFS_DIR).display()))?;
    let mut list = Vec::new();
    for r in &refs {
        let q = r.t_s.len();
        let y: Vec<[f64; 3]> = (0..q)
            .map(|k| [r.y_des[0][k], r.y_des[1][k], r.y_des[2][k]])
            .collect();
        let u = inverse_model_labels(&y);
        let mut text = String::from(
            "k,t_s,ydes_q0_rad,ydes_q1_rad,ydes_q2_rad,ustar0_pu,ustar1_pu,ustar2_pu\n",
        );
        for k in 0..q {
            let _ = writeln!(
                text,
                "{k},{},{},{},{},{},{},{}",
                r.t_s[k], y[k][0], y[k][1], y[k][2], u[k][0], u[k][1], u[k][2]
            );
        }
        let series = format!("{REFS_DIR}/ref_{:03}.csv", r.index);
        let summary = format!("{REFS_DIR}/ref_{:03}.json", r.index);
        write_atomic(&dir.join(&series), text.as_bytes())?;
        let s = serde_json::json!({
            "index": r.index,
            "split": r.split.as_str(),
            "plant_seed": lbic_core::derive_seed(seed, &format!("synthetic-plant-{}", r.index)),
            "synthetic": true,
            "q": q,
            "series_fnv1a64": fnv1a_hex(&text),
        });
        crate::files::write_json(&dir.join(&summary), &s)?;
        list.push(serde_json::json!({
            "index": r.index, "split": r.split.as_str(), "series": series, "summary": summary,
        }));
    }
    let manifest = serde_json::json!({
        "what": "SYNTHETIC labelled data set: references as `lbic ilc` draws them, u* = inverse of the nominal model set A (pinv(Bu) y_des, clipped); not ILC labels",
        "status": "complete",
        "synthetic": true,
        "plant": "seta",
        "rest_q_rad": lbic_arm::REST_Q_RAD,
        "references_from": origin,
        "units": {"angles": "rad, deviations from rest_q_rad", "inputs": "pressure units", "time": "s; row k: u applied during [t_s - 0.01, t_s), y wanted at t_s"},
        "references": list,
    });
    crate::files::write_json(&dir.join("manifest.json"), &manifest)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The split is read back as the type it was written from; a manifest entry without
    /// one is a training reference, and an unknown name is refused naming the manifest.
    #[test]
    fn splits_read_back_typed_and_unknown_names_are_refused() {
        let dir = std::env::temp_dir().join(format!("lbic-store-split-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        write_synthetic(&dir, 3).unwrap();
        let set = load_data(&dir).unwrap();
        let counts = LabelSplit::ALL.map(|s| set.split(s).len());
        assert_eq!(counts, [30, 13]);
        assert_eq!(counts.iter().sum::<usize>(), set.refs.len());
        let mpath = dir.join("manifest.json");
        let manifest: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&mpath).unwrap()).unwrap();
        let first_validation = set.split(LabelSplit::Validation)[0].index as u64;
        // The manifest with the first validation reference's split replaced by `split`.
        let write_with = |split: Option<&str>| {
            let mut m = manifest.clone();
            for r in m["references"].as_array_mut().unwrap() {
                if r["index"].as_u64() == Some(first_validation) {
                    match split {
                        Some(s) => r["split"] = serde_json::json!(s),
                        None => {
                            r.as_object_mut().unwrap().remove("split");
                        }
                    }
                }
            }
            std::fs::write(&mpath, serde_json::to_string(&m).unwrap()).unwrap();
        };
        write_with(None);
        let set = load_data(&dir).unwrap();
        assert_eq!(LabelSplit::ALL.map(|s| set.split(s).len()), [31, 12]);
        write_with(Some("valid"));
        let msg = format!("{:#}", load_data(&dir).unwrap_err());
        assert!(
            msg.contains("manifest.json")
                && msg.contains(&format!("reference {first_validation}"))
                && msg.contains("unknown split `valid`"),
            "{msg}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
