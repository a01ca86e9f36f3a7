//! `--resume` changes nothing until it is accepted, and accepts only the run it would
//! continue exactly. For every trainer (φ, ρ, GCSL, DDQN, DDPG): a resume refused for
//! another seed, for other inputs (other data, another φ), in another command's directory,
//! or of a finished run (with or without checkpoints) leaves every file byte-identical.
//!
//! Before, a refused resume had already deleted `metrics.jsonl` (issue 30, item 10), a
//! finished run with checkpoints was trained again from its last one, and a run resumed on
//! other data or another φ continued as if it were the same (item 16).

use mad::agents::ddpg::{self, DdpgConfig};
use mad::agents::ddqn::{self, DdqnConfig};
use mad::agents::gcsl::{self, GcslConfig, Variant};
use mad::agents::shaping::{ShapingConfig, TerminalPotential};
use mad::data::collect::{collect, CollectConfig};
use mad::data::Dataset;
use mad::dynamics::{DynamicsConfig, DynamicsPreset};
use mad::embedding::{Embedding, EmbeddingConfig, Preset};
use mad::envs::{make, Env};
use mad::policy::RandomPolicy;
use mad::run::{Existing, RunDir};
use mad::MadError;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

mod common;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir()
        .join(format!("mad-resume-test-{}", std::process::id()))
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Random-policy data of `env` (`episodes` of them: another count is other data).
fn random_data(env: &str, episodes: usize) -> Dataset {
    let mut e = make(env).unwrap();
    let mut random = RandomPolicy::new(e.spec().action_space.clone());
    let config = CollectConfig {
        n_episodes: episodes,
        max_steps: None,
        seed: 0,
    };
    collect(&mut e, env, &mut random, config, |_, _| {}).unwrap()
}

/// A run stopped at its first stop point, with a checkpoint there.
fn stopped(dir: &Path) -> RunDir {
    RunDir::fresh(dir)
        .unwrap()
        .with_stop(Arc::new(AtomicBool::new(true)))
}

fn resume(dir: &Path) -> RunDir {
    RunDir::open(dir, Existing::Resume).unwrap()
}

/// `attempt` (a resume of `dir`) fails as `expected` says, and no file in `dir` changed.
fn refused(dir: &Path, what: &str, attempt: impl FnOnce() -> mad::Result<()>, expected: &str) {
    let before = common::snapshot(dir);
    assert!(!before.is_empty(), "{what}: {} is empty", dir.display());
    let err = attempt().expect_err(what).to_string();
    assert!(err.contains(expected), "{what}: {err}");
    assert_eq!(
        common::snapshot(dir),
        before,
        "{what}: a refused resume changed files in {}",
        dir.display()
    );
}

fn interrupted<T: std::fmt::Debug>(r: mad::Result<T>) {
    assert!(
        matches!(r, Err(MadError::Interrupted { .. })),
        "expected a stop with a checkpoint: {r:?}"
    );
}

fn phi_config(checkpoints: bool) -> EmbeddingConfig {
    let mut c = EmbeddingConfig::preset(Preset::Quick);
    c.hidden = vec![16];
    c.embedding_dim = 8;
    c.schedule.steps = 200;
    c.schedule.log_every = 50;
    c.schedule.checkpoint_every = checkpoints.then_some(100);
    c
}

fn rho_config(checkpoints: bool) -> DynamicsConfig {
    let mut c = DynamicsConfig::preset(DynamicsPreset::Quick);
    c.schedule.steps = 100;
    c.schedule.log_every = 50;
    c.schedule.checkpoint_every = checkpoints.then_some(50);
    c
}

fn gcsl_config(checkpoints: bool) -> GcslConfig {
    let mut c = GcslConfig::preset(gcsl::Preset::Quick, Variant::Gcsl);
    c.schedule.steps = 200;
    c.schedule.log_every = 50;
    c.schedule.checkpoint_every = checkpoints.then_some(100);
    c
}

#[test]
fn a_refused_phi_rho_or_gcsl_resume_changes_nothing() {
    let data = random_data("GridWorld-v0", 20);
    let other_data = random_data("GridWorld-v0", 21);
    let train_phi = |data: &Dataset, c: &EmbeddingConfig, seed, run| {
        mad::embedding::train::train(data, c, seed, run, |_| {}).map(|s| s.embedding)
    };
    let train_rho = |data: &Dataset, phi: &mut Embedding, c: &DynamicsConfig, seed, run| {
        mad::dynamics::train(data, phi, c, seed, run, |_, _| {}).map(|_| ())
    };
    let train_gcsl = |data: &Dataset, c: &GcslConfig, seed, run| {
        gcsl::train(data, c, seed, run, |_, _| {}).map(|_| ())
    };

    // φ: stopped with a checkpoint, finished with and without checkpoints.
    let phi_stopped = tmp("phi-stopped");
    interrupted(train_phi(
        &data,
        &phi_config(true),
        0,
        stopped(&phi_stopped),
    ));
    let phi_done = tmp("phi-done");
    let mut phi = train_phi(
        &data,
        &phi_config(true),
        0,
        RunDir::fresh(&phi_done).unwrap(),
    )
    .unwrap();
    let phi_plain = tmp("phi-no-checkpoints");
    train_phi(
        &data,
        &phi_config(false),
        0,
        RunDir::fresh(&phi_plain).unwrap(),
    )
    .unwrap();
    let mut phi_b = train_phi(
        &data,
        &phi_config(false),
        1,
        RunDir::fresh(&tmp("phi-b")).unwrap(),
    )
    .unwrap();

    // ρ and GCSL the same way.
    let rho_stopped = tmp("rho-stopped");
    interrupted(train_rho(
        &data,
        &mut phi,
        &rho_config(true),
        0,
        stopped(&rho_stopped),
    ));
    let rho_plain = tmp("rho-no-checkpoints");
    train_rho(
        &data,
        &mut phi,
        &rho_config(false),
        0,
        RunDir::fresh(&rho_plain).unwrap(),
    )
    .unwrap();
    let rho_done = tmp("rho-done");
    train_rho(
        &data,
        &mut phi,
        &rho_config(true),
        0,
        RunDir::fresh(&rho_done).unwrap(),
    )
    .unwrap();
    let gcsl_stopped = tmp("gcsl-stopped");
    interrupted(train_gcsl(
        &data,
        &gcsl_config(true),
        0,
        stopped(&gcsl_stopped),
    ));
    let gcsl_plain = tmp("gcsl-no-checkpoints");
    train_gcsl(
        &data,
        &gcsl_config(false),
        0,
        RunDir::fresh(&gcsl_plain).unwrap(),
    )
    .unwrap();
    let gcsl_done = tmp("gcsl-done");
    train_gcsl(
        &data,
        &gcsl_config(true),
        0,
        RunDir::fresh(&gcsl_done).unwrap(),
    )
    .unwrap();

    let (pc, rc, gc) = (phi_config(true), rho_config(true), gcsl_config(true));
    // Another seed.
    refused(
        &phi_stopped,
        "φ, seed 7",
        || train_phi(&data, &pc, 7, resume(&phi_stopped)).map(|_| ()),
        "seed 0",
    );
    refused(
        &rho_stopped,
        "ρ, seed 7",
        || train_rho(&data, &mut phi, &rc, 7, resume(&rho_stopped)),
        "seed 0",
    );
    refused(
        &gcsl_stopped,
        "GCSL, seed 7",
        || train_gcsl(&data, &gc, 7, resume(&gcsl_stopped)),
        "seed 0",
    );
    // Other data, another φ.
    refused(
        &phi_stopped,
        "φ, other data",
        || train_phi(&other_data, &pc, 0, resume(&phi_stopped)).map(|_| ()),
        "trained on other data",
    );
    refused(
        &rho_stopped,
        "ρ, other data",
        || train_rho(&other_data, &mut phi, &rc, 0, resume(&rho_stopped)),
        "trained on other data",
    );
    refused(
        &rho_stopped,
        "ρ, another φ",
        || train_rho(&data, &mut phi_b, &rc, 0, resume(&rho_stopped)),
        "trained on another φ",
    );
    refused(
        &gcsl_stopped,
        "GCSL, other data",
        || train_gcsl(&other_data, &gc, 0, resume(&gcsl_stopped)),
        "trained on other data",
    );
    // Another command's directory.
    refused(
        &rho_stopped,
        "φ in ρ's directory",
        || train_phi(&data, &pc, 0, resume(&rho_stopped)).map(|_| ()),
        "state.json",
    );
    refused(
        &gcsl_stopped,
        "ρ in GCSL's directory",
        || train_rho(&data, &mut phi, &rc, 0, resume(&gcsl_stopped)),
        "state.json",
    );
    refused(
        &phi_stopped,
        "GCSL in φ's directory",
        || train_gcsl(&data, &gc, 0, resume(&phi_stopped)),
        "state.json",
    );
    // A finished run, with or without checkpoints: nothing to resume.
    for (dir, what) in [(&phi_done, "φ"), (&phi_plain, "φ without checkpoints")] {
        refused(
            dir,
            what,
            || train_phi(&data, &pc, 0, resume(dir)).map(|_| ()),
            "already finished; nothing to resume",
        );
    }
    for (dir, what) in [(&rho_done, "ρ"), (&rho_plain, "ρ without checkpoints")] {
        refused(
            dir,
            what,
            || train_rho(&data, &mut phi, &rc, 0, resume(dir)),
            "already finished; nothing to resume",
        );
    }
    for (dir, what) in [
        (&gcsl_done, "GCSL"),
        (&gcsl_plain, "GCSL without checkpoints"),
    ] {
        refused(
            dir,
            what,
            || train_gcsl(&data, &gc, 0, resume(dir)),
            "already finished; nothing to resume",
        );
    }
    // And the stopped runs still resume, with what they were started with.
    train_phi(&data, &pc, 0, resume(&phi_stopped)).unwrap();
    train_rho(&data, &mut phi, &rc, 0, resume(&rho_stopped)).unwrap();
    train_gcsl(&data, &gc, 0, resume(&gcsl_stopped)).unwrap();
}

fn ddqn_config(checkpoints: bool, shaping: Option<&Path>) -> DdqnConfig {
    let mut c = DdqnConfig::paper(600);
    c.schedule.log_every = 100;
    c.schedule.checkpoint_every = checkpoints.then_some(100);
    c.shaping = shaping.map(|phi| ShapingConfig::Mad {
        phi: phi.to_path_buf(),
        goals: Vec::new(),
        terminal: TerminalPotential::Zero,
    });
    c
}

fn ddpg_config(checkpoints: bool) -> DdpgConfig {
    let mut c = DdpgConfig::paper(600);
    c.schedule.log_every = 100;
    c.schedule.checkpoint_every = checkpoints.then_some(200);
    c
}

#[test]
fn a_refused_ddqn_or_ddpg_resume_changes_nothing() {
    let train_ddqn = |c: &DdqnConfig, seed, run| {
        let mut env = make("CartPole-v0").unwrap();
        ddqn::train(&mut env, c, seed, run, |_| {}).map(|_| ())
    };
    let train_ddpg = |c: &DdpgConfig, seed, run| {
        let mut env = make("Pendulum-v0").unwrap();
        ddpg::train(&mut env, c, seed, run, |_| {}).map(|_| ())
    };
    // A shaped agent's φ, and another one to put in its place.
    let data = random_data("CartPole-v0", 20);
    let phi = tmp("cartpole-phi");
    mad::embedding::train::train(
        &data,
        &phi_config(false),
        0,
        RunDir::fresh(&phi).unwrap(),
        |_| {},
    )
    .unwrap();
    let phi_b = tmp("cartpole-phi-b");
    mad::embedding::train::train(
        &data,
        &phi_config(false),
        1,
        RunDir::fresh(&phi_b).unwrap(),
        |_| {},
    )
    .unwrap();

    let dq_stopped = tmp("ddqn-stopped");
    let shaped = ddqn_config(true, Some(&phi));
    interrupted(train_ddqn(&shaped, 0, stopped(&dq_stopped)));
    let dq_plain = tmp("ddqn-no-checkpoints");
    train_ddqn(
        &ddqn_config(false, None),
        0,
        RunDir::fresh(&dq_plain).unwrap(),
    )
    .unwrap();
    let dq_done = tmp("ddqn-done");
    train_ddqn(
        &ddqn_config(true, None),
        0,
        RunDir::fresh(&dq_done).unwrap(),
    )
    .unwrap();
    let dp_stopped = tmp("ddpg-stopped");
    interrupted(train_ddpg(&ddpg_config(true), 0, stopped(&dp_stopped)));
    let dp_plain = tmp("ddpg-no-checkpoints");
    train_ddpg(&ddpg_config(false), 0, RunDir::fresh(&dp_plain).unwrap()).unwrap();

    refused(
        &dq_stopped,
        "DDQN, seed 7",
        || train_ddqn(&shaped, 7, resume(&dq_stopped)),
        "seed 0",
    );
    refused(
        &dp_stopped,
        "DDPG, seed 7",
        || train_ddpg(&ddpg_config(true), 7, resume(&dp_stopped)),
        "seed 0",
    );
    refused(
        &dp_stopped,
        "DDQN in DDPG's directory",
        || train_ddqn(&ddqn_config(true, None), 0, resume(&dp_stopped)),
        "state.json",
    );
    refused(
        &dq_stopped,
        "DDPG in DDQN's directory",
        || train_ddpg(&ddpg_config(true), 0, resume(&dq_stopped)),
        "state.json",
    );
    for (dir, what) in [(&dq_done, "DDQN"), (&dq_plain, "DDQN without checkpoints")] {
        refused(
            dir,
            what,
            || train_ddqn(&ddqn_config(true, None), 0, resume(dir)),
            "already finished; nothing to resume",
        );
    }
    refused(
        &dp_plain,
        "DDPG without checkpoints",
        || train_ddpg(&ddpg_config(true), 0, resume(&dp_plain)),
        "already finished; nothing to resume",
    );

    // The shaping φ retrained in place: the same settings, another φ.
    let phi_files = common::snapshot(&phi);
    for (name, _) in &phi_files {
        std::fs::copy(phi_b.join(name), phi.join(name)).unwrap();
    }
    refused(
        &dq_stopped,
        "DDQN shaped by another φ",
        || train_ddqn(&shaped, 0, resume(&dq_stopped)),
        "trained on another φ",
    );
    for (name, bytes) in &phi_files {
        std::fs::write(phi.join(name), bytes).unwrap();
    }
    train_ddqn(&shaped, 0, resume(&dq_stopped)).unwrap();
    train_ddpg(&ddpg_config(true), 0, resume(&dp_stopped)).unwrap();
}
