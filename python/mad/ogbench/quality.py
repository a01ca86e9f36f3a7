"""How well a φ orders a maze: d̂ between cell centres against the BFS cell distance.

The point moves at most 0.2·√2 per step and a cell is 4 units, so a MAD in steps grows
with the BFS distance in cells; Plan-Dist needs d̂ to fall along the way to the goal. The
figures are the Spearman rank correlation of d̂(c, g) with BFS(c, g) over every pair of
free cells (c ≠ g), and the fraction of cells from which some neighbour on a shortest
path has a lower d̂ to the goal (1: no cell is a local minimum of d̂ on the way).
"""

from __future__ import annotations

import numpy as np

from .mazes import Maze, make_env


def _ranks(x: np.ndarray) -> np.ndarray:
    order = np.argsort(x, kind="stable")
    ranks = np.empty(len(x))
    ranks[order] = np.arange(len(x))
    # Ties share their mean rank.
    _, inverse, counts = np.unique(x, return_inverse=True, return_counts=True)
    sums = np.bincount(inverse, weights=ranks)
    return (sums / counts)[inverse]


def phi_quality(embedding, env_name: str) -> dict:
    """``{"spearman", "descent", "cells"}`` for ``embedding`` in ``env_name``'s maze."""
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
            i, j = cells[c]
            nbrs = [index[(i + di, j + dj)] for di, dj in ((-1, 0), (1, 0), (0, -1), (0, 1))
                    if (i + di, j + dj) in index and bfs[index[(i + di, j + dj)], g] < bfs[c, g]]
            total += 1
            good += any(d_hat[m, g] < d_hat[c, g] for m in nbrs)
    return {"spearman": spearman, "descent": good / total, "cells": n}
