"""φ's recipe for PointMaze, measured on one dataset: each variant trains φ alone on the
same file and seed, then `mad.ogbench.quality.phi_quality` scores it (Spearman of d̂
against BFS over every pair of cells, and the fraction of cells with a descending
neighbour). Prints one JSON line per variant (time and peak memory included) and appends
it to --out.

    python bench/ogbench_phi_ablation.py --data data/pm-large-navigate.npz --env pointmaze-large-v0 \
        --out runs/ablation-large.jsonl --steps 20000 [--variants best,paper,...]
"""

from __future__ import annotations

import argparse
import json
import resource
import time
from pathlib import Path

import mad
from mad.ogbench.datasets import load
from mad.ogbench.quality import phi_quality

VARIANTS = {
    "best": ("best", {}),
    "paper": ("paper", {}),
    "best-push100": ("best", {"objective": {"push_offset": 100.0}}),
    "best-scale0.05": ("best", {"input_encoding": {"scale": 0.05}}),
    "best-scale0.25": ("best", {"input_encoding": {"scale": 0.25}}),
    "best-push100-scale0.05": ("best", {"objective": {"push_offset": 100.0}, "input_encoding": {"scale": 0.05}}),
    "paper-fourier0.05": ("paper", {"input_encoding": {"kind": "fourier", "features": 64, "scale": 0.05}}),
    # OGBench's QRL push (100 · softplus(5 − d/100): offset 500 at β = 0.01), `pointmaze-qrl-ogbench`.
    "best-push500-beta0.01-scale0.05": ("best", {"objective": {"push_offset": 500.0, "push_beta": 0.01},
                                                 "input_encoding": {"scale": 0.05}}),
}


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--data", required=True)
    p.add_argument("--env", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--steps", type=int, default=20000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--variants", default=",".join(VARIANTS))
    p.add_argument("--work", default="runs/ablation")
    args = p.parse_args()
    ds = load(args.data)
    for name in args.variants.split(","):
        preset, overrides = VARIANTS[name]
        schedule = {"steps": args.steps}
        start = time.perf_counter()
        phi = mad.train_embedding(ds, Path(args.work) / f"{Path(args.data).stem}-{name}-s{args.seed}", preset,
                                  seed=args.seed, resume=False, overwrite=True, progress=True,
                                  schedule=schedule, **overrides)
        row = {"variant": name, "data": args.data, "steps": args.steps, "seed": args.seed,
               "train_s": round(time.perf_counter() - start, 1),
               "peak_rss_mib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024),
               **phi_quality(phi, args.env)}
        print(json.dumps(row), flush=True)
        with open(args.out, "a") as f:
            f.write(json.dumps(row) + "\n")


if __name__ == "__main__":
    main()
