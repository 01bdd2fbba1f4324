//! `lbic` against its own emulated robot on loopback: a stage run with `--robot`, and
//! SIGINT mid-run (the stop flag, the ramp down to the minimum pressures, exit 130 and
//! the stop reason in DIR/robot.json). No timing bounds: the waits are for events.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn lbic() -> Command {
    Command::new(env!("CARGO_BIN_EXE_lbic"))
}

/// A robot configuration with short ramps (the tests' time), written to `dir`.
fn fast_config(dir: &std::path::Path) -> std::path::PathBuf {
    let mut c = lbic_hw::RobotConfig::pamy2();
    c.timing.startup_ramp_s = 0.2;
    c.timing.reset_ramp_s = 0.2;
    c.timing.settle_s = 0.2;
    c.timing.stop_ramp_s = 0.3;
    c.timing.hold_min_s = 0.05;
    // A loaded machine can hold a thread back for tens of ms.
    c.timing.reply_deadline_ms = 300.0;
    c.posture.timeout_s = 2.0;
    let p = dir.join("robot.json");
    std::fs::write(&p, serde_json::to_string_pretty(&c).unwrap()).unwrap();
    p
}

/// Starts `lbic emulate pamy2` on a free port; returns the child and its address.
fn emulator(dir: &std::path::Path) -> (Child, String) {
    let mut child = lbic()
        .args(["emulate", "pamy2", "--bind", "127.0.0.1:0", "--log"])
        .arg(dir.join("emulator.json"))
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    let addr = loop {
        let line = lines.next().expect("emulator output").unwrap();
        if let Some(a) = line.strip_prefix("emulated Pamy2 robot on ") {
            break a.trim().to_string();
        }
    };
    // Keep draining its stderr so that it never blocks.
    std::thread::spawn(move || for _ in lines {});
    (child, addr)
}

fn signal(child: &Child, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill {sig}");
}

#[test]
fn sigint_mid_run_ramps_down_and_exits_130_with_the_reason_written() {
    let dir = tempfile_dir("sigint");
    let cfg = fast_config(&dir);
    let (mut emu, addr) = emulator(&dir);
    let out = dir.join("sysid");
    let mut run = lbic()
        .args(["sysid", "--quick", "--robot", &addr, "--robot-config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&out)
        .stderr(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the identification is under way: the driver's first reset is done
    // when the config has been written and a moment has passed.
    let t0 = Instant::now();
    while !out.join("config.json").exists() && t0.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(1500));
    assert!(
        run.try_wait().unwrap().is_none(),
        "still running when interrupted"
    );
    signal(&run, "-INT");
    let res = run.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&res.stderr);
    assert_eq!(
        res.status.code(),
        Some(130),
        "exit status; stderr:\n{stderr}"
    );
    assert!(stderr.contains("stopped on request"), "{stderr}");
    let log: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("robot.json")).unwrap()).unwrap();
    assert_eq!(log["outcome"], "stopped on request");
    let runs = log["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 1);
    assert_eq!(runs[0]["reached_minimum"], true, "{log}");
    let reason = log["stop_reasons"][0].as_str().unwrap();
    assert!(reason.contains("stop"), "{reason}");
    signal(&emu, "-TERM");
    emu.wait().unwrap();
    // The emulator served the run and wrote its report on SIGTERM.
    let e: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("emulator.json")).unwrap()).unwrap();
    assert!(e["robot"]["commands"].as_u64().unwrap() > 100, "{e}");
}

fn tempfile_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("lbic-robot-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The lab's Pamy2 pam.json (intelligent-soft-robots/pam_interface, `pamy2/config/pam.json`,
/// with DoF3's antagonist maximum as 21900 instead of the file's 219000).
const LAB_PAM_JSON: &str = r#"{"control_period": -1,
    "max_pressures_ago": [25000, 21500, 21000, 19000],
    "max_pressures_antago": [25000, 25000, 21000, 21900],
    "min_pressures_ago": [15000, 15000, 13000, 13000],
    "min_pressures_antago": [16000, 16000, 13000, 13000],
    "nb_dofs": 4, "sensor_period": -1, "server_frequency": -1}"#;

#[test]
fn the_lab_pam_json_gives_the_run_anchors_centred_in_its_limits() {
    let dir = tempfile_dir("pamjson");
    let pam = dir.join("pam.json");
    std::fs::write(&pam, LAB_PAM_JSON).unwrap();
    // No robot at this address: the connection fails after its timeout, and the run's
    // robot.json records the configuration it would have used.
    let sock = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = format!("udp://{}", sock.local_addr().unwrap());
    drop(sock);
    let out = dir.join("sysid");
    let res = lbic()
        .args(["sysid", "--quick", "--robot", &addr, "--robot-config"])
        .arg(&pam)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&res.stderr);
    assert!(!res.status.success(), "{stderr}");
    let log: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("robot.json")).unwrap()).unwrap();
    let p = &log["config"]["pressures"];
    let nums = |k: &str| -> Vec<f64> {
        p[k].as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect()
    };
    assert_eq!(
        nums("anchor_ago"),
        [20000.0, 18250.0, 17000.0, 16000.0],
        "{log}"
    );
    assert_eq!(
        nums("anchor_ant"),
        [20500.0, 20500.0, 17000.0, 17450.0],
        "{log}"
    );
    assert_eq!(nums("ago_max"), [25000.0, 21500.0, 21000.0, 19000.0]);
}
