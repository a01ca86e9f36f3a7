"""Shared fixtures: a small dataset and a φ and ρ trained on it once per session."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

import mad

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def repo() -> Path:
    return REPO


@pytest.fixture(scope="session")
def mad_bin() -> Path:
    """The `mad` CLI binary built by the Rust tests (`MAD_BIN` overrides); CI must have it."""
    path = Path(os.environ.get("MAD_BIN", REPO / "target" / "release" / "mad"))
    if not path.exists():
        if os.environ.get("CI"):
            pytest.fail(f"the mad CLI is not at {path}; build it with `cargo build --release -p mad-cli`")
        pytest.skip(f"the mad CLI is not built at {path}")
    return path


@pytest.fixture(scope="session")
def workdir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("mad")


@pytest.fixture(scope="session")
def grid_data() -> mad.Dataset:
    """100 random-policy trajectories of the 40×40 GridWorld (50 steps, its time limit)."""
    return mad.Dataset.collect("GridWorld-v0", 100, seed=0)


@pytest.fixture(scope="session")
def grid_phi(grid_data, workdir) -> mad.Embedding:
    return mad.train_embedding(grid_data, workdir / "phi", preset="quick", seed=0,
                               schedule={"steps": 1500})


@pytest.fixture(scope="session")
def grid_rho(grid_data, grid_phi, workdir) -> mad.LatentDynamics:
    return mad.train_dynamics(grid_data, grid_phi, workdir / "rho", preset="quick", seed=0)
