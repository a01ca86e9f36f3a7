"""Bad arguments to every public function and class raise ordinary exceptions.

A property test (hypothesis) calls the `mad` package with random bad arguments: shapes,
dtypes, NaN, huge and negative sizes, wrong types, missing and corrupted paths. Only
subclasses of ``Exception`` may come out: not pyo3's ``PanicException`` (a
``BaseException``), and no death of the process (an abort on a failed allocation, or
the kernel's kill for memory). The named tests are regressions: each aborted, panicked
or named a JSON column before.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import mad

FAST = settings(max_examples=40, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])


def calls_cleanly(f, *args, **kwargs):
    """Call `f`; an ordinary exception is fine, anything else fails the test."""
    try:
        f(*args, **kwargs)
    except Exception:
        pass
    except BaseException as e:  # PanicException, SystemExit, ...
        pytest.fail(f"{getattr(f, '__qualname__', f)}{args!r} raised {type(e).__name__}: {e}")


@pytest.fixture(scope="module")
def bad_paths(tmp_path_factory) -> list[Path]:
    d = tmp_path_factory.mktemp("bad")
    garbage = d / "garbage.npz"
    garbage.write_bytes(b"PK\x03\x04 this is no zip")
    empty_dir = d / "empty"
    empty_dir.mkdir()
    (d / "spec_only").mkdir()
    (d / "spec_only" / "embedding.json").write_text("{not json")
    return [d / "missing", garbage, empty_dir, d / "spec_only", d / "missing" / "deeper.npz"]


# Sizes that are invalid, or too large to allocate, but never valid and slow.
BAD_INTS = [-(2**70), -5, -1, 0, 2**63, 2**64, 10**30]
bad_ints = st.sampled_from(BAD_INTS)
bad_floats = st.sampled_from([float("nan"), float("inf"), -float("inf"), -1.5, 1e300])
bad_arrays = st.one_of(
    st.sampled_from([np.float64, np.float32, np.int64, np.bool_, np.uint8, object]).flatmap(
        lambda dt: st.lists(st.integers(0, 4), min_size=0, max_size=3).map(
            lambda shape: np.zeros(shape, dtype=dt))),
    st.integers(0, 5).map(lambda n: np.full((n, 2), np.nan, dtype=np.float32)),
)


def bad_values(paths):
    return st.one_of(
        st.none(), bad_ints, bad_floats, bad_arrays,
        st.sampled_from(["", "NoSuchEnv-v9", "grid:/no/such/map.txt", "random", "agent:/nope",
                         "gcsl:/nope,sample", "\x00"]),
        st.sampled_from(paths), st.sampled_from([str(p) for p in paths]),
        st.lists(st.integers(-3, 3), max_size=3), st.dictionaries(st.text(max_size=3), bad_ints, max_size=2),
    )


PUBLIC = [
    mad.make, mad.make_vec, mad.MadEnv, mad.MadVectorEnv, mad.env_ids,
    mad.Dataset, mad.Dataset.load, mad.Dataset.collect, mad.Dataset.from_trajectories,
    mad.Dataset.from_ogbench, mad.Dataset.from_minari, mad.Trajectory,
    mad.Embedding.load, mad.LatentDynamics.load, mad.PlanDist,
    mad.embedding_config, mad.dynamics_config, mad.train_embedding, mad.train_dynamics,
    mad.evaluate, mad.wrappers.MADShaping, mad.setting_names, mad.gcsl_config, mad.train_gcsl,
    mad.ObservationLayout, mad.wrappers.ActionRepeat, mad.examples.PointMassGoalEnv,
    mad.teleport_check,
]


@pytest.mark.parametrize("f", PUBLIC, ids=lambda f: f.__qualname__)
def test_every_public_callable_raises_only_ordinary_exceptions(f, bad_paths):
    @FAST
    @given(st.lists(bad_values(bad_paths), max_size=4))
    def check(args):
        calls_cleanly(f, *args)

    check()


def test_methods_of_loaded_models_and_envs_raise_only_ordinary_exceptions(grid_phi, grid_rho, bad_paths):
    env = mad.make("GridWorld-v0")
    env.reset(seed=0)
    vec = mad.make_vec("GridWorld-v0", 2)
    vec.reset(seed=0)
    plan = mad.PlanDist(grid_phi, grid_rho)
    methods = [grid_phi.encode, grid_phi.distance, grid_phi.code_distance, grid_rho.predict,
               plan.act, env.step, env.set_state, env.is_success, env.compute_reward, env.reset,
               vec.step, vec.reset]

    @FAST
    @given(st.sampled_from(methods), st.lists(bad_values(bad_paths), max_size=3))
    def check(method, args):
        calls_cleanly(method, *args)

    check()


@FAST
@given(n=st.sampled_from([10**9, 2**40, 2**63 - 1, 2**64, -1, 0]))
def test_regression_make_vec_of_a_billion_envs_is_refused(n):
    # It used to allocate them all and be killed for memory.
    with pytest.raises((ValueError, OverflowError, TypeError)):
        mad.make_vec("CartPole-v1", n)


@FAST
@given(n=st.sampled_from([1, 5, 10**6, 10**9, 2**63 - 1]), h=st.sampled_from([1, 5, 10**6, 2**63 - 1]))
def test_regression_plan_dist_sizes_are_bounded(grid_phi, grid_rho, n, h):
    # `PlanDist(..., n_sequences=10**6, horizon=10**6)` aborted with an 8 TB allocation.
    try:
        mad.PlanDist(grid_phi, grid_rho, n_sequences=n, horizon=h)
    except ValueError as e:
        assert "planner" in str(e)
    else:
        assert n * (h + 1) <= 1 << 22


@FAST
@given(setting=st.sampled_from([("batch_size",), ("embedding_dim",), ("hidden",), ("schedule", "steps")]),
       value=st.sampled_from([-5, 0, 10**12, 2**64, "x", None, 1.5, [10**11]]))
def test_regression_training_settings_are_checked_before_allocating(grid_data, tmp_path_factory, setting, value):
    if setting == ("schedule", "steps") and value == 10**12:
        return  # a valid (if long) run, not a bad setting
    if setting == ("hidden",) and not isinstance(value, list):
        value = [value]
    overrides = {setting[0]: value} if len(setting) == 1 else {setting[0]: {setting[1]: value}}
    out = tmp_path_factory.mktemp("train")
    with pytest.raises(ValueError) as e:
        mad.train_embedding(grid_data, out / "phi", preset="quick", **overrides)
    assert ".".join(setting) in str(e.value)
    assert "column" not in str(e.value)


def test_regression_a_bad_setting_is_named_by_its_path(grid_data, tmp_path):
    with pytest.raises(ValueError, match=r"`schedule\.steps`") as e:
        mad.train_embedding(grid_data, tmp_path / "phi", preset="quick", schedule={"steps": -5})
    assert "column" not in str(e.value)


def test_regression_a_spec_listing_a_layer_of_1e11_is_refused(grid_phi, grid_rho, workdir, tmp_path):
    for src, file, edit in [(workdir / "phi", "embedding.json", lambda v: v["network"]["sizes"].__setitem__(1, 10**11)),
                            (workdir / "rho", "dynamics.json", lambda v: v["network"]["head"]["sizes"].__setitem__(1, 10**11))]:
        dst = tmp_path / src.name
        shutil.copytree(src, dst)
        spec = json.loads((dst / file).read_text())
        edit(spec)
        (dst / file).write_text(json.dumps(spec))
        loader = mad.Embedding.load if file == "embedding.json" else mad.LatentDynamics.load
        with pytest.raises(ValueError, match="shape"):
            loader(dst)


def test_regression_a_policy_of_another_env_is_refused(grid_data, grid_phi, grid_rho, mad_bin, tmp_path):
    # A GCSL policy of GridWorld-v0 (4 actions, 2-wide observations) on MountainCar-v0
    # (3 actions, 2-wide observations) reached `PanicException: action Discrete(3) is not
    # in Discrete(3)`; Plan-Dist on a map of the same spaces ran silently.
    grid_data.save(tmp_path / "grid.npz")
    subprocess.run([str(mad_bin), "gcsl", "train", "--data", str(tmp_path / "grid.npz"),
                    "--out", str(tmp_path / "gcsl"), "--preset", "quick", "--steps", "20"],
                   check=True, capture_output=True)
    with pytest.raises(ValueError, match="GridWorld-v0"):
        mad.evaluate("MountainCar-v0", {"gcsl": f"gcsl:{tmp_path / 'gcsl'}"}, episodes=1)
    with pytest.raises(ValueError, match="trained on GridWorld-v0"):
        mad.evaluate("grid:maps/four_rooms.txt", {"plan": mad.PlanDist(grid_phi, grid_rho)}, episodes=1)
