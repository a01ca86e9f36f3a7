"""Every ``mad`` environment as a Gymnasium env, and a vector form stepped in one call.

``make(id)`` returns a :class:`MadEnv` (a ``gymnasium.Env``); the same ids are registered
with Gymnasium under the ``mad/`` namespace (``gymnasium.make("mad/MountainCar-v0")``).
``make_vec(id, num_envs)`` returns a :class:`MadVectorEnv` whose ``step`` steps every copy
in one call into Rust, with Gymnasium's next-step autoreset.

The classic-control envs are bit-faithful to Gymnasium's (gym 0.20's for Pendulum-v0):
from the same state under the same actions they give identical observations and rewards.
``reset(options={"state": s})`` starts from a given internal state (Gymnasium's
``env.unwrapped.state``), and ``get_state()`` reads it.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _mad
from ._arrays import as_f32, as_f64, discrete_action


def env_ids() -> list[str]:
    """The built-in env ids (``grid:PATH`` builds a grid world from any map file besides)."""
    return list(_mad.env_ids())


def _space(d: dict) -> spaces.Space:
    if d["kind"] == "discrete":
        return spaces.Discrete(int(d["n"]))
    return spaces.Box(
        low=np.asarray(d["low"], dtype=np.float32).reshape(d["shape"]),
        high=np.asarray(d["high"], dtype=np.float32).reshape(d["shape"]),
        dtype=np.float32,
    )


class MadEnv(gym.Env):
    """A ``mad`` environment (with its registered time limit) as a ``gymnasium.Env``.

    Goal-conditioned use: :meth:`sample_goal` draws a goal (an observation) from the goal
    stream of the last seed, :meth:`is_success` and :meth:`compute_reward` test one, and
    :attr:`fixed_goal` is the paper's goal on single-goal tasks.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    #: Pixels per cell of a rendered grid.
    CELL = 8

    def __init__(self, id: str, render_mode: str | None = None):
        self._env = _mad.RustEnv(id)
        self._layout = _mad.grid_layout(id)
        if render_mode not in (None, "rgb_array") or (render_mode and self._layout is None):
            modes = "'rgb_array'" if self._layout is not None else "none"
            raise ValueError(f"{id} has no render mode {render_mode!r} (its modes: {modes})")
        self.render_mode = render_mode
        self.goal: np.ndarray | None = None
        spec = self._env.spec()
        self.env_id: str = spec["id"]
        self.max_episode_steps: int | None = spec["max_episode_steps"]
        self.observation_space = _space(spec["observation_space"])
        self.action_space = _space(spec["action_space"])
        self._seeded = False

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode. ``seed`` restarts the env's RNG (``None`` continues it);
        ``options={"state": s}`` starts from the internal state ``s`` instead."""
        super().reset(seed=seed)
        if seed is None and not self._seeded:
            seed = int(self.np_random.integers(0, 2**63 - 1))
        if seed is not None:
            self._seeded = True
            seed = int(seed) % 2**64
        obs = self._env.reset(seed)
        if options and "state" in options:
            self._env.set_state(as_f64(options["state"], "options['state']").reshape(-1))
            obs = self._env.observe()
        elif options:
            raise ValueError(f"unknown reset options {sorted(options)}; the one option is 'state'")
        return obs, {}

    def step(self, action):
        if isinstance(self.action_space, spaces.Discrete):
            obs, reward, terminated, truncated = self._env.step_discrete(
                discrete_action(action, int(self.action_space.n))
            )
        else:
            obs, reward, terminated, truncated = self._env.step_continuous(
                as_f32(action, "action").reshape(-1)
            )
        return obs, float(reward), bool(terminated), bool(truncated), {}

    def get_state(self) -> np.ndarray:
        """The full internal state (float64), as Gymnasium's ``env.unwrapped.state``."""
        return self._env.get_state()

    def set_state(self, state) -> None:
        """Restore an internal state and continue the episode from it."""
        self._env.set_state(as_f64(state, "state").reshape(-1))

    def sample_goal(self) -> np.ndarray:
        """A goal for a new episode (uniform over the goal set; the fixed goal on
        classic control), from the goal stream of the last seed. It becomes
        :attr:`goal`, which ``render`` draws."""
        self.goal = self._env.sample_goal()
        return self.goal

    def render(self):
        """``rgb_array`` on grid envs (GridWorld-v0, ``grid:PATH``, KeyDoor-v0): walls dark,
        free cells white, the agent blue, :attr:`goal` green, KeyDoor's key gold and its
        door brown (until the key is held). ``None`` when no render mode was asked for."""
        if self.render_mode is None:
            return None
        free = self._layout["free"].astype(bool)
        img = np.where(free[..., None], np.uint8(255), np.uint8(60)).repeat(3, axis=2)
        paint = lambda cell, rgb: img.__setitem__((int(cell[1]), int(cell[0])), rgb)  # noqa: E731
        obs = self._env.observe()
        markers = self._layout["markers"]
        if "key" in markers and obs[2] < 0.5:
            paint(markers["key"], (230, 180, 0))
        if "door" in markers:
            paint(markers["door"], (200, 200, 200) if obs[2] >= 0.5 else (140, 80, 20))
        if self.goal is not None:
            paint(self.goal, (0, 170, 0))
        paint(obs, (30, 80, 230))
        return img.repeat(self.CELL, axis=0).repeat(self.CELL, axis=1)

    @property
    def fixed_goal(self) -> np.ndarray | None:
        """The paper's goal of a single-goal task, or ``None`` for multi-goal envs."""
        return self._env.fixed_goal()

    def is_success(self, achieved, desired) -> bool:
        """Whether the observation ``achieved`` reaches the goal ``desired``."""
        return self._env.is_success(as_f32(achieved, "achieved").reshape(-1), as_f32(desired, "desired").reshape(-1))

    def compute_reward(self, achieved, desired) -> float:
        """The goal-conditioned reward (0 on success, −1 otherwise, or the env's dense one)."""
        return self._env.compute_reward(as_f32(achieved, "achieved").reshape(-1), as_f32(desired, "desired").reshape(-1))

    def __repr__(self) -> str:
        return f"MadEnv({self.env_id!r})"


class MadVectorEnv(VectorEnv):
    """``num_envs`` copies of a ``mad`` env, stepped in one call into Rust.

    Autoreset is Gymnasium's default, next-step: the step after a copy's episode ends
    resets that copy (reward 0, not done) and ignores its action. ``reset(seed=s)`` seeds
    copy ``i`` with ``s + i``.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, id: str, num_envs: int):
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        self._envs = _mad.RustVecEnv(id, int(num_envs))
        spec = self._envs.spec()
        self.env_id: str = spec["id"]
        self.num_envs = int(num_envs)
        self.single_observation_space = _space(spec["observation_space"])
        self.single_action_space = _space(spec["action_space"])
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        self._seeded = False

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if options:
            raise ValueError(f"MadVectorEnv takes no reset options, got {sorted(options)}")
        if seed is None and not self._seeded:
            seed = int(np.random.SeedSequence().generate_state(1, np.uint64)[0] >> np.uint64(1))
        if seed is not None:
            self._seeded = True
            seed = int(seed) % 2**64
        return self._envs.reset(seed), {}

    def step(self, actions):
        if isinstance(self.single_action_space, spaces.Discrete):
            a = np.asarray(actions)
            if a.dtype.kind not in "iu":
                raise TypeError(f"Discrete actions must be integers, got dtype {a.dtype}")
            out = self._envs.step_discrete(np.ascontiguousarray(a.reshape(-1), dtype=np.int64))
        else:
            a = as_f32(actions, "actions").reshape(self.num_envs, -1)
            out = self._envs.step_continuous(a)
        obs, rewards, terminated, truncated = out
        return obs, rewards, terminated, truncated, {}

    def __repr__(self) -> str:
        return f"MadVectorEnv({self.env_id!r}, num_envs={self.num_envs})"


def make(id: str, **kwargs) -> MadEnv:
    """The env registered as ``id`` (``env_ids()``, or ``grid:PATH``) as a Gymnasium env.

    ``render_mode=None`` is the one keyword argument accepted.
    """
    return MadEnv(id, **kwargs)


def make_vec(id: str, num_envs: int) -> MadVectorEnv:
    """``num_envs`` copies of ``id`` as a ``gymnasium.vector.VectorEnv``, stepped in Rust."""
    return MadVectorEnv(id, num_envs)


def register_envs() -> None:
    """Register every built-in id with Gymnasium as ``mad/<id>`` (done on import)."""
    for env_id in env_ids():
        name = f"mad/{env_id}"
        if name in gym.registry:
            continue
        limit = _mad.RustEnv(env_id).spec()["max_episode_steps"]
        gym.register(
            id=name,
            entry_point="mad.envs:MadEnv",
            kwargs={"id": env_id},
            max_episode_steps=limit,
            disable_env_checker=True,
        )
