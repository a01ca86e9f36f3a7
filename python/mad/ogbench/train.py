"""``train``: φ then ρ (Plan-Dist's models) or GCBC on a PointMaze dataset, in Rust.

A run directory holds ``phi/`` and ``rho/`` (or ``gcbc/``), each a ``mad`` run directory
with its config, checkpoints and metrics, and ``train.json``: the dataset it came from,
the maze, the recipe and the seed, which ``eval`` checks against the maze it is asked for.

Actions: ρ reads the raw 2-D action and Plan-Dist chooses among a grid of candidates,
``planning_bins`` = 3 values per axis by default: {−1, 0, 1}², the eight compass moves at
full speed and standing still. The point moves 0.2·a per step, so the fastest moves are
on the box's boundary, and with Algorithm 1's N = 20 sampled sequences a finer grid only
adds slower moves that thin out the sample. GCBC relabels actions to a grid of 11 per
axis (121 classes; the paper's GCSL uses 41 per dimension on Pendulum's one).
"""

from __future__ import annotations

import json
from pathlib import Path

from .. import models
from ..gcsl import gcsl_config, train_gcsl
from .datasets import dataset_name, load
from .files import write_json
from .mazes import DatasetName

#: φ's recipes beyond mad's presets: name → (preset, overrides). ``pointmaze`` is the one
#: chosen by ``bench/ogbench_phi_ablation.py`` on pointmaze-large-navigate: the paper's
#: objective (eq. relaxed_pf, PER over trajectory pairs) on 64 random Fourier features of
#: (x, y) at σ = 0.05 cycles per unit (wavelengths of about a maze cell and up).
#: ``pointmaze-qrl`` is QRL's objective (mad's ``best``) with its push offset raised to 100
#: steps and the same Fourier scale: the paper's objective bounds distances only within a
#: trajectory, so on the stitch datasets' 200-step trajectories nothing keeps far states
#: apart, and QRL's push on random pairs does (large-stitch: Spearman 0.95 against 0.23).
#: ``pointmaze-qrl-ogbench`` shapes that push as OGBench's QRL agent does
#: (``impls/agents/qrl.py``: ``100 · softplus(5 − d/100)``, i.e. offset 500 steps at
#: β = 0.01): with offset 100 at β = 0.1 the push fades out beyond about 150 steps, less
#: than a large maze's distances (up to about 380 steps; giant: 620), and φ is left free to put far
#: states in any order. The stitch datasets' recipe (large-stitch, seed 0, 100 000 steps:
#: 78.0 with action repeat 4, against 44.4 with offset 100).
RECIPES = {
    "pointmaze": ("paper", {"input_encoding": {"kind": "fourier", "features": 64, "scale": 0.05}}),
    "pointmaze-qrl": ("best", {"objective": {"push_offset": 100.0}, "input_encoding": {"scale": 0.05}}),
    "pointmaze-qrl-ogbench": ("best", {"objective": {"push_offset": 500.0, "push_beta": 0.01},
                                       "input_encoding": {"scale": 0.05}}),
}

#: ρ's planning grid per action axis (see the module docs).
PLANNING_BINS = 3
#: GCBC's action grid per axis.
GCBC_ACTION_BINS = 11


def read_run(run) -> dict:
    """A run directory's ``train.json``."""
    path = Path(run) / "train.json"
    if not path.exists():
        raise FileNotFoundError(f"{run} is not a mad.ogbench run (no train.json); train it with "
                                "`python -m mad.ogbench train`")
    return json.loads(path.read_text())


def _stage(path: Path, resume: bool, overwrite: bool, stale: bool = False) -> dict:
    """How to open one stage's directory: continue it from its checkpoint when resuming and
    it has one; start it again (replacing what is there) when resuming and it has none
    (killed before its first checkpoint: nothing finished is lost) or when ``stale`` (its
    input was trained again in this call)."""
    if not path.exists():
        return {"resume": False, "overwrite": overwrite}
    if stale:
        return {"resume": False, "overwrite": True}
    has_checkpoint = (path / "checkpoints" / "latest").is_file()
    return {"resume": resume and has_checkpoint, "overwrite": overwrite or (resume and not has_checkpoint)}


def train(data, out, seed: int = 0, method: str = "plan-dist", preset: str = "pointmaze",
          dynamics_preset: str = "paper", steps: int | None = None, dynamics_steps: int | None = None,
          config: str | None = None, dataset: str | None = None, resume: bool = False,
          overwrite: bool = False, progress: bool = True) -> dict:
    """Train on the dataset file ``data`` into the run directory ``out``; returns the
    ``train.json`` record. ``preset`` is φ's recipe (``pointmaze``; ``best``: QRL's objective
    on Fourier features; ``paper``: eq. relaxed_pf with PER over all trajectory pairs), ``steps`` its
    training steps; ``config`` a JSON file of φ overrides. The default, ``pointmaze``, is
    :data:`RECIPES`' chosen recipe; any of mad's presets (``paper``, ``best``, ``quick``,
    ``authors``) also works."""
    if method not in ("plan-dist", "gcbc"):
        raise ValueError(f"unknown method {method!r}; use 'plan-dist' or 'gcbc'")
    if resume and overwrite:
        raise ValueError("--resume and --overwrite exclude each other; choose one")
    for name, value in (("--steps", steps), ("--dynamics-steps", dynamics_steps)):
        if value is not None and value < 1:
            raise ValueError(f"{name} must be at least 1, got {value}")
    out = Path(out)
    record_path = out / "train.json"
    if out.exists() and any(out.iterdir()) and not (resume or overwrite):
        raise FileExistsError(f"{out} exists; pass --resume to continue it or --overwrite to replace it")
    ds = load(data, dataset)
    name = dataset_name(ds) or dataset
    if name is None:
        raise ValueError(f"{data} does not record its OGBench dataset; say which it is with --dataset")
    DatasetName.parse(name)
    overrides = json.loads(Path(config).read_text()) if config else {}
    if not isinstance(overrides, dict):
        raise ValueError(f"--config {config}: expected a JSON object of settings")
    # The settings, checked before anything is written: the recipe's, then --config's,
    # then --steps, each merged as nested settings over the last (a --config `objective`
    # changes the fields it names and keeps the recipe's others).
    config_layer = (overrides, f"--config {config}")
    steps_layer = ({"schedule": {"steps": steps}} if steps is not None else {}, "--steps")
    if method == "plan-dist":
        base, recipe_overrides = RECIPES.get(preset, (preset, {}))
        if base not in models.setting_names("embedding"):
            raise ValueError(f"unknown preset {preset!r}; use one of mad's presets "
                             f"({', '.join(models.setting_names('embedding'))}) or a PointMaze "
                             f"recipe ({', '.join(RECIPES)})")
        phi_config = models.embedding_config(base, (recipe_overrides, f"the {preset} recipe"),
                                             config_layer, steps_layer)
    else:
        if overrides.get("variant", "gcsl") != "gcsl":
            raise ValueError(f"--config {config}: GCBC is GCSL without a horizon input; its "
                             f"variant is gcsl, not {overrides['variant']!r}")
        gcbc_config = gcsl_config("paper", "gcsl", ({"action_bins": GCBC_ACTION_BINS}, "GCBC's action grid"),
                                  config_layer, steps_layer)
    out.mkdir(parents=True, exist_ok=True)
    record = {
        "dataset": name,
        "env_id": ds.env_id,
        "data": str(data),
        "n_transitions": ds.n_transitions,
        "seed": seed,
        "method": method,
    }
    if method == "gcbc":
        if not (resume and (out / "gcbc" / "gcsl.json").exists()):
            train_gcsl(ds, out / "gcbc", "paper", seed=seed, progress=progress,
                       **_stage(out / "gcbc", resume, overwrite), **gcbc_config)
        record["gcbc"] = {"dir": "gcbc"}
    else:
        # A resumed run keeps the stages that finished (their model file exists) and
        # continues the first unfinished one from its checkpoint; a ρ whose φ trains
        # again in this call is stale and trains again too.
        phi_kept = resume and (out / "phi" / "embedding.json").exists()
        if phi_kept:
            phi = models.Embedding.load(out / "phi")
        else:
            phi = models.train_embedding(ds, out / "phi", base, seed=seed, progress=progress,
                                         **_stage(out / "phi", resume, overwrite), **phi_config)
        rho_overrides: dict = {"planning_bins": PLANNING_BINS}
        if dynamics_steps is not None:
            rho_overrides["schedule"] = {"steps": dynamics_steps}
        if not (phi_kept and (out / "rho" / "dynamics.json").exists()):
            models.train_dynamics(ds, phi, out / "rho", dynamics_preset, seed=seed, progress=progress,
                                  **_stage(out / "rho", resume, overwrite, stale=not phi_kept),
                                  **rho_overrides)
        record["phi"] = {"dir": "phi", "preset": preset}
        if overrides:
            # The recipe's name alone would hide them: the table labels a run by its record.
            record["phi"]["overrides"] = overrides
        record["rho"] = {"dir": "rho", "preset": dynamics_preset}
    write_json(record_path, record)
    return record
