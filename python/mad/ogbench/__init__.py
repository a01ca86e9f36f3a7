"""OGBench's PointMaze end to end with mad: datasets regenerated with OGBench's protocol,
φ and ρ trained in Rust, Plan-Dist evaluated in OGBench's own MuJoCo envs with its
protocol (5 fixed tasks, success within the goal tolerance, averaged over tasks), and the
results beside OGBench's published agents. The command line is ``python -m mad.ogbench``.

Needs OGBench's envs (not a dependency of ``mad``):
``pip install --no-deps ogbench && pip install mujoco gymnasium tqdm imageio packaging``.
"""

from .mazes import DATASETS, DatasetName, Maze, make_env

__all__ = ["DATASETS", "DatasetName", "Maze", "make_env"]
