"""``python -m mad.ogbench``: OGBench's PointMaze and manipulation datasets with mad, one command per step.

    python -m mad.ogbench generate --dataset pointmaze-medium-navigate-v0 --seed 0 --out data/pm-med-nav.npz
    python -m mad.ogbench generate --dataset cube-single-play-v0 --seed 0 --out data/cube-single.npz
    python -m mad.ogbench train    --data data/pm-med-nav.npz --out runs/pm-med-nav-s0 --seed 0
    python -m mad.ogbench eval     --model runs/pm-med-nav-s0 --dataset pointmaze-medium-navigate-v0 --seed 0 --out runs/pm-med-nav-s0/eval
    python -m mad.ogbench quality  --model runs/pm-med-nav-s0 --eval runs/pm-med-nav-s0/eval
    python -m mad.ogbench table    runs/*/eval --out docs/results/ogbench/README.md

Errors print one line and exit 2 (bad input) or 1 (a run that failed).
"""

from __future__ import annotations

import argparse
import json
import sys


def _json_object(text: str) -> dict:
    try:
        value = json.loads(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"not valid JSON ({e}): {text!r}") from e
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"must be a JSON object of settings, got {text!r}")
    return value


def _parser() -> argparse.ArgumentParser:
    from .families import all_datasets

    p = argparse.ArgumentParser(prog="python -m mad.ogbench", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)

    g = sub.add_parser("generate", help="regenerate an OGBench dataset with OGBench's protocol")
    g.add_argument("--dataset", required=True, help=f"one of {', '.join(all_datasets())}")
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--out", required=True, help="the dataset file; its validation set goes beside it as *-val.npz")
    g.add_argument("--episodes", type=int, help="episodes (default: OGBench's)")
    g.add_argument("--episode-rows", type=int, help="rows per episode (default: OGBench's)")
    g.add_argument("--format", choices=("mad", "ogbench"), default="mad",
                   help="mad's dataset format (default) or OGBench's own npz layout")
    g.add_argument("--overwrite", action="store_true", help="replace existing files")
    g.add_argument("--workers", type=int,
                   help="record on this many processes, in chunks of 10 episodes each seeded from --seed "
                        "(the same file for any number; without it, one stream as the committed figures' data)")

    t = sub.add_parser("train", help="train φ and ρ (or GCBC) on a dataset")
    t.add_argument("--data", required=True, help="a dataset from `generate`, or an OGBench npz with --dataset")
    t.add_argument("--dataset", help="the dataset's name (needed for OGBench's own files)")
    t.add_argument("--out", required=True, help="the run directory")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--method", choices=("plan-dist", "gcbc"), default="plan-dist",
                   help="plan-dist: φ then ρ; gcbc: GCSL without horizon with the family's settings "
                        "(manipulation: OGBench's GCBC, a Gaussian head) -- the calibration baseline")
    t.add_argument("--preset", default=None,
                   help="φ's recipe (default: the dataset family's): pointmaze (PointMaze's: the paper's "
                        "objective on Fourier features, chosen on large-navigate), pointmaze-qrl-ogbench (QRL "
                        "with OGBench's push, offset 500 at β = 0.01: the stitch datasets' recipe), "
                        "pointmaze-qrl (QRL, offset 100), manipspace (manipulation's: QRL with OGBench's push "
                        "on standardized states), or any of mad's presets (paper, best, quick, authors, maddist, ...)")
    t.add_argument("--dynamics-preset", default="paper", help="ρ's recipe: paper, quick, authors")
    t.add_argument("--steps", type=int, help="φ's (or GCBC's) training steps (default: the preset's)")
    t.add_argument("--dynamics-steps", type=int, help="ρ's training steps (default: the preset's)")
    t.add_argument("--config", help="a JSON file of φ setting overrides (nested, as embedding_config)")
    t.add_argument("--resume", action="store_true", help="continue an unfinished run from its checkpoints")
    t.add_argument("--overwrite", action="store_true", help="replace an existing run")

    e = sub.add_parser("eval", help="OGBench's evaluation: 5 tasks, N episodes each, in OGBench's env")
    e.add_argument("--model", required=True, help="a run directory from `train`")
    e.add_argument("--dataset", required=True, help="the dataset name (picks the env and its tasks)")
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--episodes-per-task", type=int, default=50)
    e.add_argument("--tasks", default=None, help="task ids, comma-separated (default: all of the task set's)")
    e.add_argument("--task-set", choices=("ogbench", "validation"), default="ogbench",
                   help="ogbench: OGBench's 5 test tasks (default); validation: the family's validation "
                        "tasks (PointMaze: 10 start/goal pairs per maze, none a test task), to choose "
                        "settings on")
    e.add_argument("--policy", choices=("plan-dist", "simulator", "exact", "gcbc"), default=None,
                   help="plan-dist: Plan-Dist through ρ; simulator: Plan-Dist through copies of the "
                        "true simulator (φ alone; Algorithm 1 over ρ's candidates, or with --planner cem the "
                        "cross-entropy method over the Box); exact: the true simulator with the maze's exact "
                        "shortest-path distance in place of φ (PointMaze); gcbc (default: the run's method)")
    e.add_argument("--planner", default=None,
                   help="paper (Algorithm 1), authors, authors-code, softmin, graph (over the training data), "
                        "cem (the cross-entropy method on raw actions), graph-cem (graph subgoals reached by "
                        "CEM); default: the family's (PointMaze paper, manipulation cem)")
    e.add_argument("--data", help="the graph planners' dataset (default: the file the run was trained on)")
    e.add_argument("--guide", type=int, help="CEM: seed each decision's first draws with this many of the "
                                             "training data's action sequences after the states nearest the "
                                             "current one (the MAD authors' 2025 dataset-guided planner)")
    e.add_argument("--planner-settings", type=_json_object, metavar="JSON",
                   help="any other planner settings, a JSON object as PlanDist(settings=) takes: "
                        "'{\"graph\": {\"edges\": {\"kind\": \"steps\", \"max\": 8}}}'")
    e.add_argument("--n-sequences", type=int, help="sequences per decision (default: the planner's)")
    e.add_argument("--horizon", type=int, help="look-ahead steps (default: the planner's)")
    e.add_argument("--action-repeat", type=int, default=None,
                   help="env steps per planned action (default: the family's for Plan-Dist, 1 for the probes)")
    e.add_argument("--max-steps", type=int, help="episode step limit (default: the env's: PointMaze 1000, "
                                                 "cube-single 200, cube-double 500, scene 750, puzzle-3x3 500)")
    e.add_argument("--json", action="store_true", help="print the summary as JSON")
    e.add_argument("--out", required=True, help="the folder for eval.json and episodes.jsonl")
    e.add_argument("--resume", action="store_true", help="continue an unfinished evaluation")
    e.add_argument("--overwrite", action="store_true", help="replace an existing evaluation")

    q = sub.add_parser("quality", help="how well a run's φ orders its maze, and each task's walk down d̂")
    q.add_argument("--model", required=True, help="a run directory from `train`")
    q.add_argument("--eval", help="an eval folder of that run, to show each task's success beside its walk")
    q.add_argument("--json", action="store_true", help="print the figures as JSON")

    r = sub.add_parser("table", help="the results table beside OGBench's published agents")
    r.add_argument("evals", nargs="+", help="eval folders (eval.json inside)")
    r.add_argument("--out", required=True,
                   help="the Markdown file; its generated table block is replaced, the text around it kept")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "generate":
            from .datasets import generate

            paths = generate(args.dataset, args.out, args.seed, args.episodes, args.episode_rows,
                             args.format, args.overwrite, workers=args.workers)
            for path in paths:
                print(f"wrote {path}")
        elif args.command == "train":
            from .train import train

            summary = train(args.data, args.out, seed=args.seed, method=args.method, preset=args.preset,
                            dynamics_preset=args.dynamics_preset, steps=args.steps,
                            dynamics_steps=args.dynamics_steps, config=args.config, dataset=args.dataset,
                            resume=args.resume, overwrite=args.overwrite)
            print(json.dumps(summary, indent=2))
        elif args.command == "eval":
            from .evaluation import evaluate

            try:
                tasks = None if args.tasks is None else [int(t) for t in args.tasks.split(",") if t.strip()]
            except ValueError:
                raise ValueError(f"--tasks takes task ids separated by commas (1,3,5), got {args.tasks!r}") from None
            result = evaluate(args.model, args.dataset, args.out, seed=args.seed,
                              episodes_per_task=args.episodes_per_task, tasks=tasks, policy=args.policy,
                              planner=args.planner, n_sequences=args.n_sequences, horizon=args.horizon,
                              action_repeat=args.action_repeat, max_steps=args.max_steps,
                              resume=args.resume, overwrite=args.overwrite, data=args.data,
                              guide=args.guide, task_set=args.task_set,
                              planner_settings=args.planner_settings)
            if args.json:
                print(json.dumps(result["summary"], indent=2))
            else:
                from .evaluation import format_summary

                print(format_summary(result["summary"]))
        elif args.command == "quality":
            from .quality import format_quality, run_quality

            q = run_quality(args.model, args.eval)
            print(json.dumps(q, indent=2) if args.json else format_quality(q))
        elif args.command == "table":
            from .table import write_table

            print(f"wrote {write_table(args.evals, args.out)}")
    except FloatingPointError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    except (ValueError, TypeError, FileNotFoundError, FileExistsError, ImportError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted; rerun with --resume to continue", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
