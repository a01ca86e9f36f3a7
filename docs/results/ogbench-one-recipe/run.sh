#!/usr/bin/env bash
# One setting for all eight PointMaze datasets, chosen on validation tasks only (issue 31);
# the commands behind README.md, in the order they ran. Every step resumes.
#   bash docs/results/ogbench-one-recipe/run.sh WORKDIR   (from the repository root)
# Needs: pip install ./python && pip install --no-deps ogbench==1.2.2 && pip install mujoco gymnasium tqdm imageio packaging
set -euo pipefail
REPO=$(pwd)
W=${1:?the work directory}
mkdir -p "$W/runs" && cd "$W"
OG="python -m mad.ogbench"
ALL="medium-navigate large-navigate giant-navigate medium-stitch large-stitch giant-stitch teleport-navigate teleport-stitch"
short() { case $1 in medium-navigate) echo med-nav;; large-navigate) echo large-nav;; giant-navigate) echo giant-nav;;
  medium-stitch) echo med-sti;; large-stitch) echo large-sti;; giant-stitch) echo giant-sti;;
  teleport-navigate) echo tele-nav;; teleport-stitch) echo tele-sti;; esac; }

# 1. The eight datasets, regenerated with OGBench's protocol (seed 0; 1 M transitions each).
for d in $ALL; do [ -f pm-$d.npz ] || $OG generate --dataset pointmaze-$d-v0 --seed 0 --out pm-$d.npz; done

# 2. The candidates at seed 0: both recipes on every dataset (the navigate recipe at its
#    20 000 steps, the stitch recipe at its 100 000), ρ with the paper's preset.
train() { # dataset recipe seed
  local st=100000; [ "$2" = pointmaze ] && st=20000
  $OG train --data pm-$1.npz --out runs/$(short $1)-$2-s$3 --seed $3 --preset $2 --steps $st --resume > /dev/null
}
for d in $ALL; do for r in pointmaze pointmaze-qrl-ogbench; do train $d $r 0; done; done

# 3. Every (recipe, planner setting) on each maze's 10 validation tasks, 10 episodes each;
#    the highest mean over the eight datasets is the one setting.
python "$REPO/bench/ogbench_select.py" eval --runs runs --seed 0
# 3b. MadDist (the MAD authors' 2025 objective) on every dataset, and TDMadDist on
#     giant- and teleport-navigate (what the time allowed: not in the mean); their
#     validation rows.
# 3c. Round 4 (jump pads and traps in the jump model) changed what `jumps` does on the two
#     teleport mazes only: their `val-graph-*-jumps` evaluations were removed and run again
#     by the `eval` above (`--datasets teleport-navigate,teleport-stitch
#     --settings graph-k8-jumps,graph-s4-jumps`).
for d in $ALL; do
  $OG train --data pm-$d.npz --out runs/$(short $d)-maddist-s0 --seed 0 --preset maddist --steps 20000 --resume > /dev/null
done
for d in giant-navigate teleport-navigate; do
  $OG train --data pm-$d.npz --out runs/$(short $d)-td-maddist-s0 --seed 0 --preset td-maddist --steps 20000 --resume > /dev/null
done
python "$REPO/bench/ogbench_select.py" eval --runs runs --seed 0
python "$REPO/bench/ogbench_select.py" table --runs runs --seed 0 --out "$REPO/docs/results/ogbench-one-recipe/selection.jsonl"

# 4. The one setting (what `train` and `eval` do given no recipe or planner flags) on
#    OGBench's five test tasks, 50 episodes each, seeds 0, 1, 2; then the table.
for s in 0 1 2; do for d in $ALL; do
  r=runs/$(short $d)-pointmaze-s$s
  $OG train --data pm-$d.npz --out $r --seed $s --resume > /dev/null
  $OG eval --model $r --dataset pointmaze-$d-v0 --seed $s --out $r/test-final --resume
done; done
# (After round 4 the teleport mazes' test-final evaluations were run again the same way;
#  the six others are unchanged, their data having no jumps.)
$OG table runs/*-pointmaze-s[012]/test-final --out "$REPO/docs/results/ogbench-one-recipe/README.md"
