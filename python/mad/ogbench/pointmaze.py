"""OGBench's PointMaze family: medium, large, giant and teleport mazes, navigate and stitch.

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

OGBench's generator draws from numpy's unseeded global RNG; this one is seeded (our draws
from a ``numpy.random.Generator``, the env's own start noise from the global RNG seeded
with the same seed). ``qpos`` and ``qvel`` are the simulator's state at each row, as
OGBench stores. The maze facts (cells, BFS, the oracle) are in :mod:`.mazes`.
"""

from __future__ import annotations

import numpy as np

from .families import Family
from .mazes import DATASETS, NOISE, DatasetName, Maze, make_env


def _episode_task(maze: Maze, kind: str, rng: np.random.Generator) -> tuple[tuple, tuple]:
    start = maze.free[rng.integers(len(maze.free))]
    if kind == "navigate":
        return start, maze.vertices[rng.integers(len(maze.vertices))]
    near = maze.cells_at(start, 4)
    return start, (near[rng.integers(len(near))] if near else start)


def collect(name: str, seed: int, episodes: int, rows: int, noise: float, n_val: int, bar) -> dict:
    """Record ``episodes + n_val`` episodes of ``rows`` rows of ``name`` with OGBench's
    noisy BFS oracle; arrays in OGBench's layout (``observations``, ``actions``,
    ``terminals``, ``qpos``, ``qvel``)."""
    dataset = DatasetName.parse(name)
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
    for _ in range(episodes + n_val):
        init_ij, goal_ij = _episode_task(maze, dataset.kind, rng)
        ob, _ = env.reset(options=dict(task_info=dict(init_ij=init_ij, goal_ij=goal_ij)))
        for _t in range(rows):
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
    terminals = np.zeros(total, bool)
    terminals[rows - 1::rows] = True
    return {"observations": obs, "actions": act, "terminals": terminals, "qpos": qpos, "qvel": qvel}


#: OGBench's published PointMaze figures (state-based, success in percent over 5 tasks ×
#: 50 episodes, mean ± std over 8 seeds, as quoted in the issue and the 2025 SAW paper).
PUBLISHED = {
    "pointmaze-medium-navigate-v0": ((9, 6), (63, 6), (53, 8), (82, 5), (29, 7), (79, 5)),
    "pointmaze-large-navigate-v0": ((29, 6), (45, 5), (34, 3), (86, 9), (39, 7), (58, 5)),
    "pointmaze-giant-navigate-v0": ((1, 2), (0, 0), (0, 0), (68, 7), (27, 10), (46, 9)),
    "pointmaze-medium-stitch-v0": ((23, 18), (70, 14), (21, 9), (80, 12), (0, 1), (74, 6)),
    "pointmaze-large-stitch-v0": ((7, 5), (12, 6), (31, 2), (84, 15), (0, 0), (13, 6)),
    "pointmaze-giant-stitch-v0": ((0, 0), (0, 0), (0, 0), (50, 8), (0, 0), (0, 0)),
}

FAMILY = Family(
    name="pointmaze",
    datasets={name: (DatasetName.parse(name).env_name, 2, *sizes) for name, sizes in DATASETS.items()},
    action_dim=2,
    collect=collect,
    noise=NOISE,
    protocol="regenerated with OGBench's protocol (noisy BFS oracle, noise {noise}); not the official dataset",
    make_env=make_env,
    recipe="pointmaze",
    planner="paper",
    # ρ's planning grid: {−1, 0, 1}², the eight compass moves at full speed and standing
    # still. The point moves 0.2·a per step, so the fastest moves are on the box's
    # boundary, and with Algorithm 1's N = 20 sampled sequences a finer grid only adds
    # slower moves that thin out the sample.
    planning_bins=3,
    # GCBC relabels actions to 11 per axis (121 classes; the paper's GCSL uses 41 per
    # dimension on Pendulum's one).
    gcbc_action_bins=11,
    published=PUBLISHED,
)
