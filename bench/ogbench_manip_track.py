"""Can a local planner over φ follow the data's own moves of the cube? (issue 32)

The goal-set probes (``ogbench_manip_goalset.py``) showed that Algorithm 1 over φ never
moves the cube toward a goal, even through the true simulator. That leaves two readings:
φ's short-range d̂ does not lead the arm through a grasp at all, or it does and what
fails is choosing the states to aim at. This probe separates them. It takes segments of
play data in which the arm, gripper open and at least ``--reach`` from the cube,
goes to the cube, grasps it and carries it at least ``--carry`` within ``--length``
steps; puts the env into each segment's first state (``set_state`` from the recorded
``qpos``/``qvel``), and asks a policy to follow the segment: at step t its goal is the
segment's state ``lead`` steps ahead (the segment's last state once past it), for each
lead of ``--leads`` (``end``: the last state from the first step, which is the
goal-conditioned task). The segments come from ``--episodes`` episodes recorded afresh with
OGBench's protocol (``mad.ogbench.manipspace.collect``, seed ``--data-seed``: held out from
training, and with the simulator's ``qpos``/``qvel``, which mad's dataset files do not
keep). A segment is followed when the cube ends within 4 cm (OGBench's
success radius) of where the data put it at the segment's length plus ``--slack`` steps
(``followed``), and ``reached`` when it passed within that radius at some step.

Policies (``--policies``):

* ``data``: the segment's recorded actions, open loop; the control that the env was put
  into the segment's state faithfully (it should follow nearly every segment);
* ``simulator``: Algorithm 1 through the env's own step (N = 20, H = 5, ρ's candidate
  grid; `EnvSnapshot`), φ's d̂ as the score: φ alone with a perfect model;
* ``simulator-cem``: the cross-entropy method of the ``cem`` planner through the env's own
  step (`SimulatorCEM`; H = ``--cem-horizon``, 64 draws, 8 elites, 4 refits), φ's d̂ as
  the score: φ alone with a perfect model *and Plan-Dist's search on a Box* (the grid
  above moves every axis at full scale);
* ``simulator-cem-raw``: the same search scored by the L2 distance of the standardized
  observations without the joint velocities (standardized by the recorded play): a
  control distance with no learning in it, which tells whether the search and its
  look-ahead can follow a segment at all given a distance of good local order;
* ``plan-dist``: Plan-Dist with the run's φ and ρ and the family's planner (CEM);
* ``gcbc`` (with ``--gcbc``): the GCBC run's policy toward the same goals.

Before the policies, the probe measures φ's *local order* where the planner needs it: at
each of a segment's first ``--rank-states`` states s_t, the data's own action and
``--rank-draws`` actions drawn uniformly from the Box are each stepped once through the
env (`EnvSnapshot`), and ranked by d̂ from where they land to s_{t+5}. The data's action
lands four steps from s_{t+5}, a uniform draw (a full-scale jolt on every axis, on
average) seldom nearer; ``rank_worse`` is the fraction of draws d̂ puts nearer than the
data's action (0 for a φ that orders this step as the data did, ½ for one blind to it).

Writes ``OUT/rows.jsonl`` (one row per segment, policy and lead) and ``OUT/summary.json``;
an existing ``OUT`` is refused. Not part of mad's build or tests; needs the manipulation
family's packages (``pip install --no-deps ogbench==1.2.2`` and ``mujoco``).

    python bench/ogbench_manip_track.py --model runs/manip/cs-s0 \\
        --gcbc runs/manip/cs-gcbcg-s0 --out runs/manip/cs-s0/track
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from ogbench_manip_goalset import cube_positions, load_models, open_cube_run

#: OGBench's success radius for a cube (4 cm), in the observation's units (positions ×10).
SUCCESS_RADIUS = 0.4
#: The effector's scaled position and the gripper's opening in a cube observation
#: (manipspace/envs/cube_env.py, compute_observation).
EFFECTOR = slice(12, 15)
GRIPPER_OPENING = 17


def segments(obs: np.ndarray, terminals: np.ndarray, length: int, reach: float, carry: float,
             n: int, rng) -> np.ndarray:
    """Up to ``n`` start rows r, drawn without replacement, of segments r..r+length inside
    one trajectory whose gripper is open at r, whose effector lies at least ``reach`` from
    the first cube at r, and whose first cube moves at least ``carry`` by r+length."""
    ends = np.flatnonzero(terminals)
    traj_end = np.empty(len(obs), np.int64)
    start = 0
    for e in ends:
        traj_end[start:e + 1] = e
        start = e + 1
    traj_end[start:] = len(obs) - 1
    r = np.arange(len(obs) - length)
    r = r[r + length <= traj_end[r]]
    cube = cube_positions(obs, 1)[:, 0]
    ok = ((obs[r, GRIPPER_OPENING] < 0.5)
          & (np.linalg.norm(obs[r, EFFECTOR] - cube[r], axis=1) >= reach)
          & (np.linalg.norm(cube[r + length] - cube[r], axis=1) >= carry))
    r = r[ok]
    # Segments that overlap follow the same move: keep starts at least `length` apart.
    kept, last = [], -length
    for x in r:
        if x - last >= length:
            kept.append(x)
            last = x
    kept = np.asarray(kept, np.int64)
    return np.sort(rng.choice(kept, size=min(n, len(kept)), replace=False)) if len(kept) else kept


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--model", required=True, help="a Plan-Dist run of `python -m mad.ogbench train`")
    p.add_argument("--episodes", type=int, default=10, help="episodes of play recorded for the segments")
    p.add_argument("--data-seed", type=int, default=1000, help="their seed (the training data's was 0)")
    p.add_argument("--gcbc", help="a GCBC run (`train --method gcbc`) for the gcbc policy")
    p.add_argument("--out", required=True, help="a new folder for the rows")
    p.add_argument("--policies", default="data,simulator,plan-dist,gcbc")
    p.add_argument("--leads", default="1,5,20,end", help="steps ahead the goal is; `end`: the last state")
    p.add_argument("--segments", type=int, default=20)
    p.add_argument("--length", type=int, default=60, help="a segment's steps")
    p.add_argument("--slack", type=int, default=20, help="steps allowed beyond the segment's length")
    p.add_argument("--reach", type=float, default=0.5, help="the effector's least start distance to the cube (×10 m)")
    p.add_argument("--carry", type=float, default=1.0, help="the cube's least move over the segment (×10 m)")
    p.add_argument("--cem-horizon", type=int, default=5, help="simulator-cem's look-ahead")
    p.add_argument("--rank-states", type=int, default=20, help="states per segment the local order is measured at")
    p.add_argument("--rank-draws", type=int, default=63, help="uniform actions the data's is ranked among")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()

    known = {"data", "simulator", "simulator-cem", "simulator-cem-raw", "plan-dist", "gcbc"}
    policies = [x for x in args.policies.split(",") if x]
    if not set(policies) <= known:
        raise SystemExit(f"--policies must name some of {', '.join(sorted(known))} (or none: ''), "
                         f"got {args.policies!r}")
    if "gcbc" in policies and args.gcbc is None:
        raise SystemExit("the gcbc policy needs --gcbc, a GCBC run; or leave it out of --policies")
    for flag, v in (("--segments", args.segments), ("--length", args.length), ("--episodes", args.episodes),
                    ("--cem-horizon", args.cem_horizon), ("--rank-draws", args.rank_draws)):
        if v < 1:
            raise SystemExit(f"{flag} must be at least 1, got {v}")
    if args.rank_draws > 4096:
        raise SystemExit(f"--rank-draws is at most 4096 (each is an env step per ranked state), got {args.rank_draws}")
    if not policies and args.rank_states == 0:
        raise SystemExit("nothing to measure: give --policies, or --rank-states above 0")
    if not 0 <= args.rank_states <= args.length - 5:
        raise SystemExit(f"--rank-states must be 0 to --length - 5 ({args.length - 5}), got {args.rank_states}")
    if args.slack < 0:
        raise SystemExit(f"--slack must be at least 0, got {args.slack}")
    for flag, v in (("--reach", args.reach), ("--carry", args.carry)):
        if not (np.isfinite(v) and v >= 0):
            raise SystemExit(f"{flag} must be a distance of at least 0, got {v}")
    leads = []
    for x in args.leads.split(","):
        if x == "end":
            leads.append(None)
        elif x.isdigit() and int(x) >= 1:
            leads.append(int(x))
        else:
            raise SystemExit(f"--leads must be steps of at least 1 or `end`, got {x!r}")

    from mad.gcsl import GCSL
    from mad.models import PlanDist
    from mad.ogbench.families import family_of
    from mad.ogbench.manipspace import DATASETS, NOISE, collect
    from mad.ogbench.planning import EnvSnapshot, SimulatorCEM, SimulatorPlanDist
    from mad.ogbench.train import read_run

    out, run, record = open_cube_run(args.model, args.out)
    dataset = record["dataset"]
    if args.episodes > 1000:
        raise SystemExit(f"--episodes is at most 1000 (a million rows), got {args.episodes}")
    t0 = time.perf_counter()
    play = collect(dataset, args.data_seed, args.episodes, DATASETS[dataset][3], NOISE, 0, None)
    print(f"recorded {args.episodes} episodes in {time.perf_counter() - t0:.0f} s", flush=True)
    obs, actions, terminals = play["observations"], play["actions"], play["terminals"]
    qpos, qvel = np.asarray(play["qpos"], np.float64), np.asarray(play["qvel"], np.float64)
    family = family_of(dataset)
    env = family.make_env(family.env_name(dataset))
    u = env.unwrapped
    phi, rho, candidates = load_models(run, record)
    rng = np.random.default_rng(args.seed)
    starts = segments(obs, terminals.astype(bool), args.length, args.reach, args.carry, args.segments, rng)
    if len(starts) == 0:
        raise SystemExit(f"{args.episodes} episodes of {dataset} have no segment that grasps and carries the cube under these settings")
    planner = PlanDist(phi, rho, family.planner, None, family.horizon, seed=args.seed) \
        if "plan-dist" in policies else None
    gcbc = None
    if "gcbc" in policies:
        gcbc_run = Path(args.gcbc)
        gcbc = GCSL.load(gcbc_run / read_run(gcbc_run)["gcbc"]["dir"], acting="greedy", seed=args.seed)

    # The control distance: standardized L2 without the joint velocities (obs[6:12]).
    keep = np.setdiff1d(np.arange(obs.shape[1]), np.arange(6, 12))
    spread = obs[:, keep].std(axis=0) + 1e-6

    def raw_distance(states, goal):
        return np.linalg.norm((np.asarray(states)[:, keep] - goal[keep]) / spread, axis=1)

    out.mkdir(parents=True)
    # φ's local order (the module docs): where the data's action ranks among uniform draws.
    snapshot, worse, worse_raw = EnvSnapshot(env), [], []
    low, high = env.action_space.low, env.action_space.high
    segment_seeds = [int(args.seed * 1000 + k) for k in range(len(starts))]
    for k, r in enumerate(starts):
        env.reset(seed=segment_seeds[k])
        draw = np.random.default_rng([args.seed, k])
        for t in range(args.rank_states):
            u.set_state(qpos[r + t], qvel[r + t])
            tried = np.concatenate([actions[r + t][None], draw.uniform(low, high, (args.rank_draws, len(low)))])
            landed = np.concatenate([snapshot(a[None]) for a in tried]).astype(np.float32)
            d = phi.distance(landed, np.repeat(obs[r + t + 5][None], len(landed), axis=0))
            worse.append(float(np.mean(d[1:] < d[0])))
            d = raw_distance(landed, obs[r + t + 5])
            worse_raw.append(float(np.mean(d[1:] < d[0])))
    rank = {"states": len(worse), "draws": args.rank_draws,
            "rank_worse_mean": float(np.mean(worse)) if worse else None,
            "rank_worse_median": float(np.median(worse)) if worse else None,
            "control_rank_worse_mean": float(np.mean(worse_raw)) if worse else None,
            "control_rank_worse_median": float(np.median(worse_raw)) if worse else None}
    if worse:
        print(f"local order: d̂ puts {100 * rank['rank_worse_mean']:.0f}% of uniform actions nearer s_t+5 than "
              f"the data's own (mean over {len(worse)} states; median {100 * rank['rank_worse_median']:.0f}%); "
              f"the control distance {100 * rank['control_rank_worse_mean']:.0f}% "
              f"(median {100 * rank['control_rank_worse_median']:.0f}%)", flush=True)
    rows = []
    with open(out / "rows.jsonl", "w") as log:
        for k, r in enumerate(starts):
            end = r + args.length
            target = cube_positions(obs[end], 1)[0]
            for policy in policies:
                for lead in (leads if policy != "data" else [0]):
                    seed = segment_seeds[k]
                    env.reset(seed=seed)
                    u.set_state(qpos[r], qvel[r])
                    o = np.asarray(u.compute_observation(), np.float32)
                    mismatch = float(np.abs(o - obs[r]).max())
                    if policy == "simulator":
                        sim = SimulatorPlanDist(phi, env, candidates, 20, 5, seed, EnvSnapshot(env))
                    elif policy == "simulator-cem":
                        sim = SimulatorCEM(phi, env.action_space.low, env.action_space.high, EnvSnapshot(env),
                                           args.cem_horizon, seed)
                    elif policy == "simulator-cem-raw":
                        sim = SimulatorCEM(phi, env.action_space.low, env.action_space.high, EnvSnapshot(env),
                                           args.cem_horizon, seed, distance=raw_distance)
                    elif policy == "plan-dist":
                        planner.reseed(seed)
                    t0, least = time.perf_counter(), np.inf
                    for t in range(args.length + args.slack):
                        goal = obs[end] if lead is None else obs[min(r + t + lead, end)]
                        if policy == "data":
                            if t >= args.length:
                                break
                            a = actions[r + t]
                        elif policy in ("simulator", "simulator-cem", "simulator-cem-raw"):
                            a = sim.act(o, goal)
                        elif policy == "plan-dist":
                            a = planner.act(o, goal)
                        else:
                            gcbc.start(goal)
                            a = gcbc.act(o)
                        o = np.asarray(u.step(np.asarray(a, np.float32))[0], np.float32)
                        least = min(least, float(np.linalg.norm(cube_positions(o, 1)[0] - target)))
                    final = float(np.linalg.norm(cube_positions(o, 1)[0] - target))
                    row = {"segment": k, "row": int(r), "policy": policy,
                           "lead": "end" if lead is None else lead, "followed": final <= SUCCESS_RADIUS,
                           "cube_gap_final": round(final, 4), "cube_gap_least": round(least, 4),
                           "cube_gap_start": round(float(np.linalg.norm(cube_positions(obs[r], 1)[0] - target)), 4),
                           "start_mismatch": round(mismatch, 6), "wall_s": round(time.perf_counter() - t0, 2)}
                    rows.append(row)
                    log.write(json.dumps(row) + "\n")
                    log.flush()
    summary = {"model": str(run), "dataset": dataset, "episodes": args.episodes, "data_seed": args.data_seed, "segments": len(starts), "length": args.length,
               "slack": args.slack, "reach": args.reach, "carry": args.carry, "seed": args.seed, "local_order": rank,
               "results": {}}
    for policy in policies:
        for lead in (leads if policy != "data" else [0]):
            name = "end" if lead is None else lead
            mine = [x for x in rows if x["policy"] == policy and x["lead"] == name]
            figures = {"followed": 100.0 * float(np.mean([x["followed"] for x in mine])),
                       "reached": 100.0 * float(np.mean([x["cube_gap_least"] <= SUCCESS_RADIUS for x in mine])),
                       "median_gap_final": float(np.median([x["cube_gap_final"] for x in mine])),
                       "median_gap_start": float(np.median([x["cube_gap_start"] for x in mine]))}
            summary["results"][f"{policy}/{name}"] = figures
            print(f"{policy} lead {name}: followed {figures['followed']:.0f}% of {len(mine)} (the cube passed through "
                  f"its target in {figures['reached']:.0f}%); median cube gap "
                  f"{figures['median_gap_start']:.2f} → {figures['median_gap_final']:.2f} (×10 cm)", flush=True)
    if rows:
        summary["start_mismatch_max"] = max(x["start_mismatch"] for x in rows)
    tmp = out / "summary.json.tmp"
    tmp.write_text(json.dumps(summary, indent=2) + "\n")
    tmp.replace(out / "summary.json")


if __name__ == "__main__":
    main()
