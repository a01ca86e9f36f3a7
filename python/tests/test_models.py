"""φ, ρ and Plan-Dist from Python: equal to the CLI, planning that beats chance, errors."""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time

import numpy as np
import pytest

import mad


def test_encode_and_distance(grid_phi, grid_data):
    obs = grid_data.observations[:20]
    z = grid_phi.encode(obs)
    assert z.shape == (20, grid_phi.dim) and z.dtype == np.float32
    d = grid_phi.distance(obs[:-1], obs[1:])
    assert np.allclose(d, np.abs(z[:-1] - z[1:]).sum(axis=1), rtol=1e-5, atol=1e-5)  # the L1 head
    # One row and a batch go through different GEMM kernels: equal to float32 rounding.
    assert np.allclose(grid_phi.distance(obs[0], obs), grid_phi.code_distance(z[0], z), atol=1e-4)
    assert grid_phi.encode(obs[0]).shape == (1, grid_phi.dim)
    assert grid_phi.symmetric and grid_phi.env_id == "GridWorld-v0"


def test_learned_distance_grows_with_true_distance(grid_phi):
    start = np.array([5.0, 5.0], dtype=np.float32)
    goals = np.array([[5 + k, 5] for k in (1, 5, 10, 20)], dtype=np.float32)
    d = grid_phi.distance(start, goals)
    assert np.all(np.diff(d) > 0), d


def test_equal_to_the_cli(grid_phi, grid_data, workdir, mad_bin, tmp_path):
    obs = np.ascontiguousarray(grid_data.observations[:50])
    np.save(tmp_path / "obs.npy", obs)
    pairs = np.stack([obs[:-1], obs[1:]], axis=1)
    np.save(tmp_path / "pairs.npy", pairs)
    model = workdir / "phi"
    subprocess.run([mad_bin, "embed", "encode", "--model", model, "--obs", tmp_path / "obs.npy",
                    "--out", tmp_path / "z.npy"], check=True, capture_output=True)
    subprocess.run([mad_bin, "embed", "distance", "--model", model, "--pairs", tmp_path / "pairs.npy",
                    "--out", tmp_path / "d.npy"], check=True, capture_output=True)
    assert np.array_equal(np.load(tmp_path / "z.npy"), grid_phi.encode(obs))
    assert np.array_equal(np.load(tmp_path / "d.npy"), grid_phi.distance(obs[:-1], obs[1:]))
    loaded = mad.Embedding.load(model)
    assert np.array_equal(loaded.encode(obs), grid_phi.encode(obs))


def test_plan_dist_beats_random(grid_phi, grid_rho):
    plan = mad.PlanDist(grid_phi, grid_rho, seed=0)
    assert plan.config["n_sequences"] == 20 and plan.config["horizon"] == 5
    env = mad.make("GridWorld-v0")
    obs, _ = env.reset(seed=0)
    assert plan.act(obs, env.sample_goal()) in range(4)
    results = mad.evaluate("GridWorld-v0", {"plan-dist": plan, "random": "random"}, episodes=40, seed=0)
    ours, rand = results["plan-dist"]["summary"], results["random"]["summary"]
    assert ours["success_rate"] > rand["success_rate"] + 0.3, (ours, rand)
    # Identical episodes: every policy met the same starts and goals.
    starts = lambda r: [e["start"] for e in r["episodes"]]  # noqa: E731
    assert starts(results["plan-dist"]) == starts(results["random"])


def test_evaluate_a_python_callable(grid_phi):
    def greedy(obs, goal):  # step toward the goal along x, then y
        dx, dy = goal[0] - obs[0], goal[1] - obs[1]
        # GridWorld actions: 0 up (y − 1), 1 right (x + 1), 2 down (y + 1), 3 left (x − 1)
        if dx:
            return 1 if dx > 0 else 3
        return 2 if dy > 0 else 0

    results = mad.evaluate("GridWorld-v0", {"greedy": greedy}, episodes=20, seed=1)
    assert results["greedy"]["summary"]["success_rate"] > 0.5


def test_dynamics_predict(grid_phi, grid_rho, grid_data):
    z = grid_phi.encode(grid_data.observations[:8])
    nxt = grid_rho.predict(z, np.zeros(8, dtype=np.int64))
    assert nxt.shape == z.shape
    with pytest.raises(ValueError, match=r"not one of ρ's 4 planning actions: give an index in 0\.\.=3"):
        grid_rho.predict(z, np.full(8, 9))


def test_training_errors(grid_data, workdir, tmp_path):
    with pytest.raises(FileExistsError):
        mad.train_embedding(grid_data, workdir / "phi", preset="quick")
    with pytest.raises(FileNotFoundError):
        mad.train_embedding(grid_data, tmp_path / "none", preset="quick", resume=True)
    with pytest.raises(ValueError, match="unknown field `no_such_setting`"):
        mad.train_embedding(grid_data, tmp_path / "x", preset="quick", no_such_setting=1)
    with pytest.raises(ValueError, match="schedule.steps"):
        mad.train_embedding(grid_data, tmp_path / "y", preset="quick", schedule={"steps": 0})
    with pytest.raises(ValueError, match="preset"):
        mad.train_embedding(grid_data, tmp_path / "z", preset="fastest")
    # A run whose loss turns NaN fails (issue 24), it does not return as if it succeeded.
    with pytest.raises(FloatingPointError, match="diverged.*optimizer.lr"):
        mad.train_embedding(grid_data, tmp_path / "nan", preset="quick", optimizer={"lr": 1e8})
    assert not (tmp_path / "nan" / "weights.safetensors").exists()


def test_model_errors(grid_phi, grid_rho, tmp_path):
    with pytest.raises(FileNotFoundError):
        mad.Embedding.load(tmp_path / "missing")
    with pytest.raises(FileNotFoundError):
        mad.LatentDynamics.load(tmp_path / "missing")
    with pytest.raises(ValueError, match="shape"):
        grid_phi.encode(np.zeros((3, 5)))
    with pytest.raises(ValueError, match="finite"):
        grid_phi.encode(np.array([[1.0, np.nan]]))
    with pytest.raises(TypeError, match="dtype"):
        grid_phi.encode(np.array([["a", "b"]]))
    with pytest.raises(ValueError, match="rows"):
        grid_phi.distance(np.zeros((3, 2)), np.zeros((2, 2)))
    plan = mad.PlanDist(grid_phi, grid_rho)
    with pytest.raises(ValueError):
        plan.act(np.zeros(3), np.zeros(2))
    with pytest.raises(ValueError, match="goal has 3 values.*a set of 1 to"):
        plan.act(np.zeros(2), np.zeros(3))
    with pytest.raises(ValueError, match="goal: row 1, column 0"):
        plan.act(np.zeros(2), np.array([[1.0, 2.0], [np.nan, 0.0]]))


def test_a_goal_set_plans_toward_its_nearest_goal(grid_phi, grid_rho):
    """A goal set (rows of goal observations) is scored by d̂ to its nearest row: a set of
    one goal twice acts as that goal, and the set's order does not matter (a set read as
    its first row alone would act toward far in one order and near in the other)."""
    obs, near, far = (np.array(v, np.float32) for v in ([10.0, 10.0], [14.0, 10.0], [39.0, 39.0]))
    actions = {}
    for name, goal in (("one", near), ("twice", np.stack([near, near])),
                       ("far, near", np.stack([far, near])), ("near, far", np.stack([near, far]))):
        plan = mad.PlanDist(grid_phi, grid_rho, seed=3)
        actions[name] = [plan.act(obs, goal) for _ in range(8)]
    assert actions["one"] == actions["twice"]
    assert actions["far, near"] == actions["near, far"]


@pytest.fixture
def sigint_raises():
    """Python's own SIGINT handler, whatever this process inherited: a shell starts
    background jobs with SIGINT ignored, and Python then installs no handler."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def test_ctrl_c_stops_training_and_resume_finishes_it(grid_data, tmp_path, sigint_raises):
    out = tmp_path / "phi"
    settings = dict(schedule={"steps": 8000, "log_every": 100, "checkpoint_every": 100})
    timer = threading.Timer(1.0, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        mad.train_embedding(grid_data, out, preset="quick", **settings)
    assert time.monotonic() - t0 < 5  # stopped promptly, not at the end
    checkpoints = sorted((out / "checkpoints").iterdir())
    assert checkpoints and checkpoints[-1].name < "step-00008000", checkpoints
    phi = mad.train_embedding(grid_data, out, preset="quick", resume=True, **settings)
    assert phi.encode(grid_data.observations[:2]).shape == (2, 64)


def test_ctrl_c_stops_an_evaluation(sigint_raises):
    timer = threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    t0 = time.monotonic()
    # Far more steps than 0.5 s allows, but finite: a broken stop fails, never hangs.
    with pytest.raises(KeyboardInterrupt):
        mad.evaluate("GridWorld-v0", {"random": "random"}, env_steps=20_000_000)
    assert time.monotonic() - t0 < 5


def test_the_authors_recipe_and_planners(grid_phi, grid_rho):
    phi = mad.embedding_config("authors")
    assert phi["bias"] is False and phi["optimizer"]["amsgrad"] is True, phi
    assert phi["optimizer"]["weight_decay"] == 0 and phi["reduction"] == "sum", phi
    rho = mad.dynamics_config("authors")
    assert rho["sampling"] == "pair_epochs" and rho["branch_end"] == "linear", rho
    assert rho["batch_size"] == 128 and rho["head_hidden"] == [128], rho
    # The paper's presets stay the paper's.
    assert mad.embedding_config("paper")["bias"] is True
    assert mad.dynamics_config("paper")["sampling"] == "uniform"
    env = mad.make("GridWorld-v0")
    obs, _ = env.reset(seed=0)
    goal = env.sample_goal()
    for planner in ["authors", "authors-code"]:
        plan = mad.PlanDist(grid_phi, grid_rho, planner=planner, seed=0)
        assert plan.act(obs, goal) in range(4)
    with pytest.raises(ValueError, match="authors-code"):
        mad.PlanDist(grid_phi, grid_rho, planner="authors-cod", seed=0)


def test_a_tagged_setting_of_another_kind_replaces_the_presets():
    # The paper's raw input swapped for Fourier features: the new variant's own fields.
    config = mad.embedding_config("paper", input_encoding={"kind": "fourier", "features": 64, "scale": 0.05})
    assert config["input_encoding"] == {"kind": "fourier", "features": 64, "scale": 0.05}
    # The same kind merges field by field, and unknown fields are refused.
    config = mad.embedding_config("best", input_encoding={"scale": 0.05})
    assert config["input_encoding"] == {"kind": "fourier", "features": 64, "scale": 0.05}
    with pytest.raises(ValueError, match="input_encoding.width"):
        mad.embedding_config("best", input_encoding={"width": 3})


def test_the_graph_planner_plans_over_the_dataset_it_is_given(grid_data, grid_phi, grid_rho):
    env = mad.make("GridWorld-v0")
    obs, _ = env.reset(seed=0)
    goal = np.array([30.0, 30.0], np.float32)
    plan = mad.PlanDist(grid_phi, grid_rho, planner="graph", data=grid_data, seed=1)
    assert plan.config["graph"] is not None
    actions = [plan.act(obs, goal) for _ in range(3)]
    assert all(0 <= a < 4 for a in actions)
    again = mad.PlanDist(grid_phi, grid_rho, planner="graph", data=grid_data, seed=1)
    assert [again.act(obs, goal) for _ in range(3)] == actions
    with pytest.raises(ValueError, match="dataset"):
        mad.PlanDist(grid_phi, grid_rho, planner="graph")
    with pytest.raises(ValueError, match="data= is read by the graph planners"):
        mad.PlanDist(grid_phi, grid_rho, data=grid_data)
    # settings= reaches the planner's other settings, and unknown ones are refused by name.
    wide = mad.PlanDist(grid_phi, grid_rho, planner="graph", data=grid_data, seed=1,
                        settings={"graph": {"edges": {"kind": "steps", "max": 8.0}, "n_waypoints": 64}})
    assert wide.config["graph"]["edges"] == {"kind": "steps", "max": 8.0}
    assert wide.config["graph"]["n_waypoints"] == 64
    assert wide.graph_stats["build"]["waypoints"] <= 64 and wide.graph_stats["decisions"]["decisions"] == 0
    assert wide.subgoal is None  # no decision yet
    assert wide.graph_stats["build"]["edges"] > 0
    # The speed limit (planner.graph.speed_limit) drops edges the data's pace cannot cover.
    paced = mad.PlanDist(grid_phi, grid_rho, planner="graph", data=grid_data, seed=1,
                         settings={"graph": {"edges": {"kind": "steps", "max": 8.0}, "n_waypoints": 64,
                                             "speed_limit": 1.0}})
    assert paced.config["graph"]["speed_limit"] == 1.0
    assert paced.graph_stats["build"]["dropped_edges"] > wide.graph_stats["build"]["dropped_edges"]
    with pytest.raises(ValueError, match="planner.graph.speed_limit"):
        mad.PlanDist(grid_phi, grid_rho, planner="graph", data=grid_data, settings={"graph": {"speed_limit": 0.5}})
    # A rule that joins no two waypoints leaves no route: refused, naming the fix.
    with pytest.raises(ValueError, match=r"planner\.graph\.edges.*joins none.*nearest"):
        mad.PlanDist(grid_phi, grid_rho, planner="graph", data=grid_data, seed=1,
                     settings={"graph": {"edges": {"kind": "radius", "max": 1e-6}}})
    wide.act(obs, goal)
    assert wide.graph_stats["decisions"]["decisions"] == 1
    # The subgoal is a dataset row exactly when the decision went to a waypoint (on the
    # open grid most decisions go straight; a few from the data's states do not).
    fresh, subgoals = mad.PlanDist(grid_phi, grid_rho, planner="graph", data=grid_data, seed=1), []
    for row in range(0, len(grid_data.observations), 50):
        fresh.act(grid_data.observations[row], goal)
        subgoals.append(fresh.subgoal)
    aimed = [s for s in subgoals if s is not None]
    assert len(aimed) == fresh.graph_stats["decisions"]["to_waypoint"] >= 1
    assert all(0 <= s < len(grid_data.observations) for s in aimed)
    fresh.act(goal, goal)
    assert fresh.subgoal is None
    # The routes the decisions read: one entry per waypoint, a next hop exactly where the
    # cost is finite, and the cost of a waypoint whose next hop is a waypoint is that
    # hop's d̂ plus the next waypoint's cost (Dijkstra's recurrence, without jumps).
    routes = fresh.graph_routes()
    n = fresh.graph_stats["build"]["waypoints"]
    assert all(len(routes[k]) == n for k in ("rows", "cost", "next", "hop")) and routes["jump_p"] is None
    assert set(aimed) <= set(routes["rows"].tolist())
    assert ((routes["next"] != -2) == np.isfinite(routes["cost"])).all()
    row_of = {int(r): i for i, r in enumerate(routes["rows"])}
    via = [(i, row_of[int(r)]) for i, r in enumerate(routes["next"]) if r >= 0]
    assert via and all(abs(routes["cost"][i] - routes["hop"][i] - routes["cost"][j]) < 1e-3 for i, j in via)
    assert mad.PlanDist(grid_phi, grid_rho, planner="graph", data=grid_data).graph_routes() is None  # no goal yet
    # With jumps, each waypoint's jump probability: none on a grid whose moves are all one cell.
    jumping = mad.PlanDist(grid_phi, grid_rho, planner="graph", data=grid_data, settings={"graph": {"jumps": True}})
    jumping.act(obs, goal)
    jump_p = jumping.graph_routes()["jump_p"]
    assert len(jump_p) == jumping.graph_stats["build"]["waypoints"] and not jump_p.any()
    assert mad.PlanDist(grid_phi, grid_rho).graph_routes() is None
    assert mad.PlanDist(grid_phi, grid_rho).graph_stats is None
    assert mad.PlanDist(grid_phi, grid_rho).subgoal is None
    with pytest.raises(ValueError, match="waypoints_n"):
        mad.PlanDist(grid_phi, grid_rho, planner="graph", data=grid_data, settings={"graph": {"waypoints_n": 3}})
    with pytest.raises(ValueError, match="settings must be a dict"):
        mad.PlanDist(grid_phi, grid_rho, settings='{"horizon": 3}')


def test_a_reseeded_planner_acts_as_a_new_one_with_that_seed(grid_phi, grid_rho, grid_data):
    env = mad.make("GridWorld-v0")
    goal = np.array([30.0, 30.0], np.float32)

    def episode(plan):
        obs, _ = env.reset(seed=3)
        actions = []
        for _ in range(15):
            a = plan.act(obs, goal)
            actions.append(int(a))
            obs, *_ = env.step(a)
        return actions

    for name, data in (("paper", None), ("graph", grid_data)):
        kept = mad.PlanDist(grid_phi, grid_rho, planner=name, data=data, seed=7)
        first = episode(kept)
        kept.reseed(8)
        second = episode(kept)
        kept.reseed(7)
        assert episode(kept) == first
        if name == "paper":  # no data: a new planner with the episode's seed draws the same
            assert second == episode(mad.PlanDist(grid_phi, grid_rho, seed=8))
            assert first != second


def test_teleport_check_puts_expected_distances_beside_mad_and_the_truth():
    # `mad plan expected` from Python: the data's stochastic-shortest-path estimate of the
    # expected steps is near exact value iteration, MAD (4 steps through the teleporter) is
    # far below it, and acting on the expected distance takes fewer steps than acting on MAD.
    check = mad.teleport_check(data_episodes=300, episodes=300, seed=1)
    assert check["true_mad"] == check["estimated_mad"] == 4.0
    assert abs(check["estimated_expected"] - check["true_expected"]) < 0.1 * check["true_expected"]
    assert check["true_expected"] > check["true_mad"] + 5
    assert check["expected_policy_steps"] < check["mad_policy_steps"]
    with pytest.raises(ValueError, match="at least one episode"):
        mad.teleport_check(data_episodes=0)
    with pytest.raises(ValueError, match="100000 allowed"):
        mad.teleport_check(episodes=10**6)
