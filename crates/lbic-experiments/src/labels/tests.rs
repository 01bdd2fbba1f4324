//! Label generation on a linear plant: resume after a killed run, config guard, metrics.

use super::*;
use crate::labels::references::sample_references;
use lbic_control::{TfPlant, TfPlantConfig, presets};
use std::collections::BTreeMap;
use std::sync::atomic::AtomicUsize;

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("lbic-labels-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn small_config() -> LabelConfig {
    let mut c = LabelConfig {
        references: 3,
        seed: 11,
        ..LabelConfig::default()
    };
    c.ilc.iterations = 3;
    c
}

fn plant(seed: u64) -> Result<Box<dyn Plant>> {
    let (lo, hi) = lbic_arm::PressureLimits::default().u_ranges();
    let cfg = TfPlantConfig {
        rest_q_rad: lbic_arm::REST_Q_RAD,
        u_min: lo,
        u_max: hi,
        seed,
        ..TfPlantConfig::default()
    };
    Ok(Box::new(TfPlant::set_a(cfg)?))
}

fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir.join(store::REFS_DIR))
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().to_string())
        .filter(|n| !n.starts_with('.'))
        .map(|n| {
            let b = std::fs::read(dir.join(store::REFS_DIR).join(&n)).unwrap();
            (n, b)
        })
        .collect()
}

#[test]
fn resume_after_a_killed_run_gives_the_same_data_set() {
    let cfg = small_config();
    let (refs, origin) = sample_references(
        &cfg.plan_config(),
        &cfg.sampler,
        3,
        cfg.n_train(),
        cfg.seed,
        None,
    )
    .unwrap();
    assert_eq!(origin.source, "built-in");
    assert_eq!(refs.len(), 3);
    let models = presets::set_a().to_vec();
    let plant_for = |i: usize| plant(plant_seed(cfg.seed, i));
    let quiet = |_: LabelEvent| {};
    // Uninterrupted, two workers.
    let a = tmp("full");
    let full = generate(
        &a,
        &cfg,
        "h1",
        &models,
        &refs,
        &plant_for,
        2,
        None,
        &quiet,
        &Default::default(),
    )
    .unwrap();
    assert_eq!(full.len(), 3);
    // Killed after one reference: simulate the leftovers of a crash in the middle of
    // the next one (a series file without its summary, a stray temporary file).
    let b = tmp("resumed");
    let part = generate(
        &b,
        &cfg,
        "h1",
        &models,
        &refs,
        &plant_for,
        1,
        Some(1),
        &quiet,
        &Default::default(),
    )
    .unwrap();
    assert_eq!(part.len(), 1);
    let [series1, _, _] = store::ref_paths(&b, 1);
    std::fs::write(&series1, b"torn").unwrap();
    std::fs::write(b.join(store::REFS_DIR).join(".ref_002.csv.tmp99"), b"x").unwrap();
    let skipped = AtomicUsize::new(0);
    let count = |e: LabelEvent| {
        if matches!(e, LabelEvent::Skipped { .. }) {
            skipped.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        }
    };
    let resumed = generate(
        &b,
        &cfg,
        "h1",
        &models,
        &refs,
        &plant_for,
        1,
        None,
        &count,
        &Default::default(),
    )
    .unwrap();
    assert_eq!(skipped.load(std::sync::atomic::Ordering::SeqCst), 1);
    assert_eq!(resumed, full);
    assert_eq!(files(&a), files(&b));
    // Another configuration must not mix into this folder.
    let e = generate(
        &b,
        &cfg,
        "h2",
        &models,
        &refs,
        &plant_for,
        1,
        None,
        &quiet,
        &Default::default(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("config hash"), "{e}");
    // The files read back and match the summaries.
    let cols = store::read_csv_columns(&store::ref_paths(&a, 0)[0]).unwrap();
    assert_eq!(cols.len(), store::SERIES_HEADER.split(',').count());
    assert_eq!(cols[0].1.len(), full[0].q);
    let m = aggregate(&full, cfg.ilc.iterations);
    assert_eq!(m.references, 3);
    assert_eq!(m.ilc_error_per_iteration_m.len(), 3);
    assert!(
        (m.ilc_error_first_m - full.iter().map(|s| s.ee_error_first_m).sum::<f64>() / 3.0).abs()
            < 1e-15
    );
    assert_eq!(m.plant_clipped_commands, 0);
    // A resume never trusts a file cut short or corrupted (issue 18): a series short of
    // the summary's q rows, a history short of its iterations_run rows, a torn summary.
    let [series0, hist0, json0] = store::ref_paths(&a, 0);
    for (path, name) in [
        (&series0, "ref_000.csv"),
        (&hist0, "ref_000_history.csv"),
        (&json0, "ref_000.json"),
    ] {
        let good = std::fs::read(path).unwrap();
        let text = String::from_utf8(good.clone()).unwrap();
        // Cut at a line end (a row lost) for the CSVs, mid-text for the JSON.
        let cut = if name.ends_with(".json") {
            text.len() / 2
        } else {
            text.trim_end().rfind('\n').unwrap() + 1
        };
        std::fs::write(path, &text[..cut]).unwrap();
        let e = generate(
            &a,
            &cfg,
            "h1",
            &models,
            &refs,
            &plant_for,
            1,
            None,
            &quiet,
            &Default::default(),
        )
        .unwrap_err();
        assert!(format!("{e:#}").contains(name), "{name}: {e:#}");
        std::fs::write(path, &good).unwrap();
    }
    assert_eq!(
        generate(
            &a,
            &cfg,
            "h1",
            &models,
            &refs,
            &plant_for,
            1,
            None,
            &quiet,
            &Default::default()
        )
        .unwrap(),
        full
    );
    let _ = std::fs::remove_dir_all(&a);
    let _ = std::fs::remove_dir_all(&b);
}

#[test]
fn recorded_interceptions_give_the_authors_split() {
    let Some(path) = lbic_core::data::shared_data_file("pamy1_interceptions.csv") else {
        eprintln!("skipped: real data not found");
        return;
    };
    let path = path.as_path();
    let cfg = LabelConfig::default();
    let (refs, origin) = sample_references(
        &cfg.plan_config(),
        &cfg.sampler,
        43,
        cfg.n_train(),
        0,
        Some(path),
    )
    .unwrap();
    assert_eq!(origin.source, "recorded");
    assert_eq!(
        refs.iter()
            .filter(|r| r.split == references::LabelSplit::Train)
            .count(),
        30
    );
    assert_eq!(refs.len(), 43);
    // Drawn without replacement: each reachable recorded interception of a split once, as
    // many as the split's pool holds (the earlier bootstrap held 18 of 30 in one run).
    let d = references::distinct_per_split(&refs);
    assert_eq!(
        d,
        [30.min(origin.pool_sizes[0]), 13.min(origin.pool_sizes[1])]
    );
    for r in &refs {
        // Lifted: starts one sample after rest, q = 255..268 samples.
        assert!((250..=275).contains(&r.t_s.len()), "q = {}", r.t_s.len());
        assert!((r.t_s[0] - 0.01).abs() < 1e-9);
        assert!(r.y_des.iter().all(|y| y.len() == r.t_s.len()));
    }
}

#[test]
fn config_defaults_and_validation() {
    let c = LabelConfig::default();
    c.validate().unwrap();
    assert_eq!((c.references, c.n_train(), c.ilc.iterations), (43, 30, 30));
    let bad = LabelConfig {
        train_fraction: 1.5,
        ..LabelConfig::default()
    };
    assert!(
        bad.validate()
            .unwrap_err()
            .to_string()
            .contains("train_fraction")
    );
    let t: LabelConfig = toml::from_str("references = 5\n[ilc]\niterations = 4\n").unwrap();
    assert_eq!((t.references, t.ilc.iterations), (5, 4));
    assert!(toml::from_str::<LabelConfig>("refs = 5\n").is_err());
}

/// The launcher source: the requested split sizes, deterministic, every reference's
/// interception on the simulator's true flight of its ball (the planner's drag-free
/// extrapolation from the apex agrees with the integrated flight to millimetres) and
/// inside the return window, and `T1 = t_hit - first_plan_s`.
#[test]
fn launcher_references_lie_on_the_true_flights_inside_the_window() {
    use crate::labels::references::{LabelSplit, launcher_interception, launcher_references};
    use lbic_runtime::{PlanningComponent, PlanningParams};
    use lbic_sim::ballworld::{BallWorldParams, simulate_truth};
    let plan = lbic_plan::PlanTuning::default();
    let scene = crate::Scene::default();
    let (refs, origin) = launcher_references(&plan, &scene, 6, 4, 3, 0.1).unwrap();
    assert_eq!(origin.source, "launcher");
    assert_eq!(refs.len(), 6);
    let splits: Vec<_> = refs.iter().map(|r| r.split).collect();
    assert_eq!(
        splits.iter().filter(|s| **s == LabelSplit::Train).count(),
        4
    );
    let (again, _) = launcher_references(&plan, &scene, 6, 4, 3, 0.1).unwrap();
    assert_eq!(refs, again);
    let planning = PlanningComponent::new(PlanningParams::default(), &scene.for_loop()).unwrap();
    let [lo, hi] = planning.params().q0_window_rad;
    let s = scene.arm.geometry.shoulder_in_world_m;
    let balls = BallWorldParams::default();
    for r in &refs {
        let master = lbic_core::derive_seed(3, &format!("labels-launcher-{}", r.split.as_str()));
        let ball = r.pool_index as u64;
        let (point, t_hit) = launcher_interception(&planning, &balls, master, ball)
            .unwrap()
            .unwrap();
        assert_eq!(point, r.interception.point_world_m);
        assert!((r.interception.t_hit_s - (t_hit - 0.1)).abs() < 1e-12);
        // The same ball integrated by the simulator.
        let mut r_l = lbic_core::rng_for(master, &format!("ball{ball}/launcher"));
        let mut r_t = lbic_core::rng_for(master, &format!("ball{ball}/truth"));
        let launch = balls.launcher.sample(&mut r_l);
        let truth = simulate_truth(&launch, &balls.truth, None, &mut r_t).unwrap();
        let at = truth.state_at(t_hit).unwrap().p;
        let rel = [at.x - s[0], at.y - s[1], at.z - s[2]];
        let dist = (rel[0].powi(2) + rel[1].powi(2) + rel[2].powi(2)).sqrt();
        if dist <= planning.params().max_hit_distance_m {
            let err =
                ((at.x - point[0]).powi(2) + (at.y - point[1]).powi(2) + (at.z - point[2]).powi(2))
                    .sqrt();
            assert!(err < 0.005, "ball {ball}: {err} m off the true flight");
        }
        let q0 = (point[1] - s[1]).atan2(point[0] - s[0]);
        assert!(
            q0 >= lo - 1e-9 && q0 <= hi + 1e-9
                || (t_hit - truth.apex_after_first_bounce().unwrap().0).abs() > 0.099,
            "q0 {} deg outside the window without the full shift",
            q0.to_degrees()
        );
        // The reference ends its first segment at T1 at the interception.
        assert!(r.t_s.last().unwrap() > &r.interception.t_hit_s);
    }
}

/// The online source: the requested splits, deterministic, every reference from rest back
/// to rest, and through its own interception: the forward kinematics of the reference at
/// `T1` (between two 10 ms samples, interpolated) is the last plan's target point.
#[test]
fn online_references_pass_through_their_interceptions() {
    use crate::labels::references::{LabelSplit, online_references};
    let plan = lbic_plan::PlanTuning::default();
    let scene = crate::Scene::default();
    let (refs, origin) = online_references(&plan, &scene, 3, 2, 5).unwrap();
    assert_eq!(origin.source, "online");
    assert_eq!(refs.len(), 3);
    assert_eq!(
        refs.iter().filter(|r| r.split == LabelSplit::Train).count(),
        2
    );
    let (again, _) = online_references(&plan, &scene, 3, 2, 5).unwrap();
    assert_eq!(refs, again);
    let geom = scene.arm.geometry;
    for r in &refs {
        let q = r.t_s.len();
        assert!((0..3).all(|d| r.y_des[d][0].abs() < 1e-3), "starts at rest");
        assert!(
            (0..3).all(|d| r.y_des[d][q - 1].abs() < 1e-6),
            "ends at rest"
        );
        // Sample i is at t = (i + 1) 10 ms.
        let x = r.interception.t_hit_s / 0.01 - 1.0;
        let (i, f) = (x.floor() as usize, x - x.floor());
        let q_at: Vec<f64> = (0..3)
            .map(|d| (1.0 - f) * r.q_des_rad[i][d] + f * r.q_des_rad[i + 1][d])
            .collect();
        let p = geom.fk_world(&[q_at[0], q_at[1], q_at[2]]);
        let t = r.interception.point_world_m;
        let err = ((p[0] - t[0]).powi(2) + (p[1] - t[1]).powi(2) + (p[2] - t[2]).powi(2)).sqrt();
        assert!(
            err < 0.005,
            "reference {} misses its target by {err} m",
            r.index
        );
    }
}

#[test]
fn warm_rounds_put_the_cold_references_first_then_chunks() {
    use warm::rounds;
    let order: Vec<usize> = (0..11).collect();
    assert_eq!(
        rounds(&order, 4, 3),
        vec![vec![0, 1, 2, 3], vec![4, 5, 6], vec![7, 8, 9], vec![10]]
    );
    assert_eq!(rounds(&order, 20, 3), vec![order.clone()]);
    assert_eq!(rounds(&order[..2], 1, 5), vec![vec![0], vec![1]]);
    let cfg = small_config();
    let (refs, _) = sample_references(&cfg.plan_config(), &cfg.sampler, 5, 3, 1, None).unwrap();
    // Reverse the splits' order: training references still come first.
    let mut shuffled = refs.clone();
    shuffled.reverse();
    let order: Vec<usize> = warm::learning_order(&shuffled)
        .iter()
        .map(|r| r.index)
        .collect();
    assert_eq!(order, vec![0, 1, 2, 3, 4]);
    let bad = warm::WarmStartConfig {
        round_references: 0,
        ..Default::default()
    };
    assert!(
        bad.validate()
            .unwrap_err()
            .to_string()
            .contains("round_references")
    );
}

/// Learning in rounds: the later rounds start from the network, which is saved per round;
/// a resumed run gives the same data set and curve.
#[test]
fn warm_labels_learn_in_rounds_and_resume_to_the_same_data_set() {
    let mut cfg = small_config();
    cfg.references = 5;
    cfg.train_fraction = 0.6;
    cfg.ilc.iterations = 4;
    let w = warm::WarmStartConfig {
        cold_references: 2,
        round_references: 2,
        epochs: 2,
        fine_tune_epochs: 1,
        plateau_min_trials: 2,
        ..Default::default()
    };
    cfg.warm_start = Some(w.clone());
    cfg.validate().unwrap();
    let (refs, _) =
        sample_references(&cfg.plan_config(), &cfg.sampler, 5, cfg.n_train(), 2, None).unwrap();
    let models = presets::set_a().to_vec();
    let plant_for = |i: usize| plant(plant_seed(cfg.seed, i));
    let quiet = |_: LabelEvent| {};
    let silent = crate::progress::Silent;
    let a = tmp("warm-full");
    let (full, curve) = warm::generate_warm(
        &a, &cfg, &w, "h1", &models, &refs, &plant_for, 2, &quiet, &silent,
    )
    .unwrap();
    assert_eq!(full.len(), 5);
    // Rounds: [0, 1] cold, [2, 3] from the network trained on 0 and 1, [4] (validation)
    // from the network fine-tuned on 0..=2 (3 is validation: never trained on).
    assert_eq!(curve.len(), 3);
    assert_eq!(curve[0].references, vec![0, 1]);
    assert_eq!((curve[1].trained_on, curve[1].epochs), (2, 2));
    assert_eq!((curve[2].trained_on, curve[2].epochs), (3, 1));
    let rounds: Vec<_> = full.iter().map(|s| s.warm_start_round).collect();
    assert_eq!(rounds, vec![None, None, Some(1), Some(1), Some(2)]);
    assert!(warm::round_dir(&a, 1).join("policy.safetensors").is_file());
    let total: f64 = full.iter().map(|s| s.robot_time_s).sum();
    assert!((curve[2].robot_time_cumulative_s - total).abs() < 1e-9);
    // The first trial of a warm reference is the saved network's feedforward.
    let p = lbic_policy::Policy::load(&warm::round_dir(&a, 1)).unwrap();
    let u0 = warm::policy_inputs(&p, &refs[2]).unwrap();
    assert_eq!(u0.len(), 3);
    // Killed after the first round: the rest resumes and gives the same files.
    let b = tmp("warm-resumed");
    let two: Vec<_> = refs[..2].to_vec();
    generate(
        &b,
        &cfg,
        "h1",
        &models,
        &two,
        &plant_for,
        1,
        None,
        &quiet,
        &Default::default(),
    )
    .unwrap();
    let (resumed, curve_b) = warm::generate_warm(
        &b, &cfg, &w, "h1", &models, &refs, &plant_for, 1, &quiet, &silent,
    )
    .unwrap();
    assert_eq!(resumed, full);
    assert_eq!(curve_b, curve);
    assert_eq!(files(&a), files(&b));
    // Resumed again with every round done: the saved networks are loaded, nothing changes.
    let (again, curve_c) = warm::generate_warm(
        &b, &cfg, &w, "h1", &models, &refs, &plant_for, 1, &quiet, &silent,
    )
    .unwrap();
    assert_eq!((again, curve_c), (full, curve));
    let _ = std::fs::remove_dir_all(&a);
    let _ = std::fs::remove_dir_all(&b);
}
