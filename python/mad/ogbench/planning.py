"""Plan-Dist through copies of the true simulator in place of ρ: the probe that measures
φ alone, as the planner of the 2025 MAD paper did.

PointMaze's point is stepped in a private copy of its MuJoCo data (:class:`PointRollout`). The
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
    by default PointMaze's point stepped in a private copy of its data (:class:`PointRollout`)."""

    def __init__(self, embedding, env, candidates: np.ndarray, n_sequences: int = 20,
                 horizon: int = 5, seed: int = 0, rollout=None, distance=None):
        if n_sequences < 1 or horizon < 1:
            raise ValueError(f"n_sequences and horizon must be at least 1, got {n_sequences} and {horizon}")
        if n_sequences * horizon > 1_000_000:
            raise ValueError(f"n_sequences × horizon = {n_sequences * horizon} simulator steps per decision; "
                             "the most is 1 000 000")
        self.embedding = embedding
        self.candidates = np.asarray(candidates, dtype=np.float64)
        self.n_sequences, self.horizon = n_sequences, horizon
        self.rng = np.random.default_rng(seed)
        self._to_goal = _ToGoal(embedding)
        #: The rollout the sequences go through (by default PointMaze's :class:`PointRollout`).
        self.rollout = rollout or PointRollout(env)
        # ``distance(states, goal)`` in place of φ's d̂ (the exact-distance probe).
        self._distance = distance

    def act(self, obs, goal) -> np.ndarray:
        """The first action of the best sequence toward ``goal``: one goal observation, or a
        goal set ``[k, obs_dim]`` scored by d̂ to its nearest row (as ``PlanDist.act``)."""
        goal = _goal_rows(goal)
        if self._distance is not None and len(goal) != 1:
            raise ValueError("the exact-distance probe measures one goal; give one goal observation")
        seqs = self.rng.integers(len(self.candidates), size=(self.n_sequences, self.horizon))
        states = np.concatenate([self.rollout(self.candidates[s]) for s in seqs])
        if self._distance is not None:
            d = self._distance(states, goal[0])
        else:
            d = self._to_goal(states, goal)
        # The start's distance is the same for every sequence; Σ over the rollout decides.
        scores = np.asarray(d).reshape(self.n_sequences, self.horizon).sum(axis=1)
        return self.candidates[seqs[int(np.argmin(scores)), 0]].astype(np.float32)

    __call__ = act


def _goal_rows(goal) -> np.ndarray:
    """A goal observation or a goal set as ``[k, obs_dim]`` float32 rows."""
    goal = np.asarray(goal, dtype=np.float32)
    return goal.reshape(-1, goal.shape[-1]) if goal.ndim == 2 else goal.reshape(1, -1)


class _ToGoal:
    """d̂ from states to the nearest row of a goal set, the goal's codes encoded once per goal."""

    def __init__(self, embedding):
        self.embedding = embedding
        self._goal = None
        self._z_goal = None

    def __call__(self, states: np.ndarray, goal: np.ndarray) -> np.ndarray:
        if self._goal is None or not np.array_equal(goal, self._goal):
            self._goal, self._z_goal = goal, self.embedding.encode(goal)
        z = self.embedding.encode(np.asarray(states, np.float32))
        return np.min([self.embedding.code_distance(z, np.repeat(zg[None], len(z), axis=0))
                       for zg in self._z_goal], axis=0)


class SimulatorCEM:
    """The cross-entropy method of mad's ``cem`` planner (``planner::cem``: a diagonal
    Gaussian over the H × dim action sequence, the mean as the first draw, refitted to the
    elites, σ a fraction of the Box's half range and never below ``min_std``, acting on the
    mean's first action, the next decision warm from the mean shifted by one step) through
    the env's own step (``rollout``: an :class:`EnvSnapshot`, or PointMaze's
    :class:`PointRollout`) in place of ρ, each sequence
    scored as Algorithm 1 scores it: Σ over the rollout of d̂ to the nearest goal row.

    The probe that measures φ alone *with the search Plan-Dist uses on a Box*:
    :class:`SimulatorPlanDist` searches ρ's candidate grid (on manipulation the 3⁵ corners
    and mid-points of the Box), whose every move is a full-scale one. Not in the paper
    (its actions are discrete); ``docs/deviations.md``. ``distance(states, goal)`` (one goal
    row) scores in place of φ's d̂ when given, as :class:`SimulatorPlanDist`'s does: a
    control distance for the same search."""

    def __init__(self, embedding, low, high, rollout, horizon: int = 5, seed: int = 0, population: int = 64,
                 elites: int = 8, iterations: int = 4, init_std: float = 0.5, min_std: float = 0.05,
                 distance=None):
        low, high = np.asarray(low, np.float64), np.asarray(high, np.float64)
        if low.shape != high.shape or low.ndim != 1 or not np.all(np.isfinite(low) & np.isfinite(high) & (low < high)):
            raise ValueError(f"the action bounds must be finite with low < high in every dimension, got {low} and {high}")
        if horizon < 1 or not 1 <= elites <= population or iterations < 1:
            raise ValueError(f"need horizon ≥ 1, 1 ≤ elites ≤ population and iterations ≥ 1; got {horizon}, "
                             f"{elites}, {population} and {iterations}")
        if population * horizon * iterations > 1_000_000:
            raise ValueError(f"population × horizon × iterations = {population * horizon * iterations} simulator "
                             "steps per decision; the most is 1 000 000")
        if not (0 < min_std <= init_std):
            raise ValueError(f"need 0 < min_std ≤ init_std, got {min_std} and {init_std}")
        self.low, self.high = low, high
        self.mid, self.half = (low + high) / 2, (high - low) / 2
        self.horizon, self.population, self.elites, self.iterations = horizon, population, elites, iterations
        self.init_std, self.min_std = init_std, min_std
        self.rng = np.random.default_rng(seed)
        self._rollout = rollout
        self._to_goal = _ToGoal(embedding) if distance is None else (
            lambda states, goal: np.min([distance(states, g) for g in goal], axis=0))
        self._mean = np.tile(self.mid, (horizon, 1))

    def act(self, obs, goal) -> np.ndarray:
        """The mean's first action after the refits toward ``goal`` (one observation, or a
        goal set ``[k, obs_dim]``)."""
        goal = _goal_rows(goal)
        mean, std = self._mean, np.full_like(self._mean, self.init_std)
        for _ in range(self.iterations):
            eps = self.rng.standard_normal((self.population, *mean.shape))
            eps[0] = 0.0
            seqs = np.clip(mean + std * self.half * eps, self.low, self.high)
            states = np.concatenate([self._rollout(a) for a in seqs])
            scores = self._to_goal(states, goal).reshape(self.population, self.horizon).sum(axis=1)
            elite = seqs[np.argsort(scores, kind="stable")[:self.elites]]
            mean = elite.mean(axis=0)
            std = np.maximum(elite.std(axis=0) / self.half, self.min_std)
        self._mean = np.concatenate([mean[1:], mean[-1:]])
        return mean[0].astype(np.float32)

    __call__ = act


class PointRollout:
    """PointMaze's point stepped in a private copy of its MuJoCo data from the env's current
    state, exactly as its own ``step`` moves it (the position by 0.2·a, the velocity zeroed,
    then ``frame_skip`` physics steps): the positions after each action of a sequence. The
    env's own data is read, never written."""

    def __init__(self, env):
        import mujoco

        self._mujoco = mujoco
        self.u = env.unwrapped
        self._data = mujoco.MjData(self.u.model)

    def __call__(self, actions: np.ndarray) -> np.ndarray:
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
