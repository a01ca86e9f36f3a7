"""How well a φ orders a maze: d̂ between cell centres against the BFS cell distance.

The point moves at most 0.2·√2 per step and a cell is 4 units, so a MAD in steps grows
with the BFS distance in cells; Plan-Dist needs d̂ to fall along the way to the goal. The
figures are the Spearman rank correlation of d̂(c, g) with BFS(c, g) over every pair of
free cells (c ≠ g), and the fraction of cells from which some neighbour on a shortest
path has a lower d̂ to the goal (1: no cell is a local minimum of d̂ on the way).

Where there is no maze to search (manipulation), :func:`temporal_quality` scores φ on
held-out trajectories instead: the Spearman correlation of d̂(s_i, s_j) with the steps
j − i between two states of one validation trajectory (an upper bound on their MAD, and
the only distance the data knows), and the median of d̂ / (j − i) per range of offsets (a
MAD-faithful φ keeps it at or below 1 and flat).

Per evaluation task, :func:`task_descent` follows d̂ greedily over the cells, from the
task's start cell to the neighbour of lowest d̂ to the goal while d̂ falls, and says
whether that walk reaches the goal cell or where it stops. A global Spearman of 0.95 can
hide a local minimum on one task's way; this says which tasks have one.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..models import Embedding
from .datasets import load, val_path
from .families import family_of_env
from .mazes import Maze, make_env
from .train import read_run


def _ranks(x: np.ndarray) -> np.ndarray:
    order = np.argsort(x, kind="stable")
    ranks = np.empty(len(x))
    ranks[order] = np.arange(len(x))
    # Ties share their mean rank.
    _, inverse, counts = np.unique(x, return_inverse=True, return_counts=True)
    sums = np.bincount(inverse, weights=ranks)
    return (sums / counts)[inverse]


def _cell_distances(embedding, env_name: str):
    """The maze's unwrapped env, its :class:`Maze`, and d̂ between every pair of cell
    centres (``d_hat[c, g]``, cells in ``maze.free`` order)."""
    env = make_env(env_name)
    env.reset(seed=0)
    u = env.unwrapped
    maze = Maze(u)
    cells = maze.free
    xy = np.array([u.ij_to_xy(c) for c in cells], dtype=np.float32)
    n = len(cells)
    z = embedding.encode(xy)
    d_hat = np.empty((n, n))
    for k in range(n):
        d_hat[:, k] = embedding.code_distance(z, np.repeat(z[k : k + 1], n, axis=0))
    return u, maze, d_hat


def _neighbours(cell: tuple[int, int], index: dict) -> list[tuple[int, int]]:
    i, j = cell
    return [(i + di, j + dj) for di, dj in ((-1, 0), (1, 0), (0, -1), (0, 1)) if (i + di, j + dj) in index]


def greedy_descent(maze: Maze, d_to_goal, start: tuple[int, int], goal: tuple[int, int]) -> tuple[int, int]:
    """The cell where following ``d_to_goal`` (one value per cell of ``maze.free``)
    downhill from ``start`` stops: ``goal`` itself, or the first cell none of whose
    neighbours has a lower value."""
    index = {c: i for i, c in enumerate(maze.free)}
    cell = start
    for _ in range(len(maze.free)):  # d̂ strictly falls, so no cell is visited twice
        if cell == goal:
            break
        best = min(_neighbours(cell, index), key=lambda m: d_to_goal[index[m]])
        if d_to_goal[index[best]] >= d_to_goal[index[cell]]:
            break
        cell = best
    return cell


def task_descent(embedding, env_name: str, task_set: str = "ogbench") -> list[dict]:
    """Per evaluation task (OGBench's 1…5, or the validation tasks):
    ``{"task", "bfs", "reached", "stuck_at"}``: the start cell's BFS distance to the goal
    cell, whether the greedy walk down d̂ (see :func:`greedy_descent`) reaches the goal
    cell, and else the BFS distance where it stops."""
    u, maze, d_hat = _cell_distances(embedding, env_name)
    index = {c: i for i, c in enumerate(maze.free)}
    if task_set == "validation":
        from .pointmaze import validation_tasks

        cells = [(tuple(t["init_ij"]), tuple(t["goal_ij"])) for t in validation_tasks(u)]
    else:
        cells = [(tuple(u.xy_to_ij(t["init_xy"])), tuple(u.xy_to_ij(t["goal_xy"]))) for t in u.task_infos]
    rows = []
    for k, (start, goal) in enumerate(cells, start=1):
        end = greedy_descent(maze, d_hat[:, index[goal]], start, goal)
        bfs = maze.bfs(goal)
        rows.append({"task": k, "bfs": int(bfs[start]), "reached": end == goal,
                     "stuck_at": None if end == goal else int(bfs[end])})
    return rows


def phi_quality(embedding, env_name: str) -> dict:
    """``{"spearman", "descent", "cells"}`` for ``embedding`` in ``env_name``'s maze."""
    _, maze, d_hat = _cell_distances(embedding, env_name)
    cells = maze.free
    n = len(cells)
    bfs = np.array([[maze.bfs(g)[c] for g in cells] for c in cells], dtype=float)
    off = ~np.eye(n, dtype=bool)
    a, b = _ranks(d_hat[off]), _ranks(bfs[off])
    spearman = float(np.corrcoef(a, b)[0, 1])
    index = {c: i for i, c in enumerate(cells)}
    good = total = 0
    for g in range(n):
        for c in range(n):
            if c == g:
                continue
            nbrs = [index[m] for m in _neighbours(cells[c], index) if bfs[index[m], g] < bfs[c, g]]
            total += 1
            good += any(d_hat[m, g] < d_hat[c, g] for m in nbrs)
    return {"spearman": spearman, "descent": good / total, "cells": n}


#: Offsets between the two states of a pair: ranges [low, high) of j − i.
OFFSET_BINS = ((1, 10), (10, 50), (50, 200), (200, 1001))
#: The pairs ``far_put_near`` counts: at least this many steps apart.
FAR_OFFSET = 100


def temporal_quality(embedding, dataset, pairs: int = 4000, seed: int = 0) -> dict:
    """``{"temporal_spearman", "ratio", "spearman_by_offset", "far_put_near", "pairs"}``:
    φ against the steps between two states of one trajectory of ``dataset`` (a
    :class:`mad.Dataset`, its validation set), ``pairs`` pairs with offsets spread evenly
    over :data:`OFFSET_BINS` (each bin's offsets uniform inside it). ``ratio`` is the median
    d̂ / (j − i) per bin and ``spearman_by_offset`` the Spearman correlation inside each
    bin: a φ trained on short pairs alone can order its first bin and no other.
    ``far_put_near`` reads separation: the share of the pairs at least
    :data:`FAR_OFFSET` apart that d̂ puts nearer than the median pair of the first bin."""
    if pairs < 1:
        raise ValueError(f"pairs must be at least 1, got {pairs}")
    rng = np.random.default_rng(seed)
    obs = np.asarray(dataset.observations)
    ends = np.asarray(dataset.ends)
    starts = np.concatenate([[0], ends[:-1]])
    lengths = ends - starts
    i_rows, j_rows = [], []
    per_bin = max(1, pairs // len(OFFSET_BINS))
    for low, high in OFFSET_BINS:
        fits = np.flatnonzero(lengths > low)
        if len(fits) == 0:
            continue
        traj = rng.choice(fits, per_bin)
        offset = np.minimum(rng.integers(low, high, per_bin), lengths[traj] - 1)
        first = starts[traj] + (rng.random(per_bin) * (lengths[traj] - offset)).astype(np.int64)
        i_rows.append(first)
        j_rows.append(first + offset)
    if not i_rows:
        raise ValueError("the validation trajectories are too short to hold a pair of states")
    i, j = np.concatenate(i_rows), np.concatenate(j_rows)
    d = np.asarray(embedding.code_distance(embedding.encode(obs[i]), embedding.encode(obs[j])), dtype=float)
    steps = (j - i).astype(float)
    spearman = float(np.corrcoef(_ranks(d), _ranks(steps))[0, 1])
    ratio, by_offset = {}, {}
    for low, high in OFFSET_BINS:
        inside, key = (steps >= low) & (steps < high), f"{low}-{high - 1}"
        if inside.any():
            ratio[key] = float(np.median(d[inside] / steps[inside]))
        if len(np.unique(steps[inside])) > 1:
            by_offset[key] = float(np.corrcoef(_ranks(d[inside]), _ranks(steps[inside]))[0, 1])
    first = (steps >= OFFSET_BINS[0][0]) & (steps < OFFSET_BINS[0][1])
    far = steps >= FAR_OFFSET
    far_put_near = float(np.mean(d[far] < np.median(d[first]))) if far.any() and first.any() else None
    return {"temporal_spearman": spearman, "ratio": ratio, "spearman_by_offset": by_offset,
            "far_put_near": far_put_near, "pairs": int(len(i))}


def run_quality(run, eval_dir=None) -> dict:
    """:func:`phi_quality` and :func:`task_descent` for a ``train`` run's φ, in the maze it
    was trained on; with ``eval_dir`` (an ``eval`` folder of that run), each task's success
    beside its greedy walk."""
    record = read_run(run)
    if "phi" not in record:
        raise ValueError(f"{run} holds no φ (it was trained with --method {record.get('method')})")
    phi = Embedding.load(Path(run) / record["phi"]["dir"])
    env_name = record["env_id"]
    if family_of_env(env_name).name != "pointmaze":
        source = val_path(Path(record["data"]))
        if not source.exists():
            raise FileNotFoundError(f"{env_name} has no maze to search, so φ is scored on the validation "
                                    f"file beside its training data, and {source} is not there")
        return {"model": str(run), "env_id": env_name,
                **temporal_quality(phi, load(source, record["dataset"]))}
    summary = None
    if eval_dir is not None:
        path = Path(eval_dir) / "eval.json"
        if not path.is_file():
            raise FileNotFoundError(f"{eval_dir} holds no eval.json; run `python -m mad.ogbench eval` first")
        summary = json.loads(path.read_text())
    tasks = task_descent(phi, env_name, (summary or {}).get("task_set", "ogbench"))
    if summary is not None:
        if summary.get("model") is not None and Path(summary["model"]).name != Path(run).resolve().name:
            raise ValueError(f"{eval_dir} evaluated {summary['model']}, not {run}")
        for row in tasks:
            result = summary["tasks"].get(str(row["task"]))
            row["success"] = None if result is None else result["success"]
    return {"model": str(run), "env_id": env_name, **phi_quality(phi, env_name), "tasks": tasks}


def format_quality(q: dict) -> str:
    """``run_quality``'s figures as lines of text."""
    if "temporal_spearman" in q:
        ratios = ", ".join(f"{k} steps {v:.2f}" for k, v in q["ratio"].items())
        by_offset = ", ".join(f"{k} steps {v:.3f}" for k, v in q["spearman_by_offset"].items())
        near = "" if q["far_put_near"] is None else (
            f"; {100 * q['far_put_near']:.1f}% of pairs ≥ {FAR_OFFSET} steps apart put nearer than the median "
            f"pair {OFFSET_BINS[0][0]}-{OFFSET_BINS[0][1] - 1} apart")
        return (f"{q['model']} ({q['env_id']}): Spearman of d̂ with the steps between held-out states "
                f"{q['temporal_spearman']:.3f} over {q['pairs']} pairs; median d̂/steps: {ratios}; "
                f"Spearman within each range: {by_offset}{near}")
    lines = [f"{q['model']} ({q['env_id']}): Spearman {q['spearman']:.3f}, descent {q['descent']:.3f} "
             f"over {q['cells']} cells"]
    for t in q["tasks"]:
        walk = "reaches the goal" if t["reached"] else f"stops {t['stuck_at']} cells from the goal"
        success = f", success {t['success']:.1f}%" if t.get("success") is not None else ""
        lines.append(f"  task {t['task']}: start {t['bfs']} cells away; the walk down d̂ {walk}{success}")
    return "\n".join(lines)
