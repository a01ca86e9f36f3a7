//! A battery of bad input to the real binary: every case must end in an ordinary error
//! (exit 1 with a message), never a panic (101), an abort (134, e.g. a failed allocation)
//! or a kill (137, or a signal). The cases marked "regression" aborted or panicked before
//! the sizes were bounded and model directories checked against their weights.

mod common;
use common::{dir, mad, ok, s, train_quick_phi_rho};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Run `mad args` and require an ordinary failure; its stderr.
fn refused(args: &[&str]) -> String {
    let out = mad(args);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    match out.status.code() {
        Some(1) => {}
        Some(2) if !args.is_empty() => {} // clap's usage errors
        other => panic!("mad {args:?} ended with {other:?} (a panic, abort or signal):\n{stderr}"),
    }
    assert!(!stderr.trim().is_empty(), "mad {args:?} failed silently");
    assert!(!stderr.contains("panicked"), "mad {args:?}:\n{stderr}");
    stderr
}

/// A KeyDoor dataset, φ, ρ and a GCSL policy trained briefly, made once.
fn models() -> &'static (PathBuf, PathBuf, PathBuf, PathBuf) {
    static MODELS: OnceLock<(PathBuf, PathBuf, PathBuf, PathBuf)> = OnceLock::new();
    MODELS.get_or_init(|| {
        let d = dir("bad-inputs-models");
        let (data, phi, rho, gcsl) = (
            d.join("data.npz"),
            d.join("phi"),
            d.join("rho"),
            d.join("gcsl"),
        );
        ok(&[
            "collect",
            "--env",
            "KeyDoor-v0",
            "--episodes",
            "10",
            "--max-steps",
            "40",
            "--out",
            s(&data),
        ]);
        train_quick_phi_rho(&data, &phi, &rho, "20", "20");
        ok(&[
            "gcsl",
            "train",
            "--data",
            s(&data),
            "--out",
            s(&gcsl),
            "--preset",
            "quick",
            "--steps",
            "20",
        ]);
        (data, phi, rho, gcsl)
    })
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        if e.file_type().unwrap().is_file() {
            std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
        }
    }
}

/// A copy of `model` whose spec `file` has `value` at the JSON `pointer`.
fn edited(
    model: &Path,
    name: &str,
    file: &str,
    pointer: &str,
    value: serde_json::Value,
) -> PathBuf {
    let out = dir(name).join("model");
    copy_dir(model, &out);
    let path = out.join(file);
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    *v.pointer_mut(pointer)
        .unwrap_or_else(|| panic!("{file} has {pointer}")) = value;
    std::fs::write(&path, v.to_string()).unwrap();
    out
}

#[test]
fn regression_a_planner_of_8_tb_is_refused_naming_the_setting() {
    let (_, phi, rho, _) = models();
    let e = refused(&[
        "plan",
        "eval",
        "--env",
        "KeyDoor-v0",
        "--embedding",
        s(phi),
        "--dynamics",
        s(rho),
        "--episodes",
        "1",
        "--n-sequences",
        "1000000",
        "--horizon",
        "1000000",
    ]);
    assert!(e.contains("planner.n_sequences"), "{e}");
}

#[test]
fn the_graph_planner_needs_its_dataset_and_its_flags_need_it() {
    let (data, phi, rho, _) = models();
    let plan = |extra: &[&'static str]| -> Vec<&'static str> {
        let mut args = vec![
            "plan",
            "eval",
            "--env",
            "KeyDoor-v0",
            "--embedding",
            s(phi),
            "--dynamics",
            s(rho),
            "--episodes",
            "2",
        ];
        args.extend_from_slice(extra);
        args
    };
    let e = refused(&plan(&["--planner", "graph"]));
    assert!(e.contains("--data FILE"), "{e}");
    let e = refused(&plan(&["--waypoints", "10"]));
    assert!(
        e.contains("--waypoints") && e.contains("--planner graph"),
        "{e}"
    );
    // Regression: --jumps and --patience were accepted, and ignored, without the graph.
    for flag in [
        &["--jumps"][..],
        &["--patience", "5"],
        &["--speed-limit", "2"],
    ] {
        let e = refused(&plan(flag));
        assert!(e.contains(flag[0]) && e.contains("--planner graph"), "{e}");
    }
    let e = refused(&plan(&["--data", s(data)]));
    assert!(
        e.contains("--data") && e.contains("only by the graph planner"),
        "{e}"
    );
    let graph = plan(&["--planner", "graph", "--data", s(data)]);
    let cases: [(&[&str], &str); 7] = [
        (
            &["--waypoints", "0"],
            "--waypoints 0 (setting `planner.graph.n_waypoints`)",
        ),
        (&["--waypoints", "5000"], "mad::limits"),
        (
            &["--radius=-1"],
            "--radius -1 (setting `planner.graph.edges.max`)",
        ),
        (
            &["--steps", "0"],
            "--steps 0 (setting `planner.graph.edges.max`)",
        ),
        (
            &["--nearest", "0"],
            "--nearest 0 (setting `planner.graph.edges.k`)",
        ),
        (
            &["--detour=-1"],
            "--detour -1 (setting `planner.graph.detour`)",
        ),
        (
            &["--speed-limit", "0.5"],
            "--speed-limit 0.5 (setting `planner.graph.speed_limit`)",
        ),
    ];
    for (flags, named) in cases {
        let mut args = graph.clone();
        args.extend_from_slice(flags);
        let e = refused(&args);
        assert!(e.contains(named), "{flags:?}: {e}");
    }
    let missing = dir("bad-inputs-graph").join("none.npz");
    let mut args = plan(&["--planner", "graph", "--data"]);
    args.push(s(&missing));
    let e = refused(&args);
    assert!(e.contains("none.npz"), "{e}");
    // With its dataset it runs, and reports its graph.
    let mut args = graph.clone();
    args.push("--json");
    let out: serde_json::Value = serde_json::from_str(&ok(&args)).unwrap();
    assert!(
        out["graph"]["build"]["waypoints"].as_u64().unwrap() > 0,
        "{out}"
    );
    assert_eq!(out["planner"]["graph"]["edges"]["kind"], "steps");
    // The paper's planner reports none.
    let out: serde_json::Value = serde_json::from_str(&ok(&plan(&["--json"]))).unwrap();

    assert!(out.get("graph").is_none() && out["planner"].get("graph").is_none());
}

#[test]
fn regression_a_collection_of_10e12_episodes_is_refused_before_it_reserves() {
    // It reserved 10¹² × 501 rows up front and aborted (exit 134).
    let out = dir("bad-inputs-collect").join("data.npz");
    for episodes in ["1000000000000", "10000000"] {
        let e = refused(&[
            "collect",
            "--env",
            "CartPole-v1",
            "--episodes",
            episodes,
            "--out",
            s(&out),
        ]);
        assert!(e.contains("--episodes") && e.contains("mad::limits"), "{e}");
    }
    assert!(!out.exists());
    // The demo collects through the chain, and names its own flag too.
    let demo = dir("bad-inputs-collect").join("demo");
    let e = refused(&["demo", "--episodes", "1000000000000", "--out", s(&demo)]);
    assert!(e.contains("--episodes") && e.contains("mad::limits"), "{e}");
}

#[test]
fn regression_a_spec_listing_a_layer_of_1e11_is_refused_by_every_loader() {
    let (data, phi, rho, gcsl) = models();
    let huge = serde_json::Value::from(100_000_000_000u64);
    let obs = dir("bad-inputs-obs").join("obs.npy");
    // Two KeyDoor observations, written as numpy would.
    let header = "{'descr': '<f4', 'fortran_order': False, 'shape': (1, 3), }";
    let mut npy = b"\x93NUMPY\x01\x00".to_vec();
    let pad = 64 - (10 + header.len() + 1) % 64;
    let header = format!("{header}{}\n", " ".repeat(pad));
    npy.extend_from_slice(&(header.len() as u16).to_le_bytes());
    npy.extend_from_slice(header.as_bytes());
    for v in [0f32, 0.0, 0.0] {
        npy.extend_from_slice(&v.to_le_bytes());
    }
    std::fs::write(&obs, npy).unwrap();
    let bad_phi = edited(
        phi,
        "bad-phi",
        "embedding.json",
        "/network/sizes/1",
        huge.clone(),
    );
    let e = refused(&[
        "embed",
        "encode",
        "--model",
        s(&bad_phi),
        "--obs",
        s(&obs),
        "--out",
        s(&obs.with_extension("z.npy")),
    ]);
    assert!(e.contains("shape"), "{e}");
    let bad_rho = edited(
        rho,
        "bad-rho",
        "dynamics.json",
        "/network/head/sizes/1",
        huge.clone(),
    );
    let e = refused(&[
        "plan",
        "eval",
        "--env",
        "KeyDoor-v0",
        "--embedding",
        s(phi),
        "--dynamics",
        s(&bad_rho),
        "--episodes",
        "1",
    ]);
    assert!(e.contains("shape"), "{e}");
    let bad_gcsl = edited(gcsl, "bad-gcsl", "gcsl.json", "/network/sizes/1", huge);
    let e = refused(&[
        "eval",
        "--env",
        "KeyDoor-v0",
        "--policy",
        &format!("gcsl:{}", s(&bad_gcsl)),
        "--episodes",
        "1",
    ]);
    assert!(e.contains("shape"), "{e}");
    let _ = data;
}

#[test]
fn regression_a_policy_of_another_env_is_refused() {
    let (_, phi, rho, gcsl) = models();
    for policy in [
        format!("plan-dist:{},{}", s(phi), s(rho)),
        format!("gcsl:{}", s(gcsl)),
    ] {
        let e = refused(&[
            "eval",
            "--env",
            "GridWorld-v0",
            "--policy",
            &policy,
            "--episodes",
            "1",
        ]);
        assert!(
            e.contains("KeyDoor-v0") && e.contains("GridWorld-v0"),
            "{policy}: {e}"
        );
    }
}

#[test]
fn regression_settings_too_large_to_allocate_are_refused_naming_the_setting() {
    let (data, phi, _, _) = models();
    let d = dir("bad-inputs-config");
    let cases: [(&str, &str, &str); 6] = [
        ("embed", r#"{"batch_size": 1000000000000}"#, "batch_size"),
        ("embed", r#"{"hidden": [100000000000]}"#, "hidden"),
        ("embed", r#"{"schedule": {"steps": -5}}"#, "schedule.steps"),
        (
            "dynamics",
            r#"{"head_hidden": [100000000000]}"#,
            "head_hidden",
        ),
        (
            "agent",
            r#"{"replay": {"capacity": 1000000000000}}"#,
            "replay.capacity",
        ),
        ("gcsl", r#"{"batch_size": 1000000000000}"#, "batch_size"),
    ];
    for (i, (command, config, setting)) in cases.into_iter().enumerate() {
        let cfg = d.join(format!("cfg{i}.json"));
        std::fs::write(&cfg, config).unwrap();
        let out = d.join(format!("out{i}"));
        let e = match command {
            "embed" => refused(&[
                "embed",
                "train",
                "--data",
                s(data),
                "--out",
                s(&out),
                "--config",
                s(&cfg),
                "--steps",
                "2",
            ]),
            "dynamics" => refused(&[
                "dynamics",
                "train",
                "--data",
                s(data),
                "--embedding",
                s(phi),
                "--out",
                s(&out),
                "--config",
                s(&cfg),
                "--steps",
                "2",
            ]),
            "gcsl" => refused(&[
                "gcsl",
                "train",
                "--data",
                s(data),
                "--out",
                s(&out),
                "--config",
                s(&cfg),
                "--steps",
                "2",
            ]),
            _ => refused(&[
                "agent",
                "train",
                "--env",
                "CartPole-v0",
                "--out",
                s(&out),
                "--config",
                s(&cfg),
            ]),
        };
        assert!(e.contains(&format!("`{setting}`")), "{config}: {e}");
        assert!(!e.contains("column"), "{config}: {e}");
    }
}

#[test]
fn missing_corrupted_and_malformed_inputs_are_errors() {
    let (data, phi, rho, _) = models();
    let d = dir("bad-inputs-files");
    let garbage = d.join("garbage.npz");
    std::fs::write(&garbage, b"PK\x03\x04 not really a zip").unwrap();
    let truncated = d.join("truncated.npz");
    let bytes = std::fs::read(data).unwrap();
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    let nothing = d.join("nothing");
    let cases: Vec<Vec<&str>> = vec![
        vec!["data", "info", s(&garbage)],
        vec!["data", "info", s(&truncated)],
        vec!["data", "info", s(&nothing)],
        vec![
            "embed",
            "encode",
            "--model",
            s(&nothing),
            "--obs",
            s(&garbage),
            "--out",
            s(&nothing),
        ],
        vec![
            "embed",
            "encode",
            "--model",
            s(phi),
            "--obs",
            s(&garbage),
            "--out",
            s(&nothing),
        ],
        vec![
            "embed",
            "train",
            "--data",
            s(&truncated),
            "--out",
            s(&nothing),
            "--steps",
            "2",
        ],
        vec![
            "embed",
            "train",
            "--data",
            s(data),
            "--out",
            s(&nothing),
            "--steps",
            "0",
        ],
        vec![
            "plan",
            "eval",
            "--env",
            "KeyDoor-v0",
            "--embedding",
            s(phi),
            "--dynamics",
            s(rho),
            "--episodes",
            "0",
        ],
        vec![
            "plan",
            "eval",
            "--env",
            "KeyDoor-v0",
            "--embedding",
            s(phi),
            "--dynamics",
            s(rho),
            "--episodes",
            "1",
            "--n-sequences",
            "0",
        ],
        vec![
            "plan",
            "eval",
            "--env",
            "NoSuchEnv-v9",
            "--embedding",
            s(phi),
            "--dynamics",
            s(rho),
            "--episodes",
            "1",
        ],
        vec![
            "collect",
            "--env",
            "KeyDoor-v0",
            "--episodes",
            "0",
            "--out",
            s(&nothing),
        ],
        vec![
            "eval",
            "--env",
            "KeyDoor-v0",
            "--policy",
            "ddqn:/no/such/dir",
            "--episodes",
            "1",
        ],
        vec![
            "eval",
            "--env",
            "KeyDoor-v0",
            "--policy",
            "bogus",
            "--episodes",
            "1",
        ],
        vec![
            "embed",
            "train",
            "--data",
            s(data),
            "--out",
            s(&nothing),
            "--config",
            s(&garbage),
        ],
    ];
    for args in cases {
        refused(&args);
    }
}
