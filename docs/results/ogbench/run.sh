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
  $OG eval --model $r --dataset $d --seed $4 --episodes-per-task 50 --out $r/eval --resume --planner paper --action-repeat 1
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
for v in "ar2 --action-repeat 2" "h10 --horizon 10 --action-repeat 1" "ar4 --action-repeat 4"; do set -- $v
  $OG eval --model runs/med-nav-best-s0 --dataset pointmaze-medium-navigate-v0 --seed 0 --out runs/med-nav-best-s0/eval-$1 --resume --planner paper "${@:2}"
done
$OG eval --model runs/large-nav-paper-s0 --dataset pointmaze-large-navigate-v0 --seed 0 --out runs/large-nav-paper-s0/eval-ar4 --resume --planner paper --action-repeat 4
for r in "med-nav-pointmaze-s0 medium" "large-nav-pointmaze-s0 large"; do set -- $r
  $OG eval --model runs/$1 --dataset pointmaze-$2-navigate-v0 --seed 0 --episodes-per-task 10 --policy simulator --out runs/$1/eval-sim --resume
done
$OG train --data data/pm-large-navigate.npz --out runs/large-nav-gcbc100k-s0 --seed 0 --method gcbc --steps 100000 --resume
$OG eval --model runs/large-nav-gcbc100k-s0 --dataset pointmaze-large-navigate-v0 --seed 0 --out runs/large-nav-gcbc100k-s0/eval --resume --planner paper --action-repeat 1
# 7. The stitch recipe (QRL, push offset 100, Fourier σ = 0.05), after the ablation on large-stitch.
python bench/ogbench_phi_ablation.py --data data/pm-large-stitch.npz --env pointmaze-large-v0 \
  --out runs/ablation-large-stitch.jsonl --steps 20000 --variants best-push100-scale0.05
for mk in "${ALL[@]:3}"; do run pointmaze-qrl $mk 0; done
for mk in "${ALL[@]:3}"; do run paper $mk 0; done   # (giant-stitch did not run)
# 8. More seeds where the time allowed (see the README for which ran).
for s in 1 2; do run pointmaze medium navigate $s; run pointmaze large navigate $s; done
for s in 1 2; do run pointmaze giant navigate $s; run pointmaze-qrl medium stitch $s; run pointmaze-qrl large stitch $s; done
# 9. Action repeat 4 on every chosen run (the table's chosen rows), 8 on seed 0.
for r in runs/*-pointmaze-s* runs/*-pointmaze-qrl-s*; do
  b=$(basename $r); s=${b##*-s}
  case $b in med-nav*) d=medium-navigate;; large-nav*) d=large-navigate;; giant-nav*) d=giant-navigate;;
             med-sti*) d=medium-stitch;; large-sti*) d=large-stitch;; giant-sti*) d=giant-stitch;; esac
  $OG eval --model $r --dataset pointmaze-$d-v0 --seed $s --action-repeat 4 --out $r/eval-ar4 --resume --planner paper
done
for r in "med-nav-pointmaze-s0 medium" "giant-nav-pointmaze-s0 giant"; do set -- $r
  $OG eval --model runs/$1 --dataset pointmaze-$2-navigate-v0 --seed 0 --action-repeat 8 --out runs/$1/eval-ar8 --resume --planner paper
done

# 11. Session 27: the seeds the table lacked (GCBC, the paper's recipe, the stitch recipe on
#     giant-stitch, the true simulator), and φ trained 100 000 steps with the stitch recipe.
for s in 1 2; do for mk in "${ALL[@]}"; do run gcbc $mk $s; done; done
for s in 1 2; do run pointmaze-qrl giant stitch $s
  $OG eval --model runs/giant-sti-pointmaze-qrl-s$s --dataset pointmaze-giant-stitch-v0 --seed $s --action-repeat 4 --out runs/giant-sti-pointmaze-qrl-s$s/eval-ar4 --resume --planner paper
done
run paper giant stitch 0
for s in 1 2; do for mk in "${ALL[@]}"; do run paper $mk $s; done; done
for r in "med-nav-pointmaze-s1 medium-navigate 1" "large-nav-pointmaze-s1 large-navigate 1" \
         "med-nav-pointmaze-s2 medium-navigate 2" "large-nav-pointmaze-s2 large-navigate 2" \
         "med-sti-pointmaze-qrl-s0 medium-stitch 0" "large-sti-pointmaze-qrl-s0 large-stitch 0" \
         "giant-nav-pointmaze-s0 giant-navigate 0" \
         "med-sti-pointmaze-qrl-s1 medium-stitch 1" "med-sti-pointmaze-qrl-s2 medium-stitch 2"; do set -- $r
  $OG eval --model runs/$1 --dataset pointmaze-$2-v0 --seed $3 --episodes-per-task 10 --policy simulator --out runs/$1/eval-sim --resume
done
for r in "large large-stitch 0" "large large-stitch 1" "large large-stitch 2" "giant giant-stitch 0"; do set -- $r
  d=runs/$1-sti-pointmaze-qrl100k-s$3
  $OG train --data data/pm-$2.npz --out $d --seed $3 --preset pointmaze-qrl --steps 100000 --resume
  $OG eval --model $d --dataset pointmaze-$2-v0 --seed $3 --action-repeat 4 --out $d/eval-ar4 --resume --planner paper
done

# 12. Session 28: the stitch recipe with OGBench's QRL push (offset 500 at β = 0.01),
#     φ 100 000 steps; action repeat 4 (the chosen rows), 8 and every step.
og() { # maze kind seed steps: train, quality, eval with action repeat 4
  local d=pointmaze-$1-$2-v0 r=runs/$(short $1)-${2:0:3}-pointmaze-qrl-ogbench-$(($4/1000))k-s$3
  $OG train --data data/pm-$1-$2.npz --out $r --seed $3 --preset pointmaze-qrl-ogbench --steps $4 --resume
  $OG quality --model $r > $r/quality.txt
  $OG eval --model $r --dataset $d --seed $3 --action-repeat 4 --out $r/eval-ar4 --resume --planner paper
}
for s in 0 1 2; do for mk in "large stitch" "giant stitch" "medium stitch" "giant navigate"; do og $mk $s 100000; done; done
for s in 0 1 2; do og giant stitch $s 300000; done
for r in runs/large-sti-pointmaze-qrl-ogbench-100k-s* runs/giant-sti-pointmaze-qrl-ogbench-*-s*; do
  b=$(basename $r); s=${b##*-s}; case $b in large*) d=large-stitch;; giant*) d=giant-stitch;; esac
  $OG eval --model $r --dataset pointmaze-$d-v0 --seed $s --action-repeat 8 --out $r/eval-ar8 --resume --planner paper
  $OG eval --model $r --dataset pointmaze-$d-v0 --seed $s --out $r/eval --resume --planner paper --action-repeat 1
done
for s in 1 2; do $OG eval --model runs/giant-nav-pointmaze-s$s --dataset pointmaze-giant-navigate-v0 --seed $s \
  --action-repeat 8 --out runs/giant-nav-pointmaze-s$s/eval-ar8 --resume; done
python bench/ogbench_phi_ablation.py --data data/pm-large-stitch.npz --env pointmaze-large-v0 \
  --out runs/ablation-large-stitch.jsonl --steps 20000 --variants best-push500-beta0.01-scale0.05
og giant navigate 0 300000
for s in 0 1 2; do r=runs/giant-nav-pointmaze-qrl-ogbench-100k-s$s
  $OG eval --model $r --dataset pointmaze-giant-navigate-v0 --seed $s --action-repeat 8 --out $r/eval-ar8 --resume --planner paper; done
# Finer Fourier scales on giant-navigate (the walk stops by task 5's start for every φ): --config overrides.
echo '{"input_encoding": {"scale": 0.1}}' > s01.json; echo '{"input_encoding": {"scale": 0.1, "features": 128}}' > s01f128.json
for v in s01 s01f128; do r=runs/giant-nav-pointmaze-qrl-ogbench-$v-100k-s0
  $OG train --data data/pm-giant-navigate.npz --out $r --seed 0 --preset pointmaze-qrl-ogbench --config $v.json --steps 100000 --resume
  $OG eval --model $r --dataset pointmaze-giant-navigate-v0 --seed 0 --action-repeat 4 --out $r/eval-ar4 --resume --planner paper
done
# The true simulator on the seeds its rows lacked, with each dataset's chosen φ (stitch: the
# stitch recipe; giant-stitch at 300 000 steps), and giant-navigate's every-step row at seed 2.
for r in "large-sti-pointmaze-qrl-ogbench-100k large-stitch" "giant-sti-pointmaze-qrl-ogbench-300k giant-stitch" \
         "giant-nav-pointmaze giant-navigate"; do set -- $r
  for s in 0 1 2; do
    $OG eval --model runs/$1-s$s --dataset pointmaze-$2-v0 --seed $s --episodes-per-task 10 --policy simulator --out runs/$1-s$s/eval-sim --resume
  done
done
$OG eval --model runs/giant-nav-pointmaze-s2 --dataset pointmaze-giant-navigate-v0 --seed 2 --out runs/giant-nav-pointmaze-s2/eval --resume --planner paper --action-repeat 1
# Teleport (the stochastic maze, a seventh row): the chosen recipe, action repeat 4. The
# teleports draw from numpy's global RNG, which eval seeds per episode.
$OG generate --dataset pointmaze-teleport-navigate-v0 --seed 0 --out data/pm-teleport-navigate.npz
for s in 0 1 2; do r=runs/teleport-nav-pointmaze-s$s
  $OG train --data data/pm-teleport-navigate.npz --out $r --seed $s --preset pointmaze --steps 20000 --resume
  $OG eval --model $r --dataset pointmaze-teleport-navigate-v0 --seed $s --action-repeat 4 --out $r/eval-ar4 --resume --planner paper
done

# Which tasks fail: each evaluated φ's greedy walk down d̂ over the cells, beside each task's success.
python bench/ogbench_task_walks.py $(for d in runs/*/eval runs/*/eval-ar4 runs/*/eval-ar8; do
  case $d in *teleport*) ;; *) echo $d;; esac; done) --out docs/results/ogbench/task-walks.jsonl  # BFS has no teleports

# 13. The table, after every phase.
$OG table runs/*/eval runs/*/eval-* --out docs/results/ogbench/README.md
