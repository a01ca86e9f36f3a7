"""mad.ogbench: OGBench's PointMaze regenerated, trained and evaluated in OGBench's env.

Needs OGBench's envs (python/test.sh installs them); outside CI the module is skipped
when they are missing.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

try:
    import ogbench  # noqa: F401
except ImportError:
    if os.environ.get("CI"):
        raise
    pytest.skip("OGBench's envs are not installed (pip install --no-deps ogbench mujoco ...)",
                allow_module_level=True)

import mad
from mad.ogbench import datasets, mazes
from mad.ogbench.__main__ import main
from mad.ogbench.planning import SimulatorPlanDist
from mad.ogbench.table import render

MEDIUM = "pointmaze-medium-navigate-v0"


def cli(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mad.ogbench", *map(str, args)],
                          capture_output=True, text=True)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """Six navigate episodes of 101 rows, in mad's format, with the validation file."""
    out = tmp_path_factory.mktemp("og") / "tiny.npz"
    r = cli("generate", "--dataset", MEDIUM, "--seed", 0, "--out", out, "--episodes", 10, "--episode-rows", 101)
    assert r.returncode == 0, r.stderr
    return out


def test_generate_writes_the_expected_shapes_and_flags(tiny):
    ds = mad.Dataset.load(tiny)
    assert ds.env_id == "pointmaze-medium-v0"
    assert ds.observations.shape == (1010, 2) and ds.actions.shape == (1010, 2)
    assert list(ds.ends) == list(range(101, 1011, 101))
    assert ds.truncated.all() and not ds.terminated.any()
    assert ds.meta["provenance"]["collector"] == "ogbench-protocol"
    assert datasets.dataset_name(ds) == MEDIUM
    assert "regenerated with OGBench's protocol" in ds.meta["provenance"]["notes"]
    # Actions are clipped to the box, each episode's last one is padding.
    assert np.abs(ds.actions).max() <= 1.0
    assert not ds.actions[ds.ends - 1].any()
    # The validation set: a tenth as many episodes.
    val = mad.Dataset.load(datasets.val_path(tiny))
    assert len(val) == 1 and val.observations.shape == (101, 2)
    # Consecutive positions move at most 0.2·√2 (walls stop the point, never speed it).
    steps = np.linalg.norm(np.diff(ds.observations[:101], axis=0), axis=1)
    assert steps.max() <= 0.2 * np.sqrt(2) + 1e-4 and steps.mean() > 0.05


def test_generation_is_seeded(tmp_path):
    a = datasets.collect(MEDIUM, 3, episodes=2, episode_rows=30, validation=False, progress=False)
    b = datasets.collect(MEDIUM, 3, episodes=2, episode_rows=30, validation=False, progress=False)
    c = datasets.collect(MEDIUM, 4, episodes=2, episode_rows=30, validation=False, progress=False)
    assert np.array_equal(a["train"]["observations"], b["train"]["observations"])
    assert not np.array_equal(a["train"]["observations"], c["train"]["observations"])


def test_the_ogbench_layout_round_trips_into_train(tmp_path):
    out = tmp_path / "og.npz"
    assert main(["generate", "--dataset", MEDIUM, "--out", str(out), "--episodes", "2",
                 "--episode-rows", "20", "--format", "ogbench"]) == 0
    with np.load(out) as z:
        assert {"observations", "actions", "terminals", "qpos", "qvel"} <= set(z.files)
        assert z["terminals"].sum() == 2 and z["terminals"][19] and z["terminals"][-1]
    with pytest.raises(ValueError, match="--dataset"):
        datasets.load(out)
    ds = datasets.load(out, MEDIUM)
    assert ds.n_transitions == 38 and ds.env_id == "pointmaze-medium-v0"


def test_our_oracle_is_the_packages():
    env = mazes.make_env("pointmaze-large-v0", terminate_at_goal=False)
    env.reset(seed=0)
    u = env.unwrapped
    maze = mazes.Maze(u)
    rng = np.random.default_rng(0)
    for _ in range(300):
        xy = np.array(u.ij_to_xy(maze.free[rng.integers(len(maze.free))])) + rng.uniform(-1.9, 1.9, 2)
        goal = np.array(u.ij_to_xy(maze.free[rng.integers(len(maze.free))]))
        theirs, _ = u.get_oracle_subgoal(xy, goal)
        assert np.array_equal(maze.subgoal(xy, goal), theirs)


def test_the_noiseless_oracle_reaches_a_stitch_goal_four_cells_away():
    env = mazes.make_env("pointmaze-medium-v0", max_episode_steps=200, terminate_at_goal=False)
    env.reset(seed=0)
    u = env.unwrapped
    maze = mazes.Maze(u)
    start = maze.free[0]
    goals = maze.cells_at(start, 4)
    assert goals, "the medium maze has cells 4 BFS steps from its first free cell"
    for goal in goals:
        env.reset(options=dict(task_info=dict(init_ij=start, goal_ij=goal)))
        # The env jitters the goal by up to a quarter cell per axis; the oracle steers to
        # the goal cell's centre, so the goal is put there.
        u.set_goal(goal_xy=np.array(u.ij_to_xy(goal)))
        success = False
        for _ in range(200):
            _, _, _, _, info = u.step(maze.direction(u.get_xy(), u.cur_goal_xy))
            if info["success"]:
                success = True
                break
        assert success, f"the oracle did not reach {goal} from {start}"
        assert maze.bfs(start)[goal] == 4


# ρ's planning candidates on PointMaze: {−1, 0, 1}² (planning_bins = 3).
GRID = np.array([(x, y) for x in (-1.0, 0.0, 1.0) for y in (-1.0, 0.0, 1.0)], dtype=np.float32)


def test_simulator_rollouts_are_the_envs_steps():
    env = mazes.make_env("pointmaze-medium-v0")
    env.reset(seed=1, options=dict(task_id=1))
    phi = None
    planner = SimulatorPlanDist(phi, env, GRID)
    actions = GRID[np.random.default_rng(0).integers(9, size=12)]
    predicted = planner.rollout(actions)
    for a, xy in zip(actions, predicted):
        ob, *_ = env.step(a)
        np.testing.assert_allclose(ob, xy, atol=1e-9)


def phi_encoding(run) -> dict:
    encoding = json.loads((run / "phi" / "embedding.json").read_text())["input_encoding"]
    return {k: encoding[k] for k in ("features", "scale")}


def test_train_and_eval_end_to_end(tiny, tmp_path):
    run = tmp_path / "run"
    assert main(["train", "--data", str(tiny), "--out", str(run), "--seed", "0", "--steps", "300",
                 "--dynamics-steps", "100"]) == 0
    record = json.loads((run / "train.json").read_text())
    assert record["dataset"] == MEDIUM and record["phi"]["preset"] == "pointmaze"
    assert phi_encoding(run) == {"features": 64, "scale": 0.05}
    phi = mad.Embedding.load(run / "phi")
    assert phi.env_id == "pointmaze-medium-v0"
    rho = mad.LatentDynamics.load(run / "rho")
    assert rho.n_actions == 9
    # Training again into the same folder is refused; resuming a finished run is a no-op.
    assert main(["train", "--data", str(tiny), "--out", str(run), "--steps", "300"]) == 2
    assert main(["train", "--data", str(tiny), "--out", str(run), "--steps", "300",
                 "--dynamics-steps", "100", "--resume"]) == 0
    # φ killed before its first checkpoint: resuming trains it again, and its ρ with it
    # (that ρ belonged to the old φ).
    rho_before = (run / "rho" / "weights.safetensors").stat().st_mtime_ns
    for name in ("embedding.json", "weights.safetensors"):
        (run / "phi" / name).unlink()
    shutil.rmtree(run / "phi" / "checkpoints", ignore_errors=True)
    assert main(["train", "--data", str(tiny), "--out", str(run), "--steps", "300",
                 "--dynamics-steps", "100", "--resume"]) == 0
    assert (run / "phi" / "embedding.json").is_file()
    assert (run / "rho" / "weights.safetensors").stat().st_mtime_ns != rho_before
    ev = tmp_path / "eval"
    r = cli("eval", "--model", run, "--dataset", MEDIUM, "--tasks", 3, "--episodes-per-task", 2,
            "--max-steps", 150, "--json", "--out", ev)
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["episodes"] == 2 and summary["tasks"]["3"]["episodes"] == 2
    # Algorithm 1 with the paper's H = 5 (the family's), not the planner's data-derived default.
    assert summary["planner_config"]["horizon"] == 5 and summary["planner_config"]["n_sequences"] == 20
    assert 0.0 <= summary["success"] <= 100.0
    lines = (ev / "episodes.jsonl").read_text().splitlines()
    assert len(lines) == 2 and all(1 <= json.loads(x)["length"] <= 150 for x in lines)
    # An evaluation is not overwritten; resuming a finished one gives the same figures.
    assert cli("eval", "--model", run, "--dataset", MEDIUM, "--tasks", 3, "--episodes-per-task", 2,
               "--max-steps", 150, "--out", ev).returncode == 2
    again = cli("eval", "--model", run, "--dataset", MEDIUM, "--tasks", 3, "--episodes-per-task", 2,
                "--max-steps", 150, "--json", "--resume", "--out", ev)
    assert again.returncode == 0 and json.loads(again.stdout)["success"] == summary["success"]
    # The true-simulator planner through the same φ.
    sim = cli("eval", "--model", run, "--dataset", MEDIUM, "--tasks", 3, "--episodes-per-task", 1,
              "--max-steps", 20, "--policy", "simulator", "--json", "--out", tmp_path / "sim")
    assert sim.returncode == 0, sim.stderr
    # The graph planner over the run's own training data (train.json's path), or another.
    graph = cli("eval", "--model", run, "--dataset", MEDIUM, "--tasks", 3, "--episodes-per-task", 1,
                "--max-steps", 20, "--planner", "graph", "--json", "--out", tmp_path / "graph")
    assert graph.returncode == 0, graph.stderr
    assert json.loads((tmp_path / "graph" / "eval.json").read_text())["planner"] == "graph"
    # Its other settings through --planner-settings, recorded, in the graph's figures and the label.
    tuned = cli("eval", "--model", run, "--dataset", MEDIUM, "--tasks", 3, "--episodes-per-task", 1,
                "--max-steps", 20, "--planner", "graph", "--out", tmp_path / "tuned", "--planner-settings",
                '{"graph": {"edges": {"kind": "steps", "max": 4}, "detour": 0}}')
    assert tuned.returncode == 0, tuned.stderr
    tuned = json.loads((tmp_path / "tuned" / "eval.json").read_text())
    assert tuned["planner_config"]["graph"]["edges"] == {"kind": "steps", "max": 4.0}
    assert tuned["planner_config"]["graph"]["detour"] == 0.0
    assert tuned["graph_stats"]["decisions"]["decisions"] == 5  # 20 steps, each action held for 4
    assert 'planner settings {"graph"' in render([tuned])
    for bad, says in (('{"graph": {"detuor": 0}}', "detuor"), ("[4]", "JSON object"), ("{4", "not valid JSON")):
        r = cli("eval", "--model", run, "--dataset", MEDIUM, "--tasks", 3, "--episodes-per-task", 1,
                "--planner", "graph", "--out", tmp_path / "bad-settings", "--planner-settings", bad)
        assert r.returncode == 2 and says in r.stderr, r.stderr
        assert not (tmp_path / "bad-settings").exists()
    missing = cli("eval", "--model", run, "--dataset", MEDIUM, "--tasks", 3, "--episodes-per-task", 1,
                  "--planner", "graph", "--data", tmp_path / "absent.npz", "--out", tmp_path / "graph2")
    assert missing.returncode != 0 and "--data" in missing.stderr
    stray = cli("eval", "--model", run, "--dataset", MEDIUM, "--tasks", 3, "--episodes-per-task", 1,
                "--planner", "paper", "--data", tiny, "--out", tmp_path / "graph3")
    assert stray.returncode == 2 and "--planner graph" in stray.stderr
    # φ's quality: five tasks' walks down d̂, the evaluated task's success beside its walk.
    q = cli("quality", "--model", run, "--eval", ev, "--json")
    assert q.returncode == 0, q.stderr
    quality = json.loads(q.stdout)
    assert [t["task"] for t in quality["tasks"]] == [1, 2, 3, 4, 5]
    assert quality["tasks"][2]["success"] == summary["tasks"]["3"]["success"]
    assert quality["tasks"][0]["success"] is None and -1.0 <= quality["spearman"] <= 1.0
    assert all(t["reached"] == (t["stuck_at"] is None) for t in quality["tasks"])
    # The table holds the row.
    table = render([json.loads((ev / "eval.json").read_text())])
    assert "Plan-Dist (learned ρ), navigate recipe" in table and "82 ± 5" in table
    # With no planner flags, eval runs the family's one setting (the graph planner, its
    # settings, action repeat 4); trained 300 steps, it is not the one setting's row.
    first = json.loads((ev / "eval.json").read_text())
    assert first["planner"] == "graph" and first["action_repeat"] == 4
    assert first["planner_settings"] == {"graph": {"edges": {"kind": "nearest", "k": 8}, "detour": 0.0,
                                                   "jumps": True}}
    assert first["planner_config"]["graph"]["jumps"] is True
    assert "one setting" not in table and "planner graph" in table
    assert "one setting, chosen on validation tasks" in render([{**first, "train_steps": 20000, "max_steps": None}])
    # A model trained on another maze is refused.
    wrong = cli("eval", "--model", run, "--dataset", "pointmaze-large-navigate-v0", "--tasks", 1,
                "--episodes-per-task", 1, "--out", tmp_path / "wrong")
    assert wrong.returncode == 2 and "pointmaze-medium-v0" in wrong.stderr


def test_the_stitch_recipe_and_config_overrides_reach_phi_and_its_label(tiny, tmp_path):
    run = tmp_path / "run"
    overrides = tmp_path / "overrides.json"
    # A nested --config setting changes the field it names and keeps the recipe's others.
    overrides.write_text(json.dumps({"batch_size": 64, "objective": {"tolerance": 0.1}}))
    assert main(["train", "--data", str(tiny), "--out", str(run), "--preset", "pointmaze-qrl-ogbench",
                 "--config", str(overrides), "--steps", "50", "--dynamics-steps", "20"]) == 0
    config = json.loads((run / "phi" / "config.json").read_text())["config"]
    # OGBench's QRL push, 100 · softplus(5 − d/100): offset 500 at β = 0.01.
    assert config["objective"]["kind"] == "qrl"
    assert (config["objective"]["push_offset"], config["objective"]["push_beta"]) == (500.0, 0.01)
    assert config["input_encoding"]["scale"] == 0.05 and config["batch_size"] == 64
    assert config["objective"]["tolerance"] == 0.1
    record = json.loads((run / "train.json").read_text())
    assert record["phi"] == {"dir": "phi", "preset": "pointmaze-qrl-ogbench",
                             "overrides": {"batch_size": 64, "objective": {"tolerance": 0.1}}}
    ev = tmp_path / "eval"
    assert main(["eval", "--model", str(run), "--dataset", MEDIUM, "--tasks", "1", "--episodes-per-task", "1",
                 "--max-steps", "5", "--out", str(ev)]) == 0
    # A run trained with --config overrides is labelled with them, not as its recipe alone.
    table = render([json.loads((ev / "eval.json").read_text())])
    assert "stitch recipe: φ by QRL's objective with OGBench's push" in table
    assert 'overrides {"batch_size": 64, "objective": {"tolerance": 0.1}}' in table


def test_the_walk_down_a_distance_stops_at_its_local_minimum():
    from mad.ogbench.quality import greedy_descent

    env = mazes.make_env("pointmaze-medium-v0")
    env.reset(seed=0)
    u = env.unwrapped
    maze = mazes.Maze(u)
    task = u.task_infos[0]
    start, goal = tuple(u.xy_to_ij(task["init_xy"])), tuple(u.xy_to_ij(task["goal_xy"]))
    bfs = maze.bfs(goal)
    exact = np.array([bfs[c] for c in maze.free], dtype=float)
    assert greedy_descent(maze, exact, start, goal) == goal
    # A cell halfway along the walk whose d̂ is below every neighbour's is where it stops.
    walk, cell = [], start
    while cell != goal:
        walk.append(cell)
        i, j = cell
        cell = min(((i + a, j + b) for a, b in ((-1, 0), (1, 0), (0, -1), (0, 1)) if (i + a, j + b) in maze.free),
                   key=lambda c: bfs[c])
    trap = walk[len(walk) // 2]
    dented = exact.copy()
    dented[maze.free.index(trap)] = -1.0
    assert len(walk) == bfs[start] and trap != start
    assert greedy_descent(maze, dented, start, goal) == trap


def test_gcbc_trains_and_acts(tiny, tmp_path):
    run = tmp_path / "gcbc"
    assert main(["train", "--data", str(tiny), "--out", str(run), "--method", "gcbc", "--steps", "200"]) == 0
    policy = mad.GCSL.load(run / "gcbc", acting="greedy")
    policy.start(np.array([10.0, 10.0]))
    a = policy.act(np.array([0.0, 0.0]))
    assert a.shape == (2,) and np.all(np.abs(a) <= 1.0)
    r = cli("eval", "--model", run, "--dataset", MEDIUM, "--tasks", 1, "--episodes-per-task", 1,
            "--max-steps", 30, "--json", "--out", tmp_path / "ev")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["policy"] == "gcbc"
    assert cli("eval", "--model", run, "--dataset", MEDIUM, "--policy", "plan-dist", "--out",
               tmp_path / "ev2").returncode == 2


def test_bad_input_gives_clear_errors(tmp_path, tiny):
    r = cli("generate", "--dataset", "pointmaze-tiny-navigate-v0", "--out", tmp_path / "x.npz")
    assert r.returncode == 2 and "unknown dataset" in r.stderr and "pointmaze-medium-navigate-v0" in r.stderr
    r = cli("generate", "--dataset", MEDIUM, "--out", tiny)
    assert r.returncode == 2 and "--overwrite" in r.stderr
    r = cli("generate", "--dataset", MEDIUM, "--out", tmp_path / "y.npz", "--episodes", 0)
    assert r.returncode == 2 and "--episodes" in r.stderr
    # A dataset of the wrong shape: 3-D observations in OGBench's layout.
    bad = tmp_path / "bad.npz"
    np.savez(bad, observations=np.zeros((10, 3), np.float32), actions=np.zeros((10, 2), np.float32),
             terminals=np.eye(10, dtype=bool)[-1])
    r = cli("train", "--data", bad, "--dataset", MEDIUM, "--out", tmp_path / "r")
    assert r.returncode == 2 and "[rows, 2]" in r.stderr
    # A mad dataset of another env.
    other = tmp_path / "cartpole.npz"
    mad.Dataset.collect("CartPole-v1", 2, seed=0).save(other)
    r = cli("train", "--data", other, "--out", tmp_path / "r2")
    assert r.returncode == 2 and "PointMaze" in r.stderr
    r = cli("eval", "--model", tmp_path / "nothing", "--dataset", MEDIUM, "--out", tmp_path / "e")
    assert r.returncode == 2 and "train.json" in r.stderr
    # An unknown recipe or setting is refused before the run directory is made.
    r = cli("train", "--data", tiny, "--out", tmp_path / "r3", "--preset", "pointmaze-nope")
    assert r.returncode == 2 and "pointmaze-qrl-ogbench" in r.stderr and not (tmp_path / "r3").exists()
    config = tmp_path / "bad.json"
    config.write_text(json.dumps({"objective": {"push_ofset": 500}}))
    r = cli("train", "--data", tiny, "--out", tmp_path / "r4", "--preset", "pointmaze-qrl-ogbench",
            "--config", config)
    assert r.returncode == 2 and "objective.push_ofset" in r.stderr and not (tmp_path / "r4").exists()


def test_the_exact_distance_probe_follows_the_mazes_shortest_paths(tiny, tmp_path):
    env = mazes.make_env("pointmaze-medium-v0")
    env.reset(seed=0)
    u = env.unwrapped
    maze = mazes.Maze(u)
    geodesic = mazes.Geodesic(maze)
    a, b = np.array(u.ij_to_xy((1, 1))), np.array(u.ij_to_xy((1, 2)))
    # Neighbouring free cells: the straight line, to the grid's spacing.
    assert abs(geodesic(a[None], b)[0] - np.linalg.norm(a - b)) < 0.25
    assert geodesic(b[None], b)[0] < 1e-9
    # Around walls the exact distance is at least the straight line and grows with BFS.
    goal = np.array(u.ij_to_xy((6, 6)))
    cells = [c for c in maze.free if c != (6, 6)]
    d = geodesic(np.array([u.ij_to_xy(c) for c in cells]), goal)
    bfs = maze.bfs((6, 6))
    straight = np.linalg.norm(np.array([u.ij_to_xy(c) for c in cells]) - goal, axis=1)
    assert np.all(d >= straight - 1e-6)
    assert np.corrcoef(d, [bfs[c] for c in cells])[0, 1] > 0.95
    # Through eval: Algorithm 1 on the exact distance solves task 3 every time.
    run = tmp_path / "run"
    assert main(["train", "--data", str(tiny), "--out", str(run), "--steps", "10", "--dynamics-steps", "10"]) == 0
    ev = tmp_path / "exact"
    r = cli("eval", "--model", run, "--dataset", MEDIUM, "--policy", "exact", "--tasks", 3,
            "--episodes-per-task", 2, "--out", ev, "--json")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["success"] == 100.0 and summary["recipe"] is None
    assert "exact-distance probe" in render([json.loads((ev / "eval.json").read_text())])


def test_validation_tasks_are_fixed_long_and_never_a_test_task(tiny, tmp_path):
    from mad.ogbench.pointmaze import VALIDATION_TASKS, validation_tasks

    for maze_name in ("medium", "large", "giant", "teleport"):
        u = mazes.make_env(f"pointmaze-{maze_name}-v0").unwrapped
        maze = mazes.Maze(u)
        tasks = validation_tasks(u)
        assert tasks == validation_tasks(u) and len(tasks) == VALIDATION_TASKS
        pairs = [(t["init_ij"], t["goal_ij"]) for t in tasks]
        assert len(set(pairs)) == len(pairs)
        test = {(tuple(t["init_ij"]), tuple(t["goal_ij"])) for t in u.task_infos}
        assert not test & set(pairs)
        diameter = max(int(maze.bfs(c).max()) for c in maze.free)
        assert all(2 * maze.bfs(a)[b] >= diameter for a, b in pairs)
    # Through eval: the exact distance solves a validation task; the table refuses it.
    run = tmp_path / "run"
    assert main(["train", "--data", str(tiny), "--out", str(run), "--steps", "10", "--dynamics-steps", "10"]) == 0
    ev = tmp_path / "val"
    r = cli("eval", "--model", run, "--dataset", MEDIUM, "--policy", "exact", "--task-set", "validation",
            "--tasks", 2, "--episodes-per-task", 1, "--out", ev, "--json")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["task_set"] == "validation" and summary["success"] == 100.0
    assert json.loads((ev / "episodes.jsonl").read_text().splitlines()[0])["task"] == 2
    u = mazes.make_env("pointmaze-medium-v0").unwrapped
    with pytest.raises(ValueError, match="test tasks only"):
        render_paths([ev])
    q = cli("quality", "--model", run, "--eval", ev, "--json")
    assert q.returncode == 0, q.stderr
    walks = json.loads(q.stdout)["tasks"]
    start, goal = validation_tasks(u)[1]["init_ij"], validation_tasks(u)[1]["goal_ij"]
    assert len(walks) == VALIDATION_TASKS and walks[1]["bfs"] == mazes.Maze(u).bfs(goal)[start]
    assert walks[1]["success"] == 100.0 and walks[0]["success"] is None
    # Ids beyond the validation set, and a family without one, are refused by name.
    r = cli("eval", "--model", run, "--dataset", MEDIUM, "--task-set", "validation", "--tasks", 11,
            "--out", tmp_path / "v2")
    assert r.returncode == 2 and "from 1 to 10 (validation tasks)" in r.stderr
    r = cli("eval", "--model", run, "--dataset", MEDIUM, "--tasks", 6, "--out", tmp_path / "v3")
    assert r.returncode == 2 and "from 1 to 5 (ogbench tasks)" in r.stderr
    r = cli("eval", "--model", run, "--dataset", MEDIUM, "--tasks", "1,x", "--out", tmp_path / "v4")
    assert r.returncode == 2 and "--tasks takes task ids" in r.stderr and not (tmp_path / "v4").exists()


def render_paths(paths):
    from mad.ogbench.table import read_evals

    return render(read_evals(paths))
