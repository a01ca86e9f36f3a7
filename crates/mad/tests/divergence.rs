//! A run whose loss stops being finite fails (issue 24): φ, ρ, GCSL, DDQN (with
//! prioritized replay, which used to panic on NaN priorities) and DDPG trained with an
//! absurd learning rate end with `MadError::Diverged` naming the step and the setting, and
//! save no model (the loaders would refuse NaN weights anyway, and a sweep would have
//! recorded the run as done).

use mad::agents::ddpg::{self, DdpgConfig};
use mad::agents::ddqn::{self, DdqnConfig};
use mad::agents::gcsl::{self, GcslConfig, Variant};
use mad::data::replay::PrioritizedReplayConfig;
use mad::dynamics::{train as train_dynamics, DynamicsConfig, DynamicsPreset};
use mad::embedding::train::train as train_embedding;
use mad::embedding::{EmbeddingConfig, Preset};
use mad::envs::make;
use mad::run::{RunDir, Schedule};
use mad::MadError;
use std::path::{Path, PathBuf};

mod common;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir()
        .join(format!("mad-divergence-test-{}", std::process::id()))
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The learning rate of issue 24's report.
const ABSURD_LR: f64 = 1e8;

/// `result` is a divergence naming `what` and `setting`, and `dir` holds no model `file`.
fn assert_diverged<T>(result: mad::Result<T>, what: &str, setting: &str, dir: &Path, file: &str) {
    let e = match result {
        Err(e @ MadError::Diverged { .. }) => e.to_string(),
        Err(other) => panic!("expected a divergence, got: {other}"),
        Ok(_) => panic!("a run with an absurd learning rate reported success"),
    };
    assert!(e.contains(what) && e.contains(setting), "{e}");
    assert!(e.contains("at step"), "{e}");
    assert!(
        !dir.join(file).exists(),
        "{file} was saved by a diverged run"
    );
}

fn grid_data(name: &str) -> (mad::envs::EnvId, mad::data::Dataset) {
    let dir = tmp(name);
    let path = dir.join("open.txt");
    std::fs::write(&path, "........\n".repeat(8)).unwrap();
    common::random_walks_on_map(&path, 30, 40)
}

fn schedule(steps: usize) -> Schedule {
    Schedule {
        steps,
        log_every: 50,
        checkpoint_every: Some(1000),
        threads: 1,
    }
}

#[test]
fn phi_and_rho_with_an_absurd_learning_rate_fail_instead_of_saving_nan_weights() {
    let (_, data) = grid_data("phi-data");
    let mut config = EmbeddingConfig::preset(Preset::Quick);
    config.schedule = schedule(2000);
    config.optimizer.lr = ABSURD_LR;
    let out = tmp("phi");
    let r = train_embedding(&data, &config, 0, RunDir::fresh(&out).unwrap(), |_| {});
    assert_diverged(
        r,
        "φ's loss",
        "`optimizer.lr` (now 1e8)",
        &out,
        "weights.safetensors",
    );

    // ρ on a sane φ, with the absurd rate.
    config.optimizer.lr = 1e-3;
    config.schedule = schedule(200);
    let phi_dir = tmp("phi-ok");
    let mut phi = train_embedding(&data, &config, 0, RunDir::fresh(&phi_dir).unwrap(), |_| {})
        .unwrap()
        .embedding;
    let mut rho_config = DynamicsConfig::preset(DynamicsPreset::Quick);
    rho_config.schedule = schedule(2000);
    rho_config.optimizer.lr = ABSURD_LR;
    let out = tmp("rho");
    let r = train_dynamics(
        &data,
        &mut phi,
        &rho_config,
        0,
        RunDir::fresh(&out).unwrap(),
        |_, _| {},
    );
    assert_diverged(r, "ρ's loss", "`optimizer.lr`", &out, "weights.safetensors");
}

#[test]
fn gcsl_with_an_absurd_learning_rate_fails() {
    let (_, data) = grid_data("gcsl-data");
    let mut config = GcslConfig::preset(gcsl::Preset::Quick, Variant::Tvp);
    config.schedule = schedule(3000);
    // Cross-entropy through a stable log-softmax stays finite at 1e8 (the weights grow
    // by about lr per Adam step and the logits stay below f32's range for a while), so
    // the rate here is one that overflows f32 at once.
    config.optimizer.lr = 1e30;
    let out = tmp("gcsl");
    let r = gcsl::train(&data, &config, 0, RunDir::fresh(&out).unwrap(), |_, _| {});
    assert_diverged(
        r,
        "GCSL's loss",
        "`optimizer.lr` (now 1e30)",
        &out,
        "gcsl.json",
    );
}

#[test]
fn ddqn_with_prioritized_replay_and_ddpg_with_absurd_learning_rates_fail_without_panicking() {
    let mut config = DdqnConfig::paper(3000);
    config.optimizer.lr = ABSURD_LR;
    config.schedule.checkpoint_every = None;
    config.replay.prioritized = Some(PrioritizedReplayConfig {
        alpha: 0.6,
        beta: 0.4,
        epsilon: 1e-6,
    });
    let out = tmp("ddqn");
    let mut env = make("CartPole-v0").unwrap();
    let r = ddqn::train(&mut env, &config, 0, RunDir::fresh(&out).unwrap(), |_| {});
    assert_diverged(r, "DDQN's TD loss", "`optimizer.lr`", &out, "q.safetensors");

    let mut config = DdpgConfig::paper(3000);
    config.critic_optimizer.lr = ABSURD_LR;
    config.actor_optimizer.lr = ABSURD_LR;
    config.schedule.checkpoint_every = None;
    let out = tmp("ddpg");
    let mut env = make("Pendulum-v1").unwrap();
    let r = ddpg::train(&mut env, &config, 0, RunDir::fresh(&out).unwrap(), |_| {});
    assert_diverged(r, "DDPG", "_optimizer.lr`", &out, "actor.safetensors");
}

/// GCSL at lr 1e8 kept a finite loss (8.7e10 by step 100, from ln 4) and exited 0 with a
/// useless model (issue 30, item 21): a finite loss past `run::DIVERGENCE_FACTOR` times
/// its first value is divergence too.
#[test]
fn gcsl_at_lr_1e8_whose_loss_explodes_but_stays_finite_fails() {
    let (_, data) = grid_data("gcsl-explodes-data");
    let mut config = GcslConfig::preset(gcsl::Preset::Quick, Variant::Gcsl);
    config.schedule = schedule(3000);
    config.optimizer.lr = ABSURD_LR;
    let out = tmp("gcsl-explodes");
    let r = gcsl::train(&data, &config, 0, RunDir::fresh(&out).unwrap(), |_, _| {});
    if let Err(MadError::Diverged { value, bound, .. }) = &r {
        let bound = bound.expect("a finite loss past its bound");
        assert!(value.is_finite() && value.abs() > bound, "{value} {bound}");
        assert!(bound >= mad::run::DIVERGENCE_FACTOR, "{bound}");
    }
    assert_diverged(
        r,
        "GCSL's loss",
        "`optimizer.lr` (now 1e8)",
        &out,
        "gcsl.json",
    );
}
