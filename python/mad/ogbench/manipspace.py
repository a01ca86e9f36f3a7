"""OGBench's manipulation family: cube-single, cube-double, scene and puzzle-3x3 ``play``.

The facts the harness needs about these datasets, read from OGBench's own package
(``ogbench.manipspace``) and its generator (``data_gen_scripts/generate_manipspace.py``,
settings from ``commands.sh``):

* **Data**: a UR5e arm with a Robotiq gripper driven by OGBench's scripted *plan oracles*
  (``ogbench.manipspace.oracles.plan``): cube → ``CubePlanOracle``; scene → cube, button,
  drawer and window oracles; puzzle → ``ButtonPlanOracle`` with the gripper always closed.
  Each follows a keyframe plan with temporally smoothed noise (noise 0.1, smoothing 0.5);
  when it finishes, the env draws a new subtask (``set_new_target``) mid-episode, with the
  per-episode cube-stacking probability of the generator (single 0, double U(0, 0.25),
  scene and puzzle 0.5). 1000 episodes of 1001 rows plus a tenth for validation; envs made
  with ``terminate_at_goal=False, mode='data_collection'``. Scene episodes where the cube
  leaves the table's visible part (y ≥ 0.29, or y ≤ −0.3 outside the drawer's height) are
  dropped and recorded again, as the generator does.
* **Seeding**: OGBench's generator draws from numpy's unseeded global RNG (the oracles)
  and the env's ``np_random`` (from OS entropy). Here the global RNG is seeded with the
  seed and the env is reset with it once, so a dataset is reproducible and labelled
  "regenerated with OGBench's protocol", never "the official dataset".
* **Evaluation**: OGBench's 5 tasks per env (``reset(options=dict(task_id=k))``), the goal
  observation in ``info["goal"]`` (a full state: arm pose random, objects at their goal),
  success from ``info["success"]`` (objects only), the registered episode length
  (cube-single 200, cube-double 500, scene 750, puzzle-3x3 500).
* **Actions**: Box(−1, 1, (5,)): Δxyz of the pinch site (×0.05 m), Δyaw (×0.3 rad) and
  Δgripper. Plan-Dist searches them with the cross-entropy method through ρ on raw actions
  (``planner="cem"``), the family's default planner.
"""

from __future__ import annotations

import numpy as np

from .families import Family

#: OGBench's sizes for every play dataset: episodes, rows per episode.
SIZES = (1000, 1001)
#: The manipulation datasets: name → (env id, observation width, episodes, rows per
#: episode). The evaluation episode lengths are the envs' registered step limits.
DATASETS = {
    "cube-single-play-v0": ("cube-single-v0", 28, *SIZES),
    "cube-double-play-v0": ("cube-double-v0", 37, *SIZES),
    "scene-play-v0": ("scene-v0", 40, *SIZES),
    "puzzle-3x3-play-v0": ("puzzle-3x3-v0", 55, *SIZES),
}
#: The plan oracles' noise and its smoothing (``generate_manipspace.py``'s defaults).
NOISE, NOISE_SMOOTHING = 0.1, 0.5
ACTION_DIM = 5

INSTALL_HINT = (
    "OGBench's manipulation envs need dm_control besides OGBench: pip install --no-deps ogbench && "
    "pip install mujoco dm_control gymnasium tqdm imageio packaging"
)


def _ogbench():
    try:
        import ogbench  # noqa: F401  (registers the envs)
        import ogbench.manipspace  # noqa: F401
    except ImportError as e:
        raise ImportError(f"{INSTALL_HINT} ({e})") from e


def make_env(env_name: str, max_episode_steps: int | None = None, data_collection: bool = False):
    """OGBench's manipulation env: evaluation mode (its 5 tasks, ends at success) or the
    generator's data-collection mode (random scenes, never ends at a goal)."""
    _ogbench()
    import gymnasium

    kwargs: dict = {}
    if data_collection:
        kwargs.update(terminate_at_goal=False, mode="data_collection")
    if max_episode_steps is not None:
        kwargs["max_episode_steps"] = max_episode_steps
    env = gymnasium.make(env_name, **kwargs)
    _keep_action_space(env.unwrapped)
    return env


def _keep_action_space(u) -> None:
    """Make ``u.action_space`` one space, kept, where OGBench's manipulation envs build a new
    ``Box`` at every access (``manipspace_env.py``): each of those draws from fresh OS
    entropy, and the two ``action_space.sample()`` steps that settle a task's goal scene
    made the goal observation (the arm's pose and velocities) differ from one reset of the
    same seed to the next. Kept, it is seeded with the episode
    (:func:`mad.ogbench.evaluation.reset_episode`). The same bounds, the same draws' law."""
    cls = type(u)
    if getattr(cls, "_mad_keeps_action_space", False):
        return
    fresh = getattr(cls, "action_space", None)
    if not isinstance(fresh, property):
        return  # an env that already keeps its space
    kept = type(cls.__name__, (cls,), {
        "_mad_keeps_action_space": True,
        "action_space": property(lambda self: self.__dict__.setdefault("_mad_action_space", fresh.fget(self))),
    })
    u.__class__ = kept


def _oracles(env, env_name: str, noise: float) -> dict:
    from ogbench.manipspace.oracles.plan.button_plan import ButtonPlanOracle
    from ogbench.manipspace.oracles.plan.cube_plan import CubePlanOracle
    from ogbench.manipspace.oracles.plan.drawer_plan import DrawerPlanOracle
    from ogbench.manipspace.oracles.plan.window_plan import WindowPlanOracle

    kw = dict(noise=noise, noise_smoothing=NOISE_SMOOTHING)
    if env_name.startswith("cube"):
        return {"cube": CubePlanOracle(env=env, **kw)}
    if env_name.startswith("scene"):
        return {"cube": CubePlanOracle(env=env, **kw), "button": ButtonPlanOracle(env=env, **kw),
                "drawer": DrawerPlanOracle(env=env, **kw), "window": WindowPlanOracle(env=env, **kw)}
    return {"button": ButtonPlanOracle(env=env, gripper_always_closed=True, **kw)}


def _p_stack(env_name: str) -> float:
    if "single" in env_name:
        return 0.0
    if "double" in env_name:
        return float(np.random.uniform(0.0, 0.25))
    return 0.5


def _healthy(env_name: str, qpos: np.ndarray) -> bool:
    """The generator's scene check: the cube stays on the visible table or in the drawer."""
    if not env_name.startswith("scene"):
        return True
    xyz = qpos[:, 14:17]
    if (xyz[:, 1] >= 0.29).any():
        return False
    return not ((xyz[:, 1] <= -0.3) & ((xyz[:, 2] < 0.06) | (xyz[:, 2] > 0.08))).any()


#: Scene episodes recorded again at most this many times in a row before giving up.
MAX_RETRIES = 100


def collect(name: str, seed: int, episodes: int, rows: int, noise: float, n_val: int, bar) -> dict:
    """Record ``episodes + n_val`` episodes of ``rows`` rows of ``name`` with the plan
    oracles; arrays in OGBench's layout (``observations``, ``actions``, ``terminals``,
    ``qpos``, ``qvel``, and ``button_states`` for scene and puzzle)."""
    env_name, obs_dim = DATASETS[name][:2]
    env = make_env(env_name, max_episode_steps=rows, data_collection=True)
    np.random.seed(seed % 2**32)  # the oracles' draws (OGBench's global RNG)
    env.reset(seed=seed)  # the env's own scene draws, seeded once
    agents = _oracles(env, env_name, noise)
    buttons = hasattr(env.unwrapped, "_cur_button_states")
    total = (episodes + n_val) * rows
    out = {"observations": np.empty((total, obs_dim), np.float32),
           "actions": np.empty((total, ACTION_DIM), np.float32),
           "terminals": np.zeros(total, bool)}
    qpos_rows, qvel_rows, button_rows = [], [], []
    row = 0
    for _ in range(episodes + n_val):
        for _attempt in range(MAX_RETRIES):
            ob, info = env.reset()
            p_stack = _p_stack(env_name)
            agent = agents[info["privileged/target_task"]]
            agent.reset(ob, info)
            ep_obs, ep_act, ep_qpos, ep_qvel, ep_buttons = [], [], [], [], []
            done = False
            while not done:
                action = np.clip(np.asarray(agent.select_action(ob, info)), -1.0, 1.0)
                next_ob, _, terminated, truncated, info = env.step(action)
                done = terminated or truncated
                if agent.done:
                    agent_ob, agent_info = env.unwrapped.set_new_target(p_stack=p_stack)
                    agent = agents[agent_info["privileged/target_task"]]
                    agent.reset(agent_ob, agent_info)
                ep_obs.append(ob)
                ep_act.append(action)
                ep_qpos.append(info["prev_qpos"])
                ep_qvel.append(info["prev_qvel"])
                if buttons:
                    ep_buttons.append(info["prev_button_states"])
                ob = next_ob
            if len(ep_obs) != rows:
                raise RuntimeError(f"{env_name} ended an episode after {len(ep_obs)} of {rows} rows")
            if _healthy(env_name, np.asarray(ep_qpos)):
                break
        else:
            raise RuntimeError(f"{env_name}: {MAX_RETRIES} episodes in a row failed the scene check")
        out["observations"][row:row + rows] = ep_obs
        out["actions"][row:row + rows] = ep_act
        out["terminals"][row + rows - 1] = True
        qpos_rows.append(np.asarray(ep_qpos, np.float32))
        qvel_rows.append(np.asarray(ep_qvel, np.float32))
        if buttons:
            button_rows.append(np.asarray(ep_buttons, np.int64))
        row += rows
        if bar is not None:
            bar.update()
    out["qpos"] = np.concatenate(qpos_rows)
    out["qvel"] = np.concatenate(qvel_rows)
    if buttons:
        out["button_states"] = np.concatenate(button_rows)
    return out


#: OGBench's published figures (Table 2, state-based, 8 seeds), as quoted in the issue.
PUBLISHED = {
    "cube-single-play-v0": ((6, 2), (53, 4), (68, 6), (5, 1), (19, 2), (15, 3)),
    "cube-double-play-v0": ((1, 1), (36, 3), (40, 5), (1, 0), (10, 2), (6, 2)),
    "scene-play-v0": ((5, 1), (42, 4), (51, 4), (5, 1), (19, 2), (38, 3)),
    "puzzle-3x3-play-v0": ((2, 0), (6, 1), (95, 1), (1, 0), (3, 1), (12, 2)),
}

FAMILY = Family(
    name="manipspace",
    datasets=DATASETS,
    action_dim=ACTION_DIM,
    collect=collect,
    noise=NOISE,
    protocol=("regenerated with OGBench's protocol (plan oracles, noise {noise}, smoothing "
              f"{NOISE_SMOOTHING}); not the official dataset"),
    make_env=make_env,
    recipe="manipspace",
    planner="cem",
    # CEM's look-ahead from the data (H = 33 on cube-single-play: steps_across 263 / 8).
    horizon=None,
    planner_settings=None,
    action_repeat=1,
    # ρ's candidate grid ({−1, 0, 1}⁵, 243 actions) is what Algorithm 1 would search; the
    # family's planner, CEM, searches ρ's raw actions instead.
    planning_bins=3,
    # GCBC with OGBench's own settings (agents/gcbc.py): a unit-variance Gaussian on raw
    # actions, goals uniform over each state's future, raw inputs, 512-512-512 at batch
    # 1024 for 10⁶ steps; ReLU for its GELU (docs/deviations.md). Until stop 38 it was a
    # classifier over 5 values per axis, which scored 0 where OGBench's scores 6 ± 2.
    gcbc=("ogbench", {}),
    published=PUBLISHED,
    reference_agent="GCIQL",
)
