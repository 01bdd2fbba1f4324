//! The reproduction's report: the self-contained DIR/report.html drawn from the typed
//! metrics ([`ReproduceMetrics`], DIR/metrics.json): figures embedded, our numbers beside
//! the paper's, the resolved configuration.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use super::metrics::ReproduceMetrics;
use crate::labels::ReferenceSource;
use crate::paper;

/// A number with `digits` decimals, `-` when there is none (or it is not finite).
pub fn fmt_num(v: Option<f64>, digits: usize) -> String {
    v.filter(|x| x.is_finite())
        .map_or_else(|| "-".to_string(), |x| format!("{x:.digits$}"))
}

/// Standard base64 (RFC 4648, with padding) for embedding PNGs in the report.
fn base64(bytes: &[u8]) -> String {
    const T: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let n = (u32::from(c[0]) << 16)
            | (u32::from(*c.get(1).unwrap_or(&0)) << 8)
            | u32::from(*c.get(2).unwrap_or(&0));
        s.push(T[(n >> 18) as usize & 63] as char);
        s.push(T[(n >> 12) as usize & 63] as char);
        s.push(if c.len() > 1 {
            T[(n >> 6) as usize & 63] as char
        } else {
            '='
        });
        s.push(if c.len() > 2 {
            T[n as usize & 63] as char
        } else {
            '='
        });
    }
    s
}

fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// The figures of the report: (caption, path under DIR); Fig. 10 only when the metrics
/// hold the RL baseline's comparison (a figure left by an earlier run is not shown).
fn figures(out: &Path, m: &ReproduceMetrics) -> Vec<(String, PathBuf)> {
    let mut v = vec![
        (
            "Identified FRF of the simulated arm vs set A (sysid)".to_string(),
            out.join("sysid/frf.png"),
        ),
        (
            "Fig. 3: ILC on one reference".into(),
            first_match(&out.join("ilc"), "fig3_ref_"),
        ),
        (
            "ILC error per iteration".into(),
            out.join("ilc/error_per_iteration.png"),
        ),
        ("CNN training losses".into(), out.join("policy/losses.png")),
        (
            "Fig. 4: ILC vs feedforward only vs LBIC".into(),
            out.join("evaluate/fig4_errors.png"),
        ),
        (
            "Fig. 5: one validation reference".into(),
            first_match(&out.join("evaluate"), "fig5_ref_"),
        ),
        (
            "Fig. 7: joint tracking in an interception round".into(),
            out.join("intercept/fig7_joint_tracking.png"),
        ),
        (
            "Fig. 8: an interception round in the world frame".into(),
            out.join("intercept/fig8_round.png"),
        ),
        (
            "Fig. 9: distance errors of the interceptions".into(),
            out.join("intercept/fig9_distance_errors.png"),
        ),
        (
            "Fig. 10: success against robot time, LBIC and the feedback-policy RL baseline (PPO on the lab's task)".into(),
            out.join("fig10.png"),
        ),
    ];
    let with_baseline = m.rl_baseline.is_some();
    v.retain(|(_, p)| p.is_file() && (with_baseline || !p.ends_with("fig10.png")));
    v
}

fn first_match(dir: &Path, prefix: &str) -> PathBuf {
    let mut names: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    p.file_name()
                        .and_then(|n| n.to_str())
                        .is_some_and(|n| n.starts_with(prefix) && n.ends_with(".png"))
                })
                .collect()
        })
        .unwrap_or_default();
    names.sort();
    names.into_iter().next().unwrap_or_default()
}

/// The rows of the report's table: (quantity, this run, the paper).
fn comparison_rows(m: &ReproduceMetrics) -> Vec<(String, String, String)> {
    let mut dev = String::new();
    for d in &m.sysid.deviation_from_set_a {
        dev.push_str(&format!(
            "DoF{} {:.2} dB / {:.1}&deg;; ",
            d.dof, d.max_gain_dev_db, d.max_phase_dev_deg
        ));
    }
    let (ilc, ev, ic) = (&m.ilc, &m.evaluate, &m.intercept);
    let pair = |a: Option<f64>, b: Option<f64>| format!("{} / {} m", fmt_num(a, 4), fmt_num(b, 4));
    let mut rows = vec![
        (
            "Identified model vs set A, 0.2-4 Hz (max gain / phase deviation)".into(),
            dev,
            "(set A is the real robot's model; goal within 3 dB / 30&deg;)".into(),
        ),
        (
            "ILC: mean eq. (8) error, first &rarr; last trial".into(),
            format!(
                "{} &rarr; {} m (train {} / validation {}; {} references x {} trials; {})",
                fmt_num(Some(ilc.ilc_error_first_m), 4),
                fmt_num(Some(ilc.ilc_error_final_m), 4),
                fmt_num(ilc.ilc_error_final_train_m, 4),
                fmt_num(ilc.ilc_error_final_validation_m, 4),
                ilc.references,
                ilc.iterations,
                match m.options.source {
                    ReferenceSource::Recorded =>
                        "references to the recorded interceptions (the paper's)",
                    ReferenceSource::Launcher => "one plan each to balls of the simulated launcher",
                    ReferenceSource::Online =>
                        "the online loop's re-planned references for balls of the simulated launcher",
                }
            ),
            "near-perfect tracking after 30 iterations (20 enough)".into(),
        ),
        (
            "ILC u* replayed (train / validation)".into(),
            pair(ev.ilc_train_m, ev.ilc_validation_m),
            "&mdash;".into(),
        ),
        (
            "CNN feedforward only (train / validation)".into(),
            pair(ev.ff_train_m, ev.ff_validation_m),
            "much worse than ILC; no train / validation gap".into(),
        ),
        (
            "LBIC: CNN feedforward + PID (train / validation)".into(),
            pair(ev.lbic_train_m, ev.lbic_validation_m),
            format!(
                "under {} m, train and validation alike",
                paper::LBIC_ERROR_BOUND_M
            ),
        ),
        (
            "CNN kernel height F".into(),
            kernel_height_row(m),
            "chosen by the validation loss".into(),
        ),
        (
            "Interceptions".into(),
            format!(
                "{} / {} ({} / {} of the balls that bounce on the robot's half)",
                ic.intercepted, ic.trials, ic.intercepted_playable, ic.playable
            ),
            paper::INTERCEPTED.into(),
        ),
        (
            "Returns onto the opponent's half".into(),
            format!(
                "{} / {} ({} / {} of the balls that bounce on the robot's half)",
                ic.returned, ic.trials, ic.returned_playable, ic.playable
            ),
            format!(
                "{} (feedback-policy RL: {})",
                paper::RETURNED,
                paper::RL_BASELINE_RETURN_RATE
            ),
        ),
        (
            "Mean eq. (8) tracking error in the interception rounds (Fig. 9)".into(),
            format!("{} m", fmt_num(ic.mean_tracking_error_m, 4)),
            format!("about {} m", paper::ROUND_TRACKING_ERROR_M),
        ),
        (
            "Planned interception point vs ball at the hit".into(),
            format!("{} m", fmt_num(ic.mean_distance_m, 4)),
            "&mdash;".into(),
        ),
        (
            "Robot time: system identification + ILC (Fig. 10)".into(),
            format!(
                "{} h + {} h = {} h",
                fmt_num(Some(m.robot_time.sysid_h), 2),
                fmt_num(Some(m.robot_time.ilc_h), 2),
                fmt_num(Some(m.robot_time.total_h), 2)
            ),
            format!(
                "{} h (feedback-policy RL: about {} h)",
                paper::ROBOT_TIME_H,
                paper::RL_BASELINE_ROBOT_TIME_H
            ),
        ),
    ];
    if let Some(b) = &m.rl_baseline {
        let f = &b.fig10;
        let hours = |v: Option<f64>| v.map_or("not reached".to_string(), |h| format!("{h:.2} h"));
        rows.push((
            "Feedback-policy RL baseline on this simulator (PPO, the lab's task and hyperparameters)".into(),
            format!(
                "{} episodes, {} steps, {:.2} robot h; rolling {} episodes: hit rate best {} (LBIC {}, reached at {}), return rate best {} (LBIC {}, reached at {})",
                f.ppo_episodes,
                f.ppo_env_steps,
                f.ppo_robot_hours,
                f.window,
                fmt_num(f.hit.ppo_best_rate, 3),
                fmt_num(Some(f.hit.lbic_rate), 3),
                hours(f.hit.ppo_hours_to_lbic_rate),
                fmt_num(f.returned.ppo_best_rate, 3),
                fmt_num(Some(f.returned.lbic_rate), 3),
                hours(f.returned.ppo_hours_to_lbic_rate),
            ),
            format!(
                "about {} h of robot time (return rate {})",
                paper::RL_BASELINE_ROBOT_TIME_H,
                paper::RL_BASELINE_RETURN_RATE
            ),
        ));
    }
    rows
}

/// The kernel height's cell: the training's choice, or the online validation's with every
/// candidate's rounds.
fn kernel_height_row(m: &ReproduceMetrics) -> String {
    let Some(p) = &m.policy else {
        return "F = -".into();
    };
    match &p.online_selection {
        None => format!("F = {}", p.selection.summary.chosen.kernel_height),
        Some(o) => format!(
            "F = {} by online validation (interceptions + returns and eq. (8) error in {} rounds of validation balls: {})",
            o.chosen_kernel_height,
            o.trials_per_candidate,
            o.candidates
                .iter()
                .map(|r| format!(
                    "F = {}: {} + {}, {} m",
                    r.kernel_height,
                    r.intercepted,
                    r.returned,
                    fmt_num(r.mean_tracking_error_m, 4)
                ))
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// The self-contained HTML report.
pub fn report_html(out: &Path, m: &ReproduceMetrics) -> Result<String> {
    let rows = comparison_rows(m);
    let mut html = String::from(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>lbic reproduce</title>\n<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}table{border-collapse:collapse;width:100%}td,th{border:1px solid #ccc;padding:.4em;text-align:left;vertical-align:top}th{background:#f3f3f3}img{max-width:100%;border:1px solid #ddd}pre{background:#f7f7f7;padding:1em;overflow-x:auto;font-size:85%}figure{margin:1.5em 0}</style></head><body>\n",
    );
    html.push_str("<h1>lbic reproduce</h1>\n<p>Ma, B&uuml;chler, Sch&ouml;lkopf and Muehlebach (2023), <i>Reinforcement learning with model-based feedforward inputs for robotic table tennis</i>, reproduced on the simulated PAM arm.");
    if m.options.quick {
        html.push_str(" <b>Quick run: small counts, not the paper's experiment.</b>");
    }
    html.push_str("</p>\n<h2>Our numbers beside the paper's</h2>\n<table><tr><th>quantity</th><th>this run</th><th>paper</th></tr>\n");
    for (a, b, c) in &rows {
        html.push_str(&format!("<tr><td>{a}</td><td>{b}</td><td>{c}</td></tr>\n"));
    }
    html.push_str("</table>\n<h2>Stage times (wall clock)</h2>\n<table><tr><th>stage</th><th>seconds</th></tr>\n");
    for (k, v) in &m.stage_wall_s {
        html.push_str(&format!("<tr><td>{}</td><td>{v:.1}</td></tr>\n", escape(k)));
    }
    html.push_str("</table>\n");
    if let Some(rt) = m.realtime.as_ref().and_then(|r| r.per_component.as_ref()) {
        html.push_str("<h2>Real-time runner</h2>\n<table><tr><th>component</th><th>rate</th><th>mean jitter</th><th>p99 jitter</th><th>max jitter</th><th>deadline misses / ticks</th></tr>\n");
        for t in rt {
            html.push_str(&format!(
                "<tr><td>{}</td><td>{} Hz</td><td>{:.0} &micro;s</td><td>{:.0} &micro;s</td><td>{:.0} &micro;s</td><td>{} / {}</td></tr>\n",
                escape(&t.task),
                t.rate_hz,
                t.mean_jitter_us,
                t.p99_jitter_us,
                t.max_jitter_us,
                t.deadline_misses,
                t.ticks
            ));
        }
        html.push_str("</table>\n");
    }
    html.push_str("<h2>Figures</h2>\n");
    for (caption, path) in figures(out, m) {
        let bytes = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
        html.push_str(&format!(
            "<figure><img alt=\"{c}\" src=\"data:image/png;base64,{}\"><figcaption>{c}</figcaption></figure>\n",
            base64(&bytes),
            c = escape(&caption)
        ));
    }
    html.push_str("<h2>Resolved configuration and seed</h2>\n<pre>");
    html.push_str(&escape(&serde_json::to_string_pretty(
        &serde_json::to_value(&m.options)?,
    )?));
    for stage in ["sysid", "ilc", "intercept"] {
        if let Ok(text) = std::fs::read_to_string(out.join(stage).join("config.json")) {
            html.push_str(&format!("\n\n{stage}/config.json:\n{}", escape(&text)));
        }
    }
    html.push_str(
        "</pre>\n<p>All metrics: <code>metrics.json</code> beside this file.</p>\n</body></html>\n",
    );
    Ok(html)
}

#[cfg(test)]
mod tests {
    use super::base64;

    #[test]
    fn base64_matches_rfc_4648_vectors() {
        for (plain, enc) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(plain.as_bytes()), enc);
        }
    }
}
