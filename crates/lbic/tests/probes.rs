//! The high-severity probes of issue 18 run against the `lbic` binary: shared-memory names
//! that escape /dev/shm or name a foreign file, unbounded numbers that used to abort on a
//! failed allocation, and scaled time stamps that used to hang `lbic ball predict`.
//!
//! Each probe runs in a fresh sandbox folder (the working directory of the run) and checks:
//! a non-zero exit, exactly one `error:` line naming the field or file, and nothing written
//! outside the sandbox (no victim file changed, no region left in /dev/shm).
//! A watchdog kills a run that does not finish within `HANG_GUARD` so that a hang fails
//! the test instead of blocking the suite (a guard, not a timing assertion).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed call is a failed test

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// Longest a probe may run before it counts as hung (generous: a debug build on a busy
/// two-core machine).
const HANG_GUARD: Duration = Duration::from_secs(600);

/// A fresh folder for one probe, removed on drop.
struct Sandbox(PathBuf);

impl Sandbox {
    fn new(name: &str) -> Self {
        let d = std::env::temp_dir().join(format!("lbic-probe-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        Self(d)
    }
    fn path(&self) -> &Path {
        &self.0
    }
    fn file(&self, name: &str, text: &str) -> PathBuf {
        let p = self.0.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }
    /// Names in the sandbox, sorted.
    fn entries(&self) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(&self.0)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }
}

impl Drop for Sandbox {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Runs `lbic args` with `cwd` as working directory; kills it after [`HANG_GUARD`].
fn lbic_in(cwd: &Path, args: &[&str]) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_lbic"))
        .args(args)
        .current_dir(cwd)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("running lbic");
    let start = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if start.elapsed() > HANG_GUARD {
            let _ = child.kill();
            let out = child.wait_with_output().unwrap();
            panic!(
                "lbic {args:?} hung (killed after {HANG_GUARD:?}); stderr: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Asserts a failed run with exactly one `error:` line that contains every `needles`
/// entry; returns that line.
fn assert_one_line_error(o: &Output, needles: &[&str]) -> String {
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success(),
        "expected a failure, got {:?}; stderr: {stderr}",
        o.status
    );
    assert!(
        o.status.code().is_some(),
        "killed by a signal (abort?): {:?}; stderr: {stderr}",
        o.status
    );
    let errors: Vec<&str> = stderr
        .lines()
        .filter(|l| l.trim_start().starts_with("error"))
        .collect();
    assert_eq!(errors.len(), 1, "one error line expected; stderr: {stderr}");
    for n in needles {
        assert!(
            errors[0].contains(n),
            "error line lacks {n:?}: {}",
            errors[0]
        );
    }
    errors[0].to_string()
}

/// Files in /dev/shm whose name contains `tag`.
fn shm_files(tag: &str) -> Vec<String> {
    std::fs::read_dir("/dev/shm")
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.contains(tag))
                .collect()
        })
        .unwrap_or_default()
}

fn shm_tag(name: &str) -> String {
    format!("lbic-probe-{}-{name}", std::process::id())
}

const VICTIM: &str = "precious data, not a region\n";

/// `lbic intercept` without feedforward, `trials` balls into `out`.
fn intercept_zero<'a>(trials: &'a str, out: &'a str) -> Vec<&'a str> {
    vec![
        "intercept",
        "--feedforward",
        "zero",
        "--trials",
        trials,
        "--out",
        out,
    ]
}

fn intercept_shm(sb: &Sandbox, shm: &str, extra: &[&str]) -> Output {
    let mut args = intercept_zero("1", "run");
    args.extend_from_slice(&["--shm", shm]);
    args.extend_from_slice(extra);
    lbic_in(sb.path(), &args)
}

#[test]
fn shm_name_escaping_dev_shm_is_refused_and_the_victim_untouched() {
    let sb = Sandbox::new("shm-escape");
    let victim = sb.file("victim.txt", VICTIM);
    // The issue's probe: a relative name climbing out of /dev/shm onto a file.
    let name = format!("../..{}", victim.display());
    let o = intercept_shm(&sb, &name, &[]);
    assert_one_line_error(&o, &["/dev/shm"]);
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), VICTIM);
    // A name that does not exist yet outside /dev/shm is not created either.
    let new = sb.path().join("new.txt");
    let o = intercept_shm(&sb, &format!("../..{}", new.display()), &[]);
    assert_one_line_error(&o, &["/dev/shm"]);
    assert!(!new.exists());
    let entries = sb.entries();
    assert!(
        entries.iter().all(|e| e == "victim.txt" || e == "run"),
        "{entries:?}"
    );
}

#[test]
fn shm_absolute_path_is_refused_and_the_victim_untouched() {
    let sb = Sandbox::new("shm-absolute");
    let victim = sb.file("victim.txt", VICTIM);
    let o = intercept_shm(&sb, victim.to_str().unwrap(), &[]);
    assert_one_line_error(&o, &["/dev/shm"]);
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), VICTIM);
}

#[test]
fn shm_foreign_file_in_dev_shm_is_not_replaced() {
    let sb = Sandbox::new("shm-foreign");
    let tag = shm_tag("foreign");
    let foreign = Path::new("/dev/shm").join(&tag);
    std::fs::write(&foreign, VICTIM).unwrap();
    let o = intercept_shm(&sb, &tag, &[]);
    let kept = std::fs::read_to_string(&foreign);
    let _ = std::fs::remove_file(&foreign);
    assert_one_line_error(&o, &[tag.as_str(), "not an lbic shared region"]);
    assert_eq!(kept.unwrap(), VICTIM);
    assert!(shm_files(&tag).is_empty(), "{:?}", shm_files(&tag));
}

#[test]
fn shm_region_is_removed_when_the_run_ends() {
    let sb = Sandbox::new("shm-removed");
    let tag = shm_tag("removed");
    let o = intercept_shm(&sb, &tag, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let left = shm_files(&tag);
    for f in &left {
        let _ = std::fs::remove_file(Path::new("/dev/shm").join(f));
    }
    assert!(left.is_empty(), "left in /dev/shm: {left:?}");
}

#[test]
fn shm_region_is_kept_when_asked() {
    let sb = Sandbox::new("shm-keep");
    let tag = shm_tag("keep");
    let o = intercept_shm(&sb, &tag, &["--shm-keep"]);
    let left = shm_files(&tag);
    let opened = lbic_runtime::ShmRegion::open(
        Path::new("/dev/shm").join(&tag),
        &lbic_runtime::ShmLayout::loop_layout(),
    )
    .map(|r| r.bus().unwrap().loop_slots().unwrap().command.sequence());
    let _ = std::fs::remove_file(Path::new("/dev/shm").join(&tag));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(left, vec![tag]);
    assert!(opened.unwrap() > 100, "the round's commands are readable");
}

#[test]
fn shm_bad_name_fails_before_the_run_folder_is_claimed() {
    let sb = Sandbox::new("shm-early");
    let o = intercept_shm(&sb, "../escape", &[]);
    assert_one_line_error(&o, &["'../escape'"]);
    assert!(sb.entries().is_empty(), "{:?}", sb.entries());
}

/// `lbic plan` to the probes' target at `t_hit`, with `extra` arguments.
fn plan_in(sb: &Sandbox, t_hit: &str, extra: &[&str]) -> Output {
    let mut args = vec!["plan", "--target", "0.65,0.1,1.07", "--t-hit", t_hit];
    args.extend_from_slice(extra);
    lbic_in(sb.path(), &args)
}

#[test]
fn plan_hit_time_beyond_the_flight_bound_is_refused() {
    let sb = Sandbox::new("plan-t-hit");
    for t in ["1e9", "1e5"] {
        let o = plan_in(&sb, t, &["--out", "ref.csv"]);
        assert_one_line_error(&o, &["t_hit_s", "at most 10 s"]);
        assert!(sb.entries().is_empty(), "{:?}", sb.entries());
    }
    // The probe can fail: a sane hit time plans.
    let o = plan_in(&sb, "0.9", &["--out", "ref.csv"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(sb.entries(), vec!["ref.csv"]);
}

#[test]
fn plan_config_with_unbounded_period_or_return_is_refused() {
    let sb = Sandbox::new("plan-config");
    for (text, field) in [("dt_s = 1e-9\n", "dt_s"), ("t_back_s = 1e7\n", "t_back_s")] {
        sb.file("plan.toml", text);
        let o = plan_in(&sb, "0.9", &["--config", "plan.toml", "--out", "ref.csv"]);
        assert_one_line_error(&o, &[field]);
        assert_eq!(sb.entries(), vec!["plan.toml"]);
    }
}

#[test]
fn ilc_config_with_unbounded_plan_numbers_is_refused() {
    let sb = Sandbox::new("ilc-config");
    for (text, field) in [
        ("[plan]\ndt_s = 1e-9\n", "dt_s"),
        ("[plan]\nt_back_s = 1e7\n", "t_back_s"),
        ("[ilc]\niterations = 1000000000\n", "iterations"),
    ] {
        sb.file("ilc.toml", text);
        let o = lbic_in(
            sb.path(),
            &[
                "ilc",
                "--nominal",
                "setA",
                "--plant",
                "setA",
                "--references",
                "2",
                "--config",
                "ilc.toml",
                "--out",
                "run",
            ],
        );
        assert_one_line_error(&o, &[field]);
        let entries = sb.entries();
        assert!(
            entries.iter().all(|e| e == "ilc.toml" || e == "run"),
            "{entries:?}"
        );
        let _ = std::fs::remove_dir_all(sb.path().join("run"));
    }
}

#[test]
fn ilc_unbounded_iterations_flag_is_refused() {
    let sb = Sandbox::new("ilc-iterations");
    let o = lbic_in(
        sb.path(),
        &[
            "ilc",
            "--nominal",
            "setA",
            "--plant",
            "setA",
            "--references",
            "2",
            "--iterations",
            "1000000000",
            "--out",
            "run",
        ],
    );
    assert_one_line_error(&o, &["iterations", "1..=1000"]);
    let entries = sb.entries();
    assert!(entries.iter().all(|e| e == "run"), "{entries:?}");
}

#[test]
fn ilc_unbounded_references_flag_is_refused() {
    let sb = Sandbox::new("ilc-references");
    let o = lbic_in(
        sb.path(),
        &[
            "ilc",
            "--nominal",
            "setA",
            "--plant",
            "setA",
            "--references",
            "1000000000",
            "--out",
            "run",
        ],
    );
    assert_one_line_error(&o, &["references"]);
}

/// `lbic sysid` with the configuration `toml`: refused with one error line holding every
/// `needles` entry, nothing but the configuration left in the sandbox.
fn sysid_config_refused(name: &str, toml: &str, needles: &[&str]) {
    let sb = Sandbox::new(name);
    sb.file("sysid.toml", toml);
    let o = lbic_in(
        sb.path(),
        &[
            "sysid",
            "--plant",
            "setA",
            "--config",
            "sysid.toml",
            "--out",
            "run",
        ],
    );
    assert_one_line_error(&o, needles);
    assert_eq!(sb.entries(), vec!["sysid.toml"]);
}

#[test]
fn sysid_config_with_unbounded_period_is_refused() {
    sysid_config_refused(
        "sysid-config",
        "period_samples = 4000000000\n",
        &["period_samples", "4..=100000"],
    );
}

#[test]
fn intercept_config_with_unbounded_return_is_refused() {
    let sb = Sandbox::new("intercept-config");
    sb.file("loop.toml", "[planning.plan]\nt_back_s = 1e7\n");
    let o = lbic_in(
        sb.path(),
        &[
            "intercept",
            "--feedforward",
            "zero",
            "--trials",
            "1",
            "--config",
            "loop.toml",
            "--out",
            "run",
        ],
    );
    assert_one_line_error(&o, &["t_back_s"]);
}

/// A ballistic flight with one bounce (no drag), 180 Hz, in the aimy_2023 layout, time
/// stamps multiplied by `scale`.
fn flight_csv(scale: f64) -> String {
    let (g, zc, e) = (9.81, 0.76, 0.9);
    let (mut p, mut v) = ([0.0, 0.4, 1.1], [3.0, 0.0, 0.8]);
    let dt = 1.0 / 180.0;
    let mut s = String::from("t_s,x_m,y_m,z_m,vx_mps,vy_mps,vz_mps\n");
    for k in 0..160 {
        s.push_str(&format!(
            "{:e},{},{},{},{},{},{}\n",
            k as f64 * dt * scale,
            p[0],
            p[1],
            p[2],
            v[0],
            v[1],
            v[2]
        ));
        for i in 0..3 {
            p[i] += v[i] * dt;
        }
        p[2] -= 0.5 * g * dt * dt;
        v[2] -= g * dt;
        if p[2] < zc && v[2] < 0.0 {
            p[2] = 2.0 * zc - p[2];
            v[2] *= -e;
        }
    }
    s
}

#[test]
fn ball_predict_on_scaled_time_stamps_fails_at_once() {
    let sb = Sandbox::new("ball-scaled");
    // The probe can fail: the same flight in seconds predicts.
    sb.file("flight.csv", &flight_csv(1.0));
    let o = lbic_in(
        sb.path(),
        &[
            "ball",
            "predict",
            "--input",
            "flight.csv",
            "--until-s",
            "0.3",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for scale in [1e6, 1e300] {
        sb.file("scaled.csv", &flight_csv(scale));
        let o = lbic_in(
            sb.path(),
            &[
                "ball",
                "predict",
                "--input",
                "scaled.csv",
                "--until-s",
                "0.3",
            ],
        );
        assert_one_line_error(&o, &["scaled.csv", "maximum gap"]);
    }
    assert_eq!(sb.entries(), vec!["flight.csv", "scaled.csv"]);
}

// ---- Items 4-7 of issue 18: concurrent runs, corrupted input, bad nominal models, the
// smaller ones. ----

/// A small `lbic ilc` run on the linear plant (2 references x 2 trials) into `out`.
fn ilc_args<'a>(out: &'a str, nominal: &'a str, seed: &'a str) -> Vec<&'a str> {
    vec![
        "ilc",
        "--nominal",
        nominal,
        "--plant",
        "setA",
        "--references",
        "2",
        "--iterations",
        "2",
        "--jobs",
        "1",
        "--seed",
        seed,
        "--out",
        out,
    ]
}

fn read_json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// The files of a finished label folder agree: one configuration hash everywhere, the
/// manifest's nominal models those of model.json.
fn assert_consistent_labels(out: &Path) {
    let manifest = read_json(&out.join("manifest.json"));
    assert_eq!(manifest["status"], "complete");
    let hash = manifest["config_hash"].as_str().unwrap();
    assert_eq!(read_json(&out.join("config.json"))["config_hash"], hash);
    assert_eq!(read_json(&out.join("metrics.json"))["config_hash"], hash);
    assert_eq!(
        read_json(&out.join("model.json"))["dofs"],
        manifest["nominal_models"]
    );
    for r in manifest["references"].as_array().unwrap() {
        let s = read_json(&out.join(r["summary"].as_str().unwrap()));
        assert_eq!(s["config_hash"], hash);
    }
    assert!(!out.join(lbic_core::fsio::LOCK_FILE).exists());
}

fn spawn_in(cwd: &Path, args: &[&str]) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_lbic"))
        .args(args)
        .current_dir(cwd)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("running lbic")
}

#[test]
fn two_ilc_runs_started_together_on_one_folder_one_is_refused_the_folder_consistent() {
    let sb = Sandbox::new("ilc-race");
    for round in 0..2 {
        let out = format!("run{round}");
        let a = spawn_in(sb.path(), &ilc_args(&out, "setA", "1"));
        let b = spawn_in(sb.path(), &ilc_args(&out, "setB", "2"));
        let (oa, ob) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
        let (ok, refused) = match (oa.status.success(), ob.status.success()) {
            (true, false) => (oa, ob),
            (false, true) => (ob, oa),
            _ => panic!(
                "round {round}: exactly one run must finish: {:?} {:?}\n{}\n{}",
                oa.status,
                ob.status,
                String::from_utf8_lossy(&oa.stderr),
                String::from_utf8_lossy(&ob.stderr)
            ),
        };
        assert!(ok.status.success());
        // Refused at once by the lock, or (when the first had finished already) as a
        // folder of another configuration: either way naming the folder.
        let line = assert_one_line_error(&refused, &[out.as_str()]);
        assert!(
            line.contains("in use by another lbic run") || line.contains("another configuration"),
            "{line}"
        );
        assert_consistent_labels(&sb.path().join(&out));
    }
}

#[test]
fn every_stage_refuses_a_locked_folder_at_once_naming_it() {
    let sb = Sandbox::new("locked");
    let run = sb.path().join("run");
    let held = lbic_core::fsio::FolderLock::acquire(&run).unwrap();
    let commands: Vec<Vec<&str>> = vec![
        ilc_args("run", "setA", "0"),
        vec!["sysid", "--plant", "setA", "--quick", "--out", "run"],
        intercept_zero("1", "run"),
        vec!["train", "--data", "nodata", "--out", "run"],
        vec![
            "evaluate", "--data", "nodata", "--policy", "nopolicy", "--out", "run",
        ],
        vec!["reproduce", "--quick", "--out", "run"],
    ];
    for args in &commands {
        let o = lbic_in(sb.path(), args);
        assert_one_line_error(&o, &["run", "in use by another lbic run"]);
        let inside: Vec<_> = std::fs::read_dir(&run)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(inside, vec![lbic_core::fsio::LOCK_FILE], "{args:?}");
    }
    drop(held);
    assert_eq!(sb.entries(), Vec::<String>::new());
}

#[test]
fn a_stale_lock_of_a_dead_run_is_taken_over_with_a_note() {
    let sb = Sandbox::new("stale-lock");
    std::fs::create_dir_all(sb.path().join("run")).unwrap();
    std::fs::write(
        sb.path().join("run").join(lbic_core::fsio::LOCK_FILE),
        "4000000",
    )
    .unwrap();
    let o = lbic_in(sb.path(), &ilc_args("run", "setA", "0"));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(
        stderr.contains("stale lock") && stderr.contains("4000000"),
        "{stderr}"
    );
    assert_consistent_labels(&sb.path().join("run"));
}

#[test]
fn a_label_file_cut_short_or_a_torn_summary_is_never_trusted() {
    let sb = Sandbox::new("labels-cut");
    let o = lbic_in(sb.path(), &ilc_args("run", "setA", "0"));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let refs = sb.path().join("run").join("refs");
    for (name, keep) in [
        ("ref_000.csv", 0.5),
        ("ref_000_history.csv", 0.6),
        ("ref_001.json", 0.5),
    ] {
        let p = refs.join(name);
        let good = std::fs::read_to_string(&p).unwrap();
        let mut cut = &good[..(good.len() as f64 * keep) as usize];
        if name.ends_with(".csv") {
            // a whole row lost: the file still parses
            cut = &cut[..cut.rfind('\n').unwrap() + 1];
        }
        std::fs::write(&p, cut).unwrap();
        // The resume and the training both refuse it, naming the file.
        let o = lbic_in(sb.path(), &ilc_args("run", "setA", "0"));
        assert_one_line_error(&o, &[name]);
        if name != "ref_000_history.csv" {
            let o = lbic_in(
                sb.path(),
                &["train", "--data", "run", "--out", "policy", "--epochs", "1"],
            );
            assert_one_line_error(&o, &[name]);
            assert!(
                !sb.path().join("policy").exists(),
                "an empty folder was left"
            );
        }
        std::fs::write(&p, good).unwrap();
    }
}

fn model_json(dofs: &[lbic_control::TransferFunction]) -> String {
    lbic_control::ModelSet {
        dofs: dofs.to_vec(),
    }
    .to_json()
    .unwrap()
}

#[test]
fn bad_nominal_models_are_refused_before_the_folder_is_claimed() {
    let sb = Sandbox::new("bad-nominal");
    let a = lbic_control::presets::set_a();
    let unstable = lbic_control::TransferFunction::new(vec![1e-5], vec![1.0, -2.5], 0).unwrap();
    let late = lbic_control::TransferFunction::new(a[0].num().to_vec(), a[0].den().to_vec(), 1000)
        .unwrap();
    sb.file("two.json", &model_json(&a[..2]));
    sb.file(
        "unstable.json",
        &model_json(&[a[0].clone(), a[1].clone(), unstable]),
    );
    sb.file(
        "late.json",
        &model_json(&[late, a[1].clone(), a[2].clone()]),
    );
    sb.file("good.json", &model_json(&a));
    for (file, needles) in [
        ("two.json", vec!["two.json", "2 DoFs"]),
        ("unstable.json", vec!["unstable.json", "DoF2", "2.5000"]),
        ("late.json", vec!["late.json", "DoF0", "horizon"]),
    ] {
        let o = lbic_in(sb.path(), &ilc_args("run", file, "0"));
        assert_one_line_error(&o, &needles);
        assert!(!sb.path().join("run").exists(), "{file}: folder claimed");
    }
    // The rerun with a good model is not refused as "another configuration".
    let o = lbic_in(sb.path(), &ilc_args("run", "good.json", "0"));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_consistent_labels(&sb.path().join("run"));
}

#[test]
fn fit_impact_without_any_fit_fails_and_predict_names_a_failed_fit() {
    let sb = Sandbox::new("fit-nothing");
    // A flight without a bounce: nothing to fit.
    let mut text = String::from("t_s,x_m,y_m,z_m,vx_mps,vy_mps,vz_mps\n");
    for k in 0..60 {
        let t = k as f64 / 180.0;
        text.push_str(&format!(
            "{t},{},{},{},0,0,0\n",
            0.5 * t,
            2.0 - 4.0 * t,
            1.2 + t - 4.9 * t * t
        ));
    }
    sb.file("flight.csv", &text);
    let o = lbic_in(
        sb.path(),
        &[
            "ball",
            "fit-impact",
            "--data",
            "flight.csv",
            "--out",
            "gamma.json",
        ],
    );
    assert_one_line_error(&o, &["no impact model could be fitted", "flight.csv"]);
    assert!(!sb.path().join("gamma.json").exists());
    // A fit file that only records a failure: predict names the file and the failure.
    sb.file(
        "gamma.json",
        r#"{"aimy_2023/flight": {"error": "only 0 usable bounces (1 trajectories skipped); need at least 3"}}"#,
    );
    let o = lbic_in(
        sb.path(),
        &[
            "ball",
            "predict",
            "--input",
            "flight.csv",
            "--gamma",
            "gamma.json",
        ],
    );
    assert_one_line_error(&o, &["gamma.json", "could not fit"]);
}

#[test]
fn predict_reports_the_rows_its_loader_dropped() {
    let sb = Sandbox::new("predict-dropped");
    let mut text = flight_csv(1.0);
    // Two positions and one time made non-finite.
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let fields = |l: &str, i: usize, v: &str| {
        let mut f: Vec<String> = l.split(',').map(str::to_string).collect();
        f[i] = v.to_string();
        f.join(",")
    };
    lines[5] = fields(&lines[5], 1, "NaN");
    lines[9] = fields(&lines[9], 3, "inf");
    lines[12] = fields(&lines[12], 0, "nan");
    text = lines.join("\n") + "\n";
    sb.file("flight.csv", &text);
    let o = lbic_in(sb.path(), &["ball", "predict", "--input", "flight.csv"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(stderr.contains("3 rows dropped"), "{stderr}");
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["dropped_by_loader"]["non_finite_position"], 2);
    assert_eq!(v["dropped_by_loader"]["non_finite_time"], 1);
}

#[test]
fn sysid_nan_peak_is_a_validation_error_naming_the_field() {
    sysid_config_refused(
        "sysid-nan",
        "peak_u = [2500.0, nan, 2500.0, 2500.0]\n",
        &["peak_u[1]"],
    );
}

#[test]
fn io_errors_name_the_path_and_leave_no_temporary_file() {
    let sb = Sandbox::new("io-paths");
    sb.file("afile", "x");
    // A file where the output folder should be.
    let o = lbic_in(sb.path(), &ilc_args("afile/run", "setA", "0"));
    assert_one_line_error(&o, &["afile"]);
    let plan = |out: &str| plan_in(&sb, "0.9", &["--out", out]);
    let o = plan("afile/ref.csv");
    assert_one_line_error(&o, &["afile"]);
    // A non-empty folder in the output file's place: the rename fails after the
    // temporary file was written; it is removed.
    std::fs::create_dir_all(sb.path().join("taken.csv").join("x")).unwrap();
    let o = plan("taken.csv");
    assert_one_line_error(&o, &["taken.csv"]);
    assert_eq!(sb.entries(), vec!["afile", "taken.csv"]);
}

#[test]
fn negative_numbers_get_the_range_error_not_a_parse_error() {
    let sb = Sandbox::new("negative");
    let o = plan_in(&sb, "-1", &[]);
    let line = assert_one_line_error(&o, &["-1"]);
    assert!(!line.contains("unexpected argument"), "{line}");
    let o = lbic_in(sb.path(), &intercept_zero("-1", "run"));
    let line = assert_one_line_error(&o, &["--trials", "-1"]);
    assert!(!line.contains("unexpected argument"), "{line}");
    assert!(sb.entries().is_empty(), "{:?}", sb.entries());
}

#[test]
fn intercept_rerun_with_fewer_trials_keeps_its_files_consistent() {
    let sb = Sandbox::new("intercept-fewer");
    let run = |n: &str| lbic_in(sb.path(), &intercept_zero(n, "run"));
    let o = run("2");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = run("1");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let dir = sb.path().join("run");
    let csv_rows = std::fs::read_to_string(dir.join("trials.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    let json_rows = read_json(&dir.join("trials.json"))
        .as_array()
        .unwrap()
        .len();
    let metrics = read_json(&dir.join("metrics.json"));
    assert_eq!((csv_rows, json_rows), (1, 1));
    assert_eq!(metrics["trials"], 1);
}

#[test]
fn a_stage_that_fails_before_writing_leaves_no_folder() {
    let sb = Sandbox::new("no-empty-folder");
    let o = lbic_in(
        sb.path(),
        &["train", "--data", "missing", "--out", "deep/policy"],
    );
    assert_one_line_error(&o, &["missing"]);
    let o = lbic_in(
        sb.path(),
        &[
            "evaluate", "--data", "missing", "--policy", "nopolicy", "--out", "eval",
        ],
    );
    assert_one_line_error(&o, &["missing"]);
    assert!(sb.entries().is_empty(), "{:?}", sb.entries());
}
