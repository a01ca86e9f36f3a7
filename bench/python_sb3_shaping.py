"""Stable-Baselines3 DQN on MountainCar-v0 with and without MAD reward shaping, from Python.

    pip install ./python stable-baselines3
    mad collect --env MountainCar-v0 --policy ddqn --episodes 100 --seed 0 --out runs/sb3/mc.npz
    python bench/python_sb3_shaping.py --data runs/sb3/mc.npz --out runs/sb3 [--seeds 0,1,2] [--steps 120000]

φ is trained once from the dataset (the paper's recipe, `--phi-steps` steps; reused if
`OUT/phi` holds a model). Each seed then trains SB3's DQN with RL Baselines3 Zoo's tuned
MountainCar-v0 hyperparameters twice, on the plain env and on
`MADShaping(env, φ, goal = the flag)`, and records the *unshaped* return of every training
episode (a Monitor under the wrapper) and of 20 greedy episodes of the final policy. It
prints one table and writes `OUT/sb3_shaping.json`.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

import mad
from mad.wrappers import MADShaping

# RL Baselines3 Zoo, hyperparams/dqn.yml, MountainCar-v0.
ZOO = dict(
    learning_rate=4e-3,
    batch_size=128,
    buffer_size=10_000,
    learning_starts=1000,
    gamma=0.98,
    target_update_interval=600,
    train_freq=16,
    gradient_steps=8,
    exploration_fraction=0.2,
    exploration_final_eps=0.07,
    policy_kwargs=dict(net_arch=[256, 256]),
)


def greedy_returns(model, n: int, seed: int) -> list[float]:
    env = mad.make("MountainCar-v0")
    out = []
    for k in range(n):
        obs, _ = env.reset(seed=10_000 + seed * 100 + k)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, r, te, tr, _ = env.step(int(action))
            total += r
            done = te or tr
        out.append(total)
    return out


def main() -> None:
    import torch
    from stable_baselines3 import DQN
    from stable_baselines3.common.monitor import Monitor

    # One torch thread: on a loaded 2-core machine its default two spin against each
    # other and ran 120 000 steps more than 4x slower.
    torch.set_num_threads(1)

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--seeds", default="0,1,2")
    p.add_argument("--steps", type=int, default=120_000)
    p.add_argument("--phi-steps", type=int, default=20_000)
    args = p.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    data = mad.Dataset.load(args.data)
    print(data, data.info())
    t0 = time.perf_counter()
    phi_dir = out / "phi"
    if (phi_dir / "embedding.json").exists():
        phi = mad.Embedding.load(phi_dir)
    else:
        phi = mad.train_embedding(data, phi_dir, preset="paper", schedule={"steps": args.phi_steps})
    print(f"φ ready in {time.perf_counter() - t0:.1f} s")
    goal = mad.make("MountainCar-v0").fixed_goal

    results = {}
    for seed in [int(s) for s in args.seeds.split(",")]:
        for shaped in (False, True):
            label = "dqn+mad-shaping" if shaped else "dqn"
            monitor = Monitor(mad.make("MountainCar-v0"))
            env = MADShaping(monitor, phi, goal, gamma=ZOO["gamma"]) if shaped else monitor
            t = time.perf_counter()
            model = DQN("MlpPolicy", env, seed=seed, verbose=0, **ZOO)
            model.learn(total_timesteps=args.steps)
            returns = monitor.get_episode_rewards()
            greedy = greedy_returns(model, 20, seed)
            row = dict(
                seed=seed,
                episodes=len(returns),
                mean_return=float(np.mean(returns)),
                last100=float(np.mean(returns[-100:])),
                greedy=float(np.mean(greedy)),
                greedy_success=float(np.mean([g > -200 for g in greedy])),
                seconds=time.perf_counter() - t,
            )
            results.setdefault(label, []).append(row)
            print(f"{label:16s} seed {seed}: all-episode mean {row['mean_return']:8.2f}  last-100 "
                  f"{row['last100']:8.2f}  greedy {row['greedy']:8.2f} ({row['greedy_success']:.0%} reach the flag)"
                  f"  {row['seconds']:.0f} s")
    print(f"\n| agent | all-episode mean | last 100 | greedy (20 episodes) | reach the flag |")
    print("| --- | --- | --- | --- | --- |")
    for label, rows in results.items():
        cell = lambda k: (f"{statistics.mean(r[k] for r in rows):.2f} ± "  # noqa: E731
                          f"{statistics.pstdev(r[k] for r in rows):.2f}")
        print(f"| {label} | {cell('mean_return')} | {cell('last100')} | {cell('greedy')} | "
              f"{statistics.mean(r['greedy_success'] for r in rows):.0%} |")
    (out / "sb3_shaping.json").write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
