"""mad on an env it does not know (issue 33): the README's "Your own env" example runs as
written, and on its point-mass goal env the default Plan-Dist beats the straight line;
dict observations through collect, shaping, ρ and the planner."""

from __future__ import annotations

import re
import runpy

import numpy as np
import pytest

import mad
from mad.examples import PointMassGoalEnv
from mad.wrappers import MADShaping

#: Measured by the example as written (seed 0, 50 episodes from seed 100): Plan-Dist 98 %,
#: the proportional controller 64 %, random 4 %. Seeds 1 and 2 of data, φ, ρ and the
#: planner gave 72 % and 94 % against 62 % and 62 % (python/examples/own_env.py, README).
MARGIN = 0.2


@pytest.fixture(scope="module")
def example(repo, tmp_path_factory, monkeypatch_module):
    monkeypatch_module.chdir(tmp_path_factory.mktemp("own-env"))
    return runpy.run_path(str(repo / "python" / "examples" / "own_env.py"), run_name="__main__")


@pytest.fixture(scope="module")
def monkeypatch_module():
    with pytest.MonkeyPatch.context() as mp:
        yield mp


def test_the_readme_shows_the_example_file_word_for_word(repo):
    text = (repo / "README.md").read_text()
    m = re.search(r"<!-- python/examples/own_env.py -->\n```python\n(.*?)```", text, re.S)
    assert m, "README.md has no 'your own env' example under its marker"
    source = (repo / "python" / "examples" / "own_env.py").read_text()
    body = source.split('"""', 2)[2].strip() + "\n"
    assert m.group(1).strip() + "\n" == body


def test_the_default_plan_dist_beats_the_straight_line(example):
    rates = {k: v["summary"]["success_rate"] for k, v in example["results"].items()}
    assert all(v["summary"]["episodes"] == 50 for v in example["results"].values())
    assert rates["Plan-Dist"] >= rates["straight line"] + MARGIN, rates
    assert rates["straight line"] > rates["random"], rates
    # The horizon came from the data: ρ measured how far apart its states are.
    plan = example["plan"]
    across = plan.dynamics.spec["steps_across"]
    assert across > 20, across
    assert plan.config["horizon"] == min(50, max(5, int(np.floor(across / 8 + 0.5)))), (plan.config, across)


def test_the_dataset_holds_the_observation_key_of_each_dict_observation(example):
    data = example["data"]
    assert data.observations.shape == (200 * 301, 4)
    assert data.actions.shape == (200 * 301, 2) and data.actions.dtype == np.float32  # flat rows
    assert data.n_transitions == 200 * 300
    env = PointMassGoalEnv()
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(data.observations[0], obs["observation"])


def test_shaping_takes_each_episodes_goal_from_the_observation(example):
    phi = example["phi"]
    shaped = MADShaping(PointMassGoalEnv(), phi, gamma=1.0)
    for seed in (3, 4):
        obs, _ = shaped.reset(seed=seed)
        goal = mad.ObservationLayout().goal(obs)
        expected = -float(phi.distance(obs["observation"][None], goal[None])[0])
        assert shaped.potential(obs) == pytest.approx(expected, rel=1e-5)
        obs2, reward, _, _, info = shaped.step(np.zeros(2, np.float32))
        assert info["shaping"] == pytest.approx(shaped.potential(obs2) - expected, rel=1e-4, abs=1e-4)
        assert reward == pytest.approx(info["unshaped_reward"] + info["shaping"])
    # Two episodes, two goals: their potentials at one state differ.
    a, _ = shaped.reset(seed=3)
    b, _ = shaped.reset(seed=4)
    same = dict(b, observation=a["observation"], achieved_goal=a["achieved_goal"])
    assert shaped.potential(a) != shaped.potential(same)
    with pytest.raises(ValueError, match="no goal"):
        MADShaping(mad.make("GridWorld-v0"), phi)


def test_rho_predicts_raw_actions_as_it_does_its_candidates(example):
    rho, phi = example["rho"], example["phi"]
    z = phi.encode(example["data"].observations[:3])
    candidates = np.asarray(rho.spec["action_input"]["candidates"], np.float32)
    idx = np.array([0, 7, rho.n_actions - 1])
    np.testing.assert_allclose(rho.predict(z, candidates[idx]), rho.predict(z, idx), rtol=1e-5, atol=1e-5)
    between = rho.predict(z, np.full((3, 2), 0.05, np.float32))
    assert between.shape == z.shape and np.isfinite(between).all()
    with pytest.raises(ValueError, match=rf"0\.\.={rho.n_actions - 1}"):
        rho.predict(z, np.array([0, 1, rho.n_actions]))
    with pytest.raises(ValueError, match="actions"):
        rho.predict(z, np.zeros((3, 3), np.float32))
    with pytest.raises(ValueError, match="finite"):
        rho.predict(z, np.full((3, 2), np.nan, np.float32))


def test_fourier_features_on_wide_raw_inputs_warn(example, tmp_path):
    data = example["data"]
    wide = mad.Dataset({**data.to_dict(), "observations": data.observations * np.float32(50.0)})
    with pytest.warns(UserWarning, match="noise.*standardize"):
        mad.train_embedding(wide, tmp_path / "phi", preset="best", schedule={"steps": 10})


def test_action_repeat_holds_the_action_and_sums_rewards():
    from mad.wrappers import ActionRepeat

    inner, outer = PointMassGoalEnv(max_episode_steps=10), ActionRepeat(PointMassGoalEnv(max_episode_steps=10), 4)
    inner.reset(seed=5)
    outer.reset(seed=5)
    a = np.array([1.0, -0.5], np.float32)
    rewards = [inner.step(a)[1] for _ in range(4)]
    obs, reward, _, truncated, _ = outer.step(a)
    np.testing.assert_array_equal(obs["observation"], inner._obs()["observation"])
    assert reward == pytest.approx(sum(rewards)) and not truncated
    outer.step(a)
    *_, truncated, _ = outer.step(a)  # steps 9 and 10 of the inner env's 10
    assert truncated
    for bad in (0, -1, 2.5, True, 10**9):
        with pytest.raises(ValueError, match="k must"):
            ActionRepeat(PointMassGoalEnv(), bad)


def test_fourier_features_that_fit_the_data_do_not_warn(example, tmp_path):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        mad.train_embedding(example["data"], tmp_path / "phi", preset="best", schedule={"steps": 10})


def test_the_cross_entropy_planner_acts_in_the_box(example):
    phi, rho = example["phi"], example["rho"]
    plan = mad.PlanDist(phi, rho, planner="cem", seed=3)
    assert plan.config["cem"]["population"] == 64
    obs, _ = PointMassGoalEnv().reset(seed=7)
    actions = [plan.act(obs) for _ in range(3)]
    assert all(a.shape == (2,) and a.dtype == np.float32 and np.all(np.abs(a) <= 1.0) for a in actions)
    again = mad.PlanDist(phi, rho, planner="cem", seed=3)
    np.testing.assert_array_equal(np.stack([again.act(obs) for _ in range(3)]), np.stack(actions))


def test_a_guided_cross_entropy_planner_reads_the_data(example):
    phi, rho, data = example["phi"], example["rho"], example["data"]
    plan = mad.PlanDist(phi, rho, planner="cem", seed=3, data=data, guide=8)
    assert plan.config["cem"]["guide"] == 8
    obs, _ = PointMassGoalEnv().reset(seed=7)
    a = plan.act(obs)
    assert a.shape == (2,) and np.all(np.abs(a) <= 1.0)
    with pytest.raises(ValueError, match="planner.cem.guide"):
        mad.PlanDist(phi, rho, planner="cem", guide=8)  # guidance without the data
    with pytest.raises(ValueError, match="below population"):
        mad.PlanDist(phi, rho, planner="cem", data=data, guide=64)


def test_hinted_sequences_reach_the_cross_entropy_planner(example):
    phi, rho = example["phi"], example["rho"]
    obs, _ = PointMassGoalEnv().reset(seed=7)
    settings = {"cem": {"population": 2, "elites": 1, "iterations": 1, "warm_start": False}}
    plan = mad.PlanDist(phi, rho, planner="cem", seed=3, settings=settings)
    h = plan.config["horizon"]
    # The centre and one draw, the hint: the action is one of the two, and a hint of
    # the box's corner moves it off the centre unless the centre scores better.
    corner = np.ones((1, h, 2), np.float32)
    a = plan.act(obs, hints=corner)
    assert a.tolist() in ([0.0, 0.0], [1.0, 1.0])
    with pytest.raises(ValueError, match="not whole sequences"):
        plan.act(obs, hints=np.ones(3, np.float32))
    with pytest.raises(ValueError, match="planner.cem.population"):
        plan.act(obs, hints=np.ones((2, h, 2), np.float32))
    with pytest.raises(ValueError, match="hint finite actions"):
        plan.act(obs, hints=np.full((1, h, 2), np.nan, np.float32))
    with pytest.raises(ValueError, match="plan with cem"):
        mad.PlanDist(phi, rho, seed=3).act(obs, hints=corner)


def test_the_cross_entropy_planners_score_is_chosen_by_name(example):
    phi, rho = example["phi"], example["rho"]
    obs, _ = PointMassGoalEnv().reset(seed=7)
    # Algorithm 1's sum by default, left out of the settings then.
    assert "score" not in mad.PlanDist(phi, rho, planner="cem").config["cem"]
    acts = {}
    for score in ("sum", "least", "last"):
        plan = mad.PlanDist(phi, rho, planner="cem", seed=3, settings={"cem": {"score": score}})
        assert plan.config["cem"]["score"] == score
        acts[score] = plan.act(obs)
        assert acts[score].shape == (2,) and np.all(np.abs(acts[score]) <= 1.0)
    # The same draws under one seed, ranked by three scores: not all three pick alike.
    assert len({tuple(a.tolist()) for a in acts.values()}) > 1, acts
    with pytest.raises(ValueError, match="unknown variant `mean`"):
        mad.PlanDist(phi, rho, planner="cem", settings={"cem": {"score": "mean"}})
    # A default given by name is kept as given, not refused as a field the settings ignore.
    explicit = mad.PlanDist(phi, rho, planner="cem", settings={"cem": {"score": "sum", "act_on_best": False}})
    assert explicit.config["cem"]["score"] == "sum" and explicit.config["cem"]["act_on_best"] is False
