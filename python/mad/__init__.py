"""mad: Minimum Action Distance state representations for goal-conditioned RL.

After Steccanella & Jonsson, *State Representation Learning for Goal-Conditioned
Reinforcement Learning* (ECML-PKDD 2022, arXiv 2205.01965). Every computation runs in Rust.

* Envs: :func:`make`, :func:`make_vec`, :func:`env_ids` (also ``gymnasium.make("mad/<id>")``).
* Data: :class:`Dataset` (load, save, collect, import OGBench / Minari, ``info()``).
* Models: :class:`Embedding` (φ), :class:`LatentDynamics` (ρ), :class:`PlanDist`,
  :func:`train_embedding`, :func:`train_dynamics`, :func:`evaluate`; the names of presets
  and planners, as the CLI takes them: :func:`setting_names`.
* Baselines: :class:`GCSL`, :func:`train_gcsl` (GCSL, GCSL-TVP, GCBC).
* OGBench: :mod:`mad.ogbench` (PointMaze end to end; ``python -m mad.ogbench``).
* Shaping: :class:`mad.wrappers.MADShaping`, a Gymnasium wrapper for any agent.
* Your own env: any ``gymnasium.Env`` in :meth:`Dataset.collect` and :func:`evaluate`;
  goal envs' dict observations through :class:`ObservationLayout`; a small goal env and
  its controllers to try it on: :mod:`mad.examples`.

Library errors arrive as ``ValueError``, ``FileNotFoundError``, ``FileExistsError`` or
``OSError`` with the library's message; a run stopped by Ctrl-C raises ``KeyboardInterrupt``.
"""

from . import _mad, examples, wrappers
from .data import Dataset, Trajectory
from .gcsl import GCSL, gcsl_config, train_gcsl
from .envs import MadEnv, MadVectorEnv, env_ids, make, make_vec, register_envs
from .goals import ObservationLayout
from .models import (
    Embedding,
    LatentDynamics,
    PlanDist,
    dynamics_config,
    embedding_config,
    evaluate,
    setting_names,
    teleport_check,
    train_dynamics,
    train_embedding,
)

__version__ = _mad.__version__

register_envs()

__all__ = [
    "Dataset",
    "Embedding",
    "GCSL",
    "LatentDynamics",
    "MadEnv",
    "MadVectorEnv",
    "ObservationLayout",
    "PlanDist",
    "Trajectory",
    "dynamics_config",
    "embedding_config",
    "env_ids",
    "evaluate",
    "examples",
    "gcsl_config",
    "make",
    "make_vec",
    "register_envs",
    "setting_names",
    "teleport_check",
    "train_dynamics",
    "train_embedding",
    "train_gcsl",
    "wrappers",
]
