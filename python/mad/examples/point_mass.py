"""A point mass pushed around a wall: a Gymnasium goal env of the kind a user brings.

## Description
A ball in the square [−1, 1]² with a wall along x = 0 from the bottom up to y = 0.4: the
two halves meet only through the gap above it. The ball has momentum: each step its
velocity decays by ``DAMPING`` and the action adds ``FORCE`` times a 2-D force, so it moves
at most about 0.03 units per step (a crossing of the arena takes some 60 steps; going
round the wall up to about 200). A proportional controller toward the goal reaches goals
on its own side, and stalls against the wall for most goals behind it.

## Action Space
``Box(-1, 1, (2,), float32)``: the force along x and y (clipped to the box).

## Observation Space
``Dict``: ``observation`` ``[x, y, vx, vy]``; ``achieved_goal`` ``[x, y]``;
``desired_goal`` ``[gx, gy]`` (float32).

## Rewards
−1 per step until the ball is within ``SUCCESS_RADIUS`` of the goal, 0 there
(``compute_reward``, Gymnasium-Robotics' sparse convention).

## Starting State
Ball and goal uniform over the free square (the ball at rest), never inside the wall.

## Episode End
Truncated after ``max_episode_steps`` (300); not terminated at the goal (a continuing task,
as Gymnasium-Robotics' point maze): ``info["success"]`` says when the goal is reached.

## Version History
* v0: as written here.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

#: Velocity kept per step.
DAMPING = 0.85
#: Velocity added per unit of force per step (terminal speed FORCE / (1 − DAMPING) = 0.03).
FORCE = 0.0045
#: The wall: x within WALL_HALF_WIDTH of 0, y below WALL_TOP.
WALL_HALF_WIDTH = 0.04
WALL_TOP = 0.4
#: A goal is reached within this distance.
SUCCESS_RADIUS = 0.08


def _in_wall(p) -> bool:
    return abs(p[0]) < WALL_HALF_WIDTH and p[1] < WALL_TOP


class PointMassGoalEnv(gym.Env):
    """See the module docs."""

    metadata = {"render_modes": []}

    def __init__(self, max_episode_steps: int = 300):
        self.max_episode_steps = int(max_episode_steps)
        box = lambda n, lo, hi: spaces.Box(lo, hi, (n,), np.float32)  # noqa: E731
        self.observation_space = spaces.Dict({
            "observation": spaces.Box(np.array([-1, -1, -0.05, -0.05], np.float32),
                                      np.array([1, 1, 0.05, 0.05], np.float32)),
            "achieved_goal": box(2, -1.0, 1.0),
            "desired_goal": box(2, -1.0, 1.0),
        })
        self.action_space = box(2, -1.0, 1.0)
        self._pos = np.zeros(2)
        self._vel = np.zeros(2)
        self._goal = np.zeros(2)
        self._t = 0

    def _free_point(self) -> np.ndarray:
        while True:
            p = self.np_random.uniform(-0.95, 0.95, 2)
            if not _in_wall(p) and abs(p[0]) > WALL_HALF_WIDTH + 0.02:
                return p

    def _obs(self) -> dict:
        return {
            "observation": np.concatenate([self._pos, self._vel]).astype(np.float32),
            "achieved_goal": self._pos.astype(np.float32),
            "desired_goal": self._goal.astype(np.float32),
        }

    def _success(self) -> bool:
        return float(np.linalg.norm(self._pos - self._goal)) < SUCCESS_RADIUS

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._pos = self._free_point()
        self._vel = np.zeros(2)
        self._goal = self._free_point()
        self._t = 0
        return self._obs(), {"success": self._success()}

    def step(self, action):
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(2), -1.0, 1.0)
        vel = DAMPING * self._vel + FORCE * a
        new = self._pos + vel
        # The square's sides and the wall stop the ball along the axis it hits them on.
        for axis in (0, 1):
            if not -1.0 <= new[axis] <= 1.0:
                new[axis] = np.clip(new[axis], -1.0, 1.0)
                vel[axis] = 0.0
        if _in_wall(new):
            crossing_x = np.sign(new[0]) != np.sign(self._pos[0]) or abs(self._pos[0]) >= WALL_HALF_WIDTH
            if crossing_x and abs(self._pos[0]) >= WALL_HALF_WIDTH:
                new[0] = np.sign(self._pos[0]) * WALL_HALF_WIDTH
                vel[0] = 0.0
            else:  # came down onto the wall's top
                new[1] = WALL_TOP
                vel[1] = 0.0
        self._pos, self._vel = new, vel
        self._t += 1
        obs = self._obs()
        success = self._success()
        reward = self.compute_reward(obs["achieved_goal"], obs["desired_goal"], {})
        truncated = self._t >= self.max_episode_steps
        return obs, float(reward), False, truncated, {"success": success}

    def compute_reward(self, achieved_goal, desired_goal, info):
        d = np.linalg.norm(np.asarray(achieved_goal) - np.asarray(desired_goal), axis=-1)
        return -(d >= SUCCESS_RADIUS).astype(np.float64)


def proportional_controller(obs, goal=None, gain: float = 8.0, damping: float = 4.0) -> np.ndarray:
    """The straight line: a force toward the goal (``goal``, else the observation's
    ``desired_goal``), proportional to the distance, damped by the velocity, clipped."""
    o = obs["observation"]
    g = obs["desired_goal"] if goal is None else np.asarray(goal)[:2]
    return np.clip(gain * (g - o[:2]) - damping * 10 * o[2:], -1.0, 1.0).astype(np.float32)


def waypoint_controller(seed: int = 0, noise: float = 0.5, hold: int = 60):
    """A noisy waypoint follower, as a user's own data collector: every ``hold`` steps (or
    on reaching it) it picks a new random waypoint and pushes toward it with
    :func:`proportional_controller`, plus Gaussian noise of ``noise``. A callable
    ``obs -> action``."""
    rng = np.random.default_rng(seed)
    state = {"target": None, "age": 0}

    def act(obs):
        pos = obs["observation"][:2]
        if state["target"] is None or state["age"] >= hold or np.linalg.norm(pos - state["target"]) < 0.05:
            state["target"], state["age"] = rng.uniform(-0.95, 0.95, 2), 0
        state["age"] += 1
        a = proportional_controller(obs, state["target"]) + rng.normal(0.0, noise, 2)
        return np.clip(a, -1.0, 1.0).astype(np.float32)

    act.__name__ = "waypoint_controller"
    return act
