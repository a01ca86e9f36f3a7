#!/usr/bin/env python3
"""Tabulate issue 22's study from the JSON that `mad plan eval --json` wrote (run.sh).

    aggregate.py WORK > results.md

Per env, data, recipe and planner: the return over the seeds found (each seed's value is
the mean return of its 40 evaluation episodes) as mean ± sample std, and the IQM with a
95% percentile-bootstrap CI (10 000 resamples of the seeds, numpy's default_rng(0)). Only
numpy; the numbers are the evaluations' own.
"""
import json
import sys
from pathlib import Path

import numpy as np

PLANNERS = [
    ("paper", "Algorithm 1 (H 5, N 20)"),
    ("authors", "authors (as meant)"),
    ("authors-code", "authors-code (as computed)"),
    ("paper-h20", "Algorithm 1, H 20, N 200"),
    ("simulator", "probe: Algorithm 1 through the true simulator"),
]


def iqm(v):
    v = np.sort(np.asarray(v, dtype=float))
    n = len(v)
    lo, hi = int(np.floor(0.25 * n)), int(np.ceil(0.75 * n))
    return float(v[lo:hi].mean()) if hi > lo else float(v.mean())


def ci(v, rng, reps=10_000):
    v = np.asarray(v, dtype=float)
    boots = [iqm(rng.choice(v, size=len(v), replace=True)) for _ in range(reps)]
    return np.percentile(boots, [2.5, 97.5])


def main():
    work = Path(sys.argv[1])
    rng = np.random.default_rng(0)
    print("| env | data | recipe | planner | seeds | return: mean ± std | IQM [95% CI] | per seed |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for env_dir in sorted(p for p in work.iterdir() if p.is_dir()):
        for cell in sorted(p for p in env_dir.iterdir() if p.is_dir()):
            data, recipe = cell.name.rsplit("-", 1)
            for key, label in PLANNERS:
                seeds, values = [], []
                for seed_dir in sorted(cell.glob("s*"), key=lambda p: int(p.name[1:])):
                    f = seed_dir / f"eval-{key}.json"
                    if not f.is_file() or f.stat().st_size == 0:
                        continue
                    r = json.loads(f.read_text())["plan_dist"]["env_return"]["mean"]
                    seeds.append(int(seed_dir.name[1:]))
                    values.append(r)
                if not values:
                    continue
                v = np.asarray(values)
                std = v.std(ddof=1) if len(v) > 1 else float("nan")
                lo, hi = ci(v, rng)
                per = ", ".join(f"{x:.1f}" for x in v)
                print(
                    f"| {env_dir.name} | {data} | {recipe} | {label} | {len(v)} ({min(seeds)}–{max(seeds)}) "
                    f"| {v.mean():.1f} ± {std:.1f} | {iqm(v):.1f} [{lo:.1f}, {hi:.1f}] | {per} |"
                )


if __name__ == "__main__":
    main()
