"""``eval``: OGBench's evaluation protocol in OGBench's own env.

The same loop for every family. Each of the env's 5 fixed tasks
(``reset(options=dict(task_id=k))``, the goal observation in ``info["goal"]``) is run for
``episodes_per_task`` episodes; an episode ends at success (``info["success"]``: within the
goal tolerance for the point, the objects at their goal for manipulation) or at the env's
registered step limit (PointMaze 1000; cube-single 200, cube-double 500, scene 750,
puzzle-3x3 500); the score is the mean over tasks of each task's success rate, in percent,
as OGBench reports. The policy acts at every step (``action_repeat`` > 1 holds each action for that
many steps).

``task_set="validation"`` runs the family's validation tasks instead (PointMaze: 10
start/goal cell pairs per maze, fixed, at least half the maze across, none of them a test
task; :func:`mad.ogbench.pointmaze.validation_tasks`): what a setting is chosen on, so
that the five test tasks only ever measure the chosen one (issue 31). Their evaluations
say so in ``eval.json`` (``task_set``) and the table refuses them.

Every episode is seeded from (seed, task, episode) alone (:func:`reset_episode`), and written to
``episodes.jsonl`` as it ends, so an interrupted evaluation resumes (``resume=True``) to
the same figures; ``eval.json`` (the summary) is written last.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from ..gcsl import GCSL
from ..models import Embedding, LatentDynamics, PlanDist
from .families import family_of
from .files import write_json
from .progress import Progress
from .train import gcbc_head, read_run

POLICIES = ("plan-dist", "simulator", "exact", "gcbc")
TASK_SETS = ("ogbench", "validation")


def _episode_seed(seed: int, task: int, episode: int) -> int:
    return int(np.random.SeedSequence([seed, task, episode]).generate_state(1)[0])


def _actor(kind: str, run: Path, record: dict, env, seed: int, planner,
           n_sequences: int | None, horizon: int | None, models=None, geodesic=None, search: str = "argmin"):
    """A function ``(obs, goal) -> action`` for one episode, seeded with ``seed``; ``models``
    is the run's φ and ρ, loaded once per evaluation (GCBC loads its own policy), and
    ``planner`` Plan-Dist's planner, built once per evaluation and reseeded here. The
    simulator probe searches with Algorithm 1 over ρ's candidates (``search="argmin"``) or
    with the cross-entropy method over the Box (``"cem"``)."""
    if kind == "gcbc":
        policy = GCSL.load(run / record["gcbc"]["dir"], acting="greedy", seed=seed)
        started = {"goal": None}

        def act(obs, goal):
            if started["goal"] is None or not np.array_equal(started["goal"], goal):
                policy.start(goal)
                started["goal"] = np.array(goal)
            return policy.act(obs)

        return act
    phi, rho = models
    if kind in ("simulator", "exact"):
        from .planning import EnvSnapshot, PointRollout, SimulatorCEM, SimulatorPlanDist

        # The simulator plans over ρ's own candidate actions.
        candidates = np.array(rho.spec["action_input"]["candidates"], dtype=np.float32)
        rollout = PointRollout(env) if record["env_id"].startswith("pointmaze") else EnvSnapshot(env)
        if search == "cem":
            return SimulatorCEM(phi, env.action_space.low, env.action_space.high, rollout, horizon or 5, seed,
                                population=n_sequences or 64, elites=min(8, n_sequences or 64))
        return SimulatorPlanDist(phi, env, candidates, n_sequences or 20, horizon or 5, seed, rollout,
                                 distance=geodesic)
    planner.reseed(seed)
    return planner.act


def reset_episode(env, episode_seed: int, options: dict):
    """Reset ``env`` for the episode seeded ``episode_seed``: its start, and its goal, from
    that seed alone. OGBench's manipulation envs settle the goal scene with two steps of
    ``action_space.sample()`` (``cube_env.py``, ``scene_env.py``, ``puzzle_env.py``), whose
    generator ``reset(seed=)`` does not seed: unseeded, the goal's arm pose and velocities
    differed from one process to the next (until stop 39), so an episode was not repeatable.
    Seeding it changes no distribution; PointMaze's reset draws nothing from it."""
    np.random.seed(episode_seed % 2**32)  # the env's start noise (global draws)
    env.action_space.seed(episode_seed % 2**32)
    return env.reset(seed=episode_seed, options=options)


def _train_steps(run: Path, record: dict, kind: str) -> int | None:
    stage = (record.get("gcbc") if kind == "gcbc" else record.get("phi")) or {}
    try:
        config = json.loads((run / stage["dir"] / "config.json").read_text())
        return config["config"]["schedule"]["steps"]
    except (OSError, KeyError, TypeError, ValueError):
        return None


def summarize(episodes: list[dict], tasks: list[int]) -> dict:
    per_task = {}
    for k in tasks:
        eps = [e for e in episodes if e["task"] == k]
        per_task[str(k)] = {
            "episodes": len(eps),
            "success": 100.0 * float(np.mean([e["success"] for e in eps])) if eps else None,
            "mean_length": float(np.mean([e["length"] for e in eps])) if eps else None,
            "wall_s": float(sum(e["wall_s"] for e in eps)),
        }
    rates = [t["success"] for t in per_task.values() if t["success"] is not None]
    return {
        "success": float(np.mean(rates)) if len(rates) == len(tasks) else None,
        "tasks": per_task,
        "episodes": len(episodes),
        "mean_length": float(np.mean([e["length"] for e in episodes])) if episodes else None,
        "wall_s": float(sum(e["wall_s"] for e in episodes)),
    }


def evaluate(model, dataset: str, out, seed: int = 0, episodes_per_task: int = 50,
             tasks: list[int] | None = None, policy: str | None = None, planner: str | None = None,
             n_sequences: int | None = None, horizon: int | None = None, action_repeat: int | None = None,
             max_steps: int | None = None, resume: bool = False, overwrite: bool = False,
             progress: bool = True, data=None, guide: int | None = None, task_set: str = "ogbench",
             planner_settings: dict | None = None) -> dict:
    """Evaluate the run ``model`` in ``dataset``'s env; returns ``{"summary", "episodes"}``
    and writes ``eval.json`` and ``episodes.jsonl`` into ``out``. ``planner`` defaults to
    the family's (PointMaze: Algorithm 1, ``paper``; manipulation: ``cem``). ``planner="graph"``
    draws its waypoints from ``data`` (default: the dataset file the run was trained on,
    as its ``train.json`` records it); so does CEM's dataset guidance (``guide`` > 0).
    ``planner_settings`` is a dict of the planner's other settings (``PlanDist(settings=)``).

    Plan-Dist's planner is built once per evaluation, with ``seed`` (the graph's
    waypoints and CEM's guiding candidates are drawn once), and reseeded for each episode
    with the episode's seed: Algorithm 1's episodes are those of a planner built per
    episode, draw for draw."""
    run = Path(model)
    record = read_run(run)
    family = family_of(dataset)
    env_name = family.env_name(dataset)
    if record["env_id"] != env_name:
        raise ValueError(f"{run} was trained on {record['dataset']} ({record['env_id']}); "
                         f"{dataset} is evaluated in {env_name}")
    kind = policy or record["method"]
    if kind == "simulator" and planner not in (None, "paper", "cem"):
        raise ValueError("the simulator probe searches with Algorithm 1 over ρ's candidate actions (--planner "
                         f"paper, the default) or with the cross-entropy method (--planner cem); got {planner!r}")
    search = "cem" if kind == "simulator" and planner == "cem" else "argmin"
    # The family's one setting, for what is not given: its planner, with its planner
    # settings unless another planner or other settings are named, and its action repeat
    # for Plan-Dist (the probes act every step unless told).
    if planner is None and planner_settings is None and kind == "plan-dist":
        planner_settings = family.planner_settings
    planner = family.planner if planner is None else planner
    if action_repeat is None:
        action_repeat = family.action_repeat if kind == "plan-dist" else 1
    if kind not in POLICIES:
        raise ValueError(f"unknown policy {kind!r}; use one of {', '.join(POLICIES)}")
    if kind == "gcbc" and record["method"] != "gcbc":
        raise ValueError(f"{run} holds Plan-Dist's φ and ρ, not a GCBC policy; use --policy plan-dist or simulator")
    if kind != "gcbc" and record["method"] != "plan-dist":
        raise ValueError(f"{run} holds a GCBC policy, not φ and ρ; use --policy gcbc")
    if kind == "exact" and family.name != "pointmaze":
        raise ValueError(f"the exact-distance probe measures a maze's shortest paths; {dataset} has no maze: "
                         "use --policy simulator or plan-dist")
    if task_set not in TASK_SETS:
        raise ValueError(f"unknown task set {task_set!r}; use one of {', '.join(TASK_SETS)}")
    if task_set == "validation" and family.validation_tasks is None:
        raise ValueError(f"{dataset} has no validation tasks ({family.name}'s are not defined); "
                         "use --task-set ogbench")
    n_tasks = family.n_validation_tasks if task_set == "validation" else 5
    tasks = list(range(1, n_tasks + 1)) if tasks is None else tasks
    if not tasks or any(not 1 <= k <= n_tasks for k in tasks) or len(set(tasks)) != len(tasks):
        raise ValueError(f"--tasks must name distinct task ids from 1 to {n_tasks} "
                         f"({task_set} tasks), got {tasks}")
    for flag, value, low in (("--episodes-per-task", episodes_per_task, 1), ("--action-repeat", action_repeat, 1),
                             ("--n-sequences", n_sequences, 1), ("--horizon", horizon, 1), ("--guide", guide, 0)):
        if value is not None and value < low:
            raise ValueError(f"{flag} must be at least {low}, got {value}")
    if max_steps is not None and max_steps < 1:
        raise ValueError(f"--max-steps must be at least 1, got {max_steps}")
    if resume and overwrite:
        raise ValueError("--resume and --overwrite exclude each other; choose one")
    graph_data = None
    if guide is not None and (kind != "plan-dist" or planner not in ("cem", "graph-cem")):
        raise ValueError("--guide seeds the cross-entropy planner: it needs --planner cem or graph-cem "
                         "(and --policy plan-dist)")
    if planner_settings is not None and (kind != "plan-dist" or not isinstance(planner_settings, dict)):
        raise ValueError("--planner-settings sets Plan-Dist's planner (a JSON object, with --policy plan-dist)")
    if (planner in ("graph", "graph-cem") or guide) and kind == "plan-dist":
        from .datasets import load

        source = Path(data if data is not None else record["data"])
        if not source.exists():
            raise FileNotFoundError(f"the graph planner plans over the dataset {run} was trained on, and "
                                    f"{source} is not there; give its path with --data")
        graph_data = load(source, record["dataset"])
    elif data is not None:
        raise ValueError("--data is the dataset of the graph planners and of CEM's guidance; it needs "
                         "--planner graph or graph-cem, or --guide (and --policy plan-dist)")
    # φ, ρ and the planner first: a setting they refuse leaves no evaluation folder behind.
    models = None if kind == "gcbc" else (Embedding.load(run / record["phi"]["dir"]),
                                          LatentDynamics.load(run / record["rho"]["dir"]))
    plan_dist = None
    if kind == "plan-dist":
        plan_dist = PlanDist(*models, planner, n_sequences, family.horizon if horizon is None else horizon,
                             seed=seed, data=graph_data, guide=guide, settings=planner_settings)
    out = Path(out)
    log_path, summary_path = out / "episodes.jsonl", out / "eval.json"
    if (log_path.exists() or summary_path.exists()) and not (resume or overwrite):
        raise FileExistsError(f"{out} holds an evaluation; pass --resume to continue it or --overwrite to replace it")
    settings = {
        "model": str(run), "dataset": dataset, "seed": seed, "policy": kind,
        "recipe": record.get("phi", {}).get("preset") if kind not in ("gcbc", "exact") else None,
        "recipe_overrides": record.get("phi", {}).get("overrides") if kind not in ("gcbc", "exact") else None,
        "planner": planner if kind == "plan-dist" else (search if kind in ("simulator", "exact") else None),
        "n_sequences": n_sequences, "horizon": horizon, "action_repeat": action_repeat,
        **({"guide": guide} if guide is not None else {}),
        **({"planner_settings": planner_settings} if planner_settings is not None else {}),
        "episodes_per_task": episodes_per_task, "tasks": tasks, "max_steps": max_steps,
        "train_seed": record["seed"],
        "train_steps": _train_steps(run, record, kind),
        **({"gcbc_head": gcbc_head(run)} if kind == "gcbc" else {}),
        **({"task_set": task_set} if task_set != "ogbench" else {}),
    }
    out.mkdir(parents=True, exist_ok=True)
    settings_path = out / "settings.json"
    done: list[dict] = []
    if resume and log_path.exists():
        # Settings recorded by an older mad.ogbench may lack newer keys; the rest must match.
        stored = json.loads(settings_path.read_text()) if settings_path.exists() else settings
        if any(settings.get(k) != v for k, v in stored.items()):
            raise ValueError(f"{out} was evaluated with other settings ({settings_path}); "
                             "resume with the same flags, or --overwrite")
        done = [json.loads(line) for line in log_path.read_text().splitlines() if line.strip()]
    else:
        log_path.unlink(missing_ok=True)
        summary_path.unlink(missing_ok=True)
    write_json(settings_path, settings)
    finished = {(e["task"], e["episode"]) for e in done}

    env = family.make_env(env_name)
    geodesic = None
    if kind == "exact":
        from .mazes import Geodesic, Maze

        env.reset(seed=seed)
        geodesic = Geodesic(Maze(env.unwrapped))
    infos = family.validation_tasks(env.unwrapped) if task_set == "validation" else None
    limit = max_steps or env.spec.max_episode_steps
    todo = [(k, i) for k in tasks for i in range(episodes_per_task) if (k, i) not in finished]
    bar = Progress(len(tasks) * episodes_per_task, f"eval {kind} on {dataset}", "episodes",
                   initial=len(finished)) if progress else None
    try:
        with open(log_path, "a") as log:
            for k, i in todo:
                episode_seed = _episode_seed(seed, k, i)
                options = dict(task_id=k) if infos is None else dict(task_info=infos[k - 1])
                ob, info = reset_episode(env, episode_seed, options)
                goal = np.asarray(info["goal"], dtype=np.float32)
                act = _actor(kind, run, record, env, episode_seed, plan_dist, n_sequences, horizon, models,
                             geodesic, search)
                start, steps, success, ended = time.perf_counter(), 0, False, False
                while not ended and steps < limit:
                    action = np.asarray(act(np.asarray(ob, dtype=np.float32), goal), dtype=np.float32)
                    for _ in range(action_repeat):
                        ob, _, terminated, truncated, info = env.step(action)
                        steps += 1
                        success = bool(info["success"])
                        if terminated or truncated or steps >= limit:
                            ended = True
                            break
                row = {"task": k, "episode": i, "success": success, "length": steps,
                       "wall_s": round(time.perf_counter() - start, 4)}
                log.write(json.dumps(row) + "\n")
                log.flush()
                done.append(row)
                if bar is not None:
                    rate = 100.0 * np.mean([e["success"] for e in done])
                    bar.update(success=f"{rate:.0f}%")
    finally:
        if bar is not None:
            bar.close()
    done.sort(key=lambda e: (e["task"], e["episode"]))
    resolved = {}
    if plan_dist is not None:
        resolved["planner_config"] = plan_dist.config
        stats = plan_dist.graph_stats
        if stats is not None:  # this session's decisions (all of them on a fresh run)
            resolved["graph_stats"] = stats
    summary = {**settings, **resolved, **summarize(done, tasks)}
    write_json(summary_path, summary)
    return {"summary": summary, "episodes": done}


def format_summary(summary: dict) -> str:
    where = " (validation tasks)" if summary.get("task_set") == "validation" else ""
    lines = [f"{summary['policy']} on {summary['dataset']}{where} (seed {summary['seed']}): "
             f"success {summary['success']:.1f}% over {summary['episodes']} episodes, "
             f"{summary['wall_s']:.0f} s"]
    for k, t in summary["tasks"].items():
        lines.append(f"  task {k}: {t['success']:.0f}% of {t['episodes']}, mean length {t['mean_length']:.0f}")
    return "\n".join(lines)
