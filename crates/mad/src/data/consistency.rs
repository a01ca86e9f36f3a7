//! Does an env reproduce a dataset? Every recorded transition replayed in the env.
//!
//! For each transition (o_t, a_t, r_t, o_{t+1}) of each trajectory, [`check`] rebuilds
//! the env's state from o_t ([`mad_envs::Env::state_from_observation`]), steps it with
//! a_t and compares the env's next observation with o_{t+1} and its reward with r_t. The
//! [`ConsistencyReport`] gives the error per observation dimension (max, mean, 99th
//! percentile), how many transitions match within a tolerance, how many could not be
//! replayed because o_t is not a state of the env (and why the first was not), and
//! whether the env ends (terminates) the trajectories the data marks terminated, and only
//! those. A mismatch is a finding, not an error: only input that cannot be replayed at
//! all (wrong widths, actions the env does not have) is refused.
//!
//! What it is for: data recorded elsewhere (the paper's authors' datasets in
//! `data/authors/`, a Gymnasium recording, OGBench) is only as good as the claim that it
//! comes from the env it names. Replaying it in that env tests the claim transition by
//! transition; replaying it in another env measures how far apart the two are (the Reach
//! data in the Sawyer surrogate: [`ConsistencyConfig::action_columns`] picks the recorded
//! action numbers the env takes, [`ConsistencyConfig::obs_offset`] moves the data into
//! the env's frame).
//!
//! Replay needs an env whose observation determines its state; the env is stepped raw,
//! without a time limit ([`replay_env`]).

use super::{Actions, Dataset};
use crate::error::{MadError, Result};
use crate::order_stats::quantile;
use mad_envs::{Action, Discretized, Env, EnvId, GoalEnv, Space};
use serde::Serialize;

/// How to treat recorded Box actions that lie outside the env's action space.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum OutOfBoundsActions {
    /// An error naming the first such action.
    Refuse,
    /// Clip them to the space before stepping (what Gymnasium's Pendulum and its
    /// `ClipAction` wrapper do), counting them in the report.
    Clip,
}

/// The settings of a replay.
#[derive(Debug, Clone, PartialEq)]
pub struct ConsistencyConfig {
    /// A transition matches when every component of the env's next observation is within
    /// this distance of the recorded one.
    pub tolerance: f64,
    /// Box actions outside the env's action space.
    pub out_of_bounds: OutOfBoundsActions,
    /// The recorded action components the env takes, in order (`None`: all of them, as
    /// many as the env's action space has). Box actions only.
    pub action_columns: Option<Vec<usize>>,
    /// Added to every recorded observation to express it in the env's frame (`None`: the
    /// same frame). One value per observation component.
    pub obs_offset: Option<Vec<f64>>,
}

impl ConsistencyConfig {
    /// Exact replay: tolerance `tolerance`, every action as recorded, the same frame.
    pub fn new(tolerance: f64) -> Self {
        ConsistencyConfig {
            tolerance,
            out_of_bounds: OutOfBoundsActions::Refuse,
            action_columns: None,
            obs_offset: None,
        }
    }
}

/// Maximum, mean and 99th percentile of absolute errors.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ErrorStats {
    /// Largest error.
    pub max: f64,
    /// Mean error.
    pub mean: f64,
    /// 99th percentile: the error all but the worst 1% of transitions stay within.
    pub p99: f64,
}

impl ErrorStats {
    /// The figures of `errors` (not empty).
    fn of(errors: &[f64]) -> Self {
        ErrorStats {
            max: errors.iter().copied().fold(0.0, f64::max),
            mean: errors.iter().sum::<f64>() / errors.len() as f64,
            p99: quantile(errors, 0.99),
        }
    }
}

/// One observation dimension's replay error.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DimensionError {
    /// |env's next observation − recorded next observation| over replayed transitions.
    pub error: ErrorStats,
    /// The recorded step |o_{t+1} − o_t| over the same transitions: the scale the error
    /// is small or large against.
    pub mean_step: f64,
}

/// Whether the env ends the trajectories where the data says they end.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct EndAgreement {
    /// Trajectories the data marks terminated (ended inside the MDP).
    pub n_terminated: usize,
    /// Of those, the ones whose last transition was replayed and terminated the env.
    pub n_env_terminated_there: usize,
    /// Replayed transitions that terminated the env where the data does not end a
    /// trajectory inside the MDP (an earlier step, or the last step of a truncated one).
    pub n_env_terminated_elsewhere: usize,
}

/// What a replay found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConsistencyReport {
    /// The env the data was replayed in.
    pub env_id: String,
    /// The env the dataset's metadata names.
    pub dataset_env_id: String,
    /// Transitions in the dataset.
    pub n_transitions: usize,
    /// Transitions replayed (their first observation is a state of the env).
    pub n_replayed: usize,
    /// Transitions not replayed: their first observation is not a state of the env.
    pub n_not_states: usize,
    /// Why the first of them was not, with its dataset row.
    pub first_not_state: Option<String>,
    /// The matching tolerance.
    pub tolerance: f64,
    /// Replayed transitions whose next observation matches within the tolerance.
    pub n_within_tolerance: usize,
    /// Per observation dimension; empty when nothing was replayed.
    pub dims: Vec<DimensionError>,
    /// |env's reward − recorded reward| over replayed transitions; `None` when nothing
    /// was replayed.
    pub reward_error: Option<ErrorStats>,
    /// Recorded Box actions clipped to the action space before stepping.
    pub n_actions_clipped: usize,
    /// Terminations, the env's against the data's.
    pub ends: EndAgreement,
}

/// The env to replay data of env `id` in: raw (no time limit: a recorded trajectory may
/// be longer than the registered limit, and truncation is the data's to say), and
/// discretized with `action_bins` values per dimension when the data's actions were.
pub fn replay_env(id: &EnvId, action_bins: Option<usize>) -> Result<Box<dyn GoalEnv + Send>> {
    let env = id.make()?.into_inner();
    Ok(match action_bins {
        Some(bins) => Box::new(Discretized::new(env, bins)?),
        None => env,
    })
}

/// The actions of a dataset as the env takes them, checked against its action space.
enum EnvActions<'a> {
    Discrete(&'a [i64]),
    Continuous {
        /// Recorded values per row.
        stored: usize,
        values: &'a [f32],
        /// The recorded components the env takes.
        columns: Vec<usize>,
        low: Vec<f32>,
        high: Vec<f32>,
    },
}

fn env_actions<'a>(
    dataset: &'a Dataset,
    space: &Space,
    env_id: &str,
    config: &ConsistencyConfig,
) -> Result<EnvActions<'a>> {
    let what = format!("the dataset's actions and {env_id}'s action space {space}");
    match (dataset.actions(), space) {
        (Actions::Discrete(v), Space::Discrete { n }) => {
            if config.action_columns.is_some() {
                return Err(MadError::setting(
                    "action_columns",
                    "selects components of Box actions; these actions are discrete indices",
                ));
            }
            for (k, t) in dataset.trajectories().enumerate() {
                for i in 0..t.len() {
                    let row = t.first_row + i;
                    if !(0..*n as i64).contains(&v[row]) {
                        return Err(MadError::input(
                            format!("action of trajectory {k}, row {row}:"),
                            format!("{} is not an action of {env_id} (Discrete({n}))", v[row]),
                        ));
                    }
                }
            }
            Ok(EnvActions::Discrete(v))
        }
        (Actions::Continuous { dim, values }, Space::Box { low, high, .. }) => {
            let columns = match &config.action_columns {
                Some(c) => c.clone(),
                None => (0..*dim).collect(),
            };
            if let Some(&c) = columns.iter().find(|&&c| c >= *dim) {
                return Err(MadError::setting(
                    "action_columns",
                    format!("column {c} does not exist: the recorded actions have {dim} components (0..{dim})"),
                ));
            }
            if columns.len() != low.len() {
                return Err(MadError::Shape {
                    what: format!("{env_id}'s actions"),
                    expected: format!("{} components", low.len()),
                    found: format!(
                        "{} recorded components{}",
                        columns.len(),
                        if config.action_columns.is_some() {
                            " selected"
                        } else {
                            ""
                        }
                    ),
                });
            }
            if config.out_of_bounds == OutOfBoundsActions::Refuse {
                for (k, t) in dataset.trajectories().enumerate() {
                    for i in 0..t.len() {
                        let row = t.first_row + i;
                        for (j, &c) in columns.iter().enumerate() {
                            let x = values[row * dim + c];
                            if !(low[j]..=high[j]).contains(&x) {
                                return Err(MadError::input(
                                    format!("action of trajectory {k}, row {row}, component {c}:"),
                                    format!("{x} lies outside {env_id}'s action space {space}"),
                                ));
                            }
                        }
                    }
                }
            }
            Ok(EnvActions::Continuous {
                stored: *dim,
                values,
                columns,
                low: low.clone(),
                high: high.clone(),
            })
        }
        _ => Err(MadError::mismatch(
            what,
            "one is discrete and the other a Box".to_string(),
        )),
    }
}

/// Replay every transition of `dataset` in `env` (see the module docs). `env` should be
/// raw, as [`replay_env`] makes it; it is left in the state of the last replayed step.
///
/// # Errors
/// If the env cannot rebuild states from observations, if the observation width, the
/// action kind or width, the action columns or the offset do not fit the env, if a
/// discrete action is not one of the env's, or if a Box action lies outside the action
/// space and [`OutOfBoundsActions::Refuse`] is set. A transition whose first observation
/// is not a state of the env is counted, not an error.
pub fn check(
    dataset: &Dataset,
    env: &mut dyn Env,
    config: &ConsistencyConfig,
) -> Result<ConsistencyReport> {
    let spec = env.spec().clone();
    let env_id = spec.id.clone();
    let obs_dim = dataset.obs_dim();
    if !(config.tolerance.is_finite() && config.tolerance >= 0.0) {
        return Err(MadError::setting(
            "tolerance",
            format!("must be a finite distance >= 0, got {}", config.tolerance),
        ));
    }
    let env_obs_dim = spec.observation_space.flat_dim();
    if obs_dim != env_obs_dim {
        return Err(MadError::Shape {
            what: format!("the dataset's observations, replayed in {env_id}"),
            expected: format!("width {env_obs_dim} ({})", spec.observation_space),
            found: format!("width {obs_dim}"),
        });
    }
    let offset = match &config.obs_offset {
        Some(o) if o.len() != obs_dim => {
            return Err(MadError::setting(
                "obs_offset",
                format!(
                    "has {} values; the observations have {obs_dim} components",
                    o.len()
                ),
            ))
        }
        Some(o) if o.iter().any(|v| !v.is_finite()) => {
            return Err(MadError::setting("obs_offset", "values must be finite"))
        }
        Some(o) => o.clone(),
        None => vec![0.0; obs_dim],
    };
    let actions = env_actions(dataset, &spec.action_space, &env_id, config)?;
    let in_env_frame = |o: &[f32]| -> Vec<f32> {
        o.iter()
            .zip(&offset)
            .map(|(&v, &d)| (f64::from(v) + d) as f32)
            .collect()
    };
    if dataset.n_transitions() > 0
        && env
            .state_from_observation(&in_env_frame(dataset.observation(0)))
            .is_none()
    {
        return Err(MadError::mismatch(
            format!("the dataset and {env_id}"),
            format!("{env_id}'s observation does not determine its state, so its transitions cannot be replayed from observations"),
        ));
    }

    let mut errors: Vec<Vec<f64>> = vec![Vec::with_capacity(dataset.n_transitions()); obs_dim];
    let mut steps = vec![0.0f64; obs_dim];
    let mut reward_errors = Vec::with_capacity(dataset.n_transitions());
    let mut report = ConsistencyReport {
        env_id: env_id.clone(),
        dataset_env_id: dataset.meta.env_id.clone(),
        n_transitions: dataset.n_transitions(),
        n_replayed: 0,
        n_not_states: 0,
        first_not_state: None,
        tolerance: config.tolerance,
        n_within_tolerance: 0,
        dims: Vec::new(),
        reward_error: None,
        n_actions_clipped: 0,
        ends: EndAgreement {
            n_terminated: dataset.terminated().iter().filter(|&&t| t).count(),
            n_env_terminated_there: 0,
            n_env_terminated_elsewhere: 0,
        },
    };
    let mut action = Vec::new();
    for t in dataset.trajectories() {
        for i in 0..t.len() {
            let row = t.first_row + i;
            // Set the state from observation t.
            let from = in_env_frame(t.observation(i));
            let state = env
                .state_from_observation(&from)
                .expect("an env that rebuilds one observation's state rebuilds any's");
            if let Err(e) = env.set_state(&state) {
                report.n_not_states += 1;
                report
                    .first_not_state
                    .get_or_insert_with(|| format!("row {row}: {e}"));
                continue;
            }
            // Step with action t.
            let step = match &actions {
                EnvActions::Discrete(v) => env.step(Action::Discrete(v[row] as usize)),
                EnvActions::Continuous {
                    stored,
                    values,
                    columns,
                    low,
                    high,
                } => {
                    action.clear();
                    for (j, &c) in columns.iter().enumerate() {
                        let x = values[row * stored + c];
                        let clipped = x.clamp(low[j], high[j]);
                        report.n_actions_clipped += usize::from(clipped != x);
                        action.push(clipped);
                    }
                    env.step(Action::Continuous(&action))
                }
            };
            // Compare with observation t + 1.
            let next = t.observation(i + 1);
            let mut within = true;
            for d in 0..obs_dim {
                let recorded = f64::from(next[d]) + offset[d];
                let error = (f64::from(step.obs[d]) - recorded).abs();
                within &= error <= config.tolerance;
                errors[d].push(error);
                steps[d] += (f64::from(next[d]) - f64::from(t.observation(i)[d])).abs();
            }
            reward_errors.push((step.reward - f64::from(t.rewards[i])).abs());
            report.n_replayed += 1;
            report.n_within_tolerance += usize::from(within);
            let data_terminates = t.terminated && i + 1 == t.len();
            match (step.terminated, data_terminates) {
                (true, true) => report.ends.n_env_terminated_there += 1,
                (true, false) => report.ends.n_env_terminated_elsewhere += 1,
                _ => {}
            }
        }
    }
    if report.n_replayed > 0 {
        let n = report.n_replayed as f64;
        report.dims = errors
            .iter()
            .zip(&steps)
            .map(|(e, &s)| DimensionError {
                error: ErrorStats::of(e),
                mean_step: s / n,
            })
            .collect();
        report.reward_error = Some(ErrorStats::of(&reward_errors));
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::{DatasetMeta, Provenance, Trajectory};

    fn grid_v1_dataset(actions: Vec<i64>, observations: Vec<f32>) -> Dataset {
        let env = EnvId::GridWorldV1.make().unwrap();
        let meta = DatasetMeta::new(
            "GridWorld-v1",
            env.spec().observation_space.clone(),
            env.spec().action_space.clone(),
            Provenance {
                collector: "test".into(),
                seed: None,
                mad_version: "0".into(),
                notes: String::new(),
            },
        );
        let mut d = Dataset::new(meta);
        let n = actions.len();
        d.push(&Trajectory {
            obs_dim: 2,
            observations,
            actions: Actions::Discrete(actions),
            rewards: vec![-1.0; n],
            terminated: false,
            truncated: true,
        })
        .unwrap();
        d
    }

    #[test]
    fn a_faithful_dataset_replays_exactly_and_a_wrong_action_is_found() {
        // Up, right, stay from the origin.
        let obs = vec![0.0, 0.0, 0.0, 0.5, 0.5, 0.5, 0.5, 0.5];
        let d = grid_v1_dataset(vec![0, 1, 4], obs.clone());
        let mut env = replay_env(&EnvId::GridWorldV1, None).unwrap();
        let r = check(&d, &mut env, &ConsistencyConfig::new(0.0)).unwrap();
        assert_eq!((r.n_replayed, r.n_within_tolerance), (3, 3));
        assert!(r.dims.iter().all(|d| d.error.max == 0.0));
        assert_eq!(r.reward_error.unwrap().max, 0.0);
        assert!((r.dims[1].mean_step - 0.5 / 3.0).abs() < 1e-12);
        // "Down" where the data went up.
        let d = grid_v1_dataset(vec![2, 1, 4], obs);
        let r = check(&d, &mut env, &ConsistencyConfig::new(0.0)).unwrap();
        assert_eq!(r.n_within_tolerance, 2);
        assert_eq!(r.dims[1].error.max, 1.0);
    }

    #[test]
    fn observations_that_are_not_states_are_counted_and_bad_input_is_refused() {
        // 0.25 is not on GridWorld-v1's lattice: as a next observation it is a mismatch,
        // as a first observation a transition that cannot be replayed.
        let d = grid_v1_dataset(vec![4, 4], vec![0.0, 0.0, 0.0, 0.0, 0.25, 0.0]);
        let mut env = replay_env(&EnvId::GridWorldV1, None).unwrap();
        let r = check(&d, &mut env, &ConsistencyConfig::new(0.0)).unwrap();
        assert_eq!((r.n_replayed, r.n_not_states), (2, 0));
        assert_eq!(r.n_within_tolerance, 1);
        assert_eq!(r.dims[0].error.max, 0.25);
        let d = grid_v1_dataset(vec![4, 4], vec![0.25, 0.0, 0.25, 0.0, 0.25, 0.0]);
        let r = check(&d, &mut env, &ConsistencyConfig::new(0.0)).unwrap();
        assert_eq!((r.n_replayed, r.n_not_states), (0, 2));
        assert!(r.first_not_state.unwrap().contains("row 0"));
        assert!(r.dims.is_empty() && r.reward_error.is_none());

        let d = grid_v1_dataset(vec![7], vec![0.0; 4]);
        let err = check(&d, &mut env, &ConsistencyConfig::new(0.0)).unwrap_err();
        assert!(err.to_string().contains("7 is not an action"), "{err}");
        let d = grid_v1_dataset(vec![0], vec![0.0, 0.0, 0.0, 0.5]);
        let mut cartpole = replay_env(&EnvId::CartPoleV0, None).unwrap();
        let err = check(&d, &mut cartpole, &ConsistencyConfig::new(0.0)).unwrap_err();
        assert!(err.to_string().contains("width 4"), "{err}");
        let mut pendulum = replay_env(&EnvId::PendulumV0, None).unwrap();
        let mut config = ConsistencyConfig::new(0.0);
        config.obs_offset = Some(vec![1.0]);
        let err = check(&d, &mut env, &config).unwrap_err();
        assert!(err.to_string().contains("obs_offset"), "{err}");
        let err = check(&d, &mut pendulum, &ConsistencyConfig::new(0.0)).unwrap_err();
        assert!(err.to_string().contains("width 3"), "{err}");
    }
}
