"""Can ρ tell the data's own next motion from its neighbours'? A probe of what ``--draws
data`` (``bench/ogbench_manip_stitch.py``) chooses among, on a cube dataset's validation
file, with no env.

At ``--states`` rows ``r`` of the validation trajectories, the candidates are the H actions
the validation data recorded from ``r`` (its own continuation, which by construction
reaches the row ``--lead`` steps on) and the H actions the *training* data recorded after
the rows whose arms lie nearest ``r``'s at the data's pace (one row per trajectory, as
``--draws data`` takes them; ``--rivals`` of them). Each is rolled out through ρ from
φ(s_r) and scored as CEM scores a sequence (``planner::cem``: the sum over the sequence of
d̂ to the subgoal, the start included), toward the row ``--lead`` on. Printed per horizon:

* **rank**: where the own continuation ranks among the candidates (1 is best), its median
  and the fraction ranked first (1 / (rivals + 1) by chance); beside it the same by d̂ at
  the sequence's last step alone, and by its least d̂ over the sequence;
* **ρ's drift**: the median L1 between ρ's rollout of the own continuation and φ of the
  states the data reached, at its last step, in φ steps (the median d̂ between consecutive
  states).

A rank near chance says that a decision among the data's motions through ρ is noise,
whatever the motions: ρ's error over H steps is larger than what separates them.

    python bench/ogbench_manip_rank.py --model RUNS/cs-paper-w16-s0 --data DATA/cube-single-play-s0.npz \\
        --validation DATA/cube-single-play-s0-val.npz [--horizons 5,8,16,33]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from ogbench_manip_goalset import load_models
from ogbench_manip_stitch import arm_pace, one_per_trajectory, recorded_after

#: Bounds on the settings that size allocations.
MAX_STATES, MAX_RIVALS, MAX_HORIZON = 10_000, 1023, 100


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--model", required=True, help="a Plan-Dist run of `python -m mad.ogbench train` on a cube dataset")
    p.add_argument("--data", required=True, help="the dataset file the run was trained on (the rivals' motions)")
    p.add_argument("--validation", required=True, help="its validation file (the states and their own motions)")
    p.add_argument("--states", type=int, default=500, help="validation rows probed")
    p.add_argument("--rivals", type=int, default=63, help="the training data's motions beside the own one")
    p.add_argument("--lead", type=int, default=5, help="the subgoal: the row this many steps on")
    p.add_argument("--horizons", default="5,8,16,33", help="the sequences' lengths, comma-separated")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="write the figures as JSON here too")
    args = p.parse_args()
    from scipy.spatial import cKDTree

    from mad.ogbench.datasets import load
    from mad.ogbench.train import read_run

    try:
        horizons = [int(h) for h in args.horizons.split(",")]
    except ValueError:
        raise SystemExit(f"--horizons must list whole numbers, got {args.horizons!r}") from None
    for flag, value, top in (("--states", args.states, MAX_STATES), ("--rivals", args.rivals, MAX_RIVALS),
                             ("--lead", args.lead, MAX_HORIZON), *(("--horizons", h, MAX_HORIZON) for h in horizons)):
        if not 1 <= value <= top:
            raise SystemExit(f"{flag} must be in 1..{top}, got {value}")
    run = Path(args.model)
    record = read_run(run)
    if not record["dataset"].startswith("cube-"):
        raise SystemExit(f"{run} was trained on {record['dataset']}; this probe reads the cube datasets' layout")
    phi, rho, _ = load_models(run, record)
    train, val = load(Path(args.data), record["dataset"]), load(Path(args.validation), record["dataset"])
    obs, acts = np.asarray(train.observations, np.float32), np.asarray(train.actions, np.float32)
    vobs, vacts = np.asarray(val.observations, np.float32), np.asarray(val.actions, np.float32)
    ends, vends = np.asarray(train.ends, np.int64) - 1, np.asarray(val.ends, np.int64) - 1

    rng = np.random.default_rng(args.seed)
    scaled, pace, _, step = arm_pace(obs, ends, phi, rng)
    tree = cKDTree(scaled(obs) / pace)

    reach = max(max(horizons), args.lead)
    room = vends[np.searchsorted(vends, np.arange(len(vobs)))] - np.arange(len(vobs))  # rows left in its trajectory
    rows = rng.permutation(np.flatnonzero(room > reach))[:args.states]
    if len(rows) == 0:
        raise SystemExit(f"{args.validation}: no trajectory is longer than {reach} steps")
    # Each row's rivals (the training rows with the nearest arms, one per trajectory), its
    # code and its subgoal's, the same at every horizon.
    _, pools = tree.query(scaled(vobs[rows]) / pace, k=min(len(obs), 32 * (args.rivals + 1)), p=np.inf)
    rivals = [one_per_trajectory(near[near < len(obs)], ends)[:args.rivals] for near in pools]
    starts, goals = phi.encode(vobs[rows]), phi.encode(vobs[rows + args.lead])
    figures = {}
    for h in horizons:
        ranks, last_ranks, min_ranks, drift = [], [], [], []
        reached = phi.encode(vobs[rows + h])
        for j, r in enumerate(rows):
            seqs = np.concatenate([vacts[r:r + h][None], recorded_after(acts, ends, rivals[j], h)])
            goal = goals[j:j + 1]
            z = np.repeat(starts[j:j + 1], len(seqs), axis=0)
            d = phi.code_distance(z, goal)
            score, least = d.astype(np.float64), d.copy()
            for t in range(h):
                z = rho.predict(z, np.ascontiguousarray(seqs[:, t]))
                d = phi.code_distance(z, goal)
                score += d
                least = np.minimum(least, d)
            min_ranks.append(1 + int((least[1:] < least[0]).sum()))
            ranks.append(1 + int((score[1:] < score[0]).sum()))
            last_ranks.append(1 + int((d[1:] < d[0]).sum()))  # d̂ at the last step
            drift.append(float(np.abs(z[0] - reached[j]).sum()) / step)
        ranks, last_ranks, min_ranks = np.asarray(ranks), np.asarray(last_ranks), np.asarray(min_ranks)
        figures[h] = {"median_rank": float(np.median(ranks)), "first": float(np.mean(ranks == 1)),
                      "last_step": {"median_rank": float(np.median(last_ranks)), "first": float(np.mean(last_ranks == 1))},
                      "least": {"median_rank": float(np.median(min_ranks)), "first": float(np.mean(min_ranks == 1))},
                      "chance_first": 1.0 / (1 + args.rivals), "candidates": 1 + args.rivals,
                      "median_drift_steps": float(np.median(drift)), "states": int(len(rows))}
        print(f"H {h:3d}: own continuation's median rank {figures[h]['median_rank']:.0f} of {1 + args.rivals}, "
              f"first in {100 * figures[h]['first']:.1f} % (chance {100 / (1 + args.rivals):.1f} %); by the last "
              f"step alone {figures[h]['last_step']['median_rank']:.0f}, first in "
              f"{100 * figures[h]['last_step']['first']:.1f} %; by the least {figures[h]['least']['median_rank']:.0f}, "
              f"first in {100 * figures[h]['least']['first']:.1f} %; "
              f"ρ's drift at step H {figures[h]['median_drift_steps']:.1f} φ steps", flush=True)
    if args.out:
        out = Path(args.out)
        tmp = out.with_name(out.name + ".tmp")
        tmp.write_text(json.dumps({"model": str(run), "settings": vars(args), "step": step, "horizons": figures},
                                  indent=2) + "\n")
        tmp.replace(out)


if __name__ == "__main__":
    main()
