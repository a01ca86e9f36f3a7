"""The offline baselines GCSL and GCSL-TVP (Ghosh et al. 2021), as ``mad gcsl train``.

GCSL relabels trajectory pairs in hindsight and fits the action by cross-entropy; with
``variant="gcsl"`` it has no horizon input, which is goal-conditioned behavioural cloning
(GCBC, OGBench's simplest baseline). Continuous actions are relabelled to a grid of
``action_bins`` values per dimension and the policy acts with the grid's points.
"""

from __future__ import annotations

import json

from . import _mad
from ._arrays import as_f32
from .data import Dataset
from .models import _layers


def gcsl_config(preset: str = "paper", variant: str | None = None, *layers, **overrides) -> dict:
    """The settings of a GCSL preset (``"paper"``: Table 2, 100 000 steps; ``"quick"``;
    ``"ogbench"``: OGBench's GCBC, a Gaussian head on raw actions, 10⁶ steps) with
    overrides as :func:`mad.embedding_config` takes them; ``variant`` (``"gcsl"`` or
    ``"tvp"``), when given, wins over any override's, as ``mad gcsl train --variant`` does
    (default: GCSL, unless an override says otherwise)."""
    all_layers = _layers(layers, overrides)
    if variant is not None:
        all_layers.append((json.dumps({"variant": variant}), "variant"))
    return json.loads(_mad.resolve_settings("gcsl", preset, all_layers))


class GCSL:
    """A trained GCSL policy: :meth:`start` an episode toward a goal, then :meth:`act`."""

    def __init__(self, inner: "_mad.RustGcsl"):
        self._inner = inner

    @classmethod
    def load(cls, path, acting: str | None = None, seed: int = 0) -> "GCSL":
        """Load ``mad gcsl train``'s model directory; ``acting`` is ``"greedy"`` or
        ``"sample"`` (default: as trained)."""
        return cls(_mad.RustGcsl.load(str(path), acting, seed))

    @property
    def env_id(self) -> str:
        return self._inner.env_id

    @property
    def spec(self) -> dict:
        return json.loads(self._inner.spec_json())

    def start(self, goal, max_steps: int | None = None) -> None:
        """Begin an episode toward ``goal`` of at most ``max_steps`` steps."""
        self._inner.start(as_f32(goal, "goal").reshape(-1), max_steps)

    def act(self, obs):
        """The action for ``obs``: an int, or a float32 array on a Box action space."""
        return self._inner.act(as_f32(obs, "obs").reshape(-1))

    def __repr__(self) -> str:
        return f"GCSL({self.env_id!r})"


def train_gcsl(dataset: Dataset, out, preset: str = "paper", variant: str | None = None, seed: int = 0,
               resume: bool = False, overwrite: bool = False, progress: bool = False,
               **overrides) -> GCSL:
    """Train GCSL on ``dataset`` into the run directory ``out`` (as ``mad gcsl train``)."""
    config = gcsl_config(preset, variant, **overrides)
    return GCSL(_mad.train_gcsl(dataset.to_dict(), str(out), json.dumps(config), seed, resume,
                                overwrite, progress))
