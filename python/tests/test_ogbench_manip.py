"""mad.ogbench's manipulation family: cube, scene and puzzle regenerated with OGBench's plan
oracles, trained and evaluated through the same harness as PointMaze.

Needs OGBench's envs with dm_control (python/test.sh installs them); outside CI the module
is skipped when they are missing.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

try:
    import dm_control  # noqa: F401
    import ogbench  # noqa: F401
except ImportError:
    if os.environ.get("CI"):
        raise
    pytest.skip("OGBench's manipulation envs are not installed (pip install --no-deps ogbench "
                "mujoco dm_control ...)", allow_module_level=True)

import mad
from mad.ogbench import datasets
from mad.ogbench.families import family_of
from mad.ogbench.table import render

CUBE = "cube-single-play-v0"


def cli(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mad.ogbench", *map(str, args)],
                          capture_output=True, text=True)


@pytest.fixture(scope="module")
def cube(tmp_path_factory):
    """Ten cube-single episodes of 60 rows, in mad's format, with the validation file."""
    out = tmp_path_factory.mktemp("manip") / "cube.npz"
    r = cli("generate", "--dataset", CUBE, "--seed", 0, "--out", out, "--episodes", 10, "--episode-rows", 60)
    assert r.returncode == 0, r.stderr
    return out


def test_cube_generation_has_ogbench_shapes_and_is_seeded(cube):
    ds = mad.Dataset.load(cube)
    assert ds.env_id == "cube-single-v0"
    assert ds.observations.shape == (600, 28) and ds.actions.shape == (600, 5)
    assert list(ds.ends) == list(range(60, 601, 60))
    assert datasets.dataset_name(ds) == CUBE
    assert "plan oracles" in ds.meta["provenance"]["notes"]
    assert np.abs(ds.actions).max() <= 1.0
    val = mad.Dataset.load(datasets.val_path(cube))
    assert len(val) == 1 and val.observations.shape == (60, 28)
    # The oracle moves the arm: the effector position (obs 12:15, metres × 10) changes.
    assert np.ptp(ds.observations[:60, 12:15], axis=0).max() > 0.1
    a = datasets.collect(CUBE, 5, episodes=1, episode_rows=20, validation=False, progress=False)
    b = datasets.collect(CUBE, 5, episodes=1, episode_rows=20, validation=False, progress=False)
    c = datasets.collect(CUBE, 6, episodes=1, episode_rows=20, validation=False, progress=False)
    np.testing.assert_array_equal(a["train"]["observations"], b["train"]["observations"])
    assert not np.array_equal(a["train"]["observations"], c["train"]["observations"])
    # OGBench's own layout keeps the simulator state: 21 qpos (arm, gripper, one free cube).
    assert a["train"]["qpos"].shape == (20, 21) and a["train"]["terminals"][-1]


def test_chunked_generation_is_the_same_on_any_number_of_processes(tmp_path):
    one = datasets.collect(CUBE, 5, episodes=3, episode_rows=20, validation=False, progress=False,
                           workers=1, chunk=1)
    two = datasets.collect(CUBE, 5, episodes=3, episode_rows=20, validation=False, progress=False,
                           workers=2, chunk=1)
    for k in ("observations", "actions", "terminals", "qpos"):
        np.testing.assert_array_equal(one["train"][k], two["train"][k])
    assert one["train"]["observations"].shape == (60, 28) and one["train"]["terminals"].sum() == 3
    # Each chunk has its own seed: no two episodes repeat, and the chunked recording is
    # not the one stream's.
    starts = one["train"]["observations"][::20]
    assert len({tuple(r) for r in starts.round(6)}) == 3
    stream = datasets.collect(CUBE, 5, episodes=3, episode_rows=20, validation=False, progress=False)
    assert not np.array_equal(stream["train"]["observations"], one["train"]["observations"])
    for bad in (0, datasets.MAX_WORKERS + 1, True, 2.0):
        with pytest.raises(ValueError, match="--workers must be"):
            datasets.collect(CUBE, 5, episodes=1, episode_rows=20, progress=False, workers=bad)
    r = cli("generate", "--dataset", CUBE, "--out", tmp_path / "w.npz", "--episodes", 2, "--episode-rows", 20,
            "--workers", 0)
    assert r.returncode == 2 and "--workers must be 1..256" in r.stderr and not (tmp_path / "w.npz").exists()
    r = cli("generate", "--dataset", CUBE, "--out", tmp_path / "w.npz", "--episodes", 2, "--episode-rows", 20,
            "--workers", 2)
    assert r.returncode == 0, r.stderr
    notes = mad.Dataset.load(tmp_path / "w.npz").meta["provenance"]["notes"]
    assert f"chunks of {datasets.CHUNK} episodes" in notes
    # The help says what the code does.
    assert f"chunks of {datasets.CHUNK} episodes" in " ".join(cli("generate", "--help").stdout.split())


@pytest.mark.parametrize("name", ["cube-single-v0", "scene-v0"])
def test_an_episodes_start_and_goal_come_from_its_seed_alone(name):
    # The goal scene settles under two steps of action_space.sample(), a generator
    # reset(seed=) leaves alone: the evaluation seeds it, so whatever drew from it before
    # (another episode, another process) changes no goal.
    from mad.ogbench.evaluation import reset_episode

    env = family_of("cube-single-play-v0").make_env(name)
    firsts = reset_episode(env, 1234, dict(task_id=2))
    for _ in range(7):
        env.action_space.sample()
    again = reset_episode(env, 1234, dict(task_id=2))
    np.testing.assert_array_equal(firsts[0], again[0])
    np.testing.assert_array_equal(firsts[1]["goal"], again[1]["goal"])
    # The draws are what moved it: unseeded, the same reset settles another goal.
    env.action_space.seed(1)
    a = env.reset(seed=1234, options=dict(task_id=2))[1]["goal"]
    env.action_space.seed(2)
    b = env.reset(seed=1234, options=dict(task_id=2))[1]["goal"]
    assert not np.array_equal(a, b)


@pytest.mark.parametrize("name, width, buttons", [("scene-play-v0", 40, 2), ("puzzle-3x3-play-v0", 55, 9)])
def test_scene_and_puzzle_record_their_button_states(name, width, buttons):
    arrays = datasets.collect(name, 0, episodes=1, episode_rows=15, validation=False, progress=False)["train"]
    assert arrays["observations"].shape == (15, width)
    assert arrays["actions"].shape == (15, 5)
    assert arrays["button_states"].shape == (15, buttons)
    assert family_of(name).name == "manipspace"


def test_train_eval_and_table_through_the_shared_harness(cube, tmp_path):
    run = tmp_path / "run"
    r = cli("train", "--data", cube, "--out", run, "--seed", 0, "--steps", 200, "--dynamics-steps", 50)
    assert r.returncode == 0, r.stderr
    record = json.loads((run / "train.json").read_text())
    # The family's recipe, read from the one recipe table.
    assert record["phi"]["preset"] == "manipspace" and record["env_id"] == "cube-single-v0"
    config = json.loads((run / "phi" / "config.json").read_text())["config"]
    assert config["input_normalization"] == "standardize" and config["objective"]["kind"] == "qrl"
    # φ's quality on the held-out trajectories (no maze to search here).
    q = cli("quality", "--model", run, "--json")
    assert q.returncode == 0, q.stderr
    quality = json.loads(q.stdout)
    assert -1.0 <= quality["temporal_spearman"] <= 1.0 and quality["pairs"] > 0
    assert set(quality["ratio"]) == {"1-9", "10-49", "50-199"}
    # Within each range of offsets too (60-row episodes hold no pair 100 apart to count).
    assert set(quality["spearman_by_offset"]) == {"1-9", "10-49", "50-199"}
    assert all(-1.0 <= v <= 1.0 for v in quality["spearman_by_offset"].values())
    assert quality["far_put_near"] is None
    ev = tmp_path / "eval"
    r = cli("eval", "--model", run, "--dataset", CUBE, "--tasks", 2, "--episodes-per-task", 2,
            "--max-steps", 8, "--out", ev, "--json")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    # The family's planner: CEM on raw actions; two episodes of task 2, each cut at 8 steps.
    assert summary["planner"] == "cem" and summary["tasks"]["2"]["episodes"] == 2
    assert summary["mean_length"] <= 8
    table = render([json.loads((ev / "eval.json").read_text())])
    # Manipulation's own published block, with GCIQL as the reference column; no PointMaze rows.
    assert "| cube-single-play | 6 ± 2 | 53 ± 4 | 68 ± 6 |" in table
    assert "GCIQL (published)" in table and "pointmaze" not in table
    assert "manipulation recipe" in table and "planner cem" in table
    # The graph planners read the training file; graph-cem combines them.
    g = cli("eval", "--model", run, "--dataset", CUBE, "--tasks", 1, "--episodes-per-task", 1,
            "--max-steps", 4, "--planner", "graph-cem", "--out", tmp_path / "graph", "--json")
    assert g.returncode == 0, g.stderr
    assert json.loads(g.stdout)["planner"] == "graph-cem"
    # CEM seeded with the training data's action sequences near the current state.
    guided = cli("eval", "--model", run, "--dataset", CUBE, "--tasks", 1, "--episodes-per-task", 1,
                 "--max-steps", 4, "--guide", 4, "--out", tmp_path / "guided", "--json")
    assert guided.returncode == 0, guided.stderr
    assert json.loads(guided.stdout)["guide"] == 4
    assert "CEM guided by 4 data sequences" in render([json.loads((tmp_path / "guided" / "eval.json").read_text())])
    stray = cli("eval", "--model", run, "--dataset", CUBE, "--planner", "paper", "--guide", 4,
                "--out", tmp_path / "stray")
    assert stray.returncode == 2 and "--planner cem" in stray.stderr
    for flag, value in (("--guide", -1), ("--n-sequences", -1), ("--horizon", 0)):
        bad = cli("eval", "--model", run, "--dataset", CUBE, flag, value, "--out", tmp_path / "bad")
        assert bad.returncode == 2 and f"{flag} must be at least" in bad.stderr, bad.stderr
        assert not (tmp_path / "bad").exists()


def test_the_simulator_probe_rolls_out_the_envs_own_step_and_puts_the_state_back(cube, tmp_path):
    from mad.ogbench.manipspace import make_env
    from mad.ogbench.planning import EnvSnapshot

    env = make_env("cube-single-v0")
    ob, _ = env.reset(seed=3, options=dict(task_id=2))
    for _ in range(3):  # some velocity, so the state is more than positions
        ob, *_ = env.step(np.array([0.5, -0.3, -0.4, 0.2, 1.0], np.float32))
    actions = np.random.default_rng(0).uniform(-1, 1, (6, 5)).astype(np.float32)
    snapshot = EnvSnapshot(env)
    rolled = snapshot(actions)
    again = snapshot(actions)
    np.testing.assert_array_equal(rolled, again)  # the first rollout left no trace
    # ... and it is what stepping the env itself gives.
    stepped = np.array([env.step(a)[0] for a in actions])
    np.testing.assert_allclose(rolled, stepped, atol=1e-6)
    # Through eval: the probe runs an episode in the manipulation env.
    run = tmp_path / "run"
    assert cli("train", "--data", cube, "--out", run, "--steps", 20, "--dynamics-steps", 10).returncode == 0
    r = cli("eval", "--model", run, "--dataset", CUBE, "--policy", "simulator", "--tasks", 1,
            "--episodes-per-task", 1, "--max-steps", 3, "--n-sequences", 4, "--horizon", 2,
            "--out", tmp_path / "e", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["policy"] == "simulator"
    # A goal set is scored by its nearest row: the same goal twice acts as that goal, and a
    # set's order does not matter.
    from mad.ogbench.planning import SimulatorPlanDist

    phi = mad.Embedding.load(run / "phi")
    candidates = np.eye(5, dtype=np.float32)
    far = np.asarray(ob, np.float32) + 5.0

    def first_actions(goal):
        sim = SimulatorPlanDist(phi, env, candidates, 4, 2, 7, snapshot)
        return [sim.act(np.asarray(ob, np.float32), goal).tolist() for _ in range(3)]

    goal = np.asarray(ob, np.float32)
    assert first_actions(goal) == first_actions(np.stack([goal, goal]))
    assert first_actions(np.stack([far, goal])) == first_actions(np.stack([goal, far]))

    # The cross-entropy method through the same snapshot: within the Box, its seed alone
    # decides, the env is left as it was, a goal set's order does not matter, and its mean
    # moves on one step each decision.
    from mad.ogbench.planning import SimulatorCEM

    low, high = env.action_space.low, env.action_space.high

    def cem_actions(goal, seed=7):
        cem = SimulatorCEM(phi, low, high, snapshot, horizon=3, seed=seed, population=6, elites=2, iterations=2)
        return [cem.act(np.asarray(ob, np.float32), goal) for _ in range(3)], cem

    before = snapshot(actions[:1])
    acts, cem = cem_actions(np.stack([goal, far]))
    np.testing.assert_array_equal(snapshot(actions[:1]), before)
    assert all(np.all(a >= low) and np.all(a <= high) for a in acts)
    assert cem._mean.shape == (3, 5)
    np.testing.assert_array_equal(acts, cem_actions(np.stack([goal, far]))[0])
    np.testing.assert_array_equal(acts, cem_actions(np.stack([far, goal]))[0])
    assert not np.array_equal(acts, cem_actions(np.stack([goal, far]), seed=8)[0])
    # The search itself: scored by the effector's distance to a point 6 cm along x (the
    # observation's positions are ×10), five decisions carry the effector most of the way.
    here = np.asarray(env.unwrapped.compute_observation(), np.float32)  # where the env is now
    target = here.copy()
    target[12] += 0.6

    def effector_gap(states, goal):
        return np.linalg.norm(np.asarray(states)[:, 12:15] - goal[12:15], axis=1)

    cem = SimulatorCEM(None, low, high, snapshot, horizon=3, seed=1, population=16, elites=4, iterations=3,
                       distance=effector_gap)
    o = here
    for _ in range(5):
        o, *_ = env.step(cem.act(o, target))
    start_gap, end_gap = effector_gap(here[None], target)[0], effector_gap(np.asarray(o)[None], target)[0]
    assert end_gap < 0.5 * start_gap, (start_gap, end_gap)
    with pytest.raises(ValueError, match="low < high"):
        SimulatorCEM(phi, high, low, snapshot)
    with pytest.raises(ValueError, match="elites"):
        SimulatorCEM(phi, low, high, snapshot, population=4, elites=5)
    # Through eval, `--planner cem` picks it, and a planner it has not is refused.
    r = cli("eval", "--model", run, "--dataset", CUBE, "--policy", "simulator", "--planner", "cem", "--tasks", 1,
            "--episodes-per-task", 1, "--max-steps", 2, "--n-sequences", 4, "--horizon", 2,
            "--out", tmp_path / "e-cem", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["planner"] == "cem"
    r = cli("eval", "--model", run, "--dataset", CUBE, "--policy", "simulator", "--planner", "graph",
            "--out", tmp_path / "e-graph")
    assert r.returncode != 0 and "--planner cem" in r.stderr and not (tmp_path / "e-graph").exists()


def test_gcbc_calibration_runs_on_manipulation(cube, tmp_path):
    run = tmp_path / "gcbc"
    r = cli("train", "--data", cube, "--out", run, "--method", "gcbc", "--steps", 50)
    assert r.returncode == 0, r.stderr
    # OGBench's GCBC: a Gaussian head on raw actions, 512-512-512, raw inputs.
    policy = mad.GCSL.load(run / "gcbc")
    spec = policy.spec
    assert spec["head"] == "gaussian" and spec["actions"] is None
    assert spec["network"]["sizes"] == [56, 512, 512, 512, 5]
    assert spec["action_box"] == [[-1.0] * 5, [1.0] * 5]
    assert spec["input_low"] == [0.0] * 28 and spec["input_range"] == [1.0] * 28
    policy.start(np.ones(28, np.float32))
    a = policy.act(np.zeros(28, np.float32))
    assert a.shape == (5,) and np.all(np.abs(a) <= 1.0)
    r = cli("eval", "--model", run, "--dataset", CUBE, "--tasks", 1, "--episodes-per-task", 1,
            "--max-steps", 5, "--out", tmp_path / "ev", "--json")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["policy"] == "gcbc"
    from mad.ogbench.table import label

    assert summary["gcbc_head"] == "gaussian"
    assert label(summary).startswith("GCBC (ours, OGBench's settings: a Gaussian head")


def test_bad_manipulation_input_is_refused_clearly(cube, tmp_path):
    r = cli("generate", "--dataset", "cube-triple-play-v0", "--out", tmp_path / "x.npz")
    assert r.returncode == 2 and "cube-single-play-v0" in r.stderr and "pointmaze-medium-navigate-v0" in r.stderr
    # A cube file called a scene dataset.
    r = cli("train", "--data", cube, "--dataset", "scene-play-v0", "--out", tmp_path / "r")
    assert r.returncode == 2 and "generated as cube-single-play-v0" in r.stderr
    # OGBench's layout with the wrong width for the dataset it is said to be.
    bad = tmp_path / "bad.npz"
    np.savez(bad, observations=np.zeros((10, 2), np.float32), actions=np.zeros((10, 2), np.float32),
             terminals=np.eye(10, dtype=bool)[9])
    r = cli("train", "--data", bad, "--dataset", CUBE, "--out", tmp_path / "r2")
    assert r.returncode == 2 and "[rows, 28]" in r.stderr and not (tmp_path / "r2").exists()
    run = tmp_path / "run"
    assert cli("train", "--data", cube, "--out", run, "--steps", 20, "--dynamics-steps", 10).returncode == 0
    # A cube run evaluated on another env's tasks.
    r = cli("eval", "--model", run, "--dataset", "scene-play-v0", "--out", tmp_path / "e2")
    assert r.returncode == 2 and "cube-single-v0" in r.stderr
