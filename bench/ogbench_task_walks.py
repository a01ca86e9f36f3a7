"""Does φ's order of the maze's cells predict which tasks Plan-Dist solves?

For each evaluation folder given (``RUN/eval*``, from ``python -m mad.ogbench eval``), the
run's φ is scored by `mad.ogbench.quality.run_quality`: per task, whether the greedy walk
down d̂ over the cell centres reaches the goal cell, beside the task's success. Writes one
JSON line per evaluation to --out and prints, per dataset kind (navigate, stitch), the
mean success of the tasks whose walk reaches the goal and of those whose walk stops.

    python bench/ogbench_task_walks.py runs/*/eval-ar4 --out runs/task-walks.jsonl
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from mad.ogbench.quality import run_quality
from mad.ogbench.train import read_run


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("evals", nargs="+", help="eval folders inside mad.ogbench run directories")
    p.add_argument("--out", required=True, help="a JSON-lines file (replaced)")
    args = p.parse_args()
    rows = []
    for ev in map(Path, args.evals):
        run = ev.parent
        if not (ev / "eval.json").is_file():
            print(f"skipping {ev}: no eval.json (unfinished)", file=sys.stderr)
            continue
        record = read_run(run)
        summary = json.loads((ev / "eval.json").read_text())
        if "phi" not in record or summary.get("policy") != "plan-dist":
            continue
        q = run_quality(run, ev)
        rows.append({"eval": str(ev), "dataset": record["dataset"], "recipe": summary.get("recipe"),
                     "action_repeat": summary.get("action_repeat"), **q})
        print(json.dumps(rows[-1]), flush=True)
    tmp = Path(args.out).with_suffix(".tmp")
    tmp.write_text("".join(json.dumps(r) + "\n" for r in rows))
    tmp.replace(args.out)
    print("| datasets | walk | tasks | mean success (%) | tasks ≥ 50 % |")
    print("| --- | --- | --- | --- | --- |")
    for kind in ("navigate", "stitch"):
        for reached in (True, False):
            s = [t["success"] for r in rows if kind in r["dataset"] for t in r["tasks"]
                 if t["reached"] == reached and t["success"] is not None]
            if s:
                print(f"| {kind} | {'reaches the goal' if reached else 'stops'} | {len(s)} | "
                      f"{sum(s) / len(s):.1f} | {sum(x >= 50 for x in s)} |")


if __name__ == "__main__":
    main()
