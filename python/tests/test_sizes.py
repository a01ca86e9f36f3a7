"""Every Python function that takes a size, driven across {0, 1, −1, huge, NaN, ∞} under
hypothesis (issue 30): only ordinary exceptions come out (never a panic, an abort or a
kill), a size of 1 works where a size is what it names, and no file that existed before a
call is changed by it (nothing here passes ``overwrite``)."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import mad

SIZES = st.sampled_from([0, 1, -1, 10**12, float("nan"), float("inf")])
CASES = settings(max_examples=25, deadline=None, derandomize=True,
                 suppress_health_check=[HealthCheck.function_scoped_fixture])


def tree(root: Path) -> dict:
    """Every file under `root` with a hash of its bytes."""
    return {p: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(root.rglob("*")) if p.is_file()}


def cleanly(f, *args, **kwargs):
    """`f(...)`: its result, or None after an ordinary exception; anything else fails."""
    try:
        return f(*args, **kwargs)
    except Exception:
        return None
    except BaseException as e:  # PanicException and the like
        pytest.fail(f"{getattr(f, '__qualname__', f)}({args!r}, {kwargs!r}) raised {type(e).__name__}: {e}")


@pytest.fixture(scope="module")
def existing(tmp_path_factory) -> Path:
    """A run directory and a file that exist before every call, as a user's would."""
    d = tmp_path_factory.mktemp("existing")
    (d / "run").mkdir()
    (d / "run" / "config.json").write_text('{"kept": true}')
    (d / "data.npz").write_bytes(b"not to be lost")
    return d


@given(n=SIZES)
@example(n=1)
@CASES
def test_make_vec(n):
    env = cleanly(mad.make_vec, "GridWorld-v0", n)
    if n == 1:
        assert env is not None and env.num_envs == 1


@given(n=SIZES, steps=SIZES)
@example(n=1, steps=1)
@CASES
def test_collect(n, steps):
    data = cleanly(mad.Dataset.collect, "GridWorld-v0", n, max_steps=steps, seed=0)
    if n == 1 and steps == 1:
        assert data is not None and data.n_transitions == 1


@given(n_sequences=SIZES, horizon=SIZES, temperature=SIZES)
@example(n_sequences=1, horizon=1, temperature=1)
@CASES
def test_plan_dist(grid_phi, grid_rho, n_sequences, horizon, temperature):
    plan = cleanly(mad.PlanDist, grid_phi, grid_rho, n_sequences=n_sequences, horizon=horizon,
                   temperature=temperature)
    if n_sequences == 1 and horizon == 1 and temperature == 1:
        assert plan is not None and plan.config["horizon"] == 1


@given(episodes=st.one_of(SIZES, st.none()), env_steps=st.one_of(SIZES, st.none()))
@example(episodes=1, env_steps=None)
@CASES
def test_evaluate(episodes, env_steps):
    out = cleanly(mad.evaluate, "GridWorld-v0", {"random": "random"}, episodes=episodes,
                  env_steps=env_steps)
    if episodes == 1 and env_steps is None:
        assert out is not None


@given(steps=SIZES, batch=SIZES, threads=SIZES)
@example(steps=1, batch=1, threads=1)
@CASES
def test_trainers(grid_data, grid_phi, existing, tmp_path_factory, steps, batch, threads):
    before = tree(existing)
    fresh = tmp_path_factory.mktemp("fresh")
    schedule = {"steps": steps, "log_every": 1, "checkpoint_every": None, "threads": threads}
    for out in (existing / "run", fresh / "phi"):
        cleanly(mad.train_embedding, grid_data, out, preset="quick", schedule=schedule, batch_size=batch)
        cleanly(mad.train_dynamics, grid_data, grid_phi, out, preset="quick",
                schedule={**schedule, "threads": threads}, batch_size=batch)
        cleanly(mad.train_gcsl, grid_data, out, preset="quick",
                schedule={**schedule, "threads": 1}, batch_size=batch)
    assert tree(existing) == before
    if steps == 1 and batch == 1 and threads == 1:
        assert (fresh / "phi" / "embedding.json").exists()
