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
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from ._arrays import as_f32
from .models import Embedding


class MADShaping(gym.Wrapper):
    """Add F = γΦ(s′) − Φ(s), Φ(s) = −min_g d̂(φ(s), φ(g)), to every reward.

    ``goal`` is one goal observation ``[obs_dim]`` or several ``[k, obs_dim]`` (the
    potential then measures the nearest one).
    """

    def __init__(self, env: gym.Env, embedding: Embedding, goal, gamma: float = 0.99,
                 terminal: str = "zero"):
        super().__init__(env)
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must lie in [0, 1], got {gamma}")
        if terminal not in ("zero", "keep"):
            raise ValueError(f"terminal must be 'zero' or 'keep', got {terminal!r}")
        goals = as_f32(goal, "goal")
        if goals.ndim > 2 or goals.shape[-1:] != (embedding.obs_dim,):
            raise ValueError(
                f"goal has shape {goals.shape}; the embedding takes observations of "
                f"{embedding.obs_dim}: give [{embedding.obs_dim}] or [k, {embedding.obs_dim}]"
            )
        self.embedding = embedding
        self.gamma = float(gamma)
        self.terminal = terminal
        self._goal_codes = embedding.encode(goals)
        self._phi = 0.0

    def potential(self, obs) -> float:
        """Φ(obs) = −min over goals of d̂(φ(obs), φ(goal))."""
        z = self.embedding.encode(as_f32(obs, "obs").reshape(1, -1))
        return -float(np.min(self.embedding.code_distance(z, self._goal_codes)))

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
