#!/usr/bin/env bash
# The offline goal-reaching comparison (Fig. 4's protocol): on each task, collect 100
# random-policy trajectories, train φ and ρ (quick preset, EMBED_STEPS steps), GCSL and
# GCSL-TVP (paper preset), then evaluate Plan-Dist (Algorithm 1 and the authors' planner),
# GCSL and GCSL-TVP (sampling and greedy) and a random policy on the same goals for
# ENV_STEPS env steps each. Tables go to OUT/TASK/eval.txt, everything else beside them.
#
# usage: bench/goal_reaching.sh [OUT] [ENV_STEPS]   (default: runs/goal-reaching 100000)
# Needs `cargo build --release` first. About 25 minutes on one core here.
set -euo pipefail
MAD=${MAD:-target/release/mad}
OUT=${1:-runs/goal-reaching}
ENV_STEPS=${2:-100000}
EMBED_STEPS=${EMBED_STEPS:-10000}
SEED=${SEED:-0}
mkdir -p "$OUT"
# task name | env id | collect flags | eval flags
while IFS='|' read -r name env collect evalflags; do
  [ -z "$name" ] && continue
  d="$OUT/$name"; mkdir -p "$d"
  [ -f "$d/data.npz" ] || "$MAD" collect --env "$env" --episodes 100 --seed "$SEED" $collect --out "$d/data.npz"
  [ -f "$d/phi/embedding.json" ] || "$MAD" embed train --data "$d/data.npz" --out "$d/phi" --preset quick --steps "$EMBED_STEPS" --seed "$SEED" --overwrite
  [ -f "$d/rho/dynamics.json" ] || "$MAD" dynamics train --data "$d/data.npz" --embedding "$d/phi" --out "$d/rho" --preset quick --seed "$SEED" --overwrite
  [ -f "$d/gcsl/gcsl.json" ] || "$MAD" gcsl train --data "$d/data.npz" --out "$d/gcsl" --variant gcsl --seed "$SEED" --overwrite
  [ -f "$d/tvp/gcsl.json" ] || "$MAD" gcsl train --data "$d/data.npz" --out "$d/tvp" --variant tvp --seed "$SEED" --overwrite
  "$MAD" eval --env "$env" --env-steps "$ENV_STEPS" --seed "$SEED" $evalflags --out "$d/eval" --overwrite \
    --policy "plan_dist=plan-dist:$d/phi,$d/rho" --policy "plan_dist_authors=plan-dist-authors:$d/phi,$d/rho" \
    --policy "gcsl=gcsl:$d/gcsl,sample" --policy "gcsl_greedy=gcsl:$d/gcsl,greedy" \
    --policy "tvp=gcsl:$d/tvp,sample" --policy "tvp_greedy=gcsl:$d/tvp,greedy" --policy random | tee "$d/eval.txt"
done <<'TASKS'
gridworld-v1|GridWorld-v1||
gridworld-v0|GridWorld-v0|--max-steps 200|
four-rooms|grid:maps/four_rooms.txt|--max-steps 200|
sawyer|SawyerReachXYZ-v0|--discretize 5|--sawyer-threshold 0.01
TASKS
