"""Offline trajectory datasets as numpy arrays, in the layout of ``mad``'s ``.npz`` files.

A :class:`Dataset` holds one row per observation: trajectory ``k`` occupies rows
``ends[k-1]:ends[k]`` (from 0 for the first), its ``T + 1`` observations; every row but a
trajectory's last carries the action taken and the reward received there (the last row's
are padding, 0). ``numpy.load`` opens the same files directly; :meth:`Dataset.load` reads
them through Rust (every array checked) and hands the decoded arrays to numpy without a
copy.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import gymnasium as gym
from gymnasium import spaces

from . import _mad
from ._arrays import as_bool, as_f32, as_i64


@dataclass(frozen=True)
class Trajectory:
    """One trajectory: views (not copies) into its dataset's arrays."""

    observations: np.ndarray  #: ``[T + 1, obs_dim]``
    actions: np.ndarray  #: ``[T]`` or ``[T, action_dim]``
    rewards: np.ndarray  #: ``[T]``
    terminated: bool
    truncated: bool

    def __len__(self) -> int:
        return len(self.rewards)


def _space_json(space: spaces.Space) -> str:
    """A Gymnasium space as ``mad``'s space JSON (Discrete from 0, or a float Box)."""
    if isinstance(space, spaces.Discrete):
        if int(space.start) != 0:
            raise ValueError(f"Discrete spaces must start at 0, got start={space.start}")
        return json.dumps({"kind": "discrete", "n": int(space.n)})
    if isinstance(space, spaces.Box):
        bound = lambda v: "inf" if v == np.inf else "-inf" if v == -np.inf else float(v)  # noqa: E731
        return json.dumps(
            {
                "kind": "box",
                "low": [bound(v) for v in space.low.reshape(-1)],
                "high": [bound(v) for v in space.high.reshape(-1)],
                "shape": list(space.shape),
            }
        )
    raise ValueError(
        f"mad datasets take Discrete or Box spaces, got {type(space).__name__}; flatten the space first"
    )


class Dataset:
    """Trajectories of one environment in flat numpy arrays (see the module docs).

    Attributes: ``observations [rows, obs_dim] float32``, ``actions [rows] int64`` (discrete)
    or ``[rows, action_dim] float32``, ``rewards [rows] float32``, ``ends [n] int64``,
    ``terminated`` / ``truncated [n] bool``, and ``meta`` (env id, spaces, provenance).
    """

    def __init__(self, arrays: dict[str, Any]):
        """Wrap a dict of arrays (as :meth:`to_dict` gives); checked as strictly as a file."""
        meta = arrays["meta"]
        self.meta: dict = json.loads(meta) if isinstance(meta, str) else dict(meta)
        self.observations = as_f32(arrays["observations"], "observations")
        if self.observations.ndim == 1:
            self.observations = self.observations.reshape(-1, 1)
        space = self.meta.get("action_space")
        if not isinstance(space, dict) or "kind" not in space:
            raise ValueError("dataset `meta` is not mad dataset metadata: it has no `action_space`")
        discrete = space["kind"] == "discrete"
        self.actions = as_i64(arrays["actions"], "actions") if discrete else as_f32(arrays["actions"], "actions")
        self.rewards = as_f32(arrays["rewards"], "rewards")
        self.ends = as_i64(arrays["ends"], "ends")
        self.terminated = as_bool(arrays["terminated"], "terminated")
        self.truncated = as_bool(arrays["truncated"], "truncated")
        self._info = json.loads(_mad.dataset_info(self.to_dict()))

    # Files ---------------------------------------------------------------------------

    @classmethod
    def load(cls, path) -> "Dataset":
        """Read a ``mad`` dataset file (``mad collect``'s ``.npz``)."""
        return cls(_mad.load_dataset(str(path)))

    def save(self, path) -> None:
        """Write the dataset to ``path`` atomically (a temp file, then a rename)."""
        _mad.save_dataset(str(path), self.to_dict())

    def to_dict(self) -> dict[str, Any]:
        """The arrays and the metadata (JSON), as the Rust side takes them."""
        return {
            "meta": json.dumps(self.meta),
            "observations": self.observations,
            "actions": self.actions,
            "rewards": self.rewards,
            "ends": self.ends,
            "terminated": self.terminated,
            "truncated": self.truncated,
        }

    # Access ----------------------------------------------------------------------------

    @property
    def env_id(self) -> str:
        """The environment id the data was recorded in."""
        return self.meta["env_id"]

    @property
    def n_transitions(self) -> int:
        """Number of transitions (rows minus one per trajectory)."""
        return len(self.rewards) - len(self.ends)

    def __len__(self) -> int:
        return len(self.ends)

    def trajectory(self, k: int) -> Trajectory:
        """Trajectory ``k``, as views into the arrays."""
        n = len(self.ends)
        if not -n <= k < n:
            raise IndexError(f"trajectory {k} of a dataset of {n}")
        k %= n
        start = 0 if k == 0 else int(self.ends[k - 1])
        end = int(self.ends[k])
        return Trajectory(
            observations=self.observations[start:end],
            actions=self.actions[start : end - 1],
            rewards=self.rewards[start : end - 1],
            terminated=bool(self.terminated[k]),
            truncated=bool(self.truncated[k]),
        )

    def __iter__(self):
        return (self.trajectory(k) for k in range(len(self)))

    def info(self) -> dict:
        """The paper's Table 1 columns (trajectories, transitions, average and max reward)
        plus lengths and, on grids, coverage."""
        return dict(self._info)

    def __repr__(self) -> str:
        return f"Dataset({self.env_id!r}, {len(self)} trajectories, {self.n_transitions} transitions)"

    # Making datasets ---------------------------------------------------------------------

    @classmethod
    def collect(
        cls,
        env,
        n_episodes: int,
        policy: Callable[[Any], Any] | None = None,
        max_steps: int | None = None,
        seed: int = 0,
        layout=None,
    ) -> "Dataset":
        """Record ``n_episodes`` episodes of ``policy`` (a callable ``obs -> action``, given
        the observation as the env returns it; ``None``: uniform random actions) in
        ``env``: a ``mad`` env id, or any Gymnasium env (or a callable that makes one) with
        Discrete or Box actions and Box observations, or dict observations of a goal env,
        whose ``observation`` entry is recorded (``layout``, a :class:`mad.ObservationLayout`,
        picks another key). Episode ``k`` starts from ``env.reset(seed=seed + k)`` and ends
        at termination, truncation or ``max_steps``. An id with the random policy is
        collected entirely in Rust."""
        from .goals import ObservationLayout

        for name, n in (("n_episodes", n_episodes), ("max_steps", max_steps)):
            if n is None and name == "max_steps":
                continue
            if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or n < 1:
                raise ValueError(f"{name} must be a whole number ≥ 1, got {n!r}")
        if isinstance(env, str) and policy is None and layout is None:
            return cls(_mad.collect_random(env, n_episodes, max_steps, seed))
        if isinstance(env, str):
            from .envs import make

            env = make(env)
        elif callable(env) and not isinstance(env, gym.Env):
            env = env()
        layout = ObservationLayout.for_space(env.observation_space, layout)
        flat = (lambda o: layout.observation(o)) if layout else (lambda o: np.asarray(o))  # noqa: E731
        if policy is None:
            env.action_space.seed(seed)
            policy = lambda _obs: env.action_space.sample()  # noqa: E731
        trajectories = []
        for k in range(n_episodes):
            obs, _ = env.reset(seed=seed + k)
            observations, actions, rewards = [flat(obs)], [], []
            terminated = truncated = False
            while not (terminated or truncated):
                action = policy(obs)
                obs, reward, terminated, truncated, _ = env.step(action)
                observations.append(flat(obs))
                actions.append(action)
                rewards.append(reward)
                if max_steps is not None and len(rewards) >= max_steps:
                    truncated = truncated or not terminated
                    break
            trajectories.append((observations, actions, rewards, bool(terminated), bool(truncated)))
        name = getattr(getattr(env, "spec", None), "id", None) or getattr(env.unwrapped, "env_id", None)
        obs_space = layout.observation_space(env.observation_space) if layout else env.observation_space
        return cls.from_trajectories(
            trajectories,
            env_id=getattr(env.unwrapped, "env_id", None) or name or type(env.unwrapped).__name__,
            observation_space=obs_space,
            action_space=env.action_space,
            collector=getattr(policy, "__name__", "python-callable"),
            seed=seed,
        )

    @classmethod
    def from_trajectories(
        cls,
        trajectories,
        env_id: str,
        observation_space: spaces.Space | None = None,
        action_space: spaces.Space | None = None,
        collector: str = "python",
        seed: int | None = None,
        notes: str = "",
    ) -> "Dataset":
        """Build from ``(observations [T+1, d], actions [T], rewards [T], terminated,
        truncated)`` tuples. A registered ``env_id`` brings its spaces; any other needs both."""
        obs, acts, rews, ends, term, trunc = [], [], [], [], [], []
        rows = 0
        for k, (o, a, r, te, tr) in enumerate(trajectories):
            o = as_f32(o, f"trajectory {k} observations")
            o = o.reshape(len(o), -1)
            a = np.asarray(a)
            r = as_f32(r, f"trajectory {k} rewards").reshape(-1)
            if len(o) != len(r) + 1 or len(a) != len(r):
                raise ValueError(
                    f"trajectory {k}: {len(o)} observations, {len(a)} actions and {len(r)} rewards; "
                    "a trajectory has T + 1 observations, T actions and T rewards"
                )
            pad = np.zeros((1,) + a.shape[1:], dtype=a.dtype if a.size else np.float32)
            obs.append(o)
            acts.append(np.concatenate([a, pad]) if a.size else pad)
            rews.append(np.concatenate([r, np.zeros(1, np.float32)]))
            rows += len(o)
            ends.append(rows)
            term.append(bool(te))
            trunc.append(bool(tr))
        if not obs:
            raise ValueError("no trajectories to build a dataset from")
        return cls._from_rows(
            env_id, observation_space, action_space, collector, seed, notes,
            np.concatenate(obs), np.concatenate(acts), np.concatenate(rews), ends, term, trunc,
        )

    @classmethod
    def _from_rows(cls, env_id, observation_space, action_space, collector, seed, notes,
                   observations, actions, rewards, ends, terminated, truncated) -> "Dataset":
        if (observation_space is None) != (action_space is None):
            raise ValueError("give both observation_space and action_space, or neither")
        meta = _mad.dataset_meta(
            env_id,
            collector,
            seed,
            notes,
            None if observation_space is None else _space_json(observation_space),
            None if action_space is None else _space_json(action_space),
        )
        discrete = json.loads(meta)["action_space"]["kind"] == "discrete"
        actions = np.asarray(actions)
        if discrete:
            if actions.dtype.kind == "f":
                if not np.all(np.isfinite(actions)) or np.any(actions != np.round(actions)):
                    raise ValueError("discrete actions must be whole numbers")
                actions = actions.astype(np.int64)
            actions = actions.reshape(-1)
        return cls(
            {
                "meta": meta,
                "observations": observations,
                "actions": actions,
                "rewards": rewards,
                "ends": np.asarray(ends, dtype=np.int64),
                "terminated": np.asarray(terminated, dtype=bool),
                "truncated": np.asarray(truncated, dtype=bool),
            }
        )

    @classmethod
    def from_ogbench(cls, data: dict[str, np.ndarray], env_id: str,
                     observation_space: spaces.Space | None = None,
                     action_space: spaces.Space | None = None,
                     collector: str = "ogbench-import", seed: int | None = None,
                     notes: str = "imported from an OGBench dict") -> "Dataset":
        """Import OGBench's numpy dict (``observations``, ``actions``, ``terminals`` — 1 on
        each trajectory's last row —, optionally ``rewards``, ``timeouts``, ``terminations``),
        as ``mad data import --format ogbench`` does: each trajectory's last action is
        padding, trajectories without ``timeouts`` count as truncated. ``collector``,
        ``seed`` and ``notes`` are the provenance recorded in the metadata."""
        for key in ("observations", "actions", "terminals"):
            if key not in data:
                raise ValueError(f"an OGBench dict needs `{key}`; it has {sorted(data)}")
        observations = as_f32(data["observations"], "observations")
        n = len(observations)
        terminals = as_bool(data["terminals"], "terminals").reshape(-1)
        if len(terminals) != n:
            raise ValueError(f"`terminals` has {len(terminals)} rows, `observations` {n}")
        if n == 0 or not terminals[-1]:
            raise ValueError("`terminals` must mark the last row (every trajectory ends with a terminal)")
        last = np.flatnonzero(terminals)
        ends = last + 1
        rewards = as_f32(data["rewards"], "rewards").reshape(-1).copy() if "rewards" in data else np.zeros(n, np.float32)
        rewards[last] = 0.0
        actions = np.asarray(data["actions"]).copy()
        actions[last] = 0
        flag = lambda key, default: (as_bool(data[key], key).reshape(-1)[last] if key in data  # noqa: E731
                                     else np.full(len(last), default))
        return cls._from_rows(
            env_id, observation_space, action_space, collector, seed, notes,
            observations, actions, rewards, ends, flag("terminations", False), flag("timeouts", True),
        )

    @classmethod
    def from_minari(cls, dataset, env_id: str | None = None) -> "Dataset":
        """Import a Minari dataset (``minari.load_dataset(...)``): every episode becomes a
        trajectory. Dict observations (goal envs) keep their ``"observation"`` entry."""
        trajectories = []
        for ep in dataset.iterate_episodes():
            obs = ep.observations["observation"] if isinstance(ep.observations, dict) else ep.observations
            trajectories.append(
                (obs, ep.actions, ep.rewards, bool(np.any(ep.terminations)), bool(np.any(ep.truncations)))
            )
        obs_space = dataset.observation_space
        if isinstance(obs_space, spaces.Dict):
            obs_space = obs_space["observation"]
        if env_id is None:
            spec = getattr(dataset, "env_spec", None)
            env_id = getattr(spec, "id", None) or dataset.spec.dataset_id
        return cls.from_trajectories(
            trajectories, env_id, obs_space, dataset.action_space,
            collector="minari-import", notes=f"imported from Minari {dataset.spec.dataset_id}",
        )
