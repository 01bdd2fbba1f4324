//! Runs the planner on the authors' 72 recorded interception samples
//! (`../shared/data/pamy1_interceptions.csv`); skipped when the data are absent.

#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns

use lbic_arm::cylinder::cylinder_from_world;
use lbic_plan::{
    Interception, InterceptionSet, PlanConfig, Planner, RecordedInterception, ReferenceSampler,
    SamplerConfig, Split, load_pamy1_interceptions,
};
use rand::SeedableRng;
use rand::rngs::StdRng;

fn data() -> Option<Vec<RecordedInterception>> {
    let Some(p) = lbic_core::data::shared_data_file("pamy1_interceptions.csv") else {
        println!("skipped: real data not found");
        return None;
    };
    Some(load_pamy1_interceptions(&p).unwrap())
}

#[test]
fn frame_interpretation_reproduces_the_facts_ranges() {
    let Some(rows) = data() else { return };
    assert_eq!(rows.len(), 72);
    let count = |s: Split| rows.iter().filter(|r| r.split == s).count();
    assert_eq!(
        (
            count(Split::Train),
            count(Split::Validation),
            count(Split::Unused)
        ),
        (30, 13, 29)
    );
    let g = PlanConfig::default().geometry;
    // The mean of all 72 shifted points lies straight ahead (q0 = 0) of the shoulder.
    let mut mean = [0.0; 3];
    for r in &rows {
        let w = r.interception(&g).point_world_m;
        for i in 0..3 {
            mean[i] += w[i] / 72.0;
        }
    }
    let c = cylinder_from_world(&g, &mean);
    assert!(c[0].abs() < 1e-4, "mean theta {}", c[0]);
    assert!(
        (c[1] - 0.7023).abs() < 1e-3 && (c[2] + 0.1418).abs() < 1e-3,
        "{c:?}"
    );
    // IK of the 43 train/validation points spans FACTS' ranges.
    let deg = 180.0 / std::f64::consts::PI;
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for r in rows.iter().filter(|r| r.split != Split::Unused) {
        let q = g.ik_world(&r.interception(&g).point_world_m).unwrap();
        for d in 0..3 {
            lo[d] = lo[d].min(q[d] * deg);
            hi[d] = hi[d].max(q[d] * deg);
        }
    }
    let facts = [(-33.0, 30.0), (58.0, 99.0), (4.5, 92.0)];
    for d in 0..3 {
        assert!((lo[d] - facts[d].0).abs() < 0.6, "DoF{d} min {}", lo[d]);
        assert!((hi[d] - facts[d].1).abs() < 0.6, "DoF{d} max {}", hi[d]);
    }
}

#[test]
fn planner_on_the_recorded_interceptions() {
    let Some(rows) = data() else { return };
    for (cfg, min_used) in [
        (PlanConfig::default(), 42),
        (
            PlanConfig {
                v_hit_mps: 4.0,
                ..PlanConfig::default()
            },
            43,
        ),
    ] {
        let planner = Planner::new(cfg).unwrap();
        let g = cfg.geometry;
        let cands: Vec<Interception> = rows.iter().map(|r| r.interception(&g)).collect();
        let set = InterceptionSet::from_interceptions(&planner, &cands);
        let used = set
            .source_index
            .iter()
            .filter(|&&i| rows[i].split != Split::Unused)
            .count();
        assert!(used >= min_used, "v_hit {}: {used} of 43", cfg.v_hit_mps);
        assert_eq!(set.unreachable, 26, "{set:?}");
        assert_eq!(set.reachable.len() + set.unreachable + set.plan_failed, 72);
        // Reference lengths: q = 256..267 samples for T1 = 0.85..0.96 s.
        for c in set
            .reachable
            .iter()
            .filter(|c| (0.85..=0.96).contains(&c.t_hit_s))
        {
            let p = planner.plan(&c.target()).unwrap();
            let n = p.reference.len();
            assert!((256..=267).contains(&n), "{n} samples for T1 {}", c.t_hit_s);
        }
        let sampler =
            ReferenceSampler::new(planner, set.reachable.clone(), SamplerConfig::default())
                .unwrap();
        let a = sampler.sample(&mut StdRng::seed_from_u64(43), 5).unwrap();
        let b = sampler.sample(&mut StdRng::seed_from_u64(43), 5).unwrap();
        assert_eq!(a, b);
    }
}
