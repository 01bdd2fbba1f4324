//! DIR/metrics.json of the reproduction as types: one section per stage, each read from
//! the stage's own file with the struct its writer uses where that struct can be read back
//! ([`SysidSummary`], [`Selection`], [`InterceptMetrics`](crate::intercept::InterceptMetrics), ...), else with a reader of the
//! fields the report shows. A stage file without a field the report needs is refused with
//! the file and the field named (serde's message: "missing field `x`").
//!
//! Numbers a stage writes as `null` (NaN: the mean over an empty split) are `Option<f64>`
//! that must be present ([`nullable`]); the only fields that may be absent are the policy
//! stage's `online_selection` (a quick run trains one candidate) and the RL baseline.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Result;
use serde::{Deserialize, Serialize};

use super::{ReproduceSettings, StageLog};
use crate::baseline::Fig10;
use crate::files::read_json;
use crate::paper;
use crate::sysid::{SysidSummary, load_sysid_summary};
use crate::train::Selection;
use lbic_runtime::TaskTiming;

pub use crate::evaluate::EvaluateSummary;
pub use crate::files::nullable;
pub use crate::intercept::{InterceptFile, InterceptPaper};

/// DIR/metrics.json.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReproduceMetrics {
    /// The resolved settings of the run.
    pub options: ReproduceSettings,
    /// The identification (DIR/sysid/report.json).
    pub sysid: SysidSummary,
    /// The labels (DIR/ilc/metrics.json).
    pub ilc: IlcSection,
    /// The training and the choice of F (DIR/policy/selection.json, online_selection.json);
    /// `null` when the policy folder has no selection.json.
    pub policy: Option<PolicySection>,
    /// ILC, feedforward only and LBIC (DIR/evaluate/metrics.json without the rows).
    pub evaluate: EvaluateSummary,
    /// The interception trials (DIR/intercept/metrics.json without the configuration).
    pub intercept: InterceptFile,
    /// The real-time rounds (`null` when the stage did not run).
    pub realtime: Option<RealtimeSection>,
    /// Robot time as the paper's Fig. 10.
    pub robot_time: RobotTime,
    /// Wall seconds per finished stage.
    pub stage_wall_s: BTreeMap<String, f64>,
    /// Fig. 10 against the feedback-policy RL baseline (only when its log was given).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rl_baseline: Option<RlBaseline>,
}

/// The labels' section of metrics.json, read from DIR/ilc/metrics.json (which names the
/// outcomes `outcomes`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IlcSection {
    /// Mean eq. (8) error of the first trial, m.
    pub ilc_error_first_m: f64,
    /// Mean eq. (8) error of the u* trial, m.
    pub ilc_error_final_m: f64,
    /// Mean final error of the training references, m.
    #[serde(deserialize_with = "nullable")]
    pub ilc_error_final_train_m: Option<f64>,
    /// Mean final error of the validation references, m.
    #[serde(deserialize_with = "nullable")]
    pub ilc_error_final_validation_m: Option<f64>,
    /// Largest eq. (8) error of u*, m.
    pub ilc_error_final_max_m: f64,
    /// Mean eq. (8) error per trial, m.
    pub ilc_error_per_iteration_m: Vec<f64>,
    /// References.
    pub references: usize,
    /// Trials per reference.
    pub iterations: usize,
    /// References per outcome: converged, iteration limit, diverged.
    #[serde(alias = "outcomes")]
    pub outcomes_converged_limit_diverged: [usize; 3],
    /// Robot time of all ILC trials, s.
    pub robot_time_s: f64,
}

/// The policy's section: DIR/policy/selection.json with the online choice of F.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicySection {
    /// The training's selection.
    #[serde(flatten)]
    pub selection: Selection,
    /// The choice of F by online validation (absent when one F was trained).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub online_selection: Option<OnlineSelection>,
}

/// DIR/policy/online_selection.json: the kernel height chosen by interception rounds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OnlineSelection {
    /// The chosen F.
    pub chosen_kernel_height: usize,
    /// How the candidates are ranked.
    pub criterion: String,
    /// Validation rounds per candidate.
    pub trials_per_candidate: u64,
    /// Seed of the validation balls.
    pub seed: u64,
    /// Every candidate's rounds.
    pub candidates: Vec<OnlineCandidate>,
}

/// One candidate's validation rounds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OnlineCandidate {
    /// Kernel height F.
    pub kernel_height: usize,
    /// Mean eq. (8) tracking error over the planned rounds, m (`null`: none planned).
    #[serde(deserialize_with = "nullable")]
    pub mean_tracking_error_m: Option<f64>,
    /// Balls the racket touched.
    pub intercepted: u64,
    /// Balls returned onto the opponent's half.
    pub returned: u64,
    /// Rounds played.
    pub trials: u64,
}

/// The real-time rounds' section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RealtimeSection {
    /// Rounds played.
    pub trials: u64,
    /// Balls the racket touched.
    pub intercepted: u64,
    /// Balls returned.
    pub returned: u64,
    /// Per component: rate, jitter, deadline misses (`null` when not measured).
    pub per_component: Option<Vec<TaskTiming>>,
}

impl From<InterceptFile> for RealtimeSection {
    fn from(f: InterceptFile) -> Self {
        Self {
            trials: f.trials,
            intercepted: f.intercepted,
            returned: f.returned,
            per_component: f.summary.realtime,
        }
    }
}

/// Robot time as the paper's Fig. 10, h.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotTime {
    /// System identification, h.
    pub sysid_h: f64,
    /// ILC trials, h.
    pub ilc_h: f64,
    /// Their sum, h.
    pub total_h: f64,
    /// The paper's total.
    pub paper_total_h: String,
    /// The feedback-policy RL baseline's robot time in the paper, h.
    pub feedback_rl_baseline_h: f64,
    /// What is counted.
    pub definition: String,
}

impl RobotTime {
    /// From the identification's and the ILC trials' robot seconds.
    pub fn new(sysid_s: f64, ilc_s: f64) -> Self {
        Self {
            sysid_h: sysid_s / 3600.0,
            ilc_h: ilc_s / 3600.0,
            total_h: (sysid_s + ilc_s) / 3600.0,
            paper_total_h: paper::ROBOT_TIME_H.into(),
            feedback_rl_baseline_h: paper::RL_BASELINE_ROBOT_TIME_H,
            definition: "as the paper's Fig. 10: system identification plus the ILC trials, in hours of robot (simulated) time".into(),
        }
    }
}

/// The RL baseline's comparison.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RlBaseline {
    /// The PPO episode log read.
    pub log: String,
    /// Fig. 10's numbers.
    pub fig10: Fig10,
}

/// Reads the policy section: `None` without DIR/policy/selection.json; online_selection.json
/// when present (a file that exists must parse).
fn read_policy(out: &Path) -> Result<Option<PolicySection>> {
    let sel = out.join("policy/selection.json");
    if !sel.is_file() {
        return Ok(None);
    }
    let online = out.join("policy/online_selection.json");
    Ok(Some(PolicySection {
        selection: read_json(&sel)?,
        online_selection: if online.is_file() {
            Some(read_json(&online)?)
        } else {
            None
        },
    }))
}

/// Gathers every stage's metrics, the robot time and the stage times from the stages'
/// files under `out`.
pub fn collect_metrics(
    out: &Path,
    o: &ReproduceSettings,
    log: &StageLog,
) -> Result<ReproduceMetrics> {
    let sysid = load_sysid_summary(&out.join("sysid"))?;
    let ilc: IlcSection = read_json(&out.join("ilc/metrics.json"))?;
    let realtime_file = out.join("realtime/metrics.json");
    let realtime = if realtime_file.is_file() {
        Some(read_json::<InterceptFile>(&realtime_file)?.into())
    } else {
        None
    };
    Ok(ReproduceMetrics {
        options: o.clone(),
        robot_time: RobotTime::new(sysid.robot_time_s, ilc.robot_time_s),
        sysid,
        ilc,
        policy: read_policy(out)?,
        evaluate: read_json(&out.join("evaluate/metrics.json"))?,
        intercept: read_json(&out.join("intercept/metrics.json"))?,
        realtime,
        stage_wall_s: log.done.iter().cloned().collect(),
        rl_baseline: None,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use crate::intercept::InterceptMetrics;
    use crate::sysid::Deviation;
    use crate::train::{Candidate, SelectionSummary};
    use lbic_policy::{Loss, StopReason, TrainConfig};
    use serde_json::{Value, json};
    use std::path::PathBuf;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("lbic-repro-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    fn write(path: &Path, v: &Value) {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, serde_json::to_string_pretty(v).unwrap()).unwrap();
    }

    fn candidate(k: usize) -> Candidate {
        Candidate {
            kernel_height: k,
            loss: Loss::L1,
            learning_rate: 3e-3,
            lr_decay_per_epoch: 0.98,
            epochs_run: 150,
            best_epoch: [140, 149, 120],
            stop: StopReason::MaxEpochs,
            val_l1_normalised: [0.1, 0.2, 0.3],
            val_l1_mean_normalised: 0.2,
            val_mae_pu: [800.0, 700.0, 1200.0],
            train_l1_normalised: [0.05, 0.1, 0.15],
            train_time_s: 12.5,
        }
    }

    fn intercept_file(trials: u64, realtime: bool) -> Value {
        let summary = InterceptMetrics {
            trials,
            planned: trials,
            playable: trials,
            intercepted_playable: trials - 1,
            returned_playable: trials - 2,
            intercepted: trials - 1,
            returned: trials - 2,
            mean_distance_m: Some(0.018),
            mean_tracking_error_m: Some(0.021),
            mean_ee_to_target_m: None,
            feedforward: "cnn (F = 5)".into(),
            wall_s: 3.0,
            simulated_s: 2.6 * trials as f64,
            realtime: realtime.then(|| {
                vec![TaskTiming {
                    task: "physics".into(),
                    rate_hz: 100,
                    ticks: 263,
                    ..TaskTiming::default()
                }]
            }),
        };
        json!({
            "summary": summary,
            "trials": trials,
            "intercepted": trials - 1,
            "returned": trials - 2,
            "playable": trials,
            "intercepted_playable": trials - 1,
            "returned_playable": trials - 2,
            "mean_distance_m": 0.018,
            "mean_tracking_error_m": 0.021,
            "paper": { "intercepted": "60 / 60", "returned": "107 / 107", "mean_distance_m": 0.07, "note": "n" },
            "definitions": { "intercepted": "the racket touched the ball" },
            "config": { "ignored": true },
        })
    }

    /// The stage files of a finished full run (four candidates, online choice of F,
    /// real-time rounds), written as the stages write them.
    fn finished_run(name: &str) -> PathBuf {
        let out = tmp(name);
        let sysid = SysidSummary {
            robot_time_s: 4800.0,
            deviation_from_set_a: vec![Deviation {
                dof: 0,
                max_gain_dev_db: 1.25,
                max_phase_dev_deg: 12.5,
                band_hz: [0.2, 4.0],
            }],
        };
        let mut report = serde_json::to_value(&sysid).unwrap();
        report["plant"] = json!("Sim");
        write(&out.join("sysid/report.json"), &report);
        write(
            &out.join("ilc/metrics.json"),
            &json!({
                "ilc_error_first_m": 0.25, "ilc_error_final_m": 0.02,
                "ilc_error_final_train_m": 0.021, "ilc_error_final_validation_m": null,
                "ilc_error_final_max_m": 0.05, "ilc_error_per_iteration_m": [0.25, 0.02],
                "references": 43, "iterations": 30, "outcomes": [40, 3, 0],
                "robot_time_s": 1800.0, "config_hash": "abc", "plant_clipped_commands": 0,
            }),
        );
        let cands: Vec<Candidate> = [1, 3, 5, 7].map(candidate).into();
        let selection = Selection {
            chosen: 0,
            candidates: cands.clone(),
            summary: SelectionSummary {
                data: "DIR/ilc".into(),
                synthetic_labels: false,
                train_references: 30,
                validation_references: 13,
                train_windows: 900,
                validation_windows: 400,
                config: TrainConfig::default(),
                chosen: cands[0].clone(),
                selection_metric: "validation MAE".into(),
            },
        };
        write(
            &out.join("policy/selection.json"),
            &serde_json::to_value(&selection).unwrap(),
        );
        let online = OnlineSelection {
            chosen_kernel_height: 5,
            criterion: "most successes".into(),
            trials_per_candidate: 60,
            seed: 7,
            candidates: [(1, Some(0.0166), 58), (5, None, 0)]
                .map(|(k, e, n)| OnlineCandidate {
                    kernel_height: k,
                    mean_tracking_error_m: e,
                    intercepted: n,
                    returned: n,
                    trials: 60,
                })
                .into(),
        };
        write(
            &out.join("policy/online_selection.json"),
            &serde_json::to_value(&online).unwrap(),
        );
        write(
            &out.join("evaluate/metrics.json"),
            &json!({
                "ff_train_m": 0.2, "ff_validation_m": 0.21, "ilc_train_m": 0.02,
                "ilc_validation_m": 0.021, "lbic_train_m": 0.0312, "lbic_validation_m": null,
                "ilc_recorded_train_m": 0.02, "ilc_recorded_validation_m": 0.021,
                "train_references": 30, "validation_references": 13, "synthetic_labels": false,
                "plant": "Sim", "policy": { "dir": "DIR/policy", "kernel_height": 5 },
                "feedforward_ms_mean": 2.5, "metric": "eq. (8)",
                "per_reference": [{ "index": 0 }],
            }),
        );
        write(
            &out.join("intercept/metrics.json"),
            &intercept_file(107, false),
        );
        write(&out.join("realtime/metrics.json"), &intercept_file(5, true));
        out
    }

    fn settings() -> ReproduceSettings {
        super::super::settings(&super::super::ReproduceOptions::new("unused", 0)).unwrap()
    }

    fn log() -> StageLog {
        StageLog {
            settings: None,
            done: vec![("sysid".into(), 1.5), ("ilc".into(), 2.5)],
        }
    }

    #[test]
    fn the_metrics_of_a_full_run_read_back_equal_and_keep_every_stage_figure() {
        let out = finished_run("full");
        let m = collect_metrics(&out, &settings(), &log()).unwrap();
        // robot time from the two stages' seconds
        assert_eq!(m.robot_time.total_h, (4800.0 + 1800.0) / 3600.0);
        assert_eq!(m.ilc.outcomes_converged_limit_diverged, [40, 3, 0]);
        assert_eq!(m.ilc.ilc_error_final_validation_m, None);
        assert_eq!(m.evaluate.lbic_train_m, Some(0.0312));
        let p = m.policy.as_ref().unwrap();
        assert_eq!(p.selection.candidates.len(), 4);
        assert_eq!(p.online_selection.as_ref().unwrap().chosen_kernel_height, 5);
        let rt = m.realtime.as_ref().unwrap();
        assert_eq!(
            (rt.trials, rt.per_component.as_ref().unwrap().len()),
            (5, 1)
        );
        // metrics.json as written: the stage sections keep their files' content (without
        // the evaluation's rows and the interception's configuration), nulls stay null
        let v = serde_json::to_value(&m).unwrap();
        let file = |p: &str| -> Value {
            serde_json::from_str(&std::fs::read_to_string(out.join(p)).unwrap()).unwrap()
        };
        let mut ev = file("evaluate/metrics.json");
        ev.as_object_mut().unwrap().remove("per_reference");
        assert_eq!(v["evaluate"], ev);
        let mut ic = file("intercept/metrics.json");
        ic.as_object_mut().unwrap().remove("config");
        assert_eq!(v["intercept"], ic);
        let mut pol = file("policy/selection.json");
        pol["online_selection"] = file("policy/online_selection.json");
        assert_eq!(v["policy"], pol);
        assert_eq!(v["ilc"]["ilc_error_final_validation_m"], Value::Null);
        assert_eq!(v["stage_wall_s"], json!({ "sysid": 1.5, "ilc": 2.5 }));
        assert!(v.get("rl_baseline").is_none());
        // and metrics.json reads back into the same value
        let back: ReproduceMetrics = serde_json::from_value(v.clone()).unwrap();
        assert_eq!(back, m);
        // the report shows the online choice with every candidate's rounds
        let html = super::super::report::report_html(&out, &m).unwrap();
        assert!(
            html.contains("F = 5 by online validation")
                && html.contains("F = 1: 58 + 58, 0.0166 m")
                && html.contains("F = 5: 0 + 0, - m"),
            "{html}"
        );
        assert!(html.contains("0.0312 / - m") && html.contains("106 / 107"));
        // a quick run: one candidate, no online selection, no real-time rounds
        std::fs::remove_file(out.join("policy/online_selection.json")).unwrap();
        std::fs::remove_dir_all(out.join("realtime")).unwrap();
        let q = collect_metrics(&out, &settings(), &log()).unwrap();
        let qv = serde_json::to_value(&q).unwrap();
        assert!(qv["policy"].get("online_selection").is_none());
        assert_eq!(qv["realtime"], Value::Null);
        let html = super::super::report::report_html(&out, &q).unwrap();
        assert!(html.contains("<td>F = 1</td>"), "{html}");
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn a_stage_file_without_a_field_the_report_needs_is_refused_by_file_and_field() {
        // (file, field removed, the field the error names when it is another)
        let cases = [
            ("ilc/metrics.json", "/ilc_error_final_validation_m", None),
            (
                "ilc/metrics.json",
                "/outcomes",
                Some("outcomes_converged_limit_diverged"),
            ),
            ("sysid/report.json", "/robot_time_s", None),
            ("evaluate/metrics.json", "/lbic_train_m", None),
            ("intercept/metrics.json", "/summary/trials", None),
            ("realtime/metrics.json", "/returned", None),
            ("policy/selection.json", "/summary/chosen", None),
            (
                "policy/online_selection.json",
                "/candidates/0/mean_tracking_error_m",
                None,
            ),
        ];
        for (k, (file, pointer, named)) in cases.into_iter().enumerate() {
            let out = finished_run(&format!("missing-{k}"));
            let path = out.join(file);
            let mut v: Value =
                serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
            let (parent, field) = pointer.rsplit_once('/').unwrap();
            let obj = if parent.is_empty() {
                &mut v
            } else {
                v.pointer_mut(parent).unwrap()
            };
            assert!(obj.as_object_mut().unwrap().remove(field).is_some());
            write(&path, &v);
            let e = format!(
                "{:#}",
                collect_metrics(&out, &settings(), &log()).unwrap_err()
            );
            assert!(
                e.contains(&path.display().to_string())
                    && e.contains(&format!("missing field `{}`", named.unwrap_or(field))),
                "{file} without {pointer}: {e}"
            );
            std::fs::remove_dir_all(&out).unwrap();
        }
    }
}
