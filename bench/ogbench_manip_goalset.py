"""Probes that separate φ, ρ and the planner on OGBench's cube datasets (issue 32).

OGBench scores a cube task by the cubes alone (each within 4 cm of its target), while
the goal observation it hands an agent also fixes the arm's pose. Three probes, each on
OGBench's 5 tasks with its episode length and `info["success"]`, seeded as `eval` seeds
its episodes:

* ``plan-dist-goalset``: Plan-Dist (the run's φ and ρ, the family's CEM planner) toward a
  goal *set*: the goal observation and the ``--goals`` dataset states whose cubes lie
  nearest the goal's, all within ``--tolerance`` (observation units: OGBench scales
  positions by 10, so 0.2 is 2 cm); d̂ to the nearest of them is the score, so no arm pose
  is asked for.
* ``simulator-goalset``: Algorithm 1 (N = 20, H = 5, ρ's candidate grid) through the env's
  own step (`EnvSnapshot`) toward the same set: φ alone, with a perfect model.
* ``gcbc-subgoals`` (with ``--gcbc``): the GCBC run's policy conditioned on the graph
  planner's subgoal (a dataset state; edges to the 8 nearest of 4096 waypoints, no detour
  allowance, and ``--speed-limit`` when given) in place of the goal, beside ``gcbc-goal``,
  the same policy toward the goal.
* ``simulator-subgoals``: Algorithm 1 through the env's own step toward the same graph's
  subgoals: whether the graph's route can be walked with a perfect model.
* ``plan-dist-subgoals`` (with ``--local``): Plan-Dist (the family's CEM planner) of a
  second run, ``--local``, toward the same graph's subgoals: the graph over this run's φ
  routes, and another φ with its own ρ makes the local moves (a φ trained for local order,
  as ``bench/ogbench_manip_track.py`` measures it, need not separate far states).
* ``phi-pairs`` (no env): on the validation file, the median d̂, in steps of d̂ (the median
  over consecutive states), between states whose effectors lie within 3 cm with both
  grippers open and whose first cube lies ≥ 10 cm apart (and, beside it, states whose
  cube lies within 5 mm and effectors ≥ 10 cm apart), among 400 000 random pairs.

Each probe writes ``OUT/PROBE.jsonl`` (one row per episode: success, length, the cubes'
distance to their targets at the start and the least reached) and ``OUT/summary.json``.
An existing ``OUT`` is refused. Not part of mad's build or tests; needs the manipulation
family's packages (``pip install --no-deps ogbench==1.2.2`` and ``mujoco``).

    python bench/ogbench_manip_goalset.py --model runs/manip/cs-s0 \\
        --data data/cube-single-play-s0.npz --gcbc runs/manip/cs-gcbcg-s0 --out runs/manip/cs-s0/goalset
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

# OGBench's cube observation (manipspace/envs/cube_env.py, compute_observation): 19
# proprioceptive values, then per cube its position (3), quaternion (4) and yaw (cos, sin).
PROPRIO = 19
PER_CUBE = 9
GRAPH = {"graph": {"edges": {"kind": "nearest", "k": 8}, "n_waypoints": 4096, "detour": 0.0}}


def cube_positions(obs: np.ndarray, n_cubes: int) -> np.ndarray:
    """``[..., n_cubes, 3]``: each cube's scaled position."""
    idx = [PROPRIO + PER_CUBE * i + j for i in range(n_cubes) for j in range(3)]
    return obs[..., idx].reshape(*obs.shape[:-1], n_cubes, 3)


def goal_set(goal: np.ndarray, observations: np.ndarray, cubes: np.ndarray, n_cubes: int,
             k: int, tolerance: float) -> np.ndarray:
    """The goal and the ``k`` dataset states whose cubes lie nearest the goal's (the worst
    cube's distance), each cube within ``tolerance``."""
    worst = np.linalg.norm(cubes - cube_positions(goal, n_cubes), axis=-1).max(axis=-1)
    near = np.flatnonzero(worst <= tolerance)
    near = near[np.argsort(worst[near], kind="stable")[:k]]
    return np.concatenate([goal[None], observations[near]]).astype(np.float32)


def step_episode(env, act, gap, ob) -> tuple[bool, int, float]:
    """Step ``env`` from its observation ``ob`` by ``act(obs) -> action`` until OGBench's
    success or the episode's end: whether it succeeded, the steps taken, and the least
    ``gap(obs)`` (the cubes' distance to their goal) on the way."""
    least, success = gap(ob), False
    for steps in range(1, env.spec.max_episode_steps + 1):
        ob, _, terminated, truncated, info = env.step(np.asarray(act(np.asarray(ob, np.float32)), np.float32))
        least = min(least, gap(ob))
        if info["success"]:
            success = True
            break
        if terminated or truncated:
            break
    return success, steps, least


def open_cube_run(model: str, out: str) -> tuple[Path, Path, dict]:
    """The new output folder ``out``, the run ``model`` and its ``train.json`` record, for
    a probe of the cube datasets: an existing ``out`` is refused, and so is a run trained on
    another family's data."""
    from mad.ogbench.train import read_run

    out = Path(out)
    if out.exists():
        raise SystemExit(f"{out} exists; give a new folder")
    run = Path(model)
    record = read_run(run)
    if not record["dataset"].startswith("cube-"):
        raise SystemExit(f"{run} was trained on {record['dataset']}; the cube probes read the cube datasets' layout")
    return out, run, record


def load_models(run: Path, record: dict):
    """The run's φ and ρ, and ρ's candidate actions (the simulator probe's grid)."""
    from mad.models import Embedding, LatentDynamics

    phi = Embedding.load(run / record["phi"]["dir"])
    rho = LatentDynamics.load(run / record["rho"]["dir"])
    return phi, rho, np.array(rho.spec["action_input"]["candidates"], dtype=np.float32)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--model", required=True, help="a Plan-Dist run of `python -m mad.ogbench train`")
    p.add_argument("--data", required=True, help="the dataset file the run was trained on")
    p.add_argument("--gcbc", help="a GCBC run (`train --method gcbc`) for the subgoal probe")
    p.add_argument("--local", help="a second Plan-Dist run whose φ and ρ reach the subgoals (plan-dist-subgoals)")
    p.add_argument("--out", required=True, help="a new folder for the probes' rows")
    p.add_argument("--probes", default="plan-dist-goalset,simulator-goalset,gcbc-subgoals,gcbc-goal")
    p.add_argument("--speed-limit", type=float, help="the graph's planner.graph.speed_limit (slack ≥ 1)")
    p.add_argument("--episodes", type=int, default=10, help="episodes per task (simulator: 4)")
    p.add_argument("--simulator-episodes", type=int, default=4)
    p.add_argument("--goals", type=int, default=64, help="dataset states in each goal set")
    p.add_argument("--tolerance", type=float, default=0.2, help="cube distance of a goal-set state")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()

    from mad.gcsl import GCSL
    from mad.models import PlanDist
    from mad.ogbench.datasets import load, val_path
    from mad.ogbench.evaluation import _episode_seed, reset_episode
    from mad.ogbench.families import family_of
    from mad.ogbench.planning import EnvSnapshot, SimulatorPlanDist
    from mad.ogbench.train import read_run

    probes = args.probes.split(",")
    known = {"plan-dist-goalset", "simulator-goalset", "gcbc-subgoals", "gcbc-goal", "simulator-subgoals",
             "plan-dist-subgoals", "phi-pairs"}
    if not probes or not set(probes) <= known:
        raise SystemExit(f"--probes must name some of {', '.join(sorted(known))}, got {args.probes!r}")
    if "plan-dist-subgoals" in probes and args.local is None:
        raise SystemExit("plan-dist-subgoals needs --local, the Plan-Dist run that reaches the subgoals")
    if any(pr.startswith("gcbc") for pr in probes) and args.gcbc is None:
        raise SystemExit("the gcbc probes need --gcbc, a GCBC run; or leave them out of --probes")
    for flag, v in (("--episodes", args.episodes), ("--simulator-episodes", args.simulator_episodes),
                    ("--goals", args.goals)):
        if v < 1:
            raise SystemExit(f"{flag} must be at least 1, got {v}")
    if not (args.tolerance > 0 and np.isfinite(args.tolerance)):
        raise SystemExit(f"--tolerance must be a positive distance, got {args.tolerance}")
    graph_settings = {"graph": {**GRAPH["graph"], **({"speed_limit": args.speed_limit}
                                                     if args.speed_limit is not None else {})}}
    out, run, record = open_cube_run(args.model, args.out)
    dataset = record["dataset"]
    family = family_of(dataset)
    local = None
    if "plan-dist-subgoals" in probes:
        local_run = Path(args.local)
        local_record = read_run(local_run)
        if local_record["env_id"] != record["env_id"]:
            raise SystemExit(f"--local {local_run} was trained on {local_record['dataset']}, not {dataset}")
        local = PlanDist(*load_models(local_run, local_record)[:2], family.planner, None, family.horizon,
                         seed=args.seed)
    env = family.make_env(family.env_name(dataset))
    data = load(Path(args.data), dataset)
    observations = np.asarray(data.observations, np.float32)
    n_cubes = (observations.shape[1] - PROPRIO) // PER_CUBE
    if n_cubes < 1 or PROPRIO + PER_CUBE * n_cubes != observations.shape[1]:
        raise SystemExit(f"{args.data}: {observations.shape[1]}-wide states are not a cube env's")
    cubes = cube_positions(observations, n_cubes)
    phi, rho, candidates = load_models(run, record)
    out.mkdir(parents=True)
    summary = {"model": str(run), "local": args.local, "dataset": dataset, "goals": args.goals, "tolerance": args.tolerance,
               "seed": args.seed, "graph": graph_settings["graph"], "probes": {}}
    graph = None
    if {"gcbc-subgoals", "simulator-subgoals", "plan-dist-subgoals"} & set(probes):
        graph = PlanDist(phi, rho, "graph-cem", None, 5, seed=args.seed, data=data, settings=graph_settings)

    def subgoal(o, goal):
        """The graph's subgoal from o: a dataset state, or the goal itself."""
        graph.act(o, goal)  # routes, and names the subgoal it aims at
        row = graph.subgoal
        return goal if row is None else observations[row]

    def run_probe(name: str, episodes: int, make_actor) -> None:
        rows = []
        with open(out / f"{name}.jsonl", "w") as log:
            for task in range(1, 6):
                for i in range(episodes):
                    s = _episode_seed(args.seed, task, i)
                    ob, info = reset_episode(env, s, dict(task_id=task))
                    goal = np.asarray(info["goal"], np.float32)
                    act = make_actor(goal, s)
                    target = cube_positions(goal, n_cubes)
                    gap = lambda o: float(np.linalg.norm(cube_positions(np.asarray(o), n_cubes) - target, axis=-1).max())
                    start, t0 = gap(ob), time.perf_counter()
                    success, steps, least = step_episode(env, act, gap, ob)
                    row = {"task": task, "episode": i, "success": success, "length": steps,
                           "cube_gap_start": round(start, 4), "cube_gap_least": round(least, 4),
                           "wall_s": round(time.perf_counter() - t0, 2)}
                    rows.append(row)
                    log.write(json.dumps(row) + "\n")
                    log.flush()
        per_task = [100.0 * float(np.mean([r["success"] for r in rows if r["task"] == k])) for k in range(1, 6)]
        moved = float(np.mean([r["cube_gap_least"] < r["cube_gap_start"] - 0.1 for r in rows]))
        summary["probes"][name] = {"success": float(np.mean(per_task)), "tasks": per_task,
                                   "episodes_per_task": episodes, "cube_moved_fraction": moved}
        print(f"{name}: {np.mean(per_task):.1f}% (tasks {per_task}); cube moved ≥ 1 cm in {100 * moved:.0f}% of episodes",
              flush=True)

    if "phi-pairs" in probes:
        val = np.asarray(load(val_path(Path(args.data)), dataset).observations, np.float32)
        rng = np.random.default_rng(args.seed)
        i, j = rng.integers(len(val), size=(2, 400_000))
        eff = np.linalg.norm(val[i, 12:15] - val[j, 12:15], axis=1)  # effector position (scaled)
        first_cube = cube_positions(val, n_cubes)[:, 0]
        cube = np.linalg.norm(first_cube[i] - first_cube[j], axis=1)
        open_ = (val[i, 17] < 0.5) & (val[j, 17] < 0.5)  # gripper opening (scaled by 3)
        n = min(20_000, len(val) - 1)
        step = float(np.median(phi.distance(val[:n], val[1:n + 1])))
        pairs = {"cube moved, arm alike": np.flatnonzero((eff < 0.3) & open_ & (cube > 1.0)),
                 "arm moved, cube alike": np.flatnonzero((cube < 0.05) & (eff > 1.0))}
        figures = {"step": step}
        for name, idx in pairs.items():
            d = phi.distance(val[i[idx]], val[j[idx]]) if len(idx) else np.array([np.nan])
            figures[name] = {"pairs": int(len(idx)), "median_d": float(np.median(d)),
                             "median_steps": float(np.median(d) / step)}
        summary["probes"]["phi-pairs"] = figures
        print("phi-pairs:", json.dumps(figures), flush=True)
    if "plan-dist-goalset" in probes:
        planner = PlanDist(phi, rho, family.planner, None, family.horizon, seed=args.seed)

        def plan_dist(goal, s):
            goals = goal_set(goal, observations, cubes, n_cubes, args.goals, args.tolerance)
            planner.reseed(s)
            return lambda o: planner.act(o, goals)

        run_probe("plan-dist-goalset", args.episodes, plan_dist)
    if "simulator-goalset" in probes:
        def simulator(goal, s):
            goals = goal_set(goal, observations, cubes, n_cubes, args.goals, args.tolerance)
            sim = SimulatorPlanDist(phi, env, candidates, 20, 5, s, EnvSnapshot(env))
            return lambda o: sim.act(o, goals)

        run_probe("simulator-goalset", args.simulator_episodes, simulator)
    if "simulator-subgoals" in probes:
        def simulator_to_subgoals(goal, s):
            graph.reseed(s)
            sim = SimulatorPlanDist(phi, env, candidates, 20, 5, s, EnvSnapshot(env))
            return lambda o: sim.act(o, subgoal(o, goal))

        run_probe("simulator-subgoals", args.simulator_episodes, simulator_to_subgoals)
    if local is not None:
        def plan_dist_to_subgoals(goal, s):
            graph.reseed(s)
            local.reseed(s)
            return lambda o: local.act(o, subgoal(o, goal))

        run_probe("plan-dist-subgoals", args.episodes, plan_dist_to_subgoals)
    if args.gcbc is not None and ({"gcbc-subgoals", "gcbc-goal"} & set(probes)):
        gcbc_run = Path(args.gcbc)
        policy = GCSL.load(gcbc_run / read_run(gcbc_run)["gcbc"]["dir"], acting="greedy", seed=args.seed)
        if "gcbc-goal" in probes:
            def to_goal(goal, s):
                policy.start(goal)
                return policy.act

            run_probe("gcbc-goal", args.episodes, to_goal)
        if "gcbc-subgoals" in probes:
            def to_subgoals(goal, s):
                graph.reseed(s)

                def act(o):
                    policy.start(subgoal(o, goal))
                    return policy.act(o)

                return act

            run_probe("gcbc-subgoals", args.episodes, to_subgoals)
    if graph is not None:
        summary["graph_stats"] = graph.graph_stats
    tmp = out / "summary.json.tmp"
    tmp.write_text(json.dumps(summary, indent=2) + "\n")
    tmp.replace(out / "summary.json")


if __name__ == "__main__":
    main()
