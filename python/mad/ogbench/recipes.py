"""φ's recipes for OGBench: one table of settings and labels, read by ``train`` (what a
recipe name trains), ``table`` (how a row is labelled) and ``bench/ogbench_phi_ablation.py``
(the variants it compares). A recipe is one of mad's embedding presets plus nested
overrides (as :func:`mad.models.embedding_config` merges them).

* ``pointmaze``, PointMaze's default: the paper's objective (eq. relaxed_pf, PER over
  trajectory pairs) on 64 random Fourier features of (x, y) at σ = 0.05 cycles per unit
  (wavelengths of about a maze cell and up), 20 000 steps. First chosen by
  ``bench/ogbench_phi_ablation.py`` on pointmaze-large-navigate (against the maze's BFS
  distances); then, with the graph planner, as part of PointMaze's one setting on the
  eight datasets' validation tasks (``bench/ogbench_select.py``), where it beat
  ``pointmaze-qrl-ogbench`` on the stitch datasets too: the graph stitches the
  trajectories, so φ needs only be right over short distances.
* ``pointmaze-qrl``: QRL's objective (mad's ``best``) with its push offset raised to 100
  steps and the same Fourier scale: the paper's objective bounds distances only within a
  trajectory, so on the stitch datasets' 200-step trajectories nothing keeps far states
  apart, and QRL's push on random pairs does (large-stitch: Spearman 0.95 against 0.23).
* ``pointmaze-qrl-ogbench`` shapes that push as OGBench's QRL agent does
  (``impls/agents/qrl.py``: ``100 · softplus(5 − d/100)``, i.e. offset 500 steps at
  β = 0.01): with offset 100 at β = 0.1 the push fades out beyond about 150 steps, less
  than a large maze's distances (up to about 380 steps; giant: 620). The stitch datasets'
  recipe (large-stitch, seed 0, 100 000 steps: 78.0 with action repeat 4, against 44.4
  with offset 100).
* ``manipspace``, manipulation's default: QRL's objective with OGBench's push on the
  *standardized* state. The states mix joint angles, velocities, positions ×10, quaternions
  and one-hot button states, whose spreads differ a hundredfold, and Fourier features of
  one σ cannot fit such a box (the warning ``train_embedding`` gives); standardizing puts
  every coordinate on one scale first. The play datasets' trajectories are 1001 steps, so
  distances reach hundreds of steps, as in a large maze: hence OGBench's push.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Recipe:
    #: One of mad's embedding presets.
    preset: str
    #: Nested setting overrides on top of the preset.
    overrides: dict = field(default_factory=dict)
    #: The table's words for it.
    label: str = ""
    #: True for the variants only the ablation script compares.
    ablation: bool = False


_FOURIER = {"input_encoding": {"kind": "fourier", "features": 64, "scale": 0.05}}
_OGBENCH_PUSH = {"push_offset": 500.0, "push_beta": 0.01}

RECIPES = {
    "pointmaze": Recipe("paper", {**_FOURIER, "schedule": {"steps": 20_000}},
                        "navigate recipe: φ by eq. relaxed_pf with PER on Fourier features"),
    "pointmaze-qrl": Recipe("best", {"objective": {"push_offset": 100.0}, "input_encoding": {"scale": 0.05}},
                            "φ by QRL's objective (push offset 100) on Fourier features"),
    "pointmaze-qrl-ogbench": Recipe(
        "best", {"objective": _OGBENCH_PUSH, "input_encoding": {"scale": 0.05}, "schedule": {"steps": 100_000}},
        "stitch recipe: φ by QRL's objective with OGBench's push (offset 500, β = 0.01) on Fourier features"),
    "manipspace": Recipe(
        "best", {"objective": _OGBENCH_PUSH, "input_encoding": {"kind": "raw"},
                 "input_normalization": "standardize"},
        "manipulation recipe: φ by QRL's objective with OGBench's push on standardized states"),
    "best": Recipe("best", {}, "φ by QRL's objective on Fourier features (mad's best preset)"),
    "paper": Recipe("paper", {}, "paper recipe: φ by eq. relaxed_pf with PER"),
    # The ablation's other variants (bench/ogbench_phi_ablation.py).
    "best-push100": Recipe("best", {"objective": {"push_offset": 100.0}}, ablation=True),
    "best-scale0.05": Recipe("best", {"input_encoding": {"scale": 0.05}}, ablation=True),
    "best-scale0.25": Recipe("best", {"input_encoding": {"scale": 0.25}}, ablation=True),
}


def recipe(name: str) -> Recipe:
    """The recipe ``name``: a row of :data:`RECIPES`, or any of mad's embedding presets
    by itself."""
    from .. import models

    if name in RECIPES:
        return RECIPES[name]
    if name in models.setting_names("embedding"):
        return Recipe(name, {}, f"φ preset {name}")
    raise ValueError(f"unknown recipe {name!r}; use one of mad's presets "
                     f"({', '.join(models.setting_names('embedding'))}) or a recipe "
                     f"({', '.join(n for n, r in RECIPES.items() if not r.ablation)})")


def label(name: str | None) -> str:
    """The table's words for the recipe ``name``."""
    r = RECIPES.get(name)
    return r.label if r is not None and r.label else f"φ preset {name}"
