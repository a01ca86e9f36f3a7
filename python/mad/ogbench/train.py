"""``train``: φ then ρ (Plan-Dist's models) or GCBC on an OGBench dataset, in Rust.

A run directory holds ``phi/`` and ``rho/`` (or ``gcbc/``), each a ``mad`` run directory
with its config, checkpoints and metrics, and ``train.json``: the dataset it came from,
its env, the recipe and the seed, which ``eval`` checks against the dataset it is asked
for. What differs between families (φ's default recipe, ρ's planning grid, GCBC's
settings) is read from the dataset's :class:`~.families.Family`; φ's recipes are the one table
in :mod:`.recipes`.

Actions: ρ reads the raw action; Algorithm 1 chooses among a grid of candidates
(``planning_bins`` values per axis), CEM searches the raw actions. GCBC is GCSL without a
horizon with the family's settings (``Family.gcbc``): on PointMaze a classifier over a grid
of 11 values per axis, on manipulation OGBench's own GCBC (a Gaussian head on raw actions).
"""

from __future__ import annotations

import json
from pathlib import Path

from .. import models
from ..gcsl import gcsl_config, train_gcsl
from .datasets import dataset_name, load
from .families import family_of
from .files import write_json
from .recipes import recipe as find_recipe


def read_run(run) -> dict:
    """A run directory's ``train.json``."""
    path = Path(run) / "train.json"
    if not path.exists():
        raise FileNotFoundError(f"{run} is not a mad.ogbench run (no train.json); train it with "
                                "`python -m mad.ogbench train`")
    return json.loads(path.read_text())


def gcbc_head(run) -> str:
    """A GCBC run's action head (``grid`` or ``gaussian``), from its model's spec."""
    spec = Path(run) / read_run(run)["gcbc"]["dir"] / "gcsl.json"
    return json.loads(spec.read_text()).get("head", "grid")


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


def train(data, out, seed: int = 0, method: str = "plan-dist", preset: str | None = None,
          dynamics_preset: str = "paper", steps: int | None = None, dynamics_steps: int | None = None,
          config: str | None = None, dataset: str | None = None, resume: bool = False,
          overwrite: bool = False, progress: bool = True) -> dict:
    """Train on the dataset file ``data`` into the run directory ``out``; returns the
    ``train.json`` record. ``preset`` is φ's recipe: a row of :data:`.recipes.RECIPES` or
    any of mad's presets (``paper``, ``best``, ``quick``, ``authors``, ...); by default the
    dataset family's (``pointmaze``, ``manipspace``). ``steps`` is its training steps,
    ``config`` a JSON file of φ overrides."""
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
    # `load` refuses a file whose dataset is neither recorded nor given.
    name = dataset_name(ds) or dataset
    family = family_of(name)
    preset = family.recipe if preset is None else preset
    overrides = json.loads(Path(config).read_text()) if config else {}
    if not isinstance(overrides, dict):
        raise ValueError(f"--config {config}: expected a JSON object of settings")
    # The settings, checked before anything is written: the recipe's, then --config's,
    # then --steps, each merged as nested settings over the last (a --config `objective`
    # changes the fields it names and keeps the recipe's others).
    config_layer = (overrides, f"--config {config}")
    steps_layer = ({"schedule": {"steps": steps}} if steps is not None else {}, "--steps")
    if method == "plan-dist":
        chosen = find_recipe(preset)
        base = chosen.preset
        phi_config = models.embedding_config(base, (chosen.overrides, f"the {preset} recipe"),
                                             config_layer, steps_layer)
    else:
        if overrides.get("variant", "gcsl") != "gcsl":
            raise ValueError(f"--config {config}: GCBC is GCSL without a horizon input; its "
                             f"variant is gcsl, not {overrides['variant']!r}")
        gcbc_preset, gcbc_overrides = family.gcbc
        gcbc_config = gcsl_config(gcbc_preset, "gcsl", (gcbc_overrides, f"{family.name}'s GCBC settings"),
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
            train_gcsl(ds, out / "gcbc", gcbc_preset, seed=seed, progress=progress,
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
        rho_overrides: dict = {"planning_bins": family.planning_bins}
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
