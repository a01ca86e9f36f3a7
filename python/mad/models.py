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

import copy
import json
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
        """ρ(z, a) for codes ``[n, dim]`` under planning actions ``[n]`` (int)."""
        return self._inner.predict(as_f32(z, "z"), as_i64(actions, "actions").reshape(-1))

    def __repr__(self) -> str:
        return f"LatentDynamics({self.env_id!r}, n_actions={self.n_actions})"


class PlanDist:
    """Plan-Dist: model-predictive control in latent space toward a goal observation.

    ``planner="paper"`` is Algorithm 1 (N = 20 sequences of H = 5, the argmin's first
    action); ``"authors"`` is their code's softmin over first actions with their per-env
    settings; ``"authors-code"`` is that planner as their code computes it (one
    continuation through ρ's raw output); ``"softmin"`` draws a sequence by softmin. ``n_sequences``, ``horizon`` and
    ``temperature`` override the chosen planner's.
    """

    def __init__(self, embedding: Embedding, dynamics: LatentDynamics, planner: str = "paper",
                 n_sequences: int | None = None, horizon: int | None = None,
                 temperature: float | None = None, seed: int = 0):
        self.embedding = embedding
        self.dynamics = dynamics
        self._inner = _mad.RustPlanDist(embedding._inner, dynamics._inner, planner,
                                        n_sequences, horizon, temperature, seed)

    @property
    def config(self) -> dict:
        """The planner's settings."""
        return json.loads(self._inner.config_json())

    def act(self, obs, goal):
        """The action toward ``goal`` from ``obs``: an int (discrete), or a float32 array
        (the chosen torque candidate on a Box space)."""
        return self._inner.act(as_f32(obs, "obs").reshape(-1), as_f32(goal, "goal").reshape(-1))

    def __call__(self, obs, goal):
        return self.act(obs, goal)


def _merge(base: dict, overrides: Mapping[str, Any], path: str = "") -> dict:
    out = copy.deepcopy(base)
    for key, value in overrides.items():
        if key not in out:
            raise ValueError(f"unknown setting `{path}{key}`; the settings are {sorted(out)}")
        if (isinstance(value, Mapping) and isinstance(out[key], dict)
                and "kind" in value and value["kind"] != out[key].get("kind")):
            # Another variant of a tagged setting (`{"kind": "fourier", ...}`): its own fields.
            out[key] = copy.deepcopy(dict(value))
        elif isinstance(value, Mapping) and isinstance(out[key], dict):
            out[key] = _merge(out[key], value, f"{path}{key}.")
        else:
            out[key] = value
    return out


def embedding_config(preset: str = "paper", **overrides) -> dict:
    """The settings of an embedding preset (``"paper"``, ``"quick"``, ``"best"``: QRL's
    objective on random Fourier features, see the README, ``"authors"``: the authors'
    code's bias-free network and optimizer, or ``"maddist"`` / ``"td-maddist"``: the
    authors' 2025 MadDist and TDMadDist) with nested
    overrides, e.g. ``embedding_config("quick", schedule={"steps": 500})``."""
    return _merge(json.loads(_mad.embedding_preset(preset)), overrides)


def dynamics_config(preset: str = "paper", **overrides) -> dict:
    """The settings of a dynamics preset (``"paper"``, ``"quick"`` or ``"authors"``: the
    authors' code's network, loss and sampling) with nested overrides."""
    return _merge(json.loads(_mad.dynamics_preset(preset)), overrides)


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
    return Embedding(_mad.train_embedding(dataset.to_dict(), str(out), json.dumps(config),
                                          seed, resume, overwrite, progress))


def train_dynamics(dataset: Dataset, embedding: Embedding, out, preset: str = "paper", seed: int = 0,
                   resume: bool = False, overwrite: bool = False, progress: bool = False,
                   **overrides) -> LatentDynamics:
    """Train ρ on ``dataset`` with the frozen ``embedding`` into ``out`` (as
    ``mad dynamics train``); presets and overrides as :func:`train_embedding`."""
    config = dynamics_config(preset, **overrides)
    return LatentDynamics(_mad.train_dynamics(dataset.to_dict(), embedding._inner, str(out),
                                              json.dumps(config), seed, resume, overwrite, progress))


def evaluate(env_id: str, policies: Mapping[str, PlanDist | str | Callable], episodes: int | None = None,
             env_steps: int | None = None, seed: int = 0) -> dict:
    """The paper's goal-reaching protocol, as ``mad eval``: every policy meets the same
    starts and goals. ``policies`` maps labels to a :class:`PlanDist`, a policy spec as
    ``mad eval --policy`` reads it (``"random"``, ``"plan-dist:PHI_DIR,RHO_DIR[,PLANNER]"``,
    ``"gcsl:DIR[,greedy|sample]"`` from ``mad gcsl train``, ``"ddqn:DIR"`` or ``"ddpg:DIR"``
    from ``mad agent train``, ``"agent:DIR"`` for either) or a callable
    ``policy(obs, goal) -> action``. Give ``episodes`` or ``env_steps``.

    Returns ``{label: {"summary": ..., "episodes": [...]}}`` with success rate, final
    distance, length and return as ``mad eval`` reports them."""
    items = [(label, p._inner if isinstance(p, PlanDist) else p) for label, p in policies.items()]
    results = json.loads(_mad.evaluate_policies(env_id, items, episodes, env_steps, seed))
    return {r["label"]: {"summary": r["summary"], "episodes": r["episodes"]} for r in results}
