//! The cross-entropy planner over raw Box actions (`planner::cem`, issue 32): its settings
//! are checked by name, a discrete ρ is refused, its actions stay in the box and repeat
//! under a seed, and on Sawyer's 3-D actions it reaches goals in fewer steps than
//! Algorithm 1 over the 11³ candidate grid.

use mad::chain::{evaluate, PlanEvalConfig, PlanThrough};
use mad::data::collect::{collect, CollectConfig};
use mad::dynamics::{train as train_dynamics, DynamicsConfig, DynamicsPreset, LatentDynamics};
use mad::embedding::train::train as train_embedding;
use mad::embedding::{Embedding, EmbeddingConfig, Preset};
use mad::envs::{Env, EnvId, GoalEnv, Rng, SpaceSample};
use mad::eval::Budget;
use mad::nn::Matrix;
use mad::planner::cem::CemConfig;
use mad::planner::{PlanDistPolicy, PlannerConfig, PlannerPreset};
use mad::policy::{EpisodeStart, Policy, RandomPolicy};
use mad::run::{RunDir, Schedule};
use mad::settings::Overrides;
use mad::MadError;
use rand::SeedableRng;
use std::path::PathBuf;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir()
        .join(format!("mad-cem-test-{}", std::process::id()))
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// φ and ρ on 100 random episodes of Sawyer's raw 3-D actions, trained once for every
/// test here.
fn sawyer() -> (EnvId, Embedding, LatentDynamics) {
    static TRAINED: std::sync::OnceLock<(EnvId, Embedding, LatentDynamics)> =
        std::sync::OnceLock::new();
    TRAINED.get_or_init(train_sawyer).clone()
}

fn train_sawyer() -> (EnvId, Embedding, LatentDynamics) {
    let dir = tmp("sawyer");
    let id = EnvId::SawyerReachXyzV0;
    let mut env = id.make().unwrap();
    let mut policy = RandomPolicy::new(env.spec().action_space.clone());
    let config = CollectConfig {
        n_episodes: 100,
        max_steps: None,
        seed: 0,
    };
    let data = collect(&mut env, &id.name(), &mut policy, config, |_, _| {}).unwrap();
    let paper = EmbeddingConfig::preset(Preset::Paper);
    let econfig = EmbeddingConfig {
        schedule: Schedule {
            steps: 4000,
            ..paper.schedule
        },
        ..paper
    };
    let mut phi = train_embedding(
        &data,
        &econfig,
        0,
        RunDir::fresh(&dir.join("phi")).unwrap(),
        |_| {},
    )
    .unwrap()
    .embedding;
    let paper = DynamicsConfig::preset(DynamicsPreset::Paper);
    let dconfig = DynamicsConfig {
        schedule: Schedule {
            steps: 3000,
            ..paper.schedule
        },
        ..paper
    };
    train_dynamics(
        &data,
        &mut phi,
        &dconfig,
        0,
        RunDir::fresh(&dir.join("rho")).unwrap(),
        |_, _| {},
    )
    .unwrap();
    (id, phi, LatentDynamics::load(&dir.join("rho")).unwrap())
}

/// Sawyer's φ and ρ, the codes of a reset state and of a goal drawn under `seed`, and the
/// generator that drew them, for a test of single CEM decisions.
fn sawyer_start(seed: u64) -> (Embedding, LatentDynamics, Matrix<f32>, Matrix<f32>, Rng) {
    let (id, mut phi, rho) = sawyer();
    let mut env = id.make().unwrap();
    let mut rng = Rng::seed_from_u64(seed);
    let obs = env.reset(&mut rng);
    let goal = env.sample_goal(&mut rng);
    let (z0, goal_codes) = (phi.encode(&obs).unwrap(), phi.encode(&goal).unwrap());
    (phi, rho, z0, goal_codes, rng)
}

fn setting(e: MadError) -> String {
    match e {
        MadError::InvalidSetting { setting, .. } => setting,
        other => panic!("expected a setting error, got {other}"),
    }
}

#[test]
fn cem_settings_are_checked_by_name() {
    let ok = CemConfig::default();
    ok.validate().unwrap();
    for (bad, name) in [
        (
            CemConfig {
                population: 0,
                ..ok
            },
            "planner.cem.population",
        ),
        (
            CemConfig {
                population: 1 << 20,
                ..ok
            },
            "planner.cem.population",
        ),
        (CemConfig { elites: 0, ..ok }, "planner.cem.elites"),
        (CemConfig { elites: 65, ..ok }, "planner.cem.elites"),
        (
            CemConfig {
                iterations: 0,
                ..ok
            },
            "planner.cem.iterations",
        ),
        (
            CemConfig {
                init_std: f64::NAN,
                ..ok
            },
            "planner.cem.init_std",
        ),
        (
            CemConfig {
                min_std: -0.1,
                ..ok
            },
            "planner.cem.min_std",
        ),
        (CemConfig { min_std: 0.9, ..ok }, "planner.cem.min_std"),
    ] {
        assert_eq!(setting(bad.validate().unwrap_err()), name, "{bad:?}");
    }
    // Through the one resolve, an override is named by its flag.
    let (_, phi, rho) = sawyer();
    let typed = Overrides::none()
        .set("planner.cem.population", Some(0usize), |n| {
            format!("--population {n}")
        })
        .unwrap();
    let e = PlannerConfig::resolve(PlannerPreset::Cem, &rho.spec, &typed).unwrap_err();
    assert!(e.to_string().contains("--population 0"), "{e}");
    // Population × horizon × action width is bounded before anything is reserved.
    let long = Overrides::none()
        .set("planner.horizon", Some(1usize << 11), |h| {
            format!("--horizon {h}")
        })
        .unwrap()
        .set("planner.n_sequences", Some(1usize), |n| {
            format!("--n-sequences {n}")
        })
        .unwrap()
        .set("planner.cem.population", Some(1usize << 14), |n| {
            format!("--population {n}")
        })
        .unwrap();
    let config = PlannerConfig::resolve(PlannerPreset::Cem, &rho.spec, &long).unwrap();
    let e = PlanDistPolicy::new(config, phi, rho).unwrap_err();
    assert!(e.to_string().contains("MAX_PLAN_ENTRIES"), "{e}");
}

#[test]
fn cem_refuses_a_discrete_rho_and_plans_in_the_box_under_a_seed() {
    let (id, phi, rho) = sawyer();
    let config = PlannerConfig::resolve(PlannerPreset::Cem, &rho.spec, &Overrides::none()).unwrap();
    assert_eq!(config.cem, Some(CemConfig::default()));
    let mut env = id.make().unwrap();
    let mut rng = Rng::seed_from_u64(5);
    let obs = env.reset(&mut rng);
    let goal = env.sample_goal(&mut rng);
    let decide = |seed: u64| {
        let mut policy = PlanDistPolicy::new(config, phi.clone(), rho.clone()).unwrap();
        policy
            .start_episode(&EpisodeStart {
                goal: Some(&goal),
                max_steps: None,
            })
            .unwrap();
        let mut rng = Rng::seed_from_u64(seed);
        (0..3)
            .map(|_| match policy.act(&obs, &mut rng).unwrap() {
                SpaceSample::Continuous(a) => a,
                other => panic!("a Box action, not {other:?}"),
            })
            .collect::<Vec<_>>()
    };
    let (a, b, c) = (decide(1), decide(1), decide(2));
    assert_eq!(a, b, "the same seed plans the same actions");
    assert_ne!(a, c, "another seed draws other sequences");
    for action in &a {
        assert_eq!(action.len(), 3);
        assert!(
            action.iter().all(|v| (-1.0..=1.0).contains(v)),
            "{action:?}"
        );
    }

    // A ρ over one-hot actions is Algorithm 1's: the CEM planner says so.
    let mut discrete = rho.clone();
    discrete.spec.action_input = mad::dynamics::ActionInput::OneHot;
    let e = PlanDistPolicy::new(config, phi, discrete).unwrap_err();
    assert!(e.to_string().contains("--planner paper"), "{e}");
}

#[test]
fn cem_reaches_sawyers_goals_in_fewer_steps_than_the_candidate_grid() {
    let (id, phi, rho) = sawyer();
    let run = |preset: PlannerPreset| {
        let planner = PlannerConfig::resolve(preset, &rho.spec, &Overrides::none()).unwrap();
        let config = PlanEvalConfig {
            planner,
            through: PlanThrough::Dynamics,
            budget: Budget::Episodes(40),
        };
        evaluate(
            &id,
            phi.clone(),
            rho.clone(),
            &config,
            None,
            3,
            None,
            |_, _| {},
        )
        .unwrap()
        .report
    };
    let (grid, cem) = (run(PlannerPreset::Paper), run(PlannerPreset::Cem));
    let rate = |r: &mad::chain::PlanReport| r.plan_dist.success_rate.unwrap();
    let length = |r: &mad::chain::PlanReport| r.plan_dist.success_length.unwrap().mean;
    assert!(
        rate(&cem) >= 0.9 && rate(&cem) >= rate(&grid) - 0.05,
        "{} {}",
        rate(&cem),
        rate(&grid)
    );
    assert!(
        length(&cem) < 0.8 * length(&grid),
        "{} {}",
        length(&cem),
        length(&grid)
    );
}

#[test]
fn dataset_guidance_seeds_cem_with_the_datas_own_sequences() {
    let (id, phi, rho) = sawyer();
    // The data φ and ρ were trained on (the same collection, seed 0).
    let mut env = id.make().unwrap();
    let mut random = RandomPolicy::new(env.spec().action_space.clone());
    let config = CollectConfig {
        n_episodes: 100,
        max_steps: None,
        seed: 0,
    };
    let data = collect(&mut env, &id.name(), &mut random, config, |_, _| {}).unwrap();
    let cem = |guide: usize, population: usize, iterations: usize| {
        let overrides = Overrides::none()
            .set("planner.cem.guide", Some(guide), |g| format!("--guide {g}"))
            .unwrap()
            .set("planner.cem.population", Some(population), |p| {
                format!("--population {p}")
            })
            .unwrap()
            .set("planner.cem.iterations", Some(iterations), |n| {
                format!("--iterations {n}")
            })
            .unwrap()
            .set("planner.cem.elites", Some(1usize), |n| {
                format!("--elites {n}")
            })
            .unwrap();
        PlannerConfig::resolve(PlannerPreset::Cem, &rho.spec, &overrides)
    };
    // Guidance needs the dataset, and leaves the mean its draw.
    let guided = cem(8, 9, 1).unwrap();
    let e = PlanDistPolicy::new(guided, phi.clone(), rho.clone()).unwrap_err();
    assert_eq!(setting(e), "planner.cem.guide");
    let e = cem(9, 9, 1).unwrap_err().to_string();
    assert!(
        e.contains("planner.cem.guide") && e.contains("below population"),
        "{e}"
    );

    let mut rng = Rng::seed_from_u64(3);
    let obs = env.reset(&mut rng);
    let goal = env.sample_goal(&mut rng);
    let first_action = |config: PlannerConfig, seed: u64| {
        let mut policy = PlanDistPolicy::with_dataset(
            config,
            phi.clone(),
            rho.clone(),
            &data,
            &mut Rng::seed_from_u64(1),
        )
        .unwrap();
        policy
            .start_episode(&EpisodeStart {
                goal: Some(&goal),
                max_steps: None,
            })
            .unwrap();
        match policy.act(&obs, &mut Rng::seed_from_u64(seed)).unwrap() {
            SpaceSample::Continuous(a) => a,
            other => panic!("a Box action, not {other:?}"),
        }
    };
    // One iteration, one elite, and only the mean and eight guided draws: the action taken
    // is the box's centre or the first action of a sequence the data recorded.
    let a = first_action(guided, 0);
    assert_eq!(
        a,
        first_action(guided, 0),
        "guidance is deterministic under its seeds"
    );
    let mad::data::Actions::Continuous { values, .. } = data.actions() else {
        panic!("Sawyer's actions are continuous")
    };
    let recorded = values.chunks(3).any(|row| row == a.as_slice());
    assert!(recorded, "{a:?} is not an action the data recorded");
}

#[test]
fn hinted_sequences_are_drawn_scored_and_forgotten() {
    use mad::planner::cem::Cem;
    use mad::planner::graph::Target;
    let (phi, mut rho, z0, goal_codes, mut rng) = sawyer_start(5);
    let horizon = 5;
    let config = |population| CemConfig {
        population,
        elites: 1,
        iterations: 1,
        warm_start: false,
        ..CemConfig::default()
    };
    // With one elite and one iteration the mean becomes the best draw: 63 random draws
    // and the box's centre give a sequence to hint.
    let mut wide = Cem::new(config(64), horizon, &rho).unwrap();
    wide.decide(&phi, &mut rho, &z0, Target::Goal(&goal_codes), &mut rng)
        .unwrap();
    let best = wide.mean().to_vec();
    assert!(
        best.iter().any(|&v| v != 0.0),
        "a random draw, not the centre, won"
    );
    // Two draws: the centre and the hint, which beat the centre among the 64 above.
    let mut narrow = Cem::new(config(2), horizon, &rho).unwrap();
    narrow.hint(&best).unwrap();
    let a = narrow
        .decide(&phi, &mut rho, &z0, Target::Goal(&goal_codes), &mut rng)
        .unwrap();
    assert_eq!(a, best[..3], "the hinted sequence is drawn and wins");
    // Forgotten after that decision: the second draw is random again.
    narrow.reset();
    let again = narrow
        .decide(&phi, &mut rho, &z0, Target::Goal(&goal_codes), &mut rng)
        .unwrap();
    assert_ne!(again, best[..3], "a hint lasts one decision");
    // Bad hints are refused by what is wrong with them.
    let e = narrow.hint(&best[..7]).unwrap_err().to_string();
    assert!(e.contains("not whole sequences"), "{e}");
    let two = [best.clone(), best.clone()].concat();
    assert_eq!(
        setting(narrow.hint(&two).unwrap_err()),
        "planner.cem.population"
    );
    let mut nan = best.clone();
    nan[4] = f32::NAN;
    let e = narrow.hint(&nan).unwrap_err().to_string();
    assert!(e.contains("value 4 is NaN"), "{e}");
    // Acting on the best draw: with 4 elites out of 8 the refitted mean's first action is
    // an average, while `act_on_best` takes the hint's own, the best-scored draw.
    let averaged = CemConfig {
        elites: 4,
        ..config(8)
    };
    let mut mean = Cem::new(averaged, horizon, &rho).unwrap();
    let mut best_of = Cem::new(
        CemConfig {
            act_on_best: Some(true),
            ..averaged
        },
        horizon,
        &rho,
    )
    .unwrap();
    let mut acts = Vec::new();
    for cem in [&mut mean, &mut best_of] {
        cem.hint(&best).unwrap();
        let a = cem
            .decide(
                &phi,
                &mut rho,
                &z0,
                Target::Goal(&goal_codes),
                &mut Rng::seed_from_u64(9),
            )
            .unwrap();
        let scores = cem.scores();
        let least = scores.iter().copied().fold(f32::INFINITY, f32::min);
        assert_eq!(scores[1], least, "the hint (draw 1) scores best of the 8");
        acts.push(a);
    }
    assert_eq!(acts[1], best[..3], "act_on_best acts on the best draw");
    assert_ne!(
        acts[0],
        best[..3],
        "the mean of 4 elites is not the hint's action"
    );
    // Off by default, and left out of the settings' JSON then.
    let json = serde_json::to_string(&CemConfig::default()).unwrap();
    assert!(!json.contains("act_on_best"), "{json}");
    let on: CemConfig =
        serde_json::from_str(&json.replace('}', r#","act_on_best":true}"#)).unwrap();
    assert_eq!(on.act_on_best, Some(true));
    // A planner without CEM has nothing to hint.
    let paper =
        PlannerConfig::resolve(PlannerPreset::Paper, &rho.spec, &Overrides::none()).unwrap();
    let mut grid = PlanDistPolicy::new(paper, phi.clone(), rho.clone()).unwrap();
    assert_eq!(setting(grid.hint(&best).unwrap_err()), "planner");
}

#[test]
fn each_score_folds_the_sequences_distances_as_documented() {
    use mad::planner::cem::{Cem, CemScore};
    use mad::planner::graph::Target;
    let (phi, mut rho, z0, goal_codes, mut rng) = sawyer_start(11);
    let (horizon, dim) = (6, 3);
    // The box's centre (the mean, draw 0, without a warm start) and three hinted sequences:
    // every draw of the decision is known.
    let hints: Vec<f32> = (0..3 * horizon * dim)
        .map(|i| ((i * 7 % 11) as f32 / 5.0 - 1.0) * 0.9)
        .collect();
    let draws = [vec![0.0; horizon * dim], hints.clone()].concat();
    // Each draw's d̂ to the goal at each of its H + 1 codes, rolled out one draw at a time.
    let target = Target::Goal(&goal_codes);
    let distances: Vec<Vec<f32>> = draws
        .chunks(horizon * dim)
        .map(|seq| {
            let mut z = z0.clone();
            let mut d = vec![target.distance(&phi, z.row(0))];
            for a in seq.chunks(dim) {
                let a = Matrix::from_vec(1, dim, a.to_vec());
                z = rho.step_actions(&z, &a).unwrap().clone();
                d.push(target.distance(&phi, z.row(0)));
            }
            d
        })
        .collect();
    let mut by_kind = Vec::new();
    for (score, fold) in [
        (
            CemScore::Sum,
            (|d: &[f32]| d.iter().sum::<f32>()) as fn(&[f32]) -> f32,
        ),
        (CemScore::Least, |d: &[f32]| {
            d.iter().copied().fold(f32::INFINITY, f32::min)
        }),
        (CemScore::Last, |d: &[f32]| *d.last().unwrap()),
    ] {
        let config = CemConfig {
            population: 4,
            elites: 1,
            iterations: 1,
            warm_start: false,
            score: Some(score),
            ..CemConfig::default()
        };
        let mut cem = Cem::new(config, horizon, &rho).unwrap();
        cem.hint(&hints).unwrap();
        cem.decide(&phi, &mut rho, &z0, target, &mut rng).unwrap();
        for (n, d) in distances.iter().enumerate() {
            let (got, want) = (cem.scores()[n], fold(d));
            assert!(
                (got - want).abs() <= 1e-4 * want.abs().max(1.0),
                "{score:?}, draw {n}: scored {got}, its distances fold to {want}"
            );
        }
        by_kind.push(cem.scores().to_vec());
    }
    assert!(
        by_kind[0] != by_kind[1] && by_kind[1] != by_kind[2],
        "the three scores differ: {by_kind:?}"
    );
    // Algorithm 1's sum by default, left out of the JSON then; the others by name.
    let json = serde_json::to_string(&CemConfig::default()).unwrap();
    assert!(!json.contains("score"), "{json}");
    let least: CemConfig =
        serde_json::from_str(&json.replace('}', r#","score":"least"}"#)).unwrap();
    assert_eq!(least.score, Some(CemScore::Least));
    let e = serde_json::from_str::<CemConfig>(&json.replace('}', r#","score":"mean"}"#))
        .unwrap_err()
        .to_string();
    assert!(e.contains("unknown variant `mean`"), "{e}");
}
