"""Choose one PointMaze setting (φ's recipe and the planner's settings) on validation tasks only.

Issue 31: one recipe for all eight PointMaze datasets, chosen without OGBench's five test
tasks. Every candidate (a trained run per dataset and recipe, times a planner setting) is
evaluated on the maze's 10 validation tasks (``eval --task-set validation``: start/goal
cell pairs at least half the maze across, none of them a test task), and the setting with
the highest mean validation success over the datasets is the one setting; only it is
then evaluated on the test tasks (``docs/results/ogbench-one-recipe/run.sh``).

    python bench/ogbench_select.py eval  --runs RUNS --datasets medium-navigate,large-stitch [--seed 0]
    python bench/ogbench_select.py table --runs RUNS [--out selection.jsonl]

``eval`` runs what is missing (each evaluation resumes); ``table`` prints mean validation
success per (recipe, setting), per dataset and over the datasets, and writes one JSON row
per evaluation. Runs are ``RUNS/<short dataset>-<recipe>-s<seed>`` as ``run.sh`` trains them.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

DATASETS = ("medium-navigate", "large-navigate", "giant-navigate", "medium-stitch", "large-stitch",
            "giant-stitch", "teleport-navigate", "teleport-stitch")
SHORT = {"medium-navigate": "med-nav", "large-navigate": "large-nav", "giant-navigate": "giant-nav",
         "medium-stitch": "med-sti", "large-stitch": "large-sti", "giant-stitch": "giant-sti",
         "teleport-navigate": "tele-nav", "teleport-stitch": "tele-sti"}
#: The candidate recipes (φ's training steps: the navigate recipe's 20 000 as it was chosen,
#: the stitch recipe's 100 000).
RECIPES = {"pointmaze": 20_000, "pointmaze-qrl-ogbench": 100_000,
           # The MAD authors' 2025 objectives (their 512-wide φ and d_simple head), at
           # TDMadDist's own 20 000 steps, trained on the datasets the time allowed.
           "maddist": 20_000, "td-maddist": 20_000}


def _graph(steps: float | None, detour: float, jumps: bool = False, nearest: int | None = None) -> dict:
    """Graph settings: edges within `steps` data steps, or to each waypoint's `nearest` k."""
    edges = {"kind": "steps", "max": steps} if nearest is None else {"kind": "nearest", "k": nearest}
    graph = {"edges": edges, "detour": detour}
    if jumps:
        graph["jumps"] = True
    return {"graph": graph}


#: The candidate planner settings: name → (eval flags, planner settings). Every one plans
#: with Algorithm 1's N = 20 and H = 5 (the family's default) and, unless said, holds each
#: action for 4 steps.
SETTINGS = {
    "paper": (["--planner", "paper"], None),
    "graph-s3": (["--planner", "graph"], _graph(3, 0.0)),
    "graph-s4": (["--planner", "graph"], _graph(4, 0.0)),
    "graph-s4-d0.05": (["--planner", "graph"], _graph(4, 0.05)),
    "graph-s6": (["--planner", "graph"], _graph(6, 0.0)),
    "graph-s4-ar1": (["--planner", "graph", "--action-repeat", "1"], _graph(4, 0.0)),
    # Added after the first six had run, once the graph's expected costs over jumps
    # (planner::jumps) existed; evaluated on the same runs and validation tasks.
    "graph-s4-jumps": (["--planner", "graph"], _graph(4, 0.0, jumps=True)),
    # The patience rows (5 and 10 decisions, added after that) were measured with the first
    # jump model only; docs/results/ogbench-one-recipe/README.md keeps their figures.
    # Added once the jump model attached jumps to walkable waypoints and a walk's reach
    # was the data's moves, not the jump threshold (graph-s4-jumps was evaluated again
    # then; the patience rows were not, and are not in the grid since): edges to each
    # waypoint's 8 nearest, which join the corridors where φ stretches d̂ beyond 4 steps
    # between the nearest waypoints (teleport-navigate). k = 8 was set by a probe on
    # teleport-navigate's validation tasks with the pointmaze recipe (k 4, 8, 16: 70, 75,
    # 48 % success).
    "graph-k8-jumps": (["--planner", "graph"], _graph(None, 0.0, jumps=True, nearest=8)),
}
EPISODES_PER_TASK = 10


def run_dir(runs: Path, dataset: str, recipe: str, seed: int) -> Path:
    return runs / f"{SHORT[dataset]}-{recipe}-s{seed}"


def evaluate(runs: Path, datasets: list[str], seed: int, settings: list[str],
             recipes: list[str] | None = None) -> None:
    for dataset in datasets:
        for recipe in recipes or RECIPES:
            run = run_dir(runs, dataset, recipe, seed)
            if not (run / "rho" / "weights.safetensors").is_file():
                print(f"skip {run}: not trained (or still training)", file=sys.stderr)
                continue
            for name in settings:
                flags, planner_settings = SETTINGS[name]
                out = run / f"val-{name}"
                if (out / "eval.json").is_file():
                    continue
                cmd = [sys.executable, "-m", "mad.ogbench", "eval", "--model", str(run),
                       "--dataset", f"pointmaze-{dataset}-v0", "--seed", str(seed), "--task-set", "validation",
                       "--episodes-per-task", str(EPISODES_PER_TASK), "--action-repeat", "4",
                       "--out", str(out), "--resume", *flags]
                if planner_settings is not None:
                    cmd += ["--planner-settings", json.dumps(planner_settings)]
                r = subprocess.run(cmd, capture_output=True, text=True)
                if r.returncode:
                    raise SystemExit(f"{' '.join(cmd)} failed:\n{r.stderr[-2000:]}")
                print(f"{run.name} {name}: {json.loads((out / 'eval.json').read_text())['success']:.1f}")


def collect(runs: Path, seed: int) -> list[dict]:
    rows = []
    for dataset in DATASETS:
        for recipe in RECIPES:
            for name in SETTINGS:
                f = run_dir(runs, dataset, recipe, seed) / f"val-{name}" / "eval.json"
                if f.is_file():
                    s = json.loads(f.read_text())
                    if s.get("task_set") != "validation":
                        raise SystemExit(f"{f} is not a validation-task evaluation")
                    rows.append({"dataset": dataset, "recipe": recipe, "setting": name, "seed": seed,
                                 "success": s["success"], "episodes": s["episodes"],
                                 "per_task": [t["success"] for t in s["tasks"].values()]})
    return rows


def table(rows: list[dict]) -> str:
    datasets = [d for d in DATASETS if any(r["dataset"] == d for r in rows)]
    lines = ["| recipe | setting | " + " | ".join(datasets) + " | mean |",
             "| --- | --- | " + " | ".join("---" for _ in datasets) + " | --- |"]
    best = None
    for recipe in RECIPES:
        for name in SETTINGS:
            cells = {r["dataset"]: r["success"] for r in rows if r["recipe"] == recipe and r["setting"] == name}
            if not cells:
                continue
            complete = len(cells) == len(datasets)
            mean = sum(cells.values()) / len(cells)
            if complete and (best is None or mean > best[0]):
                best = (mean, recipe, name)
            lines.append(f"| {recipe} | {name} | " + " | ".join(
                f"{cells[d]:.0f}" if d in cells else "–" for d in datasets)
                + f" | {mean:.1f}{'' if complete else ' (incomplete)'} |")
    if best is not None:
        lines.append(f"\nchosen: {best[1]} with {best[2]} (mean validation success {best[0]:.1f} "
                     f"over {len(datasets)} datasets)")
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("command", choices=("eval", "table"))
    p.add_argument("--runs", required=True, type=Path)
    p.add_argument("--datasets", default=",".join(DATASETS))
    p.add_argument("--settings", default=",".join(SETTINGS))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--recipes", help=f"eval: the recipes to evaluate (default: all of {', '.join(RECIPES)})")
    p.add_argument("--out", type=Path, help="table: the JSON rows, one per evaluation")
    a = p.parse_args()
    if a.command == "eval":
        recipes = a.recipes.split(",") if a.recipes else None
        unknown = [d for d in a.datasets.split(",") if d not in DATASETS] + \
                  [s for s in a.settings.split(",") if s not in SETTINGS] + \
                  [r for r in recipes or () if r not in RECIPES]
        if unknown:
            raise SystemExit(f"unknown dataset, setting or recipe {unknown}; datasets {DATASETS}, "
                             f"settings {list(SETTINGS)}, recipes {list(RECIPES)}")
        evaluate(a.runs, a.datasets.split(","), a.seed, a.settings.split(","), recipes)
    else:
        rows = collect(a.runs, a.seed)
        print(table(rows))
        if a.out is not None:
            from mad.ogbench.files import write_atomic

            text = "".join(json.dumps(r) + "\n" for r in rows)
            write_atomic(a.out, lambda tmp: Path(tmp).write_text(text))


if __name__ == "__main__":
    main()
