"""What limits Plan-Dist on OGBench manipulation: ρ, or φ with a local planner?

For each task's start state (and the states after a few random moves):
* **ρ's one step**: 128 random actions, each scored by d̂(ρ(φ(s), a), φ(g)) and by
  d̂(φ(s'), φ(g)) with s' from the env's own step (``EnvSnapshot``); the correlation of
  the two says whether ρ ranks actions as the simulator does.
* **φ's walk**: Algorithm 1 through the true simulator (N sequences of H of ρ's candidate
  actions, every step), printing d̂ to the goal, the cube's offset from its goal position
  and the effector's offset from the cube every 20 steps.

    python bench/ogbench_manip_probe.py --model runs/manip/cs-s0 [--tasks 1,2] [--n 20 --horizon 5]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import mad
from mad.ogbench.manipspace import make_env
from mad.ogbench.planning import EnvSnapshot, SimulatorPlanDist


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--model", required=True)
    p.add_argument("--tasks", default="1,2")
    p.add_argument("--n", type=int, default=20)
    p.add_argument("--horizon", type=int, default=5)
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    run = Path(args.model)
    record = json.loads((run / "train.json").read_text())
    phi, rho = mad.Embedding.load(run / "phi"), mad.LatentDynamics.load(run / "rho")
    env = make_env(record["env_id"])
    snapshot = EnvSnapshot(env)
    rng = np.random.default_rng(args.seed)
    candidates = np.array(rho.spec["action_input"]["candidates"], np.float32)
    for task in (int(t) for t in args.tasks.split(",")):
        ob, info = env.reset(seed=task, options=dict(task_id=task))
        goal = np.asarray(info["goal"], np.float32)
        z_goal = phi.encode(goal[None])
        for probe in range(3):
            actions = rng.uniform(-1, 1, (128, 5)).astype(np.float32)
            z = phi.encode(np.repeat(ob[None].astype(np.float32), 128, 0))
            predicted = phi.code_distance(rho.predict(z, actions), np.repeat(z_goal, 128, 0))
            after = np.array([snapshot(a[None])[0] for a in actions], np.float32)
            true = phi.code_distance(phi.encode(after), np.repeat(z_goal, 128, 0))
            print(json.dumps({"task": task, "probe": probe, "d_hat": round(float(phi.code_distance(z[:1], z_goal)[0]), 2),
                              "corr_rho_vs_simulator": round(float(np.corrcoef(predicted, true)[0, 1]), 3)}), flush=True)
            for _ in range(20):
                ob, *_ = env.step(rng.uniform(-1, 1, 5).astype(np.float32))
        ob, info = env.reset(seed=task, options=dict(task_id=task))
        planner = SimulatorPlanDist(phi, env, candidates, args.n, args.horizon, args.seed, EnvSnapshot(env))
        for t in range(args.steps):
            if t % 20 == 0:
                d = float(phi.code_distance(phi.encode(ob[None].astype(np.float32)), z_goal)[0])
                cube = np.round((ob[19:22] - goal[19:22]) / 10, 3).tolist()
                hand = np.round((ob[12:15] - ob[19:22]) / 10, 3).tolist()
                print(json.dumps({"task": task, "step": t, "d_hat": round(d, 1), "cube_minus_goal_m": cube,
                                  "effector_minus_cube_m": hand}), flush=True)
            ob, _, terminated, _, info = env.step(planner.act(ob.astype(np.float32), goal))
            if terminated:
                print(json.dumps({"task": task, "success_at": t + 1}))
                break


if __name__ == "__main__":
    main()
