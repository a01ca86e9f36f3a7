"""``table``: our evaluations beside OGBench's published agents, one block per family.

Published figures: OGBench (Park et al., ICLR 2025), state-based, success in percent over
5 tasks × 50 episodes, mean ± std over 8 seeds (PointMaze as quoted in the long-horizon
issue and the 2025 SAW paper; manipulation from OGBench's Table 2, as quoted in the
manipulation issue), held by each family (:mod:`.pointmaze`, :mod:`.manipspace`). Ours:
the mean ± std over seeds of each evaluation's success (the mean over tasks of each
task's success rate), with the seeds and episodes it rests on, beside the family's
reference agent (PointMaze: QRL; manipulation: GCIQL, the best of OGBench's agents there).
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from .families import AGENTS, families, family_of
from .files import write_atomic
from .recipes import label as recipe_label
from .recipes import recipe as find_recipe
from .train import gcbc_head as run_gcbc_head


def train_steps(summary: dict) -> int | None:
    """φ's (or GCBC's) training steps, from the evaluation or its run's config."""
    if summary.get("train_steps") is not None:
        return summary["train_steps"]
    stage = "gcbc" if summary["policy"] == "gcbc" else "phi"
    config = Path(summary["model"]) / stage / "config.json"
    try:
        return json.loads(config.read_text())["config"]["schedule"]["steps"]
    except (OSError, KeyError, ValueError):
        return None


def gcbc_head(summary: dict) -> str | None:
    """A GCBC evaluation's action head (``grid`` or ``gaussian``), as its evaluation recorded
    it, or (an evaluation older than the record) from its run's model."""
    if summary.get("gcbc_head") is not None:
        return summary["gcbc_head"]
    try:
        return run_gcbc_head(summary["model"])
    except (OSError, KeyError, ValueError):
        return None


def is_one_setting(summary: dict) -> bool:
    """Whether an evaluation ran its family's one setting: the family's recipe at the
    recipe's own steps, planner, planner settings, horizon and action repeat, and the
    planner's N, on OGBench's tasks."""
    family = family_of(summary["dataset"])
    recipe_steps = (find_recipe(family.recipe).overrides.get("schedule") or {}).get("steps")
    return (summary["policy"] == "plan-dist" and summary.get("recipe") == family.recipe
            and not summary.get("recipe_overrides") and train_steps(summary) == recipe_steps
            and summary.get("planner") == family.planner
            and summary.get("planner_settings") == family.planner_settings
            and summary.get("horizon") in (None, family.horizon) and summary.get("n_sequences") is None
            and summary.get("action_repeat", 1) == family.action_repeat and not summary.get("guide")
            and summary.get("max_steps") is None)


def label(summary: dict) -> str:
    """The table row an evaluation belongs to."""
    policy = summary["policy"]
    if policy == "gcbc":
        base = "GCBC (ours: GCSL without horizon)"
        if gcbc_head(summary) == "gaussian":
            base = "GCBC (ours, OGBench's settings: a Gaussian head on raw actions, future goals)"
    elif policy == "exact":
        base = "exact-distance probe: true simulator, the maze's shortest-path distance in place of φ"
    else:
        recipe = recipe_label(summary.get("recipe"))
        base = ("Plan-Dist (learned ρ)" if policy == "plan-dist" else "true-simulator planner") + f", {recipe}"
        if is_one_setting(summary):
            base = (f"**{family_of(summary['dataset']).name}'s one setting, chosen on validation tasks**: "
                    + base)
    extras = []
    if summary.get("recipe_overrides"):
        extras.append("overrides " + json.dumps(summary["recipe_overrides"], sort_keys=True))
    steps = None if policy == "exact" else train_steps(summary)
    if steps is not None:
        extras.append(f"{'GCBC' if policy == 'gcbc' else 'φ'} {steps:,} steps".replace(",", " "))
    if policy == "plan-dist" and summary.get("planner") not in (None, "paper"):
        extras.append(f"planner {summary['planner']}")
    for key, name in (("horizon", "H"), ("n_sequences", "N")):
        if summary.get(key) is not None:
            extras.append(f"{name} = {summary[key]}")
    if summary.get("planner_settings"):
        extras.append("planner settings " + json.dumps(summary["planner_settings"], sort_keys=True))
    if summary.get("guide"):
        extras.append(f"CEM guided by {summary['guide']} data sequences")
    if summary.get("action_repeat", 1) != 1:
        extras.append(f"action repeat {summary['action_repeat']}")
    if summary.get("max_steps") is not None:
        extras.append(f"{summary['max_steps']} steps")
    return base + (f"; {', '.join(extras)}" if extras else "")


def read_evals(paths) -> list[dict]:
    out = []
    for p in paths:
        p = Path(p)
        f = p / "eval.json" if p.is_dir() else p
        if not f.exists():
            raise FileNotFoundError(f"no eval.json at {p}; run `python -m mad.ogbench eval` first")
        s = json.loads(f.read_text())
        if s.get("success") is None:
            raise ValueError(f"{f} is an unfinished evaluation (a task has no episodes)")
        if s.get("task_set", "ogbench") != "ogbench":
            raise ValueError(f"{f} ran the {s['task_set']} tasks, which choose settings; the table holds "
                             "OGBench's test tasks only (evaluate with --task-set ogbench)")
        out.append(s)
    return out


def _fmt(values: list[float]) -> str:
    if len(values) == 1:
        return f"{values[0]:.0f}"
    return f"{np.mean(values):.0f} ± {np.std(values, ddof=1):.0f}"


def render(summaries: list[dict]) -> str:
    groups: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for s in summaries:
        groups[(s["dataset"], label(s))].append(s)
    present = {family_of(name).name for name, _ in groups}
    blocks = [_render_family(f, {k: v for k, v in groups.items() if family_of(k[0]) is f})
              for f in families() if f.name in present]
    return "\n".join(blocks)


def _render_family(family, groups: dict[tuple[str, str], list[dict]]) -> str:
    reference = family.reference_agent
    column = AGENTS.index(reference)
    lines = [
        "| dataset | " + " | ".join(AGENTS) + " |",
        "| --- | " + " | ".join("---" for _ in AGENTS) + " |",
    ]
    for name, row in family.published.items():
        lines.append(f"| {name.removesuffix('-v0')} | " + " | ".join(f"{m} ± {s}" for m, s in row) + " |")
    lines += [
        "",
        f"| dataset | ours | success (%) | seeds | episodes per task | mean length | {reference} (published) |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for (name, row), evals in sorted(groups.items()):
        seeds = sorted({(e["train_seed"], e["seed"]) for e in evals})
        if len(seeds) != len(evals):
            raise ValueError(f"{name}, {row}: two evaluations of the same seed; give each once")
        rates = [e["success"] for e in evals]
        episodes = sorted({e["episodes_per_task"] for e in evals})
        length = np.mean([e["mean_length"] for e in evals])
        published = family.published.get(name)
        ref = published[column] if published else None
        lines.append(
            f"| {name.removesuffix('-v0')} | {row} | {_fmt(rates)} | "
            f"{', '.join(str(s[0]) for s in seeds)} | {', '.join(map(str, episodes))} | {length:.0f} | "
            + (f"{ref[0]} ± {ref[1]}" if ref else "—") + " |"
        )
    return "\n".join(lines) + "\n"


def write_table(paths, out) -> Path:
    """Render the evaluations at ``paths`` into the Markdown table file ``out`` (its
    generated block; text around it is kept)."""
    out = Path(out)
    table = render(read_evals(paths))
    begin, end = "<!-- mad.ogbench table: begin -->", "<!-- mad.ogbench table: end -->"
    block = f"{begin}\n{table}{end}\n"
    if out.exists():
        text = out.read_text()
        if begin in text and end in text:
            head, rest = text.split(begin, 1)
            text = head + block + rest.split(end, 1)[1].lstrip("\n")
        else:
            text = text.rstrip("\n") + "\n\n" + block
    else:
        text = block
    out.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(out, lambda tmp: Path(tmp).write_text(text))
    return out
