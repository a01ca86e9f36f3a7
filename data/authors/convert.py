"""Convert the paper authors' committed datasets into mad's dataset format.

Steccanella & Jonsson published the data behind Table 1 and Figs. 3/4 in their repository
``lorenzosteccanella/SRL`` as ``Data/trajectory_<Env>.npy``: pickled numpy object arrays in
which trajectory k is a sequence of ``(state, action)`` pairs, one per state, the last pair
holding the final state and a padding action. This script turns the seven of them into
``data/authors/<Env>.npz``, mad's format (``crates/mad/src/data/npz.rs``), which numpy and
``mad data info`` open without unpickling anything.

Run it from anywhere, with Python 3.11+ and numpy::

    python data/authors/convert.py [SRC_DIR]

``SRC_DIR`` holds the ``trajectory_<Env>.npy`` files; it defaults to ``../shared/authors-data``
relative to the repository root. The outputs are written atomically next to this script
and are byte-reproducible: the same sources and the same mad version (read from the
workspace ``Cargo.toml``, it is part of each file's metadata) give the same sha256.

This is the only place in mad that unpickles these files. A pickle can run code, so each
source is checked against the sha256 and git blob id pinned below *before* it is loaded.

What the conversion does, and checks (any failed check stops it with a message naming
the file, trajectory and row):

* actions: one-hot rows become int64 indices (exactly one 1 on every non-final row);
  Pendulum's torques are kept as stored, unclipped (the env clipped them to [-2, 2]);
  Reach's four numbers are kept as stored (the fourth, Fetch's gripper command, is 0);
* rewards are not in the files: they are computed per transition as each env defines
  them (see ``REWARDS`` below); for Reach and KeyDoorPos, whose files hold no goal and
  whose envs are not mad's, they are 0;
* terminated / truncated are derived from the final states and the lengths, and every
  rule used is checked on every trajectory;
* observations are stored as float32 (the sources hold float64, Pendulum's after the
  first state float32): mad's format keeps float32 observations.

``data/authors/README.md`` describes the results, with the tables this script's checks
and ``mad data info`` reproduce.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import sys
import tomllib
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

HERE = Path(__file__).resolve().parent
REPO_ROOT = HERE.parent.parent
DEFAULT_SRC = REPO_ROOT.parent / "shared" / "authors-data"

REPOSITORY = "lorenzosteccanella/SRL"
ECML = ("ecml_paper", "dd2009fdc87c6a5c7715a584d49b853ab078f791")
MAIN = ("main", "0acc94fa9ac3a1c19b5a4f0f4f7dd5d8adbe022a")

# The zip timestamp of every member (the earliest a zip can hold), so reruns are identical.
ZIP_DATE = (1980, 1, 1, 0, 0, 0)


class ConversionError(Exception):
    """A source file is not what this script knows how to convert."""


def fail(name: str, reason: str) -> None:
    raise ConversionError(f"{name}: {reason}")


# --- Spaces, written as mad serializes them (crates/envs/src/space.rs) -------------------
#
# The registered envs' spaces are copied from the metadata `mad collect` writes; the
# integration test crates/mad/tests/authors_data.rs checks them against the envs' specs.


def box(low: list, high: list) -> dict:
    return {"kind": "box", "low": low, "high": high, "shape": [len(low)]}


def discrete(n: int) -> dict:
    return {"kind": "discrete", "n": n}


INF = "inf"

# --- Each env's rules ------------------------------------------------------------------


@dataclass
class Trajectory:
    """One source trajectory: n states (float64 rows) and n - 1 actions."""

    states: np.ndarray  # [n, state_dim] float64
    actions: np.ndarray  # [n - 1, action_width] as stored (float64 or float32)
    padding: np.ndarray  # the action stored with the final state


@dataclass
class Converted:
    actions: np.ndarray  # [n - 1] int64, or [n - 1, dim] float32
    rewards: np.ndarray  # [n - 1] float64
    terminated: bool
    truncated: bool


def one_hot_indices(name: str, k: int, t: Trajectory, n: int) -> np.ndarray:
    a = t.actions
    if a.ndim != 2 or a.shape[1] != n:
        fail(name, f"trajectory {k}: actions have shape {a.shape}, expected one-hot rows of {n}")
    ones = a == 1.0
    zeros = a == 0.0
    for row in range(len(a)):
        if not (ones[row].sum() == 1 and (ones[row] | zeros[row]).all()):
            fail(name, f"trajectory {k}, row {row}: action {a[row].tolist()} is not one-hot of {n}")
    if np.any(t.padding != 0):
        fail(name, f"trajectory {k}: the final state's padding action is {t.padding.tolist()}, expected zeros")
    return np.argmax(a, axis=1).astype(np.int64)


def cartpole(name: str, k: int, t: Trajectory) -> Converted:
    # gym's CartPole-v0 (classic_control/cartpole.py): x_threshold 2.4, theta 12 degrees.
    theta_threshold = 12 * 2 * math.pi / 360
    out = lambda s: abs(s[0]) > 2.4 or abs(s[2]) > theta_threshold  # noqa: E731
    for row, s in enumerate(t.states[:-1]):
        if out(s):
            fail(name, f"trajectory {k}, state {row}: out of bounds before the trajectory's end")
    if not out(t.states[-1]):
        fail(name, f"trajectory {k}: ends inside the bounds (|x| <= 2.4, |theta| <= 12 deg); not a termination")
    n = len(t.actions)
    if n >= 200:
        fail(name, f"trajectory {k}: {n} steps reaches CartPole-v0's 200-step limit")
    # +1 for every step, the terminating one included.
    return Converted(one_hot_indices(name, k, t, 2), np.ones(n), True, False)


def mountain_car(name: str, k: int, t: Trajectory) -> Converted:
    # gym's MountainCar-v0: done when position >= 0.5 and velocity >= 0; 200-step limit.
    goal = lambda s: s[0] >= 0.5 and s[1] >= 0.0  # noqa: E731
    for row, s in enumerate(t.states[:-1]):
        if goal(s):
            fail(name, f"trajectory {k}, state {row}: reaches the flag before the trajectory's end")
    n = len(t.actions)
    terminated = bool(goal(t.states[-1]))
    if not terminated and n != 200:
        fail(name, f"trajectory {k}: ends short of the flag after {n} steps, not at the 200-step limit")
    return Converted(one_hot_indices(name, k, t, 3), -np.ones(n), terminated, not terminated)


def acrobot_goal(s: np.ndarray) -> bool:
    # Gymnasium's Acrobot-v1: -cos(t1) - cos(t2 + t1) > 1, from the observation
    # [cos t1, sin t1, cos t2, sin t2, dt1, dt2] (cos(t1 + t2) = c1 c2 - s1 s2).
    c1, s1, c2, s2 = s[0], s[1], s[2], s[3]
    return bool(-c1 - (c1 * c2 - s1 * s2) > 1.0)


def acrobot(name: str, k: int, t: Trajectory) -> Converted:
    for row, s in enumerate(t.states[:-1]):
        if acrobot_goal(s):
            fail(name, f"trajectory {k}, state {row}: reaches the goal height before the trajectory's end")
    n = len(t.actions)
    terminated = acrobot_goal(t.states[-1])
    # The collector cut episodes after 201 steps (Acrobot-v1's own limit is 500).
    if not terminated and n != 201:
        fail(name, f"trajectory {k}: ends below the goal height after {n} steps, not at the collector's 201-step cut")
    rewards = -np.ones(n)
    if terminated:
        rewards[-1] = 0.0  # Gymnasium: 0 on the step that reaches the goal, else -1.
    return Converted(one_hot_indices(name, k, t, 3), rewards, terminated, not terminated)


def angle_normalize(x: np.ndarray) -> np.ndarray:
    return ((x + np.pi) % (2 * np.pi)) - np.pi


def pendulum(name: str, k: int, t: Trajectory) -> Converted:
    a = t.actions
    if a.ndim != 2 or a.shape[1] != 1 or not np.all(np.isfinite(a)):
        fail(name, f"trajectory {k}: torques have shape {a.shape} or are not finite")
    n = len(a)
    if n != 200:
        fail(name, f"trajectory {k}: {n} steps, expected Pendulum-v0's 200")
    # gym 0.20 Pendulum-v0: cost from the state before the step, with the clipped torque.
    s = t.states[:-1]
    theta = np.arctan2(s[:, 1], s[:, 0])
    u = np.clip(a[:, 0].astype(np.float64), -2.0, 2.0)
    cost = angle_normalize(theta) ** 2 + 0.1 * s[:, 2] ** 2 + 0.001 * u**2
    return Converted(a.astype(np.float32), -cost, False, True)


# GridWorld-v1 (crates/envs/src/grid_v1.rs): 0 up, 1 right, 2 down, 3 left, 4 stay, 0.5 a move.
GRID_V1_MOVES = np.array([[0, 1], [1, 0], [0, -1], [-1, 0], [0, 0]], dtype=np.float64) * 0.5


def point_mass(name: str, k: int, t: Trajectory) -> Converted:
    idx = one_hot_indices(name, k, t, 5)
    if not np.array_equal(t.states[0], [0.0, 0.0]):
        fail(name, f"trajectory {k}: starts at {t.states[0].tolist()}, not the origin")
    # The action mapping, checked by replaying the authors' PointmassEnv rule.
    predicted = np.clip(t.states[:-1] + GRID_V1_MOVES[idx], -10.0, 10.0)
    bad = np.flatnonzero(np.any(predicted != t.states[1:], axis=1))
    if bad.size:
        r = bad[0]
        fail(name, f"trajectory {k}, row {r}: action {idx[r]} from {t.states[r].tolist()} led to "
                   f"{t.states[r + 1].tolist()}, not GridWorld-v1's {predicted[r].tolist()}")
    n = len(idx)
    if n != 50:
        fail(name, f"trajectory {k}: {n} steps, expected the 50-step episodes")
    return Converted(idx, -np.ones(n), False, True)


def reach(name: str, k: int, t: Trajectory) -> Converted:
    a = t.actions
    if a.ndim != 2 or a.shape[1] != 4:
        fail(name, f"trajectory {k}: actions have shape {a.shape}, expected 4 numbers")
    if not (np.all(a[:, :3] >= -1.0) and np.all(a[:, :3] <= 1.0)):
        fail(name, f"trajectory {k}: an action lies outside [-1, 1]")
    if np.any(a[:, 3] != 0.0):
        fail(name, f"trajectory {k}: the fourth action number (the gripper command) is not 0 everywhere")
    if np.any(t.padding != 0):
        fail(name, f"trajectory {k}: the final padding action is {t.padding.tolist()}, not zeros")
    n = len(a)
    if n != 100:
        fail(name, f"trajectory {k}: {n} steps, expected the collector's 100 (max_episode_steps=100)")
    return Converted(a.astype(np.float32), np.zeros(n), False, True)


def reach_actions_are_seed_0(name: str, trajectories: list[Trajectory]) -> None:
    """Their collector (main: Utils/Utils.py) draws `np.random.uniform(-0.5, 1, 4)` and
    zeroes the fourth; the committed actions are, to the bit, the draws of
    `np.random.uniform(-1, 1, 4)` after `np.random.seed(0)` (Reach.py's seed 0), fourth
    zeroed, one draw per step in file order. So the file came from another version of
    the collector than the one committed beside it."""
    rng = np.random.RandomState(0)
    for k, t in enumerate(trajectories):
        for row, a in enumerate(t.actions):
            want = rng.uniform(-1, 1, 4)
            want[3] = 0.0
            if not np.array_equal(a, want):
                fail(name, f"trajectory {k}, row {row}: action {a.tolist()} is not the seed-0 draw "
                           f"{want.tolist()} of np.random.uniform(-1, 1, 4)")


# The authors' MiniGrid-Onlykey-5x5-v0 through their NESWActionsImage wrapper, as the data
# shows it: state (x, y, key, door), x and y in the 3 x 3 interior {1, 2, 3} of a walled
# 5 x 5 grid (y grows downwards, MiniGrid's convention); actions 0 north (y - 1), 1 east
# (x + 1), 2 south (y + 1), 3 west (x - 1), 4 stay; a move into the wall leaves the agent
# where it is; the key lies at (3, 3) and entering that cell picks it up (key = 1); the
# door flag is never set.
KEY_DOOR_MOVES = np.array([[0, -1], [1, 0], [0, 1], [-1, 0], [0, 0]])
KEY_CELL = (3, 3)


def key_door_pos(name: str, k: int, t: Trajectory) -> Converted:
    idx = one_hot_indices(name, k, t, 5)
    s = t.states
    if not np.array_equal(s[0], [1, 1, 0, 0]):
        fail(name, f"trajectory {k}: starts at {s[0].tolist()}, not (1, 1, 0, 0)")
    for row, a in enumerate(idx):
        x, y, key, door = s[row]
        nx, ny = x + KEY_DOOR_MOVES[a][0], y + KEY_DOOR_MOVES[a][1]
        if not (1 <= nx <= 3 and 1 <= ny <= 3):
            nx, ny = x, y
        nkey = 1 if (nx, ny) == KEY_CELL else key
        want = [int(nx), int(ny), int(nkey), 0]
        if not np.array_equal(s[row + 1], want):
            fail(name, f"trajectory {k}, row {row}: action {a} from {s[row].tolist()} led to "
                       f"{s[row + 1].tolist()}, not {want} (the rules read from the data)")
    n = len(idx)
    # The wrapper ends an episode once its step counter exceeds max_num_actions = 40.
    if n != 41:
        fail(name, f"trajectory {k}: {n} steps, expected 41")
    return Converted(idx, np.zeros(n), False, True)


@dataclass
class Source:
    """One source file and what it becomes."""

    name: str
    branch: tuple[str, str]
    blob: str
    sha256: str
    env_id: str
    observation_space: dict
    action_space: dict
    convert: Callable[[str, int, Trajectory], Converted]
    what: str  # the conversion's own notes
    check_file: Callable[[str, list[Trajectory]], None] | None = None


SOURCES = [
    Source(
        "MountainCar", ECML, "c612082ff355180263681f0f0b046b9025cb7ba4",
        "7598dc5c98b6c73f16ab1e4aedaad5d4fb815e66aa4c240d5e5db3fa419f9b03",
        "MountainCar-v0", box([-1.2, -0.07], [0.6, 0.07]), discrete(3), mountain_car,
        "one-hot actions -> indices; reward -1 per step; terminated iff the final state "
        "reached the flag (position >= 0.5, velocity >= 0), else truncated at 200 steps",
    ),
    Source(
        "CartPole", ECML, "03b3fc5657ab675e5a5d70fe781ebbc7c6626817",
        "f66a9ad09d8ba185fa462225ce91d32243eabf90427d8cbbb0f337a11a7b7ed1",
        "CartPole-v0", box([-4.8, "-inf", -0.41887903, "-inf"], [4.8, INF, 0.41887903, INF]),
        discrete(2), cartpole,
        "one-hot actions -> indices; reward +1 per step; every trajectory terminated "
        "(its final state is out of bounds: |x| > 2.4 or |theta| > 12 deg; no earlier one is)",
    ),
    Source(
        "Acrobot", ECML, "411b1df835ff14030238f451bb5e50d457209fe2",
        "9190635bed27077162b7af25d97c3cd906e154f9bc337a41d6b75949412607b1",
        "Acrobot-v1",
        box([-1.0, -1.0, -1.0, -1.0, -12.566371, -28.274334], [1.0, 1.0, 1.0, 1.0, 12.566371, 28.274334]),
        discrete(3), acrobot,
        "one-hot actions -> indices; reward -1 per step and 0 on the step that reaches the "
        "goal height; terminated iff the final state is above it, else truncated (the "
        "collector's cut after 201 steps, not Acrobot-v1's 500)",
    ),
    Source(
        "Pendulum", ECML, "4c4508e51200032936be996c0e774e2628980840",
        "28866f4478e98dc340c3fcc876e6de1411c37b97e91afed3cfdaa61dd9960c27",
        "Pendulum-v0", box([-1.0, -1.0, -8.0], [1.0, 1.0, 8.0]), box([-2.0], [2.0]), pendulum,
        "torques kept as stored, unclipped (the env applied clip(u, -2, 2)); reward "
        "-(angle_normalize(theta)^2 + 0.1 thetadot^2 + 0.001 clip(u)^2) from the state before "
        "each step, theta = atan2(sin, cos); every trajectory truncated at 200 steps",
    ),
    Source(
        "PointMass", ECML, "880a437100ec738f83a29c48336ad1d981c6acca",
        "03e0c8fa951acfd465bb03e09ee4af86538222245c4139e1059a917079032575",
        "GridWorld-v1", box([-10.0, -10.0], [10.0, 10.0]), discrete(5), point_mass,
        "the authors' PointmassEnv is GridWorld-v1; one-hot actions -> indices, the same "
        "order (0 up, 1 right, 2 down, 3 left, 4 stay; every step checked by replay); "
        "reward -1 per step as GridWorld-v1 (the authors' env returns 0); truncated at 50 steps",
    ),
    Source(
        "Reach", MAIN, "36fb3bd994df4504134a2514d2ce001c1d756224",
        "6f5d23741b4e62b70259d9e2d047545e90b3be2e1fb36f6ff4bdbc5566a727df",
        "FetchReach-v2", box(["-inf", "-inf", "-inf"], [INF, INF, INF]),
        box([-1.0, -1.0, -1.0, -1.0], [1.0, 1.0, 1.0, 1.0]), reach,
        "recorded in gymnasium-robotics FetchReach-v2 (not an env of mad's): observations "
        "are the gripper position (the first 3 numbers of observation['observation'], "
        "metres, the robot's world frame); actions kept as stored: dx, dy, dz in [-1, 1] "
        "(the env moves its mocap target 0.05 m per unit) and the gripper command, 0 on "
        "every row (FetchReach blocks the gripper anyway); the actions are exactly the "
        "draws of np.random.uniform(-1, 1, 4) after np.random.seed(0), fourth zeroed, "
        "although the collector committed beside them draws uniform(-0.5, 1); first "
        "committed in ece736e (2023-10-09, the GCRL-workshop version), after the paper; "
        "rewards 0: the file holds no goals; truncated at 100 steps",
        reach_actions_are_seed_0,
    ),
    Source(
        "KeyDoorPos", ECML, "6d1a5000311c3d06405a3c250f39199d5f4e4fc6",
        "684fd03c19a33b0df82f0c280df7a6b7b32e7d60dc9c4d0d8d3ce701ae6fccd2",
        "MiniGrid-Onlykey-5x5-v0", box([0.0, 0.0, 0.0, 0.0], [4.0, 4.0, 1.0, 1.0]), discrete(5),
        key_door_pos,
        "recorded in the authors' MiniGrid-Onlykey-5x5-v0 through their NESWActionsImage "
        "wrapper (neither is in their repository, nor in mad): observation (x, y, key, door), "
        "x, y in the grid's 3 x 3 interior {1, 2, 3}, key 1 once the key at (3, 3) is "
        "picked up by entering its cell, door always 0; actions 0 north (y - 1), 1 east, "
        "2 south (y + 1), 3 west, 4 stay (every step checked against these rules); "
        "rewards 0: the file holds none; truncated after 41 steps",
    ),
]


# --- Reading the sources ---------------------------------------------------------------


def git_blob_id(data: bytes) -> str:
    return hashlib.sha1(b"blob %d\0" % len(data) + data).hexdigest()


def load_source(src_dir: Path, s: Source) -> list[Trajectory]:
    path = src_dir / f"trajectory_{s.name}.npy"
    try:
        data = path.read_bytes()
    except OSError as e:
        fail(s.name, f"cannot read {path}: {e}")
    sha = hashlib.sha256(data).hexdigest()
    if sha != s.sha256 or git_blob_id(data) != s.blob:
        fail(s.name, f"{path} has sha256 {sha} (git blob {git_blob_id(data)}), not the pinned "
                     f"{s.sha256} (blob {s.blob}); refusing to unpickle it")
    # The pinned public file: unpickling it is what its authors' own loader does.
    raw = np.load(io.BytesIO(data), allow_pickle=True)
    trajectories = []
    for k in range(len(raw)):
        pairs = raw[k]
        if len(pairs) < 2:
            fail(s.name, f"trajectory {k} has {len(pairs)} states; a transition needs 2")
        try:
            states = np.array([np.asarray(p[0], dtype=np.float64) for p in pairs])
            actions = [np.asarray(p[1]) for p in pairs]
        except (TypeError, ValueError, IndexError) as e:
            fail(s.name, f"trajectory {k} is not a sequence of (state, action) pairs: {e}")
        if states.ndim != 2 or not np.all(np.isfinite(states)):
            fail(s.name, f"trajectory {k}: states are ragged or not finite")
        widths = {a.shape for a in actions}
        if len(widths) != 1:
            fail(s.name, f"trajectory {k}: actions of different shapes {sorted(widths)}")
        trajectories.append(Trajectory(states, np.array(actions[:-1]), actions[-1]))
    dims = {t.states.shape[1] for t in trajectories}
    want = s.observation_space["shape"][0]
    if dims != {want}:
        fail(s.name, f"states have widths {sorted(dims)}, expected {want}")
    return trajectories


# --- Writing mad's format --------------------------------------------------------------


def mad_version() -> str:
    """The workspace version, which mad's own writers record as `mad_version`."""
    with open(REPO_ROOT / "Cargo.toml", "rb") as f:
        cargo = tomllib.load(f)
    try:
        return cargo["workspace"]["package"]["version"]
    except KeyError:
        fail("Cargo.toml", "has no [workspace.package] version")


def notes(s: Source) -> str:
    branch, commit = s.branch
    return (
        f"repository {REPOSITORY}, branch {branch}, commit {commit}, "
        f"Data/trajectory_{s.name}.npy (git blob {s.blob}, sha256 {s.sha256}); "
        f"converted by data/authors/convert.py: {s.what}; observations stored as float32"
    )


def metadata(s: Source) -> str:
    meta = {
        "format": "mad-dataset",
        "version": 1,
        "env_id": s.env_id,
        "observation_space": s.observation_space,
        "action_space": s.action_space,
        "provenance": {
            "collector": "authors-import",
            "seed": None,
            "mad_version": mad_version(),
            "notes": notes(s),
        },
        "action_bins": None,
    }
    # serde_json's compact form, UTF-8 kept as is.
    return json.dumps(meta, separators=(",", ":"), ensure_ascii=False)


def npy_bytes(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    # (np.ascontiguousarray would turn the 0-d metadata string into a 1-d array.)
    np.lib.format.write_array(buf, np.require(a, requirements="C"), allow_pickle=False)
    return buf.getvalue()


def write_npz(path: Path, members: list[tuple[str, np.ndarray]]) -> None:
    """An uncompressed zip of .npy members, as numpy.savez writes, with fixed timestamps;
    written to a temporary file beside `path`, then renamed over it."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_STORED) as z:
            for name, array in members:
                info = zipfile.ZipInfo(f"{name}.npy", date_time=ZIP_DATE)
                info.compress_type = zipfile.ZIP_STORED
                info.external_attr = 0o644 << 16
                z.writestr(info, npy_bytes(array))
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def convert(src_dir: Path, s: Source) -> Path:
    trajectories = load_source(src_dir, s)
    if s.check_file is not None:
        s.check_file(s.name, trajectories)
    obs, actions, rewards, terminals, timeouts, terminations = [], [], [], [], [], []
    for k, t in enumerate(trajectories):
        c = s.convert(s.name, k, t)
        if c.terminated == c.truncated:
            fail(s.name, f"trajectory {k}: terminated and truncated both {c.terminated}")
        n = len(t.states)
        obs.append(t.states.astype(np.float32))
        pad = np.zeros((1,) + c.actions.shape[1:], dtype=c.actions.dtype)
        actions.append(np.concatenate([c.actions, pad]))
        rewards.append(np.concatenate([c.rewards, [0.0]]).astype(np.float32))
        end = np.zeros(n, dtype=np.float32)
        end[-1] = 1.0
        terminals.append(end)
        timeouts.append(end * c.truncated)
        terminations.append(end * c.terminated)
    out = HERE / f"{s.name}.npz"
    write_npz(out, [
        ("observations", np.concatenate(obs)),
        ("actions", np.concatenate(actions)),
        ("rewards", np.concatenate(rewards)),
        ("terminals", np.concatenate(terminals)),
        ("timeouts", np.concatenate(timeouts).astype(np.float32)),
        ("terminations", np.concatenate(terminations).astype(np.float32)),
        ("metadata", np.array(metadata(s))),
    ])
    return out


def main(argv: list[str]) -> int:
    if len(argv) > 2 or (len(argv) == 2 and argv[1] in ("-h", "--help")):
        print(__doc__)
        return 0 if len(argv) == 2 else 2
    src_dir = Path(argv[1]) if len(argv) == 2 else DEFAULT_SRC
    try:
        for s in SOURCES:
            out = convert(src_dir, s)
            digest = hashlib.sha256(out.read_bytes()).hexdigest()
            print(f"{s.name:12} -> {out.relative_to(REPO_ROOT)}  sha256 {digest}")
    except ConversionError as e:
        print(f"convert.py: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
