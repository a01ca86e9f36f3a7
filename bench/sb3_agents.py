"""The Python side of `mad bench agents --sb3`: Stable-Baselines3's DQN and DDPG with the
paper's baseline settings (FC32 x3 SELU, Adam 1e-3, gamma 0.99, batch 100, Polyak 0.1 after
every update, one gradient step per env step from the 100th), on one thread.

Prints one JSON object: {"dqn": env steps/s, "ddpg": env steps/s, "versions": {...}}.
usage: python bench/sb3_agents.py --steps 20000 [--dqn-env CartPole-v1] [--ddpg-env Pendulum-v1]
"""
import argparse
import json
import sys
import time

parser = argparse.ArgumentParser()
parser.add_argument("--steps", type=int, default=20000)
parser.add_argument("--dqn-env", default="CartPole-v1")
parser.add_argument("--ddpg-env", default="Pendulum-v1")
args = parser.parse_args()

try:
    import gymnasium
    import numpy
    import stable_baselines3
    import torch
    from stable_baselines3 import DDPG, DQN
    from stable_baselines3.common.noise import NormalActionNoise
except ImportError as missing:
    sys.exit(f"{missing}: install the reference with `pip install torch gymnasium stable-baselines3`")

torch.set_num_threads(1)
policy_kwargs = dict(net_arch=[32, 32, 32], activation_fn=torch.nn.SELU)
shared = dict(learning_rate=1e-3, gamma=0.99, batch_size=100, tau=0.1, train_freq=1,
              gradient_steps=1, learning_starts=100, buffer_size=500_000,
              policy_kwargs=policy_kwargs, device="cpu", seed=0)


def steps_per_second(model):
    start = time.perf_counter()
    model.learn(total_timesteps=args.steps)
    return args.steps / (time.perf_counter() - start)


dqn_env = gymnasium.make(args.dqn_env)
dqn = DQN("MlpPolicy", dqn_env, target_update_interval=1, exploration_fraction=0.2, **shared)
ddpg_env = gymnasium.make(args.ddpg_env)
n = ddpg_env.action_space.shape[0]
noise = NormalActionNoise(numpy.zeros(n), 0.2 * numpy.ones(n))
ddpg = DDPG("MlpPolicy", ddpg_env, action_noise=noise, **shared)
print(json.dumps({
    "dqn": steps_per_second(dqn),
    "ddpg": steps_per_second(ddpg),
    "versions": {"stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__},
}))
