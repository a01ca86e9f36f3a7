"""MAD shaping as a Gymnasium wrapper: the potential-based term telescopes."""

from __future__ import annotations

import numpy as np
import pytest

import mad
from mad.wrappers import MADShaping


@pytest.fixture(scope="module")
def cartpole_phi(tmp_path_factory):
    data = mad.Dataset.collect("CartPole-v1", 30, seed=0)
    out = tmp_path_factory.mktemp("cartpole") / "phi"
    return mad.train_embedding(data, out, preset="quick", schedule={"steps": 200})


def _episode(env, seed, policy):
    obs, _ = env.reset(seed=seed)
    observations, infos, rewards = [obs], [], []
    while True:
        obs, r, te, tr, info = env.step(policy(obs))
        observations.append(obs)
        rewards.append(r)
        infos.append(info)
        if te or tr:
            return observations, rewards, infos, te


@pytest.mark.parametrize("gamma", [1.0, 0.9])
def test_shaping_telescopes(grid_phi, gamma):
    env = mad.make("GridWorld-v0")
    goal = np.array([20.0, 20.0], dtype=np.float32)
    shaped = MADShaping(env, grid_phi, goal, gamma=gamma)
    rng = np.random.default_rng(0)
    observations, rewards, infos, terminated = _episode(shaped, 0, lambda _: int(rng.integers(4)))
    assert not terminated  # GridWorld episodes end by the time limit: Φ(s_T) is kept
    phi = [shaped.potential(o) for o in observations]
    assert phi[0] == pytest.approx(-float(grid_phi.distance(observations[0], goal)[0]), abs=1e-5)
    f = np.array([i["shaping"] for i in infos])
    discounts = gamma ** np.arange(len(f))
    # Σ γ^t F_t = γ^T Φ(s_T) − Φ(s_0)
    assert np.dot(discounts, f) == pytest.approx(gamma ** len(f) * phi[-1] - phi[0], rel=1e-6, abs=1e-6)
    for info, r in zip(infos, rewards):
        assert r == pytest.approx(info["unshaped_reward"] + info["shaping"])
        assert info["unshaped_reward"] == -1.0


@pytest.mark.parametrize("terminal", ["zero", "keep"])
def test_terminal_rule(cartpole_phi, terminal):
    env = mad.make("CartPole-v1")
    goal = np.zeros(4, dtype=np.float32)
    shaped = MADShaping(env, cartpole_phi, goal, gamma=0.99, terminal=terminal)
    observations, _, infos, terminated = _episode(shaped, 3, lambda _: 0)  # always push left: falls
    assert terminated
    before = shaped.potential(observations[-2])
    last = 0.0 if terminal == "zero" else shaped.potential(observations[-1])
    assert infos[-1]["shaping"] == pytest.approx(0.99 * last - before, abs=1e-6)


def test_several_goals_take_the_nearest(grid_phi):
    goals = np.array([[5.0, 5.0], [30.0, 30.0]], dtype=np.float32)
    shaped = MADShaping(mad.make("GridWorld-v0"), grid_phi, goals)
    obs = np.array([29.0, 30.0], dtype=np.float32)
    nearest = -float(np.min(grid_phi.distance(obs, goals)))
    assert shaped.potential(obs) == pytest.approx(nearest, abs=1e-5)


def test_bad_settings(grid_phi):
    env = mad.make("GridWorld-v0")
    with pytest.raises(ValueError, match="gamma"):
        MADShaping(env, grid_phi, [1.0, 1.0], gamma=1.5)
    with pytest.raises(ValueError, match="terminal"):
        MADShaping(env, grid_phi, [1.0, 1.0], terminal="sometimes")
    with pytest.raises(ValueError, match="shape"):
        MADShaping(env, grid_phi, [1.0, 1.0, 1.0])


def test_stable_baselines3_learns_through_the_wrapper(grid_phi):
    sb3 = pytest.importorskip("stable_baselines3")
    env = MADShaping(mad.make("GridWorld-v0"), grid_phi, np.array([20.0, 20.0], dtype=np.float32))
    model = sb3.DQN("MlpPolicy", env, learning_starts=50, seed=0, verbose=0)
    model.learn(total_timesteps=300)
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert env.action_space.contains(int(action))
