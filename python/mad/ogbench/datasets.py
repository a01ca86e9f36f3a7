"""OGBench's datasets regenerated locally with OGBench's own protocol, for every family.

Each family (:mod:`.pointmaze`, :mod:`.manipspace`) records its data with OGBench's
oracle for it; this module is the part they share: sizes checked before anything is
allocated, a validation set of a tenth as many episodes (OGBench's ``-val`` file), the
files written atomically in ``mad``'s format or OGBench's own npz layout, loading either
back for training, and recording on several processes. A dataset is labelled
"regenerated with OGBench's protocol", never "the official dataset".

Rows follow OGBench's layout: row t holds the observation before action t; ``terminals``
marks each episode's last row, whose action has no recorded outcome (padding in ``mad``'s
format).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..data import Dataset
from .families import Family, family_of
from .files import write_atomic
from .progress import Progress

COLLECTOR = "ogbench-protocol"


#: The most rows one generate call records.
MAX_ROWS = 50_000_000
#: With ``workers``: episodes recorded per chunk, each chunk seeded on its own.
CHUNK = 10
#: The most worker processes one generate call starts.
MAX_WORKERS = 256


def chunk_seed(seed: int, chunk: int) -> int:
    """The seed chunk ``chunk`` of a chunked recording under ``seed`` is recorded with."""
    return int(np.random.SeedSequence([seed % 2**63, chunk]).generate_state(1, np.uint64)[0] % 2**63)


def _collect_chunked(family: Family, name: str, seed: int, total: int, rows: int, noise: float,
                     workers: int, chunk: int, bar) -> dict:
    """``total`` episodes in chunks of ``chunk``, each recorded by ``family.collect`` under
    its own :func:`chunk_seed` on one of ``workers`` processes, in chunk order: the same
    arrays for any number of workers."""
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from multiprocessing import get_context

    chunks = [(i, min(chunk, total - start)) for i, start in enumerate(range(0, total, chunk))]
    parts: list[dict | None] = [None] * len(chunks)
    # Spawned, not forked: each worker imports MuJoCo and the env afresh.
    with ProcessPoolExecutor(min(workers, len(chunks)), mp_context=get_context("spawn")) as pool:
        futures = {pool.submit(family.collect, name, chunk_seed(seed, i), n, rows, noise, 0, None): (i, n)
                   for i, n in chunks}
        try:
            for future in as_completed(futures):
                i, n = futures[future]
                parts[i] = future.result()
                if bar is not None:
                    bar.update(n)
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
    return {k: np.concatenate([part[k] for part in parts]) for k in parts[0]}


def collect(name: str, seed: int, episodes: int | None = None, episode_rows: int | None = None,
            noise: float | None = None, validation: bool = True, progress: bool = True,
            workers: int | None = None, chunk: int = CHUNK) -> dict[str, dict]:
    """Record ``name`` (e.g. ``pointmaze-medium-navigate-v0``, ``cube-single-play-v0``)
    with OGBench's protocol for its family.

    Returns ``{"train": arrays, "val": arrays}`` in OGBench's layout (``observations``,
    ``actions``, ``terminals``, ``qpos``, ``qvel``, and what else the family stores);
    ``val`` holds a tenth as many episodes (absent when ``validation`` is false).
    ``episodes``, ``episode_rows`` and ``noise`` default to OGBench's.

    Without ``workers`` the episodes are one stream under ``seed`` (as every committed
    figure's data was recorded). With ``workers`` (1 to 256) they are recorded in chunks of
    ``chunk`` episodes, each under its own seed from ``seed`` (:func:`chunk_seed`), on that
    many processes: the same arrays for any number of workers, though not the one stream's."""
    family = family_of(name)
    default_episodes, default_rows = family.sizes(name)
    episodes = default_episodes if episodes is None else int(episodes)
    rows = default_rows if episode_rows is None else int(episode_rows)
    noise = family.noise if noise is None else float(noise)
    if episodes < 1:
        raise ValueError(f"--episodes must be at least 1, got {episodes}")
    if rows < 2:
        raise ValueError(f"--episode-rows must be at least 2 (one transition), got {rows}")
    if episodes * rows > MAX_ROWS:
        raise ValueError(f"{episodes} episodes of {rows} rows is {episodes * rows} rows; "
                         f"the most this generator writes is {MAX_ROWS:_}".replace("_", " "))
    if not (np.isfinite(noise) and noise >= 0):
        raise ValueError(f"noise must be a finite number ≥ 0, got {noise}")
    if workers is not None and not (isinstance(workers, int) and not isinstance(workers, bool)
                                    and 1 <= workers <= MAX_WORKERS):
        raise ValueError(f"--workers must be 1..{MAX_WORKERS}, got {workers!r}")
    if not (isinstance(chunk, int) and not isinstance(chunk, bool) and chunk >= 1):
        raise ValueError(f"chunk must be a whole number of episodes ≥ 1, got {chunk}")
    n_val = episodes // 10 if validation else 0
    bar = Progress(episodes + n_val, f"generate {name}", "episodes") if progress else None
    try:
        if workers is None:
            arrays = family.collect(name, seed, episodes, rows, noise, n_val, bar)
        else:
            arrays = _collect_chunked(family, name, seed, episodes + n_val, rows, noise, workers, chunk, bar)
    finally:
        if bar is not None:
            bar.close()
    split = episodes * rows
    out = {"train": {k: v[:split] for k, v in arrays.items()}}
    if n_val:
        out["val"] = {k: v[split:] for k, v in arrays.items()}
    return out


def to_dataset(arrays: dict, name: str, seed: int | None, noise: float | None = None,
               chunk: int | None = None) -> Dataset:
    """OGBench-layout arrays as a ``mad`` dataset of the env ``name`` was recorded in;
    ``noise`` is the oracle's noise they were recorded with (default: the family's);
    ``chunk``, the episodes per separately seeded chunk when they were recorded so."""
    from gymnasium import spaces

    family = family_of(name)
    protocol = family.protocol.format(noise=family.noise if noise is None else noise)
    notes = {"ogbench_dataset": name, "protocol": protocol}
    if chunk is not None:
        notes["seeding"] = f"chunks of {chunk} episodes, each under its own seed from the seed"
    notes = json.dumps(notes)
    return Dataset.from_ogbench(
        arrays,
        family.env_name(name),
        spaces.Box(-np.inf, np.inf, (family.obs_dim(name),), np.float64),
        spaces.Box(-1.0, 1.0, (family.action_dim,), np.float32),
        collector=COLLECTOR,
        seed=seed,
        notes=notes,
    )


def dataset_name(dataset: Dataset) -> str | None:
    """The OGBench dataset a ``mad`` dataset was regenerated as (None if not recorded)."""
    try:
        return json.loads(dataset.meta["provenance"]["notes"]).get("ogbench_dataset")
    except (KeyError, TypeError, ValueError, AttributeError):
        return None


def val_path(path: Path) -> Path:
    """OGBench's name for the validation file beside ``path`` (``x.npz`` → ``x-val.npz``)."""
    return path.with_name(path.name[: -len(".npz")] + "-val.npz" if path.name.endswith(".npz")
                          else path.name + "-val")


def generate(name: str, out, seed: int = 0, episodes: int | None = None,
             episode_rows: int | None = None, fmt: str = "mad", overwrite: bool = False,
             progress: bool = True, workers: int | None = None) -> list[Path]:
    """Record ``name`` and write it to ``out`` (and its validation set beside it, OGBench's
    ``-val`` name): ``fmt="mad"`` is ``mad``'s dataset format, ``"ogbench"`` OGBench's own
    npz layout. Refuses existing files unless ``overwrite``. ``workers``: record in
    separately seeded chunks on that many processes (:func:`collect`). Returns the paths
    written."""
    if fmt not in ("mad", "ogbench"):
        raise ValueError(f"unknown format {fmt!r}; use 'mad' or 'ogbench'")
    out = Path(out)
    family_of(name)
    paths = [out, val_path(out)]
    for p in paths:
        if p.exists() and not overwrite:
            raise FileExistsError(f"{p} exists; pass --overwrite to replace it")
    out.parent.mkdir(parents=True, exist_ok=True)
    splits = collect(name, seed, episodes, episode_rows, progress=progress, workers=workers)
    written = []
    for split, path in zip(("train", "val"), paths):
        if split not in splits:
            continue
        if fmt == "mad":
            to_dataset(splits[split], name, seed, chunk=None if workers is None else CHUNK).save(path)
        else:
            write_atomic(path, lambda tmp, a=splits[split]: np.savez_compressed(tmp, **a), suffix=".tmp.npz")
        written.append(path)
    return written


def _check_shapes(path: Path, family: Family, name: str, obs_shape, act_shape) -> None:
    width, action_dim = family.obs_dim(name), family.action_dim
    if len(obs_shape) != 2 or obs_shape[1] != width:
        raise ValueError(f"{path}: {name}'s observations are [rows, {width}]; this file's are {list(obs_shape)}")
    if tuple(act_shape) != (obs_shape[0], action_dim):
        raise ValueError(f"{path}: {name}'s actions are [rows, {action_dim}]; this file's are {list(act_shape)}")


def load(path, name: str | None = None) -> Dataset:
    """A dataset file for training: ``mad``'s format as written by :func:`generate`, or
    OGBench's own npz layout (the official files), which needs ``name``."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no dataset at {path}")
    if name is not None:
        family_of(name)
    with np.load(path, allow_pickle=False) as z:
        keys = set(z.files)
        if "metadata" in keys:
            dataset = Dataset.load(path)
            recorded = dataset_name(dataset)
            if name is not None and recorded is not None and recorded != name:
                raise ValueError(f"{path} was generated as {recorded}, not {name}")
            name = recorded or name
            if name is None:
                raise ValueError(f"{path} holds {dataset.env_id} data and records no OGBench dataset; mad.ogbench "
                                 "trains on PointMaze and manipulation datasets (`python -m mad.ogbench generate`), "
                                 "or say which dataset a file is with --dataset")
            family = family_of(name)
            if dataset.env_id != family.env_name(name):
                raise ValueError(f"{path} holds {dataset.env_id} data; {name} is recorded in {family.env_name(name)}")
            _check_shapes(path, family, name, dataset.observations.shape, dataset.actions.shape)
            return dataset
        if {"observations", "actions", "terminals"} <= keys:
            if name is None:
                raise ValueError(f"{path} is in OGBench's layout; say which dataset it is with --dataset")
            arrays = {k: z[k] for k in ("observations", "actions", "terminals")}
        else:
            raise ValueError(f"{path} is neither a mad dataset (no `metadata`) nor OGBench's layout "
                             f"(`observations`, `actions`, `terminals`); it holds {sorted(keys)}")
    _check_shapes(path, family_of(name), name, np.shape(arrays["observations"]), np.shape(arrays["actions"]))
    return to_dataset(arrays, name, None)
