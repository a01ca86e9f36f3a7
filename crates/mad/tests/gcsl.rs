//! The offline baselines: GCSL-TVP learns to reach goals on a small grid from random data,
//! a killed run resumes bit-identically, continuous actions are relabelled to their grid,
//! and bad settings or data are refused.

use mad::agents::gcsl::{
    train, Acting, ActionHead, GcslConfig, GcslPolicy, GoalSampling, HorizonEncoding, InputScaling,
    Preset, Variant,
};
use mad::data::collect::{collect, CollectConfig};
use mad::data::Dataset;
use mad::envs::{make, Env, EnvId, GridMap, GridWorld, SpaceSample, TimeLimit};
use mad::eval::{evaluate, Budget, NamedPolicy};
use mad::policy::{EpisodeStart, Policy, RandomPolicy};
use mad::run::checkpoint::SavedCheckpoint;
use mad::run::{Existing, RunDir};
use mad::seed::{stream, Stream};
use std::path::PathBuf;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir()
        .join(format!("mad-gcsl-test-{}", std::process::id()))
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Random-policy data on an open 8×8 grid map, and its id.
fn grid() -> (EnvId, Dataset) {
    // A directory per call: the tests run in parallel.
    static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = tmp(&format!("map-{n}"));
    let path = dir.join("open8.txt");
    std::fs::write(&path, "........\n".repeat(8)).unwrap();
    let id: EnvId = format!("grid:{}", path.display()).parse().unwrap();
    let map = GridMap::from_file(&path).unwrap();
    let mut env = TimeLimit::with_limit(GridWorld::from_map(id.name(), map), 60);
    let mut random = RandomPolicy::new(env.spec().action_space.clone());
    let config = CollectConfig {
        n_episodes: 60,
        max_steps: None,
        seed: 0,
    };
    let data = collect(&mut env, &id.name(), &mut random, config, |_, _| {}).unwrap();
    (id, data)
}

fn config(variant: Variant, steps: usize) -> GcslConfig {
    let mut c = GcslConfig::preset(Preset::Quick, variant);
    c.schedule.steps = steps;
    c.schedule.log_every = 100;
    c.schedule.checkpoint_every = Some(500);
    c.acting = Acting::Greedy;
    c
}

#[test]
fn gcsl_tvp_learns_to_reach_goals_on_a_grid() {
    let (id, data) = grid();
    let out = tmp("tvp");
    let summary = train(
        &data,
        &config(Variant::Tvp, 3000),
        0,
        RunDir::fresh(&out).unwrap(),
        |_, _| {},
    )
    .unwrap();
    // Random-walk data leaves much of each action unexplained: the loss stays near
    // ln 4, yet the most likely action leads to the goal.
    assert!(
        summary.final_loss < 4f64.ln(),
        "loss {}",
        summary.final_loss
    );
    let mut learned = GcslPolicy::load(&out).unwrap();
    assert_eq!(learned.name(), "gcsl-tvp");
    let mut env = id.make().unwrap();
    let mut random = RandomPolicy::new(env.spec().action_space.clone());
    let mut policies = [
        NamedPolicy {
            label: "tvp".into(),
            policy: &mut learned,
        },
        NamedPolicy {
            label: "random".into(),
            policy: &mut random,
        },
    ];
    let results = evaluate(
        &mut env,
        &id,
        &mut policies,
        Budget::Episodes(100),
        1,
        |_, _| {},
    )
    .unwrap();
    let (tvp, random) = (&results[0].summary, &results[1].summary);
    let (a, b) = (tvp.success_rate.unwrap(), random.success_rate.unwrap());
    assert!(a > 0.6 && a > b + 0.3, "GCSL-TVP {a}, random {b}");
}

#[test]
fn a_killed_gcsl_run_resumes_bit_identically() {
    let (_, data) = grid();
    let c = config(Variant::Gcsl, 1200);
    let straight = tmp("straight");
    train(&data, &c, 3, RunDir::fresh(&straight).unwrap(), |_, _| {}).unwrap();
    let resumed = tmp("resumed");
    let killed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        train(&data, &c, 3, RunDir::fresh(&resumed).unwrap(), |step, _| {
            if step == 800 {
                panic!("killed")
            }
        })
    }));
    assert!(killed.is_err());
    assert!(SavedCheckpoint::latest(&resumed)
        .unwrap()
        .unwrap()
        .dir()
        .ends_with("step-00000500"));
    let summary = train(
        &data,
        &c,
        3,
        RunDir::open(&resumed, Existing::Resume).unwrap(),
        |_, _| {},
    )
    .unwrap();
    assert_eq!(summary.resumed_from, 500);
    for f in ["weights.safetensors", "metrics.csv", "gcsl.json"] {
        assert_eq!(
            std::fs::read(straight.join(f)).unwrap(),
            std::fs::read(resumed.join(f)).unwrap(),
            "{f}"
        );
    }
}

#[test]
fn continuous_actions_are_relabelled_to_their_grid_and_thermometers_work() {
    let mut env = make("Pendulum-v0").unwrap();
    let mut random = RandomPolicy::new(env.spec().action_space.clone());
    let cc = CollectConfig {
        n_episodes: 3,
        max_steps: Some(40),
        seed: 0,
    };
    let data = collect(&mut env, "Pendulum-v0", &mut random, cc, |_, _| {}).unwrap();
    let mut c = config(Variant::Tvp, 200);
    c.horizon = HorizonEncoding::Thermometer { bins: 8 };
    c.acting = Acting::Sample;
    let out = tmp("pendulum");
    let summary = train(&data, &c, 0, RunDir::fresh(&out).unwrap(), |_, _| {}).unwrap();
    let spec = summary.policy.spec();
    let grid = spec.actions.as_ref().expect("a continuous action grid");
    assert_eq!(grid.len(), 41);
    assert_eq!((grid[0][0], grid[20][0], grid[40][0]), (-2.0, 0.0, 2.0));
    assert_eq!(spec.network.sizes[0], 3 + 3 + 8);
    // Regression: a grid too large for the policy's outputs was refused naming ρ's
    // `planning_bins`, a setting GCSL does not have.
    let mut big = config(Variant::Gcsl, 10);
    big.action_bins = 5000;
    let e = train(
        &data,
        &big,
        0,
        RunDir::fresh(&tmp("pendulum-bins")).unwrap(),
        |_, _| {},
    )
    .unwrap_err();
    assert!(
        matches!(&e, mad::MadError::InvalidSetting { setting, .. } if setting == "action_bins"),
        "{e}"
    );
    let mut policy = GcslPolicy::load(&out).unwrap();
    let goal = [1.0f32, 0.0, 0.0];
    policy
        .start_episode(&EpisodeStart {
            goal: Some(&goal),
            max_steps: Some(200),
        })
        .unwrap();
    let mut rng = stream(0, Stream::Policy);
    let obs = env.reset(&mut stream(0, Stream::Env));
    for _ in 0..20 {
        let SpaceSample::Continuous(a) = policy.act(&obs, &mut rng).unwrap() else {
            panic!("continuous actions")
        };
        assert!(grid.contains(&a), "{a:?}");
    }
    // Wrong widths and a missing goal are errors, not panics.
    assert!(policy.act(&[0.0; 2], &mut rng).is_err());
    let e = policy
        .start_episode(&EpisodeStart {
            goal: None,
            max_steps: None,
        })
        .unwrap_err();
    assert!(e.to_string().contains("no goal"), "{e}");
}

#[test]
fn bad_settings_and_data_are_refused() {
    let (_, data) = grid();
    let mut c = config(Variant::Gcsl, 10);
    c.action_bins = 1;
    assert!(c
        .validate()
        .unwrap_err()
        .to_string()
        .contains("action_bins"));
    let mut c = config(Variant::Tvp, 10);
    c.horizon_scale = Some(0);
    assert!(c
        .validate()
        .unwrap_err()
        .to_string()
        .contains("horizon_scale"));
    let mut c = config(Variant::Tvp, 10);
    c.horizon = HorizonEncoding::Thermometer { bins: 0 };
    assert!(c
        .validate()
        .unwrap_err()
        .to_string()
        .contains("horizon.bins"));
    let mut c = config(Variant::Gcsl, 10);
    c.schedule.threads = 2;
    assert!(c
        .validate()
        .unwrap_err()
        .to_string()
        .contains("schedule.threads"));

    // A dataset without trajectories.
    let empty = Dataset::new(data.meta.clone());
    let e = train(
        &empty,
        &config(Variant::Gcsl, 10),
        0,
        RunDir::fresh(&tmp("empty")).unwrap(),
        |_, _| {},
    )
    .unwrap_err();
    assert!(e.to_string().contains("no transitions"), "{e}");
    let e = GcslPolicy::load(&tmp("nothing").join("x")).unwrap_err();
    assert!(matches!(e, mad::MadError::NoModel { .. }), "{e}");
}

/// Regressions: a spec listing a layer 10¹¹ wide aborted the loader (the network was built
/// before its weights were read); a policy of another env reached the env's panic on an
/// action outside its space (`action Discrete(4) is not in Discrete(3)`), or ran silently.
#[test]
fn a_huge_spec_and_another_env_are_errors_not_aborts_or_panics() {
    let (id, data) = grid();
    let out = tmp("huge");
    train(
        &data,
        &config(Variant::Gcsl, 20),
        0,
        RunDir::fresh(&out).unwrap(),
        |_, _| {},
    )
    .unwrap();

    // Evaluated on an env of three actions (the grid has four), or of another id.
    for other in ["Acrobot-v1", "GridWorld-v0"] {
        let mut policy = GcslPolicy::load(&out).unwrap();
        let other: EnvId = other.parse().unwrap();
        let mut env = other.make().unwrap();
        let mut named = [NamedPolicy {
            label: "gcsl".into(),
            policy: &mut policy,
        }];
        let e = evaluate(
            &mut env,
            &other,
            &mut named,
            Budget::Episodes(1),
            0,
            |_, _| {},
        )
        .unwrap_err();
        assert!(matches!(e, mad::MadError::Mismatch { .. }), "{e}");
        assert!(e.to_string().contains(&id.name()), "{e}");
    }

    let spec = out.join("gcsl.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&spec).unwrap()).unwrap();
    v["network"]["sizes"][1] = serde_json::Value::from(100_000_000_000u64);
    std::fs::write(&spec, v.to_string()).unwrap();
    let e = GcslPolicy::load(&out).unwrap_err().to_string();
    assert!(e.contains("shape"), "{e}");
}

/// Regression: sizes that decide an allocation had no upper bound (a batch of 10¹² rows
/// was allocated, and aborted).
#[test]
fn sizes_above_their_bounds_are_refused_naming_the_setting() {
    let mut c = config(Variant::Gcsl, 10);
    c.batch_size = 1_000_000_000_000;
    let e = c.validate().unwrap_err().to_string();
    assert!(
        e.contains("`batch_size`") && e.contains("mad::limits"),
        "{e}"
    );
    let mut c = config(Variant::Gcsl, 10);
    c.hidden = vec![100_000_000_000];
    let e = c.validate().unwrap_err().to_string();
    assert!(e.contains("`hidden`"), "{e}");
}

/// Pendulum driven by a fixed feedback law, a = clip(θ̇ / 4, −2, 2), for the Gaussian head.
struct Feedback;

impl Policy for Feedback {
    fn name(&self) -> String {
        "feedback".into()
    }
    fn act(&mut self, obs: &[f32], _rng: &mut mad::envs::Rng) -> mad::Result<SpaceSample> {
        Ok(SpaceSample::Continuous(vec![
            (obs[2] / 4.0).clamp(-2.0, 2.0)
        ]))
    }
}

/// OGBench's GCBC settings (a Gaussian head on raw actions and inputs, future goals) learn
/// a deterministic law far below the actions' own spread, act with its mean inside the
/// box (or a draw around it), reload to the same actions, and refuse a discrete space.
#[test]
fn a_gaussian_head_regresses_raw_actions_and_acts_in_the_box() {
    let mut env = make("Pendulum-v0").unwrap();
    let cc = CollectConfig {
        n_episodes: 6,
        max_steps: Some(50),
        seed: 1,
    };
    let data = collect(&mut env, "Pendulum-v0", &mut Feedback, cc, |_, _| {}).unwrap();
    let mut c = GcslConfig::preset(Preset::Ogbench, Variant::Gcsl);
    assert_eq!(
        (c.head, c.goals, c.inputs, c.batch_size, c.hidden.clone()),
        (
            ActionHead::Gaussian,
            GoalSampling::Future,
            InputScaling::None,
            1024,
            vec![512, 512, 512]
        )
    );
    c.hidden = vec![64, 64];
    c.batch_size = 128;
    c.schedule.steps = 1500;
    c.schedule.log_every = 100;
    c.schedule.checkpoint_every = None;
    let out = tmp("gaussian");
    let summary = train(&data, &c, 0, RunDir::fresh(&out).unwrap(), |_, _| {}).unwrap();
    // The actions' spread: ½ Var(a), the loss of the best constant.
    let actions: Vec<f32> = match data.actions() {
        mad::data::Actions::Continuous { values, .. } => data
            .trajectories()
            .flat_map(|t| (0..t.len()).map(move |i| values[t.first_row + i]))
            .collect(),
        _ => unreachable!(),
    };
    let mean = actions.iter().sum::<f32>() / actions.len() as f32;
    let spread =
        0.5 * actions.iter().map(|a| (a - mean).powi(2)).sum::<f32>() / actions.len() as f32;
    assert!(spread > 0.05, "the law must vary: {spread}");
    assert!(
        summary.final_loss < 0.1 * f64::from(spread),
        "loss {} against the best constant's {spread}",
        summary.final_loss
    );
    let spec = summary.policy.spec();
    assert_eq!(spec.head, ActionHead::Gaussian);
    assert_eq!(spec.action_box, Some([vec![-2.0], vec![2.0]]));
    assert!(spec.actions.is_none());
    assert_eq!(
        (spec.input_low.clone(), spec.input_range.clone()),
        (vec![0.0; 3], vec![1.0; 3])
    );
    let metrics = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    assert!(
        metrics.lines().nth(1).unwrap().ends_with(','),
        "no accuracy for a Gaussian head: {metrics}"
    );

    // Greedy: the mean, near the law on a state of the data, identical after a reload.
    let mut policy = summary.policy.clone();
    let mut loaded = GcslPolicy::load(&out).unwrap();
    let traj = data.trajectory(0);
    let goal = traj.observation(traj.len()).to_vec();
    let start = EpisodeStart {
        goal: Some(&goal),
        max_steps: Some(200),
    };
    policy.start_episode(&start).unwrap();
    loaded.start_episode(&start).unwrap();
    let mut rng = stream(0, Stream::Policy);
    let mut errors = Vec::new();
    for t in 0..traj.len() {
        let obs = traj.observation(t);
        let (SpaceSample::Continuous(a), SpaceSample::Continuous(b)) = (
            policy.act(obs, &mut rng).unwrap(),
            loaded.act(obs, &mut rng).unwrap(),
        ) else {
            panic!("continuous actions")
        };
        assert_eq!(a, b);
        assert!((-2.0..=2.0).contains(&a[0]), "{a:?}");
        errors.push((a[0] - (obs[2] / 4.0).clamp(-2.0, 2.0)).abs());
    }
    let mean_error = errors.iter().sum::<f32>() / errors.len() as f32;
    assert!(mean_error < 0.15, "mean |μ − a| = {mean_error}");
    // Sampling draws around the mean, still inside the box.
    policy.set_acting(Acting::Sample);
    let obs = traj.observation(0);
    let draws: Vec<f32> = (0..200)
        .map(|_| match policy.act(obs, &mut rng).unwrap() {
            SpaceSample::Continuous(a) => a[0],
            SpaceSample::Discrete(_) => unreachable!(),
        })
        .collect();
    assert!(draws.iter().all(|a| (-2.0..=2.0).contains(a)));
    assert!(
        draws.windows(2).any(|w| w[0] != w[1]),
        "a draw, not the mean"
    );

    // Regression: the three settings were skipped when at their defaults, so an override
    // naming one over a preset at its default was refused as an unknown field, and one
    // setting the default back was refused on reading back.
    for (preset, head) in [(Preset::Paper, "gaussian"), (Preset::Ogbench, "grid")] {
        let o = mad::settings::Overrides::none()
            .object(
                serde_json::json!({"head": head, "goals": "pairs", "inputs": "min_max"}),
                "a test",
            )
            .unwrap();
        let c = GcslConfig::resolve(preset, &o).unwrap();
        assert_eq!(c.head.to_string(), head);
        assert_eq!(
            (c.goals, c.inputs),
            (GoalSampling::Pairs, InputScaling::MinMax)
        );
    }

    // A discrete space has no Gaussian head.
    let (_, grid_data) = grid();
    let mut g = config(Variant::Gcsl, 10);
    g.head = ActionHead::Gaussian;
    let e = train(
        &grid_data,
        &g,
        0,
        RunDir::fresh(&tmp("gaussian-grid")).unwrap(),
        |_, _| {},
    )
    .unwrap_err();
    assert!(
        matches!(&e, mad::MadError::InvalidSetting { setting, .. } if setting == "head"),
        "{e}"
    );
}
