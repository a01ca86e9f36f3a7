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
from mad.ogbench.recipes import recipe

#: The variants, by the names the committed results use, each a recipe of mad.ogbench's one
#: table (``mad.ogbench.recipes.RECIPES``): the chosen recipes under their ablation names.
VARIANTS = {
    "best": "best",
    "paper": "paper",
    "best-push100": "best-push100",
    "best-scale0.05": "best-scale0.05",
    "best-scale0.25": "best-scale0.25",
    "best-push100-scale0.05": "pointmaze-qrl",
    "paper-fourier0.05": "pointmaze",
    # OGBench's QRL push (100 · softplus(5 − d/100): offset 500 at β = 0.01).
    "best-push500-beta0.01-scale0.05": "pointmaze-qrl-ogbench",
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
        chosen = recipe(VARIANTS[name])
        preset, overrides = chosen.preset, dict(chosen.overrides)
        schedule = {**overrides.pop("schedule", {}), "steps": args.steps}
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
