//! The world-frame convention checked against the real robot: in the robot_ball_2022
//! logs the robot and the ball are recorded in one frame. At each hit (the ball's
//! closest approach before it flies back), the ball position minus the FK of the
//! logged joint angles is the shoulder position plus the ball-to-end-effector offset
//! (a few cm). Under the crate's convention (shoulder axes parallel to the world's,
//! q0 = 0 along +x) those implied shoulder positions agree to a few centimetres;
//! under the rotated alternative (q0 = 0 along +y) they scatter several times more.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use lbic_arm::ArmGeometry;

fn data_dir() -> PathBuf {
    lbic_core::data::shared_data_dir()
        .unwrap_or_default()
        .join("robot_ball_2022")
}

/// Per run: (ball position, joint angles q0..q2) at the ball's smallest y, if the ball
/// then flies back by more than 0.3 m.
fn hits() -> Vec<([f64; 3], [f64; 3])> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir(data_dir()) else {
        return out;
    };
    let mut files: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    files.sort();
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap();
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
        let (id, bx, by, bz) = (
            col("ball_id"),
            col("ball_x_m"),
            col("ball_y_m"),
            col("ball_z_m"),
        );
        let qs = [col("q0_rad"), col("q1_rad"), col("q2_rad")];
        let rows: Vec<Vec<f64>> = lines
            .map(|l| l.split(',').map(|v| v.parse::<f64>().unwrap()).collect())
            .filter(|r: &Vec<f64>| r[id] >= 0.0)
            .collect();
        let Some(imin) = (0..rows.len()).min_by(|&a, &b| rows[a][by].total_cmp(&rows[b][by]))
        else {
            continue;
        };
        let back = rows[imin..].iter().map(|r| r[by]).fold(f64::MIN, f64::max);
        if back < rows[imin][by] + 0.3 {
            continue;
        }
        let r = &rows[imin];
        out.push(([r[bx], r[by], r[bz]], qs.map(|c| r[c])));
    }
    out
}

/// Mean and per-axis standard deviation of the implied shoulder positions.
fn implied_shoulder(
    hits: &[([f64; 3], [f64; 3])],
    fk: impl Fn(&[f64; 3]) -> [f64; 3],
) -> ([f64; 3], [f64; 3]) {
    let s: Vec<[f64; 3]> = hits
        .iter()
        .map(|(b, q)| {
            let p = fk(q);
            [b[0] - p[0], b[1] - p[1], b[2] - p[2]]
        })
        .collect();
    let n = s.len() as f64;
    let mean = [0, 1, 2].map(|k| s.iter().map(|v| v[k]).sum::<f64>() / n);
    let sd =
        [0, 1, 2].map(|k| (s.iter().map(|v| (v[k] - mean[k]).powi(2)).sum::<f64>() / n).sqrt());
    (mean, sd)
}

#[test]
fn logged_hits_put_the_shoulder_at_one_place_under_our_convention() {
    let hits = hits();
    if hits.is_empty() {
        println!("skipped: real data not found");
        return;
    }
    assert!(hits.len() >= 40, "only {} hits found", hits.len());
    let g = ArmGeometry {
        shoulder_in_world_m: [0.0, 0.0, 0.0],
        ..ArmGeometry::default()
    };
    let (mean, sd) = implied_shoulder(&hits, |q| g.fk_world(q));
    println!("our convention: shoulder {mean:?}, sd {sd:?}");
    // The shoulder sits at the origin of the horizontal plane of this frame, as in the
    // lab's simulation, and every hit agrees to a few cm.
    assert!(
        mean[0].abs() < 0.08 && mean[1].abs() < 0.08,
        "mean {mean:?}"
    );
    assert!(sd.iter().all(|s| *s < 0.045), "sd {sd:?}");
    // The rotated alternative: q0 = 0 along +y, positive q0 towards -x.
    let (_, sd_rot) = implied_shoulder(&hits, |q| {
        let p = g.fk_world(q);
        [-p[1], p[0], p[2]]
    });
    println!("rotated convention: sd {sd_rot:?}");
    assert!(
        sd_rot[0] > 2.0 * sd[0] && sd_rot[1] > 2.0 * sd[1],
        "sd {sd_rot:?}"
    );
}
