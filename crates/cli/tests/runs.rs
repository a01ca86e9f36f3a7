//! Output directories and errors as a user meets them: a second run never silently reuses
//! a directory, `--overwrite` replaces it only when it finishes, `--config` merges deeply,
//! error causes print once, and flags that used to panic are refused or handled.

mod common;
use common::{dir, fails, interrupt, mad, ok, s, wait_until};
use std::path::Path;

fn grid_data(d: &Path) -> std::path::PathBuf {
    let data = d.join("grid.npz");
    ok(&[
        "collect",
        "--env",
        "KeyDoor-v0",
        "--episodes",
        "8",
        "--max-steps",
        "40",
        "--out",
        s(&data),
    ]);
    data
}

fn train_phi(data: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "embed",
        "train",
        "--data",
        s(data),
        "--out",
        s(out),
        "--preset",
        "quick",
        "--steps",
        "100",
    ];
    args.extend_from_slice(extra);
    mad(&args)
}

#[test]
fn a_second_run_refuses_the_directory_and_overwrite_replaces_it_at_the_end() {
    let d = dir("second-run");
    let data = grid_data(&d);
    let phi = d.join("phi");
    assert!(train_phi(&data, &phi, &[]).status.success());
    let config_before = std::fs::read(phi.join("config.json")).unwrap();
    let weights_before = std::fs::read(phi.join("weights.safetensors")).unwrap();

    // Refused, and nothing in the directory changed.
    let out = train_phi(&data, &phi, &["--seed", "5"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("already holds a run"), "{err}");
    assert!(
        err.contains("--resume") && err.contains("--overwrite"),
        "{err}"
    );
    assert_eq!(
        std::fs::read(phi.join("config.json")).unwrap(),
        config_before
    );
    assert_eq!(
        std::fs::read(phi.join("weights.safetensors")).unwrap(),
        weights_before
    );

    // Overwrite: a new model (another seed), the old one gone, no staging left behind.
    let out = train_phi(&data, &phi, &["--seed", "5", "--overwrite"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_ne!(
        std::fs::read(phi.join("weights.safetensors")).unwrap(),
        weights_before
    );
    let config: serde_json::Value =
        serde_json::from_slice(&std::fs::read(phi.join("config.json")).unwrap()).unwrap();
    assert_eq!(config["seed"], 5);
    let leftovers: Vec<_> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(".phi"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");

    // --resume of a finished run without checkpoints: a clear error.
    let err = fails(&[
        "embed",
        "train",
        "--data",
        s(&data),
        "--out",
        s(&d.join("fresh")),
        "--resume",
    ]);
    assert!(err.contains("holds no checkpoint"), "{err}");

    // The demo and plan eval keep the same rule.
    let demo = d.join("demo");
    std::fs::create_dir_all(&demo).unwrap();
    std::fs::write(demo.join("report.json"), "{}").unwrap();
    let err = fails(&["demo", "--out", s(&demo)]);
    assert!(
        err.contains("already holds a run") && err.contains("--overwrite"),
        "{err}"
    );
}

#[test]
fn config_files_merge_nested_settings() {
    let d = dir("deep-merge");
    let data = grid_data(&d);
    let cfg = d.join("cfg.json");
    std::fs::write(
        &cfg,
        r#"{"optimizer": {"lr": 0.001}, "schedule": {"log_every": 25}}"#,
    )
    .unwrap();
    let phi = d.join("phi");
    let out = train_phi(&data, &phi, &["--config", s(&cfg)]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let config: serde_json::Value =
        serde_json::from_slice(&std::fs::read(phi.join("config.json")).unwrap()).unwrap();
    assert_eq!(config["config"]["optimizer"]["lr"], 0.001);
    assert_eq!(config["config"]["optimizer"]["kind"], "adam_w");
    assert_eq!(config["config"]["schedule"]["log_every"], 25);
    std::fs::write(&cfg, r#"{"schedule": {"checkpoint_every": 30}}"#).unwrap();
    let out = train_phi(&data, &d.join("bad"), &["--config", s(&cfg)]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("schedule.checkpoint_every"), "{err}");
}

#[test]
fn an_error_prints_its_cause_once() {
    let err = fails(&["data", "info", "definitely-not-here.npz"]);
    assert_eq!(err.matches("No such file or directory").count(), 1, "{err}");
}

#[test]
fn a_long_horizon_without_replacement_is_planned_not_a_panic() {
    let d = dir("horizon");
    let data = grid_data(&d);
    let phi = d.join("phi");
    assert!(train_phi(&data, &phi, &[]).status.success());
    let rho = d.join("rho");
    ok(&[
        "dynamics",
        "train",
        "--data",
        s(&data),
        "--embedding",
        s(&phi),
        "--out",
        s(&rho),
        "--preset",
        "quick",
        "--steps",
        "50",
    ]);
    let plan = |horizon: &str, n_sequences: &str| {
        mad(&[
            "plan",
            "eval",
            "--env",
            "KeyDoor-v0",
            "--embedding",
            s(&phi),
            "--dynamics",
            s(&rho),
            "--episodes",
            "1",
            "--horizon",
            horizon,
            "--n-sequences",
            n_sequences,
            "--without-replacement",
        ])
    };
    let out = plan("64", "4");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let out = plan("1", "5");
    assert!(
        !out.status.success(),
        "5 distinct sequences of horizon 1 cannot exist"
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("planner.without_replacement"), "{err}");
}

/// Two `embed train --out SAME` started at once: before the run directory's lock, both
/// could pass the occupancy check and both exit 0, the directory ending up with one of
/// them and the other's result lost (issue 30, item 9).
#[test]
fn two_trainings_on_one_directory_at_once_one_runs_and_the_other_is_refused() {
    let d = dir("two-at-once");
    let data = grid_data(&d);
    let train = |out: &Path, seed: &str| {
        std::process::Command::new(env!("CARGO_BIN_EXE_mad"))
            .args([
                "embed",
                "train",
                "--data",
                s(&data),
                "--out",
                s(out),
                "--preset",
                "quick",
                "--steps",
                "1500",
                "--seed",
                seed,
            ])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap()
    };
    for attempt in 0..3 {
        let same = d.join(format!("same-{attempt}"));
        let children = [train(&same, "0"), train(&same, "1")];
        let outputs: Vec<_> = children
            .into_iter()
            .map(|c| c.wait_with_output().unwrap())
            .collect();
        let ran: Vec<usize> = (0..2).filter(|&i| outputs[i].status.success()).collect();
        assert_eq!(ran.len(), 1, "exactly one of the two runs proceeds");
        let (winner, loser) = (ran[0], 1 - ran[0]);
        let err = String::from_utf8_lossy(&outputs[loser].stderr);
        assert!(
            err.contains("is in use by another run") || err.contains("already holds a run"),
            "{err}"
        );
        // The directory holds the winner's run, whole: its seed, and the weights a run of
        // that seed alone makes.
        let config: serde_json::Value =
            serde_json::from_slice(&std::fs::read(same.join("config.json")).unwrap()).unwrap();
        assert_eq!(config["seed"], winner);
        let alone = d.join(format!("alone-{attempt}"));
        assert!(train(&alone, &winner.to_string()).wait().unwrap().success());
        for file in ["weights.safetensors", "embedding.json", "metrics.csv"] {
            assert_eq!(
                std::fs::read(same.join(file)).unwrap(),
                std::fs::read(alone.join(file)).unwrap(),
                "{file}"
            );
        }
        let left: Vec<_> = std::fs::read_dir(&d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".lock"))
            .collect();
        assert!(left.is_empty(), "no lock is left behind: {left:?}");
    }
}

/// Every file under `dir`, by path relative to it, with its bytes.
fn snapshot(dir: &Path) -> Vec<(std::path::PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                todo.push(p);
            } else {
                out.push((
                    p.strip_prefix(dir).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                ));
            }
        }
    }
    out.sort();
    out
}

/// Ctrl-C to `embed train --overwrite` killed it outright (no stop flag), leaving
/// `.DIR.overwrite/` behind (issue 30, item 12): it now stops, removes its staging
/// directory, and the old directory stays exactly as it was.
#[test]
fn ctrl_c_to_an_overwriting_run_leaves_the_old_directory_whole_and_nothing_beside_it() {
    let d = dir("overwrite-ctrl-c");
    let data = grid_data(&d);
    let phi = d.join("phi");
    assert!(train_phi(&data, &phi, &[]).status.success());
    let before = snapshot(&phi);
    let cfg = d.join("cfg.json");
    std::fs::write(
        &cfg,
        r#"{"schedule": {"checkpoint_every": 200, "log_every": 50}}"#,
    )
    .unwrap();
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_mad"))
        .args([
            "embed",
            "train",
            "--data",
            s(&data),
            "--out",
            s(&phi),
            "--preset",
            "quick",
            "--config",
            s(&cfg),
            "--steps",
            "200000",
            "--seed",
            "4",
            "--overwrite",
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let staging = d.join(".phi.overwrite");
    wait_until("the staging directory's first checkpoint", || {
        staging.join("checkpoints/latest").exists()
    });
    interrupt(&child);
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{stderr}");
    assert!(stderr.contains("keeps what it held"), "{stderr}");
    assert!(!stderr.contains("--resume"), "nothing to resume: {stderr}");
    assert_eq!(
        snapshot(&phi),
        before,
        "the old directory is exactly as it was"
    );
    let beside: Vec<_> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(".phi"))
        .collect();
    assert!(beside.is_empty(), "left beside it: {beside:?}");
}

/// A refused `--resume` deleted `metrics.jsonl` before it was refused, and a finished run
/// was refused only for want of a checkpoint, or trained again from its last one (issue
/// 30, item 10): a finished run is now refused as such, and nothing in it changes.
#[test]
fn resume_of_a_finished_run_is_refused_and_changes_nothing() {
    let d = dir("resume-finished");
    let data = grid_data(&d);
    let cfg = d.join("cfg.json");
    std::fs::write(&cfg, r#"{"schedule": {"checkpoint_every": 50}}"#).unwrap();
    let no_checkpoints = d.join("cfg-none.json");
    std::fs::write(
        &no_checkpoints,
        r#"{"schedule": {"checkpoint_every": null}}"#,
    )
    .unwrap();
    for (name, config) in [("with", &cfg), ("without", &no_checkpoints)] {
        let phi = d.join(name);
        assert!(train_phi(&data, &phi, &["--config", s(config)])
            .status
            .success());
        assert!(phi.join("metrics.jsonl").exists());
        let before = snapshot(&phi);
        for seed in ["0", "7"] {
            let out = train_phi(
                &data,
                &phi,
                &["--config", s(config), "--resume", "--seed", seed],
            );
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(!out.status.success(), "{name}: {err}");
            assert!(
                err.contains("already finished; nothing to resume"),
                "{name}: {err}"
            );
            assert!(err.contains("--overwrite"), "{err}");
            assert_eq!(
                snapshot(&phi),
                before,
                "{name}: the refused resume changed files"
            );
        }
    }
}
