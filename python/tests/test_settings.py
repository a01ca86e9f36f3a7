"""The CLI and Python take the same names for presets and planners, with the same meaning,
and a preset with overrides resolves by the library's one precedence."""

from __future__ import annotations

import re
import subprocess

import pytest

import mad

# (kind, a CLI command whose flag takes that kind, the flag)
CLI_FLAGS = [
    ("embedding", ["embed", "train", "--data", "x", "--out", "y"], "--preset"),
    ("dynamics", ["dynamics", "train", "--data", "x", "--embedding", "e", "--out", "y"], "--preset"),
    ("gcsl", ["gcsl", "train", "--data", "x", "--out", "y"], "--preset"),
    ("gcsl-variant", ["gcsl", "train", "--data", "x", "--out", "y"], "--variant"),
    ("gcsl-acting", ["gcsl", "train", "--data", "x", "--out", "y"], "--acting"),
    ("planner", ["plan", "eval", "--env", "GridWorld-v0", "--embedding", "e", "--dynamics", "d"], "--planner"),
    ("algo", ["agent", "train", "--env", "CartPole-v0", "--out", "y"], "--algo"),
    ("bootstrap", ["agent", "train", "--env", "CartPole-v0", "--out", "y"], "--bootstrap"),
    ("collector", ["collect", "--env", "CartPole-v0", "--episodes", "1", "--out", "y"], "--collector"),
]


def cli_names(mad_bin, command, flag) -> list[str]:
    """The names the CLI's `flag` takes, as clap lists them when it refuses a value."""
    out = subprocess.run([str(mad_bin), *command, flag, "no-such-name"], capture_output=True, text=True)
    assert out.returncode == 2, out.stderr
    found = re.search(r"\[possible values: ([^\]]+)\]", out.stderr)
    assert found, out.stderr
    return [n.strip() for n in found.group(1).split(",")]


@pytest.mark.parametrize("kind,command,flag", CLI_FLAGS, ids=[k for k, _, _ in CLI_FLAGS])
def test_the_cli_and_python_take_the_same_names(mad_bin, kind, command, flag):
    assert cli_names(mad_bin, command, flag) == mad.setting_names(kind)


def test_every_planner_name_builds_a_planner_and_an_unknown_one_lists_them(grid_data, grid_phi, grid_rho):
    for name in mad.setting_names("planner"):
        # The graph planner's waypoints come from the dataset φ and ρ were trained on.
        data = grid_data if name in ("graph", "graph-cem") else None
        if name in ("cem", "graph-cem"):  # continuous actions only: the grid's ρ is discrete
            with pytest.raises(ValueError, match="continuous actions"):
                mad.PlanDist(grid_phi, grid_rho, planner=name, data=data)
            continue
        plan = mad.PlanDist(grid_phi, grid_rho, planner=name, data=data)
        assert plan.config["horizon"] >= 1
    with pytest.raises(ValueError, match="softmin"):
        mad.PlanDist(grid_phi, grid_rho, planner="best")


def test_a_temperature_means_what_the_clis_softmin_means(grid_phi, grid_rho):
    # `mad plan eval --planner paper --softmin 0.5`: Algorithm 1 drawing by softmin at 0.5.
    plan = mad.PlanDist(grid_phi, grid_rho, planner="paper", temperature=0.5)
    assert plan.config["selection"] == {"kind": "softmin", "temperature": 0.5}
    assert mad.PlanDist(grid_phi, grid_rho, planner="softmin").config["selection"]["temperature"] == 1.0
    with pytest.raises(ValueError, match=r"temperature=-1.*planner.selection.temperature"):
        mad.PlanDist(grid_phi, grid_rho, temperature=-1.0)
    with pytest.raises(ValueError, match=r"horizon=0"):
        mad.PlanDist(grid_phi, grid_rho, horizon=0)


def test_layers_apply_in_order_and_an_invalid_setting_names_its_layer():
    c = mad.embedding_config("quick", ({"schedule": {"steps": 7}}, "recipe"), schedule={"log_every": 500})
    assert c["schedule"]["steps"] == 7 and c["schedule"]["log_every"] == 500
    with pytest.raises(ValueError, match=r"`schedule.checkpoint_every` \(with the keyword arguments\)"):
        mad.embedding_config("quick", schedule={"log_every": 7})
    later = mad.embedding_config("quick", {"batch_size": 8}, {"batch_size": 16})
    assert later["batch_size"] == 16
    with pytest.raises(ValueError, match=r"schedule.steps.*\(in recipe\)"):
        mad.embedding_config("quick", ({"schedule": {"steps": 0}}, "recipe"))
    with pytest.raises(ValueError, match=r"`schedule.stpes` \(in the keyword arguments\): unknown field"):
        mad.embedding_config("quick", schedule={"stpes": 5})
    # The variant given by name wins over an override's, as `mad gcsl train --variant` does.
    assert mad.gcsl_config("quick", "tvp", {"variant": "gcsl"})["variant"] == "tvp"
    assert mad.gcsl_config("quick", None, {"variant": "tvp"})["variant"] == "tvp"
    assert mad.gcsl_config("quick")["variant"] == "gcsl"
