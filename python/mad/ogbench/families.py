"""The benchmark harness's one seam: an env family is a small record of facts.

``generate``, ``train``, ``eval``, ``quality`` and ``table`` are the same code for every
OGBench dataset; what differs between PointMaze and manipulation lives in a
:class:`Family`: its dataset names and sizes, how to record its data (OGBench's oracle for
that family), its spaces, how to make its evaluation env, its default recipe and planner,
its published figures. Adding a family is one module that builds one ``Family`` and one
line in :func:`families`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable


@dataclass(frozen=True)
class Family:
    """What the harness needs to know about one family of OGBench datasets."""

    #: Short name (``pointmaze``, ``manipspace``).
    name: str
    #: Dataset name → (env id, observation width, OGBench's episodes, rows per episode).
    datasets: dict[str, tuple[str, int, int, int]]
    #: Action width (every family's actions are Box(−1, 1)).
    action_dim: int
    #: ``collect(name, seed, episodes, rows, noise, n_val, bar)`` → OGBench-layout arrays of
    #: ``(episodes + n_val) · rows`` rows.
    collect: Callable[..., dict]
    #: The oracle's default noise (what ``generate`` records with).
    noise: float
    #: One line on how the data is recorded, stored in each dataset's provenance; its
    #: ``{noise}`` is filled with the noise the data was recorded with.
    protocol: str
    #: ``make_env(env_id)``: the evaluation env (OGBench's 5 tasks, its step limit).
    make_env: Callable
    #: φ's recipe (a name in :data:`mad.ogbench.recipes.RECIPES`) ``train`` uses by default.
    recipe: str
    #: The planner ``eval`` uses by default, and ρ's planning grid per action axis.
    planner: str
    planning_bins: int
    #: The planner's look-ahead ``eval`` uses when given none (None: the planner's own
    #: default, an eighth of ρ's ``steps_across``, never below 5 nor above 50).
    horizon: int | None
    #: The planner's other settings (``PlanDist(settings=)``) ``eval`` uses with the
    #: family's planner when given no ``--planner`` nor ``--planner-settings``.
    planner_settings: dict | None
    #: Env steps each of Plan-Dist's actions is held for when ``eval`` is given no
    #: ``--action-repeat`` (the simulator and exact probes act every step unless told).
    action_repeat: int
    #: GCBC's settings (the calibration baseline): a GCSL preset and overrides over it.
    gcbc: tuple[str, dict]
    #: OGBench's published success per dataset: (mean, std) for each of :data:`AGENTS`.
    published: dict[str, tuple] = field(default_factory=dict)
    #: The published agent our rows stand beside (the strongest of OGBench's there).
    reference_agent: str = "QRL"
    #: ``validation_tasks(env.unwrapped)`` → the family's validation tasks, ``task_info``
    #: dicts for ``reset(options=...)``, never one of OGBench's five test tasks: what
    #: settings are chosen on (``eval --task-set validation``). None: the family has none.
    validation_tasks: Callable | None = None
    n_validation_tasks: int = 0

    def env_name(self, dataset: str) -> str:
        return self.datasets[dataset][0]

    def obs_dim(self, dataset: str) -> int:
        return self.datasets[dataset][1]

    def sizes(self, dataset: str) -> tuple[int, int]:
        """OGBench's (episodes, rows per episode)."""
        return self.datasets[dataset][2], self.datasets[dataset][3]


#: The agents of OGBench's tables, in their order.
AGENTS = ("GCBC", "GCIVL", "GCIQL", "QRL", "CRL", "HIQL")


def families() -> tuple[Family, ...]:
    from .manipspace import FAMILY as MANIPSPACE
    from .pointmaze import FAMILY as POINTMAZE

    return (POINTMAZE, MANIPSPACE)


def all_datasets() -> list[str]:
    return sorted(name for f in families() for name in f.datasets)


def family_of(dataset: str) -> Family:
    """The family that records ``dataset``; a clear error naming every dataset otherwise."""
    for f in families():
        if dataset in f.datasets:
            return f
    raise ValueError(f"unknown dataset {dataset!r}; the datasets are {', '.join(all_datasets())}")


def family_of_env(env_id: str) -> Family:
    """The family whose datasets are recorded in ``env_id``."""
    for f in families():
        if any(spec[0] == env_id for spec in f.datasets.values()):
            return f
    raise ValueError(f"{env_id} is not an env of mad.ogbench's datasets")
