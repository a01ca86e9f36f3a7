"""OGBench end to end with mad: datasets regenerated with OGBench's protocol, φ and ρ
trained in Rust, Plan-Dist evaluated in OGBench's own MuJoCo envs with its protocol (5
fixed tasks, ``info["success"]``, averaged over tasks), and the results beside OGBench's
published agents. The command line is ``python -m mad.ogbench``.

One harness for every family: ``datasets`` (generate, load), ``train``, ``evaluation``,
``table`` and ``progress`` are shared; each family is a module of facts (:mod:`.pointmaze`:
PointMaze's mazes, :mod:`.manipspace`: cube, scene and puzzle) building one
:class:`~.families.Family`; φ's recipes are one table (:mod:`.recipes`).

Needs OGBench's envs (not a dependency of ``mad``):
``pip install --no-deps ogbench && pip install mujoco gymnasium tqdm imageio packaging``,
plus ``dm_control`` for the manipulation envs.
"""

from .families import Family, all_datasets, family_of
from .mazes import DATASETS, DatasetName, Maze, make_env

__all__ = ["DATASETS", "DatasetName", "Family", "Maze", "all_datasets", "family_of", "make_env"]
