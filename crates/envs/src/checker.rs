//! An environment checker in the spirit of Gymnasium's `utils/env_checker.py`.

use crate::{Env, Rng, Space};
use rand::SeedableRng;

/// A check the env failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{env}: {check} failed: {detail}")]
pub struct CheckFailure {
    /// The env id.
    pub env: String,
    /// Which check.
    pub check: &'static str,
    /// What was seen.
    pub detail: String,
}

/// Run every check on `env` with random actions for `n_steps` steps, seeded by `seed`:
///
/// * reset and step observations lie inside the observation space, rewards are finite;
/// * sampled actions lie inside the action space;
/// * two resets with equal seeds give equal observations and states;
/// * stepping the same action from the same state twice gives the same [`crate::Step`];
/// * `set_state(state())` reproduces the observation and state;
/// * where the env rebuilds states from observations ([`Env::state_from_observation`]),
///   `set_state` takes the state built from each observation, and its observation is
///   that observation up to `f32` rounding.
///
/// Run it on the raw env (`RegisteredEnv::into_inner`): it replays steps, which would
/// advance a time limit's counter.
pub fn check_env<E: Env + ?Sized>(
    env: &mut E,
    seed: u64,
    n_steps: usize,
) -> Result<(), CheckFailure> {
    let id = env.spec().id.clone();
    let fail = |check: &'static str, detail: String| CheckFailure {
        env: id.clone(),
        check,
        detail,
    };
    let obs_space = env.spec().observation_space.clone();
    let action_space = env.spec().action_space.clone();
    if !matches!(obs_space, Space::Box { .. }) {
        return Err(fail("observation space", "must be a Box".into()));
    }

    let obs_a = env.reset(&mut Rng::seed_from_u64(seed));
    let state_a = env.state();
    let obs_b = env.reset(&mut Rng::seed_from_u64(seed));
    if obs_a != obs_b || state_a != env.state() {
        return Err(fail("reset determinism", format!("{obs_a:?} vs {obs_b:?}")));
    }

    let mut rng = Rng::seed_from_u64(seed ^ 0x9e37_79b9_7f4a_7c15);
    let mut obs = obs_a;
    for t in 0..n_steps {
        if !obs_space.contains(&obs) {
            return Err(fail(
                "observation in space",
                format!("step {t}: {obs:?} not in {obs_space}"),
            ));
        }
        let state = env.state();
        env.set_state(&state).map_err(|e| {
            fail(
                "state round trip",
                format!("step {t}: set_state rejected its own state: {e}"),
            )
        })?;
        if env.state() != state || env.observe() != obs {
            return Err(fail(
                "state round trip",
                format!("step {t}: state or observation changed"),
            ));
        }
        if let Some(rebuilt) = env.state_from_observation(&obs) {
            env.set_state(&rebuilt).map_err(|e| {
                fail(
                    "state from observation",
                    format!("step {t}: set_state rejected the state built from {obs:?}: {e}"),
                )
            })?;
            let seen = env.observe();
            if !same_up_to_f32_rounding(&seen, &obs) {
                return Err(fail(
                    "state from observation",
                    format!("step {t}: the state built from {obs:?} is observed as {seen:?}"),
                ));
            }
            env.set_state(&state)
                .map_err(|e| fail("state round trip", format!("step {t}: {e}")))?;
        }
        let action = action_space.sample(&mut rng);
        if !action_space.contains_action(action.as_action()) {
            return Err(fail(
                "action in space",
                format!("{action:?} not in {action_space}"),
            ));
        }
        let first = env.step(action.as_action());
        let after = env.state();
        env.set_state(&state)
            .map_err(|e| fail("step determinism", format!("step {t}: {e}")))?;
        let second = env.step(action.as_action());
        if first != second || after != env.state() {
            return Err(fail(
                "step determinism",
                format!("step {t}: {first:?} vs {second:?}"),
            ));
        }
        if !first.reward.is_finite() {
            return Err(fail("finite reward", format!("step {t}: {}", first.reward)));
        }
        obs = if first.done() {
            env.reset(&mut rng)
        } else {
            first.obs
        };
    }
    if !obs_space.contains(&obs) {
        return Err(fail(
            "observation in space",
            format!("{obs:?} not in {obs_space}"),
        ));
    }
    Ok(())
}

/// Equal but for a couple of `f32` rounding steps (an angle rebuilt by `atan2` from a
/// rounded cosine and sine gives back that cosine and sine to within one of them).
fn same_up_to_f32_rounding(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .all(|(&x, &y)| (x - y).abs() <= 2.0 * f32::EPSILON * y.abs().max(1.0))
}
