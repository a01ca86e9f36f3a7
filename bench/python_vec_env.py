"""Vector-env stepping speed: `mad.make_vec` (every copy stepped in one call into Rust)
against Gymnasium's `SyncVectorEnv` of Gymnasium's own env, side by side in one run.

    pip install ./python            # the mad package (gymnasium and numpy come with it)
    python bench/python_vec_env.py [--envs CartPole-v1,MountainCar-v0,Acrobot-v1] [--num-envs 16] [--steps 2000] [--rounds 5]

Both sides get the same pre-drawn random actions; rounds alternate between the two so a
noisy machine slows both alike. It prints env steps per second (copies × vector steps)
and the ratio per round, then the median ratio. CartPole also has Gymnasium's numpy-
vectorized CartPoleVectorEnv, measured as a third column where available.
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np

import mad


def run(env, actions) -> float:
    env.reset(seed=0)
    t0 = time.perf_counter()
    for a in actions:
        env.step(a)
    return time.perf_counter() - t0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--envs", default="CartPole-v1,MountainCar-v0,Acrobot-v1")
    p.add_argument("--num-envs", type=int, default=16)
    p.add_argument("--steps", type=int, default=2000, help="vector steps per round")
    p.add_argument("--rounds", type=int, default=5)
    args = p.parse_args()
    n = args.num_envs
    print(f"mad {mad.__version__}, gymnasium {gym.__version__}, numpy {np.__version__}; "
          f"{n} copies, {args.steps} vector steps per round, {args.rounds} rounds")
    for env_id in args.envs.split(","):
        ours = mad.make_vec(env_id, n)
        theirs = gym.vector.SyncVectorEnv([lambda: gym.make(env_id) for _ in range(n)])
        native = None
        if env_id.startswith("CartPole"):
            try:
                native = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
            except Exception:  # noqa: BLE001 - older Gymnasium: no native vector CartPole
                native = None
        k = int(ours.single_action_space.n)
        actions = np.random.default_rng(0).integers(0, k, size=(args.steps, n))
        ratios, native_ratios = [], []
        for r in range(args.rounds):
            t_ours = run(ours, actions)
            t_sync = run(theirs, actions)
            line = (f"{env_id:15s} round {r}: mad {n * args.steps / t_ours:12,.0f} steps/s   "
                    f"SyncVectorEnv {n * args.steps / t_sync:10,.0f} steps/s   ratio {t_sync / t_ours:6.1f}x")
            ratios.append(t_sync / t_ours)
            if native is not None:
                t_native = run(native, actions)
                native_ratios.append(t_native / t_ours)
                line += f"   numpy CartPoleVectorEnv {n * args.steps / t_native:10,.0f} steps/s ({t_native / t_ours:.1f}x)"
            print(line)
        summary = f"{env_id:15s} median ratio vs SyncVectorEnv: {statistics.median(ratios):.1f}x"
        if native_ratios:
            summary += f"; vs Gymnasium's numpy-vectorized CartPole: {statistics.median(native_ratios):.1f}x"
        print(summary)


if __name__ == "__main__":
    main()
