"""How a Gymnasium env's observations map to what ``mad`` reads: the flat observation φ
encodes, and the goal of each episode.

A Box env's observation is read as it is, and its goal is given. A *goal env* (dict
observations with ``observation``, ``achieved_goal`` and ``desired_goal``, as
Gymnasium-Robotics and OGBench-style envs have) carries its goal in every observation:
:class:`ObservationLayout` says which key φ reads (``observation_key``), which key holds
the goal (``goal_key``), and which components of an observation the goal fills
(``goal_dims``; the rest are ``fill``, e.g. position without velocity). ``goal_dims`` is
found on its own when the achieved goal is a copy of some of the observation's components
(the usual case: ``achieved_goal`` = the position inside ``observation``).

Every part of ``mad`` that meets an env's observations takes a layout, or makes the
default one for a dict space: :meth:`mad.Dataset.collect`, :func:`mad.evaluate`,
:class:`mad.PlanDist`, :class:`mad.wrappers.MADShaping`.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from gymnasium import spaces


class ObservationLayout:
    """Which part of a dict observation φ reads and which the goal fills (module docs)."""

    def __init__(self, observation_key: str = "observation", goal_key: str = "desired_goal",
                 achieved_key: str = "achieved_goal", goal_dims: Sequence[int] | None = None,
                 fill: float = 0.0):
        self.observation_key = observation_key
        self.goal_key = goal_key
        self.achieved_key = achieved_key
        self.goal_dims = None if goal_dims is None else [int(i) for i in goal_dims]
        self.fill = float(fill)

    @classmethod
    def for_space(cls, space, layout: "ObservationLayout | None" = None) -> "ObservationLayout | None":
        """``layout`` if given; the default one for a dict space; ``None`` (read as is)
        for any other. A dict space must hold the layout's keys."""
        if layout is None and not isinstance(space, spaces.Dict):
            return None
        layout = layout or cls()
        if isinstance(space, spaces.Dict):
            missing = [k for k in (layout.observation_key, layout.goal_key) if k not in space.spaces]
            if missing:
                raise ValueError(
                    f"the env's dict observations have keys {sorted(space.spaces)}, not {missing}; "
                    f"say which key φ reads and which holds the goal with "
                    f"mad.ObservationLayout(observation_key=..., goal_key=...)")
        return layout

    def observation_space(self, space):
        """The space of the observations φ reads."""
        return space[self.observation_key] if isinstance(space, spaces.Dict) else space

    def observation(self, obs) -> np.ndarray:
        """The flat observation φ reads, float32."""
        if not isinstance(obs, dict):
            raise ValueError(f"expected a dict observation with key {self.observation_key!r}, got {type(obs).__name__}")
        return np.asarray(obs[self.observation_key], dtype=np.float32).reshape(-1)

    def dims(self, obs) -> list[int]:
        """The observation's components the goal fills: ``goal_dims``, else found by matching
        the achieved goal against the observation (an error names the setting if they do
        not match)."""
        o = self.observation(obs)
        g = np.asarray(obs[self.goal_key], dtype=np.float32).reshape(-1)
        if self.goal_dims is not None:
            if len(self.goal_dims) != len(g) or any(not 0 <= i < len(o) for i in self.goal_dims):
                raise ValueError(f"goal_dims {self.goal_dims}: the goal has {len(g)} components and the "
                                 f"observation {len(o)}; give one observation index per goal component")
            return self.goal_dims
        if len(g) == len(o):
            return list(range(len(o)))
        achieved = obs.get(self.achieved_key)
        if achieved is not None:
            a = np.asarray(achieved, dtype=np.float32).reshape(-1)
            found = []
            for v in a:
                hits = [i for i in range(len(o)) if o[i] == v and i not in found]
                if not hits:
                    break
                found.append(hits[0])
            if len(found) == len(g):
                return found
        raise ValueError(
            f"the goal ({len(g)} components) fills part of the observation ({len(o)}), and which part "
            f"cannot be told from `{self.achieved_key}`; give it: mad.ObservationLayout(goal_dims=[...])")

    def goal(self, obs, template=None) -> np.ndarray:
        """The goal ``obs`` carries, as an observation φ reads: ``template`` (default:
        ``fill`` everywhere) with the goal's components in place."""
        o = self.observation(obs)
        dims = self.dims(obs)
        full = np.full(len(o), self.fill, dtype=np.float32) if template is None else np.array(template, np.float32)
        full[dims] = np.asarray(obs[self.goal_key], dtype=np.float32).reshape(-1)
        return full

    def achieved(self, obs) -> np.ndarray:
        """The goal-space point ``obs`` has reached (its achieved goal, or the goal's
        components of the observation)."""
        if self.achieved_key in obs:
            return np.asarray(obs[self.achieved_key], dtype=np.float32).reshape(-1)
        return self.observation(obs)[self.dims(obs)]

    def __repr__(self) -> str:
        return (f"ObservationLayout(observation_key={self.observation_key!r}, goal_key={self.goal_key!r}, "
                f"goal_dims={self.goal_dims})")
