//! Planning on expected, not optimistic, distances (the long-horizon issue's stochastic
//! mazes), checked where the truth is known: `StochasticGrid`'s exact value iteration.

use mad::data::collect::{collect, CollectConfig};
use mad::planner::ssp::{teleport_check, Objective, TeleportCheckConfig, TransitionModel};
use mad::policy::RandomPolicy;
use mad::seed::{stream, Stream};
use mad_envs::{Env, GoalEnv, StochasticGrid, TimeLimit};

const START: (usize, usize) = (3, 3);
const GOAL: (usize, usize) = (10, 1);

fn cell_index(env: &StochasticGrid, c: (usize, usize)) -> usize {
    env.cells().iter().position(|&d| d == c).unwrap()
}

#[test]
fn value_iteration_is_what_the_env_s_own_steps_cost() {
    // The exact expected steps of the best policy, against 4000 simulated episodes of that
    // policy stepping the env itself (slips and teleports drawn by its own state).
    let env = StochasticGrid::teleport_example();
    let v = env.expected_steps(GOAL);
    let (s, g) = (cell_index(&env, START), cell_index(&env, GOAL));
    assert_eq!(v[g], 0.0);
    let mut rng = stream(7, Stream::Env);
    let mut sim = env.clone();
    let mut total = 0usize;
    let episodes = 4000;
    for _ in 0..episodes {
        sim.reset(&mut rng);
        let mut state = sim.state();
        state[0] = START.0 as f64;
        state[1] = START.1 as f64;
        sim.set_state(&state).unwrap();
        for step in 1..=500 {
            let obs = sim.observe();
            let c = (obs[0] as usize, obs[1] as usize);
            let best = (0..4)
                .min_by(|&a, &b| {
                    let q = |a: usize| {
                        env.outcomes(c, a)
                            .iter()
                            .map(|&(o, p)| p * v[cell_index(&env, o)])
                            .sum::<f64>()
                    };
                    q(a).total_cmp(&q(b))
                })
                .unwrap();
            let next = sim.step(mad_envs::Action::Discrete(best)).obs;
            if sim.is_success(&next, &[GOAL.0 as f32, GOAL.1 as f32]) {
                total += step;
                break;
            }
        }
    }
    let mean = total as f64 / episodes as f64;
    assert!(
        (mean - v[s]).abs() < 0.03 * v[s],
        "simulated {mean:.2} steps, value iteration {:.2}",
        v[s]
    );
    // MAD sees the right room one teleport away; the agent pays for the other two exits.
    let mad = env.optimistic_steps(GOAL);
    assert!(
        mad[s] + 2.0 < v[s],
        "MAD {} against expected {}",
        mad[s],
        v[s]
    );
}

#[test]
fn the_datas_transitions_estimate_both_distances_and_expected_ones_act_better() {
    let check = teleport_check(TeleportCheckConfig {
        data_episodes: 1000,
        episodes: 2000,
        seed: 3,
    })
    .unwrap();
    // 200 000 random-walk transitions: every cell's expected distance within 10 % of exact
    // value iteration, the start's within 2 %; every outcome of positive probability was
    // witnessed, so MAD over the data is the true MAD.
    assert!(check.worst_relative_error < 0.10, "{check:?}");
    assert!(
        (check.estimated_expected - check.true_expected).abs() < 0.02 * check.true_expected,
        "{check:?}"
    );
    assert_eq!(check.estimated_mad, check.true_mad);
    // MAD sees the goal's room one teleport away (4 steps); the agent pays about 10.
    assert!(check.true_mad + 5.0 < check.true_expected, "{check:?}");
    // Greedy on the expected distance walks through the door at the optimum's cost; greedy
    // on MAD takes the teleporter and pays for its other exits.
    assert!(
        (check.expected_policy_steps - check.true_expected).abs() < 0.05 * check.true_expected,
        "{check:?}"
    );
    assert!(
        check.expected_policy_steps + 2.0 < check.mad_policy_steps,
        "{check:?}"
    );
}

#[test]
fn the_transition_model_refuses_what_it_cannot_model() {
    let env = StochasticGrid::teleport_example();
    let mut random = RandomPolicy::new(env.spec().action_space.clone());
    let config = CollectConfig {
        n_episodes: 2,
        max_steps: None,
        seed: 0,
    };
    let data = collect(
        &mut TimeLimit::new(env.clone()),
        "StochasticGrid-teleport",
        &mut random,
        config,
        |_, _| (),
    )
    .unwrap();
    let model = TransitionModel::from_dataset(&data).unwrap();
    // A goal the data never visited (a wall cell) is refused by name.
    let e = model
        .cost_to_go(&[0.0, 0.0], Objective::Expected)
        .unwrap_err();
    assert!(
        e.to_string()
            .contains("not an observation the dataset visited"),
        "{e}"
    );
    // Continuous actions have no per-action outcome counts.
    let mut penv = mad_envs::make("Pendulum-v1").unwrap();
    let mut prandom = RandomPolicy::new(penv.spec().action_space.clone());
    let pdata = collect(
        &mut penv,
        "Pendulum-v1",
        &mut prandom,
        CollectConfig {
            n_episodes: 1,
            max_steps: Some(5),
            seed: 0,
        },
        |_, _| (),
    )
    .unwrap();
    let e = TransitionModel::from_dataset(&pdata).unwrap_err();
    assert!(e.to_string().contains("continuous actions"), "{e}");
    // Zero episodes are refused before anything runs.
    let e = teleport_check(TeleportCheckConfig {
        data_episodes: 0,
        episodes: 1,
        seed: 0,
    })
    .unwrap_err();
    assert!(e.to_string().contains("at least one episode"), "{e}");
}
