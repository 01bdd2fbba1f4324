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

fn intercept_shm(sb: &Sandbox, shm: &str, extra: &[&str]) -> Output {
    let mut args = vec![
        "intercept",
        "--feedforward",
        "zero",
        "--trials",
        "1",
        "--out",
        "run",
        "--shm",
        shm,
    ];
    args.extend_from_slice(extra);
    lbic_in(sb.path(), &args)
}

#[test]
fn shm_name_escaping_dev_shm_is_refused_and_the_victim_untouched() {
    let sb = Sandbox::new("shm-escape");
    let victim = sb.file("victim.txt", VICTIM);
    // The probe: a relative name climbing out of /dev/shm onto a file.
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

#[test]
fn plan_hit_time_beyond_the_flight_bound_is_refused() {
    let sb = Sandbox::new("plan-t-hit");
    for t in ["1e9", "1e5"] {
        let o = lbic_in(
            sb.path(),
            &[
                "plan",
                "--target",
                "0.65,0.1,1.07",
                "--t-hit",
                t,
                "--out",
                "ref.csv",
            ],
        );
        assert_one_line_error(&o, &["t_hit_s", "at most 10 s"]);
        assert!(sb.entries().is_empty(), "{:?}", sb.entries());
    }
    // The probe can fail: a sane hit time plans.
    let o = lbic_in(
        sb.path(),
        &[
            "plan",
            "--target",
            "0.65,0.1,1.07",
            "--t-hit",
            "0.9",
            "--out",
            "ref.csv",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(sb.entries(), vec!["ref.csv"]);
}

#[test]
fn plan_config_with_unbounded_period_or_return_is_refused() {
    let sb = Sandbox::new("plan-config");
    for (text, field) in [("dt_s = 1e-9\n", "dt_s"), ("t_back_s = 1e7\n", "t_back_s")] {
        sb.file("plan.toml", text);
        let o = lbic_in(
            sb.path(),
            &[
                "plan",
                "--target",
                "0.65,0.1,1.07",
                "--t-hit",
                "0.9",
                "--config",
                "plan.toml",
                "--out",
                "ref.csv",
            ],
        );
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

#[test]
fn sysid_config_with_unbounded_period_is_refused() {
    let sb = Sandbox::new("sysid-config");
    sb.file("sysid.toml", "period_samples = 4000000000\n");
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
    assert_one_line_error(&o, &["period_samples", "4..=100000"]);
    let entries = sb.entries();
    assert!(
        entries.iter().all(|e| e == "sysid.toml" || e == "run"),
        "{entries:?}"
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
