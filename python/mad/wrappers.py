"""Reward shaping with a learned MAD for any Gymnasium agent.

:class:`MADShaping` adds the potential-based term of Ng et al. (1999) with the paper's
potential Φ(s) = −d̂(φ(s), φ(g)) (Sec. 5, "reward shaping"):

    F(s, s′) = γ Φ(s′) − Φ(s) = −γ d̂(φ(s′), φ(g)) + d̂(φ(s), φ(g)),

so the optimal policies of the shaped task are those of the original one. After a true
termination Φ(s′) is taken as 0 (``terminal="zero"``, the default, as ``mad agent train``
does: no potential is left to collect after the episode ends); ``terminal="keep"`` uses
Φ(s′) there too, as the authors' code did. A truncation keeps Φ(s′): the state is not
terminal, only the episode was cut. The unshaped reward stays in ``info["unshaped_reward"]``
and the term in ``info["shaping"]``.

On a goal env (dict observations, :class:`mad.ObservationLayout`) the goal is each
observation's own (``desired_goal``, placed in the components it fills), so every episode
is shaped toward its goal; a ``goal`` given fixes it instead.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from ._arrays import as_f32
from .goals import ObservationLayout
from .models import Embedding


class MADShaping(gym.Wrapper):
    """Add F = γΦ(s′) − Φ(s), Φ(s) = −min_g d̂(φ(s), φ(g)), to every reward.

    ``goal`` is one goal observation ``[obs_dim]`` or several ``[k, obs_dim]`` (the
    potential then measures the nearest one). On a goal env it may be left out: the goal
    is then read from each observation through ``layout`` (default: the
    ``observation`` / ``desired_goal`` keys; :class:`mad.ObservationLayout`).
    """

    def __init__(self, env: gym.Env, embedding: Embedding, goal=None, gamma: float = 0.99,
                 terminal: str = "zero", layout: ObservationLayout | None = None):
        super().__init__(env)
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must lie in [0, 1], got {gamma}")
        if terminal not in ("zero", "keep"):
            raise ValueError(f"terminal must be 'zero' or 'keep', got {terminal!r}")
        self.layout = ObservationLayout.for_space(env.observation_space, layout)
        self.embedding = embedding
        self.gamma = float(gamma)
        self.terminal = terminal
        self._goal_codes = None
        if goal is None:
            if self.layout is None:
                raise ValueError(
                    "no goal: give goal=[obs_dim] (or [k, obs_dim]) goal observations, or wrap a goal "
                    "env whose dict observations carry the goal (see mad.ObservationLayout)")
        else:
            goals = as_f32(goal, "goal")
            if goals.ndim > 2 or goals.shape[-1:] != (embedding.obs_dim,):
                raise ValueError(
                    f"goal has shape {goals.shape}; the embedding takes observations of "
                    f"{embedding.obs_dim}: give [{embedding.obs_dim}] or [k, {embedding.obs_dim}]"
                )
            self._goal_codes = embedding.encode(goals)
        self._phi = 0.0

    def potential(self, obs) -> float:
        """Φ(obs) = −min over goals of d̂(φ(obs), φ(goal)); the goal is ``obs``'s own on a
        goal env given no ``goal``."""
        flat = self.layout.observation(obs) if self.layout is not None else as_f32(obs, "obs")
        flat = flat.reshape(1, -1)
        if flat.shape[1] != self.embedding.obs_dim:
            raise ValueError(
                f"the env's observations have {flat.shape[1]} values; the embedding takes "
                f"{self.embedding.obs_dim} (was it trained on this env's data and key?)")
        z = self.embedding.encode(flat)
        goals = self._goal_codes
        if goals is None:
            goals = self.embedding.encode(self.layout.goal(obs).reshape(1, -1))
        return -float(np.min(self.embedding.code_distance(z, goals)))

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._phi = self.potential(obs)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        phi_next = 0.0 if (terminated and self.terminal == "zero") else self.potential(obs)
        shaping = self.gamma * phi_next - self._phi
        self._phi = phi_next
        info = dict(info)
        info["unshaped_reward"] = reward
        info["shaping"] = shaping
        return obs, float(reward) + shaping, terminated, truncated, info


class ActionRepeat(gym.Wrapper):
    """Hold each action for ``k`` env steps: one step of the wrapped env is ``k`` of the
    inner one (rewards summed; it ends early at termination or truncation, and reports
    ``info["success"]`` if any inner step did). For envs whose time step is much finer than
    a decision: collect, train and evaluate through the same wrapper, so that ρ's step is
    the planner's."""

    def __init__(self, env: gym.Env, k: int):
        super().__init__(env)
        if not isinstance(k, (int, np.integer)) or isinstance(k, bool) or not 1 <= k <= 10_000:
            raise ValueError(f"k must be a whole number of steps in 1..=10000, got {k!r}")
        self.k = int(k)

    def step(self, action):
        total, success = 0.0, False
        for _ in range(self.k):
            obs, reward, terminated, truncated, info = self.env.step(action)
            total += float(reward)
            success = success or bool(info.get("success", False))
            if terminated or truncated:
                break
        if "success" in info:
            info = dict(info, success=success)
        return obs, total, terminated, truncated, info
