"""The MAD embedding φ, the latent dynamics ρ, Plan-Dist, training and evaluation.

φ is trained as the paper's Sec. 4 says: trajectory distance ``j − i`` bounds the minimum
action distance from above; the loss is Σ (1/d²)(‖φ(s) − φ(s′)‖₁ − d)² plus the penalty on
violated bounds, with pairs drawn by prioritized replay. ρ(φ(s), a) ≈ φ(s′) is trained on
the frozen φ, and Plan-Dist (Algorithm 1) plans in latent space toward a goal.

Training writes the same run directory as ``mad embed train`` / ``mad dynamics train``
(config, checkpoints, metrics, model); it runs with the GIL released, and Ctrl-C stops it
at the next step (``resume=True`` continues from its latest checkpoint).
"""

from __future__ import annotations

import json
import warnings
from typing import Any, Callable, Mapping

import numpy as np

from . import _mad
from ._arrays import as_f32, as_i64
from .data import Dataset


class Embedding:
    """A trained MAD embedding φ: S → R^dim with the distance head d̂."""

    def __init__(self, inner: "_mad.RustEmbedding"):
        self._inner = inner

    @classmethod
    def load(cls, path) -> "Embedding":
        """Load a model directory written by ``mad embed train`` or :func:`train_embedding`."""
        return cls(_mad.RustEmbedding.load(str(path)))

    @property
    def env_id(self) -> str:
        """The env id it was trained on."""
        return self._inner.env_id

    @property
    def obs_dim(self) -> int:
        """Width of an observation."""
        return self._inner.obs_dim

    @property
    def dim(self) -> int:
        """Width of a code φ(s)."""
        return self._inner.dim

    @property
    def symmetric(self) -> bool:
        """Whether d̂(s, g) = d̂(g, s)."""
        return self._inner.symmetric

    @property
    def spec(self) -> dict:
        """The model's ``embedding.json``."""
        return json.loads(self._inner.spec_json())

    def encode(self, obs) -> np.ndarray:
        """φ of observations ``[n, obs_dim]`` (or one ``[obs_dim]``) as ``[n, dim]`` float32."""
        return self._inner.encode(as_f32(obs, "obs"))

    def distance(self, a, b) -> np.ndarray:
        """d̂ from each observation of ``a`` to the same row of ``b`` (a single row is paired
        with every row of the other side), as ``[n]`` float32."""
        return self._inner.distance(as_f32(a, "a"), as_f32(b, "b"))

    def code_distance(self, za, zb) -> np.ndarray:
        """d̂ between codes ``[n, dim]`` (or one row broadcast), as ``[n]`` float32."""
        return self._inner.code_distance(as_f32(za, "za"), as_f32(zb, "zb"))

    def __repr__(self) -> str:
        return f"Embedding({self.env_id!r}, obs_dim={self.obs_dim}, dim={self.dim})"


class LatentDynamics:
    """A trained latent dynamics model ρ(φ(s), a) ≈ φ(s′)."""

    def __init__(self, inner: "_mad.RustLatentDynamics"):
        self._inner = inner

    @classmethod
    def load(cls, path) -> "LatentDynamics":
        """Load a model directory written by ``mad dynamics train`` or :func:`train_dynamics`."""
        return cls(_mad.RustLatentDynamics.load(str(path)))

    @property
    def env_id(self) -> str:
        """The env id it was trained on."""
        return self._inner.env_id

    @property
    def n_actions(self) -> int:
        """Planning actions: the discrete actions, or the candidates of a Box space."""
        return self._inner.n_actions

    @property
    def spec(self) -> dict:
        """The model's ``dynamics.json``."""
        return json.loads(self._inner.spec_json())

    def predict(self, z, actions) -> np.ndarray:
        """ρ(z, a) for codes ``[n, dim]``.

        ``actions`` are either planning-action indices ``[n]`` (integers in
        ``0..n_actions - 1``: a discrete space's actions, or a Box space's planning
        candidates), or, for a ρ trained on a Box space, raw actions ``[n, action_dim]``
        (floats: any action, as ρ was trained on them).
        """
        a = np.asarray(actions)
        if a.dtype.kind == "f":
            return self._inner.predict_raw(as_f32(z, "z"), as_f32(a, "actions"))
        return self._inner.predict(as_f32(z, "z"), as_i64(a, "actions").reshape(-1))

    def __repr__(self) -> str:
        return f"LatentDynamics({self.env_id!r}, n_actions={self.n_actions})"


class PlanDist:
    """Plan-Dist: model-predictive control in latent space toward a goal observation.

    ``planner="paper"`` is Algorithm 1 (N = 20 sequences of H = 5, the argmin's first
    action); ``"authors"`` is their code's softmin over first actions with their per-env
    settings; ``"authors-code"`` is that planner as their code computes it (one
    continuation through ρ's raw output); ``"softmin"`` draws a sequence by softmin;
    ``"graph"`` is Algorithm 1 toward waypoints on a graph of learned distances over
    ``data`` (the dataset φ and ρ were trained on; ``mad plan eval --planner graph``), for
    goals beyond H steps and around walls; ``"cem"`` searches raw Box actions by the
    cross-entropy method through ρ (continuous actions: Pendulum, Sawyer, manipulation);
    ``"graph-cem"`` reaches the graph's subgoals by CEM; ``guide`` > 0 seeds CEM's first
    draws of each decision with ``data``'s action sequences after the states nearest the
    current one. ``n_sequences``, ``horizon`` and ``temperature`` override the chosen
    planner's; ``settings`` is a dict of any of its other settings, the fields ``mad plan
    eval``'s flags set (``{"graph": {"edges": {"kind": "steps", "max": 8}, "n_waypoints":
    4096}}``; :attr:`config` shows them all), refused by name when unknown.

    Choosing them (README, "Your own env"): ``horizon`` left out is chosen from the data,
    an eighth of the steps that separate two of ρ's states as φ measures them
    (``dynamics.spec["steps_across"]``), never below the paper's 5 nor above 50; give it
    when decisions need to look further than that. ``n_sequences`` costs N·H evaluations
    of ρ a decision; raise it with the horizon or the number of candidate actions. On a
    Box action space the candidates are ρ's ``planning_bins`` values a dimension
    (:func:`train_dynamics`); for an env whose step is much finer than a decision, collect,
    train and act through :class:`mad.wrappers.ActionRepeat`.
    """

    def __init__(self, embedding: Embedding, dynamics: LatentDynamics, planner: str = "paper",
                 n_sequences: int | None = None, horizon: int | None = None,
                 temperature: float | None = None, seed: int = 0, layout=None,
                 data: "Dataset | None" = None, guide: int | None = None,
                 settings: Mapping[str, Any] | None = None):
        self.embedding = embedding
        self.dynamics = dynamics
        self.layout = layout
        if settings is not None and not isinstance(settings, Mapping):
            raise ValueError(f"settings must be a dict of the planner's settings, got {type(settings).__name__}")
        self._inner = _mad.RustPlanDist(embedding._inner, dynamics._inner, planner,
                                        n_sequences, horizon, temperature, seed,
                                        None if data is None else data.to_dict(), guide,
                                        None if settings is None else json.dumps(settings))

    @property
    def config(self) -> dict:
        """The planner's settings."""
        return json.loads(self._inner.config_json())

    @property
    def graph_stats(self) -> dict | None:
        """The graph planner's build (waypoints, edges, coverage, the step d̂ it measured)
        and its decisions so far (toward a waypoint, straight to the goal, without a
        route, ...), as ``mad plan eval --json`` reports them; None without a graph."""
        return json.loads(self._inner.graph_stats_json())

    @property
    def subgoal(self) -> int | None:
        """The dataset row of the waypoint the graph planner's last :meth:`act` aimed at
        (``data.observations[row]`` is where it was heading); None when that act went
        straight to the goal, before the first act, and without a graph."""
        return self._inner.subgoal()

    def graph_routes(self) -> dict | None:
        """The graph planner's routes toward the current goal, as its decisions read them:
        ``rows`` (each waypoint's dataset row), ``cost`` (its cost-to-go in d̂, expected
        with ``jumps``; inf without a route), ``next`` (the next hop's dataset row; -1
        the goal itself, -2 no route), ``hop`` (d̂ to that hop) and ``jump_p`` (each
        waypoint's jump probability with ``jumps``, else None). None without a graph or
        before the first :meth:`act`."""
        routes = self._inner.graph_routes()
        if routes is None:
            return None
        rows, cost, nxt, hop, jump_p = routes
        return {"rows": np.asarray(rows, np.int64), "cost": cost, "next": np.asarray(nxt, np.int64),
                "hop": hop, "jump_p": jump_p}

    def reseed(self, seed: int) -> None:
        """Start a new episode as a ``PlanDist`` built with ``seed`` would (its random
        draws from ``seed``, the goal taken afresh at the next :meth:`act`), keeping what
        was built from ``data``: an evaluation builds the graph once, not per episode."""
        self._inner.reseed(int(seed))

    def act(self, obs, goal=None, hints=None):
        """The action toward ``goal`` from ``obs``: an int (discrete actions), or a float32
        array (the chosen candidate action on a Box space: one of ρ's ``planning_bins``
        values per dimension). ``obs`` may be a goal env's dict observation (read through
        ``layout``, or the default :class:`mad.ObservationLayout`); ``goal`` is then
        optional (the observation's ``desired_goal``), and may be given as a goal-space point
        (it fills the layout's ``goal_dims``). With a flat ``obs``, ``goal`` may also be a
        goal *set*, ``[k, obs_dim]`` (1 ≤ k ≤ 4096): every sequence is then scored by d̂ to
        its nearest row, as when a task is reached at any of several states (an object's
        place, whatever the arm's pose). ``hints`` (CEM planners only), ``[k, H, dim]``
        actions (H the planner's ``config["horizon"]``), are sequences this decision's first
        CEM iteration draws beside its random ones, scored through ρ like them: the actions
        a followed dataset trajectory recorded next, say."""
        if isinstance(obs, Mapping):
            from .goals import ObservationLayout

            layout = self.layout or ObservationLayout()
            flat = layout.observation(obs)
            if goal is None:
                goal = layout.goal(obs)
            else:
                g = as_f32(goal, "goal").reshape(-1)
                if len(g) != len(flat):
                    goal = layout.goal({**obs, layout.goal_key: g})
            obs = flat
        elif goal is None:
            raise ValueError("goal is needed with a flat observation (only a goal env's dict observation carries its own)")
        return self._inner.act(as_f32(obs, "obs").reshape(-1), as_f32(goal, "goal").reshape(-1),
                               None if hints is None else as_f32(hints, "hints").reshape(-1))

    def __call__(self, obs, goal=None):
        return self.act(obs, goal)


def _layers(layers, overrides: Mapping[str, Any]) -> list:
    """``layers`` (each a dict, or a ``(dict, origin)`` pair) then the keyword
    ``overrides``, as the extension's ``[(JSON, origin)]``, lowest precedence first."""
    out = []
    for k, layer in enumerate(layers):
        value, origin = layer if isinstance(layer, tuple) else (layer, f"layer {k + 1}")
        if not isinstance(value, Mapping):
            raise ValueError(f"{origin}: settings must be a dict, got {type(value).__name__}")
        out.append((json.dumps(value), str(origin)))
    if overrides:
        out.append((json.dumps(overrides), "the keyword arguments"))
    return out


def teleport_check(data_episodes: int = 1000, episodes: int = 2000, seed: int = 0) -> dict:
    """Expected against optimistic (MAD) distances where the truth is known, as ``mad plan
    expected`` prints them: random-walk data on a slippery grid with a teleporter (one exit
    by the goal, one into a dead-end corridor, one back in the start's room), the
    stochastic-shortest-path estimate of the expected steps and MAD's from the data's
    transitions beside exact value iteration, and the mean steps each one's greedy policy
    takes to the goal (``mad::planner::ssp``)."""
    return json.loads(_mad.teleport_check(data_episodes, episodes, seed))


def setting_names(kind: str) -> list[str]:
    """The names of a named setting, as the CLI takes them: ``"embedding"``,
    ``"dynamics"`` and ``"gcsl"`` presets, ``"planner"``, ``"gcsl-variant"``,
    ``"gcsl-acting"``, ``"algo"``, ``"bootstrap"``, ``"collector"``."""
    return [name for name, _ in _mad.setting_names(kind)]


def embedding_config(preset: str = "paper", *layers, **overrides) -> dict:
    """The settings of an embedding preset (``setting_names("embedding")``: ``"paper"``,
    ``"quick"``, ``"best"``: QRL's objective on random Fourier features, see the README,
    ``"authors"``: the authors' code's bias-free network and optimizer, ``"maddist"`` and
    ``"td-maddist"``: the authors' 2025 MadDist and TDMadDist) with
    overrides merged as nested settings, e.g. ``embedding_config("quick", schedule={"steps":
    500})``, and checked. Positional ``layers`` (dicts, or ``(dict, origin)`` pairs) apply
    before the keyword arguments, each over the last, as ``mad embed train``'s preset,
    ``--config`` and flags do; an invalid setting is named by the layer that gave it."""
    return json.loads(_mad.resolve_settings("embedding", preset, _layers(layers, overrides)))


def dynamics_config(preset: str = "paper", *layers, **overrides) -> dict:
    """The settings of a dynamics preset (``"paper"``, ``"quick"`` or ``"authors"``: the
    authors' code's network, loss and sampling) with overrides, as :func:`embedding_config`."""
    return json.loads(_mad.resolve_settings("dynamics", preset, _layers(layers, overrides)))


def train_embedding(dataset: Dataset, out, preset: str = "paper", seed: int = 0,
                    resume: bool = False, overwrite: bool = False, progress: bool = False,
                    **overrides) -> Embedding:
    """Train φ on ``dataset`` into the run directory ``out`` (as ``mad embed train``).

    ``preset`` is ``"paper"`` (the paper's 100 000 steps), ``"quick"``, ``"best"``,
    ``"authors"``, ``"maddist"`` or ``"td-maddist"``; keyword
    arguments override settings (``schedule={"steps": 2000}``). ``out`` must be new unless
    ``resume`` (continue its checkpoint) or ``overwrite``. ``progress`` prints a line on
    stderr at each tenth of the run."""
    config = embedding_config(preset, **overrides)
    _warn_fourier_scale(config, dataset)
    return Embedding(_mad.train_embedding(dataset.to_dict(), str(out), json.dumps(config),
                                          seed, resume, overwrite, progress))


def _warn_fourier_scale(config: dict, dataset: Dataset) -> None:
    """Warn when one Fourier scale cannot fit the data. Frequencies are drawn N(0, σ²) in
    cycles per unit of φ's input, so over a dimension spanning ``s`` a typical feature
    turns σ·s times: above 2 neighbouring states get unrelated features (noise), and where
    the dimensions' spans differ tenfold while the widest turns more than half a cycle,
    the narrow ones look flat beside it. Standardized inputs span a few units, so σ is
    then in standard deviations and nothing is checked."""
    encoding = config.get("input_encoding") or {}
    if encoding.get("kind") != "fourier" or config.get("input_normalization") == "standardize":
        return
    obs = dataset.observations
    if len(obs) < 2:
        return
    sigma = float(encoding.get("scale", 0.1))
    spans = obs.max(axis=0) - obs.min(axis=0)
    turns = sigma * spans
    moving = np.flatnonzero(spans > 0)
    noisy = [int(i) for i in np.flatnonzero(turns > 2.0)]
    uneven = (len(moving) > 1 and spans[moving].max() >= 10 * spans[moving].min()
              and turns.max() > 0.5)
    if not noisy and not uneven:
        return
    show = lambda dims: ", ".join(f"{i} (spans {spans[i]:.3g})" for i in dims[:5]) + (" ..." if len(dims) > 5 else "")  # noqa: E731
    if noisy:
        what = f"turn more than twice across observation dimensions {show(noisy)}: φ sees them as noise"
    else:
        narrow = int(moving[np.argmin(spans[moving])])
        what = (f"fit dimension {show([int(np.argmax(spans))])} but leave dimension {show([narrow])} "
                "flat beside it")
    warnings.warn(
        f"Fourier features at σ = {sigma} cycles per unit of raw input {what}. Pass "
        f"input_normalization=\"standardize\" (σ is then in standard deviations), or a scale that "
        f"suits your data's ranges", stacklevel=3)


def train_dynamics(dataset: Dataset, embedding: Embedding, out, preset: str = "paper", seed: int = 0,
                   resume: bool = False, overwrite: bool = False, progress: bool = False,
                   **overrides) -> LatentDynamics:
    """Train ρ on ``dataset`` with the frozen ``embedding`` into ``out`` (as
    ``mad dynamics train``); presets and overrides as :func:`train_embedding`.

    On a Box action space ρ reads the raw actions, and ``planning_bins=`` (default 11)
    sets the evenly spaced values per action dimension that Plan-Dist chooses among:
    ``planning_bins ** action_dim`` candidates (at most 4096). ρ records how many steps
    apart its data's states are (``spec["steps_across"]``), which sets the planner's
    default horizon."""
    config = dynamics_config(preset, **overrides)
    return LatentDynamics(_mad.train_dynamics(dataset.to_dict(), embedding._inner, str(out),
                                              json.dumps(config), seed, resume, overwrite, progress))


def evaluate(env, policies: Mapping[str, "PlanDist | str | Callable"], episodes: int | None = None,
             env_steps: int | None = None, seed: int = 0, goal=None, layout=None,
             success_tolerance: float | None = None, max_steps: int | None = None) -> dict:
    """The paper's goal-reaching protocol, as ``mad eval``: every policy meets the same
    starts and goals; give ``episodes`` or ``env_steps``.

    ``env`` is a mad env id (run in Rust, with mad's goals and distances), a
    :class:`mad.MadEnv`, or **any** ``gymnasium.Env`` or a callable that makes one (run in
    Python, :func:`mad.evaluation.evaluate_env`): episode ``k`` starts from
    ``env.reset(seed=seed + k)``; its goal is a goal env's ``desired_goal`` (read through
    ``layout``, a :class:`mad.ObservationLayout`, by default the one for its dict
    observations) or ``goal`` (an observation, or a callable ``goal(k, rng)``); success is
    ``info["success"]`` where the env reports it, else the achieved goal within
    ``success_tolerance``.

    ``policies`` maps labels to a :class:`PlanDist`, a :class:`mad.GCSL`, ``"random"``, a
    callable ``policy(obs, goal) -> action`` (the observation and goal as the env gives them),
    or, on mad's own envs, a policy spec as ``mad eval --policy`` reads it
    (``"plan-dist:PHI_DIR,RHO_DIR[,PLANNER]"``, ``"gcsl:DIR[,greedy|sample]"``,
    ``"ddqn:DIR"``, ``"ddpg:DIR"``, ``"agent:DIR"``).

    Returns ``{label: {"summary": ..., "episodes": [...]}}`` with success rate, final
    distance, length and return as ``mad eval`` reports them."""
    from .envs import MadEnv
    from .evaluation import evaluate_env

    if isinstance(env, MadEnv):
        env = env.env_id
    if not isinstance(env, str):
        return evaluate_env(env, policies, episodes=episodes, env_steps=env_steps, seed=seed,
                            goal=goal, layout=layout, success_tolerance=success_tolerance,
                            max_steps=max_steps)
    if any(x is not None for x in (goal, layout, success_tolerance, max_steps)):
        raise ValueError("goal, layout, success_tolerance and max_steps are for an env mad does not "
                         f"know; {env!r} brings its own goals, success test and time limit")
    from .gcsl import GCSL

    def inner(p):
        if isinstance(p, PlanDist):
            return p._inner
        if isinstance(p, GCSL):
            raise ValueError("a loaded GCSL policy is evaluated on mad's envs by its directory: "
                             "\"gcsl:DIR\" (or on your own env, passing the env itself)")
        return p

    items = [(label, inner(p)) for label, p in policies.items()]
    results = json.loads(_mad.evaluate_policies(env, items, episodes, env_steps, seed))
    return {r["label"]: {"summary": r["summary"], "episodes": r["episodes"]} for r in results}
