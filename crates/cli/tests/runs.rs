//! Output directories and errors as a user meets them: a second run never silently reuses
//! a directory, `--overwrite` replaces it only when it finishes, `--config` merges deeply,
//! error causes print once, and flags that used to panic are refused or handled.

mod common;
use common::{dir, fails, mad, ok, s};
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
