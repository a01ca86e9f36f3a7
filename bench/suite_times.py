#!/usr/bin/env python3
"""Run time of a sweep's finished runs, by kind: `python3 bench/suite_times.py DIR`.

Reads DIR/manifest.jsonl and every finished run's done.json (its `seconds`: wall-clock
time of the run on one core, every attempt included) and prints, per kind of run, how
many finished, their median and total seconds, and the totals. Runs finished before a
given UTC time can be left out with `--since HH:MM` (the done.json file's mtime), to
separate conditions (a loaded machine, a paused suite) from later ones, and to one seed
with `--seed N`.
"""
import argparse
import datetime
import json
import os
import statistics
import sys


def kind(task):
    k = task["kind"]
    if k == "collect":
        return f"collect ({task['collector']})"
    if k == "agent":
        c = task["agent"]["config"]
        return task["agent"]["algo"].upper() + ("-PR" if c.get("shaping") else "")
    return {"embedding": "φ", "dynamics": "ρ", "gcsl": "GCSL", "eval": "eval"}.get(k, k)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("dir")
    p.add_argument("--since", help="only runs finished at or after this UTC time today (HH:MM)")
    p.add_argument("--seed", type=int, help="only the runs of this seed")
    a = p.parse_args()
    since = None
    if a.since:
        h, m = map(int, a.since.split(":"))
        today = datetime.datetime.now(datetime.timezone.utc).date()
        since = datetime.datetime(today.year, today.month, today.day, h, m,
                                  tzinfo=datetime.timezone.utc).timestamp()
    try:
        runs = [json.loads(l) for l in open(os.path.join(a.dir, "manifest.jsonl"))]
    except OSError as e:
        sys.exit(f"error: {e}; pass a sweep directory (one with manifest.jsonl)")
    by = {}
    n_done = 0
    for r in runs:
        done = os.path.join(a.dir, r["out"], "done.json")
        if not os.path.exists(done):
            continue
        if since is not None and os.path.getmtime(done) < since:
            continue
        if a.seed is not None and r["task"]["seed"] != a.seed:
            continue
        n_done += 1
        by.setdefault(kind(r["task"]), []).append(json.load(open(done))["seconds"])
    scope = [f"since {a.since} UTC"] if a.since else []
    scope += [f"seed {a.seed}"] if a.seed is not None else []
    print(f"{n_done} of {len(runs)} runs finished" + (f" ({', '.join(scope)})" if scope else ""))
    print(f"{'kind':<16} {'runs':>5} {'median s':>9} {'total s':>9}")
    total = 0.0
    for k in sorted(by):
        v = by[k]
        total += sum(v)
        print(f"{k:<16} {len(v):>5} {statistics.median(v):>9.1f} {sum(v):>9.0f}")
    print(f"{'all':<16} {n_done:>5} {'':>9} {total:>9.0f}  ({total / 3600:.2f} core-hours)")


if __name__ == "__main__":
    main()
