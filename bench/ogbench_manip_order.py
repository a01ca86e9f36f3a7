"""φ's held-out temporal order on a manipulation dataset: how d̂ ranks pairs of one
validation trajectory against the steps k between them, short range and far.

For each band of k (short 1–16, mid 17–64, far 65–400) it draws pairs (s_i, s_{i+k}) of
one trajectory of the validation file (k uniform in the band, then a trajectory and a
start uniform among those that fit) and prints the Spearman correlation of d̂ with k and
the mean d̂/k (the scale, in d̂'s units per step; its median per step is printed beside).
A last figure reads separation: the share of far pairs (k ≥ 100) that d̂ puts nearer
than the median pair 8 steps apart. A φ trained on short pairs alone can order its band
and still put far states close; a push keeps them apart.

    python bench/ogbench_manip_order.py --model RUNS/cs-paper-w16-s0 --val DATA/cube-single-play-s0-val.npz
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

#: The bands of k, inclusive.
BANDS = {"short": (1, 16), "mid": (17, 64), "far": (65, 400)}
#: The far pairs counted as separated, and the short reference they are held against.
FAR_FROM, SHORT_REFERENCE = 100, 8
#: Most pairs a band may ask for (each is encoded twice).
MAX_PAIRS = 100_000


def ranks(x: np.ndarray) -> np.ndarray:
    """Average ranks, ties sharing the mean of their positions (as Spearman's ρ takes them)."""
    order = np.argsort(x, kind="stable")
    r = np.empty(len(x), np.float64)
    r[order] = np.arange(len(x), dtype=np.float64)
    _, inverse, counts = np.unique(x, return_inverse=True, return_counts=True)
    sums = np.bincount(inverse, weights=r)
    return (sums / counts)[inverse]


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.corrcoef(ranks(a), ranks(b))[0, 1])


def draw(trajectories: list[np.ndarray], lo: int, hi: int, n: int, rng) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Up to ``n`` pairs ``(s_i, s_{i+k})`` of one trajectory with k uniform in [lo, hi]."""
    lengths = np.array([len(t) for t in trajectories])
    a, b, ks = [], [], []
    for k in rng.integers(lo, hi + 1, n):
        fits = np.flatnonzero(lengths > k)
        if len(fits) == 0:
            continue
        t = trajectories[int(rng.choice(fits))]
        i = int(rng.integers(0, len(t) - k))
        a.append(t[i])
        b.append(t[i + k])
        ks.append(k)
    return np.asarray(a, np.float32), np.asarray(b, np.float32), np.asarray(ks, np.float64)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--model", required=True, help="a run of `python -m mad.ogbench train`")
    p.add_argument("--val", required=True, help="the validation file of the run's dataset (`generate` writes it)")
    p.add_argument("--pairs", type=int, default=3000, help="pairs drawn per band")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    from mad.models import Embedding
    from mad.ogbench.datasets import load
    from mad.ogbench.train import read_run

    if not 1 <= args.pairs <= MAX_PAIRS:
        raise SystemExit(f"--pairs must be in 1..{MAX_PAIRS}, got {args.pairs}")
    run = Path(args.model)
    record = read_run(run)
    data = load(Path(args.val), record["dataset"])
    phi = Embedding.load(run / record["phi"]["dir"])
    trajectories = [np.asarray(data.trajectory(k).observations, np.float32) for k in range(len(data))]
    if max(len(t) for t in trajectories) <= FAR_FROM:
        raise SystemExit(f"{args.val}: no trajectory is longer than {FAR_FROM} steps, so no far pair can be drawn")
    rng = np.random.default_rng(args.seed)
    first = trajectories[0]
    figures = {"model": str(run), "val": args.val, "pairs": args.pairs, "seed": args.seed,
               "d_hat_per_step_median": float(np.median(phi.distance(first[:-1], first[1:])))}
    drawn = {}
    for name, (lo, hi) in BANDS.items():
        a, b, k = draw(trajectories, lo, hi, args.pairs, rng)
        d = phi.distance(a, b)
        if not np.all(np.isfinite(d)):
            raise SystemExit(f"{run}: φ gives non-finite distances on the validation states")
        drawn[name] = (d, k)
        figures[name] = {"pairs": int(len(k)), "spearman": round(spearman(d, k), 3),
                         "mean_d_hat_over_k": round(float(np.mean(d / k)), 3)}
    short_d, short_k = drawn["short"]
    far_d, far_k = drawn["far"]
    reference = short_d[short_k == SHORT_REFERENCE]
    reference = float(np.median(reference if len(reference) else short_d))
    figures[f"far_k{FAR_FROM}_nearer_than_k{SHORT_REFERENCE}"] = round(float(np.mean(far_d[far_k >= FAR_FROM] < reference)), 3)
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
