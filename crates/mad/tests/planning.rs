//! Latent dynamics and Plan-Dist: ρ learns the grid's latent steps and resumes exactly;
//! prefix sharing scores every sequence as a plain unroll would; the planner reaches goals
//! far more often than a random policy; bad pairings are refused. On Pendulum's Box
//! actions ρ reads the raw torque and plans over the authors' 11 torques; old discrete
//! `dynamics.json` files still load.

use mad::data::collect::{collect, CollectConfig};
use mad::data::{Actions, Dataset, Trajectory};
use mad::dynamics::{
    candidate_grid, train as train_dynamics, ActionInput, DynamicsConfig, DynamicsOutput,
    DynamicsPreset, DynamicsSpec, LatentDynamics, MAX_CANDIDATES,
};
use mad::embedding::train::train as train_embedding;
use mad::embedding::{Embedding, EmbeddingConfig, Preset};
use mad::envs::{Discretized, Env, EnvId, GridMap, GridWorld, Rng, Space, SpaceSample, TimeLimit};
use mad::eval::{run_episodes, summarize, Budget};
use mad::nn::{BranchNet, Matrix};
use mad::planner::{PlanDist, PlanDistPolicy, PlannerConfig, Selection};
use mad::policy::{EpisodeStart, Policy, RandomPolicy};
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

/// Random-policy Pendulum-v0 data (Box(1) torques in [−2, 2]) and a briefly trained φ.
fn pendulum(name: &str) -> (PathBuf, Dataset, Embedding) {
    let dir = tmp(name);
    let mut env = EnvId::PendulumV0.make().unwrap();
    let mut policy = RandomPolicy::new(env.spec().action_space.clone());
    let config = CollectConfig {
        n_episodes: 6,
        max_steps: Some(60),
        seed: 0,
    };
    let data = collect(&mut env, "Pendulum-v0", &mut policy, config, |_, _| {}).unwrap();
    assert!(matches!(data.actions(), Actions::Continuous { dim: 1, .. }));
    let quick = EmbeddingConfig::preset(Preset::Quick);
    let econfig = EmbeddingConfig {
        schedule: Schedule {
            steps: 100,
            ..quick.schedule
        },
        ..quick
    };
    let phi_dir = RunDir::fresh(&dir.join("phi")).unwrap();
    let emb = train_embedding(&data, &econfig, 0, phi_dir, |_| {})
        .unwrap()
        .embedding;
    (dir, data, emb)
}

/// The quick preset, cut to `steps` steps.
fn quick_dynamics(steps: usize) -> DynamicsConfig {
    let quick = DynamicsConfig::preset(DynamicsPreset::Quick);
    DynamicsConfig {
        schedule: Schedule {
            steps,
            ..quick.schedule
        },
        ..quick
    }
}

/// The authors' Pendulum torques, −2 to 2 by 0.4: `low + k·(high − low)/10`, the f32
/// nearest each (the f32 literals themselves).
fn eleven_torques() -> Vec<Vec<f32>> {
    let (low, high) = (-2.0f64, 2.0f64);
    let torques: Vec<Vec<f32>> = (0..=10)
        .map(|k| vec![(low + f64::from(k) * (high - low) / 10.0) as f32])
        .collect();
    let literals = [-2.0, -1.6, -1.2, -0.8, -0.4, 0.0, 0.4, 0.8, 1.2, 1.6, 2.0];
    assert_eq!(torques, literals.map(|t: f32| vec![t]));
    torques
}

#[test]
fn pendulum_dynamics_read_raw_torques_and_plan_over_eleven() {
    let (dir, data, mut emb) = pendulum("pendulum");
    let rho_dir = dir.join("rho");
    let s = train_dynamics(
        &data,
        &mut emb,
        &quick_dynamics(100),
        0,
        RunDir::fresh(&rho_dir).unwrap(),
        |_, _| {},
    )
    .unwrap();
    // Held-out errors as for discrete actions (one of six trajectories is held out).
    let (one_step, h_step) = (s.one_step_mse.unwrap(), s.h_step_mse.unwrap());
    assert!(
        one_step.is_finite() && h_step.is_finite(),
        "{one_step} {h_step}"
    );

    // The spec: raw 1-D input, the 11 torques as candidates.
    let torques = eleven_torques();
    let spec = &s.model.spec;
    assert_eq!(
        spec.action_input,
        ActionInput::Raw {
            dim: 1,
            candidates: torques.clone()
        }
    );
    assert_eq!(spec.n_actions, 11);
    assert_eq!(spec.action_bins, None);
    assert_eq!(
        spec.network.right.sizes[0], 1,
        "the action branch reads the torque"
    );

    // The model directory round-trips: the same spec (the torques written as the decimals
    // that read back to the same f32), the same predictions.
    let text = std::fs::read_to_string(rho_dir.join("dynamics.json")).unwrap();
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(json["action_input"]["kind"], "raw", "{text}");
    assert_eq!(json["action_input"]["candidates"][1][0], -1.6, "{text}");
    assert_eq!(json["action_input"]["candidates"][3][0], -0.8, "{text}");
    let mut loaded = LatentDynamics::load(&rho_dir).unwrap();
    assert_eq!(&loaded.spec, spec);
    let mut trained = s.model;
    let z = emb.encode(&data.observations()[..3 * 3]).unwrap();
    let actions = [0, 5, 10];
    assert_eq!(
        trained.step(&z, &actions).as_slice(),
        loaded.step(&z, &actions).as_slice()
    );

    // Plan-Dist acts with candidate torques, in the env and through the episode loop.
    let mut env = EnvId::PendulumV0.make().unwrap();
    loaded.check_action_space(&env.spec().action_space).unwrap();
    let mut policy = PlanDistPolicy::new(PlannerConfig::default(), emb, loaded).unwrap();
    let goal = [1.0f32, 0.0, 0.0];
    policy
        .start_episode(&EpisodeStart {
            goal: Some(&goal),
            max_steps: None,
        })
        .unwrap();
    let mut rng = Rng::seed_from_u64(2);
    for r in 0..20 {
        match policy.act(data.observation(r), &mut rng).unwrap() {
            SpaceSample::Continuous(a) => assert!(torques.contains(&a), "{a:?}"),
            other => panic!("a Box model acts with a torque, got {other:?}"),
        }
    }
    let episodes = run_episodes(
        &mut env,
        &EnvId::PendulumV0,
        &mut policy,
        Budget::Episodes(1),
        &mut Rng::seed_from_u64(3),
        |_| {},
    )
    .unwrap();
    assert_eq!(
        episodes[0].length, 200,
        "Pendulum-v0 runs to its time limit"
    );
}

#[test]
fn raw_action_models_refuse_other_action_spaces() {
    let (dir, data, mut emb) = pendulum("pendulum-spaces");
    let s = train_dynamics(
        &data,
        &mut emb,
        &quick_dynamics(10),
        0,
        RunDir::fresh(&dir.join("rho")).unwrap(),
        |_, _| {},
    )
    .unwrap();
    for space in [
        Space::Discrete { n: 11 },
        Space::box1(vec![-2.0; 2], vec![2.0; 2]),
        Space::box1(vec![-1.0], vec![1.0]),
    ] {
        let err = s.model.check_action_space(&space).unwrap_err();
        assert!(matches!(err, MadError::Mismatch { .. }), "{err}");
        assert!(err.to_string().contains(&space.to_string()), "{err}");
    }
}

/// Assert that `err` is invalid input whose reason contains `want`.
#[track_caller]
fn assert_bad_input(err: MadError, want: &str) {
    match &err {
        MadError::InvalidInput { reason, .. } => assert!(reason.contains(want), "{err}"),
        other => panic!("expected invalid input ({want}), got: {other}"),
    }
}

#[test]
fn continuous_datasets_with_nan_actions_or_the_wrong_width_are_refused() {
    let (dir, data, mut emb) = pendulum("pendulum-bad");
    let config = quick_dynamics(10);
    let mut train = |data: &Dataset, name: &str| {
        let run = RunDir::fresh(&dir.join(name)).unwrap();
        train_dynamics(data, &mut emb, &config, 0, run, |_, _| {}).unwrap_err()
    };

    // A NaN torque in the first trajectory's third step.
    let t = data.trajectory(0);
    let Actions::Continuous { values, .. } = data.actions() else {
        unreachable!("Pendulum's actions are torques")
    };
    let mut torques = values[..t.len()].to_vec();
    torques[2] = f32::NAN;
    let mut bad = Dataset::new(data.meta.clone());
    bad.push(&Trajectory {
        obs_dim: t.obs_dim,
        observations: t.observations.to_vec(),
        actions: Actions::Continuous {
            dim: 1,
            values: torques,
        },
        rewards: t.rewards.to_vec(),
        terminated: t.terminated,
        truncated: t.truncated,
    })
    .unwrap();
    assert_bad_input(
        train(&bad, "nan"),
        "action row 2, column 0 is NaN (actions must be finite)",
    );

    // Torques of one value under a two-dimensional action space.
    let mut wide = data.clone();
    wide.meta.action_space = Space::box1(vec![-2.0; 2], vec![2.0; 2]);
    assert_bad_input(
        train(&wide, "wide"),
        "has actions of 1 values, but its action space",
    );

    // Torques under a discrete action space.
    let mut discrete = data.clone();
    discrete.meta.action_space = Space::Discrete { n: 11 };
    assert_bad_input(
        train(&discrete, "kind"),
        "has actions of 1 values, but its action space is Discrete(11)",
    );
}

#[test]
fn candidate_grids_cover_the_box_and_refuse_what_cannot_be_planned_over() {
    let pendulum = Space::box1(vec![-2.0], vec![2.0]);
    assert_eq!(candidate_grid(&pendulum, 11).unwrap(), eleven_torques());
    // Two dimensions: every combination, the last dimension fastest.
    let grid = candidate_grid(&Space::box1(vec![-1.0, 0.0], vec![1.0, 2.0]), 3).unwrap();
    assert_eq!(grid.len(), 9);
    assert_eq!(grid[0], [-1.0, 0.0]);
    assert_eq!(grid[1], [-1.0, 1.0]);
    assert_eq!(grid[3], [0.0, 0.0]);
    assert_eq!(grid[8], [1.0, 2.0]);
    // Sawyer's 5³ grid is the action table of the discretized env the authors ran.
    let sawyer = EnvId::SawyerReachXyzV0.make().unwrap();
    let grid = candidate_grid(&sawyer.spec().action_space, 5).unwrap();
    let discretized = Discretized::new(sawyer, 5).unwrap();
    assert_eq!(grid.len(), 125);
    for (a, c) in grid.iter().enumerate() {
        assert_eq!(discretized.continuous_action(a), c.as_slice(), "action {a}");
    }
    // 17³ = 4913 candidates are too many; 16³ = 4096 are not.
    let cube = Space::box1(vec![-1.0; 3], vec![1.0; 3]);
    assert_eq!(candidate_grid(&cube, 16).unwrap().len(), MAX_CANDIDATES);
    assert_invalid(
        candidate_grid(&cube, 17).unwrap_err(),
        "planning_bins",
        "make more than 4096 candidates",
    );
    let unbounded = Space::box1(vec![-1.0, f32::NEG_INFINITY], vec![1.0, 1.0]);
    assert_bad_input(
        candidate_grid(&unbounded, 11).unwrap_err(),
        "dimension 1 of",
    );
    let err = DynamicsConfig {
        planning_bins: 1,
        ..DynamicsConfig::preset(DynamicsPreset::Quick)
    }
    .validate()
    .unwrap_err();
    assert_invalid(err, "planning_bins", "at least 2");
}

/// The fields of `dynamics.json` before raw actions existed.
const OLD_SPEC_FIELDS: [&str; 6] = [
    "env_id",
    "latent_dim",
    "n_actions",
    "action_bins",
    "network",
    "output",
];

#[test]
fn an_old_discrete_dynamics_json_still_loads() {
    let dir = tmp("old-spec");
    let config = DynamicsConfig::preset(DynamicsPreset::Quick);
    let network = config.network(8, 4);
    let net = BranchNet::<f32>::new(&network, &mut Rng::seed_from_u64(0));
    mad::io::save_weights(&dir.join("weights.safetensors"), &net).unwrap();
    // A spec as the discrete-only code wrote it: no `action_input`.
    let old = serde_json::json!({
        "env_id": "GridWorld-v0",
        "latent_dim": 8,
        "n_actions": 4,
        "action_bins": null,
        "network": network,
        "output": "residual",
    });
    std::fs::write(dir.join("dynamics.json"), old.to_string()).unwrap();
    let rho = LatentDynamics::load(&dir).unwrap();
    assert_eq!(rho.spec.action_input, ActionInput::OneHot);
    assert_eq!(rho.spec.n_actions, 4);
    assert_eq!(rho.action(3), SpaceSample::Discrete(3));
    rho.check_action_space(&Space::Discrete { n: 4 }).unwrap();
    assert!(rho.check_action_space(&Space::Discrete { n: 5 }).is_err());
    // And a discrete spec is written as before, field for field.
    let written = serde_json::to_value(&rho.spec).unwrap();
    let mut keys: Vec<&str> = written
        .as_object()
        .unwrap()
        .keys()
        .map(String::as_str)
        .collect();
    keys.sort_unstable();
    let mut old_keys = OLD_SPEC_FIELDS.to_vec();
    old_keys.sort_unstable();
    assert_eq!(keys, old_keys);
    assert_eq!(written, old);
}

#[test]
fn bad_raw_action_specs_name_the_field() {
    let config = DynamicsConfig::preset(DynamicsPreset::Quick);
    let good = DynamicsSpec {
        env_id: "Pendulum-v0".into(),
        latent_dim: 8,
        n_actions: 11,
        action_bins: None,
        action_input: ActionInput::Raw {
            dim: 1,
            candidates: eleven_torques(),
        },
        network: config.network(8, 1),
        output: DynamicsOutput::Residual,
    };
    good.validate().unwrap();
    let with = |f: &dyn Fn(&mut DynamicsSpec)| {
        let mut s = good.clone();
        f(&mut s);
        s.validate().unwrap_err()
    };
    let with_candidates = |f: &dyn Fn(&mut Vec<Vec<f32>>)| {
        with(&|s| {
            if let ActionInput::Raw { candidates, .. } = &mut s.action_input {
                f(candidates);
            }
        })
    };
    let e = with_candidates(&|c| c[4][0] = f32::NAN);
    assert!(e.contains("action_input.candidates[4] holds NaN"), "{e}");
    let e = with_candidates(&|c| c[0].push(0.0));
    assert!(e.contains("action_input.candidates[0] has 2 values"), "{e}");
    let e = with_candidates(&|c| c.clear());
    assert!(e.contains("action_input.candidates holds 0 actions"), "{e}");
    let e = with(&|s| s.n_actions = 10);
    assert!(
        e.contains("n_actions is 10 but action_input.candidates holds 11"),
        "{e}"
    );
    let e = with(&|s| s.network = config.network(8, 2));
    assert!(
        e.contains("action_input.dim is 1 but the action branch takes 2"),
        "{e}"
    );
    let e = with(&|s| s.action_bins = Some(5));
    assert!(e.contains("action_bins is set"), "{e}");
    // The JSON names of the new fields.
    let json = serde_json::to_value(&good).unwrap();
    assert_eq!(json["action_input"]["kind"], "raw");
    assert_eq!(json["action_input"]["dim"], 1);
    assert_eq!(
        json["action_input"]["candidates"].as_array().unwrap().len(),
        11
    );
}
