//! `mad agent` and the learning collectors through the real binary: a run writes its
//! model, logs and curves; a SIGKILLed run resumes to identical weights; plots print the
//! return table; bad input fails with the cause and a hint.

mod common;

use common::{dir, fails, ok, s, wait_until};
use std::process::{Command, Stdio};

#[test]
fn a_run_writes_its_model_logs_and_curves_and_plot_prints_the_table() {
    let d = dir("agent-run");
    let run = d.join("ddqn");
    let out = ok(&[
        "agent",
        "train",
        "--env",
        "CartPole-v0",
        "--env-steps",
        "3000",
        "--seed",
        "1",
        "--out",
        s(&run),
    ]);
    assert!(
        out.contains("DDQN on CartPole-v0 (seed 1): 3000 env steps"),
        "{out}"
    );
    for f in [
        "agent.json",
        "q.safetensors",
        "episodes.csv",
        "metrics.csv",
        "config.json",
        "returns.png",
        "returns.svg",
    ] {
        assert!(run.join(f).is_file(), "{f} missing");
    }
    let metrics = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    assert!(
        metrics.starts_with("step,episodes,epsilon,train/loss,train/q,return/recent\n"),
        "{metrics}"
    );
    assert_eq!(metrics.lines().count(), 1 + 3, "a row every 1000 env steps");

    // Its greedy policy runs where it was trained, and only there.
    let out = ok(&[
        "rollout",
        "--env",
        "CartPole-v0",
        "--agent",
        s(&run),
        "--episodes",
        "2",
    ]);
    assert!(out.contains("CartPole-v0: 2 episodes"), "{out}");
    let err = fails(&["rollout", "--env", "Acrobot-v1", "--agent", s(&run)]);
    assert!(
        err.contains("trained on CartPole-v0, not Acrobot-v1"),
        "{err}"
    );

    // The directory is not reused silently.
    let err = fails(&[
        "agent",
        "train",
        "--env",
        "CartPole-v0",
        "--env-steps",
        "3000",
        "--out",
        s(&run),
    ]);
    assert!(err.contains("--overwrite"), "{err}");

    let png = d.join("curves.png");
    let table = ok(&[
        "agent",
        "plot",
        "--run",
        &format!("DDQN={}", s(&run)),
        "--out",
        s(&png),
    ]);
    assert!(png.is_file());
    assert!(
        table.contains("DDQN") && table.contains("last 100"),
        "{table}"
    );
    let err = fails(&[
        "agent",
        "plot",
        "--run",
        s(&run),
        "--out",
        s(&d.join("other.png")),
    ]);
    assert!(err.contains("LABEL=DIR"), "{err}");
    // Issue 30: an existing --out is kept unless --overwrite.
    let before = std::fs::read(&png).unwrap();
    let err = fails(&[
        "agent",
        "plot",
        "--run",
        &format!("DDQN={}", s(&run)),
        "--out",
        s(&png),
    ]);
    assert!(err.contains("--overwrite"), "{err}");
    assert_eq!(std::fs::read(&png).unwrap(), before);
}

#[test]
fn a_killed_agent_run_resumes_to_identical_weights() {
    let d = dir("agent-kill");
    let common = [
        "agent",
        "train",
        "--env",
        "CartPole-v0",
        "--env-steps",
        "20000",
        "--seed",
        "2",
        "--checkpoint-every",
        "2000",
        "--prioritized",
    ];
    let straight = d.join("straight");
    let mut args = common.to_vec();
    args.extend(["--out", s(&straight)]);
    ok(&args);

    let killed = d.join("killed");
    let mut args = common.to_vec();
    args.extend(["--out", s(&killed)]);
    let mut child = Command::new(env!("CARGO_BIN_EXE_mad"))
        .args(&args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let latest = killed.join("checkpoints/latest");
    wait_until("a checkpoint", || latest.exists());
    child.kill().unwrap(); // SIGKILL
    assert!(
        !child.wait().unwrap().success(),
        "the run finished before it could be killed"
    );
    assert!(
        !killed.join("q.safetensors").exists(),
        "a killed run wrote no model"
    );

    args.push("--resume");
    let out = ok(&args);
    assert!(out.contains("(resumed at "), "{out}");
    for f in ["q.safetensors", "episodes.csv", "metrics.csv"] {
        assert_eq!(
            std::fs::read(straight.join(f)).unwrap(),
            std::fs::read(killed.join(f)).unwrap(),
            "{f} differs after the resume"
        );
    }
}

#[test]
fn learning_collectors_record_after_their_warmup() {
    let d = dir("agent-collect");
    let data = d.join("cp.npz");
    let out = ok(&[
        "collect",
        "--env",
        "CartPole-v0",
        "--policy",
        "ddqn",
        "--episodes",
        "4",
        "--warmup-episodes",
        "3",
        "--out",
        s(&data),
    ]);
    assert!(
        out.contains("collected 4 trajectories (after 3 warm-up episodes)"),
        "{out}"
    );
    let info = ok(&["data", "info", s(&data)]);
    assert!(info.contains("ddqn"), "{info}");

    let err = fails(&[
        "collect",
        "--env",
        "CartPole-v0",
        "--episodes",
        "4",
        "--warmup-episodes",
        "3",
        "--out",
        s(&data),
    ]);
    assert!(err.contains("applies to learning agents"), "{err}");
    let err = fails(&[
        "collect",
        "--env",
        "CartPole-v0",
        "--policy",
        "ddqn",
        "--episodes",
        "2",
        "--energy-shaping",
        "100",
        "--out",
        s(&data),
    ]);
    assert!(err.contains("MountainCar-v0 and Acrobot-v1 only"), "{err}");
}

#[test]
fn bad_agent_input_fails_with_the_cause_and_a_hint() {
    let d = dir("agent-bad");
    let out = d.join("run");
    let err = fails(&[
        "agent",
        "train",
        "--algo",
        "ddqn",
        "--env",
        "Pendulum-v0",
        "--env-steps",
        "100",
        "--out",
        s(&out),
    ]);
    assert!(err.contains("DDQN needs discrete actions"), "{err}");
    let err = fails(&[
        "agent",
        "train",
        "--algo",
        "ddpg",
        "--env",
        "CartPole-v0",
        "--env-steps",
        "100",
        "--out",
        s(&out),
    ]);
    assert!(err.contains("DDPG needs continuous actions"), "{err}");
    let err = fails(&[
        "agent",
        "train",
        "--env",
        "CartPole-v0",
        "--env-steps",
        "100",
        "--shaping",
        s(&d.join("no-phi")),
        "--out",
        s(&out),
    ]);
    assert!(
        err.contains("does not exist") && err.contains("mad embed train"),
        "{err}"
    );
    let err = fails(&[
        "agent",
        "train",
        "--env",
        "CartPole-v0",
        "--env-steps",
        "100",
        "--shaping",
        s(&d.join("no-phi")),
        "--goal",
        "0,x",
        "--out",
        s(&out),
    ]);
    assert!(err.contains("\"x\" is not a number"), "{err}");
    let err = fails(&["agent", "train", "--env", "NoSuchEnv-v9", "--out", s(&out)]);
    assert!(err.contains("NoSuchEnv-v9"), "{err}");
    let cfg = d.join("cfg.json");
    std::fs::write(&cfg, r#"{"gamma": 2.0}"#).unwrap();
    let err = fails(&[
        "agent",
        "train",
        "--env",
        "CartPole-v0",
        "--config",
        s(&cfg),
        "--out",
        s(&out),
    ]);
    assert!(err.contains("gamma"), "{err}");
    assert!(!out.exists() || std::fs::read_dir(&out).unwrap().next().is_none());
}
