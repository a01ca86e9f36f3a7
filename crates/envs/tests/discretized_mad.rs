//! The discretised MountainCar MAD (`oracle::cells`) against the real env: distances along
//! real trajectories, the shortest bang-bang control from the valley, its asymmetry and
//! terminal states, and where observations at the bounds land.

use mad_envs::classic::MountainCar;
use mad_envs::oracle::cells::Discretization;
use mad_envs::oracle::{GroundTruth, UNREACHABLE};
use mad_envs::{Action, Env, EnvId, Rng};
use rand::{Rng as _, SeedableRng};

fn truth(d: Discretization) -> GroundTruth {
    GroundTruth::discretized(&EnvId::MountainCarV0, d).unwrap()
}

/// Real trajectories from the env's start distribution: energy pumping (push along the
/// velocity, the near-optimal policy) with probability 1 − `eps`, a random action
/// otherwise, for 200 steps or until the flag.
fn trajectories(n: usize, eps: f64, seed: u64) -> Vec<Vec<Vec<f32>>> {
    let mut rng = Rng::seed_from_u64(seed);
    let mut env = MountainCar::new();
    (0..n)
        .map(|_| {
            let mut obs = vec![env.reset(&mut rng)];
            for _ in 0..200 {
                let a = if rng.random_bool(eps) {
                    rng.random_range(0..3)
                } else if env.state()[1] >= 0.0 {
                    2
                } else {
                    0
                };
                let step = env.step(Action::Discrete(a));
                obs.push(step.obs);
                if step.terminated {
                    break;
                }
            }
            obs
        })
        .collect()
}

/// Over pairs (s_i, s_j), i < j, of real trajectories: the fractions that are unreachable
/// and that exceed the trajectory's own j − i steps (an upper bound of the MAD) by more
/// than `slack`.
fn against_trajectories(t: &GroundTruth, trajs: &[Vec<Vec<f32>>], slack: u32) -> (f64, f64) {
    let (mut pairs, mut unreachable, mut over) = (0, 0, 0);
    for tr in trajs {
        for i in (0..tr.len()).step_by(9) {
            let from = t.distances_from(t.state_of(&tr[i]).unwrap());
            for (k, o) in tr[i + 1..].iter().enumerate() {
                let d = from[t.state_of(o).unwrap()];
                pairs += 1;
                if d == UNREACHABLE {
                    unreachable += 1;
                } else if d > k as u32 + 1 + slack {
                    over += 1;
                }
            }
        }
    }
    (
        f64::from(unreachable) / f64::from(pairs),
        f64::from(over) / f64::from(pairs),
    )
}

#[test]
fn real_trajectories_bound_the_discretised_distance() {
    let t = truth(Discretization::DEFAULT);
    // Measured (600², tolerance 2): unreachable 0, over by 5: 0.3 % (pumping), 0 (ε = 0.3).
    let (unreachable, over) = against_trajectories(&t, &trajectories(10, 0.0, 1), 5);
    assert!(
        unreachable == 0.0 && over < 0.01,
        "pumping: {unreachable} {over}"
    );
    let (unreachable, over) = against_trajectories(&t, &trajectories(10, 0.3, 1), 5);
    assert!(
        unreachable < 0.002 && over < 0.002,
        "ε-greedy: {unreachable} {over}"
    );
    // Without the tolerance the drift of the cell centres shows: a fifth of the pumping
    // pairs cannot be reached at all (why the tolerance exists).
    let exact_cells = truth(Discretization {
        tolerance: 0,
        ..Discretization::DEFAULT
    });
    let (unreachable, _) = against_trajectories(&exact_cells, &trajectories(10, 0.0, 1), 5);
    assert!(unreachable > 0.05, "{unreachable}");
}

/// The fewest steps from `start` to the flag (position ≥ 0.5, velocity ≥ 0) over bang-bang
/// controls (full left or full right) with at most three switches, each at any step: an
/// upper bound of the MAD that a time-optimal control (bang-bang, by Pontryagin) meets.
fn bang_bang_steps(start: [f64; 2], horizon: usize) -> usize {
    let mut env = MountainCar::new();
    let mut best = usize::MAX;
    let mut run = |first: usize, switches: &[usize]| {
        env.set_state(&start).unwrap();
        for t in 0..horizon.min(best) {
            let k = switches.iter().filter(|&&s| s <= t).count();
            let a = if k % 2 == 0 { first } else { 2 - first };
            if env.step(Action::Discrete(a)).terminated {
                best = best.min(t + 1);
                return;
            }
        }
    };
    for first in [0, 2] {
        run(first, &[]);
        for s1 in 1..horizon {
            run(first, &[s1]);
            for s2 in s1 + 1..horizon {
                run(first, &[s1, s2]);
                for s3 in (s2 + 1..horizon).step_by(2) {
                    run(first, &[s1, s2, s3]);
                }
            }
        }
    }
    best
}

#[test]
fn the_valley_is_about_a_hundred_steps_from_the_flag() {
    let t = truth(Discretization::DEFAULT);
    let start = t.state_of(&[-0.5, 0.0]).unwrap();
    let from = t.distances_from(start);
    let flag = (0..t.len())
        .filter(|&c| t.observations[c][0] >= 0.5 && t.observations[c][1] >= 0.0)
        .map(|c| from[c])
        .min()
        .unwrap();
    let control = bang_bang_steps([-0.5, 0.0], 140);
    // Measured: graph 100, bang-bang 102. MountainCar from the valley takes about 100–120
    // steps for good controllers.
    assert!((90..=125).contains(&control), "{control}");
    assert!(
        flag.abs_diff(control as u32) <= 5,
        "graph {flag}, control {control}"
    );
}

#[test]
fn the_mad_is_directed_and_nothing_leaves_the_flag() {
    let t = truth(Discretization::DEFAULT);
    assert!(!t.symmetric);
    let valley = [-0.5, 0.0];
    // The paper's goal, just past the flag: reached, and left for nowhere.
    let flag = mad_envs::classic::mountain_car::PAPER_GOAL;
    assert!(t.distance(&valley, &flag).is_some_and(|d| d > 90));
    assert_eq!(
        t.distance(&flag, &valley),
        None,
        "the episode ends at the flag"
    );
    // Moving right fast near the bottom: a few steps ahead are close, going back is not.
    let (a, b) = ([-0.5, 0.04], [-0.3, 0.035]);
    let (ab, ba) = (t.distance(&a, &b).unwrap(), t.distance(&b, &a).unwrap());
    assert!(ab < 10 && ba > 3 * ab, "{ab} {ba}");
}

#[test]
fn observations_at_the_bounds_map_to_the_outermost_cells() {
    let d = Discretization {
        cells: [60, 40],
        tolerance: 1,
    };
    let t = truth(d);
    assert_eq!(t.len(), 2400);
    let cell = |p: f32, v: f32| t.state_of(&[p, v]).unwrap();
    // Cells run position-first: (i, j) is j · 60 + i.
    assert_eq!(cell(-1.2, -0.07), 0);
    assert_eq!(cell(0.6, 0.07), 2399);
    assert_eq!(cell(0.6, -0.07), 59);
    assert_eq!(cell(-1.2, 0.07), 39 * 60);
    // The centre of each corner cell maps back to it, and nothing maps outside.
    for c in [0, 59, 39 * 60, 2399] {
        assert_eq!(t.state_of(&t.observations[c]), Some(c));
    }
    assert_eq!(cell(1e6, 1e6), 2399);
    assert_eq!(t.state_of(&[f32::NAN, 0.0]), None);
    assert_eq!(t.state_of(&[0.0]), None);
    // Two states within the tolerance are at distance 0.
    assert_eq!(t.distance(&[-0.5, 0.0], &[-0.5 + 0.03, 0.0035]), Some(0));
    assert_eq!(t.discretization(), Some(d));
}
