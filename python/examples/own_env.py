"""The README's "Your own env", as a file: `python python/examples/own_env.py` from the
repository root after `pip install ./python`. A goal env mad does not know (dict
observations, 2-D force actions, info["success"]), data from a noisy controller of the
user's own, then φ, ρ and Plan-Dist against the straight-line controller; python/tests/
test_own_env.py runs it and checks Plan-Dist's margin."""

import mad
from mad.examples import PointMassGoalEnv, proportional_controller, waypoint_controller

env = PointMassGoalEnv()                        # any gymnasium.Env: here a ball pushed round a wall
data = mad.Dataset.collect(env, 200, policy=waypoint_controller(seed=0), seed=0)
# or: mad.Dataset.from_trajectories([(observations, actions, rewards, terminated, truncated), ...],
#     env_id="PointMass-v0", observation_space=..., action_space=env.action_space)
print(data.info())                              # 200 trajectories of observation[x, y, vx, vy]

phi = mad.train_embedding(data, "runs/own/phi", preset="best", seed=0, schedule={"steps": 20_000}, overwrite=True)
rho = mad.train_dynamics(data, phi, "runs/own/rho", preset="quick", seed=0, overwrite=True)
plan = mad.PlanDist(phi, rho)                   # horizon from the data; 11 force values a dimension
results = mad.evaluate(env, {"Plan-Dist": plan, "straight line": proportional_controller,
                             "random": "random"}, episodes=50, seed=100)
for label, r in results.items():
    print(f"{label:>14}: {r['summary']['success_rate']:.0%} of 50 goals reached")
