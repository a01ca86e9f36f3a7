//! The env checker over every env, and the behaviour of the registry, wrappers and grids.

use mad_envs::discretize::{PENDULUM_DEFAULT_BINS, SAWYER_DEFAULT_BINS};
use mad_envs::grid::coordinate_l1;
use mad_envs::grid_v1::{self, GridWorldV1};
use mad_envs::oracle::GroundTruth;
use mad_envs::sawyer::{AUTHORS_SUCCESS_THRESHOLD, SUCCESS_THRESHOLD};
use mad_envs::{
    check_env, make, Action, Discretized, Env, EnvError, EnvId, GoalEnv, GridWorld, KeyDoor, Rng,
    SawyerReachXyz, Space,
};
use rand::SeedableRng;
use std::io::Write;

#[test]
fn env_checker_passes_for_every_builtin_env() {
    for id in EnvId::BUILTIN {
        // The raw env: the checker replays steps, which would advance a time limit.
        let mut env = id.make().unwrap().into_inner();
        check_env(&mut env, 3, 2000).unwrap_or_else(|e| panic!("{e}"));
    }
}

#[test]
fn env_checker_passes_for_discretized_and_map_envs() {
    let mut pendulum = Discretized::new(
        make("Pendulum-v1").unwrap().into_inner(),
        PENDULUM_DEFAULT_BINS,
    )
    .unwrap();
    check_env(&mut pendulum, 1, 500).unwrap();
    let mut sawyer = Discretized::new(
        make("SawyerReachXYZ-v0").unwrap().into_inner(),
        SAWYER_DEFAULT_BINS,
    )
    .unwrap();
    assert_eq!(sawyer.spec().action_space, Space::Discrete { n: 125 });
    check_env(&mut sawyer, 1, 500).unwrap();
    let dir = tempdir();
    let path = dir.join("rooms.txt");
    std::fs::write(&path, "#####\n#..##\n#...#\n#####\n").unwrap();
    let mut grid = make(&format!("grid:{}", path.display()))
        .unwrap()
        .into_inner();
    check_env(&mut grid, 1, 500).unwrap();
}

#[test]
fn env_checker_catches_a_nondeterministic_env() {
    /// A broken env whose step depends on a hidden counter.
    struct Drifting {
        spec: mad_envs::EnvSpec,
        calls: u32,
    }
    impl Env for Drifting {
        fn spec(&self) -> &mad_envs::EnvSpec {
            &self.spec
        }
        fn reset(&mut self, _rng: &mut Rng) -> Vec<f32> {
            vec![0.0]
        }
        fn step(&mut self, _a: Action<'_>) -> mad_envs::Step {
            self.calls += 1;
            mad_envs::Step {
                obs: vec![0.0],
                reward: f64::from(self.calls),
                terminated: false,
                truncated: false,
            }
        }
        fn state(&self) -> Vec<f64> {
            vec![0.0]
        }
        fn set_state(&mut self, _s: &[f64]) -> Result<(), EnvError> {
            Ok(())
        }
        fn observe(&self) -> Vec<f32> {
            vec![0.0]
        }
    }
    let mut env = Drifting {
        spec: mad_envs::EnvSpec {
            id: "Drifting".into(),
            observation_space: Space::box1(vec![-1.0], vec![1.0]),
            action_space: Space::Discrete { n: 2 },
            max_episode_steps: None,
            action_bins: None,
        },
        calls: 0,
    };
    let err = check_env(&mut env, 0, 10).unwrap_err();
    assert_eq!(err.check, "step determinism");
}

#[test]
fn unknown_id_lists_the_valid_ones() {
    let err = make_err("MountainCar-v9");
    assert!(
        err.contains("unknown environment id `MountainCar-v9`"),
        "{err}"
    );
    for id in EnvId::BUILTIN {
        assert!(err.contains(&id.name()), "{err} lacks {id}");
    }
    assert!(err.contains("grid:PATH"));
}

#[test]
fn ids_round_trip_through_their_names() {
    for id in EnvId::BUILTIN {
        assert_eq!(id.name().parse::<EnvId>().unwrap(), id);
        assert_eq!(id.make().unwrap().spec().id, id.name());
    }
}

#[test]
fn time_limit_truncates_on_the_last_step_independently_of_termination() {
    let mut env = make("Pendulum-v1").unwrap();
    env.reset(&mut Rng::seed_from_u64(0));
    for t in 0..200 {
        let step = env.step(Action::Continuous(&[0.0]));
        assert_eq!(step.truncated, t == 199, "step {t}");
        assert!(!step.terminated);
    }
    // MountainCar started at the goal's edge terminates and truncates on one step.
    let mut car = make("MountainCar-v0").unwrap();
    car.set_state(&[0.499, 0.02]).unwrap();
    car.set_elapsed_steps(199);
    let step = car.step(Action::Discrete(2));
    assert!(step.terminated && step.truncated);
}

#[test]
#[should_panic(expected = "step() called before reset()")]
fn stepping_before_reset_is_a_bug() {
    let mut env = make("CartPole-v1").unwrap();
    env.step(Action::Discrete(0));
}

#[test]
fn paper_goals_are_the_papers() {
    let goal = |id: &str| make(id).unwrap().fixed_goal().unwrap();
    assert_eq!(goal("MountainCar-v0"), vec![0.504_278_65, 0.027_129_02]);
    assert_eq!(goal("CartPole-v0"), vec![0.0; 4]);
    assert_eq!(
        goal("Acrobot-v1"),
        vec![-0.9661, 0.2581, 0.8875, 0.4607, -1.8354, -5.0]
    );
    assert_eq!(goal("Pendulum-v0"), vec![1.0, 0.0, 0.0]);
    assert!(make("GridWorld-v0").unwrap().fixed_goal().is_none());
}

#[test]
fn goal_interface_on_multi_goal_envs() {
    let mut rng = Rng::seed_from_u64(5);
    let grid = GridWorld::paper();
    let goal = grid.sample_goal(&mut rng);
    assert!(grid.spec().observation_space.contains(&goal));
    assert!(grid.is_success(&goal, &goal));
    assert_eq!(grid.compute_reward(&goal, &goal), 0.0);
    assert_eq!(grid.compute_reward(&[0.0, 0.0], &[1.0, 0.0]), -1.0);

    let sawyer = SawyerReachXyz::new();
    let g = sawyer.sample_goal(&mut rng);
    assert!(sawyer.spec().observation_space.contains(&g));
    let near = [g[0] + 0.05, g[1], g[2]];
    assert!(sawyer.is_success(&near, &g));
    assert!(!sawyer.is_success(&[g[0] + 0.07, g[1], g[2]], &g));
    assert!((sawyer.compute_reward(&near, &g) + 0.05).abs() < 1e-6);
}

#[test]
fn sawyer_moves_by_scaled_clipped_actions_inside_the_box() {
    let mut env = SawyerReachXyz::new();
    env.reset(&mut Rng::seed_from_u64(0));
    let step = env.step(Action::Continuous(&[5.0, -0.5, 0.0]));
    // x: +1 (clipped) * 0.02; y: -0.5 * 0.02.
    assert!((step.obs[0] - 0.02).abs() < 1e-7);
    assert!((step.obs[1] - 0.59).abs() < 1e-7);
    for _ in 0..100 {
        env.step(Action::Continuous(&[1.0, 1.0, 1.0]));
    }
    assert_eq!(env.observe(), vec![0.2, 0.75, 0.3]);
}

#[test]
fn discretization_covers_the_box_and_rejects_bad_settings() {
    let env = Discretized::new(make("Pendulum-v1").unwrap(), 5).unwrap();
    let torques: Vec<f32> = (0..5).map(|a| env.continuous_action(a)[0]).collect();
    assert_eq!(torques, vec![-2.0, -1.0, 0.0, 1.0, 2.0]);
    let sawyer = Discretized::new(SawyerReachXyz::new(), 5).unwrap();
    assert_eq!(sawyer.continuous_action(0), &[-1.0, -1.0, -1.0]);
    assert_eq!(sawyer.continuous_action(124), &[1.0, 1.0, 1.0]);
    // The first dimension varies slowest.
    assert_eq!(sawyer.continuous_action(25), &[-0.5, -1.0, -1.0]);
    assert!(Discretized::new(make("Pendulum-v1").unwrap(), 1).is_err());
    let err = Discretized::new(make("CartPole-v1").unwrap(), 5)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("already has a discrete action space"), "{err}");
}

#[test]
fn key_door_needs_the_key_to_pass_the_door() {
    let mut env = KeyDoor::new();
    let ((kx, ky), (dx, dy)) = env.key_and_door();
    // Walk right towards the door without the key: blocked in front of it.
    env.set_state(&[(dx - 1) as f64, dy as f64, 0.0]).unwrap();
    let step = env.step(Action::Discrete(1));
    assert_eq!(step.obs, vec![(dx - 1) as f32, dy as f32, 0.0]);
    // Step onto the key: picked up.
    env.set_state(&[(kx - 1) as f64, ky as f64, 0.0]).unwrap();
    let step = env.step(Action::Discrete(1));
    assert_eq!(step.obs, vec![kx as f32, ky as f32, 1.0]);
    // With the key the door opens.
    env.set_state(&[(dx - 1) as f64, dy as f64, 1.0]).unwrap();
    assert_eq!(
        env.step(Action::Discrete(1)).obs,
        vec![dx as f32, dy as f32, 1.0]
    );
    // Right-room states are only reachable with the key.
    assert!(env.reachable_states().iter().all(|s| s.x < dx || s.has_key));
    assert!(env
        .set_state(&[0.0, 0.0, 0.0])
        .unwrap_err()
        .to_string()
        .contains("wall"));
    assert!(env
        .set_state(&[1.0, 1.0, 0.5])
        .unwrap_err()
        .to_string()
        .contains("has_key"));
}

#[test]
fn grid_set_state_rejects_invalid_cells() {
    let mut env = GridWorld::paper();
    for (bad, what) in [
        (vec![40.0, 0.0], "x = 40"),
        (vec![0.5, 0.0], "x = 0.5"),
        (vec![f64::NAN, 0.0], "NaN"),
        (vec![1.0], "expected 2 components"),
    ] {
        let err = env.set_state(&bad).unwrap_err().to_string();
        assert!(err.contains(what), "{err}");
    }
}

/// The error message of a `make` that must fail.
fn make_err(id: &str) -> String {
    match make(id) {
        Ok(_) => panic!("make({id}) unexpectedly succeeded"),
        Err(e) => e.to_string(),
    }
}

fn tempdir() -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("mad-envs-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn malformed_maps_name_line_and_column() {
    let dir = tempdir();
    for (name, text, want) in [
        ("ragged", "####\n#..#\n#.#\n####\n", "line 3, column 4"),
        (
            "unknown",
            "####\n#.x#\n####\n",
            "line 2, column 3: unknown character 'x'",
        ),
        ("walls", "###\n###\n", "no free cell"),
        ("empty", "\n\n", "the map is empty"),
    ] {
        let path = dir.join(format!("{name}.txt"));
        std::fs::File::create(&path)
            .unwrap()
            .write_all(text.as_bytes())
            .unwrap();
        let err = make_err(&format!("grid:{}", path.display()));
        assert!(err.contains(want), "{name}: {err}");
        assert!(err.contains(&path.display().to_string()), "{name}: {err}");
    }
    let err = make_err("grid:/definitely/not/here.txt");
    assert!(
        err.contains("cannot read grid map `/definitely/not/here.txt`"),
        "{err}"
    );
    assert!(make_err("grid:").contains("needs a map path"));
}

#[test]
fn a_map_file_gives_its_cells_and_walls() {
    let dir = tempdir();
    let path = dir.join("corridor.txt");
    std::fs::write(&path, "#####\r\n#...#\r\n#####\r\n\r\n").unwrap();
    let mut env = make(&format!("grid:{}", path.display())).unwrap();
    env.set_state(&[1.0, 1.0]).unwrap();
    assert_eq!(
        env.step(Action::Discrete(0)).obs,
        vec![1.0, 1.0],
        "wall above"
    );
    assert_eq!(env.step(Action::Discrete(1)).obs, vec![2.0, 1.0]);
    let mut rng = Rng::seed_from_u64(0);
    for _ in 0..50 {
        let obs = env.reset(&mut rng);
        assert_eq!(obs[1], 1.0);
        assert!((1.0..=3.0).contains(&obs[0]));
    }
}

#[test]
fn grid_v1_has_the_authors_spaces_and_limit() {
    let env = make("GridWorld-v1").unwrap();
    let spec = env.spec();
    assert_eq!(spec.id, "GridWorld-v1");
    assert_eq!(
        spec.observation_space,
        Space::box1(vec![-10.0, -10.0], vec![10.0, 10.0])
    );
    assert_eq!(spec.action_space, Space::Discrete { n: 5 });
    assert_eq!(spec.max_episode_steps, Some(50));
    assert!(env.fixed_goal().is_none());
    assert_eq!("GridWorld-v1".parse::<EnvId>().unwrap(), EnvId::GridWorldV1);
    let mut raw = GridWorldV1::new();
    check_env(&mut raw, 7, 3000).unwrap_or_else(|e| panic!("{e}"));
}

#[test]
fn grid_v1_resets_at_the_origin_whatever_the_seed() {
    let mut env = GridWorldV1::new();
    for seed in 0..20 {
        env.set_state(&[3.5, -7.0]).unwrap();
        let mut rng = Rng::seed_from_u64(seed);
        assert_eq!(env.reset(&mut rng), vec![0.0, 0.0], "seed {seed}");
        assert_eq!(env.state(), vec![0.0, 0.0]);
    }
    // The registered env truncates after 50 steps, wherever the point is.
    let mut env = make("GridWorld-v1").unwrap();
    env.reset(&mut Rng::seed_from_u64(0));
    for t in 0..50 {
        assert_eq!(env.step(Action::Discrete(t % 5)).truncated, t == 49, "{t}");
    }
}

#[test]
fn grid_v1_moves_half_a_unit_in_action_order_and_clips_at_the_boundary() {
    let mut env = GridWorldV1::new();
    env.reset(&mut Rng::seed_from_u64(0));
    // 0 up (+y), 1 right (+x), 2 down (−y), 3 left (−x), 4 stay; reward −1 each.
    for (a, want) in [
        (0, [0.0, 0.5]),
        (1, [0.5, 0.5]),
        (2, [0.5, 0.0]),
        (3, [0.0, 0.0]),
        (4, [0.0, 0.0]),
    ] {
        let step = env.step(Action::Discrete(a));
        assert_eq!(step.obs, want, "action {a}");
        assert_eq!(step.reward, -1.0);
        assert!(!step.terminated && !step.truncated);
    }
    // Pushing past a corner clips to it.
    env.set_state(&[9.5, -9.5]).unwrap();
    for _ in 0..3 {
        env.step(Action::Discrete(1));
        env.step(Action::Discrete(2));
    }
    assert_eq!(env.observe(), vec![10.0, -10.0]);
    env.set_state(&[-10.0, 10.0]).unwrap();
    assert_eq!(env.step(Action::Discrete(3)).obs, vec![-10.0, 10.0]);
    assert_eq!(env.step(Action::Discrete(0)).obs, vec![-10.0, 10.0]);
    // A long random walk stays on the lattice inside the square.
    let mut rng = Rng::seed_from_u64(3);
    env.reset(&mut rng);
    for _ in 0..5000 {
        let a = env.spec().action_space.sample(&mut rng);
        let obs = env.step(a.as_action()).obs;
        assert!(obs
            .iter()
            .all(|&v| (-10.0..=10.0).contains(&v) && (2.0 * v).fract() == 0.0));
    }
}

#[test]
fn grid_v1_goals_are_uniform_over_the_integer_points_but_the_origin() {
    let env = GridWorldV1::new();
    let mut rng = Rng::seed_from_u64(11);
    let mut counts = std::collections::HashMap::new();
    let n = 44_000;
    for _ in 0..n {
        let g = env.sample_goal(&mut rng);
        assert_eq!(g.len(), 2);
        assert!(
            g.iter()
                .all(|v| v.fract() == 0.0 && (-10.0..=10.0).contains(v)),
            "{g:?}"
        );
        assert_ne!(g, vec![0.0, 0.0]);
        *counts.entry([g[0] as i32, g[1] as i32]).or_insert(0usize) += 1;
    }
    // Every one of the 440 goals, edges and corners included, about 100 times each.
    assert_eq!(counts.len(), grid_v1::N_GOALS);
    assert!(
        counts.values().all(|&c| (50..=150).contains(&c)),
        "{counts:?}"
    );
    for corner in [[-10, -10], [10, 10], [-10, 10], [10, -10]] {
        assert!(counts.contains_key(&corner));
    }
}

#[test]
fn grid_v1_success_is_standing_exactly_on_the_goal() {
    let mut env = GridWorldV1::new();
    let goal = [1.0f32, -2.0];
    env.set_state(&[1.0, -2.0]).unwrap();
    let at = env.achieved_goal(&env.observe());
    assert_eq!(at, goal);
    assert!(env.is_success(&at, &goal));
    assert_eq!(env.compute_reward(&at, &goal), 0.0);
    for near in [[1.5, -2.0], [1.0, -1.5], [1.0 + 1e-6, -2.0]] {
        assert!(!env.is_success(&near, &goal), "{near:?}");
        assert_eq!(env.compute_reward(&near, &goal), -1.0);
    }
}

#[test]
fn grid_v1_oracle_counts_steps_on_the_lattice() {
    let t = GroundTruth::new(&EnvId::GridWorldV1).unwrap();
    assert_eq!(t.len(), 41 * 41);
    // One unit is two half-steps; corner to corner is 40 + 40 steps.
    assert_eq!(t.distance(&[0.0, 0.0], &[1.0, 0.0]), Some(2));
    assert_eq!(t.distance(&[-10.0, -10.0], &[10.0, 10.0]), Some(80));
    assert_eq!(t.distance(&[10.0, -10.0], &[-10.0, 10.0]), Some(80));
    assert_eq!(t.distance(&[0.5, -3.0], &[0.5, -3.0]), Some(0));
    // Off-lattice or outside the square: not a state.
    for off in [[0.25, 0.0], [10.5, 0.0], [0.0, -10.5], [f32::NAN, 0.0]] {
        assert_eq!(t.state_of(&off), None, "{off:?}");
        assert_eq!(t.distance(&off, &[0.0, 0.0]), None);
    }
    // The env's own stay action is a self-loop, at the origin and at a corner.
    let mut env = GridWorldV1::new();
    for p in [[0.0, 0.0], [-10.0, -10.0]] {
        env.set_state(&p).unwrap();
        let before = env.observe();
        assert_eq!(env.step(Action::Discrete(4)).obs, before);
    }
    // In the authors' units (L1 in coordinates) one step is half a unit, for every pair
    // from a few sources (the lattice has no walls).
    for source in [[0.0, 0.0], [-10.0, -10.0], [3.5, -9.0], [10.0, 0.5]] {
        let s = t.state_of(&source).unwrap();
        let d = t.distances_from(s);
        for (o, &steps) in t.observations.iter().zip(&d) {
            assert_eq!(coordinate_l1(&source, o), 0.5 * f64::from(steps), "{o:?}");
        }
    }
    // On GridWorld-v0 the same helper counts steps.
    let v0 = GroundTruth::new(&EnvId::GridWorldV0).unwrap();
    let (a, b) = ([3.0, 4.0], [10.0, 1.0]);
    assert_eq!(
        coordinate_l1(&a, &b),
        f64::from(v0.distance(&a, &b).unwrap())
    );
}

#[test]
fn grid_v1_state_round_trips() {
    let mut env = GridWorldV1::new();
    let mut rng = Rng::seed_from_u64(2);
    env.reset(&mut rng);
    for _ in 0..200 {
        let a = env.spec().action_space.sample(&mut rng);
        env.step(a.as_action());
    }
    let state = env.state();
    let obs = env.observe();
    assert_eq!(state, obs.iter().map(|&v| f64::from(v)).collect::<Vec<_>>());
    let mut other = GridWorldV1::new();
    other.set_state(&state).unwrap();
    assert_eq!(other.state(), state);
    assert_eq!(other.observe(), obs);
    other.set_state(&[-10.0, 9.5]).unwrap();
    assert_eq!(other.observe(), vec![-10.0, 9.5]);
}

#[test]
fn grid_v1_set_state_rejects_off_lattice_points() {
    let mut env = GridWorldV1::new();
    for (bad, what) in [
        (vec![10.5, 0.0], "x = 10.5 is not a lattice coordinate"),
        (vec![0.25, 0.0], "x = 0.25"),
        (vec![0.0, -11.0], "y = -11"),
        (vec![f64::NAN, 0.0], "NaN"),
        (vec![f64::INFINITY, 0.0], "inf"),
        (vec![1.0], "expected 2 components"),
    ] {
        let err = env.set_state(&bad).unwrap_err().to_string();
        assert!(err.contains(what), "{err}");
        assert!(err.contains("GridWorld-v1"), "{err}");
    }
    // A rejected state leaves the env where it was.
    assert_eq!(env.observe(), vec![0.0, 0.0]);
}

#[test]
fn sawyer_success_threshold_is_multiworlds_or_the_authors() {
    let default = SawyerReachXyz::new();
    assert_eq!(default.success_threshold(), SUCCESS_THRESHOLD);
    assert_eq!(SUCCESS_THRESHOLD, 0.06);
    assert_eq!(AUTHORS_SUCCESS_THRESHOLD, 0.01);
    let mut authors = SawyerReachXyz::with_threshold(AUTHORS_SUCCESS_THRESHOLD).unwrap();
    assert_eq!(authors.success_threshold(), 0.01);
    // Same MDP, same id: data and models carry over.
    assert_eq!(authors.spec(), default.spec());
    let g = [0.0f32, 0.6, 0.2];
    for (offset, multiworld, strict) in [
        (0.005, true, true),
        (0.02, true, false),
        (0.059, true, false),
        (0.07, false, false),
    ] {
        let achieved = [g[0] + offset, g[1], g[2]];
        assert_eq!(default.is_success(&achieved, &g), multiworld, "{offset}");
        assert_eq!(authors.is_success(&achieved, &g), strict, "{offset}");
        // The reward is dense and does not depend on the threshold.
        assert_eq!(
            authors.compute_reward(&achieved, &g),
            default.compute_reward(&achieved, &g)
        );
    }
    check_env(&mut authors, 4, 500).unwrap();
    let registered = mad_envs::TimeLimit::new(authors);
    assert_eq!(registered.spec().max_episode_steps, Some(200));
    // Regression: a radius as wide as the hand's box made every episode end at its reset
    // (`mad eval --sawyer-threshold 10` then never spent its step budget).
    for bad in [0.0, -0.01, f64::NAN, f64::INFINITY, 10.0, 0.52] {
        let err = SawyerReachXyz::with_threshold(bad)
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("a distance in metres > 0"), "{bad}: {err}");
    }
    assert!(SawyerReachXyz::with_threshold(0.5).is_ok());
}

#[test]
fn every_builtin_env_rebuilds_its_state_from_an_observation() {
    for id in EnvId::BUILTIN {
        let mut env = id.make().unwrap().into_inner();
        let mut rng = Rng::seed_from_u64(5);
        let mut obs = env.reset(&mut rng);
        for t in 0..200 {
            let state = env.state_from_observation(&obs).unwrap_or_else(|| {
                panic!("{id}: its observation determines its state, so it must rebuild it")
            });
            let mut twin = id.make().unwrap().into_inner();
            twin.reset(&mut Rng::seed_from_u64(5));
            twin.set_state(&state).unwrap();
            let action = env.spec().action_space.sample(&mut rng);
            let step = env.step(action.as_action());
            let replayed = twin.step(action.as_action());
            // Stepping from the rebuilt state gives the next observation to f32 rounding.
            for (a, b) in step.obs.iter().zip(&replayed.obs) {
                assert!(
                    (a - b).abs() <= 1e-5 * a.abs().max(1.0),
                    "{id} step {t}: {:?} vs {:?}",
                    step.obs,
                    replayed.obs
                );
            }
            assert_eq!(step.terminated, replayed.terminated, "{id} step {t}");
            obs = if step.done() {
                env.reset(&mut rng)
            } else {
                step.obs
            };
        }
    }
}

#[test]
fn sawyer_keeps_its_goal_when_rebuilt_from_an_observation() {
    let mut env = SawyerReachXyz::new();
    env.set_goal([0.1, 0.7, 0.1]);
    let state = env.state_from_observation(&[0.0, 0.6, 0.2]).unwrap();
    assert_eq!(state.len(), 6);
    assert_eq!(&state[3..], &[0.1, 0.7, 0.1]);
    // A hand outside the box is built, then refused by set_state.
    let outside = env.state_from_observation(&[1.3, 0.7, 0.5]).unwrap();
    assert!(matches!(
        env.set_state(&outside),
        Err(EnvError::InvalidState { .. })
    ));
}

#[test]
fn env_checker_catches_a_wrong_state_from_observation() {
    /// A 2-D env that rebuilds its state with the components swapped.
    struct Swapped {
        spec: mad_envs::EnvSpec,
        state: [f64; 2],
    }
    impl Env for Swapped {
        fn spec(&self) -> &mad_envs::EnvSpec {
            &self.spec
        }
        fn reset(&mut self, _rng: &mut Rng) -> Vec<f32> {
            self.state = [0.25, -0.5];
            self.observe()
        }
        fn step(&mut self, _a: Action<'_>) -> mad_envs::Step {
            mad_envs::Step {
                obs: self.observe(),
                reward: 0.0,
                terminated: false,
                truncated: false,
            }
        }
        fn state(&self) -> Vec<f64> {
            self.state.to_vec()
        }
        fn set_state(&mut self, s: &[f64]) -> Result<(), EnvError> {
            self.state = [s[0], s[1]];
            Ok(())
        }
        fn observe(&self) -> Vec<f32> {
            self.state.iter().map(|&v| v as f32).collect()
        }
        fn state_from_observation(&self, obs: &[f32]) -> Option<Vec<f64>> {
            Some(vec![f64::from(obs[1]), f64::from(obs[0])])
        }
    }
    let mut env = Swapped {
        spec: mad_envs::EnvSpec {
            id: "Swapped".into(),
            observation_space: Space::box1(vec![-1.0; 2], vec![1.0; 2]),
            action_space: Space::Discrete { n: 2 },
            max_episode_steps: None,
            action_bins: None,
        },
        state: [0.0; 2],
    };
    let err = check_env(&mut env, 0, 10).unwrap_err();
    assert_eq!(err.check, "state from observation", "{err}");
}
