#!/usr/bin/env bash
# Build the Python package into a fresh virtualenv and run its tests (CI runs this after
# the Rust tests, which build the `mad` CLI that some tests compare against).
#   python/test.sh [pytest args...]
# PYTHON picks the interpreter (default python3); MAD_BIN the CLI (default target/release/mad).
set -euo pipefail
cd "$(dirname "$0")/.."
venv="$(mktemp -d)/venv"
trap 'rm -rf "$(dirname "$venv")"' EXIT
"${PYTHON:-python3}" -m venv "$venv"
# The package builds into python/target/ of its own (pyproject.toml), so that a `pip
# install ./python` never collides with a cargo build of the checkout; here, right after
# the Rust tests built the workspace, it reuses target/ instead of building everything again.
MATURIN_PEP517_ARGS="--target-dir $PWD/target" \
  "$venv/bin/pip" install --quiet --disable-pip-version-check ./python pytest hypothesis
# OGBench's envs for mad.ogbench's tests: ogbench itself without its pinned extras, what
# its locomaze envs import, and dm_control, which its manipulation envs build scenes with.
"$venv/bin/pip" install --quiet --disable-pip-version-check --no-deps ogbench==1.2.2
"$venv/bin/pip" install --quiet --disable-pip-version-check mujoco gymnasium tqdm imageio packaging dm_control
export MAD_BIN="${MAD_BIN:-$PWD/target/release/mad}"
"$venv/bin/python" -m pytest -q -p no:cacheprovider python/tests "$@"
