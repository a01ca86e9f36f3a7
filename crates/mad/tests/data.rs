//! The dataset layer: collection for every env, the `.npz` round trip, OGBench files written
//! by NumPy, every kind of bad input, and a property test that the reader never panics.

use mad::data::collect::{collect, CollectConfig};
use mad::data::npy::NpyDataRef;
use mad::data::npz::{import_ogbench, read_npz, write_members, write_npz};
use mad::data::stats::stats;
use mad::data::{Actions, Dataset};
use mad::envs::{Env, EnvId, Space};
use mad::policy::RandomPolicy;
use proptest::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mad-data-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn collect_env(id: &EnvId, episodes: usize, max_steps: Option<usize>, seed: u64) -> Dataset {
    let mut env = id.make().unwrap();
    let mut policy = RandomPolicy::new(env.spec().action_space.clone());
    let config = CollectConfig {
        n_episodes: episodes,
        max_steps,
        seed,
    };
    collect(&mut env, &id.name(), &mut policy, config, |_, _| {}).unwrap()
}

#[test]
fn collect_write_read_round_trips_for_every_env() {
    for id in EnvId::BUILTIN {
        let d = collect_env(&id, 3, Some(30), 1);
        assert_eq!(d.n_trajectories(), 3);
        assert!(d.n_transitions() >= 3 && d.n_transitions() <= 90);
        let path = tmp(&format!("{}.npz", id.name()));
        write_npz(&path, &d).unwrap();
        let back = read_npz(&path).unwrap();
        assert_eq!(back, d, "{id}");
        let s = stats(&back, None);
        assert_eq!(s.n_transitions, d.n_transitions());
    }
}

#[test]
fn collection_is_deterministic_and_replays_in_the_env() {
    let id = EnvId::MountainCarV0;
    let a = collect_env(&id, 4, None, 9);
    assert_eq!(a, collect_env(&id, 4, None, 9));
    assert_ne!(a, collect_env(&id, 4, None, 10));
    // Every stored transition is reproduced by setting the state and stepping: the data is
    // what the env did. (MountainCar's state is its observation in f64.)
    let mut env = id.make().unwrap();
    for t in a.trajectories() {
        assert_eq!(t.len(), 200, "random MountainCar never reaches the flag");
        assert!(t.truncated && !t.terminated);
        for i in 0..t.len() {
            let row = t.first_row + i;
            let s: Vec<f64> = t.observation(i).iter().map(|&v| f64::from(v)).collect();
            env.set_state(&s).unwrap();
            env.set_elapsed_steps(0);
            let step = env.step(a.actions().get(row));
            let next = t.observation(i + 1);
            for (x, y) in step.obs.iter().zip(next) {
                assert!((x - y).abs() < 1e-6, "row {row}");
            }
            assert_eq!(t.rewards[i], -1.0);
        }
    }
}

#[test]
fn max_steps_truncates_and_termination_is_recorded() {
    let d = collect_env(&EnvId::CartPoleV1, 20, Some(15), 3);
    for t in d.trajectories() {
        assert!(t.len() <= 15);
        // Either the pole fell (terminated) or the cut hit (truncated).
        assert!(
            t.terminated || (t.truncated && t.len() == 15),
            "{} {} {}",
            t.len(),
            t.terminated,
            t.truncated
        );
    }
    assert!(
        d.terminated().iter().any(|&x| x),
        "random CartPole falls within 15 steps sometimes"
    );
    let path = tmp("cartpole.npz");
    write_npz(&path, &d).unwrap();
    assert_eq!(read_npz(&path).unwrap().terminated(), d.terminated());
    // The length statistics: some fell early, some ran into the cut.
    let s = stats(&d, None);
    let lengths: Vec<usize> = d.trajectories().map(|t| t.len()).collect();
    assert_eq!(s.max_length, 15);
    assert_eq!(s.min_length, *lengths.iter().min().unwrap());
    assert!(s.min_length < s.max_length, "{lengths:?}");
}

#[test]
fn a_collection_too_large_for_a_dataset_is_refused_before_anything_is_reserved() {
    let mut env = EnvId::CartPoleV1.make().unwrap();
    let mut policy = RandomPolicy::new(env.spec().action_space.clone());
    let limit = env.spec().max_episode_steps;
    let at = |n_episodes, max_steps| CollectConfig {
        n_episodes,
        max_steps,
        seed: 0,
    };
    // 10¹² episodes of 500 steps (it reserved them and aborted), a product that overflows,
    // and none at all.
    for (config, setting) in [
        (at(1_000_000_000_000, None), "n_episodes"),
        (at(usize::MAX / 2, Some(10)), "n_episodes"),
        (at(1 << 20, Some(usize::MAX)), "max_steps"),
        (at(0, None), "n_episodes"),
    ] {
        let err = config.validate(limit).unwrap_err().to_string();
        assert!(err.contains(setting), "{err}");
        let err = collect(&mut env, "CartPole-v1", &mut policy, config, |_, _| {})
            .unwrap_err()
            .to_string();
        assert!(err.contains(setting), "{err}");
    }
    // The largest collection the bound allows is accepted.
    let rows = mad::limits::MAX_DATASET_ROWS;
    assert!(at(rows / 501, None).validate(limit).is_ok());
    assert!(at(rows / 501 + 1, None).validate(limit).is_err());
}

#[test]
fn grid_coverage_statistic() {
    let d = collect_env(&EnvId::GridWorldV0, 40, None, 0);
    let cells = mad::envs::GridWorld::paper().map().free_cells();
    let s = stats(&d, Some(&cells));
    let c = s.free_cells_visited.unwrap();
    assert!(c > 0.05 && c < 1.0, "{c}");
    assert_eq!(s.mean_trajectory_reward, -50.0);
}

fn grid_spaces() -> (Space, Space) {
    let env = EnvId::GridWorldV0.make().unwrap();
    (
        env.spec().observation_space.clone(),
        env.spec().action_space.clone(),
    )
}

#[test]
fn ogbench_files_written_by_numpy_import_with_their_boundaries() {
    let (obs_space, act_space) = grid_spaces();
    for name in ["ogbench_grid.npz", "ogbench_grid_compressed.npz"] {
        let d = import_ogbench(
            &fixture(name),
            "GridWorld-v0",
            obs_space.clone(),
            act_space.clone(),
        )
        .unwrap();
        assert_eq!(d.n_trajectories(), 3, "{name}");
        let lengths: Vec<usize> = d.trajectories().map(|t| t.len()).collect();
        assert_eq!(lengths, vec![4, 3, 5], "{name}");
        assert_eq!(d.ends(), &[5, 9, 15]);
        assert!(d.truncated().iter().all(|&t| t) && d.terminated().iter().all(|&t| !t));
        assert!(matches!(d.actions(), Actions::Discrete(_)));
        // It converts into our format and back unchanged.
        let out = tmp(&format!("imported-{name}"));
        write_npz(&out, &d).unwrap();
        assert_eq!(read_npz(&out).unwrap(), d);
    }
    // No terminal on the last row: the trailing rows form a final trajectory (OGBench's rule).
    let d = import_ogbench(
        &fixture("ogbench_grid_open_end.npz"),
        "GridWorld-v0",
        obs_space,
        act_space,
    )
    .unwrap();
    let lengths: Vec<usize> = d.trajectories().map(|t| t.len()).collect();
    assert_eq!(lengths, vec![4, 3, 4]);
}

/// Write an OGBench-style archive from parts, for the bad-input cases.
fn write_raw(
    name: &str,
    obs: &[f32],
    obs_cols: usize,
    actions: NpyDataRef<'_>,
    terminals: &[f32],
) -> PathBuf {
    let path = tmp(name);
    let rows = obs.len() / obs_cols;
    write_members(
        &path,
        &[
            ("observations", vec![rows, obs_cols], NpyDataRef::F32(obs)),
            ("actions", vec![terminals.len()], actions),
            (
                "terminals",
                vec![terminals.len()],
                NpyDataRef::F32(terminals),
            ),
        ],
    )
    .unwrap();
    path
}

fn import_err(path: &Path) -> String {
    let (o, a) = grid_spaces();
    import_ogbench(path, "GridWorld-v0", o, a)
        .unwrap_err()
        .to_string()
}

#[test]
fn bad_inputs_are_errors_that_name_file_array_and_index() {
    let obs = [0.0f32, 0.0, 1.0, 0.0, 2.0, 0.0, 3.0, 0.0];
    let acts = [1.0f32, 1.0, 1.0, 0.0];
    let term = [0.0f32, 0.0, 0.0, 1.0];

    let mut nan = obs;
    nan[5] = f32::NAN;
    let p = write_raw("nan.npz", &nan, 2, NpyDataRef::F32(&acts), &term);
    let e = import_err(&p);
    assert!(
        e.contains("nan.npz") && e.contains("`observations` row 2, column 1 is NaN"),
        "{e}"
    );

    let mut inf = obs;
    inf[0] = f32::INFINITY;
    let e = import_err(&write_raw(
        "inf.npz",
        &inf,
        2,
        NpyDataRef::F32(&acts),
        &term,
    ));
    assert!(e.contains("row 0, column 0 is inf"), "{e}");

    let e = import_err(&write_raw(
        "width.npz",
        &obs,
        4,
        NpyDataRef::F32(&acts[..2]),
        &term[..2],
    ));
    assert!(
        e.contains("has shape [2, 4]") && e.contains("needs [N, 2]"),
        "{e}"
    );

    let e = import_err(&write_raw(
        "empty.npz",
        &obs,
        2,
        NpyDataRef::F32(&acts),
        &[0.0, 1.0, 1.0, 1.0],
    ));
    assert!(
        e.contains("trajectory 1 (row 2) has a single observation and no transition"),
        "{e}"
    );

    let e = import_err(&write_raw(
        "act.npz",
        &obs,
        2,
        NpyDataRef::F32(&[1.0, 7.0, 1.0, 0.0]),
        &term,
    ));
    assert!(
        e.contains("`actions` index 1 is 7, outside Discrete(4)"),
        "{e}"
    );

    let e = import_err(&write_raw(
        "frac.npz",
        &obs,
        2,
        NpyDataRef::F32(&[1.0, 0.5, 1.0, 0.0]),
        &term,
    ));
    assert!(
        e.contains("`actions` index 1 is 0.5, not an action index"),
        "{e}"
    );

    let e = import_err(&write_raw(
        "flag.npz",
        &obs,
        2,
        NpyDataRef::F32(&acts),
        &[0.0, 0.5, 0.0, 1.0],
    ));
    assert!(
        e.contains("`terminals` index 1 is 0.5, expected 0 or 1"),
        "{e}"
    );

    let strings = vec!["a".to_string(); 4];
    let e = import_err(&write_raw(
        "dtype.npz",
        &obs,
        2,
        NpyDataRef::Unicode(&strings),
        &term,
    ));
    assert!(e.contains("`actions` must hold integers"), "{e}");

    // A missing array.
    let p = tmp("missing.npz");
    write_members(&p, &[("observations", vec![4, 2], NpyDataRef::F32(&obs))]).unwrap();
    let e = import_err(&p);
    assert!(e.contains("array `terminals` is missing"), "{e}");

    // Truncated and corrupt files.
    let good = write_raw("good.npz", &obs, 2, NpyDataRef::F32(&acts), &term);
    let bytes = std::fs::read(&good).unwrap();
    let p = tmp("truncated.npz");
    std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
    let e = import_err(&p);
    assert!(
        e.contains("truncated.npz") && e.contains("not a readable .npz"),
        "{e}"
    );
    let p = tmp("garbage.npz");
    std::fs::write(&p, b"definitely not a zip archive").unwrap();
    assert!(import_err(&p).contains("not a readable .npz"));
    let e = import_err(&tmp("absent.npz"));
    assert!(e.contains("opening") && e.contains("absent.npz"), "{e}");

    // Our own reader: an OGBench file has no metadata.
    let e = read_npz(&good).unwrap_err().to_string();
    assert!(e.contains("array `metadata` is missing"), "{e}");
}

#[test]
fn writes_are_atomic() {
    let d = collect_env(&EnvId::KeyDoorV0, 2, None, 0);
    // A directory of its own: the other tests write (atomically, through temporary
    // files) into the shared one while this test lists it.
    let path = tmp("atomic").join("atomic.npz");
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    write_npz(&path, &d).unwrap();
    let before = std::fs::read(&path).unwrap();
    // A failing write (the target directory does not exist) leaves nothing behind.
    let nowhere = path.with_file_name("no-such-dir").join("x.npz");
    assert!(write_npz(&nowhere, &d).is_err());
    // Replacing a directory fails at the rename: the temporary file is removed.
    let dir_target = path.with_file_name("a-directory.npz");
    std::fs::create_dir_all(&dir_target).unwrap();
    assert!(write_npz(&dir_target, &d).is_err());
    let leftovers: Vec<_> = std::fs::read_dir(path.parent().unwrap())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
    assert_eq!(std::fs::read(&path).unwrap(), before);
}

fn sample_bytes() -> Vec<u8> {
    let d = collect_env(&EnvId::KeyDoorV0, 2, Some(5), 0);
    let path = tmp("fuzz-seed.npz");
    write_npz(&path, &d).unwrap();
    std::fs::read(path).unwrap()
}

/// Mutated, truncated and spliced archives are rejected with an error, never a panic.
#[test]
fn the_reader_never_panics_on_mutated_archives() {
    use proptest::test_runner::{Config, TestRunner};
    const CASES: u32 = 3000;
    let seed = sample_bytes();
    let path = tmp("fuzz.npz");
    let tried = AtomicUsize::new(0);
    let rejected = AtomicUsize::new(0);
    let strategy = (
        proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8),
        any::<prop::sample::Index>(),
        any::<bool>(),
    );
    let mut runner = TestRunner::new(Config {
        cases: CASES,
        failure_persistence: None,
        ..Config::default()
    });
    runner
        .run(&strategy, |(flips, cut, truncate)| {
            let mut bytes = seed.clone();
            for (i, b) in flips {
                let at = i.index(bytes.len());
                bytes[at] = b;
            }
            if truncate {
                bytes.truncate(cut.index(bytes.len()));
            }
            std::fs::write(&path, &bytes).unwrap();
            let result = std::panic::catch_unwind(|| {
                let ours = read_npz(&path).is_err();
                let o = Space::box1(vec![0.0; 3], vec![12.0, 6.0, 1.0]);
                let theirs =
                    import_ogbench(&path, "KeyDoor-v0", o, Space::Discrete { n: 4 }).is_err();
                ours && theirs
            });
            tried.fetch_add(1, Ordering::Relaxed);
            prop_assert!(result.is_ok(), "the reader panicked");
            if result.unwrap() {
                rejected.fetch_add(1, Ordering::Relaxed);
            }
            Ok(())
        })
        .unwrap();
    let (tried, rejected) = (tried.into_inner(), rejected.into_inner());
    assert_eq!(tried, CASES as usize);
    eprintln!("reader property test: {tried} mutated archives, 0 panics, {rejected} rejected by both readers");
}
