#!/usr/bin/env bash
# The commands behind docs/results/ogbench/README.md, in the order they ran (the phases'
# scripts, folded into loops). Every step resumes (--resume), so rerunning continues.
# Needs: pip install ./python && pip install --no-deps ogbench==1.2.2 && pip install mujoco gymnasium tqdm imageio packaging
set -euo pipefail
cd "${1:-.}"
OG="python -m mad.ogbench"
short() { case $1 in medium) echo med;; large) echo large;; giant) echo giant;; esac; }
ALL=("medium navigate" "large navigate" "giant navigate" "medium stitch" "large stitch" "giant stitch")

# 1. The six datasets, regenerated with OGBench's protocol (seed 0; 1 M transitions each).
for mk in "${ALL[@]}"; do set -- $mk
  [ -f data/pm-$1-$2.npz ] || $OG generate --dataset pointmaze-$1-$2-v0 --seed 0 --out data/pm-$1-$2.npz
done

# 2. One run: train (φ then ρ, or GCBC) and OGBench's evaluation (5 tasks x 50 episodes).
run() { # recipe maze kind seed
  local d=pointmaze-$2-$3-v0 r=runs/$(short $2)-${3:0:3}-$1-s$4 m
  if [ "$1" = gcbc ]; then m="--method gcbc"; else m="--preset $1"; fi
  $OG train --data data/pm-$2-$3.npz --out $r --seed $4 $m --steps 20000 --resume
  $OG eval --model $r --dataset $d --seed $4 --episodes-per-task 50 --out $r/eval --resume
}

# 3. Calibration (GCBC) and mad's best preset (QRL on Fourier features) on medium-navigate.
run gcbc medium navigate 0
for s in 0 1 2; do run best medium navigate $s; done
run best large navigate 0; run best giant navigate 0
# 4. The recipe: φ alone on large-navigate, scored against BFS over the maze's cells.
python bench/ogbench_phi_ablation.py --data data/pm-large-navigate.npz --env pointmaze-large-v0 \
  --out runs/ablation-large.jsonl --steps 20000 \
  --variants paper,best-push100,best-scale0.25,best-scale0.05,paper-fourier0.05,best-push100-scale0.05
# 5. The paper's recipe, the chosen recipe ('pointmaze', the default) and GCBC everywhere.
run paper medium navigate 0; run paper large navigate 0
for mk in "${ALL[@]}"; do run pointmaze $mk 0; done
for mk in "${ALL[@]:1}"; do run gcbc $mk 0; done
# 6. The planner: action repeat and a longer horizon; the true simulator in place of ρ.
for v in "ar2 --action-repeat 2" "h10 --horizon 10" "ar4 --action-repeat 4"; do set -- $v
  $OG eval --model runs/med-nav-best-s0 --dataset pointmaze-medium-navigate-v0 --seed 0 --out runs/med-nav-best-s0/eval-$1 --resume "${@:2}"
done
$OG eval --model runs/large-nav-paper-s0 --dataset pointmaze-large-navigate-v0 --seed 0 --out runs/large-nav-paper-s0/eval-ar4 --resume --action-repeat 4
for r in "med-nav-pointmaze-s0 medium" "large-nav-pointmaze-s0 large"; do set -- $r
  $OG eval --model runs/$1 --dataset pointmaze-$2-navigate-v0 --seed 0 --episodes-per-task 10 --policy simulator --out runs/$1/eval-sim --resume
done
# 7. More seeds where the time allowed (see the README for which ran).
for s in 1 2; do run pointmaze medium navigate $s; run pointmaze large navigate $s; done
for mk in "${ALL[@]:2}"; do run paper $mk 0; done
for s in 1 2; do run gcbc medium navigate $s; done
for s in 1 2; do for mk in "${ALL[@]:2}"; do run pointmaze $mk $s; done; done

# 8. The table.
$OG table runs/*/eval runs/*/eval-* --out docs/results/ogbench/README.md
