"""OGBench's PointMaze: the dataset names, the maze's cells and the BFS oracle.

Everything here reads OGBench's own env (``ogbench.locomaze``): the maze map, the cell
size and offsets, the tasks. The oracle is the one OGBench's data generator steers by
(``get_oracle_subgoal``: the centre of the next cell on a BFS path to the goal's cell),
with each goal's BFS map computed once instead of at every step; a test checks it
against the package's function.
"""

from __future__ import annotations

import heapq
import re
from collections import deque
from dataclasses import dataclass

import numpy as np

#: The PointMaze datasets OGBench publishes, with their generator's settings
#: (``data_gen_scripts/commands.sh``): episodes, rows per episode, action noise.
DATASETS = {
    f"pointmaze-{maze}-{kind}-v0": (1000, 1001) if kind == "navigate" else (5000, 201)
    for maze in ("medium", "large", "giant", "teleport")
    for kind in ("navigate", "stitch")
}
DATASETS["pointmaze-giant-navigate-v0"] = (500, 2001)
#: Gaussian action noise of OGBench's PointMaze datasets.
NOISE = 0.5

_NAME = re.compile(r"^pointmaze-(medium|large|giant|teleport)-(navigate|stitch)-v0$")

INSTALL_HINT = (
    "mad.ogbench needs OGBench's envs: pip install --no-deps ogbench && "
    "pip install mujoco gymnasium tqdm imageio packaging"
)


def _ogbench():
    try:
        import ogbench  # noqa: F401  (registers the envs)
        import ogbench.locomaze  # noqa: F401
    except ImportError as e:
        raise ImportError(f"{INSTALL_HINT} ({e})") from e
    return ogbench


@dataclass(frozen=True)
class DatasetName:
    """A parsed dataset name: ``pointmaze-<maze>-<kind>-v0``."""

    name: str
    maze: str
    kind: str

    @classmethod
    def parse(cls, name: str) -> "DatasetName":
        m = _NAME.match(name)
        if m is None:
            known = ", ".join(sorted(DATASETS))
            raise ValueError(f"unknown dataset {name!r}; the PointMaze datasets are {known}")
        return cls(name, m.group(1), m.group(2))

    @property
    def env_name(self) -> str:
        """The env OGBench records the dataset in (``pointmaze-medium-v0``)."""
        return f"pointmaze-{self.maze}-v0"

    @property
    def sizes(self) -> tuple[int, int]:
        """OGBench's (episodes, rows per episode)."""
        return DATASETS[self.name]


def make_env(env_name: str, max_episode_steps: int | None = None, terminate_at_goal: bool = True):
    """OGBench's env (``gymnasium.make`` after ``import ogbench``). Evaluation uses the
    registered step limit and ends at the goal; data collection does neither."""
    _ogbench()
    import gymnasium

    kwargs = {"terminate_at_goal": terminate_at_goal}
    if max_episode_steps is not None:
        kwargs["max_episode_steps"] = max_episode_steps
    return gymnasium.make(env_name, **kwargs)


class Maze:
    """The cells of a maze env (``env.unwrapped``): free cells, "vertex" cells, BFS."""

    def __init__(self, unwrapped):
        self.env = unwrapped
        self.map = np.asarray(unwrapped.maze_map)
        h, w = self.map.shape
        self.free = [(i, j) for i in range(h) for j in range(w) if self.map[i, j] == 0]
        self.vertices = [c for c in self.free if not self._corridor(*c)]
        self._bfs: dict[tuple[int, int], np.ndarray] = {}

    def _open(self, i: int, j: int) -> bool:
        h, w = self.map.shape
        return 0 <= i < h and 0 <= j < w and self.map[i, j] == 0

    def _corridor(self, i: int, j: int) -> bool:
        # A straight corridor cell: open on two opposite sides, walled on the other two
        # (OGBench's generator excludes these from navigate's goals).
        vertical = self._open(i - 1, j) and self._open(i + 1, j) and not self._open(i, j - 1) and not self._open(i, j + 1)
        horizontal = self._open(i, j - 1) and self._open(i, j + 1) and not self._open(i - 1, j) and not self._open(i + 1, j)
        return vertical or horizontal

    def bfs(self, source: tuple[int, int]) -> np.ndarray:
        """Cell distances from ``source`` (−1: unreachable), computed once per source."""
        source = tuple(int(v) for v in source)
        cached = self._bfs.get(source)
        if cached is not None:
            return cached
        dist = np.full(self.map.shape, -1, dtype=np.int64)
        dist[source] = 0
        queue = deque([source])
        while queue:
            i, j = queue.popleft()
            for di, dj in ((-1, 0), (0, -1), (1, 0), (0, 1)):
                ni, nj = i + di, j + dj
                if self._open(ni, nj) and dist[ni, nj] == -1:
                    dist[ni, nj] = dist[i, j] + 1
                    queue.append((ni, nj))
        self._bfs[source] = dist
        return dist

    def cells_at(self, source: tuple[int, int], steps: int) -> list[tuple[int, int]]:
        """Free cells exactly ``steps`` BFS steps from ``source`` (stitch's goals)."""
        dist = self.bfs(source)
        return [c for c in self.free if dist[c] == steps]

    def subgoal(self, xy: np.ndarray, goal_xy: np.ndarray) -> np.ndarray:
        """The centre of the next cell toward ``goal_xy``'s cell (the agent's own cell when
        it is there or the goal is unreachable), as ``get_oracle_subgoal``: the first
        neighbour in the order up, left, down, right whose BFS value is strictly lower."""
        u = self.env
        start = u.xy_to_ij(xy)
        dist = self.bfs(u.xy_to_ij(goal_xy))
        best = start
        for di, dj in ((-1, 0), (0, -1), (1, 0), (0, 1)):
            ni, nj = start[0] + di, start[1] + dj
            # The package compares raw BFS values, where an unreachable cell is −1.
            if self._open(ni, nj) and dist[ni, nj] < dist[best]:
                best = (ni, nj)
        return np.array(u.ij_to_xy(best))

    def direction(self, xy: np.ndarray, goal_xy: np.ndarray) -> np.ndarray:
        """The oracle's action before noise: the unit vector toward the subgoal."""
        d = self.subgoal(xy, goal_xy) - xy
        return d / (np.linalg.norm(d) + 1e-6)


#: The point's radius (``pointbody``'s geom): how close its centre comes to a wall.
POINT_RADIUS = 0.7


class Geodesic:
    """The exact shortest-path distance through a maze's free space, in units: Dijkstra
    over a fine grid (``spacing`` units; 0.2 is one full-speed step of the point) of the
    positions whose distance to every wall block is at least the point's radius, joined
    to their 8 neighbours when the midpoint is free too. A position off the grid takes its
    nearest free grid point plus the straight line to it. The exact-distance probe plans
    with this in place of φ, which separates the planner from φ completely."""

    def __init__(self, maze: "Maze", spacing: float = 0.2, radius: float = POINT_RADIUS):
        u = maze.env
        unit = float(u._maze_unit)
        h, w = maze.map.shape
        self.spacing = spacing
        # The grid's origin: the maze's lower-left corner (cell (0, 0)'s outer corner).
        self.x0, self.y0 = -u._offset_x - unit / 2, -u._offset_y - unit / 2
        self.nx, self.ny = int(round(w * unit / spacing)) + 1, int(round(h * unit / spacing)) + 1
        xs = self.x0 + spacing * np.arange(self.nx)
        ys = self.y0 + spacing * np.arange(self.ny)
        walls = np.array([u.ij_to_xy((i, j)) for i in range(h) for j in range(w) if maze.map[i, j] != 0])
        self._walls, self._half, self._radius = walls, unit / 2, radius
        gx, gy = np.meshgrid(xs, ys, indexing="xy")  # [ny, nx]
        self.free = self._clear(gx.ravel(), gy.ravel()).reshape(self.ny, self.nx)
        self._cache: dict[tuple[int, int], np.ndarray] = {}

    def _clear(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        ok = np.ones(len(x), bool)
        for cx, cy in self._walls:
            dx = np.maximum(np.abs(x - cx) - self._half, 0.0)
            dy = np.maximum(np.abs(y - cy) - self._half, 0.0)
            ok &= dx * dx + dy * dy >= self._radius ** 2
        return ok

    def _node(self, xy) -> tuple[int, int]:
        """The free grid point nearest ``xy`` (row, column)."""
        c = int(round((xy[0] - self.x0) / self.spacing))
        r = int(round((xy[1] - self.y0) / self.spacing))
        best, best_d = None, np.inf
        for k in range(0, 8):
            for dr in range(-k, k + 1):
                for dc in range(-k, k + 1):
                    rr, cc = r + dr, c + dc
                    if 0 <= rr < self.ny and 0 <= cc < self.nx and self.free[rr, cc]:
                        d = np.hypot(self.x0 + cc * self.spacing - xy[0], self.y0 + rr * self.spacing - xy[1])
                        if d < best_d:
                            best, best_d = (rr, cc), d
            if best is not None:
                return best
        raise ValueError(f"no free position within {8 * self.spacing:.1f} units of {tuple(xy)}")

    def from_goal(self, goal_xy) -> np.ndarray:
        """Distances [ny, nx] from every free grid point to ``goal_xy`` (inf: unreachable)."""
        source = self._node(goal_xy)
        cached = self._cache.get(source)
        if cached is not None:
            return cached
        dist = np.full((self.ny, self.nx), np.inf)
        dist[source] = 0.0
        heap = [(0.0, source)]
        steps = [(dr, dc, self.spacing * np.hypot(dr, dc)) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc]
        while heap:
            d, (r, c) = heapq.heappop(heap)
            if d > dist[r, c]:
                continue
            for dr, dc, cost in steps:
                rr, cc = r + dr, c + dc
                if not (0 <= rr < self.ny and 0 <= cc < self.nx) or not self.free[rr, cc]:
                    continue
                # A diagonal move needs both sides free (no corner cutting).
                if dr and dc and not (self.free[r + dr, c] and self.free[r, c + dc]):
                    continue
                nd = d + cost
                if nd < dist[rr, cc]:
                    dist[rr, cc] = nd
                    heapq.heappush(heap, (nd, (rr, cc)))
        self._cache[source] = dist
        return dist

    def __call__(self, xy: np.ndarray, goal_xy) -> np.ndarray:
        """The distance from each position of ``xy`` [n, 2] to ``goal_xy``."""
        field = self.from_goal(goal_xy)
        out = np.empty(len(xy))
        for k, p in enumerate(np.asarray(xy, float)):
            r, c = self._node(p)
            out[k] = field[r, c] + np.hypot(self.x0 + c * self.spacing - p[0], self.y0 + r * self.spacing - p[1])
        return out
