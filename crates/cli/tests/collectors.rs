//! `mad collect` with the learning collectors: our default collector writes the same
//! files as before the authors' collectors existed (fixtures in
//! `tests/fixtures/default-collectors`; byte for byte for the DDQN ones, to float rounding
//! for DDPG's continuous actions), and `--collector authors` runs them, caps
//! Acrobot's episodes at 201 steps, names itself in the dataset and refuses a random
//! policy.

mod common;

use common::{dir, fails, ok, s};
use std::path::Path;

fn fixture(name: &str) -> Vec<u8> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/default-collectors")
        .join(name);
    std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The DDPG collection against its fixture: the same trajectories, ends, action and
/// metadata, every float within 1e-4. Its continuous actions carry the networks' float
/// arithmetic straight into the data, and that arithmetic is not bit-identical across
/// CPUs: the GEMM crate picks its microkernel (AVX2+FMA or AVX-512) at run time, and the
/// fixture, written on another machine, differs here from the same code's output by at
/// most 8e-6. A change to what the collector does moves these values by far more.
fn assert_same_up_to_rounding(path: &Path, name: &str) {
    use mad::data::npz::read_npz;
    use mad::data::Actions;
    let fixture_path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/default-collectors")
        .join(name);
    let (got, want) = (read_npz(path).unwrap(), read_npz(&fixture_path).unwrap());
    let close = |what: &str, a: &[f32], b: &[f32]| {
        assert_eq!(a.len(), b.len(), "{name}: {what} lengths");
        let worst = a
            .iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0f32, f32::max);
        assert!(worst <= 1e-4, "{name}: {what} differ by up to {worst}");
    };
    assert_eq!(got.ends(), want.ends(), "{name}: trajectories");
    assert_eq!(got.terminated(), want.terminated(), "{name}: terminations");
    assert_eq!(got.truncated(), want.truncated(), "{name}: truncations");
    close("observations", got.observations(), want.observations());
    close("rewards", got.rewards(), want.rewards());
    match (got.actions(), want.actions()) {
        (Actions::Continuous { dim: a, values: x }, Actions::Continuous { dim: b, values: y }) => {
            assert_eq!(a, b, "{name}: action width");
            close("actions", x, y);
        }
        _ => panic!("{name}: DDPG collects continuous actions"),
    }
}

#[test]
fn the_default_collectors_write_the_same_bytes_as_before() {
    let d = dir("collect-default");
    let runs: [(&str, &[&str]); 3] = [
        (
            "ddqn-cartpole.npz",
            &[
                "--env",
                "CartPole-v0",
                "--policy",
                "ddqn",
                "--episodes",
                "3",
                "--warmup-episodes",
                "2",
                "--seed",
                "1",
            ],
        ),
        (
            "ddqn-mountaincar.npz",
            &[
                "--env",
                "MountainCar-v0",
                "--policy",
                "ddqn",
                "--episodes",
                "1",
                "--warmup-episodes",
                "1",
                "--seed",
                "2",
            ],
        ),
        (
            "ddpg-pendulum.npz",
            &[
                "--env",
                "Pendulum-v0",
                "--policy",
                "ddpg",
                "--episodes",
                "2",
                "--warmup-episodes",
                "1",
                "--seed",
                "4",
            ],
        ),
    ];
    for (name, args) in runs {
        let out = d.join(name);
        let mut argv = vec!["collect"];
        argv.extend_from_slice(args);
        argv.extend_from_slice(&["--out", s(&out)]);
        ok(&argv);
        // `--collector paper` is the default, spelled out.
        let explicit = d.join(format!("explicit-{name}"));
        argv.truncate(argv.len() - 2);
        argv.extend_from_slice(&["--collector", "paper", "--out", s(&explicit)]);
        ok(&argv);
        let want = fixture(name);
        for path in [&out, &explicit] {
            if name.starts_with("ddpg") {
                assert_same_up_to_rounding(path, name);
            } else {
                assert!(
                    std::fs::read(path).unwrap() == want,
                    "{} differs from the fixture {name}",
                    path.display()
                );
            }
        }
    }
}

#[test]
fn the_authors_collectors_run_cap_acrobot_at_201_steps_and_say_so() {
    let d = dir("collect-authors");
    let data = d.join("acrobot.npz");
    let out = ok(&[
        "collect",
        "--env",
        "Acrobot-v1",
        "--policy",
        "ddqn",
        "--collector",
        "authors",
        "--episodes",
        "3",
        "--seed",
        "2",
        "--out",
        s(&data),
    ]);
    assert!(
        out.contains("collected 3 trajectories (after 40 warm-up episodes)"),
        "{out}"
    );
    let info: serde_json::Value =
        serde_json::from_str(&ok(&["data", "info", "--json", s(&data)])).unwrap();
    assert!(info["max_length"].as_u64().unwrap() <= 201, "{info}");
    let table = ok(&["data", "info", s(&data)]);
    assert!(table.contains("ddqn-authors"), "{table}");

    // --max-steps replaces the protocol's cap.
    let capped = d.join("acrobot-50.npz");
    ok(&[
        "collect",
        "--env",
        "Acrobot-v1",
        "--policy",
        "ddqn",
        "--collector",
        "authors",
        "--episodes",
        "2",
        "--warmup-episodes",
        "1",
        "--max-steps",
        "50",
        "--out",
        s(&capped),
    ]);
    let info: serde_json::Value =
        serde_json::from_str(&ok(&["data", "info", "--json", s(&capped)])).unwrap();
    assert_eq!(info["max_length"].as_u64(), Some(50), "{info}");

    let pendulum = d.join("pendulum.npz");
    let out = ok(&[
        "collect",
        "--env",
        "Pendulum-v0",
        "--policy",
        "ddpg",
        "--collector",
        "authors",
        "--episodes",
        "1",
        "--out",
        s(&pendulum),
    ]);
    assert!(
        out.contains("collected 1 trajectories (after 100 warm-up episodes)"),
        "{out}"
    );

    let err = fails(&[
        "collect",
        "--env",
        "CartPole-v0",
        "--collector",
        "authors",
        "--episodes",
        "2",
        "--out",
        s(&d.join("random.npz")),
    ]);
    assert!(err.contains("a ddqn or ddpg policy"), "{err}");
}
