"""The README's Python example, as a file: `python python/examples/readme.py` from the
repository root after `pip install ./python stable-baselines3` and
`mad collect --env MountainCar-v0 --policy ddqn --episodes 100 --seed 0 --out runs/mc.npz`."""

import mad
from mad.wrappers import MADShaping

env = mad.make("MountainCar-v0")                      # a gymnasium.Env, bit-faithful to Gymnasium's
data = mad.Dataset.load("runs/mc.npz")                # the paper's Table 1 dataset, numpy arrays
print(data.info())                                    # trajectories, transitions, average and max reward

phi = mad.train_embedding(data, "runs/py/phi", preset="quick", schedule={"steps": 20_000}, overwrite=True)  # or mad.Embedding.load(dir)
z = phi.encode(data.observations[:3])                 # float32 [3, 64]
print(phi.distance(data.observations[:3], env.fixed_goal))  # d̂ to the flag, in steps

rho = mad.train_dynamics(data, phi, "runs/py/rho", preset="quick", schedule={"steps": 3000}, overwrite=True)
plan = mad.PlanDist(phi, rho)                         # Algorithm 1: N = 20, H from the data (5 here)
obs, _ = env.reset(seed=0)
print("first action:", plan.act(obs, env.fixed_goal))
results = mad.evaluate("MountainCar-v0", {"plan-dist": plan, "random": "random"}, episodes=20)
print({label: r["summary"]["success_rate"] for label, r in results.items()})

from stable_baselines3 import DQN                     # any Gymnasium agent: shape its reward with φ

shaped = MADShaping(env, phi, goal=env.fixed_goal, gamma=0.98)
model = DQN("MlpPolicy", shaped, learning_rate=4e-3, batch_size=128, buffer_size=10_000,
            learning_starts=1000, gamma=0.98, target_update_interval=600, train_freq=16,
            gradient_steps=8, exploration_fraction=0.2, exploration_final_eps=0.07,
            policy_kwargs=dict(net_arch=[256, 256]), seed=0)
model.learn(total_timesteps=120_000)                  # info["unshaped_reward"] keeps the env's reward
