//! Issue 24, "settings mean one thing": flag > config > preset, a flag counts only when
//! typed, messages name what the user typed, outputs are not replaced silently, inputs
//! outside the env's bounds are refused with the bounds.

mod common;
use common::{dir, fails, ok, s};
use std::path::Path;

fn agent(out: &Path, env: &str, extra: &[&str]) -> Vec<String> {
    let mut a: Vec<String> = ["agent", "train", "--env", env, "--out", s(out)]
        .iter()
        .map(|x| x.to_string())
        .collect();
    a.extend(extra.iter().map(|x| x.to_string()));
    a
}

fn args(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

/// `--env-steps` used to override the config's `schedule.steps` whether typed or not.
#[test]
fn agent_train_takes_its_steps_from_the_config_unless_the_flag_is_typed() {
    let d = dir("agent-config-steps");
    let config = d.join("steps.json");
    std::fs::write(&config, r#"{"schedule": {"steps": 300}}"#).unwrap();
    let out = ok(&args(&agent(
        &d.join("from-config"),
        "CartPole-v0",
        &["--config", s(&config)],
    )));
    assert!(out.contains(": 300 env steps"), "{out}");
    let out = ok(&args(&agent(
        &d.join("from-flag"),
        "CartPole-v0",
        &["--config", s(&config), "--env-steps", "200"],
    )));
    assert!(out.contains(": 200 env steps"), "{out}");
    // An invalid value is named as the user gave it: the flag, or the setting and file.
    let err = fails(&args(&agent(
        &d.join("zero-flag"),
        "CartPole-v0",
        &["--env-steps", "0"],
    )));
    assert!(err.contains("invalid --env-steps 0"), "{err}");
    let zero = d.join("zero.json");
    std::fs::write(&zero, r#"{"schedule": {"steps": 0}}"#).unwrap();
    let err = fails(&args(&agent(
        &d.join("zero-config"),
        "CartPole-v0",
        &["--config", s(&zero)],
    )));
    assert!(
        err.contains(&format!("`schedule.steps` (in {})", zero.display())),
        "{err}"
    );
}

#[test]
fn a_shaping_goal_outside_the_observation_bounds_is_refused_with_them() {
    let d = dir("goal-bounds");
    let err = fails(&args(&agent(
        &d.join("run"),
        "MountainCar-v0",
        &["--shaping", s(&d.join("phi")), "--goal", "0.5,0.5"],
    )));
    assert!(
        err.contains(
            "--goal: component 1 is 0.5, outside the env's observation bounds [-0.07, 0.07]"
        ),
        "{err}"
    );
}

#[test]
fn collect_refuses_an_existing_out_file_unless_told_to_overwrite() {
    let d = dir("collect-existing");
    let out = d.join("grid.npz");
    let collect = |extra: &[&str]| {
        let mut a = vec![
            "collect",
            "--env",
            "GridWorld-v0",
            "--episodes",
            "2",
            "--max-steps",
            "10",
            "--out",
            s(&out),
        ];
        a.extend_from_slice(extra);
        a.iter().map(|x| x.to_string()).collect::<Vec<_>>()
    };
    ok(&args(&collect(&[])));
    let before = std::fs::read(&out).unwrap();
    let err = fails(&args(&collect(&["--seed", "1"])));
    assert!(
        err.contains("already exists") && err.contains("--overwrite"),
        "{err}"
    );
    assert!(
        !err.contains("--resume"),
        "collect takes no --resume: {err}"
    );
    assert_eq!(std::fs::read(&out).unwrap(), before, "the file is kept");
    ok(&args(&collect(&["--seed", "1", "--overwrite"])));
    assert_ne!(std::fs::read(&out).unwrap(), before);
}

#[test]
fn import_refuses_observations_outside_the_envs_bounds_and_an_existing_out() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../mad/tests/fixtures/ogbench_grid.npz");
    let d = dir("import-bounds");
    let err = fails(&[
        "data",
        "import",
        s(&src),
        "--env",
        "GridWorld-v1",
        "--out",
        s(&d.join("v1.npz")),
    ]);
    assert!(
        err.contains("observation row 0")
            && err.contains("outside the env's observation bounds [-10, 10]"),
        "{err}"
    );
    let out = d.join("v0.npz");
    let import = |extra: &[&str]| {
        let mut a = vec![
            "data",
            "import",
            s(&src),
            "--env",
            "GridWorld-v0",
            "--out",
            s(&out),
        ];
        a.extend_from_slice(extra);
        a.iter().map(|x| x.to_string()).collect::<Vec<_>>()
    };
    ok(&args(&import(&[])));
    let err = fails(&args(&import(&[])));
    assert!(err.contains("already exists"), "{err}");
    ok(&args(&import(&["--overwrite"])));
}

#[test]
fn agent_plot_refuses_runs_of_different_envs_in_one_curve() {
    let d = dir("plot-envs");
    let config = d.join("steps.json");
    std::fs::write(&config, r#"{"schedule": {"steps": 250}}"#).unwrap();
    for env in ["CartPole-v0", "CartPole-v1"] {
        ok(&args(&agent(&d.join(env), env, &["--config", s(&config)])));
    }
    let runs = format!(
        "DDQN={},{}",
        s(&d.join("CartPole-v0")),
        s(&d.join("CartPole-v1"))
    );
    let err = fails(&[
        "agent",
        "plot",
        "--run",
        &runs,
        "--out",
        s(&d.join("mixed.png")),
    ]);
    assert!(err.contains("different envs"), "{err}");
    ok(&[
        "agent",
        "plot",
        "--run",
        &format!("v0={}", s(&d.join("CartPole-v0"))),
        "--run",
        &format!("v1={}", s(&d.join("CartPole-v1"))),
        "--out",
        s(&d.join("apart.png")),
    ]);
}

#[test]
fn a_fresh_plan_says_where_its_throughputs_were_measured() {
    let d = dir("plan-source");
    let out = ok(&[
        "experiment",
        "paper",
        "--out",
        s(&d.join("suite")),
        "--no-run",
        "--jobs",
        "2",
    ]);
    assert!(
        out.contains("estimates from built-in throughputs from done markers"),
        "{out}"
    );
}
