#!/usr/bin/env python3
"""Graph planner sweep: `mad plan eval --json` per env, seed and setting; one JSON line each.

Usage, from the repository root, after the demos of README.md in this folder:
    python3 docs/results/graph-planner/sweep.py target/release/mad OUT.jsonl "--planner paper" "--planner graph"
RUNS (default runs/graph) holds demo-<ENV>-s<SEED> directories; SEEDS and ENVS select."""
import json, subprocess, sys, os
B = sys.argv[1]; out = sys.argv[2]; cfgs = sys.argv[3:]
ENVS = [("GridWorld-v0", "GridWorld-v0", 1000), ("grid_maps_four_rooms.txt", "grid:maps/four_rooms.txt", 1000),
        ("grid_maps_maze.txt", "grid:maps/maze.txt", 1000), ("KeyDoor-v0", "KeyDoor-v0", 1000), ("MountainCar-v0", "MountainCar-v0", 200)]
SEEDS = [int(s) for s in os.environ.get("SEEDS", "0 1 2").split()]
only = os.environ.get("ENVS")
R = os.environ.get("RUNS", "runs/graph")
with open(out, "a") as f:
    for name, env, eps in ENVS:
        if only and name not in only.split(): continue
        for seed in SEEDS:
            d = f"{R}/demo-{name}-s{seed}"
            for cfg in cfgs:
                args = [B, "plan", "eval", "--env", env, "--embedding", f"{d}/embedding", "--dynamics", f"{d}/dynamics",
                        "--episodes", str(eps), "--seed", "0", "--json"] + cfg.split()
                if "graph" in cfg: args += ["--data", f"{d}/data.npz"]
                p = subprocess.run(args, capture_output=True, text=True)
                if p.returncode != 0:
                    print(name, seed, cfg, "ERROR", p.stderr[-300:], flush=True); continue
                r = json.loads(p.stdout)
                row = {"env": name, "seed": seed, "cfg": cfg, "success": r["plan_dist"]["success_rate"],
                       "length": r["plan_dist"]["length"]["mean"], "episodes": r["plan_dist"]["episodes"],
                       "seconds": r["plan_seconds"], "graph": r.get("graph")}
                f.write(json.dumps(row) + "\n"); f.flush()
                print(name, seed, cfg, f"{100*row['success']:.1f}% len {row['length']:.1f} {row['seconds']:.1f}s", flush=True)
