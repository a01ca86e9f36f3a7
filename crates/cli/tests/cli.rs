//! The `mad` binary end to end: real processes, real files, exit codes and messages.

mod common;
use common::{dir, fails, ok, s};
use std::path::{Path, PathBuf};

/// A file path in this process's scratch folder (names are distinct per test).
fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("mad-cli-files-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

#[test]
fn envs_lists_every_env_with_spaces_and_limits() {
    let out = ok(&["envs"]);
    for id in mad_envs::EnvId::BUILTIN {
        assert!(out.contains(&id.name()), "{out}");
    }
    assert!(out.contains("Discrete(3)") && out.contains("Box([-2], [2], [1])"));
}

#[test]
fn unknown_env_ids_and_malformed_maps_fail_clearly() {
    let err = fails(&["rollout", "--env", "CartPole-v9", "--episodes", "1"]);
    assert!(
        err.contains("unknown environment id `CartPole-v9`") && err.contains("CartPole-v1"),
        "{err}"
    );
    let map = tmp("ragged.txt");
    std::fs::write(&map, "###\n#.\n###\n").unwrap();
    let err = fails(&["rollout", "--env", &format!("grid:{}", s(&map))]);
    assert!(err.contains("line 2, column 3"), "{err}");
}

#[test]
fn rollout_prints_per_episode_return_and_length() {
    let out = ok(&[
        "rollout",
        "--env",
        "CartPole-v1",
        "--policy",
        "random",
        "--episodes",
        "3",
        "--seed",
        "4",
    ]);
    assert_eq!(
        out.lines().filter(|l| l.contains("terminated")).count(),
        3,
        "{out}"
    );
    assert!(out.contains("3 episodes, return"));
    assert_eq!(
        out,
        ok(&[
            "rollout",
            "--env",
            "CartPole-v1",
            "--episodes",
            "3",
            "--seed",
            "4"
        ]),
        "seeded"
    );
}

#[test]
fn collect_then_info_works_for_every_env() {
    for id in mad_envs::EnvId::BUILTIN {
        let name = id.name();
        let file = tmp(&format!("{name}.npz"));
        ok(&[
            "collect",
            "--env",
            &name,
            "--episodes",
            "3",
            "--max-steps",
            "20",
            "--seed",
            "1",
            "--out",
            s(&file),
        ]);
        let json: serde_json::Value =
            serde_json::from_str(&ok(&["data", "info", s(&file), "--json"])).unwrap();
        assert_eq!(json["env_id"], name.as_str());
        assert_eq!(json["n_trajectories"], 3);
        let grid = matches!(name.as_str(), "GridWorld-v0" | "KeyDoor-v0");
        assert_eq!(
            json["free_cells_visited"].is_number(),
            grid,
            "{name}: {json}"
        );
        let table = ok(&["data", "info", s(&file)]);
        assert!(table.contains("avg trajectory reward"), "{table}");
    }
}

#[test]
fn bad_dataset_files_fail_with_the_file_named() {
    let bad = tmp("corrupt.npz");
    std::fs::write(&bad, b"PK\x03\x04 not really a zip").unwrap();
    let err = fails(&["data", "info", s(&bad)]);
    assert!(
        err.contains("corrupt.npz") && err.contains("not a readable .npz"),
        "{err}"
    );
    let err = fails(&[
        "collect",
        "--env",
        "GridWorld-v0",
        "--episodes",
        "0",
        "--out",
        s(&tmp("x.npz")),
    ]);
    assert!(
        err.contains("--episodes 0") && err.contains("must be at least 1"),
        "{err}"
    );
}

fn authors_file(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../data/authors/{name}.npz"))
}

#[test]
fn data_info_reads_table_1_both_ways_and_files_of_envs_mad_lacks() {
    let out = ok(&["data", "info", s(&authors_file("CartPole"))]);
    assert!(out.contains("avg trajectory reward    88.420"), "{out}");
    assert!(
        out.contains("states avg / min / max   89.42 / 11 / 172"),
        "{out}"
    );
    let out = ok(&["data", "info", s(&authors_file("KeyDoorPos"))]);
    assert!(
        out.contains("MiniGrid-Onlykey-5x5-v0 (unknown: not an env of mad's"),
        "{out}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&ok(&["data", "info", s(&authors_file("Reach")), "--json"])).unwrap();
    assert_eq!(json["env_registered"], false);
    assert_eq!(json["max_states"], 101);
}

#[test]
fn data_replay_measures_and_refuses_only_input_it_cannot_replay() {
    let out = ok(&["data", "replay", s(&authors_file("MountainCar"))]);
    assert!(out.contains("16326 of 16326 (100.00%)"), "{out}");
    assert!(out.contains("max        mean         p99"), "{out}");
    // A mismatch is a measurement, not a failure.
    let out = ok(&[
        "data",
        "replay",
        s(&authors_file("Reach")),
        "--env",
        "SawyerReachXYZ-v0",
        "--action-columns",
        "0,1,2",
        "--obs-offset=-1.34185481,-0.14910051,-0.33470719",
        "--json",
    ]);
    let json: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(json["n_within_tolerance"], 0);
    assert!(json["n_replayed"].as_u64().unwrap() > 0);
    // Input it cannot replay is an error that says what to do.
    let err = fails(&["data", "replay", s(&authors_file("Pendulum"))]);
    assert!(
        err.contains("Pendulum.npz: pass --clip-actions") && err.contains("row 229"),
        "{err}"
    );
    let err = fails(&["data", "replay", s(&authors_file("KeyDoorPos"))]);
    assert!(
        err.contains("`MiniGrid-Onlykey-5x5-v0` is not one mad registers") && err.contains("--env"),
        "{err}"
    );
    let err = fails(&[
        "data",
        "replay",
        s(&authors_file("Reach")),
        "--env",
        "SawyerReachXYZ-v0",
        "--action-columns",
        "0,1,7",
    ]);
    assert!(
        err.contains("--action-columns: column 7 does not exist"),
        "{err}"
    );
    let err = fails(&[
        "data",
        "replay",
        s(&authors_file("CartPole")),
        "--tolerance=-1",
    ]);
    assert!(
        err.contains("--tolerance: must be a finite distance"),
        "{err}"
    );
}

#[test]
fn ogbench_import_from_a_numpy_file() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../mad/tests/fixtures/ogbench_grid.npz");
    let out = tmp("imported.npz");
    let msg = ok(&[
        "data",
        "import",
        s(&src),
        "--format",
        "ogbench",
        "--env",
        "GridWorld-v0",
        "--out",
        s(&out),
    ]);
    assert!(
        msg.contains("imported 3 trajectories, 12 transitions"),
        "{msg}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&ok(&["data", "info", s(&out), "--json"])).unwrap();
    assert_eq!(json["n_transitions"], 12);
    // The same file against an env with another observation width is refused.
    let err = fails(&[
        "data",
        "import",
        s(&src),
        "--env",
        "KeyDoor-v0",
        "--out",
        s(&tmp("kd.npz")),
    ]);
    assert!(
        err.contains("`observations` has shape [15, 2]") && err.contains("[N, 3]"),
        "{err}"
    );
}

/// Issue 24: `mad collect --out runs/mc.npz`, the README's first step of the Python
/// section, works in a fresh checkout where `runs/` does not exist yet.
#[test]
fn an_out_file_in_a_folder_that_does_not_exist_yet_creates_it() {
    let d = dir("out-parent");
    let out = d.join("runs/nested/grid.npz");
    ok(&[
        "collect",
        "--env",
        "GridWorld-v0",
        "--episodes",
        "2",
        "--max-steps",
        "10",
        "--seed",
        "0",
        "--out",
        s(&out),
    ]);
    assert!(out.is_file());
}
