"""Plan-Dist over the dataset's own trajectories, stitched where the cubes lie alike: a
probe of the long horizon on OGBench's cube datasets.

The graph planner of ``planner::graph`` joins farthest-point waypoints by φ's d̂, which
needs a φ that keeps far states apart; the φ that moves the arm through a grasp (the
paper's objective on pairs ≤ 16 steps apart, stop 40) does not, so its nearest waypoints
differ by centimetres of cube. This probe asks only what φ is good at:

* **Nodes** are every ``--every``-th row of each training trajectory; consecutive nodes of
  one trajectory are joined by a *temporal* edge of that many steps (the data walked it).
* **Cross-links** join a node to up to ``--k`` nodes of other trajectories whose cubes lie
  within ``--cube-radius`` of its own (positions ×10 m, all cubes together), those whose
  arm is nearest at the data's pace: the most steps any arm dimension needs at the 99th
  percentile of its per-step change, at most ``--arm-pace``. A link costs
  max(1, d̂ in steps, arm pace). The data never moves a cube without the arm, so the arm
  is free to move while the cube rests; the cube's own position is what must match.
* **The goal** attaches to up to 64 nodes whose cubes lie within the radius of its cubes
  (by arm pace), at the same cost; Dijkstra from it over the reversed edges gives every
  node's steps to go.
* **Each decision** attaches the state to up to 64 nodes in the same way (the 16 nearest
  by cube position when none lies within the radius), takes the cheapest route, and hands
  Plan-Dist (the run's φ, ρ and planner; or, with ``--local simulator-cem``, CEM over φ
  through the env's own step, which separates φ from ρ) a subgoal: the data's own row ``--lead`` steps on
  when the route's next hop is temporal, the linked node's row when it is a cross-link,
  the goal when the next hop is the goal, when the cubes already lie within the radius of
  the goal's, or when no route exists.
* **``--route commit``** holds to the route it chose instead of re-attaching every step:
  it walks to the attached (or linked) node's row until the arm lies within ``--reach``
  steps of it (or ``--wait`` decisions have passed), then tracks
  the data's trajectory row by row, one row per decision with its goal ``--lead`` rows on
  (as stop 40's track probe follows a grasp), up to the row where the route leaves by a
  link or reaches the goal. It plans again only when the route is lost: the cubes more than
  ``--lost-radius`` from the walked-to or tracked row's, or the arm, tracking, more than
  ``--arm-pace`` steps from it.
* **What moves along the committed route** (stop 42): ``--walk-to arm`` walks toward the
  node's arm with the cubes where they lie now, so that d̂ does not pull the cubes toward
  the node's a centimetre off; ``--walk-to stones`` walks by stepping stones within φ's
  short range: each decision aims at the data row, among the 512 whose arms lie nearest
  and within ``--stone`` steps of the current arm (at the data's pace), whose arm is
  nearest the node's, with the cubes where they lie now (the node's arm itself once it is
  that near); ``--track-with hinted`` hands CEM the H actions the data recorded from the
  tracked row as a hint (``PlanDist.act(..., hints=)``: one draw of its
  first iteration, scored through ρ like the others), and ``--track-with data`` replays the
  data's recorded action itself, a diagnostic of the route with a controller that
  repeats the data (not Plan-Dist). ``hints_taken`` counts the tracked decisions whose
  action is the hint's first: those where the hint scored best of the decision's draws with
  ``--planner-settings '{"cem": {"act_on_best": true}}'`` (or one refit and one elite); CEM
  acting on its refitted mean seldom equals any one draw, and the count then means little.
* **What a decision chooses among** (stop 43): ``--draws data`` makes every Plan-Dist
  decision Algorithm 1 over the data's own motions: its candidates are the H actions the
  data recorded after the rows whose arms lie nearest the current arm (at the data's
  pace, one row per trajectory, ``population − 1`` of them beside the warm-started plan;
  while tracking, the tracked row's own continuation first), scored through ρ by d̂ to the
  subgoal, and the best one's first action taken (CEM with one iteration, one elite and
  ``act_on_best``, unless ``--planner-settings`` says otherwise). ρ predicts the data's
  motions well and CEM's random draws badly (stop 39's probe), and no refit drifts from
  them.

This reads the cube datasets' layout (cube positions, the arm's dimensions), so it is a
probe beside the library's env-agnostic graph planner, not a planner of its own. Settings
and what they measured: ``docs/results/ogbench-manip/README.md`` (stop 41).

    python bench/ogbench_manip_stitch.py --model RUNS/cs-paper-w16-s0 --data DATA/cube-single-play-s0.npz \\
        --out OUT [--episodes 10 --seed 0]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from ogbench_manip_goalset import PER_CUBE, PROPRIO, cube_positions, load_models, open_cube_run, step_episode

#: The joint velocities of a cube observation, left out of the arm's pace (they jump with
#: every action; stop 40's control distance leaves them out too).
JOINT_VELOCITIES = slice(6, 12)
#: Transitions sampled for the data's per-step pace and φ's one step.
PACE_SAMPLE = 20_000
#: The nodes a state or the goal attaches to at most, and the fallback's count.
ATTACH, FALLBACK = 64, 16
#: ``--walk-to stones``: the rows with the nearest arms a stone is chosen among.
STONES = 512
#: ``--draws data``: the rows with the nearest arms the candidate motions are taken from.
DRAW_POOL = 2048
#: ``--draws data``: CEM's settings unless ``--planner-settings`` gives them (the best of
#: one round of the data's sequences, as Algorithm 1 takes the best of its N).
DATA_DRAWS = {"cem": {"iterations": 1, "elites": 1, "act_on_best": True}}
#: Bounds on the settings that size allocations.
MAX_K, MAX_EVERY, MAX_LEAD = 256, 1000, 1000


def arm_pace(obs: np.ndarray, ends: np.ndarray, phi, rng: np.random.Generator):
    """The arm at the data's pace: ``scaled(x)``, the arm's dimensions of states ``x`` (the
    joint velocities left out) standardized over ``obs``; ``pace``, each one's 99th
    percentile change over one transition; the transitions sampled for it (their first
    rows, inside a trajectory; ``ends`` holds each trajectory's last row); and φ's median
    d̂ over them, its one step."""
    arm = np.r_[0:JOINT_VELOCITIES.start, JOINT_VELOCITIES.stop:PROPRIO]
    mean, std = obs[:, arm].mean(0), obs[:, arm].std(0) + 1e-6
    scaled = lambda x: (np.atleast_2d(x)[:, arm] - mean) / std
    i = rng.integers(0, len(obs) - 1, PACE_SAMPLE)
    i = i[np.searchsorted(ends, i) == np.searchsorted(ends, i + 1)]  # transitions inside a trajectory
    change = np.abs(scaled(obs[i + 1]) - scaled(obs[i]))
    pace = np.array([np.percentile(c[c > 1e-6], 99) if (c > 1e-6).any() else 1e-6 for c in change.T])
    return scaled, pace, i, float(np.median(phi.distance(obs[i], obs[i + 1])))


def one_per_trajectory(near: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """The rows ``near`` (nearest first) with only each trajectory's first kept."""
    _, once = np.unique(np.searchsorted(ends, near), return_index=True)
    return near[np.sort(once)]


def recorded_after(actions: np.ndarray, ends: np.ndarray, rows, horizon: int) -> np.ndarray:
    """``[len(rows), horizon, dim]``: the ``horizon`` actions recorded from each row on, the
    trajectory's last recorded action (its last row's predecessor's) repeated past it."""
    rows = np.atleast_1d(np.asarray(rows, np.int64))
    last = ends[np.searchsorted(ends, rows)] - 1
    return actions[np.minimum(rows[:, None] + np.arange(horizon), last[:, None])]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--model", required=True, help="a Plan-Dist run of `python -m mad.ogbench train` on a cube dataset")
    p.add_argument("--data", required=True, help="the dataset file the run was trained on")
    p.add_argument("--out", required=True, help="a new folder for the rows and the summary")
    p.add_argument("--every", type=int, default=10, help="rows between nodes of a trajectory")
    p.add_argument("--k", type=int, default=8, help="cross-links per node")
    p.add_argument("--cube-radius", type=float, default=0.1, help="cube positions that count as alike (×10 m)")
    p.add_argument("--arm-pace", type=float, default=30.0, help="a cross-link's most steps of arm motion")
    p.add_argument("--lead", type=int, default=5, help="steps ahead on a temporal edge")
    p.add_argument("--episodes", type=int, default=10, help="episodes per task")
    p.add_argument("--tasks", default="1,2,3,4,5")
    p.add_argument("--seed", type=int, default=0, help="the episodes' and the planner's seed")
    p.add_argument("--route", choices=("replan", "commit"), default="replan",
                   help="re-attach and take the cheapest route every step, or hold to the route chosen "
                        "until it is lost (see the module's notes)")
    p.add_argument("--reach", type=float, default=3.0, help="commit: arm steps that count as at a node")
    p.add_argument("--wait", type=int, default=30, help="commit: the most decisions spent walking to a node")
    p.add_argument("--lost-radius", type=float, default=0.4,
                   help="commit: the cubes' distance from the tracked row's that counts as lost (×10 m)")
    p.add_argument("--local", choices=("plan-dist", "simulator-cem"), default="plan-dist",
                   help="what reaches the subgoals: Plan-Dist through ρ, or CEM over φ through the env's own step "
                        "(SimulatorCEM, H 5: φ alone, with a perfect model)")
    p.add_argument("--planner-settings", default=None,
                   help="a JSON dict of the family's planner's settings to override (PlanDist's settings=, "
                        "e.g. '{\"cem\": {\"elites\": 1}}')")
    p.add_argument("--walk-to", choices=("row", "arm", "stones"), default="row",
                   help="commit: the walk's subgoal: the node's row; its arm with the cubes where they lie now "
                        "(no pull on the cubes toward the row's, a centimetre off); or stepping stones, the data's "
                        "arm poses within --stone steps, each nearest the node's, with the cubes where they lie")
    p.add_argument("--stone", type=float, default=8.0, help="--walk-to stones: arm steps to the next stone at most")
    p.add_argument("--track-with", choices=("local", "hinted", "data"), default="local",
                   help="commit: what moves along a tracked trajectory: the --local controller toward the row "
                        "--lead on; the same Plan-Dist with the H actions the data recorded from the tracked "
                        "row handed to CEM as a hint; or the data's own recorded action at the tracked row (a "
                        "diagnostic of the route with a controller that repeats the data, not Plan-Dist)")
    p.add_argument("--draws", choices=("random", "data"), default="random",
                   help="what a Plan-Dist decision chooses among: CEM's own draws; or the action sequences the "
                        "data recorded after the rows whose arms lie nearest (one per trajectory), scored through "
                        "ρ, the best taken (Algorithm 1 over the data's motions; see the module's notes)")
    args = p.parse_args()
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra
    from scipy.spatial import cKDTree

    from mad.models import PlanDist
    from mad.ogbench.datasets import load
    from mad.ogbench.evaluation import _episode_seed, reset_episode
    from mad.ogbench.families import family_of
    from mad.ogbench.planning import EnvSnapshot, SimulatorCEM

    for flag, value, top in (("--every", args.every, MAX_EVERY), ("--k", args.k, MAX_K),
                             ("--lead", args.lead, MAX_LEAD), ("--episodes", args.episodes, 10_000),
                             ("--wait", args.wait, MAX_LEAD)):
        if not 1 <= value <= top:
            raise SystemExit(f"{flag} must be in 1..{top}, got {value}")
    for flag, value in (("--cube-radius", args.cube_radius), ("--arm-pace", args.arm_pace),
                        ("--reach", args.reach), ("--lost-radius", args.lost_radius), ("--stone", args.stone)):
        if not (np.isfinite(value) and value > 0):
            raise SystemExit(f"{flag} must be a positive number, got {value}")
    if args.track_with != "local" and args.route != "commit":
        raise SystemExit(f"--track-with {args.track_with} tracks a committed route; give --route commit")
    if args.walk_to != "row" and args.route != "commit":
        raise SystemExit(f"--walk-to {args.walk_to} walks a committed route; give --route commit")
    if args.track_with == "hinted" and args.local != "plan-dist":
        raise SystemExit("--track-with hinted hands CEM through ρ its hints; give --local plan-dist")
    if args.draws == "data" and args.local != "plan-dist":
        raise SystemExit("--draws data hands CEM through ρ the data's sequences; give --local plan-dist")
    try:
        tasks = [int(t) for t in args.tasks.split(",")]
    except ValueError:
        raise SystemExit(f"--tasks must list task numbers 1..5, got {args.tasks!r}") from None
    if not tasks or not set(tasks) <= {1, 2, 3, 4, 5}:
        raise SystemExit(f"--tasks must list task numbers 1..5, got {args.tasks!r}")
    out, run, record = open_cube_run(args.model, args.out)
    family = family_of(record["dataset"])
    data = load(Path(args.data), record["dataset"])
    obs = np.asarray(data.observations, np.float32)
    recorded = np.asarray(data.actions, np.float32)
    n_cubes = (obs.shape[1] - PROPRIO) // PER_CUBE
    if n_cubes < 1 or PROPRIO + PER_CUBE * n_cubes != obs.shape[1]:
        raise SystemExit(f"{args.data}: {obs.shape[1]}-wide states are not a cube env's")
    phi, rho, _ = load_models(run, record)
    env = family.make_env(family.env_name(record["dataset"]))
    t0 = time.perf_counter()

    ends = np.asarray(data.ends, np.int64) - 1  # each trajectory's last row
    starts = np.r_[0, ends[:-1] + 1]
    scaled, pace, i, step = arm_pace(obs, ends, phi, np.random.default_rng(args.seed))
    arm_steps = lambda a, b: (np.abs(np.atleast_2d(a) - np.atleast_2d(b)) / pace).max(-1)
    # The arm steps one transition of the data moves at the median (the pace is its 99th
    # percentile, so a walk of s arm steps takes the data about s / this transitions).
    data_pace = float(np.median(arm_steps(scaled(obs[i]), scaled(obs[i + 1]))))

    per_trajectory = [np.arange(s, e + 1, args.every) for s, e in zip(starts, ends)]
    nodes = np.concatenate(per_trajectory)
    trajectory = np.repeat(np.arange(len(per_trajectory)), [len(r) for r in per_trajectory])
    n = len(nodes)
    arms = scaled(obs[nodes])
    codes = phi.encode(obs[nodes])
    cube_of = lambda x: cube_positions(np.atleast_2d(x), n_cubes).reshape(len(np.atleast_2d(x)), -1)
    cubes = cube_of(obs[nodes])
    cubes_at = lambda row: cube_of(obs[row])[0]
    tree = cKDTree(cubes)
    if args.walk_to == "stones" or args.draws == "data":
        # Every row's arm in steps of the data's pace: the max-norm is arm_steps.
        arm_tree = cKDTree(scaled(obs) / pace)
    cost = lambda code, arm_row, to: np.maximum(np.maximum(1.0, np.abs(codes[to] - code).sum(-1) / step),
                                                arm_steps(arm_row, arms[to]))
    rows, cols = [], []
    for u, near in enumerate(tree.query_ball_point(cubes, args.cube_radius)):
        near = np.asarray(near, np.int64)
        near = near[trajectory[near] != trajectory[u]]
        if len(near):
            s = arm_steps(arms[u], arms[near])
            order = np.argsort(s, kind="stable")[:args.k]
            keep = near[order][s[order] <= args.arm_pace]
            rows.extend([u] * len(keep))
            cols.extend(keep.tolist())
    rows, cols = np.asarray(rows, np.int64), np.asarray(cols, np.int64)
    link_cost = cost(codes[rows], arms[rows], cols) if len(rows) else np.zeros(0)
    temporal = np.flatnonzero(trajectory[:-1] == trajectory[1:])
    edge_from = np.r_[rows, temporal]
    edge_to = np.r_[cols, temporal + 1]
    edge_cost = np.r_[link_cost, np.full(len(temporal), float(args.every))]
    build_s = time.perf_counter() - t0
    print(f"graph: {n} nodes, {len(rows)} cross-links, {len(temporal)} temporal edges, φ step {step:.3f}, "
          f"arm steps per transition {data_pace:.2f} (median), built in {build_s:.0f} s", flush=True)

    try:
        settings = None if args.planner_settings is None else json.loads(args.planner_settings)
    except json.JSONDecodeError as e:
        raise SystemExit(f"--planner-settings is not JSON: {e}") from None
    if args.draws == "data":
        given = {} if settings is None else settings
        # Settings that are not a dict (or a "cem" that is not) pass on as given, for
        # PlanDist to refuse by name.
        if isinstance(given, dict) and isinstance(given.get("cem", {}), dict):
            settings = {**given, "cem": {**DATA_DRAWS["cem"], **given.get("cem", {})}}
    try:
        planner = PlanDist(phi, rho, family.planner, None, family.horizon, seed=args.seed, settings=settings)
    except ValueError as e:
        raise SystemExit(f"--planner-settings: {e}") from None
    horizon = planner.config["horizon"]
    room = planner.config["cem"]["population"] - 1 - planner.config["cem"]["guide"]

    def data_draws(o, first=None):
        """``[k, H, dim]``: the actions the data recorded after the rows whose arms lie
        nearest o's, one row per trajectory (``first``, a row's own continuation, ahead)."""
        _, near = arm_tree.query(scaled(o)[0] / pace, k=DRAW_POOL, p=np.inf)
        near = one_per_trajectory(near[near < len(obs)], ends)
        if first is not None:
            near = np.r_[first, near[np.searchsorted(ends, near) != np.searchsorted(ends, first)]]
        return recorded_after(recorded, ends, near[:room], horizon)
    low, high = np.asarray(env.action_space.low, np.float32), np.asarray(env.action_space.high, np.float32)
    out.mkdir(parents=True)
    results = []
    with open(out / "rows.jsonl", "w") as log:
        for task in tasks:
            for episode in range(args.episodes):
                seed = _episode_seed(args.seed, task, episode)
                ob, info = reset_episode(env, seed, dict(task_id=task))
                goal = np.asarray(info["goal"], np.float32)
                goal_code, goal_arm, goal_cubes = phi.encode(goal[None])[0], scaled(goal)[0], cube_of(goal)[0]
                attached = np.asarray(tree.query_ball_point(goal_cubes, args.cube_radius), np.int64)
                attached = attached[np.argsort(arm_steps(goal_arm, arms[attached]), kind="stable")[:ATTACH]]
                to_goal = cost(goal_code, goal_arm, attached) if len(attached) else np.zeros(0)
                # Reversed edges, the goal as node n: Dijkstra from it gives each node's steps to go.
                graph = csr_matrix((np.r_[edge_cost, to_goal], (np.r_[edge_to, np.full(len(attached), n)],
                                                                 np.r_[edge_from, attached])), shape=(n + 1, n + 1))
                to_go, hop = dijkstra(graph, directed=True, indices=n, return_predecessors=True)
                to_go, hop = to_go[:n], hop[:n]
                if args.local == "simulator-cem":
                    sim = SimulatorCEM(phi, env.action_space.low, env.action_space.high, EnvSnapshot(env), 5, seed)
                    act = sim.act
                else:
                    planner.reseed(seed)
                    if args.draws == "data":
                        act = lambda o, g, hints=None, first=None: planner.act(o, g, hints=data_draws(o, first))
                    else:
                        act = planner.act
                gap = lambda o: float(np.linalg.norm((cube_of(o)[0] - goal_cubes).reshape(-1, 3), axis=-1).max())
                counts = dict.fromkeys(("goal", "temporal", "link", "no_route", "walk", "track", "attached",
                                        "off_data", "reached", "timed_out", "lost_walking", "lost_cubes",
                                        "lost_arm", "hint_taken", "stones", "walk_arm_steps"), 0)

                def route_from(o):
                    """The node o attaches to on its cheapest route, or None where the cubes already
                    lie at the goal's or no route exists (then the goal is the subgoal)."""
                    here_cubes, here_arm = cube_of(o)[0], scaled(o)[0]
                    if np.linalg.norm(here_cubes - goal_cubes) <= args.cube_radius:
                        counts["goal"] += 1
                        return None
                    near = np.asarray(tree.query_ball_point(here_cubes, args.cube_radius), np.int64)
                    counts["attached"] += 1
                    if len(near) == 0:  # the cubes lie where no trajectory took them
                        counts["off_data"] += 1
                        near = np.asarray(tree.query(here_cubes, k=FALLBACK)[1], np.int64)
                    near = near[np.argsort(arm_steps(here_arm, arms[near]), kind="stable")[:ATTACH]]
                    through = cost(phi.encode(o[None])[0], here_arm, near) + to_go[near]
                    if not np.isfinite(through).any():
                        counts["no_route"] += 1
                        return None
                    return near[int(np.argmin(through))]

                def replan(o):
                    """Re-attach every step: the route's next hop from o's node."""
                    w = route_from(o)
                    if w is None:
                        return act(o, goal)
                    nxt = hop[w]
                    if nxt == n:
                        counts["goal"] += 1
                        subgoal = goal
                    elif nxt == w + 1 and trajectory[nxt] == trajectory[w]:
                        subgoal = obs[min(nodes[w] + args.lead, ends[trajectory[w]])]
                        counts["temporal"] += 1
                    else:
                        subgoal = obs[nodes[nxt]]
                        counts["link"] += 1
                    return act(o, subgoal)

                held = {}  # the committed route: the node walked to, the row tracked, the exit

                def hold_from(w):
                    """Commit to the route from node w: walk to its row, then track its trajectory
                    to the node where the route leaves it (by a link, or to the goal)."""
                    x = w
                    while hop[x] == x + 1 < n and trajectory[x + 1] == trajectory[x]:
                        x += 1
                    held.update(node=w, row=int(nodes[w]), exit=int(nodes[x]), next=int(hop[x]), walking=True,
                                waited=0)

                def commit(o):
                    """Hold to the route chosen until it is lost or ends."""
                    here_cubes, here_arm = cube_of(o)[0], scaled(o)[0]
                    if held:
                        row = held["row"]
                        apart = float(np.linalg.norm(here_cubes - cubes_at(row)))
                        lag = float(arm_steps(here_arm, scaled(obs[row])[0])[0])
                        if apart > args.lost_radius:
                            # The cubes left the route (the arm knocked them walking, or the
                            # grasp the data made failed): plan again from where they lie.
                            counts["lost_walking" if held["walking"] else "lost_cubes"] += 1
                            held.clear()
                        elif held["walking"]:
                            # At the node, or out of patience: track the data from here on (a
                            # tracked row the arm has not reached is lost below soon enough).
                            if lag <= args.reach or held["waited"] >= args.wait:
                                counts["reached" if lag <= args.reach else "timed_out"] += 1
                                held["walking"] = False
                        elif lag > args.arm_pace:
                            counts["lost_arm"] += 1
                            held.clear()
                    if held and not held["walking"] and held["row"] >= held["exit"]:
                        nxt = held["next"]
                        held.clear()
                        if 0 <= nxt < n:
                            hold_from(nxt)
                        elif nxt == n:
                            counts["goal"] += 1
                            return act(o, goal)
                    if not held:
                        w = route_from(o)
                        if w is None:
                            return act(o, goal)
                        hold_from(w)
                        # How far the walk to the attached node is, in arm steps at the data's pace.
                        counts["walk_arm_steps"] += float(arm_steps(here_arm, arms[w])[0])
                    if held["walking"]:
                        held["waited"] += 1
                        counts["walk"] += 1
                        target = obs[held["row"]]
                        target_arm = scaled(target)[0]
                        to_node = float(arm_steps(here_arm, target_arm)[0])
                        if args.walk_to == "stones" and to_node > args.stone:
                            apart, near = arm_tree.query(here_arm / pace, k=STONES, p=np.inf,
                                                         distance_upper_bound=args.stone)
                            near = near[np.isfinite(apart)]
                            if len(near):
                                to_target = arm_steps(scaled(obs[near]), target_arm)
                                if to_target.min() < to_node:
                                    counts["stones"] += 1
                                    target = obs[near[int(np.argmin(to_target))]]
                        if args.walk_to != "row":
                            target = np.r_[target[:PROPRIO], o[PROPRIO:]].astype(np.float32)
                        return act(o, target)
                    counts["track"] += 1
                    row = held["row"]
                    held["row"] += 1
                    if args.track_with == "data":
                        return recorded_after(recorded, ends, row, 1)[0, 0]
                    subgoal = obs[min(row + args.lead, held["exit"])]
                    if args.track_with == "hinted":
                        hint = recorded_after(recorded, ends, row, horizon)[0]
                        a = act(o, subgoal, first=row) if args.draws == "data" else act(o, subgoal, hints=hint[None])
                        # The hint's first action taken (with act_on_best: the hint scored best
                        # of the decision's draws).
                        counts["hint_taken"] += int(np.array_equal(a, np.clip(hint[0], low, high)))
                        return a
                    return act(o, subgoal)

                policy = commit if args.route == "commit" else replan

                start_gap, t1 = gap(ob), time.perf_counter()
                success, t, least = step_episode(env, policy, gap, ob)
                row = {"task": task, "episode": episode, "success": success, "length": t,
                       "cube_gap_start": round(start_gap, 3), "cube_gap_least": round(least, 3),
                       "goal_nodes": int(len(attached)), "wall_s": round(time.perf_counter() - t1, 2), **counts}
                results.append(row)
                log.write(json.dumps(row) + "\n")
                log.flush()
    per_task = [100.0 * float(np.mean([r["success"] for r in results if r["task"] == k])) for k in tasks]
    decisions = sum(r["length"] for r in results)
    summary = {"model": str(run), "data": args.data, "settings": {k: v for k, v in vars(args).items()
                                                                   if k not in ("model", "data", "out")},
               "graph": {"nodes": n, "cross_links": int(len(rows)), "temporal_edges": int(len(temporal)),
                         "build_s": round(build_s, 1), "arm_steps_per_transition": data_pace},
               "success": float(np.mean(per_task)), "tasks": dict(zip(tasks, per_task)),
               "cube_moved_fraction": float(np.mean([r["cube_gap_least"] < r["cube_gap_start"] - 0.1 for r in results])),
               "decisions": {k: sum(r[k] for r in results) / decisions for k in ("goal", "temporal", "link", "no_route",
                                                                                "walk", "track")},
               "attachments_off_data": sum(r["off_data"] for r in results) / max(1, sum(r["attached"] for r in results)),
               "per_episode": {k: sum(r[k] for r in results) / len(results)
                               for k in ("attached", "reached", "timed_out", "lost_walking", "lost_cubes", "lost_arm",
                                         "stones")},
               "hints_taken": sum(r["hint_taken"] for r in results) / max(1, sum(r["track"] for r in results)),
               "walk_arm_steps": sum(r["walk_arm_steps"] for r in results) / max(1, sum(r["attached"] for r in results))}
    tmp = out / "summary.json.tmp"
    tmp.write_text(json.dumps(summary, indent=2) + "\n")
    tmp.replace(out / "summary.json")
    print(f"success {summary['success']:.1f}% (tasks {per_task}); cube moved ≥ 1 cm in "
          f"{100 * summary['cube_moved_fraction']:.0f}% of episodes; decisions {json.dumps(summary['decisions'])}")


if __name__ == "__main__":
    main()
