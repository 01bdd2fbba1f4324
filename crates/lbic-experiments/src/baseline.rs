//! The paper's Fig. 10 measured: success against robot hours for LBIC and for the
//! feedback-policy RL baseline (stable-baselines3 PPO on the lab's HYSR task,
//! `python/baselines/ppo_hysr.py`), from their outputs.
//!
//! - **LBIC** is one step: no success until its robot time (system identification plus
//!   the ILC trials, the paper's definition), then the trained policy's interception and
//!   return rates on the fresh balls of the intercept stage.
//! - **PPO** is a curve: over its episode log, the rolling rates
//!   `r_k = (1/n_k) sum_{j = k - n_k + 1}^{k} s_j`, `n_k = min(k, W)`, of the episode
//!   successes `s_j` in {0, 1} (racket contact; ball returned onto the opponent's half),
//!   against the robot hours at the end of episode `k` (its 10 ms periods plus the reset a
//!   real robot spends between episodes; `docs/hysr.md`).
//!
//! The comparison: the first robot time at which PPO's rolling rate over a *full* window
//! (`k >= W`) reaches LBIC's rate, or `None` if it never did in the hours it had; and the
//! best full-window rates it reached. `python/baselines/fig10.py` computes the same
//! numbers (same window rule) for Python users.

use std::path::Path;

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

/// Episodes in PPO's rolling rates by default (`fig10.py --window`).
pub const DEFAULT_WINDOW: usize = 500;

/// The episode log of `ppo_hysr.py`, the columns Fig. 10 needs.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PpoLog {
    /// Simulated robot time at the end of each episode, h (non-decreasing).
    pub robot_hours: Vec<f64>,
    /// Agent steps at the end of each episode.
    pub env_steps: Vec<u64>,
    /// Racket contact in the episode.
    pub hit: Vec<bool>,
    /// The ball's first table contact after the hit was on the opponent's half.
    pub returned: Vec<bool>,
}

impl PpoLog {
    /// Number of episodes.
    pub fn len(&self) -> usize {
        self.robot_hours.len()
    }

    /// No episode logged.
    pub fn is_empty(&self) -> bool {
        self.robot_hours.is_empty()
    }
}

/// Parses the episode CSV (header row with at least `env_steps`, `robot_hours`, `hit`,
/// `returned`). An unfinished last line (a run stopped mid-write) is dropped; any other
/// bad row, a missing column or robot hours that go backwards is an error naming the file
/// and the line.
pub fn parse_ppo_log(path: &Path, text: &str) -> Result<PpoLog> {
    let mut lines = text.lines().enumerate().peekable();
    let (_, header) = lines
        .next()
        .with_context(|| format!("{}: empty file (no header)", path.display()))?;
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    let col = |name: &str| -> Result<usize> {
        names.iter().position(|n| *n == name).with_context(|| {
            format!(
                "{}: no column `{name}` in the header (is it a ppo_hysr.py log?)",
                path.display()
            )
        })
    };
    let (c_h, c_s, c_hit, c_ret) = (
        col("robot_hours")?,
        col("env_steps")?,
        col("hit")?,
        col("returned")?,
    );
    let flag = |v: &str| -> Option<bool> {
        match v.trim() {
            "0" => Some(false),
            "1" => Some(true),
            _ => None,
        }
    };
    let mut log = PpoLog::default();
    let ends_with_newline = text.ends_with('\n');
    while let Some((i, line)) = lines.next() {
        if line.trim().is_empty() {
            continue;
        }
        let last = lines.peek().is_none();
        let fields: Vec<&str> = line.split(',').collect();
        let parsed = (|| {
            let h: f64 = fields.get(c_h)?.trim().parse().ok()?;
            let s: u64 = fields.get(c_s)?.trim().parse().ok()?;
            let hit = flag(fields.get(c_hit)?)?;
            let ret = flag(fields.get(c_ret)?)?;
            (fields.len() == names.len() && h.is_finite() && h >= 0.0).then_some((h, s, hit, ret))
        })();
        let Some((h, s, hit, ret)) = parsed else {
            if last && !ends_with_newline {
                break; // the row being written when the run stopped
            }
            bail!(
                "{}: line {}: not an episode row of {} fields (robot_hours finite >= 0, hit and returned 0 or 1): `{line}`",
                path.display(),
                i + 1,
                names.len()
            );
        };
        if log.robot_hours.last().is_some_and(|&prev| h < prev) {
            bail!(
                "{}: line {}: robot_hours {h} is less than the episode before",
                path.display(),
                i + 1
            );
        }
        log.robot_hours.push(h);
        log.env_steps.push(s);
        log.hit.push(hit);
        log.returned.push(ret);
    }
    Ok(log)
}

/// Reads and parses the episode CSV at `path` ([`parse_ppo_log`]).
pub fn read_ppo_log(path: &Path) -> Result<PpoLog> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading the RL baseline's log {}", path.display()))?;
    parse_ppo_log(path, &text)
}

/// Rolling means `r_k = (1/n_k) sum_{j = k - n_k + 1}^{k} s_j`, `n_k = min(k, window)`
/// (k counted from 1), by a running sum. `window` 0 is taken as 1.
pub fn rolling_rate(success: &[bool], window: usize) -> Vec<f64> {
    let w = window.max(1);
    let mut out = Vec::with_capacity(success.len());
    let mut sum = 0usize;
    for (k, &s) in success.iter().enumerate() {
        sum += usize::from(s);
        if k >= w {
            sum -= usize::from(success[k - w]);
        }
        out.push(sum as f64 / (k + 1).min(w) as f64);
    }
    out
}

/// LBIC's point of Fig. 10.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LbicPoint {
    /// System identification plus ILC, h.
    pub robot_hours: f64,
    /// Interceptions / trials of the intercept stage.
    pub hit_rate: f64,
    /// Returns / trials of the intercept stage.
    pub return_rate: f64,
}

/// One success measure of the comparison.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RateComparison {
    /// LBIC's rate.
    pub lbic_rate: f64,
    /// PPO's rolling rate over the last full window (or over all episodes when fewer).
    pub ppo_last_rate: f64,
    /// PPO's best full-window rate (`None` with fewer episodes than the window).
    pub ppo_best_rate: Option<f64>,
    /// Robot hours at the first full window whose rate reached LBIC's (`None`: never).
    pub ppo_hours_to_lbic_rate: Option<f64>,
}

/// The numbers behind Fig. 10.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fig10 {
    /// LBIC's step.
    pub lbic: LbicPoint,
    /// Episodes in PPO's rolling window.
    pub window: usize,
    /// Episodes in the log.
    pub ppo_episodes: usize,
    /// Agent steps at the last logged episode.
    pub ppo_env_steps: u64,
    /// Robot hours at the last logged episode.
    pub ppo_robot_hours: f64,
    /// Racket contacts.
    pub hit: RateComparison,
    /// Returns onto the opponent's half.
    pub returned: RateComparison,
}

/// LBIC's point from a reproduction's metrics (`robot_time.total_h`, the intercept stage's
/// `intercepted`, `returned` and `trials`).
pub fn lbic_point(metrics: &crate::reproduce::ReproduceMetrics) -> Result<LbicPoint> {
    let i = &metrics.intercept;
    if i.trials < 1 {
        bail!("the reproduction's intercept stage played no trial");
    }
    let trials = i.trials as f64;
    Ok(LbicPoint {
        robot_hours: metrics.robot_time.total_h,
        hit_rate: i.intercepted as f64 / trials,
        return_rate: i.returned as f64 / trials,
    })
}

fn compare(hours: &[f64], success: &[bool], window: usize, target: f64) -> RateComparison {
    let r = rolling_rate(success, window);
    let w = window.max(1);
    let full = || r.iter().enumerate().skip(w - 1);
    RateComparison {
        lbic_rate: target,
        ppo_last_rate: r.last().copied().unwrap_or(0.0),
        ppo_best_rate: full().map(|(_, &v)| v).reduce(f64::max),
        ppo_hours_to_lbic_rate: full().find(|(_, v)| **v >= target).map(|(k, _)| hours[k]),
    }
}

/// Fig. 10's numbers from LBIC's point and PPO's log, with a rolling window of `window`
/// episodes.
pub fn fig10(lbic: LbicPoint, ppo: &PpoLog, window: usize) -> Fig10 {
    Fig10 {
        lbic,
        window: window.max(1),
        ppo_episodes: ppo.len(),
        ppo_env_steps: ppo.env_steps.last().copied().unwrap_or(0),
        ppo_robot_hours: ppo.robot_hours.last().copied().unwrap_or(0.0),
        hit: compare(&ppo.robot_hours, &ppo.hit, window, lbic.hit_rate),
        returned: compare(&ppo.robot_hours, &ppo.returned, window, lbic.return_rate),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    fn csv(rows: &[(f64, u64, u8, u8)]) -> String {
        let mut s = String::from(
            "episode,env_steps,periods,robot_hours,hit,returned,reward,agent_steps,episode_periods,reset_s,wall_s\n",
        );
        for (i, (h, st, hit, ret)) in rows.iter().enumerate() {
            s.push_str(&format!(
                "{},{st},{st},{h},{hit},{ret},-0.5,100,100,1.0,1.0\n",
                i + 1
            ));
        }
        s
    }

    #[test]
    fn rolling_rate_equals_the_mean_of_the_window_computed_directly() {
        use rand::RngExt;
        let mut rng = lbic_core::rng_for(12345, "baseline-rolling-test");
        let s: Vec<bool> = (0..300).map(|_| rng.random::<f64>() < 1.0 / 3.0).collect();
        for w in [1, 7, 50, 400] {
            let r = rolling_rate(&s, w);
            for k in 0..s.len() {
                let lo = (k + 1).saturating_sub(w);
                let direct = s[lo..=k].iter().filter(|&&b| b).count() as f64 / (k + 1 - lo) as f64;
                assert!((r[k] - direct).abs() < 1e-12, "w {w} k {k}");
            }
        }
    }

    #[test]
    fn the_first_full_window_reaching_lbic_gives_the_hours() {
        // 10 misses then hits: with W = 4 the full-window rate reaches 0.75 at episode 13.
        let rows: Vec<_> = (0..20)
            .map(|k| {
                (
                    0.1 * (k + 1) as f64,
                    100 * (k + 1) as u64,
                    u8::from(k >= 10),
                    0,
                )
            })
            .collect();
        let log = parse_ppo_log(Path::new("log.csv"), &csv(&rows)).unwrap();
        let lbic = LbicPoint {
            robot_hours: 0.5,
            hit_rate: 0.75,
            return_rate: 0.5,
        };
        let f = fig10(lbic, &log, 4);
        assert_eq!(f.ppo_episodes, 20);
        assert_eq!(f.ppo_env_steps, 2000);
        assert!((f.hit.ppo_hours_to_lbic_rate.unwrap() - 1.3).abs() < 1e-12);
        assert_eq!(f.hit.ppo_best_rate, Some(1.0));
        assert_eq!(f.returned.ppo_hours_to_lbic_rate, None);
        assert_eq!(f.returned.ppo_best_rate, Some(0.0));
        // Early partial windows never count: one hit in the first episode is a rate of 1
        // over one episode, but not a full window.
        let mut rows2 = rows.clone();
        rows2[0].2 = 1;
        let log2 = parse_ppo_log(Path::new("log.csv"), &csv(&rows2)).unwrap();
        let f2 = fig10(lbic, &log2, 4);
        assert!((f2.hit.ppo_hours_to_lbic_rate.unwrap() - 1.3).abs() < 1e-12);
        // Fewer episodes than the window: no best rate.
        assert_eq!(fig10(lbic, &log, 50).hit.ppo_best_rate, None);
    }

    #[test]
    fn an_unfinished_last_row_is_dropped_and_bad_rows_name_the_line() {
        let rows: Vec<_> = (0..3).map(|k| ((k + 1) as f64 / 10.0, 100, 0, 0)).collect();
        let mut text = csv(&rows);
        text.push_str("4,400,400,0.4");
        let log = parse_ppo_log(Path::new("log.csv"), &text).unwrap();
        assert_eq!(log.len(), 3);
        let bad = csv(&rows).replace("0.2,0,0", "0.2,2,0");
        let e = format!(
            "{:#}",
            parse_ppo_log(Path::new("log.csv"), &bad).unwrap_err()
        );
        assert!(e.contains("log.csv: line 3"), "{e}");
        let back = csv(&rows).replace(",0.3,", ",0.05,");
        let e = format!(
            "{:#}",
            parse_ppo_log(Path::new("log.csv"), &back).unwrap_err()
        );
        assert!(e.contains("line 4") && e.contains("less"), "{e}");
        let e = format!(
            "{:#}",
            parse_ppo_log(Path::new("x.csv"), "a,b\n1,2\n").unwrap_err()
        );
        assert!(e.contains("x.csv") && e.contains("robot_hours"), "{e}");
        for nasty in ["", "\n", "robot_hours\n", "NaN,,,\n"] {
            let _ = parse_ppo_log(Path::new("x.csv"), nasty);
        }
    }
}
