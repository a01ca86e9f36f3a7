//! The paper authors' datasets in `data/authors/` (written by `data/authors/convert.py`):
//! their spaces are our envs' spaces, Table 1 reads from them both ways, every transition
//! of the five whose env we register replays in that env to float32 rounding, and the
//! Reach data does not fit the Sawyer surrogate (why Fig. 4 keeps collected data).

use mad::data::consistency::{check, replay_env, ConsistencyConfig, OutOfBoundsActions};
use mad::data::npz::read_npz;
use mad::data::stats::stats;
use mad::data::Dataset;
use mad::envs::{Env, EnvId};
use std::path::PathBuf;

fn authors_file(name: &str) -> Dataset {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../data/authors")
        .join(format!("{name}.npz"));
    read_npz(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The files whose env mad registers, and that env.
const REGISTERED: [(&str, EnvId); 5] = [
    ("MountainCar", EnvId::MountainCarV0),
    ("CartPole", EnvId::CartPoleV0),
    ("Acrobot", EnvId::AcrobotV1),
    ("Pendulum", EnvId::PendulumV0),
    ("PointMass", EnvId::GridWorldV1),
];

#[test]
fn the_files_name_our_envs_and_carry_their_spaces() {
    for (name, id) in REGISTERED {
        let d = authors_file(name);
        assert_eq!(d.meta.env_id, id.name(), "{name}");
        let env = id.make().unwrap();
        assert_eq!(
            d.meta.observation_space,
            env.spec().observation_space,
            "{name}"
        );
        assert_eq!(d.meta.action_space, env.spec().action_space, "{name}");
        assert_eq!(d.meta.provenance.collector, "authors-import");
    }
    for (name, env_id) in [
        ("Reach", "FetchReach-v2"),
        ("KeyDoorPos", "MiniGrid-Onlykey-5x5-v0"),
    ] {
        let d = authors_file(name);
        assert_eq!(d.meta.env_id, env_id);
        assert!(env_id.parse::<EnvId>().is_err(), "{env_id} is not ours");
    }
}

#[test]
fn table_1_counts_states_per_trajectory() {
    // (file, trajectories, mean / min / max states, mean / max return, terminated)
    #[allow(clippy::type_complexity)]
    let table: [(&str, usize, f64, usize, usize, f64, f64, usize); 7] = [
        ("CartPole", 200, 89.42, 11, 172, 88.42, 171.0, 200),
        ("MountainCar", 100, 164.26, 112, 201, -163.26, -111.0, 66),
        ("Acrobot", 100, 160.05, 94, 202, -158.28, -92.0, 77),
        ("Pendulum", 100, 201.0, 201, 201, -1380.398, -564.906, 0),
        ("PointMass", 100, 51.0, 51, 51, -50.0, -50.0, 0),
        ("Reach", 200, 101.0, 101, 101, 0.0, 0.0, 0),
        ("KeyDoorPos", 100, 42.0, 42, 42, 0.0, 0.0, 0),
    ];
    for (name, n, mean, min, max, mean_return, max_return, terminated) in table {
        let s = stats(&authors_file(name), None);
        assert_eq!(s.n_trajectories, n, "{name}");
        assert!((s.mean_states - mean).abs() < 5e-3, "{name}: {s:?}");
        assert_eq!((s.min_states, s.max_states), (min, max), "{name}");
        assert!(
            (s.mean_trajectory_reward - mean_return).abs() < 5e-3,
            "{name}: {s:?}"
        );
        assert!(
            (s.max_trajectory_reward - max_return).abs() < 5e-3,
            "{name}: {s:?}"
        );
        assert_eq!(s.n_terminated, terminated, "{name}");
        assert_eq!(
            s.n_terminated + s.n_truncated,
            n,
            "{name}: one end flag each"
        );
    }
}

#[test]
fn every_transition_replays_in_our_env_to_float32_rounding() {
    // Largest one-step error allowed per file (measured: CartPole 4.8e-7, MountainCar
    // 1.2e-7, Acrobot 9.5e-7 on a velocity of up to 28, PointMass 0, Pendulum 3.7e-6:
    // its source stores float32 states, whose cos / sin lose bits through atan2).
    let bound = [1e-6, 1e-6, 2e-6, 1e-5, 0.0];
    for ((name, id), bound) in REGISTERED.into_iter().zip(bound) {
        let d = authors_file(name);
        let mut env = replay_env(&id, None).unwrap();
        let mut config = ConsistencyConfig::new(bound);
        if id == EnvId::PendulumV0 {
            // The file keeps the torques the agent chose; the env clipped them to ±2.
            config.out_of_bounds = OutOfBoundsActions::Clip;
        }
        let r = check(&d, &mut env, &config).unwrap();
        assert_eq!(r.n_replayed, d.n_transitions(), "{name}");
        assert_eq!(r.n_within_tolerance, r.n_replayed, "{name}: {r:?}");
        let worst = r.dims.iter().map(|e| e.error.max).fold(0.0, f64::max);
        assert!(worst <= bound, "{name}: {worst:e}");
        let reward = r.reward_error.unwrap();
        assert!(reward.max <= bound, "{name}: reward error {reward:?}");
        // The env ends the trajectories the data marks terminated, and no others.
        assert_eq!(r.ends.n_env_terminated_there, r.ends.n_terminated, "{name}");
        assert_eq!(r.ends.n_env_terminated_elsewhere, 0, "{name}");
        let clipped = if id == EnvId::PendulumV0 { 2150 } else { 0 };
        assert_eq!(r.n_actions_clipped, clipped, "{name}");
    }
}

#[test]
fn cartpole_v1_replays_the_cartpole_v0_file_alike() {
    // v1 differs from v0 only in its time limit, which replay does not apply.
    let d = authors_file("CartPole");
    let config = ConsistencyConfig::new(1e-6);
    let v0 = check(
        &d,
        &mut replay_env(&EnvId::CartPoleV0, None).unwrap(),
        &config,
    )
    .unwrap();
    let v1 = check(
        &d,
        &mut replay_env(&EnvId::CartPoleV1, None).unwrap(),
        &config,
    )
    .unwrap();
    assert_eq!(v1.env_id, "CartPole-v1");
    assert_eq!((v1.dims, v1.ends), (v0.dims, v0.ends));
}

#[test]
fn pendulum_torques_outside_the_space_are_refused_unless_clipped() {
    let d = authors_file("Pendulum");
    let mut env = replay_env(&EnvId::PendulumV0, None).unwrap();
    let err = check(&d, &mut env, &ConsistencyConfig::new(1e-5)).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("row 229") && msg.contains("outside Pendulum-v0's action space"),
        "{msg}"
    );
}

#[test]
fn the_reach_data_does_not_fit_the_sawyer_surrogate() {
    // FetchReach-v2 positions moved so that its start (1.3419, 0.7491, 0.5347) is the
    // surrogate's reset hand (0, 0.6, 0.2); the fourth action number (the gripper) dropped.
    let d = authors_file("Reach");
    let mut env = replay_env(&EnvId::SawyerReachXyzV0, None).unwrap();
    let mut config = ConsistencyConfig::new(1e-3);
    config.action_columns = Some(vec![0, 1, 2]);
    config.obs_offset = Some(vec![-1.34185481, -0.14910051, -0.33470719]);
    let r = check(&d, &mut env, &config).unwrap();
    // Most recorded positions lie outside the surrogate's hand box ...
    assert_eq!(r.n_replayed + r.n_not_states, d.n_transitions());
    assert!(r.n_not_states > d.n_transitions() / 2, "{r:?}");
    // ... and where they do not, a step errs by about a third of its length (Fetch's
    // gripper trails its mocap target; the surrogate moves 0.02 m per unit at once).
    assert!(r.n_within_tolerance * 100 < r.n_replayed, "{r:?}");
    for dim in &r.dims {
        assert!(dim.error.mean > 0.25 * dim.mean_step, "{dim:?}");
        assert!(dim.error.mean > 3e-3 && dim.error.max > 2e-2, "{dim:?}");
    }
    // Without the offset no recorded position is in the box at all.
    config.obs_offset = None;
    let r = check(&d, &mut env, &config).unwrap();
    assert_eq!(r.n_replayed, 0);
}
