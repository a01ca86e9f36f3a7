//! The learning agents: DDQN learns CartPole-v0 with the paper's settings, DDPG improves
//! on Pendulum, killed and stopped runs resume to bit-identical weights and logs, trained agents load
//! as greedy policies, the shaping terms telescope on recorded episodes, collection
//! records a learning agent after its warm-up, and bad settings are refused.

use mad::agents::ddpg::{self, DdpgConfig};
use mad::agents::ddqn::{self, Ddqn, DdqnConfig};
use mad::agents::episodes::best_moving_average;
use mad::agents::shaping::{Shaping, ShapingConfig, TerminalPotential};
use mad::agents::{load_policy, Bootstrap};
use mad::data::collect::{collect, collect_after_warmup, CollectConfig};
use mad::data::replay::PrioritizedReplayConfig;
use mad::embedding::train::train as train_embedding;
use mad::embedding::{EmbeddingConfig, Preset};
use mad::envs::{make, Env, TimeLimit};
use mad::policy::{play_episode, EpisodeRules, RandomPolicy};
use mad::run::checkpoint::SavedCheckpoint;
use mad::run::{Existing, RunDir};
use mad::seed::{stream, Stream};
use mad::MadError;
use std::path::{Path, PathBuf};

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir()
        .join(format!("mad-agents-test-{}", std::process::id()))
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn ddqn_learns_cartpole_v0_within_50k_steps_and_its_greedy_policy_balances() {
    let out = tmp("cartpole");
    let mut env = make("CartPole-v0").unwrap();
    let mut config = DdqnConfig::paper(50_000);
    config.schedule.checkpoint_every = None;
    let summary = ddqn::train(&mut env, &config, 0, RunDir::fresh(&out).unwrap(), |_| {}).unwrap();
    let best = best_moving_average(&summary.episodes, 20).unwrap();
    assert!(best > 150.0, "best 20-episode moving average {best}");
    assert_eq!(
        summary.updates,
        50_000 - 99,
        "one update per step from the 100th"
    );

    // The greedy policy of the saved model balances the pole too.
    let mut policy = load_policy(&out).unwrap();
    assert_eq!(policy.name(), "ddqn");
    let (mut env_rng, mut rng) = (stream(9, Stream::Env), stream(9, Stream::Policy));
    let rules = EpisodeRules {
        goal: None,
        stop_at_goal: false,
        max_steps: None,
    };
    let mut total = 0.0;
    for _ in 0..5 {
        let obs = env.reset(&mut env_rng);
        let end = play_episode(
            &mut env,
            obs,
            policy.as_mut(),
            rules,
            &mut rng,
            |_, _, _| Ok(()),
        )
        .unwrap();
        total += end.env_return;
    }
    assert!(total / 5.0 > 150.0, "greedy return {}", total / 5.0);
    let episodes = std::fs::read_to_string(out.join("episodes.csv")).unwrap();
    assert!(episodes.starts_with("episode,env_steps,return,length,shaped_return\n"));
    assert_eq!(episodes.lines().count(), summary.episodes.len() + 1);
}

#[test]
fn ddpg_improves_on_pendulum() {
    let out = tmp("pendulum");
    let mut env = make("Pendulum-v1").unwrap();
    let mut config = DdpgConfig::paper(12_000);
    config.schedule.checkpoint_every = None;
    let summary = ddpg::train(&mut env, &config, 0, RunDir::fresh(&out).unwrap(), |_| {}).unwrap();
    let returns: Vec<f64> = summary.episodes.iter().map(|e| e.env_return).collect();
    assert_eq!(returns.len(), 60);
    let first = returns[..5].iter().sum::<f64>() / 5.0;
    let last = returns[returns.len() - 10..].iter().sum::<f64>() / 10.0;
    assert!(
        last > -400.0 && last > first + 500.0,
        "first {first}, last {last}"
    );
    let mut policy = load_policy(&out).unwrap();
    let mut rng = stream(0, Stream::Policy);
    let obs = env.reset(&mut stream(3, Stream::Env));
    let a = policy.act(&obs, &mut rng).unwrap();
    let mad::envs::SpaceSample::Continuous(a) = a else {
        panic!("DDPG acts continuously")
    };
    assert!(a.len() == 1 && a[0].abs() <= 2.0, "{a:?}");
}

/// Each of `files` is byte-identical in `a` and `b`; `after` says what `b` went through.
fn assert_same_files(a: &Path, b: &Path, files: &[&str], after: &str) {
    for f in files {
        assert_eq!(
            read(&a.join(f)),
            read(&b.join(f)),
            "{f} differs after {after}"
        );
    }
}

/// Train `steps`, panicking in the progress callback at `kill_at` (standing in for a
/// signal; the CLI test kills a real process), then resume; compare with a straight run.
fn resumes_identically(
    name: &str,
    steps: usize,
    kill_at: usize,
    files: &[&str],
    train: impl Fn(&Path, Existing, Option<usize>) -> mad::Result<mad::agents::TrainSummary>,
) {
    let straight = tmp(&format!("{name}-straight"));
    train(&straight, Existing::Refuse, None).unwrap();
    let resumed = tmp(&format!("{name}-resumed"));
    let killed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        train(&resumed, Existing::Refuse, Some(kill_at))
    }));
    assert!(killed.is_err());
    let ckpt = SavedCheckpoint::latest(&resumed).unwrap().unwrap();
    let at: usize = ckpt.dir().file_name().unwrap().to_str().unwrap()[5..]
        .parse()
        .unwrap();
    assert!(at >= 1000 && at < kill_at, "checkpoint at {at}");
    let summary = train(&resumed, Existing::Resume, None).unwrap();
    assert_eq!(summary.resumed_from, at);
    assert!(steps > kill_at);
    assert_same_files(&straight, &resumed, files, &format!("resuming at {at}"));
}

#[test]
fn a_killed_ddqn_run_resumes_bit_identically_with_prioritized_replay() {
    let mut config = DdqnConfig::paper(3000);
    config.schedule.log_every = 250;
    config.schedule.checkpoint_every = Some(1000);
    config.replay.prioritized = Some(PrioritizedReplayConfig {
        alpha: 0.6,
        beta: 0.4,
        epsilon: 1e-6,
    });
    resumes_identically(
        "ddqn",
        3000,
        2000,
        &["q.safetensors", "episodes.csv", "metrics.csv"],
        |dir, existing, kill_at| {
            let mut env = make("CartPole-v0").unwrap();
            ddqn::train(
                &mut env,
                &config,
                4,
                RunDir::open(dir, existing).unwrap(),
                |p| {
                    if Some(p.step) == kill_at {
                        panic!("killed");
                    }
                },
            )
        },
    );
}

#[test]
fn a_killed_ddpg_run_resumes_bit_identically() {
    let mut config = DdpgConfig::paper(2500);
    config.schedule.log_every = 250;
    config.schedule.checkpoint_every = Some(1000);
    resumes_identically(
        "ddpg",
        2500,
        1750,
        &[
            "actor.safetensors",
            "critic.safetensors",
            "episodes.csv",
            "metrics.csv",
        ],
        |dir, existing, kill_at| {
            let mut env = make("Pendulum-v0").unwrap();
            ddpg::train(
                &mut env,
                &config,
                4,
                RunDir::open(dir, existing).unwrap(),
                |p| {
                    if Some(p.step) == kill_at {
                        panic!("killed");
                    }
                },
            )
        },
    );
}

/// A stop asked for at step `stop_at` (from the progress callback, as Ctrl-C's handler
/// would set the flag) ends the run at the end of that episode with a checkpoint there;
/// resuming reaches the files of an uninterrupted run.
fn stops_at_an_episode_end_and_resumes_identically(
    name: &str,
    stop_at: usize,
    files: &[&str],
    train: impl Fn(RunDir, &dyn Fn(usize)) -> mad::Result<mad::agents::TrainSummary>,
) {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    let straight = tmp(&format!("{name}-straight-stop"));
    train(RunDir::fresh(&straight).unwrap(), &|_| {}).unwrap();
    let stopped = tmp(&format!("{name}-stopped"));
    let flag = Arc::new(AtomicBool::new(false));
    let run = RunDir::fresh(&stopped)
        .unwrap()
        .with_stop(Arc::clone(&flag));
    let err = train(run, &|step| {
        if step == stop_at {
            flag.store(true, Ordering::Relaxed);
        }
    })
    .unwrap_err();
    let at = match err {
        MadError::Interrupted { step, .. } => step,
        other => panic!("expected Interrupted, got {other}"),
    };
    // Pendulum's and CartPole's episodes are at most 200 steps.
    assert!((stop_at..=stop_at + 200).contains(&at), "stopped at {at}");
    let summary = train(RunDir::open(&stopped, Existing::Resume).unwrap(), &|_| {}).unwrap();
    assert_eq!(summary.resumed_from, at);
    assert_same_files(&straight, &stopped, files, &format!("stopping at {at}"));
}

#[test]
fn a_stopped_ddqn_or_ddpg_run_checkpoints_at_its_episode_end_and_resumes_identically() {
    let mut dq = DdqnConfig::paper(2000);
    dq.schedule.log_every = 100;
    stops_at_an_episode_end_and_resumes_identically(
        "ddqn",
        700,
        &["q.safetensors", "episodes.csv", "metrics.csv"],
        |run, on_step| {
            let mut env = make("CartPole-v0").unwrap();
            ddqn::train(&mut env, &dq, 4, run, |p| on_step(p.step))
        },
    );
    let mut dp = DdpgConfig::paper(1500);
    dp.schedule.log_every = 100;
    stops_at_an_episode_end_and_resumes_identically(
        "ddpg",
        500,
        &[
            "actor.safetensors",
            "critic.safetensors",
            "episodes.csv",
            "metrics.csv",
        ],
        |run, on_step| {
            let mut env = make("Pendulum-v0").unwrap();
            ddpg::train(&mut env, &dp, 4, run, |p| on_step(p.step))
        },
    );
}

/// A checkpoint taken before the first update holds an optimizer without moments, which
/// `--resume` refused ("the optimizer's moments do not match the network's buffers"):
/// Ctrl-C in a learning agent's first episodes left a run that could not continue.
#[test]
fn an_agent_stopped_before_its_first_update_resumes_identically() {
    let mut dq = DdqnConfig::paper(600);
    // Progress at every step: the stop is asked for at step 1 and taken at the first
    // episode's end, some 20 steps in, before `learning_starts` (100).
    dq.schedule.log_every = 1;
    assert!(dq.learning_starts >= 100);
    stops_at_an_episode_end_and_resumes_identically(
        "ddqn-early",
        1,
        &["q.safetensors", "episodes.csv", "metrics.csv"],
        |run, on_step| {
            let mut env = make("CartPole-v0").unwrap();
            ddqn::train(&mut env, &dq, 4, run, |p| on_step(p.step))
        },
    );
}

/// A small φ trained on random CartPole data.
fn cartpole_phi(name: &str) -> PathBuf {
    let mut env = make("CartPole-v0").unwrap();
    let mut random = RandomPolicy::new(env.spec().action_space.clone());
    let config = CollectConfig {
        n_episodes: 30,
        max_steps: None,
        seed: 0,
    };
    let data = collect(&mut env, "CartPole-v0", &mut random, config, |_, _| {}).unwrap();
    let mut config = EmbeddingConfig::preset(Preset::Quick);
    config.schedule.steps = 300;
    config.schedule.checkpoint_every = None;
    let dir = tmp(name);
    train_embedding(&data, &config, 0, RunDir::fresh(&dir).unwrap(), |_| {}).unwrap();
    dir
}

#[test]
fn shaping_terms_telescope_on_recorded_episodes() {
    let phi = cartpole_phi("phi-telescope");
    let gamma = 0.99;
    for (limit, terminal) in [
        (200, TerminalPotential::Zero), // random CartPole episodes terminate
        (5, TerminalPotential::Zero),   // cut by the time limit: truncated
        (200, TerminalPotential::Keep),
    ] {
        let mut env = TimeLimit::with_limit(make("CartPole-v0").unwrap(), limit);
        let config = ShapingConfig::Mad {
            phi: phi.clone(),
            goals: vec![vec![0.0; 4], vec![0.1, 0.0, 0.0, 0.0]],
            terminal,
        };
        let mut shaping = Shaping::new(&config, &env).unwrap();
        let mut random = RandomPolicy::new(env.spec().action_space.clone());
        let mut env_rng = stream(1, Stream::Env);
        let mut rng = stream(1, Stream::Policy);
        let obs = env.reset(&mut env_rng);
        let mut states = vec![obs.clone()];
        let mut end = (false, false);
        let rules = EpisodeRules {
            goal: None,
            stop_at_goal: false,
            max_steps: None,
        };
        play_episode(&mut env, obs, &mut random, rules, &mut rng, |_, _, step| {
            states.push(step.obs.clone());
            end = (step.terminated, step.truncated);
            Ok(())
        })
        .unwrap();
        let t_len = states.len() - 1;
        let mut discounted = 0.0;
        for t in 0..t_len {
            let last = t + 1 == t_len;
            let f = shaping
                .term(&states[t], &states[t + 1], last && end.0, gamma)
                .unwrap();
            discounted += gamma.powi(t as i32) * f;
        }
        let phi_0 = shaping.potential(&states[0]).unwrap();
        let phi_t = match terminal {
            TerminalPotential::Zero if end.0 => 0.0,
            _ => shaping.potential(&states[t_len]).unwrap(),
        };
        let expected = gamma.powi(t_len as i32) * phi_t - phi_0;
        assert!(
            (discounted - expected).abs() < 1e-9 * (1.0 + expected.abs()),
            "limit {limit}, {terminal:?}: Σ γ^t F_t = {discounted}, γ^T Φ(s_T) − Φ(s_0) = {expected}"
        );
        assert_eq!(end.0, limit == 200, "the episode ended as planned");
        assert!(phi_0 < 0.0, "Φ is minus a distance");
    }
}

#[test]
fn a_shaped_agent_logs_the_unshaped_return_beside_the_shaped_one() {
    let phi = cartpole_phi("phi-shaped-agent");
    let mut env = make("CartPole-v0").unwrap();
    let mut config = DdqnConfig::paper(1500);
    config.schedule.checkpoint_every = None;
    config.shaping = Some(ShapingConfig::Mad {
        phi,
        goals: Vec::new(),
        terminal: TerminalPotential::Zero,
    });
    let out = tmp("shaped-agent");
    let summary = ddqn::train(&mut env, &config, 0, RunDir::fresh(&out).unwrap(), |_| {}).unwrap();
    for e in &summary.episodes {
        // CartPole pays +1 per step: the env return is the length, whatever the shaping.
        assert_eq!(e.env_return, e.length as f64);
        let shaped = e
            .shaped_return
            .expect("a shaped run logs its shaped return");
        assert_ne!(shaped, e.env_return);
    }
}

#[test]
fn collection_records_a_learning_agent_after_its_warmup() {
    let mut env = make("CartPole-v0").unwrap();
    let mut config = DdqnConfig::paper(mad::limits::MAX_ENV_STEPS);
    config.warmup_episodes = 5;
    let mut agent = Ddqn::new(&config, &env, 0).unwrap();
    let collect_config = CollectConfig {
        n_episodes: 12,
        max_steps: None,
        seed: 0,
    };
    let mut recorded = Vec::new();
    let data = collect_after_warmup(
        &mut env,
        "CartPole-v0",
        &mut agent,
        collect_config,
        5,
        |k, n| recorded.push((k, n)),
    )
    .unwrap();
    assert_eq!(data.n_trajectories(), 12);
    assert_eq!(
        recorded.iter().map(|r| r.0).collect::<Vec<_>>(),
        (0..12).collect::<Vec<_>>()
    );
    assert_eq!(data.meta.provenance.collector, "ddqn");
    assert!(data.meta.provenance.notes.contains("5 warm-up episodes"));
    // It learned while collecting: updates began with the sixth episode.
    let steps = data.n_transitions();
    assert!(
        agent.updates() > 0 && (agent.updates() as usize) <= steps,
        "{} updates, {steps} steps",
        agent.updates()
    );
    assert!(agent.epsilon() < 1.0);
}

#[test]
fn bad_settings_are_refused_with_the_setting_named() {
    let cartpole = make("CartPole-v0").unwrap();
    let pendulum = make("Pendulum-v0").unwrap();
    let e = Ddqn::new(&DdqnConfig::paper(10), &pendulum, 0)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("DDQN needs discrete actions") && e.contains("DDPG"),
        "{e}"
    );
    let e = ddpg::Ddpg::new(&DdpgConfig::paper(10), &cartpole, 0)
        .unwrap_err()
        .to_string();
    assert!(e.contains("DDPG needs continuous actions"), "{e}");

    let mut c = DdqnConfig::paper(10);
    c.schedule.threads = 2;
    assert!(c
        .validate()
        .unwrap_err()
        .to_string()
        .contains("schedule.threads"));
    let mut c = DdqnConfig::paper(10);
    c.gamma = 1.5;
    assert!(c.validate().unwrap_err().to_string().contains("gamma"));
    let mut c = DdqnConfig::paper(10);
    c.epsilon.decay = f64::NAN;
    assert!(c
        .validate()
        .unwrap_err()
        .to_string()
        .contains("epsilon.decay"));
    let mut c = DdpgConfig::paper(10);
    c.noise_std = -1.0;
    assert!(c.validate().unwrap_err().to_string().contains("noise_std"));
    let mut c = DdqnConfig::paper(10);
    c.replay.capacity = 0;
    assert!(c
        .validate()
        .unwrap_err()
        .to_string()
        .contains("replay.capacity"));

    // φ from another env, a goal of the wrong width, energy shaping off MountainCar.
    let phi = cartpole_phi("phi-bad");
    let mad_shaping = |goals| ShapingConfig::Mad {
        phi: phi.clone(),
        goals,
        terminal: TerminalPotential::Zero,
    };
    let e = Shaping::new(&mad_shaping(vec![]), &make("Acrobot-v1").unwrap()).unwrap_err();
    assert!(
        matches!(e, MadError::Mismatch { .. }) && e.to_string().contains("CartPole-v0"),
        "{e}"
    );
    let e = Shaping::new(&mad_shaping(vec![vec![0.0; 3]]), &cartpole)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("shaping.goals") && e.contains("goal 0 has 3 values"),
        "{e}"
    );
    let e = Shaping::new(
        &ShapingConfig::MountainCarEnergy { scale: 100.0 },
        &cartpole,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("MountainCar-v0 and Acrobot-v1 only, not CartPole-v0"),
        "{e}"
    );
    let e = Shaping::new(
        &ShapingConfig::Mad {
            phi: tmp("no-model").join("missing"),
            goals: vec![],
            terminal: TerminalPotential::Zero,
        },
        &cartpole,
    )
    .unwrap_err();
    assert!(matches!(e, MadError::NoModel { .. }), "{e}");

    // A model directory that is not an agent's.
    let e = load_policy(&phi).err().expect("not an agent").to_string();
    assert!(e.contains("agent.json"), "{e}");
}

#[test]
fn bootstrapping_follows_gymnasium_unless_told_otherwise() {
    assert!(Bootstrap::Truncation.from_next(false, true));
    assert!(!Bootstrap::Truncation.from_next(true, false));
    assert!(!Bootstrap::Never.from_next(false, true));
    assert!(Bootstrap::Never.from_next(false, false));
}

/// The one policy grammar checks what a model directory holds before loading it: a DDPG
/// agent named `ddqn:DIR`, an embedding named as a GCSL policy or as ρ are refused, naming
/// what the directory holds; another env's agent is refused naming both envs.
#[test]
fn a_policy_spec_refuses_a_directory_of_another_kind_naming_what_it_holds() {
    use mad::policy_spec::PolicySpec;
    let out = tmp("spec-ddpg");
    let mut config = DdpgConfig::paper(300);
    config.schedule.log_every = 100;
    config.schedule.checkpoint_every = None;
    let mut env = make("Pendulum-v0").unwrap();
    ddpg::train(&mut env, &config, 0, RunDir::fresh(&out).unwrap(), |_| {}).unwrap();
    let space = env.spec().action_space.clone();
    let load = |spec: String, env_id: &str| {
        spec.parse::<PolicySpec>()
            .unwrap()
            .load(env_id, &space)
            .map(|p| p.policy.name())
    };
    let dir = out.display();
    assert_eq!(load(format!("ddpg:{dir}"), "Pendulum-v0").unwrap(), "ddpg");
    assert_eq!(load(format!("agent:{dir}"), "Pendulum-v0").unwrap(), "ddpg");
    let e = load(format!("ddqn:{dir}"), "Pendulum-v0").unwrap_err();
    assert!(matches!(e, MadError::Mismatch { .. }), "{e}");
    let e = e.to_string();
    assert!(
        e.contains("holds a DDPG agent, not a DDQN agent; name it ddpg:DIR"),
        "{e}"
    );
    let e = load(format!("ddpg:{dir}"), "Pendulum-v1")
        .unwrap_err()
        .to_string();
    assert!(e.contains("trained on Pendulum-v0, not Pendulum-v1"), "{e}");

    let phi = cartpole_phi("spec-phi");
    let phi = phi.display();
    let e = load(format!("gcsl:{phi}"), "CartPole-v0")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("holds an embedding (φ), not a GCSL policy"),
        "{e}"
    );
    let e = load(format!("plan-dist:{phi},{phi}"), "CartPole-v0")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("holds an embedding (φ), not a dynamics model (ρ)"),
        "{e}"
    );
    let e = load(format!("plan-dist:{dir},{phi}"), "CartPole-v0")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("holds a DDQN or DDPG agent, not an embedding (φ)"),
        "{e}"
    );
    // A directory that does not exist is the loader's error, as before.
    let e = load("ddqn:/no/such/dir".into(), "CartPole-v0").unwrap_err();
    assert!(matches!(e, MadError::NoModel { .. }), "{e}");
}
