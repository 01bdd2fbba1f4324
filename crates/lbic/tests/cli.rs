//! End-to-end checks of the `lbic` binary: the commands a user runs, their files and errors.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed call is a failed test

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn lbic(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lbic"))
        .args(args)
        .output()
        .expect("running lbic")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lbic-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn data_dir() -> Option<PathBuf> {
    let d = lbic_core::data::shared_data_dir();
    if d.is_none() {
        eprintln!("skipped: real data not found");
    }
    d
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("reading json"))
        .expect("parsing json")
}

#[test]
fn sysid_set_a_recovers_set_a_within_1_db_and_5_degrees() {
    let out = tmp("sysid");
    let o = lbic(&["sysid", "--plant", "setA", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "model.json",
        "frf.csv",
        "frf.png",
        "report.json",
        "config.json",
    ] {
        assert!(out.join(f).is_file(), "missing {f}");
    }
    let model = json(&out.join("model.json"));
    let dofs = model["dofs"].as_array().unwrap();
    assert_eq!(dofs.len(), 4);
    // numerators unscaled: set A's DoF0 b0 is -0.2689e-5
    let b0 = dofs[0]["num"][0].as_f64().unwrap();
    assert!((b0 + 0.268873573843934e-5).abs() < 0.01e-5, "b0 = {b0}");
    assert_eq!(dofs[3]["delay"].as_u64(), Some(1));
    let report = json(&out.join("report.json"));
    for d in report["deviation_from_set_a"].as_array().unwrap() {
        let db = d["max_gain_dev_db"].as_f64().unwrap();
        let deg = d["max_phase_dev_deg"].as_f64().unwrap();
        assert!(db < 1.0 && deg < 5.0, "DoF{}: {db} dB, {deg} deg", d["dof"]);
    }
    let csv = std::fs::read_to_string(out.join("frf.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(header.starts_with("dof,f_hz,bla_re,bla_im,mag_db,phase_deg"));
    // 4 DoFs x 40 bins
    assert_eq!(csv.lines().count(), 1 + 4 * 40);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn sysid_rejects_a_bad_config_naming_the_field() {
    let out = tmp("badcfg");
    std::fs::create_dir_all(&out).unwrap();
    let cfg = out.join("sysid.toml");
    std::fs::write(&cfg, "signals = 1\n").unwrap();
    let o = lbic(&[
        "sysid",
        "--plant",
        "setA",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("signals"), "{err}");
    std::fs::write(&cfg, "signalz = 3\n").unwrap();
    let o = lbic(&[
        "sysid",
        "--plant",
        "setA",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("signalz"));
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn plan_writes_the_reference_and_refuses_unreachable_targets() {
    let o = lbic(&["plan", "--target", "0.65,0.25,1.07", "--t-hit", "0.9"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = String::from_utf8(o.stdout).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next().unwrap(),
        "t_s,q0_rad,q1_rad,q2_rad,dq0_radps,dq1_radps,dq2_radps,ddq0_radps2,ddq1_radps2,ddq2_radps2,theta_rad,eta_m,xi_m"
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    // T1 + 1.5 s + 0.2 s at 100 Hz, first and last at rest
    assert_eq!(rows.len(), 261);
    assert!((rows[0][2] - 0.514884).abs() < 1e-9 && (rows[260][2] - 0.514884).abs() < 1e-9);
    // at t = 0.9 s: the end effector at the target with tangential speed 5 m/s
    let hit = &rows[90];
    assert!((hit[0] - 0.9).abs() < 1e-9);
    let eta = hit[11];
    assert!((eta * hit[4]).abs() - 5.0 < 1e-6 && (eta * hit[4]).abs() > 5.0 - 1e-6);
    let o = lbic(&["plan", "--target", "1.5,0,1.2", "--t-hit", "0.9"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("out of reach") && err.contains("0.72"),
        "{err}"
    );
}

#[test]
fn ball_commands_on_recorded_data() {
    let Some(d) = data_dir() else { return };
    let set = d.join("launcher_2019/ball_gun_pos_1");
    let o = lbic(&["ball", "fit-impact", "--data", set.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let fit = v.as_object().unwrap().values().next().unwrap();
    let g = &fit["gamma"];
    // physical: restitution along the normal flips and shrinks vz
    let gzz = g[2][2].as_f64().unwrap();
    assert!((-1.0..-0.8).contains(&gzz), "Gamma_zz = {gzz}");
    let file = std::fs::read_dir(d.join("aimy_2023"))
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| {
            p.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with("mn5008_no_spin_000")
        })
        .unwrap();
    let o = lbic(&[
        "ball",
        "predict",
        "--input",
        file.to_str().unwrap(),
        "--until-s",
        "0.3",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["apex_m"].as_array().unwrap().len(), 3);
    assert!(v["t_apex_s"].as_f64().unwrap().is_finite());
    let o = lbic(&[
        "ball",
        "predict",
        "--input",
        d.join("pamy1_interceptions.csv").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a ball trajectory"));
}

#[test]
fn ball_evaluate_writes_its_tables_and_figure_on_a_recorded_set() {
    let Some(d) = data_dir() else { return };
    let mut files: Vec<String> = std::fs::read_dir(d.join("aimy_2023"))
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with("mn5008_no_spin_")
        })
        .map(|p| p.to_string_lossy().into_owned())
        .collect();
    files.sort();
    let out = tmp("ball-eval");
    let mut args = vec!["ball", "evaluate", "--out", out.to_str().unwrap(), "--data"];
    args.extend(files.iter().map(String::as_str));
    let o = lbic(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "table.json",
        "table.csv",
        "arcs.csv",
        "evaluation.json",
        "evaluation.png",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    // Every arc is scored or counted as failed under every model and protocol; the ones
    // with parameters to fit score every apex with a finite error.
    let table = std::fs::read_to_string(out.join("table.csv")).unwrap();
    assert!(
        table.starts_with("set,model,protocol,target,horizon_s,n,failed,median_m,"),
        "table.csv header: {}",
        table.lines().next().unwrap_or("")
    );
    let rows: Vec<Vec<&str>> = table
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    for m in ["linear", "spin"] {
        for p in ["leave_one_out", "other_sets", "defaults"] {
            let apex: Vec<&Vec<&str>> = rows
                .iter()
                .filter(|r| r[1] == m && r[2] == p && r[3] == "apex")
                .collect();
            assert!(!apex.is_empty(), "{m} {p}: no apex rows");
            for r in apex {
                let (n, failed): (usize, usize) = (r[5].parse().unwrap(), r[6].parse().unwrap());
                assert_eq!(n + failed, files.len(), "{m} {p}: arcs accounted {r:?}");
                // One set only: nothing to fit `other_sets` on, so every arc fails there.
                if p == "other_sets" {
                    assert_eq!(n, 0, "{m} {p}: {r:?}");
                    continue;
                }
                assert_eq!(n, files.len(), "{m} {p}: arcs scored {r:?}");
                let med: f64 = r[7].parse().unwrap();
                assert!(med.is_finite() && med > 0.0 && med < 0.5, "{m} {p}: {r:?}");
            }
        }
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn every_subcommand_has_help() {
    for sub in [
        "sysid",
        "ilc",
        "train",
        "evaluate",
        "intercept",
        "reproduce",
        "plan",
        "ball",
        "bench",
    ] {
        let o = lbic(&[sub, "--help"]);
        assert!(o.status.success(), "{sub}");
        assert!(
            String::from_utf8_lossy(&o.stdout).len() > 200,
            "{sub} help too short"
        );
    }
}

#[test]
fn intercept_is_deterministic_resumes_and_refuses_another_configuration() {
    let a = tmp("intercept-a");
    let b = tmp("intercept-b");
    let run = |out: &Path, trials: &str, seed: &str| {
        lbic(&[
            "intercept",
            "--feedforward",
            "inverse",
            "--trials",
            trials,
            "--seed",
            seed,
            "--out",
            out.to_str().unwrap(),
        ])
    };
    let o = run(&a, "3", "4");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m = json(&a.join("metrics.json"));
    assert_eq!(m["trials"], 3);
    let intercepted = m["intercepted"].as_u64().unwrap();
    let returned = m["returned"].as_u64().unwrap();
    assert!(returned <= intercepted && intercepted <= 3, "{m}");
    for f in ["trials.csv", "fig9_distance_errors.png", "config.json"] {
        assert!(a.join(f).is_file(), "{f} missing");
    }
    // 2 trials, then resume to 3: the same rows as one run of 3 (deterministic per seed)
    assert!(run(&b, "2", "4").status.success());
    assert!(run(&b, "3", "4").status.success());
    let rows = |d: &Path| std::fs::read_to_string(d.join("trials.csv")).unwrap();
    assert_eq!(rows(&a), rows(&b));
    assert_eq!(rows(&a).lines().count(), 4);
    // the same folder with another seed is refused, naming the way out
    let o = run(&a, "3", "5");
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("different configuration") && err.contains("--fresh"),
        "{err}"
    );
    // the CNN needs a policy folder
    let o = lbic(&["intercept", "--trials", "1", "--out", a.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--policy"));
}

#[test]
fn reproduce_quick_runs_every_stage_and_resumes() {
    let out = tmp("reproduce");
    let o = lbic(&["reproduce", "--quick", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m = json(&out.join("metrics.json"));
    assert_eq!(m["intercept"]["trials"], 5);
    assert!(m["intercept"]["intercepted"].as_u64().unwrap() <= 5);
    assert!(m["robot_time"]["total_h"].as_f64().unwrap() > 0.0);
    let lbic_val = m["evaluate"]["lbic_validation_m"].as_f64().unwrap();
    assert!(lbic_val.is_finite() && lbic_val > 0.0, "{m}");
    assert_eq!(m["stage_wall_s"].as_object().unwrap().len(), 6);
    assert_eq!(m["realtime"]["per_component"].as_array().unwrap().len(), 6);
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("<table") && html.contains("107 / 107"));
    assert!(html.matches("data:image/png;base64,").count() >= 8);
    // a second run finds every stage done and rewrites the same numbers
    let o = lbic(&["reproduce", "--quick", "--out", out.to_str().unwrap()]);
    assert!(o.status.success());
    assert_eq!(
        String::from_utf8_lossy(&o.stdout)
            .matches("done earlier")
            .count(),
        6
    );
    let m2 = json(&out.join("metrics.json"));
    assert_eq!(m["intercept"], m2["intercept"]);
    assert_eq!(m["evaluate"], m2["evaluate"]);
    // Fig. 10 against an RL baseline's log, added to the finished folder without running
    // a stage: 600 episodes, the first 300 without a hit, then all hits, 10 s each.
    let log = out.join("ppo_log.csv");
    let mut text = String::from(
        "episode,env_steps,periods,robot_hours,hit,returned,reward,agent_steps,episode_periods,reset_s,wall_s\n",
    );
    for k in 1..=600u32 {
        text.push_str(&format!(
            "{k},{},{},{},{},0,-0.5,100,100,1.0,1.0\n",
            100 * k,
            100 * k,
            f64::from(k) * 10.0 / 3600.0,
            u8::from(k > 300)
        ));
    }
    std::fs::write(&log, text).unwrap();
    let o = lbic(&[
        "reproduce",
        "--quick",
        "--out",
        out.to_str().unwrap(),
        "--rl-baseline",
        log.to_str().unwrap(),
        "--rl-window",
        "100",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m3 = json(&out.join("metrics.json"));
    assert_eq!(m["intercept"], m3["intercept"]);
    // metrics.json is the typed metrics: read back and written again, it is unchanged
    let typed: lbic_experiments::reproduce::ReproduceMetrics =
        serde_json::from_value(m3.clone()).unwrap();
    assert_eq!(serde_json::to_value(&typed).unwrap(), m3);
    let f = &m3["rl_baseline"]["fig10"];
    assert_eq!(f["ppo_episodes"], 600);
    let n = m["intercept"]["intercepted"].as_u64().unwrap();
    assert_eq!(f["hit"]["lbic_rate"].as_f64().unwrap(), n as f64 / 5.0);
    // The first full window of 100 with a hit rate >= n / 5 ends at episode 300 + 20 n
    // (the first full window, episode 100, when n = 0).
    let k = if n == 0 {
        100.0
    } else {
        300.0 + 20.0 * n as f64
    };
    let h = f["hit"]["ppo_hours_to_lbic_rate"].as_f64().unwrap();
    assert!((h - k * 10.0 / 3600.0).abs() < 1e-9, "{f}");
    assert_eq!(f["returned"]["ppo_best_rate"].as_f64(), Some(0.0));
    assert_eq!(json(&out.join("fig10.json")), *f);
    assert_eq!(&std::fs::read(out.join("fig10.png")).unwrap()[1..4], b"PNG");
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("Fig. 10: success against robot time"));
    // A corrupted log is refused with its name, and the metrics already written survive.
    std::fs::write(&log, "episode,robot_hours\n1,x\n").unwrap();
    let o = lbic(&[
        "reproduce",
        "--quick",
        "--out",
        out.to_str().unwrap(),
        "--rl-baseline",
        log.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("ppo_log.csv"));
    assert_eq!(json(&out.join("metrics.json")), m3);
    // other options on the same folder are refused
    let o = lbic(&[
        "reproduce",
        "--quick",
        "--seed",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--fresh"));
}

#[test]
fn intercept_over_shared_memory_leaves_the_last_values_for_other_processes() {
    let out = tmp("intercept-shm");
    let name = format!("lbic-cli-test-{}", std::process::id());
    let o = lbic(&[
        "intercept",
        "--feedforward",
        "inverse",
        "--trials",
        "1",
        "--shm",
        &name,
        "--shm-keep",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let path = lbic_runtime::ShmName::new(&name).unwrap().path();
    let region =
        lbic_runtime::ShmRegion::open(&path, &lbic_runtime::ShmLayout::loop_layout()).unwrap();
    let slots = region.bus().unwrap().loop_slots().unwrap();
    // one command per control tick of the round, the last one readable from outside
    let log: (u64, serde_json::Value) =
        serde_json::from_str(&std::fs::read_to_string(out.join("round_log.json")).unwrap())
            .unwrap();
    let commands = log.1["commands"].as_array().unwrap().len() as u64;
    assert!(commands > 100);
    assert_eq!(slots.command.sequence(), commands);
    assert!(slots.command.read().is_ok());
    drop(region);
    let _ = std::fs::remove_file(&path);
}

#[test]
fn intercept_plays_in_the_scene_given_and_refuses_a_bad_one_by_file_and_field() {
    let dir = tmp("scene");
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[table]\nlength_m = -2.0\n").unwrap();
    let out = dir.join("run");
    let args = |scene: &Path| {
        [
            "intercept",
            "--feedforward",
            "inverse",
            "--trials",
            "1",
            "--scene",
            scene.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]
        .map(String::from)
    };
    let o = lbic(&args(&bad).iter().map(String::as_str).collect::<Vec<_>>());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("bad.toml") && err.contains("table.length_m"),
        "{err}"
    );
    assert!(
        !out.join("config.json").exists(),
        "nothing written for a bad scene"
    );
    // A scene with the net moved 10 cm towards the opponent and another held roll: the run
    // records it (scene.toml and config.json) and its outcome judges returns at that net.
    let good = dir.join("good.toml");
    std::fs::write(
        &good,
        "[arm]\nracket_roll_rad = 0.06\n[table]\ncenter_xy_m = [0.4, 1.67]\n",
    )
    .unwrap();
    let o = lbic(&args(&good).iter().map(String::as_str).collect::<Vec<_>>());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let written = std::fs::read_to_string(out.join("scene.toml")).unwrap();
    assert!(written.contains("racket_roll_rad = 0.06"), "{written}");
    let cfg = json(&out.join("config.json"));
    assert_eq!(cfg["scene"]["table"]["center_xy_m"][1], 1.67);
    assert_eq!(cfg["ball_world"]["truth"]["table"]["center_xy_m"][1], 1.67);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn intercept_plays_an_aimy_launcher_setting_by_its_name() {
    let out = tmp("aimy-setting");
    let o = lbic(&[
        "intercept",
        "--feedforward",
        "zero",
        "--trials",
        "1",
        "--launcher",
        "no-spin-1200",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let cfg = json(&out.join("config.json"));
    assert_eq!(cfg["launcher"], "no-spin-1200");
    // The setting's calibrated truth (its drag), not the simulator's default.
    assert!(
        (cfg["ball_world"]["truth"]["flight"]["kd_per_m"]
            .as_f64()
            .unwrap()
            - 0.11)
            .abs()
            < 1e-9
    );
    let o = lbic(&[
        "intercept",
        "--launcher",
        "sidespin",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("no-spin-1200"));
    let _ = std::fs::remove_dir_all(&out);
}
