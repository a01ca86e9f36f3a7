#!/usr/bin/env bash
# OGBench manipulation with mad (issue 32): cube-single-play regenerated with OGBench's
# protocol, Plan-Dist with the family's defaults (φ recipe `manipspace`, ρ `paper`, planner
# `cem`) over 3 seeds, GCBC beside it as the calibration, the true-simulator probe (φ alone)
# on a subset, φ's held-out quality, and the table. Every default is the family's; nothing
# was chosen on the five evaluation tasks.
#   bash docs/results/ogbench-manip/run.sh [DATA_DIR] [RUNS_DIR]
set -euo pipefail
data="${1:-data}"; runs="${2:-runs/manip}"
ds=cube-single-play-v0
mkdir -p "$data" "$runs"
[ -f "$data/cube-single-play-s0.npz" ] || \
  python -m mad.ogbench generate --dataset "$ds" --seed 0 --out "$data/cube-single-play-s0.npz"
for seed in 0 1 2; do
  python -m mad.ogbench train --data "$data/cube-single-play-s0.npz" --out "$runs/cs-s$seed" --seed "$seed" --resume
  python -m mad.ogbench quality --model "$runs/cs-s$seed" --json > "$runs/cs-s$seed/quality.json"
  python -m mad.ogbench eval --model "$runs/cs-s$seed" --dataset "$ds" --seed "$seed" --out "$runs/cs-s$seed/eval" --resume
done
# GCBC, the calibration against OGBench's GCBC (6 ± 2). First as it was until stop 38:
# GCSL's classifier over 5 values per action axis (gcbc-grid.json holds those settings).
python -m mad.ogbench train --data "$data/cube-single-play-s0.npz" --out "$runs/cs-gcbc-s0" --method gcbc --seed 0 \
  --config docs/results/ogbench-manip/gcbc-grid.json --resume
python -m mad.ogbench eval --model "$runs/cs-gcbc-s0" --dataset "$ds" --seed 0 --out "$runs/cs-gcbc-s0/eval" --resume
# Then the family's GCBC, OGBench's settings (a Gaussian head on raw actions), at a tenth of
# OGBench's 10^6 steps.
python -m mad.ogbench train --data "$data/cube-single-play-s0.npz" --out "$runs/cs-gcbcg-s0" --method gcbc --seed 0 \
  --steps 100000 --resume
python -m mad.ogbench eval --model "$runs/cs-gcbcg-s0" --dataset "$ds" --seed 0 --out "$runs/cs-gcbcg-s0/eval" --resume
# OGBench's own GCBC on the same file (needs OGBench's repository for impls/, and JAX):
#   python bench/ogbench_gcbc_reference.py --impls OGBENCH/impls --dataset "$ds" \
#     --data "$data/cube-single-play-s0.npz" --steps 100000 --eval-every 25000 --out "$runs/gcbc-reference.jsonl"
#   and on puzzle-3x3 (stop 40): --dataset puzzle-3x3-play-v0 --data "$data/puzzle-3x3-play-s0.npz" --steps 25000 \
#     --eval-every 25000 --out "$runs/gcbc-reference-puzzle.jsonl"
# The true-simulator probe: Algorithm 1 through the env's own step, φ of seed 0 as the distance.
python -m mad.ogbench eval --model "$runs/cs-s0" --dataset "$ds" --policy simulator --seed 0 \
  --episodes-per-task 4 --out "$runs/cs-s0/eval-simulator" --resume
# CEM seeded with 16 of the data's action sequences near the state (10 episodes per task).
python -m mad.ogbench eval --model "$runs/cs-s0" --dataset "$ds" --seed 0 --guide 16 \
  --episodes-per-task 10 --out "$runs/cs-s0/eval-guided16" --resume
# Graph subgoals from the training data, reached by CEM (10 episodes per task). The graph
# planner's default edge rule (1.75 steps) joins none of cube-single's or scene's waypoints,
# and is refused since stop 39 (until then these rows planned straight to the goal): edges
# to each waypoint's 8 nearest and no detour allowance, PointMaze's one setting.
graph='{"graph": {"edges": {"kind": "nearest", "k": 8}, "n_waypoints": 4096, "detour": 0.0}}'
python -m mad.ogbench eval --model "$runs/cs-s0" --dataset "$ds" --seed 0 --planner graph-cem \
  --planner-settings "$graph" --episodes-per-task 10 --out "$runs/cs-s0/eval-graph-cem-k8d0" --resume
# φ beside the recipe's (seed 0, 100 000 steps each, the same ρ preset), measured on held-out
# order and with graph-cem: mad's TD objective (the Bellman bound and the push), and QRL's
# objective through an IQE quasimetric head in place of L1.
for v in td iqe; do
  python -m mad.ogbench train --data "$data/cube-single-play-s0.npz" --out "$runs/cs-$v-s0" --seed 0 \
    --config docs/results/ogbench-manip/phi-$v.json --resume
  python -m mad.ogbench quality --model "$runs/cs-$v-s0" --json > "$runs/cs-$v-s0/quality.json"
  python -m mad.ogbench eval --model "$runs/cs-$v-s0" --dataset "$ds" --seed 0 --planner graph-cem \
    --planner-settings "$graph" --episodes-per-task 10 --out "$runs/cs-$v-s0/eval-graph-cem-k8d0" --resume
done
# The goal-set and graph-subgoal probes (bench/ogbench_manip_goalset.py): Plan-Dist, and
# Algorithm 1 through the true simulator, toward every dataset state whose cube is at the
# goal's; GCBC toward the graph's subgoals.
probe="python bench/ogbench_manip_goalset.py --model $runs/cs-s0 --data $data/cube-single-play-s0.npz --gcbc $runs/cs-gcbcg-s0"
[ -d "$runs/cs-s0/goalset" ] || $probe --probes plan-dist-goalset,simulator-goalset --out "$runs/cs-s0/goalset"
[ -d "$runs/cs-s0/goalset-sl1" ] || $probe --probes simulator-subgoals --speed-limit 1.0 --out "$runs/cs-s0/goalset-sl1"
# φ's pairs: d̂ where only the cube moved, for the recipe's φ and the two beside it.
for m in cs-s0 cs-td-s0 cs-iqe-s0; do
  [ -d "$runs/$m/phi-pairs" ] || python bench/ogbench_manip_goalset.py --model "$runs/$m" \
    --data "$data/cube-single-play-s0.npz" --probes phi-pairs --out "$runs/$m/phi-pairs"
done
# GCBC toward the goal and toward the graph's subgoals, 20 episodes per task.
[ -d "$runs/cs-s0/goalset-gcbc20" ] || $probe --probes gcbc-goal,gcbc-subgoals --episodes 20 --out "$runs/cs-s0/goalset-gcbc20"
for sl in 1.0 2.0; do
  [ -d "$runs/cs-s0/goalset-gcbc20-sl$sl" ] || \
    $probe --probes gcbc-subgoals --speed-limit $sl --episodes 20 --out "$runs/cs-s0/goalset-gcbc20-sl$sl"
done
# Plan-Dist through the speed-limited graph (slack 1 and 2; and 2 with 16 guided draws).
for sl in 1.0 2.0; do
  python -m mad.ogbench eval --model "$runs/cs-s0" --dataset "$ds" --seed 0 --planner graph-cem --episodes-per-task 10 \
    --planner-settings "{\"graph\": {\"edges\": {\"kind\": \"nearest\", \"k\": 8}, \"n_waypoints\": 4096, \"detour\": 0.0, \"speed_limit\": $sl}}" \
    --out "$runs/cs-s0/eval-graph-cem-k8d0-sl$sl" --resume
done
python -m mad.ogbench eval --model "$runs/cs-s0" --dataset "$ds" --seed 0 --planner graph-cem --guide 16 --episodes-per-task 10 \
  --planner-settings '{"graph": {"edges": {"kind": "nearest", "k": 8}, "n_waypoints": 4096, "detour": 0.0, "speed_limit": 2.0}}' \
  --out "$runs/cs-s0/eval-graph-cem-k8d0-sl2-guide16" --resume
# Scene-play, a first probe at seed 0 (10 episodes per task): the family's defaults (CEM),
# graph subgoals reached by CEM, and GCBC.
[ -f "$data/scene-play-s0.npz" ] || \
  python -m mad.ogbench generate --dataset scene-play-v0 --seed 0 --out "$data/scene-play-s0.npz"
for seed in 0 1 2; do
  python -m mad.ogbench train --data "$data/scene-play-s0.npz" --out "$runs/scene-s$seed" --seed $seed --resume
  python -m mad.ogbench eval --model "$runs/scene-s$seed" --dataset scene-play-v0 --seed $seed \
    --episodes-per-task 10 --out "$runs/scene-s$seed/eval10" --resume
done
python -m mad.ogbench eval --model "$runs/scene-s0" --dataset scene-play-v0 --seed 0 --planner graph-cem \
  --planner-settings "$graph" --episodes-per-task 10 --out "$runs/scene-s0/eval10-graph-cem-k8d0" --resume
python -m mad.ogbench train --data "$data/scene-play-s0.npz" --out "$runs/scene-gcbc-s0" --method gcbc --seed 0 \
  --config docs/results/ogbench-manip/gcbc-grid.json --resume
python -m mad.ogbench eval --model "$runs/scene-gcbc-s0" --dataset scene-play-v0 --seed 0 \
  --episodes-per-task 10 --out "$runs/scene-gcbc-s0/eval10" --resume
# Puzzle-3x3-play and cube-double-play: the data, and a first probe of each (seed 0, 10
# episodes per task, the family's defaults).
for d in puzzle-3x3-play cube-double-play; do
  [ -f "$data/$d-s0.npz" ] || python -m mad.ogbench generate --dataset $d-v0 --seed 0 --out "$data/$d-s0.npz"
done
for seed in 0 1 2; do
  python -m mad.ogbench train --data "$data/puzzle-3x3-play-s0.npz" --out "$runs/puzzle-s$seed" --seed $seed --resume
  python -m mad.ogbench eval --model "$runs/puzzle-s$seed" --dataset puzzle-3x3-play-v0 --seed $seed \
    --episodes-per-task 10 --out "$runs/puzzle-s$seed/eval10" --resume
  # OGBench's protocol in full: 50 episodes per task (stop 40).
  python -m mad.ogbench eval --model "$runs/puzzle-s$seed" --dataset puzzle-3x3-play-v0 --seed $seed \
    --out "$runs/puzzle-s$seed/eval" --resume
  python -m mad.ogbench train --data "$data/cube-double-play-s0.npz" --out "$runs/cd-s$seed" --seed $seed --resume
  python -m mad.ogbench eval --model "$runs/cd-s$seed" --dataset cube-double-play-v0 --seed $seed \
    --episodes-per-task 10 --out "$runs/cd-s$seed/eval10" --resume
done
# Stop 40: can a local planner over φ follow the data's own grasps? Segments of fresh play
# (seed 1000) in which the arm reaches, grasps and carries the cube; each policy follows
# the segment's state 5 steps ahead (bench/ogbench_manip_track.py). First Algorithm 1 over
# ρ's grid, Plan-Dist and GCBC at four leads; then the cross-entropy method through the
# true simulator, scored by φ and by a raw control distance.
track="python bench/ogbench_manip_track.py --model $runs/cs-s0"
[ -d "$runs/cs-s0/track" ] || $track --gcbc "$runs/cs-gcbcg-s0" --policies data,simulator,plan-dist,gcbc \
  --out "$runs/cs-s0/track"
[ -d "$runs/cs-s0/track-cem" ] || $track --segments 10 --policies data,simulator-cem,simulator-cem-raw --leads 5 \
  --out "$runs/cs-s0/track-cem"
# φ's local order (no policy: the rank of the data's action among uniform ones) for the
# recipe's φ, the two of stop 39 and three more objectives (100 000 steps each).
for v in paper contrastive paper-w16 paper-w32 paper-w64; do
  python -m mad.ogbench train --data "$data/cube-single-play-s0.npz" --out "$runs/cs-$v-s0" --seed 0 --preset paper \
    --config docs/results/ogbench-manip/phi-$v.json --resume
done
python -m mad.ogbench train --data "$data/cube-single-play-s0.npz" --out "$runs/cs-paper-w16-s1" --seed 1 --preset paper \
  --config docs/results/ogbench-manip/phi-paper-w16.json --resume
python -m mad.ogbench train --data "$data/cube-single-play-s0.npz" --out "$runs/cs-maddist-w16-s0" --seed 0 --preset paper \
  --config docs/results/ogbench-manip/phi-maddist-w16.json --resume
for m in cs-s0 cs-s1 cs-td-s0 cs-iqe-s0 cs-paper-s0 cs-contrastive-s0 cs-paper-w16-s0; do
  [ -d "$runs/$m/local-order" ] || python bench/ogbench_manip_track.py --model "$runs/$m" --policies "" \
    --out "$runs/$m/local-order"
done
# Plan-Dist through each φ's ρ following the segments (10 of them), and CEM through the
# true simulator over the windowed φ.
for m in cs-paper-s0 cs-contrastive-s0 cs-maddist-w16-s0 cs-paper-w16-s0 cs-paper-w16-s1 cs-paper-w32-s0 cs-paper-w64-s0; do
  [ -d "$runs/$m/track-pd" ] || python bench/ogbench_manip_track.py --model "$runs/$m" --segments 10 \
    --policies plan-dist --leads 1,5,20,end --out "$runs/$m/track-pd"
done
[ -d "$runs/cs-paper-w16-s0/track-cem" ] || python bench/ogbench_manip_track.py --model "$runs/cs-paper-w16-s0" \
  --segments 10 --policies simulator-cem --leads 5 --out "$runs/cs-paper-w16-s0/track-cem"
# The windowed φ on the tasks: CEM toward the goal, and graph-cem with and without the
# speed limit (10 episodes per task); then the recipe's speed-limited graph routing with
# the windowed φ's Plan-Dist making the local moves.
w16="$runs/cs-paper-w16-s0"
python -m mad.ogbench eval --model "$w16" --dataset "$ds" --seed 0 --episodes-per-task 10 --out "$w16/eval10" --resume
python -m mad.ogbench eval --model "$w16" --dataset "$ds" --seed 0 --planner graph-cem --planner-settings "$graph" \
  --episodes-per-task 10 --out "$w16/eval-graph-cem-k8d0" --resume
python -m mad.ogbench eval --model "$w16" --dataset "$ds" --seed 0 --planner graph-cem --episodes-per-task 10 \
  --planner-settings '{"graph": {"edges": {"kind": "nearest", "k": 8}, "n_waypoints": 4096, "detour": 0.0, "speed_limit": 1.0}}' \
  --out "$w16/eval-graph-cem-k8d0-sl1.0" --resume
w64="$runs/cs-paper-w64-s0"
python -m mad.ogbench eval --model "$w64" --dataset "$ds" --seed 0 --episodes-per-task 10 --out "$w64/eval10" --resume
python -m mad.ogbench eval --model "$w64" --dataset "$ds" --seed 0 --planner graph-cem --planner-settings "$graph" \
  --episodes-per-task 10 --out "$w64/eval-graph-cem-k8d0" --resume
[ -d "$runs/cs-s0/goalset-pdlocal-sl1" ] || python bench/ogbench_manip_goalset.py --model "$runs/cs-s0" \
  --data "$data/cube-single-play-s0.npz" --local "$w16" --probes plan-dist-subgoals --speed-limit 1.0 \
  --out "$runs/cs-s0/goalset-pdlocal-sl1"
# Stop 41. φ's held-out temporal order (quality); the windowed fit with a push beside it (bounds+push,
# fit window 16, push weights 1, 0.05, 0.01); the stitched-trajectory graph probe over the
# windowed φ at 3 seeds (seed 0 also at 50 episodes per task with the episodes seeded 1, and
# with CEM through the true simulator for the local moves).
for w in 1 0.05 0.01; do
  cfg="$runs/phi-bounds-push-w16-p$w.json"
  python - "$w" > "$cfg" <<'PY'
import json, sys
c = json.load(open("docs/results/ogbench-manip/phi-bounds-push-w16.json"))
c["objective"]["push_weight"] = float(sys.argv[1])
print(json.dumps(c))
PY
  python -m mad.ogbench train --data "$data/cube-single-play-s0.npz" --out "$runs/cs-bpw16-p$w-s0" --seed 0 --preset paper \
    --config "$cfg" --resume
  [ -d "$runs/cs-bpw16-p$w-s0/track-pd" ] || python bench/ogbench_manip_track.py --model "$runs/cs-bpw16-p$w-s0" \
    --segments 10 --policies plan-dist --leads 1,5,20,end --out "$runs/cs-bpw16-p$w-s0/track-pd"
done
for m in cs-s0 cs-paper-w16-s0 cs-bpw16-p1-s0 cs-bpw16-p0.05-s0 cs-bpw16-p0.01-s0; do
  python -m mad.ogbench quality --model "$runs/$m" --json > "$runs/$m/quality.json"
done
for seed in 1 2; do
  python -m mad.ogbench train --data "$data/cube-single-play-s0.npz" --out "$runs/cs-paper-w16-s$seed" --seed "$seed" \
    --preset paper --config docs/results/ogbench-manip/phi-paper-w16.json --resume
done
stitch="python bench/ogbench_manip_stitch.py --data $data/cube-single-play-s0.npz"
for seed in 0 1 2; do
  [ -d "$runs/cs-paper-w16-s$seed/stitch" ] || $stitch --model "$runs/cs-paper-w16-s$seed" --seed "$seed" \
    --out "$runs/cs-paper-w16-s$seed/stitch"
done
[ -d "$w16/stitch-50-s1" ] || $stitch --model "$w16" --seed 1 --episodes 50 --out "$w16/stitch-50-s1"
for ap in 10 5; do
  [ -d "$w16/stitch-arm$ap" ] || $stitch --model "$w16" --arm-pace "$ap" --out "$w16/stitch-arm$ap"
done
[ -d "$w16/stitch-simulator-cem" ] || $stitch --model "$w16" --local simulator-cem --episodes 2 \
  --out "$w16/stitch-simulator-cem"
# Stop 41, continued on a fresh machine (the data regenerated and the three windowed φ and
# ρ retrained by the lines above, the replan rows rerun with them): holding to the route.
for seed in 0 1 2; do
  [ -d "$runs/cs-paper-w16-s$seed/stitch-commit" ] || $stitch --model "$runs/cs-paper-w16-s$seed" --seed "$seed" \
    --route commit --out "$runs/cs-paper-w16-s$seed/stitch-commit"
done
# The commit route through the true simulator (stopped after tasks 1-3's first 2 episodes).
[ -d "$w16/stitch-commit-simulator-cem" ] || $stitch --model "$w16" --route commit --local simulator-cem \
  --episodes 2 --tasks 1,2,3 --out "$w16/stitch-commit-simulator-cem"
# One variant of the committed route on seed $1's windowed φ, named $2 (its folder
# stitch-commit-$2), with the stitch probe's flags after them.
commit_variant() {
  local seed=$1 name=$2
  shift 2
  [ -d "$runs/cs-paper-w16-s$seed/stitch-commit-$name" ] || $stitch --model "$runs/cs-paper-w16-s$seed" \
    --seed "$seed" --route commit "$@" --out "$runs/cs-paper-w16-s$seed/stitch-commit-$name"
}
# Stop 42: what moves along the committed route: a hint of the data's next actions to CEM,
# the data's own actions replayed (a diagnostic, not Plan-Dist), and a walk toward the
# node's arm with the cubes where they lie; then CEM acting on its best-scored draw,
# without and with the hint.
best='{"cem": {"act_on_best": true}}'
for seed in 0 1 2; do
  commit_variant "$seed" hinted --track-with hinted
  commit_variant "$seed" data --track-with data
  commit_variant "$seed" arm --walk-to arm
  commit_variant "$seed" stones --walk-to stones
  commit_variant "$seed" best --planner-settings "$best"
  commit_variant "$seed" hinted-best --track-with hinted --planner-settings "$best"
done
# Stop 43: does ρ rank the data's own motion first among its neighbours', by each score
# (bench/ogbench_manip_rank.py), and the route with CEM scored by the least d̂ (3 seeds) and
# with the data's motions as every decision's candidates (--draws data, seed 0).
least='{"cem": {"score": "least"}}'
for seed in 0 1 2; do
  for lead in 5 16 33; do
    [ -f "$runs/cs-paper-w16-s$seed/rank-lead$lead.json" ] || python bench/ogbench_manip_rank.py \
      --model "$runs/cs-paper-w16-s$seed" --data "$data/cube-single-play-s0.npz" \
      --validation "$data/cube-single-play-s0-val.npz" --states 300 --lead "$lead" --horizons 33 --seed "$seed" \
      --out "$runs/cs-paper-w16-s$seed/rank-lead$lead.json"
  done
  commit_variant "$seed" least --planner-settings "$least"
  commit_variant "$seed" hinted-least --track-with hinted --planner-settings "$least"
done
commit_variant 0 draws --draws data
commit_variant 0 draws-hinted --draws data --track-with hinted
commit_variant 0 draws-stones --draws data --walk-to stones
commit_variant 0 draws-arm --draws data --walk-to arm
commit_variant 0 draws-hinted-h8 --draws data --track-with hinted --planner-settings '{"horizon": 8}'
commit_variant 0 draws-hinted-least --draws data --track-with hinted --planner-settings "$least"
python -m mad.ogbench eval --model "$w16" --dataset "$ds" --seed 0 --episodes-per-task 10 \
  --planner-settings "$least" --out "$w16/eval10-least" --resume
# Stop 43: what limits cube-double and puzzle-3x3: Plan-Dist, the true-simulator probe and ρ
# against the true step, on seed 0's φ and ρ (2 episodes per task).
for m in cd-s0:cube-double-play puzzle-s0:puzzle-3x3-play; do
  run=${m%%:*}; d=${m#*:}
  python -m mad.ogbench eval --model "$runs/$run" --dataset "$d-v0" --seed 0 --episodes-per-task 2 \
    --out "$runs/$run/eval2" --resume
  python -m mad.ogbench eval --model "$runs/$run" --dataset "$d-v0" --seed 0 --policy simulator \
    --episodes-per-task 2 --out "$runs/$run/eval2-simulator" --resume
  [ -f "$runs/$run/rho-probe.jsonl" ] || python bench/ogbench_manip_probe.py --model "$runs/$run" --tasks 1,2,3,4,5 \
    --steps 0 > "$runs/$run/rho-probe.jsonl"
done
# The stitched route on cube-double, over a windowed φ trained as cube-single's.
python -m mad.ogbench train --data "$data/cube-double-play-s0.npz" --out "$runs/cd-paper-w16-s0" --seed 0 --preset paper \
  --config docs/results/ogbench-manip/phi-paper-w16.json --resume
cdstitch="python bench/ogbench_manip_stitch.py --data $data/cube-double-play-s0.npz --model $runs/cd-paper-w16-s0 --route commit"
[ -d "$runs/cd-paper-w16-s0/stitch-commit" ] || $cdstitch --out "$runs/cd-paper-w16-s0/stitch-commit"
[ -d "$runs/cd-paper-w16-s0/stitch-commit-least" ] || $cdstitch --planner-settings "$least" \
  --out "$runs/cd-paper-w16-s0/stitch-commit-least"
python -m mad.ogbench table "$runs"/cs-s*/eval "$runs"/cs-gcbc-s0/eval "$runs"/cs-gcbcg-s0/eval "$runs"/cs-s0/eval-simulator \
  "$runs"/cs-s0/eval-guided16 "$runs"/cs-s0/eval-graph-cem-k8d0* "$runs"/cs-{td,iqe}-s0/eval-graph-cem-k8d0 \
  "$runs"/scene-s*/eval10 "$runs"/scene-s0/eval10-graph-cem-k8d0 "$runs"/scene-gcbc-s0/eval10 "$runs"/puzzle-s*/eval "$runs"/cd-s*/eval10 \
  "$runs"/cs-paper-w{16,64}-s0/eval10 "$runs"/cs-paper-w{16,64}-s0/eval-graph-cem-k8d0* \
  --out docs/results/ogbench-manip/README.md
