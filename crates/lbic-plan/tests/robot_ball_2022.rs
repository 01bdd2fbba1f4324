//! The bounce/apex detector on real ball flights (`../shared/data/robot_ball_2022`,
//! table surface near z = 0.78 m in that frame); skipped when the data are absent.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

use std::path::PathBuf;

use lbic_plan::{BallSample, BounceDetection, interception_from_ball};

/// Ball samples of one run (deduplicated by vision frame id), split into flights at
/// jumps > 0.3 m or gaps > 0.1 s.
fn flights(path: &PathBuf) -> Vec<Vec<BallSample>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let (ci, ct, cx, cy, cz) = (
        col("ball_id"),
        col("ball_t_ns"),
        col("ball_x_m"),
        col("ball_y_m"),
        col("ball_z_m"),
    );
    let mut last_id = i64::MIN;
    let mut out: Vec<Vec<BallSample>> = Vec::new();
    let mut cur: Vec<BallSample> = Vec::new();
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        let id: i64 = f[ci].parse().unwrap();
        if id < 0 || id == last_id {
            continue;
        }
        last_id = id;
        let t = f[ct].parse::<i64>().unwrap() as f64 * 1e-9;
        let p: [f64; 3] = [
            f[cx].parse().unwrap(),
            f[cy].parse().unwrap(),
            f[cz].parse().unwrap(),
        ];
        if let Some(&(tl, pl)) = cur.last() {
            let jump = (p[0] - pl[0]).hypot(p[1] - pl[1]).hypot(p[2] - pl[2]);
            if t - tl > 0.1 || jump > 0.3 || t <= tl {
                out.push(std::mem::take(&mut cur));
            }
        }
        cur.push((t, p));
    }
    out.push(cur);
    out.retain(|f| f.len() > 20);
    out
}

#[test]
fn apex_after_bounce_on_recorded_flights() {
    let dir = lbic_core::data::shared_data_dir()
        .unwrap_or_default()
        .join("robot_ball_2022");
    if !dir.exists() {
        println!("skipped: real data not found");
        return;
    }
    let det = BounceDetection {
        bounce_z_m: 0.80,
        ..BounceDetection::default()
    };
    let (mut tried, mut found) = (0, 0);
    for k in 1..=50 {
        let p = dir.join(format!("o80_robot_ball_{k:03}.csv"));
        if !p.exists() {
            continue;
        }
        // The first flight of each run comes from the launcher (far end, y ~ 3).
        let Some(first) = flights(&p).into_iter().next() else {
            continue;
        };
        if first[0].1[1] < 2.5 {
            continue;
        }
        tried += 1;
        let res = interception_from_ball(&first, &det);
        if let Err(e) = &res {
            println!("run {k}: {e}");
        }
        if let Ok(c) = res {
            found += 1;
            // The apex is the highest sample between the bounce and the time found
            // (within 1 cm), after the bounce and before the robot's return.
            let t_abs = first[0].0 + c.t_hit_s;
            let near_max = first
                .iter()
                .filter(|s| (s.0 - t_abs).abs() < 0.05)
                .map(|s| s.1[2])
                .fold(f64::NEG_INFINITY, f64::max);
            assert!(
                (c.point_world_m[2] - near_max).abs() < 0.01,
                "run {k}: {c:?}"
            );
            assert!(c.t_hit_s > 0.3 && c.t_hit_s < 1.5, "run {k}: {c:?}");
            assert!(c.point_world_m[2] > 0.9, "run {k}: {c:?}");
        }
    }
    assert!(tried >= 20, "only {tried} launcher flights");
    assert!(
        found * 10 >= tried * 8,
        "apex found in {found} of {tried} flights"
    );
    println!("apex found in {found} of {tried} launcher flights");
}
