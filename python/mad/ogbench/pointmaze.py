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


#: How many validation tasks each maze has, and the fixed seed they are drawn with (the
#: same tasks for every run, seed and setting, so that settings compare on one set).
VALIDATION_TASKS = 10
VALIDATION_SEED = 220501965


def validation_tasks(unwrapped) -> list[dict]:
    """The maze's validation tasks: start/goal cell pairs for choosing settings without
    OGBench's five test tasks (issue 31). Pairs of free cells whose BFS distance is at
    least half the maze's diameter (its longest shortest path between free cells), as
    long as the test tasks are meant to be, and none of them a test task's pair; drawn
    without replacement, uniformly, with :data:`VALIDATION_SEED`. Each is a ``task_info``
    for ``env.reset(options=dict(task_info=...))``. On the teleport maze the BFS ignores
    the teleporters, as the maze's own cell map does."""
    maze = Maze(unwrapped)
    test = {(tuple(int(v) for v in t["init_ij"]), tuple(int(v) for v in t["goal_ij"])) for t in unwrapped.task_infos}
    dist = {c: maze.bfs(c) for c in maze.free}
    diameter = max(int(d.max()) for d in dist.values())
    pairs = [(a, b) for a in maze.free for b in maze.free
             if dist[a][b] >= (diameter + 1) // 2 and (a, b) not in test]
    rng = np.random.default_rng(VALIDATION_SEED)
    picked = rng.choice(len(pairs), size=VALIDATION_TASKS, replace=False)
    return [dict(task_name=f"validation{k + 1}", init_ij=pairs[i][0], goal_ij=pairs[i][1])
            for k, i in enumerate(sorted(int(i) for i in picked))]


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
    # PointMaze's one setting (issue 31), chosen on the eight datasets' validation tasks
    # only (bench/ogbench_select.py; docs/results/ogbench-one-recipe/): the `pointmaze`
    # recipe, the graph planner with edges to each waypoint's 8 nearest, no detour
    # allowance and expected costs over the data's jumps (the teleporters), Algorithm 1
    # with N = 20, H = 5 for the local moves, each action held for 4 env steps.
    planner="graph",
    # Algorithm 1's H = 5, as the paper has it and the committed table was measured. The
    # planner's own default (an eighth of ρ's steps_across, which came later) looks 26
    # steps ahead on giant-navigate, and N = 20 random sequences that long plan worse:
    # seed 0, action repeat 4, 24.4 % against 62.8 % at H = 5 (the table's figure).
    horizon=5,
    planner_settings={"graph": {"edges": {"kind": "nearest", "k": 8}, "detour": 0.0, "jumps": True}},
    action_repeat=4,
    # ρ's planning grid: {−1, 0, 1}², the eight compass moves at full speed and standing
    # still. The point moves 0.2·a per step, so the fastest moves are on the box's
    # boundary, and with Algorithm 1's N = 20 sampled sequences a finer grid only adds
    # slower moves that thin out the sample.
    planning_bins=3,
    # GCBC relabels actions to 11 per axis (121 classes; the paper's GCSL uses 41 per
    # dimension on Pendulum's one).
    gcbc=("paper", {"action_bins": 11}),
    published=PUBLISHED,
    validation_tasks=validation_tasks,
    n_validation_tasks=VALIDATION_TASKS,
)
