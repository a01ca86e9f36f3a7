//! Latent dynamics and Plan-Dist: ρ learns the grid's latent steps and resumes exactly;
//! prefix sharing scores every sequence as a plain unroll would; the planner reaches goals
//! far more often than a random policy; bad pairings are refused. On Pendulum's Box
//! actions ρ reads the raw torque and plans over the authors' 11 torques; old discrete
//! `dynamics.json` files still load. The authors' planner (softmin over first actions)
//! scores every first action by its best continuation, is deterministic for a seed, is
//! near-uniform when hot and the argmin when cold, and has their settings per env.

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
use rand::{Rng as _, SeedableRng};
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
    let mut policy =
        PlanDistPolicy::new(PlannerConfig::default(), emb.clone(), rho.clone()).unwrap();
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

    // The authors' planner with their grid settings (T = 0.8, N = 10, H = 5) reaches
    // goals too.
    let authors = PlannerConfig::authors(&id.name());
    assert_eq!(
        authors.selection,
        Selection::FirstActionSoftmin { temperature: 0.8 }
    );
    let mut policy = PlanDistPolicy::new(authors, emb, rho).unwrap();
    let theirs = summarize(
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
    let rate = theirs.success_rate.unwrap();
    assert!(
        rate > 0.7 && rate > base_rate + 0.3,
        "the authors' planner: success {rate} vs random {base_rate}"
    );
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
            graph: None,
            cem: None,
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

/// The score of one sequence by a plain unroll through ρ: `Σ_{h=0}^{H} d̂(z_h, φ(g))`.
fn unrolled_score(
    emb: &mut Embedding,
    rho: &mut LatentDynamics,
    obs: &[f32],
    goal: &[f32],
    sequence: &[usize],
) -> f32 {
    let z0 = emb.encode(obs).unwrap();
    let zg = emb.encode(goal).unwrap();
    let mut z = Matrix::from_vec(1, z0.cols(), z0.row(0).to_vec());
    let mut cost = emb.distance(z.row(0), zg.row(0));
    for &a in sequence {
        z = rho.step(&z, &[a]).clone();
        cost += emb.distance(z.row(0), zg.row(0));
    }
    cost
}

/// The authors' planner over first actions, with temperature `t`.
fn first_action(n_sequences: usize, horizon: usize, t: f64) -> PlannerConfig {
    PlannerConfig {
        n_sequences,
        horizon,
        selection: Selection::FirstActionSoftmin { temperature: t },
        without_replacement: false,
        graph: None,
        cem: None,
    }
}

#[test]
fn first_action_softmin_settings_are_refused_by_name() {
    for t in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let err = PlanDist::new(first_action(10, 5, t), 4).unwrap_err();
        assert_invalid(err, "planner.selection.temperature", "must be > 0");
    }
    let err = PlanDist::new(first_action(0, 5, 0.8), 4).unwrap_err();
    assert_invalid(err, "planner.n_sequences", "at least 1");
    let err = PlanDist::new(first_action(10, 0, 0.8), 4).unwrap_err();
    assert_invalid(err, "planner.horizon", "at least 1");
    let err = PlanDist::new(first_action(10, 5, 0.8), 0).unwrap_err();
    assert_invalid(err, "n_actions", "at least one action");
    // Every first action times N sequences must be countable.
    let err = PlanDist::new(first_action(usize::MAX / 2, 5, 0.8), 4).unwrap_err();
    assert_invalid(err, "planner.n_sequences", "are too many to plan over");
    // Distinct continuations are H − 1 actions long: 4^1 < 10, though 4^2 sequences of
    // Algorithm 1's would do.
    let distinct = PlannerConfig {
        without_replacement: true,
        ..first_action(10, 2, 0.8)
    };
    let err = PlanDist::new(distinct, 4).unwrap_err();
    assert_invalid(
        err,
        "planner.without_replacement",
        "10 distinct continuations of 4 actions over 1 steps (horizon 2 less the first action) do not exist",
    );
    PlanDist::new(
        PlannerConfig {
            selection: Selection::Argmin,
            ..distinct
        },
        4,
    )
    .unwrap();
    PlanDist::new(
        PlannerConfig {
            horizon: 3,
            ..distinct
        },
        4,
    )
    .unwrap();
    // With H = 1 there are no continuations to be distinct.
    PlanDist::new(
        PlannerConfig {
            horizon: 1,
            ..distinct
        },
        4,
    )
    .unwrap();
    // The JSON names, and a misspelt field is refused.
    let json = serde_json::to_value(PlannerConfig::authors("GridWorld-v0")).unwrap();
    assert_eq!(
        json,
        serde_json::json!({
            "n_sequences": 10,
            "horizon": 5,
            "selection": {"kind": "first_action_softmin", "temperature": 0.8},
            "without_replacement": false,
        })
    );
    let back: PlannerConfig = serde_json::from_value(json.clone()).unwrap();
    assert_eq!(back, PlannerConfig::authors("GridWorld-v0"));
    let mut typo = json;
    typo["selection"]["temprature"] = 0.8.into();
    assert!(serde_json::from_value::<PlannerConfig>(typo).is_err());
}

#[test]
fn the_authors_presets_follow_their_code_per_env() {
    let preset = |id: &str| {
        let c = PlannerConfig::authors(id);
        assert!(!c.without_replacement, "{id}");
        match c.selection {
            Selection::FirstActionSoftmin { temperature } => {
                (temperature, c.n_sequences, c.horizon)
            }
            other => panic!("{id}: {other:?}"),
        }
    };
    for id in ["GridWorld-v0", "GridWorld-v1", "grid:maps/four_rooms.txt"] {
        assert_eq!(preset(id), (0.8, 10, 5), "{id}");
    }
    for id in ["Pendulum-v0", "Pendulum-v1"] {
        assert_eq!(preset(id), (0.01, 10, 5), "{id}");
    }
    assert_eq!(preset("SawyerReachXYZ-v0"), (0.01, 10, 1));
    for id in [
        "MountainCar-v0",
        "CartPole-v0",
        "CartPole-v1",
        "Acrobot-v1",
        "KeyDoor-v0",
        "NoSuchEnv-v9",
    ] {
        assert_eq!(preset(id), (0.01, 20, 5), "{id}");
    }
    // The default stays the paper's Algorithm 1.
    assert_eq!(
        PlannerConfig::default(),
        PlannerConfig {
            n_sequences: 20,
            horizon: 5,
            selection: Selection::Argmin,
            without_replacement: false,
            graph: None,
            cem: None,
        }
    );
    // Every preset builds a planner over its env's actions (Sawyer: the authors' 5³).
    for (id, n_actions) in [
        ("GridWorld-v0", 4),
        ("Pendulum-v0", 11),
        ("SawyerReachXYZ-v0", 125),
    ] {
        PlanDist::new(PlannerConfig::authors(id), n_actions).unwrap();
    }
}

#[test]
fn the_authors_code_planner_scores_one_continuation_through_the_raw_network_output() {
    let (_, data, mut emb, mut rho) = trained("authors-code", DynamicsOutput::Residual);
    let config = PlannerConfig::authors_code("GridWorld-v0");
    assert_eq!(
        config.selection,
        Selection::AuthorsCode { temperature: 0.8 }
    );
    let h = config.horizon;
    let (obs, goal) = (data.observation(5).to_vec(), data.observation(300).to_vec());
    let mut planner = PlanDist::new(config, 4).unwrap();
    planner.set_goals(&mut emb, &goal).unwrap();
    let (action, score) = planner
        .decide(&mut emb, &mut rho, &obs, &mut Rng::seed_from_u64(7))
        .unwrap();
    let seqs = planner.sequences().to_vec();
    assert_eq!(seqs.len(), 4 * (h + 1));
    let continuation = seqs[1..h + 1].to_vec();
    assert!(
        continuation.windows(2).all(|w| w[0] <= w[1]),
        "{continuation:?} is a sorted multiset"
    );
    let zg = emb.encode(&goal).unwrap();
    let z0 = emb.encode(&obs).unwrap();
    for a in 0..4 {
        assert_eq!(seqs[a * (h + 1)], a);
        assert_eq!(seqs[a * (h + 1) + 1..(a + 1) * (h + 1)], continuation[..]);
        // Their sum: d̂ after the first action's residual step, then d̂ of each raw output
        // fed back as the latent.
        let mut z = rho.step(&z0, &[a]).clone();
        let mut want = emb.distance(z.row(0), zg.row(0));
        for &c in &continuation {
            z = rho.raw_step_tree(&z, &[0], &[c]).clone();
            want += emb.distance(z.row(0), zg.row(0));
        }
        let got = planner.action_scores()[a];
        assert!(
            (want - got).abs() <= 1e-3 * want.abs().max(1.0),
            "action {a}: {want} vs {got}"
        );
        // Not Algorithm 1's proper unroll of the same actions.
        let proper = unrolled_score(
            &mut emb,
            &mut rho,
            &obs,
            &goal,
            &seqs[a * (h + 1)..(a + 1) * (h + 1)],
        );
        assert!(
            (proper - got).abs() > 1e-3,
            "action {a}: the raw chain equals the unroll"
        );
    }
    assert_eq!(score, planner.action_scores()[action]);
    // Continuations are uniform over the multisets of H actions: with 3 actions and H = 2,
    // six multisets, each about 1/6 of 6000 draws.
    let two = PlannerConfig {
        horizon: 2,
        ..config
    };
    let mut planner = PlanDist::new(two, 3).unwrap();
    let mut rng = Rng::seed_from_u64(11);
    let mut counts = std::collections::HashMap::new();
    planner.set_goals(&mut emb, &goal).unwrap();
    for _ in 0..6000 {
        // (ρ knows 4 actions; this planner samples among the first 3.)
        planner.decide(&mut emb, &mut rho, &obs, &mut rng).unwrap();
        let c = planner.sequences()[1..3].to_vec();
        *counts.entry(c).or_insert(0usize) += 1;
    }
    assert_eq!(counts.len(), 6, "{counts:?}");
    for (c, n) in &counts {
        assert!(
            (850..1150).contains(n),
            "multiset {c:?} drawn {n} times of 6000"
        );
    }
    // Without replacement means nothing to it, and is refused by name.
    let err = PlanDist::new(
        PlannerConfig {
            without_replacement: true,
            ..config
        },
        4,
    )
    .unwrap_err();
    assert!(err.to_string().contains("without_replacement"), "{err}");
}

#[test]
fn first_action_softmin_scores_every_first_action_by_its_best_continuation() {
    let (_, data, mut emb, mut rho) = trained("first-action", DynamicsOutput::Residual);

    // Every first action, each followed by the same continuations; each sequence's score
    // is a plain unroll's, each first action's the lowest of its sequences'.
    for config in [
        first_action(3, 3, 0.8),
        PlannerConfig {
            without_replacement: true,
            ..first_action(16, 3, 0.8)
        },
        PlannerConfig::authors("GridWorld-v0"),
    ] {
        let (obs, goal) = (data.observation(5).to_vec(), data.observation(300).to_vec());
        let mut planner = PlanDist::new(config, 4).unwrap();
        planner.set_goals(&mut emb, &goal).unwrap();
        let (action, score) = planner
            .decide(&mut emb, &mut rho, &obs, &mut Rng::seed_from_u64(7))
            .unwrap();
        let (c, h) = (config.n_sequences, config.horizon);
        let seqs = planner.sequences().to_vec();
        assert_eq!(seqs.len(), 4 * c * h);
        assert_eq!(planner.scores().len(), 4 * c);
        let continuation = |s: usize| &seqs[s * h + 1..(s + 1) * h];
        for a in 0..4 {
            for k in 0..c {
                let s = a * c + k;
                assert_eq!(seqs[s * h], a, "sequence {s} begins with its first action");
                assert_eq!(continuation(s), continuation(k), "shared continuations");
            }
        }
        if config.without_replacement {
            let distinct: std::collections::HashSet<_> = (0..c).map(continuation).collect();
            assert_eq!(distinct.len(), c, "a repeated continuation");
        }
        for s in 0..4 * c {
            let plain = unrolled_score(&mut emb, &mut rho, &obs, &goal, &seqs[s * h..(s + 1) * h]);
            let shared = planner.scores()[s];
            assert!(
                (plain - shared).abs() <= 1e-3 * plain.abs().max(1.0),
                "sequence {s}: {plain} vs {shared}"
            );
        }
        for a in 0..4 {
            let best = planner.scores()[a * c..(a + 1) * c]
                .iter()
                .copied()
                .fold(f32::INFINITY, f32::min);
            assert_eq!(planner.action_scores()[a], best, "action {a}");
        }
        assert_eq!(score, planner.action_scores()[action]);
    }

    // Cold: the chosen first action is the argmin of the first actions' scores,
    // recomputed by plain unrolls (where the best is clear of the runner-up).
    let (n, h) = (2, 2);
    let mut planner = PlanDist::new(first_action(n, h, 1e-6), 4).unwrap();
    let mut clear = 0;
    for i in 0..12 {
        let obs = data.observation(37 * i).to_vec();
        let goal = data.observation(37 * i + 1000).to_vec();
        planner.set_goals(&mut emb, &goal).unwrap();
        let (action, _) = planner
            .decide(&mut emb, &mut rho, &obs, &mut Rng::seed_from_u64(i as u64))
            .unwrap();
        let seqs = planner.sequences().to_vec();
        let mut by_action: Vec<f32> = (0..4)
            .map(|a| {
                (0..n)
                    .map(|k| {
                        let s = a * n + k;
                        unrolled_score(&mut emb, &mut rho, &obs, &goal, &seqs[s * h..(s + 1) * h])
                    })
                    .fold(f32::INFINITY, f32::min)
            })
            .collect();
        let best = (1..4).fold(0, |b, a| if by_action[a] < by_action[b] { a } else { b });
        let lowest = by_action[best];
        by_action[best] = f32::INFINITY;
        let runner_up = by_action.iter().copied().fold(f32::INFINITY, f32::min);
        if runner_up - lowest > 1e-2 {
            assert_eq!(action, best, "decision {i}: the argmin over first actions");
            clear += 1;
        }
    }
    assert!(
        clear >= 6,
        "only {clear} of 12 decisions had a clear best first action"
    );

    // H = 1: no continuations; a first action's score is the distance after it (and the
    // start's), whatever N; a decision draws one number, the softmin's.
    let (obs, goal) = (data.observation(9).to_vec(), data.observation(700).to_vec());
    let mut one_step = Vec::new();
    for n in [1, 10] {
        let mut planner = PlanDist::new(first_action(n, 1, 0.01), 4).unwrap();
        planner.set_goals(&mut emb, &goal).unwrap();
        let mut rng = Rng::seed_from_u64(3);
        let (action, score) = planner.decide(&mut emb, &mut rho, &obs, &mut rng).unwrap();
        assert_eq!(planner.sequences(), [0, 1, 2, 3]);
        assert!(action < 4);
        assert_eq!(score, planner.action_scores()[action]);
        for a in 0..4 {
            let plain = unrolled_score(&mut emb, &mut rho, &obs, &goal, &[a]);
            let got = planner.action_scores()[a];
            assert!(
                (plain - got).abs() <= 1e-3 * plain.abs().max(1.0),
                "{a}: {plain} vs {got}"
            );
        }
        let mut once = Rng::seed_from_u64(3);
        let _: f64 = once.random();
        assert_eq!(
            rng.random::<u64>(),
            once.random::<u64>(),
            "one draw per decision"
        );
        one_step.push(planner.action_scores().to_vec());
    }
    assert_eq!(one_step[0], one_step[1], "N is unused when H = 1");
}

#[test]
fn first_action_softmin_is_deterministic_and_near_uniform_when_hot() {
    let (_, data, mut emb, mut rho) = trained("first-action-draws", DynamicsOutput::Direct);
    let goal = data.observation(450).to_vec();
    // The same seed gives the same decisions and scores; another seed other sequences.
    let run = |emb: &mut Embedding, rho: &mut LatentDynamics, seed: u64| {
        let mut planner = PlanDist::new(PlannerConfig::authors("GridWorld-v0"), 4).unwrap();
        planner.set_goals(emb, &goal).unwrap();
        let mut rng = Rng::seed_from_u64(seed);
        (0..40)
            .map(|i| {
                let (a, score) = planner
                    .decide(emb, rho, data.observation(i), &mut rng)
                    .unwrap();
                (a, score.to_bits(), planner.sequences().to_vec())
            })
            .collect::<Vec<_>>()
    };
    let first = run(&mut emb, &mut rho, 11);
    assert_eq!(first, run(&mut emb, &mut rho, 11));
    let other = run(&mut emb, &mut rho, 12);
    assert!(
        first.iter().zip(&other).any(|(x, y)| x.2 != y.2),
        "another seed, other continuations"
    );

    // Hot: P(a) ∝ exp(−score(a)/T) is near uniform over the 4 first actions.
    let mut planner = PlanDist::new(first_action(10, 5, 1e6), 4).unwrap();
    planner.set_goals(&mut emb, &goal).unwrap();
    let obs = data.observation(2).to_vec();
    let mut rng = Rng::seed_from_u64(5);
    let draws = 4000;
    let mut counts = [0usize; 4];
    for _ in 0..draws {
        let (a, _) = planner.decide(&mut emb, &mut rho, &obs, &mut rng).unwrap();
        counts[a] += 1;
    }
    let spread = planner
        .action_scores()
        .iter()
        .fold(f32::NEG_INFINITY, |m, &x| m.max(x))
        - planner
            .action_scores()
            .iter()
            .fold(f32::INFINITY, |m, &x| m.min(x));
    assert!(spread > 0.0, "the first actions' scores differ");
    for (a, &k) in counts.iter().enumerate() {
        let freq = k as f64 / draws as f64;
        assert!(
            (freq - 0.25).abs() < 0.04,
            "action {a}: frequency {freq} ({counts:?})"
        );
    }
    // Cold, the same state always gets its best first action.
    let mut planner = PlanDist::new(first_action(10, 5, 1e-6), 4).unwrap();
    planner.set_goals(&mut emb, &goal).unwrap();
    let mut cold = [0usize; 4];
    for _ in 0..200 {
        let (a, _) = planner.decide(&mut emb, &mut rho, &obs, &mut rng).unwrap();
        cold[a] += 1;
    }
    assert!(cold.iter().any(|&k| k >= 150), "{cold:?}");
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

#[test]
fn the_authors_dynamics_recipe_trains_whole_epochs_of_pairs_and_resumes_mid_epoch() {
    let (_, data, mut emb, _) = trained("dyn-authors", DynamicsOutput::Residual);
    let authors = DynamicsConfig::preset(DynamicsPreset::Authors);
    // Every pair (s_i, s_j), i < j: n(n − 1)/2 per trajectory of n states.
    let pairs: usize = data
        .trajectories()
        .map(|t| (t.len() + 1) * t.len() / 2)
        .sum();
    let per_epoch = pairs.div_ceil(authors.batch_size);
    let config = DynamicsConfig {
        schedule: Schedule {
            // More than one epoch's steps: the run finishes the second epoch.
            steps: per_epoch + 1,
            log_every: 50,
            checkpoint_every: Some(100),
            threads: 2,
        },
        ..authors
    };
    assert_eq!(
        mad::dynamics::planned_steps(&data, &config, 3),
        2 * per_epoch
    );
    let straight = tmp("dyn-authors-straight");
    let run = RunDir::fresh(&straight).unwrap();
    let s = train_dynamics(&data, &mut emb, &config, 3, run, |_, _| {}).unwrap();
    assert_eq!(s.steps, 2 * per_epoch);
    assert!(
        s.final_loss.is_finite() && s.final_loss > 0.0,
        "{}",
        s.final_loss
    );
    // The network is the authors': linear branch ends as wide as φ, a 128-wide head.
    let net = &s.model.spec.network;
    assert_eq!(net.left.sizes, vec![64, 128, 128, 64]);
    assert_eq!(net.head.sizes, vec![128, 128, 64]);
    assert_eq!(net.left.output_activation, mad::nn::Activation::Identity);

    // Killed mid-epoch (the last checkpoint is inside the first epoch), then resumed.
    let kill_at = 150;
    assert!(per_epoch > kill_at, "{per_epoch} steps an epoch");
    let resumed = tmp("dyn-authors-resumed");
    let killed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let run = RunDir::fresh(&resumed).unwrap();
        train_dynamics(&data, &mut emb.clone(), &config, 3, run, |step, _| {
            if step == kill_at {
                panic!("killed");
            }
        })
    }));
    assert!(killed.is_err());
    let run = RunDir::open(&resumed, Existing::Resume).unwrap();
    let r = train_dynamics(&data, &mut emb, &config, 3, run, |_, _| {}).unwrap();
    assert_eq!(r.resumed_from, kill_at - 50);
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
        "make more than 4096 actions",
    );
    let unbounded = Space::box1(vec![-1.0, f32::NEG_INFINITY], vec![1.0, 1.0]);
    assert_bad_input(
        candidate_grid(&unbounded, 11).unwrap_err(),
        "dimension 1 is unbounded",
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
        steps_across: None,
        embedding: None,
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

#[test]
fn planning_through_the_true_simulator_reaches_goals_and_is_algorithm_1_only() {
    use mad::planner::simulator::SimulatorPlanDist;
    let (id, _, emb, rho) = trained("simulator", DynamicsOutput::Residual);
    let model = || -> Box<dyn mad::envs::GoalEnv + Send> { id.make().unwrap().into_inner() };
    let mut env = id.make().unwrap();
    let mut policy =
        SimulatorPlanDist::new(&PlannerConfig::default(), emb.clone(), &rho, model()).unwrap();
    let through_env = summarize(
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
    let rate = through_env.success_rate.unwrap();
    assert!(rate > 0.7, "success through the simulator {rate}");
    // It plans as Algorithm 1 only, and needs a goal.
    let softmin = PlannerConfig {
        selection: Selection::Softmin { temperature: 1.0 },
        ..PlannerConfig::default()
    };
    assert!(SimulatorPlanDist::new(&softmin, emb.clone(), &rho, model()).is_err());
    let huge = PlannerConfig {
        n_sequences: 1 << 20,
        horizon: 1 << 10,
        ..PlannerConfig::default()
    };
    let err = SimulatorPlanDist::new(&huge, emb.clone(), &rho, model())
        .err()
        .unwrap()
        .to_string();
    assert!(
        err.contains("too many") || err.contains("N·(H + 1)"),
        "{err}"
    );
    let mut fresh = SimulatorPlanDist::new(&PlannerConfig::default(), emb, &rho, model()).unwrap();
    let obs = env.reset(&mut Rng::seed_from_u64(0));
    assert!(fresh.act(&obs, &mut Rng::seed_from_u64(0)).is_err());
}

/// `plan eval` with a ρ trained on another φ of the same width planned with no warning
/// (5% success; issue 30, item 15): ρ now records φ's fingerprint, and every place that
/// combines them refuses another φ, naming both.
#[test]
fn a_rho_trained_on_another_phi_is_refused_wherever_they_are_combined() {
    use mad::chain::{evaluate, PlanEvalConfig, PlanThrough};
    use mad::planner::simulator::SimulatorPlanDist;
    let (id, data, emb, rho) = trained("pairing", DynamicsOutput::Residual);
    // The φ in memory and the same φ loaded from its directory are one φ.
    let dir = std::env::temp_dir()
        .join(format!("mad-plan-test-{}", std::process::id()))
        .join("pairing");
    let loaded = Embedding::load(&dir.join("phi")).unwrap();
    assert_eq!(loaded.fingerprint(), emb.fingerprint());
    assert_eq!(rho.spec.embedding, Some(emb.fingerprint()));
    PlanDistPolicy::new(PlannerConfig::default(), loaded, rho.clone()).unwrap();

    // Another φ of the same shape: another seed.
    let quick = EmbeddingConfig::preset(Preset::Quick);
    let econfig = EmbeddingConfig {
        schedule: Schedule {
            steps: 100,
            ..quick.schedule
        },
        ..quick
    };
    let other = train_embedding(
        &data,
        &econfig,
        1,
        RunDir::fresh(&dir.join("phi-b")).unwrap(),
        |_| {},
    )
    .unwrap()
    .embedding;
    assert_eq!(other.dim(), emb.dim());
    let names_both = |err: MadError| {
        let text = err.to_string();
        assert!(matches!(err, MadError::Mismatch { .. }), "{text}");
        assert!(
            text.contains(&emb.fingerprint().to_string())
                && text.contains(&other.fingerprint().to_string()),
            "{text}"
        );
    };
    names_both(
        PlanDistPolicy::new(PlannerConfig::default(), other.clone(), rho.clone()).unwrap_err(),
    );
    let model = id.make().unwrap().into_inner();
    names_both(
        SimulatorPlanDist::new(&PlannerConfig::default(), other.clone(), &rho, model)
            .err()
            .unwrap(),
    );
    let evaluation = PlanEvalConfig {
        planner: PlannerConfig::default(),
        through: PlanThrough::Dynamics,
        budget: Budget::Episodes(2),
    };
    names_both(
        evaluate(
            &id,
            other.clone(),
            rho.clone(),
            &evaluation,
            None,
            0,
            None,
            |_, _| {},
        )
        .err()
        .unwrap(),
    );
    // A ρ written before φ's fingerprint was recorded is combined as before.
    let mut old = rho;
    old.spec.embedding = None;
    PlanDistPolicy::new(PlannerConfig::default(), other, old).unwrap();
}

/// The planner's horizon when none is given (`planner::auto_horizon`, issue 33): an eighth
/// of the steps across ρ's data, never below the preset's nor above the cap.
#[test]
fn the_horizon_left_out_is_an_eighth_of_the_steps_across_the_data() {
    use mad::planner::{auto_horizon, PlannerPreset, MAX_AUTO_HORIZON};
    use mad::settings::Overrides;
    // The paper's envs, as measured (GridWorld-v0 24.8 … MountainCar 32.4): H = 5.
    for across in [3.8, 5.8, 6.9, 8.8, 13.2, 18.1, 24.8, 32.4] {
        assert_eq!(auto_horizon(5, across), 5, "{across}");
    }
    assert_eq!(auto_horizon(5, 44.6), 6);
    assert_eq!(auto_horizon(5, 300.0), 38);
    assert_eq!(auto_horizon(5, 1e9), MAX_AUTO_HORIZON);
    for bad in [f64::NAN, f64::INFINITY, -3.0, 0.0] {
        assert_eq!(auto_horizon(5, bad), 5, "{bad}");
    }

    let (_, data, _, rho) = trained("auto-horizon", DynamicsOutput::Residual);
    // ρ recorded its data's steps across, close to the true median distance between its
    // states (on the open grid, Manhattan): φ's scale cancels in the ratio.
    let across = rho
        .spec
        .steps_across
        .expect("a trained ρ records steps_across");
    let mut manhattan = Vec::new();
    let mut rng = Rng::seed_from_u64(3);
    for _ in 0..4000 {
        let (i, j) = (
            rng.random_range(0..data.n_rows()),
            rng.random_range(0..data.n_rows()),
        );
        let (a, b) = (data.observation(i), data.observation(j));
        manhattan.push(f64::from((a[0] - b[0]).abs() + (a[1] - b[1]).abs()));
    }
    manhattan.sort_by(f64::total_cmp);
    let truth = manhattan[manhattan.len() / 2];
    assert!(
        (0.5 * truth..=2.0 * truth).contains(&across),
        "steps_across {across}, the data's median Manhattan distance {truth}"
    );
    // The paper's preset takes it; a typed horizon, or another preset, is kept.
    let mut far = rho.clone();
    far.spec.steps_across = Some(160.0);
    let none = Overrides::none();
    let paper = PlannerConfig::resolve(PlannerPreset::Paper, &far.spec, &none).unwrap();
    assert_eq!(paper.horizon, 20);
    let typed = Overrides::none()
        .set("planner.horizon", Some(3usize), |h| {
            format!("--horizon {h}")
        })
        .unwrap();
    assert_eq!(
        PlannerConfig::resolve(PlannerPreset::Paper, &far.spec, &typed)
            .unwrap()
            .horizon,
        3
    );
    let authors = PlannerConfig::resolve(PlannerPreset::Authors, &far.spec, &none).unwrap();
    assert_eq!(
        authors.horizon,
        PlannerPreset::Authors.config(&far.spec.env_id).horizon
    );
    // A ρ written before steps_across existed keeps the paper's 5.
    far.spec.steps_across = None;
    assert_eq!(
        PlannerConfig::resolve(PlannerPreset::Paper, &far.spec, &none)
            .unwrap()
            .horizon,
        5
    );
}
