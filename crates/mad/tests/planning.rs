//! Latent dynamics and Plan-Dist: ρ learns the grid's latent steps and resumes exactly;
//! prefix sharing scores every sequence as a plain unroll would; the planner reaches goals
//! far more often than a random policy; bad pairings are refused.

use mad::data::collect::{collect, CollectConfig};
use mad::data::Dataset;
use mad::dynamics::{
    train as train_dynamics, DynamicsConfig, DynamicsOutput, DynamicsPreset, LatentDynamics,
};
use mad::embedding::train::train as train_embedding;
use mad::embedding::{Embedding, EmbeddingConfig, Preset};
use mad::envs::{Env, EnvId, GridMap, GridWorld, Rng, Space, TimeLimit};
use mad::eval::{run_episodes, summarize, Budget};
use mad::nn::Matrix;
use mad::planner::{PlanDist, PlanDistPolicy, PlannerConfig, Selection};
use mad::policy::RandomPolicy;
use mad::run::{Existing, RunDir, Schedule};
use mad::MadError;
use rand::SeedableRng;
use std::path::PathBuf;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir()
        .join(format!("mad-plan-test-{}", std::process::id()))
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A 10×10 open grid as a map file, random-policy data, and trained φ and ρ.
fn trained(name: &str, output: DynamicsOutput) -> (EnvId, Dataset, Embedding, LatentDynamics) {
    let dir = tmp(name);
    let path = dir.join("open.txt");
    std::fs::write(
        &path,
        (0..10).map(|_| ".".repeat(10) + "\n").collect::<String>(),
    )
    .unwrap();
    let id: EnvId = format!("grid:{}", path.display()).parse().unwrap();
    let mut env = TimeLimit::with_limit(
        GridWorld::from_map(id.name(), GridMap::from_file(&path).unwrap()),
        80,
    );
    let mut policy = RandomPolicy::new(env.spec().action_space.clone());
    let config = CollectConfig {
        n_episodes: 40,
        max_steps: None,
        seed: 0,
    };
    let data = collect(&mut env, &id.name(), &mut policy, config, |_, _| {}).unwrap();
    let quick = EmbeddingConfig::preset(Preset::Quick);
    let econfig = EmbeddingConfig {
        schedule: Schedule {
            steps: 1500,
            ..quick.schedule
        },
        ..quick
    };
    let phi_dir = RunDir::fresh(&dir.join("phi")).unwrap();
    let mut emb = train_embedding(&data, &econfig, 0, phi_dir, |_| {})
        .unwrap()
        .embedding;
    let quick = DynamicsConfig::preset(DynamicsPreset::Quick);
    let dconfig = DynamicsConfig {
        schedule: Schedule {
            steps: 600,
            ..quick.schedule
        },
        output,
        ..quick
    };
    let rho_dir = RunDir::fresh(&dir.join("rho")).unwrap();
    let rho = train_dynamics(&data, &mut emb, &dconfig, 0, rho_dir, |_, _| {}).unwrap();
    // The quick preset holds out trajectories, so both held-out errors exist.
    let (one_step, h_step) = (rho.one_step_mse.unwrap(), rho.h_step_mse.unwrap());
    assert!(
        one_step.is_finite() && h_step >= one_step * 0.5,
        "{one_step} {h_step}"
    );
    (
        id,
        data,
        emb,
        LatentDynamics::load(&dir.join("rho")).unwrap(),
    )
}

#[test]
fn plan_dist_reaches_goals_far_more_often_than_random() {
    let (id, _, emb, rho) = trained("reach", DynamicsOutput::Residual);
    let mut env = id.make().unwrap();
    let mut policy = PlanDistPolicy::new(PlannerConfig::default(), emb, rho).unwrap();
    let plan = summarize(
        &run_episodes(
            &mut env,
            &id,
            &mut policy,
            Budget::Episodes(60),
            &mut Rng::seed_from_u64(1),
            |_| {},
        )
        .unwrap(),
    );
    let mut random = RandomPolicy::new(Space::Discrete { n: 4 });
    let base = summarize(
        &run_episodes(
            &mut env,
            &id,
            &mut random,
            Budget::Episodes(60),
            &mut Rng::seed_from_u64(1),
            |_| {},
        )
        .unwrap(),
    );
    // 60 episodes each: every figure but the successful-path ones exists.
    let (plan_rate, base_rate) = (plan.success_rate.unwrap(), base.success_rate.unwrap());
    assert!(plan_rate > 0.7, "Plan-Dist success {plan_rate}");
    assert!(
        plan_rate > base_rate + 0.3,
        "{plan_rate} vs random {base_rate}"
    );
    assert!(plan.final_distance.unwrap().mean < base.final_distance.unwrap().mean);
    // Successful paths are near the BFS optimum.
    let opt = plan.success_optimal_length.unwrap().mean;
    let length = plan.success_length.unwrap().mean;
    assert!(length <= 1.6 * opt + 2.0, "{length} vs optimum {opt}");
}

#[test]
fn prefix_sharing_gives_the_scores_of_a_plain_unroll() {
    let (_, data, mut emb, mut rho) = trained("prefix", DynamicsOutput::Direct);
    let obs = data.observation(0).to_vec();
    let goal = data.observation(57).to_vec();
    for config in [
        PlannerConfig::default(),
        PlannerConfig {
            n_sequences: 64,
            horizon: 3,
            selection: Selection::Argmin,
            without_replacement: true,
        },
        PlannerConfig {
            selection: Selection::Softmin { temperature: 0.01 },
            ..PlannerConfig::default()
        },
    ] {
        let mut planner = PlanDist::new(config, 4).unwrap();
        planner.set_goals(&mut emb, &goal).unwrap();
        let mut rng = Rng::seed_from_u64(4);
        let (action, _) = planner.decide(&mut emb, &mut rho, &obs, &mut rng).unwrap();
        let (n, h) = (config.n_sequences, config.horizon);
        let seqs = planner.sequences().to_vec();
        if config.selection == Selection::Argmin {
            let scores = planner.scores();
            let best = (1..n).fold(0, |b, i| if scores[i] < scores[b] { i } else { b });
            assert_eq!(
                action,
                seqs[best * h],
                "argmin executes the best sequence's first action"
            );
        }
        if config.without_replacement {
            let mut distinct = std::collections::HashSet::new();
            for s in 0..n {
                assert!(
                    distinct.insert(seqs[s * h..(s + 1) * h].to_vec()),
                    "a repeated sequence"
                );
            }
        }
        // Plain unroll: every sequence on its own through ρ.
        let z0 = emb.encode(&obs).unwrap();
        let zg = emb.encode(&goal).unwrap();
        for s in 0..n {
            let mut z = Matrix::from_vec(1, z0.cols(), z0.row(0).to_vec());
            let mut cost = emb.distance(z.row(0), zg.row(0));
            for d in 0..h {
                z = rho.step(&z, &[seqs[s * h + d]]).clone();
                cost += emb.distance(z.row(0), zg.row(0));
            }
            let shared = planner.scores()[s];
            assert!(
                (cost - shared).abs() <= 1e-3 * cost.abs().max(1.0),
                "sequence {s}: {cost} vs {shared}"
            );
        }
    }
}

#[test]
fn goal_sets_take_the_nearest_goal() {
    let (_, data, mut emb, mut rho) = trained("goalset", DynamicsOutput::Residual);
    let obs = data.observation(3).to_vec();
    let near = obs.clone();
    let far = data.observation(500).to_vec();
    let mut planner = PlanDist::new(PlannerConfig::default(), 4).unwrap();
    planner
        .set_goals(&mut emb, &[far.clone(), near.clone()].concat())
        .unwrap();
    planner
        .decide(&mut emb, &mut rho, &obs, &mut Rng::seed_from_u64(0))
        .unwrap();
    let with_set: Vec<f32> = planner.scores().to_vec();
    planner.set_goals(&mut emb, &near).unwrap();
    planner
        .decide(&mut emb, &mut rho, &obs, &mut Rng::seed_from_u64(0))
        .unwrap();
    let near_only = planner.scores();
    // (Encoding two goals in one batch may round differently from one: allow 1e-5.)
    for (a, &b) in with_set.iter().zip(near_only) {
        assert!(
            *a <= b * (1.0 + 1e-5) + 1e-5,
            "a goal set scores by its nearest member: {a} > {b}"
        );
    }
}

/// Assert that `err` is an invalid `setting` whose reason contains `reason`.
#[track_caller]
fn assert_invalid(err: MadError, want_setting: &str, want_reason: &str) {
    match &err {
        MadError::InvalidSetting { setting, reason } => assert!(
            setting == want_setting && reason.contains(want_reason),
            "{err}"
        ),
        other => panic!("expected an invalid `{want_setting}`, got: {other}"),
    }
}

#[test]
fn bad_settings_and_pairings_are_refused() {
    let err = PlanDist::new(
        PlannerConfig {
            n_sequences: 0,
            ..PlannerConfig::default()
        },
        4,
    )
    .unwrap_err();
    assert_invalid(err, "planner.n_sequences", "at least 1");
    let err = PlanDist::new(
        PlannerConfig {
            n_sequences: 100,
            horizon: 2,
            without_replacement: true,
            ..PlannerConfig::default()
        },
        4,
    )
    .unwrap_err();
    assert_invalid(
        err,
        "planner.without_replacement",
        "100 distinct sequences of 4 actions over horizon 2 do not exist",
    );
    let err = PlanDist::new(
        PlannerConfig {
            selection: Selection::Softmin { temperature: 0.0 },
            ..PlannerConfig::default()
        },
        4,
    )
    .unwrap_err();
    assert_invalid(err, "planner.selection.temperature", "must be > 0");
    let err = LatentDynamics::load(&tmp("none").join("rho")).unwrap_err();
    assert!(matches!(err, MadError::NoModel { .. }), "{err}");
    assert!(err.to_string().contains("does not exist"), "{err}");
}

#[test]
fn a_resumed_dynamics_run_ends_with_identical_weights() {
    let (_, data, mut emb, _) = trained("dyn-resume", DynamicsOutput::Residual);
    let config = DynamicsConfig {
        schedule: Schedule {
            steps: 400,
            log_every: 50,
            checkpoint_every: Some(100),
            threads: 2,
        },
        ..DynamicsConfig::preset(DynamicsPreset::Quick)
    };
    let straight = tmp("dyn-straight");
    let run = RunDir::fresh(&straight).unwrap();
    train_dynamics(&data, &mut emb, &config, 3, run, |_, _| {}).unwrap();
    let resumed = tmp("dyn-resumed");
    let killed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let run = RunDir::fresh(&resumed).unwrap();
        train_dynamics(&data, &mut emb.clone(), &config, 3, run, |step, _| {
            if step == 250 {
                panic!("killed");
            }
        })
    }));
    assert!(killed.is_err());
    let run = RunDir::open(&resumed, Existing::Resume).unwrap();
    let s = train_dynamics(&data, &mut emb, &config, 3, run, |_, _| {}).unwrap();
    assert_eq!(s.resumed_from, 200);
    assert_eq!(
        std::fs::read(straight.join("weights.safetensors")).unwrap(),
        std::fs::read(resumed.join("weights.safetensors")).unwrap()
    );
    assert_eq!(
        std::fs::read_to_string(straight.join("metrics.csv")).unwrap(),
        std::fs::read_to_string(resumed.join("metrics.csv")).unwrap()
    );
}
