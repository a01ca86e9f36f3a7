"""Goal reaching in any Gymnasium env: the paper's protocol (every policy meets the same
starts and goals; an episode ends at success or at the env's end) for an env ``mad`` does
not know, run in Python because the env is Python's.

What it needs from the env: ``reset(seed=...)`` and ``step``; the goal of each episode
(a goal env's ``desired_goal``, read through :class:`mad.ObservationLayout`, or ``goal``:
a fixed observation or a callable ``goal(episode, rng)``); and success: ``info["success"]``
(or ``info["is_success"]``) where the env reports it, else the distance from the achieved
goal to the goal within ``success_tolerance``.
"""

from __future__ import annotations

from typing import Any, Callable, Mapping

import gymnasium as gym
import numpy as np

from .goals import ObservationLayout

SUCCESS_KEYS = ("success", "is_success")


def _mean_std(values) -> dict | None:
    v = np.asarray(list(values), dtype=np.float64)
    return None if v.size == 0 else {"mean": float(v.mean()), "std": float(v.std())}


def _summary(episodes: list[dict]) -> dict:
    """The figures ``mad eval`` reports, over these episodes (absent where empty)."""
    distances = [e["final_distance"] for e in episodes if e["final_distance"] is not None]
    return {
        "episodes": len(episodes),
        "env_steps": sum(e["length"] for e in episodes),
        "success_rate": float(np.mean([e["success"] for e in episodes])) if episodes else None,
        "final_distance": _mean_std(distances),
        "length": _mean_std(e["length"] for e in episodes),
        "success_length": _mean_std(e["length"] for e in episodes if e["success"]),
        "env_return": _mean_std(e["env_return"] for e in episodes),
    }


class _Actor:
    """One policy of an evaluation behind one interface: ``start(goal)``, ``act(obs)``."""

    def __init__(self, label: str, policy, env: gym.Env, layout: ObservationLayout | None, seed: int):
        from .gcsl import GCSL
        from .models import PlanDist

        self.label = label
        self.layout = layout
        self.env = env
        if isinstance(policy, str):
            if policy != "random":
                raise ValueError(
                    f"policy `{label}`: {policy!r} names a model by the grammar of mad's own envs; for "
                    "your own env give the model itself (mad.PlanDist(mad.Embedding.load(PHI), "
                    "mad.LatentDynamics.load(RHO)), mad.GCSL.load(DIR)), \"random\", or a callable")
            self.kind = "random"
            self.space = env.action_space
            self.space.seed(seed)
        elif isinstance(policy, PlanDist):
            self.kind = "plan-dist"
        elif isinstance(policy, GCSL):
            self.kind = "gcsl"
        elif callable(policy):
            self.kind = "callable"
        else:
            raise ValueError(f"policy `{label}` is a {type(policy).__name__}; use a PlanDist, a GCSL, "
                             "\"random\" or a callable policy(obs, goal) -> action")
        self.policy = policy
        self.goal_obs = None
        self.goal_raw = None

    def flat(self, obs) -> np.ndarray:
        return self.layout.observation(obs) if self.layout else np.asarray(obs, np.float32).reshape(-1)

    def start(self, goal_obs: np.ndarray, goal_raw, max_steps: int | None) -> None:
        self.goal_obs, self.goal_raw = goal_obs, goal_raw
        if self.kind == "gcsl":
            self.policy.start(goal_obs, max_steps)

    def act(self, obs):
        if self.kind == "random":
            return self.space.sample()
        if self.kind == "plan-dist":
            return self.policy.act(self.flat(obs), self.goal_obs)
        if self.kind == "gcsl":
            return self.policy.act(self.flat(obs))
        return self.policy(obs, self.goal_raw)


def evaluate_env(env, policies: Mapping[str, Any], episodes: int | None = None,
                 env_steps: int | None = None, seed: int = 0, goal=None,
                 layout: ObservationLayout | None = None, success_tolerance: float | None = None,
                 max_steps: int | None = None) -> dict:
    """Run every policy on the same seeded starts and goals of ``env`` (a ``gymnasium.Env``
    or a callable that makes one): :func:`mad.evaluate` for an env ``mad`` does not know."""
    if callable(env) and not isinstance(env, gym.Env):
        env = env()
    if not isinstance(env, gym.Env):
        raise ValueError(f"expected a gymnasium.Env, a callable that makes one, or a mad env id; got {type(env).__name__}")
    if (episodes is None) == (env_steps is None):
        raise ValueError("give episodes or env_steps, one of them")
    for name, n in (("episodes", episodes), ("env_steps", env_steps), ("max_steps", max_steps)):
        if n is not None and (not isinstance(n, (int, np.integer)) or isinstance(n, bool) or n < 1):
            raise ValueError(f"{name} must be a whole number ≥ 1, got {n!r}")
        if n is not None and n > 10_000_000_000:
            raise ValueError(f"{name} {n} is more than the 10^10 an evaluation may run (mad::limits)")
    if success_tolerance is not None and not (np.isfinite(success_tolerance) and success_tolerance > 0):
        raise ValueError(f"success_tolerance must be a distance > 0, got {success_tolerance}")
    if not policies:
        raise ValueError("no policies to evaluate")
    layout = ObservationLayout.for_space(env.observation_space, layout)
    if goal is None and layout is None:
        raise ValueError("the env's observations carry no goal (not a goal env with dict observations): "
                         "give goal=, a goal observation or a callable goal(episode, rng)")
    results = {}
    for label, policy in policies.items():
        actor = _Actor(label, policy, env, layout, seed)
        rng = np.random.default_rng(seed)
        records, steps = [], 0
        while (len(records) < episodes) if episodes is not None else (steps < env_steps):
            if len(records) >= 10_000_000:
                raise ValueError(f"{len(records)} episodes without spending the budget of {env_steps} env steps")
            k = len(records)
            obs, info = env.reset(seed=seed + k)
            if goal is None:
                goal_raw = np.asarray(obs[layout.goal_key], np.float32).reshape(-1)
                goal_obs = layout.goal(obs)
            else:
                g = goal(k, rng) if callable(goal) else goal
                goal_raw = goal_obs = np.asarray(g, np.float32).reshape(-1)
            actor.start(goal_obs, goal_raw, max_steps)
            length, env_return = 0, 0.0
            success = _success(info, obs, goal_raw, layout, success_tolerance)
            done = success
            while not done:
                obs, reward, terminated, truncated, info = env.step(actor.act(obs))
                length += 1
                env_return += float(reward)
                success = _success(info, obs, goal_raw, layout, success_tolerance)
                done = success or terminated or truncated or (max_steps is not None and length >= max_steps)
            steps += length
            achieved = layout.achieved(obs) if layout else np.asarray(obs, np.float32).reshape(-1)
            records.append({
                "episode": k,
                "length": length,
                "success": bool(success),
                "final_distance": float(np.linalg.norm(achieved - goal_raw)) if achieved.shape == goal_raw.shape else None,
                "env_return": env_return,
                "env_steps": steps,
            })
        results[label] = {"summary": _summary(records), "episodes": records}
    return results


def _success(info, obs, goal_raw, layout, tolerance) -> bool:
    for key in SUCCESS_KEYS:
        if key in info:
            return bool(info[key])
    if tolerance is None:
        raise ValueError("the env reports no info['success'] (nor 'is_success'); give success_tolerance=, "
                         "the distance from the achieved goal to the goal that counts as reached")
    achieved = layout.achieved(obs) if layout else np.asarray(obs, np.float32).reshape(-1)
    return float(np.linalg.norm(achieved - goal_raw)) <= tolerance
