"""OGBench's PointMaze datasets regenerated locally with OGBench's own protocol.

OGBench (Park et al., ICLR 2025) records PointMaze with a noisy BFS oracle
(``data_gen_scripts/generate_locomaze.py``, settings from ``commands.sh``): the action is
the unit vector from the agent toward the centre of the next cell on a BFS path to the
current goal, plus N(0, 0.5²) per component, clipped to [−1, 1]; envs made with
``terminate_at_goal=False``.

* ``navigate``: start uniform over free cells, goal uniform over vertex cells (free cells
  that are not straight corridor cells), a new goal whenever ``info["success"]``;
  1000 episodes of 1001 rows (giant: 500 of 2001).
* ``stitch``: goal exactly 4 BFS cells from the start (the start itself when none is),
  never changed; 5000 episodes of 201 rows.

Plus a validation set of a tenth as many episodes, as OGBench's ``-val`` file. OGBench's
generator draws from numpy's unseeded global RNG; this one is seeded (our draws from a
``numpy.random.Generator``, the env's own start noise from the global RNG seeded with the
same seed), so a dataset is labelled "regenerated with OGBench's protocol", never "the
official dataset".

Rows follow OGBench's layout: row t holds the observation before action t; ``terminals``
marks each episode's last row, whose action has no recorded outcome (padding in ``mad``'s
format). ``qpos`` and ``qvel`` are the simulator's state at each row, as OGBench stores.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..data import Dataset
from .files import write_atomic
from .mazes import NOISE, DatasetName, Maze, make_env
from .progress import Progress

COLLECTOR = "ogbench-protocol"


def _episode_task(maze: Maze, kind: str, rng: np.random.Generator) -> tuple[tuple, tuple]:
    start = maze.free[rng.integers(len(maze.free))]
    if kind == "navigate":
        return start, maze.vertices[rng.integers(len(maze.vertices))]
    near = maze.cells_at(start, 4)
    return start, (near[rng.integers(len(near))] if near else start)


def collect(name: str, seed: int, episodes: int | None = None, episode_rows: int | None = None,
            noise: float = NOISE, validation: bool = True, progress: bool = True) -> dict[str, dict]:
    """Record ``name`` (e.g. ``pointmaze-medium-navigate-v0``) with OGBench's protocol.

    Returns ``{"train": arrays, "val": arrays}`` in OGBench's layout (``observations``,
    ``actions``, ``terminals``, ``qpos``, ``qvel``); ``val`` holds a tenth as many
    episodes (absent when ``validation`` is false). ``episodes`` and ``episode_rows``
    default to OGBench's sizes."""
    dataset = DatasetName.parse(name)
    default_episodes, default_rows = dataset.sizes
    episodes = default_episodes if episodes is None else int(episodes)
    rows = default_rows if episode_rows is None else int(episode_rows)
    if episodes < 1:
        raise ValueError(f"--episodes must be at least 1, got {episodes}")
    if rows < 2:
        raise ValueError(f"--episode-rows must be at least 2 (one transition), got {rows}")
    if episodes * rows > 50_000_000:
        raise ValueError(f"{episodes} episodes of {rows} rows is {episodes * rows} rows; "
                         "the most this generator writes is 50 000 000")
    if not (np.isfinite(noise) and noise >= 0):
        raise ValueError(f"noise must be a finite number ≥ 0, got {noise}")
    n_val = episodes // 10 if validation else 0
    env = make_env(dataset.env_name, max_episode_steps=rows, terminate_at_goal=False)
    u = env.unwrapped
    maze = Maze(u)
    rng = np.random.default_rng(seed)
    np.random.seed(seed % 2**32)  # the env's own start noise (OGBench's global draws)
    env.reset(seed=seed)
    total = (episodes + n_val) * rows
    obs = np.empty((total, 2), np.float32)
    act = np.empty((total, 2), np.float32)
    qpos = np.empty((total, 2), np.float32)
    qvel = np.empty((total, 2), np.float32)
    row = 0
    bar = Progress(episodes + n_val, f"generate {name}", "episodes") if progress else None
    try:
        for _ in range(episodes + n_val):
            init_ij, goal_ij = _episode_task(maze, dataset.kind, rng)
            ob, _ = env.reset(options=dict(task_info=dict(init_ij=init_ij, goal_ij=goal_ij)))
            for t in range(rows):
                xy = u.get_xy()
                direction = maze.direction(xy, u.cur_goal_xy)
                action = np.clip(direction + rng.normal(0.0, noise, 2), -1.0, 1.0)
                obs[row], act[row] = ob, action
                qpos[row], qvel[row] = u.data.qpos, u.data.qvel
                row += 1
                # The package's step (success, teleports); the episode length is ours.
                ob, _, _, _, info = u.step(action)
                if info["success"] and dataset.kind == "navigate":
                    u.set_goal(maze.vertices[rng.integers(len(maze.vertices))])
            if bar is not None:
                bar.update()
    finally:
        if bar is not None:
            bar.close()
    terminals = np.zeros(total, bool)
    terminals[rows - 1::rows] = True
    arrays = {"observations": obs, "actions": act, "terminals": terminals, "qpos": qpos, "qvel": qvel}
    split = episodes * rows
    out = {"train": {k: v[:split] for k, v in arrays.items()}}
    if n_val:
        out["val"] = {k: v[split:] for k, v in arrays.items()}
    return out


def to_dataset(arrays: dict, name: str, seed: int | None, noise: float = NOISE) -> Dataset:
    """OGBench-layout arrays as a ``mad`` dataset of the env ``name`` was recorded in."""
    from gymnasium import spaces

    dataset = DatasetName.parse(name)
    notes = json.dumps({
        "ogbench_dataset": name,
        "protocol": "regenerated with OGBench's protocol (noisy BFS oracle, "
                    f"noise {noise}); not the official dataset",
    })
    return Dataset.from_ogbench(
        arrays,
        dataset.env_name,
        spaces.Box(-np.inf, np.inf, (2,), np.float64),
        spaces.Box(-1.0, 1.0, (2,), np.float32),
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
             progress: bool = True) -> list[Path]:
    """Record ``name`` and write it to ``out`` (and its validation set beside it, OGBench's
    ``-val`` name): ``fmt="mad"`` is ``mad``'s dataset format, ``"ogbench"`` OGBench's own
    npz layout. Refuses existing files unless ``overwrite``. Returns the paths written."""
    if fmt not in ("mad", "ogbench"):
        raise ValueError(f"unknown format {fmt!r}; use 'mad' or 'ogbench'")
    out = Path(out)
    DatasetName.parse(name)
    paths = [out, val_path(out)]
    for p in paths:
        if p.exists() and not overwrite:
            raise FileExistsError(f"{p} exists; pass --overwrite to replace it")
    out.parent.mkdir(parents=True, exist_ok=True)
    splits = collect(name, seed, episodes, episode_rows, progress=progress)
    written = []
    for split, path in zip(("train", "val"), paths):
        if split not in splits:
            continue
        if fmt == "mad":
            to_dataset(splits[split], name, seed).save(path)
        else:
            write_atomic(path, lambda tmp, a=splits[split]: np.savez_compressed(tmp, **a), suffix=".tmp.npz")
        written.append(path)
    return written


def load(path, name: str | None = None) -> Dataset:
    """A dataset file for training: ``mad``'s format as written by :func:`generate`, or
    OGBench's own npz layout (the official files), which needs ``name``."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no dataset at {path}")
    with np.load(path, allow_pickle=False) as z:
        keys = set(z.files)
        if "metadata" in keys:
            dataset = Dataset.load(path)
            recorded = dataset_name(dataset)
            if name is not None and recorded is not None and recorded != name:
                raise ValueError(f"{path} was generated as {recorded}, not {name}")
            if dataset.observations.shape[1] != 2 or not dataset.env_id.startswith("pointmaze-"):
                raise ValueError(f"{path} holds {dataset.env_id} data with {dataset.observations.shape[1]}-D "
                                 "observations; mad.ogbench trains on PointMaze's (x, y)")
            return dataset
        if {"observations", "actions", "terminals"} <= keys:
            if name is None:
                raise ValueError(f"{path} is in OGBench's layout; say which dataset it is with --dataset")
            arrays = {k: z[k] for k in ("observations", "actions", "terminals")}
        else:
            raise ValueError(f"{path} is neither a mad dataset (no `metadata`) nor OGBench's layout "
                             f"(`observations`, `actions`, `terminals`); it holds {sorted(keys)}")
    obs = np.asarray(arrays["observations"])
    if obs.ndim != 2 or obs.shape[1] != 2:
        raise ValueError(f"{path}: PointMaze observations are [rows, 2] (x, y); this file's are {list(obs.shape)}")
    act = np.asarray(arrays["actions"])
    if act.shape != obs.shape:
        raise ValueError(f"{path}: PointMaze actions are [rows, 2]; this file's are {list(act.shape)}")
    return to_dataset(arrays, name, None)
