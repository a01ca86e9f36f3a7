//! The authors' collectors reproduced as settings (`CollectorKind::Authors`): ε decays once
//! per action from the first warm-up step on, the updates come in one burst per episode
//! with as many updates as the episode had steps, the 200th step is stored terminal, the
//! MountainCar DQN learns from the energy gain alone, the DDPG stores its noisy action
//! unclipped and records episodes 101–200, and Acrobot-v1 runs the MountainCar collector
//! in episodes of at most 201 steps.

use mad::agents::ddpg::{Ddpg, DdpgConfig, Noise};
use mad::agents::ddqn::{Ddqn, DdqnConfig};
use mad::agents::shaping::{mountain_car_energy, ShapingConfig};
use mad::agents::{authors_collector, Algo, Behaviour, CollectorConfig, CollectorKind};
use mad::data::collect::{collect_after_warmup, CollectConfig};
use mad::data::{Actions, Dataset};
use mad::envs::{make, Action, Env, GoalEnv, Rng, TimeLimit};
use mad::policy::Policy;
use mad::seed::{stream, Stream};

/// Play one episode of `agent` on `env` by hand (act, step, observe); returns its length.
fn play(env: &mut dyn GoalEnv, agent: &mut dyn Policy, env_rng: &mut Rng, rng: &mut Rng) -> usize {
    let mut obs = env.reset(env_rng);
    let mut length = 0;
    loop {
        let action = agent.act(&obs, rng).unwrap();
        let step = env.step(action.as_action());
        agent.observe(&obs, &action, &step).unwrap();
        length += 1;
        if step.done() {
            return length;
        }
        obs = step.obs;
    }
}

/// A continuous dataset's action values, one row per dataset row.
fn continuous(data: &Dataset) -> &[f32] {
    match data.actions() {
        Actions::Continuous { values, .. } => values,
        Actions::Discrete(_) => panic!("continuous actions expected"),
    }
}

#[test]
fn epsilon_decays_once_per_action_from_the_first_warmup_step() {
    let mut env = make("CartPole-v0").unwrap();
    let config = DdqnConfig::authors_collector();
    assert_eq!(config.epsilon.decay, 0.9999);
    let mut agent = Ddqn::new(&config, &env, 3).unwrap();
    let (mut env_rng, mut rng) = (stream(3, Stream::Env), stream(3, Stream::Policy));
    let mut want = 1.0f64;
    let mut actions = 0;
    // The 40 warm-up episodes and a few learning ones: every action multiplies ε once.
    for _ in 0..45 {
        let n = play(&mut env, &mut agent, &mut env_rng, &mut rng);
        for _ in 0..n {
            want *= 0.9999;
        }
        actions += n;
        assert_eq!(agent.epsilon(), want, "after {actions} actions");
    }
    assert_eq!(agent.replay().len(), actions);
    assert!((agent.epsilon() - 0.9999f64.powi(actions as i32)).abs() < 1e-12);
}

#[test]
fn dqn_updates_come_in_one_burst_per_episode_as_long_as_the_episode() {
    let mut env = make("CartPole-v0").unwrap();
    let config = DdqnConfig::authors_collector();
    assert_eq!(config.warmup_episodes, 40);
    let mut agent = Ddqn::new(&config, &env, 1).unwrap();
    let (mut env_rng, mut rng) = (stream(1, Stream::Env), stream(1, Stream::Policy));
    let mut learning_steps = 0;
    for episode in 1..=46 {
        let before = agent.updates();
        let n = play(&mut env, &mut agent, &mut env_rng, &mut rng);
        // Utils.py: `if episode > 40: for _ in range(step): dqn.update()`.
        let want = if episode > 40 { n } else { 0 };
        assert_eq!(
            agent.updates() - before,
            want as u64,
            "episode {episode} of {n} steps"
        );
        if episode > 40 {
            learning_steps += n;
        }
    }
    assert_eq!(agent.updates(), learning_steps as u64);
}

#[test]
fn ddpg_updates_only_at_an_episode_end() {
    let mut env = make("Pendulum-v0").unwrap();
    let mut config = DdpgConfig::authors_collector();
    assert_eq!(config.warmup_episodes, 100);
    // Learn from the second episode on, to keep the test short (the first one's 200
    // transitions fill a batch of 100 drawn without replacement).
    config.warmup_episodes = 1;
    let mut agent = Ddpg::new(&config, &env, 2).unwrap();
    let (mut env_rng, mut rng) = (stream(2, Stream::Env), stream(2, Stream::Policy));
    for episode in 1..=3 {
        let mut obs = env.reset(&mut env_rng);
        for t in 1.. {
            let before = agent.updates();
            let action = agent.act(&obs, &mut rng).unwrap();
            let step = env.step(action.as_action());
            agent.observe(&obs, &action, &step).unwrap();
            let taken = agent.updates() - before;
            if !step.done() {
                assert_eq!(taken, 0, "episode {episode}, step {t}: an update inside it");
                obs = step.obs;
                continue;
            }
            assert_eq!(t, 200);
            let want = if episode > 1 { 200 } else { 0 };
            assert_eq!(taken, want, "the burst after episode {episode}");
            break;
        }
    }
    assert_eq!(agent.updates(), 400);
}

#[test]
fn the_200th_step_is_stored_terminal_and_mountain_car_learns_from_the_energy_gain_alone() {
    let mut env = make("MountainCar-v0").unwrap();
    let protocol = authors_collector("MountainCar-v0", Algo::Ddqn);
    assert_eq!(protocol.recording_after, 40);
    let mut config = DdqnConfig::authors_collector();
    config.shaping = protocol.shaping.clone();
    assert_eq!(
        config.shaping,
        Some(ShapingConfig::MountainCarEnergy { scale: 100.0 })
    );
    let mut agent = Ddqn::new(&config, &env, 0).unwrap();
    let (mut env_rng, mut rng) = (stream(0, Stream::Env), stream(0, Stream::Policy));
    let n = play(&mut env, &mut agent, &mut env_rng, &mut rng);
    assert_eq!(
        n, 200,
        "a random MountainCar episode runs to the time limit"
    );
    let buffer = agent.replay().buffer();
    for slot in 0..n {
        let t = buffer.get(slot);
        // `"terminal": terminal or step == max_steps`: the time limit does not bootstrap.
        assert_eq!(t.terminated, slot == 199, "step {}", slot + 1);
        assert!(!t.truncated, "step {}", slot + 1);
        // `"reward": fake_reward`, 100·ΔE in place of the env's −1.
        let want = 100.0 * (mountain_car_energy(t.next_obs) - mountain_car_energy(t.obs));
        assert!(
            (f64::from(t.reward) - want).abs() < 1e-6,
            "step {}",
            slot + 1
        );
    }
}

#[test]
fn the_ddpg_stores_and_records_its_noisy_action_unclipped() {
    let mut env = make("Pendulum-v0").unwrap();
    let mut config = DdpgConfig::authors_collector();
    assert_eq!(config.noise, Noise::MachinUniform);
    // A noise wider than the bounds, so that most noisy actions leave [−2, 2].
    config.noise_std = 10.0;
    config.warmup_episodes = 5;
    let mut agent = Ddpg::new(&config, &env, 4).unwrap();
    let collect = CollectConfig {
        n_episodes: 2,
        max_steps: None,
        seed: 4,
    };
    let data =
        collect_after_warmup(&mut env, "Pendulum-v0", &mut agent, collect, 0, |_, _| {}).unwrap();
    assert_eq!(agent.updates(), 0, "μ did not change while it collected");
    // Every recorded action (padding rows aside) is the stored one, μ(s) + U[0, 10).
    let values = continuous(&data);
    let recorded: Vec<(usize, f32)> = (0..data.n_trajectories())
        .flat_map(|k| data.rows(k).start..data.rows(k).end - 1)
        .map(|row| (row, values[row]))
        .collect();
    assert_eq!(recorded.len(), 400);
    let stored: Vec<(Vec<f32>, Vec<f32>)> = (0..400)
        .map(|slot| {
            let t = agent.replay().buffer().get(slot);
            let Action::Continuous(a) = t.action else {
                panic!("a continuous action")
            };
            (t.obs.to_vec(), a.to_vec())
        })
        .collect();
    let mut above = 0;
    for (slot, (&(row, a), (obs, action))) in recorded.iter().zip(&stored).enumerate() {
        assert_eq!(
            action,
            &[a],
            "slot {slot}: the replay holds the recorded action"
        );
        assert_eq!(obs.as_slice(), data.observation(row));
        let mu = agent.greedy(obs)[0];
        let noise = a - mu;
        assert!(
            (-1e-5..10.0 + 1e-5).contains(&noise),
            "slot {slot}: a {a}, μ {mu}: noise {noise} outside [0, 10)"
        );
        above += usize::from(a > 2.0);
    }
    assert!(above > 200, "{above} of 400 actions above the bound 2");

    // The paper's Gaussian noise is clipped to the bounds.
    let mut config = DdpgConfig::paper(mad::limits::MAX_ENV_STEPS);
    config.noise_std = 10.0;
    let mut agent = Ddpg::new(&config, &env, 4).unwrap();
    let mut rng = stream(4, Stream::Policy);
    let obs = env.reset(&mut stream(4, Stream::Env));
    for _ in 0..100 {
        let a = agent.explore(&obs, &mut rng)[0];
        assert!((-2.0..=2.0).contains(&a), "{a}");
    }
}

#[test]
fn the_ddpg_collector_records_episodes_101_to_200() {
    let protocol = authors_collector("Pendulum-v0", Algo::Ddpg);
    assert_eq!((protocol.recording_after, protocol.shaping), (100, None));
    let authors = CollectorConfig::authors(Behaviour::Ddpg(DdpgConfig::authors_collector()));
    let collect = |warmup: Option<usize>, n_episodes: usize| {
        let mut env = make("Pendulum-v0").unwrap();
        let config = CollectorConfig {
            warmup_episodes: warmup,
            ..authors.clone()
        };
        let (mut policy, recording_after) = config.make(&env, "Pendulum-v0", 7).unwrap();
        let collect = CollectConfig {
            n_episodes,
            max_steps: None,
            seed: 7,
        };
        let data = collect_after_warmup(
            &mut env,
            "Pendulum-v0",
            policy.as_mut(),
            collect,
            recording_after,
            |_, _| {},
        )
        .unwrap();
        (data, recording_after)
    };
    // The protocol: 100 unrecorded episodes, then the recorded ones.
    let (recorded, after) = collect(None, 3);
    assert_eq!(after, 100);
    // Every episode recorded from the first: the same agent learns from episode 101 on
    // all the same, and episodes 101–103 are the protocol's three.
    let (all, after) = collect(Some(0), 103);
    assert_eq!(after, 0);
    assert_eq!(all.n_trajectories(), 103);
    for k in 0..3 {
        let (a, b) = (recorded.trajectory(k), all.trajectory(100 + k));
        assert_eq!(a.observations, b.observations, "episode {}", 101 + k);
        assert_eq!(a.rewards, b.rewards, "episode {}", 101 + k);
    }
    assert_eq!(
        &continuous(&recorded)[recorded.rows(0)],
        &continuous(&all)[all.rows(100)]
    );
    // Episode 100 is not what the protocol recorded first.
    assert_ne!(
        recorded.trajectory(0).observations,
        all.trajectory(99).observations
    );
}

#[test]
fn acrobot_runs_the_mountain_car_collector_in_episodes_of_at_most_201_steps() {
    let protocol = authors_collector("Acrobot-v1", Algo::Ddqn);
    assert_eq!(protocol.recording_after, 40);
    assert_eq!(
        protocol.shaping,
        Some(ShapingConfig::MountainCarEnergy { scale: 100.0 })
    );
    assert_eq!(authors_collector("CartPole-v0", Algo::Ddqn).shaping, None);

    let authors = CollectorConfig::authors(Behaviour::Ddqn(DdqnConfig::authors_collector()));
    assert_eq!(authors.kind, CollectorKind::Authors);
    assert_eq!(authors.episode_limit(Some(500)), Some(201));
    assert_eq!(authors.episode_limit(Some(200)), Some(200));
    assert_eq!(authors.episode_limit(None), Some(201));
    let paper = CollectorConfig::paper(Behaviour::Ddqn(DdqnConfig::paper(
        mad::limits::MAX_ENV_STEPS,
    )));
    assert_eq!(paper.episode_limit(Some(500)), Some(500));

    let registered = make("Acrobot-v1").unwrap();
    let limit = authors
        .episode_limit(registered.spec().max_episode_steps)
        .unwrap();
    let mut env = TimeLimit::with_limit(registered.into_inner(), limit);
    let mut config = DdqnConfig::authors_collector();
    config.shaping = protocol.shaping;
    let mut agent = Ddqn::new(&config, &env, 5).unwrap();
    let (mut env_rng, mut rng) = (stream(5, Stream::Env), stream(5, Stream::Policy));
    // A random Acrobot episode never swings up within 201 steps: step 200 is stored
    // terminal, step 201 is cut by the time limit and bootstraps, as machin read it.
    let n = play(&mut env, &mut agent, &mut env_rng, &mut rng);
    assert_eq!(n, 201);
    let buffer = agent.replay().buffer();
    let (t200, t201) = (buffer.get(199), buffer.get(200));
    assert!(t200.terminated && !t200.truncated);
    assert!(!t201.terminated && t201.truncated);
}

#[test]
fn the_authors_collectors_refuse_a_random_policy() {
    let env = make("CartPole-v0").unwrap();
    let e = CollectorConfig::authors(Behaviour::Random)
        .make(&env, "CartPole-v0", 0)
        .err()
        .expect("a random policy has no authors' collector")
        .to_string();
    assert!(e.contains("collector") && e.contains("random"), "{e}");
}
