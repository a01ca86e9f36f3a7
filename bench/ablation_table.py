#!/usr/bin/env python3
"""One table across several `mad embed ablate` runs: a row per variant, a column per run,
each cell "Spearman / mean d̂/d" (and Plan-Dist's success where the run planned).

usage: python3 bench/ablation_table.py LABEL=DIR [LABEL=DIR ...]
       (DIR holds the run's ablation.json; the README's table is
        python3 bench/ablation_table.py GridWorld-v0=docs/results/ablation-gridworld-v0 ...)

Only the standard library; prints Markdown to stdout. The best Spearman of each column (to
three decimals) is bold, and so is every mean d̂/d within 1 ± 0.1.
"""
import json
import sys
from pathlib import Path


def load(arg):
    label, sep, path = arg.partition("=")
    if not sep:
        sys.exit(f"error: {arg!r} is not LABEL=DIR")
    file = Path(path) / "ablation.json"
    try:
        rows = json.loads(file.read_text())
    except (OSError, ValueError) as e:
        sys.exit(f"error: cannot read {file}: {e}")
    return label, {r["name"]: r for r in rows}


def cell(row, best):
    q = row["quality"]
    rho = f"{q['spearman']:.3f}"
    if rho == f"{best:.3f}":
        rho = f"**{rho}**"
    ratio = f"{q['ratio_mean']:.2f}"
    if abs(q["ratio_mean"] - 1.0) <= 0.1:
        ratio = f"**{ratio}**"
    text = f"{rho} / {ratio}"
    if row.get("plan_success") is not None:
        text += f" / {100 * row['plan_success']:.0f}%"
    if row.get("directed"):
        text += " (dir.)"
    return text


def main(args):
    if not args:
        sys.exit(__doc__)
    runs = [load(a) for a in args]
    names = []
    for _, rows in runs:
        names += [n for n in rows if n not in names]
    print("| variant | " + " | ".join(label for label, _ in runs) + " |")
    print("| --- |" + " --- |" * len(runs))
    best = [max(r["quality"]["spearman"] for r in rows.values()) for _, rows in runs]
    for n in names:
        cells = [cell(rows[n], b) if n in rows else "–" for (_, rows), b in zip(runs, best)]
        print(f"| {n} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main(sys.argv[1:])
