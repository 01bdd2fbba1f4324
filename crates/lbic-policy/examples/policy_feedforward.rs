//! Prints the feedforward of a saved policy for a reference CSV (columns `ydes_q0_rad`,
//! `ydes_q1_rad`, `ydes_q2_rad`, relative to rest; e.g. a data set's `refs/ref_NNN.csv`),
//! one line `k,u0,u1,u2` per sample: a cross-check for other implementations (PyTorch).
//!
//! `cargo run -p lbic-policy --example policy_feedforward -- POLICY_DIR REF.csv`

use lbic_policy::Policy;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 3 {
        return Err("usage: policy_feedforward POLICY_DIR REF.csv".into());
    }
    let policy = Policy::load(std::path::Path::new(&args[1]))?;
    let text = std::fs::read_to_string(&args[2])?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |n: &str| {
        header
            .iter()
            .position(|h| *h == n)
            .ok_or(format!("no column {n}"))
    };
    let c = [
        col("ydes_q0_rad")?,
        col("ydes_q1_rad")?,
        col("ydes_q2_rad")?,
    ];
    let mut y = Vec::new();
    for l in lines.filter(|l| !l.is_empty()) {
        let f: Vec<&str> = l.split(',').collect();
        y.push([f[c[0]].parse()?, f[c[1]].parse()?, f[c[2]].parse()?]);
    }
    for (k, u) in policy.feedforward(&y)?.iter().enumerate() {
        println!("{k},{},{},{}", u[0], u[1], u[2]);
    }
    Ok(())
}
