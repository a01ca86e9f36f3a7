#!/usr/bin/env python3
"""Gymnasium's side of `mad bench envs --gymnasium`: seconds per env step, single thread.

Run by hand (never in CI) after `pip install gymnasium`; `mad bench envs --gymnasium` calls it.
Each env is built with gymnasium.make (TimeLimit and the default wrappers, as users run it),
actions are drawn in advance, and the env is reset whenever an episode ends, exactly as the
Rust side does. Pendulum-v0 is timed as Pendulum-v1 (gym 0.20 is not installable beside
Gymnasium); the step code is the same size.
"""
import argparse
import json
import time

import gymnasium as gym
import numpy as np

IDS = {
    "MountainCar-v0": "MountainCar-v0",
    "CartPole-v0": "CartPole-v0",
    "CartPole-v1": "CartPole-v1",
    "Acrobot-v1": "Acrobot-v1",
    "Pendulum-v0": "Pendulum-v1",
    "Pendulum-v1": "Pendulum-v1",
}


def seconds_per_step(gym_id, steps, repeats):
    env = gym.make(gym_id)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(4096)]
    times = []
    for _ in range(repeats):
        env.reset(seed=0)
        t0 = time.perf_counter()
        for t in range(steps):
            _, _, term, trunc, _ = env.step(actions[t & 4095])
            if term or trunc:
                env.reset()
        times.append((time.perf_counter() - t0) / steps)
    return float(np.median(times))


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=50_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", action="store_true", help="print {id: seconds_per_step}")
    args = ap.parse_args()
    result = {ours: seconds_per_step(theirs, args.steps, args.repeats) for ours, theirs in IDS.items()}
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:<16} {1 / v:>12.0f} steps/s {v * 1e9:>10.0f} ns/step")


if __name__ == "__main__":
    main()
