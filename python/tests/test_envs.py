"""The Gymnasium face of every env: the API checker, Gymnasium's own envs, vector envs, errors."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mad

MAPS = ["maps/four_rooms.txt", "maps/maze.txt"]


@pytest.mark.parametrize("env_id", mad.env_ids())
def test_check_env_every_builtin_id(env_id):
    env = mad.make(env_id)
    check_env(env, skip_render_check=True)
    assert isinstance(env, gym.Env)


@pytest.mark.parametrize("path", MAPS)
def test_check_env_grid_maps(repo, path):
    check_env(mad.make(f"grid:{repo / path}"), skip_render_check=True)


@pytest.mark.parametrize("env_id", mad.env_ids())
def test_registered_under_mad_namespace(env_id):
    env = gym.make(f"mad/{env_id}")
    assert isinstance(env.unwrapped, mad.MadEnv)
    assert env.spec.max_episode_steps == env.unwrapped.max_episode_steps
    obs, _ = env.reset(seed=1)
    assert env.observation_space.contains(obs)


def test_reset_seeds_like_gymnasium():
    env = mad.make("MountainCar-v0")
    a, _ = env.reset(seed=7)
    b, _ = env.reset(seed=7)
    c, _ = env.reset()
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)  # no seed: the RNG continues


# Gymnasium's own envs from the same state under the same actions. Gymnasium has no
# Pendulum-v0 (gym 0.20's); conformance/ in the Rust tests covers it against gym.
CLASSIC = ["MountainCar-v0", "CartPole-v0", "CartPole-v1", "Acrobot-v1", "Pendulum-v1"]


@pytest.mark.parametrize("env_id", CLASSIC)
def test_identical_to_gymnasium(env_id):
    """Bit-identical trajectories, except Pendulum-v1: Gymnasium computes part of its step
    in float32 (a float32 torque), our port in float64, so each step is compared from
    Gymnasium's state within the shared conformance README's bounds (state 2e-8, obs 1 ulp, reward 1e-9)."""
    ours, theirs = mad.make(env_id), gym.make(env_id).unwrapped
    pendulum = env_id == "Pendulum-v1"
    rng = np.random.default_rng(0)
    steps = 0
    for episode in range(10):
        theirs_obs, _ = theirs.reset(seed=episode)
        obs, _ = ours.reset(seed=episode, options={"state": np.asarray(theirs.state, dtype=np.float64)})
        assert np.array_equal(obs, theirs_obs), (env_id, obs, theirs_obs)
        for _ in range(300):
            if pendulum:
                ours.set_state(np.asarray(theirs.state, dtype=np.float64))
                action = rng.uniform(-2, 2, size=1).astype(np.float32)
            else:
                action = int(rng.integers(ours.action_space.n))
            o1, r1, te1, tr1, _ = ours.step(action)
            o2, r2, te2, _, _ = theirs.step(action)
            steps += 1
            o2 = np.asarray(o2, dtype=np.float32)
            assert o1.dtype == np.float32
            if pendulum:
                assert np.all(np.abs(o1 - o2) <= 2e-8 + np.spacing(np.abs(o2))), (steps, o1, o2)
                assert abs(r1 - float(r2)) <= 1e-9, (steps, r1, r2)
            else:
                assert np.array_equal(o1, o2), (env_id, steps, o1, o2)
                assert r1 == float(r2), (env_id, steps, r1, r2)
            assert te1 == bool(te2)
            if te1 or tr1:
                break
    assert steps >= 100  # enough steps to have exercised the dynamics


def test_vector_env_matches_single_envs_with_next_step_autoreset():
    n = 3
    vec = mad.make_vec("CartPole-v1", n)
    singles = [mad.make("CartPole-v1") for _ in range(n)]
    obs, _ = vec.reset(seed=10)
    assert obs.shape == (n, 4) and obs.dtype == np.float32
    expected = np.stack([s.reset(seed=10 + i)[0] for i, s in enumerate(singles)])
    assert np.array_equal(obs, expected)
    rng = np.random.default_rng(1)
    done = np.zeros(n, dtype=bool)
    resets = 0
    for _ in range(150):
        actions = rng.integers(0, 2, size=n)
        obs, rewards, term, trunc, _ = vec.step(actions)
        for i, s in enumerate(singles):
            if done[i]:  # next-step autoreset: this step resets copy i
                o, _ = s.reset()
                r, te, tr = 0.0, False, False
                resets += 1
            else:
                o, r, te, tr, _ = s.step(int(actions[i]))
            assert np.array_equal(obs[i], o)
            assert rewards[i] == r and term[i] == te and trunc[i] == tr
        done = term | trunc
    assert resets > 0
    assert vec.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    assert vec.observation_space.shape == (n, 4)


def test_vector_env_continuous_actions():
    vec = mad.make_vec("Pendulum-v1", 2)
    vec.reset(seed=0)
    obs, rewards, *_ = vec.step(np.zeros((2, 1), dtype=np.float32))
    assert obs.shape == (2, 3) and rewards.shape == (2,)


def test_goal_interface():
    env = mad.make("GridWorld-v0")
    env.reset(seed=3)
    goal = env.sample_goal()
    assert env.observation_space.contains(goal)
    assert env.is_success(goal, goal)
    assert env.compute_reward(goal, goal) == 0.0
    assert env.fixed_goal is None
    car = mad.make("MountainCar-v0")
    assert car.fixed_goal is not None


@pytest.mark.parametrize(
    "env_id, action, error",
    [
        ("MountainCar-v0", 3, ValueError),
        ("MountainCar-v0", -1, ValueError),
        ("MountainCar-v0", 1.5, TypeError),
        ("MountainCar-v0", "left", TypeError),
        ("Pendulum-v1", [np.nan], ValueError),
        ("Pendulum-v1", [0.0, 1.0], ValueError),
        ("Pendulum-v1", ["a"], TypeError),
    ],
)
def test_bad_actions_raise(env_id, action, error):
    env = mad.make(env_id)
    env.reset(seed=0)
    with pytest.raises(error):
        env.step(action)


def test_step_before_reset_and_after_the_end_raise():
    env = mad.make("CartPole-v1")
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)
    env.reset(seed=0)
    while True:
        _, _, te, tr, _ = env.step(0)
        if te or tr:
            break
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)


def test_bad_ids_and_states():
    with pytest.raises(ValueError, match="unknown environment id"):
        mad.make("MountainCar-v9")
    with pytest.raises(FileNotFoundError):
        mad.make("grid:/no/such/map.txt")
    env = mad.make("MountainCar-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.set_state([np.nan, 0.0])
    with pytest.raises(ValueError):
        env.set_state([0.0])
    with pytest.raises(ValueError):
        mad.make_vec("CartPole-v1", 0)
    with pytest.raises(ValueError, match="render"):
        mad.make("CartPole-v1", render_mode="rgb_array")  # not a grid
    with pytest.raises(ValueError, match="render"):
        mad.make("GridWorld-v0", render_mode="human")


@pytest.mark.parametrize("env_id", ["GridWorld-v0", "KeyDoor-v0", "grid:maps/maze.txt"])
def test_grids_render_rgb_arrays(env_id, repo, monkeypatch):
    monkeypatch.chdir(repo)
    env = mad.make(env_id, render_mode="rgb_array")
    check_env(env)  # the render checks included
    obs, _ = env.reset(seed=0)
    goal = env.sample_goal()
    img = env.render()
    c = mad.MadEnv.CELL
    assert img.dtype == np.uint8 and img.shape[2] == 3 and img.shape[0] % c == 0
    agent = img[int(obs[1]) * c, int(obs[0]) * c]
    assert tuple(agent) == (30, 80, 230)
    if not np.array_equal(goal[:2], obs[:2]):
        assert tuple(img[int(goal[1]) * c, int(goal[0]) * c]) == (0, 170, 0)
    assert (img == 60).all(axis=2).any()  or env_id == "GridWorld-v0"  # walls drawn dark
