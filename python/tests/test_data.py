"""Datasets: round trips through the file format, numpy's view of it, imports, errors."""

from __future__ import annotations

import numpy as np
import pytest
import gymnasium as gym

import mad


def test_round_trip_through_a_file(grid_data, tmp_path):
    path = tmp_path / "grid.npz"
    grid_data.save(path)
    back = mad.Dataset.load(path)
    for name in ("observations", "actions", "rewards", "ends", "terminated", "truncated"):
        assert np.array_equal(getattr(back, name), getattr(grid_data, name)), name
    assert back.meta == grid_data.meta
    assert back.info() == grid_data.info()
    assert back.observations.dtype == np.float32 and back.actions.dtype == np.int64


def test_numpy_reads_the_same_file(grid_data, tmp_path):
    path = tmp_path / "grid.npz"
    grid_data.save(path)
    with np.load(path) as z:
        assert np.array_equal(z["observations"], grid_data.observations)
        assert np.array_equal(np.flatnonzero(z["terminals"]) + 1, grid_data.ends)


def test_collection_and_info(grid_data):
    info = grid_data.info()
    limit = mad.make("GridWorld-v0").max_episode_steps
    assert info["n_trajectories"] == 100 == len(grid_data)
    assert info["n_transitions"] == 100 * limit == grid_data.n_transitions
    t = grid_data.trajectory(3)
    assert len(t) == limit and t.observations.shape == (limit + 1, 2)
    assert np.shares_memory(t.observations, grid_data.observations)  # a view, not a copy
    # Random walks move one cell per step (or stay against a wall).
    steps = np.abs(np.diff(t.observations, axis=0)).sum(axis=1)
    assert set(np.unique(steps)) <= {0.0, 1.0}


def test_collect_with_a_callable_matches_the_env():
    data = mad.Dataset.collect("CartPole-v1", 4, policy=lambda obs: int(obs[2] > 0), seed=5)
    env = mad.make("CartPole-v1")
    for k, t in enumerate(data):
        obs, _ = env.reset(seed=5 + k)
        assert np.array_equal(obs, t.observations[0])
        for i, a in enumerate(t.actions):
            assert a == int(t.observations[i][2] > 0)
            obs, r, *_ = env.step(int(a))
            assert np.array_equal(obs, t.observations[i + 1]) and r == t.rewards[i]
    assert data.env_id == "CartPole-v1"


def test_collect_from_any_gymnasium_env():
    data = mad.Dataset.collect(gym.make("Acrobot-v1"), 2, max_steps=30, seed=0)
    assert data.env_id == "Acrobot-v1"
    assert data.n_transitions == 60 and data.truncated.all()
    assert data.info()["n_trajectories"] == 2


def test_from_ogbench_dict():
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(12, 2)).astype(np.float32)
    terminals = np.zeros(12)
    terminals[[4, 11]] = 1
    data = mad.Dataset.from_ogbench(
        {"observations": obs, "actions": rng.integers(0, 4, size=12), "terminals": terminals},
        env_id="GridWorld-v0",
        observation_space=gym.spaces.Box(-10, 10, (2,), np.float32),
        action_space=gym.spaces.Discrete(4),
    )
    assert list(data.ends) == [5, 12] and data.n_transitions == 10
    assert data.truncated.all() and not data.terminated.any()
    assert data.meta["provenance"]["collector"] == "ogbench-import"


class _MinariLike:
    """The part of a `minari.MinariDataset` that `Dataset.from_minari` reads (Minari itself
    is not a test dependency): `iterate_episodes()`, the spaces, `spec.dataset_id`."""

    class _Spec:
        dataset_id = "mad/test-v0"

    def __init__(self, episodes, observation_space, action_space):
        self._episodes = episodes
        self.observation_space = observation_space
        self.action_space = action_space
        self.spec = self._Spec()

    def iterate_episodes(self):
        return iter(self._episodes)


class _Episode:
    def __init__(self, observations, actions, rewards, terminated_at_end):
        self.observations, self.actions, self.rewards = observations, actions, rewards
        t = len(actions)
        self.terminations = np.array([False] * (t - 1) + [terminated_at_end])
        self.truncations = np.array([False] * (t - 1) + [not terminated_at_end])


def test_from_minari_episodes_with_dict_observations():
    rng = np.random.default_rng(0)
    box = gym.spaces.Box(-1, 1, (3,), np.float32)
    obs_space = gym.spaces.Dict({"observation": box, "desired_goal": box})
    episodes = []
    for t, term in [(4, True), (6, False)]:
        obs = rng.uniform(-1, 1, size=(t + 1, 3)).astype(np.float32)
        episodes.append(_Episode({"observation": obs, "desired_goal": obs[::-1]},
                                 rng.uniform(-1, 1, size=(t, 2)).astype(np.float32),
                                 -np.ones(t), term))
    data = mad.Dataset.from_minari(
        _MinariLike(episodes, obs_space, gym.spaces.Box(-1, 1, (2,), np.float32)), env_id="Reach-v0")
    assert len(data) == 2 and data.n_transitions == 10
    assert list(data.terminated) == [True, False] and list(data.truncated) == [False, True]
    assert np.array_equal(data.trajectory(1).observations, episodes[1].observations["observation"])
    assert np.array_equal(data.trajectory(0).actions, episodes[0].actions)
    assert data.info()["mean_trajectory_reward"] == -5.0
    assert data.meta["provenance"]["collector"] == "minari-import"


def _arrays(data: mad.Dataset) -> dict:
    return {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in data.to_dict().items()}


@pytest.mark.parametrize(
    "change, error, match",
    [
        (lambda a: a["observations"].__setitem__((3, 1), np.nan), ValueError, "row 3, column 1"),
        (lambda a: a.__setitem__("observations", a["observations"][:, :1]), ValueError, "shape"),
        (lambda a: a.__setitem__("observations", a["observations"].astype(str)), TypeError, "dtype"),
        (lambda a: a["actions"].__setitem__(0, 7), ValueError, "outside"),
        (lambda a: a.__setitem__("ends", a["ends"][::-1].copy()), ValueError, "ends"),
        (lambda a: a.__setitem__("rewards", a["rewards"][:-1]), ValueError, "rows"),
        (lambda a: a.__setitem__("meta", "{}"), ValueError, "metadata"),
    ],
)
def test_bad_arrays_raise(grid_data, change, error, match):
    arrays = _arrays(grid_data)
    change(arrays)
    with pytest.raises(error, match=match):
        mad.Dataset(arrays)


def test_bad_files_raise(tmp_path):
    with pytest.raises(FileNotFoundError):
        mad.Dataset.load(tmp_path / "missing.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip archive")
    with pytest.raises(ValueError):
        mad.Dataset.load(junk)
    np.savez(tmp_path / "foreign.npz", x=np.zeros(3))
    with pytest.raises(ValueError, match="metadata"):
        mad.Dataset.load(tmp_path / "foreign.npz")


def test_save_is_atomic_and_leaves_no_temp_files(grid_data, tmp_path):
    path = tmp_path / "d.npz"
    grid_data.save(path)
    grid_data.save(path)  # replacing an existing file
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.npz"]
