#!/usr/bin/env bash
# The paper's reward-shaping experiment (Fig. 3, "Reward Shaping") and its Table 1 datasets:
# for each classic-control env, collect the dataset with the paper's learning collector,
# train φ on it, then train the agent with and without MAD shaping for 200 000 env steps
# over three seeds, and print Table 1's columns and the return table; curves go to
# OUT/ENV/returns.{png,svg}.
#
# usage: bench/reward_shaping.sh [OUT] [STEPS] [SEEDS...]   (default: runs/reward-shaping 200000 0 1 2)
# Needs `cargo build --release` first. About 25 minutes on one core of our 2-core machine.
set -euo pipefail
MAD=${MAD:-target/release/mad}
OUT=${1:-runs/reward-shaping}
STEPS=${2:-200000}
shift $(( $# < 2 ? $# : 2 ))
SEEDS=${*:-0 1 2}
EMBED_STEPS=${EMBED_STEPS:-20000}
mkdir -p "$OUT"
for spec in "MountainCar-v0 ddqn 100" "CartPole-v0 ddqn 200" "Acrobot-v1 ddqn 100" "Pendulum-v0 ddpg 100"; do
  set -- $spec
  env=$1 algo=$2 episodes=$3 dir="$OUT/$1"
  mkdir -p "$dir"
  [ -f "$dir/data.npz" ] || "$MAD" collect --env "$env" --policy "$algo" --episodes "$episodes" --seed 0 --out "$dir/data.npz"
  "$MAD" data info "$dir/data.npz" > "$dir/table1.txt"
  [ -f "$dir/phi/embedding.json" ] || "$MAD" embed train --data "$dir/data.npz" --out "$dir/phi" --steps "$EMBED_STEPS" --seed 0 --overwrite
  plain= shaped=
  for seed in $SEEDS; do
    [ -f "$dir/$algo-s$seed/agent.json" ] || "$MAD" agent train --algo "$algo" --env "$env" --env-steps "$STEPS" --seed "$seed" --out "$dir/$algo-s$seed" --overwrite
    [ -f "$dir/$algo-pr-s$seed/agent.json" ] || "$MAD" agent train --algo "$algo" --env "$env" --env-steps "$STEPS" --seed "$seed" --shaping "$dir/phi" --out "$dir/$algo-pr-s$seed" --overwrite
    plain="$plain${plain:+,}$dir/$algo-s$seed"
    shaped="$shaped${shaped:+,}$dir/$algo-pr-s$seed"
  done
  NAME=$(echo "$algo" | tr a-z A-Z)
  for ext in png svg; do
    "$MAD" agent plot --title "$env: $NAME vs $NAME-PR" --run "$NAME=$plain" --run "$NAME-PR=$shaped" --out "$dir/returns.$ext" > "$dir/returns.txt"
  done
  echo "== $env"; cat "$dir/table1.txt"; cat "$dir/returns.txt"
done
