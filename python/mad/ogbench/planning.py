"""Plan-Dist through copies of the true simulator in place of ρ: the probe that measures
φ alone, as the planner of the 2025 MAD paper did.

PointMaze's point is stepped in a private copy of its MuJoCo data (below). The
manipulation envs' step (inverse kinematics, PD control, 25 physics steps, button and
success bookkeeping) is too much to copy, so :class:`EnvSnapshot` runs the env's own
``step`` and puts everything back afterwards: all of MuJoCo's data (``mj_copyData``) and
the env's numeric attributes (button states, success).

Algorithm 1 of the 2022 paper (the argmin over N sampled sequences of H candidate
actions, each scored by Σ_{h=0}^{H} d̂(x_h, g), the start included; the first action of
the best is executed), with each sequence rolled out from the env's current state in a
private copy of its MuJoCo data, stepped exactly as the point's own ``step``: the position
moves by 0.2·a, the velocity is zeroed, then ``frame_skip`` physics steps. The maze's
teleports (``pointmaze-teleport``) happen in the env's step and are not simulated here.
"""

from __future__ import annotations

import numpy as np


class SimulatorPlanDist:
    """Algorithm 1 with the true simulator as the model and φ (an :class:`mad.Embedding`)
    as the distance, or ``distance(states, goal)`` in its place (the exact-distance probe:
    :class:`~.mazes.Geodesic`). ``env`` is the OGBench env the agent acts in (its state is read, never
    written; an :class:`EnvSnapshot` ``rollout`` puts back what it changes). ``rollout``
    maps an action sequence [H, action_dim] to the observations after each action;
    by default PointMaze's point stepped in a private copy of its data."""

    def __init__(self, embedding, env, candidates: np.ndarray, n_sequences: int = 20,
                 horizon: int = 5, seed: int = 0, rollout=None, distance=None):
        import mujoco

        if n_sequences < 1 or horizon < 1:
            raise ValueError(f"n_sequences and horizon must be at least 1, got {n_sequences} and {horizon}")
        if n_sequences * horizon > 1_000_000:
            raise ValueError(f"n_sequences × horizon = {n_sequences * horizon} simulator steps per decision; "
                             "the most is 1 000 000")
        self._mujoco = mujoco
        self.embedding = embedding
        self.u = env.unwrapped
        self.candidates = np.asarray(candidates, dtype=np.float64)
        self.n_sequences, self.horizon = n_sequences, horizon
        self.rng = np.random.default_rng(seed)
        # PointMaze's own stepping needs a private copy of the point's MuJoCo data.
        self._data = mujoco.MjData(self.u.model) if rollout is None else None
        self._goal = None
        self._z_goal = None
        self._rollout = rollout or self.rollout
        # ``distance(states, goal)`` in place of φ's d̂ (the exact-distance probe).
        self._distance = distance

    def rollout(self, actions: np.ndarray) -> np.ndarray:
        """The positions after each action of ``actions`` [H, 2] from the env's state."""
        m, d, mj = self.u.model, self._data, self._mujoco
        mj.mj_copyData(d, m, self.u.data)
        out = np.empty((len(actions), 2))
        for h, a in enumerate(actions):
            d.qpos[:] = d.qpos + 0.2 * a
            d.qvel[:] = 0.0
            mj.mj_step(m, d, nstep=self.u.frame_skip)
            out[h] = d.qpos[:2]
        return out

    def act(self, obs, goal) -> np.ndarray:
        """The first action of the best sequence toward ``goal``: one goal observation, or a
        goal set ``[k, obs_dim]`` scored by d̂ to its nearest row (as ``PlanDist.act``)."""
        goal = np.asarray(goal, dtype=np.float32)
        goal = goal.reshape(-1, goal.shape[-1]) if goal.ndim == 2 else goal.reshape(1, -1)
        if self._distance is not None and len(goal) != 1:
            raise ValueError("the exact-distance probe measures one goal; give one goal observation")
        seqs = self.rng.integers(len(self.candidates), size=(self.n_sequences, self.horizon))
        states = np.concatenate([self._rollout(self.candidates[s]) for s in seqs])
        if self._distance is not None:
            d = self._distance(states, goal[0])
        else:
            if self._goal is None or not np.array_equal(goal, self._goal):
                self._goal, self._z_goal = goal, self.embedding.encode(goal)
            z = self.embedding.encode(states.astype(np.float32))
            d = np.min([self.embedding.code_distance(z, np.repeat(zg[None], len(z), axis=0))
                        for zg in self._z_goal], axis=0)
        # The start's distance is the same for every sequence; Σ over the rollout decides.
        scores = np.asarray(d).reshape(self.n_sequences, self.horizon).sum(axis=1)
        return self.candidates[seqs[int(np.argmin(scores)), 0]].astype(np.float32)

    __call__ = act


class EnvSnapshot:
    """Roll action sequences out through a manipulation env's own ``step`` from its
    current state, restoring the state after each: the observations after each action.

    The state is all of MuJoCo's data (``mj_copyData`` into a spare ``MjData``: after
    ``mj_step`` the positions the observation reads are those the last substep started
    from, so recomputing them from ``qpos`` would not put back what the env holds) and the
    env's numeric attributes (button states, success, the previous state)."""

    def __init__(self, env):
        import mujoco

        self._mujoco = mujoco
        self.u = env.unwrapped
        self._spare = mujoco.MjData(self.u._model)

    def _save(self):
        self._mujoco.mj_copyData(self._spare, self.u._model, self.u._data)
        return {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in vars(self.u).items()
                if isinstance(v, (np.ndarray, bool, int, float, np.generic))}

    def _restore(self, attrs) -> None:
        self._mujoco.mj_copyData(self.u._data, self.u._model, self._spare)
        for k, v in attrs.items():
            setattr(self.u, k, v.copy() if isinstance(v, np.ndarray) else v)

    def __call__(self, actions: np.ndarray) -> np.ndarray:
        saved = self._save()
        try:
            out = [self.u.step(np.asarray(a, np.float32))[0] for a in actions]
        finally:
            self._restore(saved)
        return np.asarray(out)
