#!/usr/bin/env bash
# The exact-distance probe (issue 31): Algorithm 1 through copies of the true simulator with
# the maze's exact shortest-path distance (mad.ogbench.mazes.Geodesic) in place of φ, on
# OGBench's 5 tasks of each PointMaze env, 50 episodes each, every step (no action repeat).
# φ plays no part; the run each eval names only supplies ρ's candidate actions ({−1, 0, 1}²),
# so it is trained on a two-episode file for a few steps. The teleport maze is left out:
# the exact distance here knows no teleports.
#   bash docs/results/exact-probe/run.sh [OUT] [SEEDS]
set -euo pipefail
out="${1:-runs/exact-probe}"; seeds="${2:-0}"
mkdir -p "$out"
for maze in medium large giant; do
  ds="pointmaze-$maze-navigate-v0"
  python -m mad.ogbench generate --dataset "$ds" --out "$out/$maze.npz" --episodes 2 --episode-rows 50 --overwrite
  python -m mad.ogbench train --data "$out/$maze.npz" --out "$out/$maze-run" --steps 10 --dynamics-steps 10 --overwrite > /dev/null
  for seed in $seeds; do
    python -m mad.ogbench eval --model "$out/$maze-run" --dataset "$ds" --policy exact --seed "$seed" \
      --episodes-per-task 50 --out "$out/$maze-exact-s$seed" --resume
  done
done
python -m mad.ogbench table "$out"/*-exact-s* --out docs/results/exact-probe/README.md
