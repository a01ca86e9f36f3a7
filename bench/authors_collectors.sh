#!/usr/bin/env bash
# Table 1's datasets recollected over several seeds by a learning collector, for
# bench/authors_collectors_table.py to set beside the authors' committed files:
# OUT/ENV/sSEED.npz for CartPole-v0 (DQN, 200 episodes), MountainCar-v0 and Acrobot-v1
# (DQN, 100) and Pendulum-v0 (DDPG, 100), the sizes of the committed files.
#
# COLLECTOR=authors (the default) runs `--collector authors`, the authors' collectors as
# their scripts called them, and also OUT/Acrobot-v1-dqn_acrobot/, their unused
# `dqn_acrobot_collect_trajectories` (the env's reward, recording from episode 201);
# COLLECTOR=paper runs ours.
#
# usage: bench/authors_collectors.sh OUT [SEEDS...]   (default seeds: 0 to 9)
# Needs `cargo build --release -p mad-cli` first. The collections run one after another;
# about 35 s of one core for ten seeds of the authors' (0.9 s a dataset).
set -euo pipefail
MAD=${MAD:-target/release/mad}
COLLECTOR=${COLLECTOR:-authors}
OUT=${1:?usage: bench/authors_collectors.sh OUT [SEEDS...]}
shift
SEEDS=${*:-0 1 2 3 4 5 6 7 8 9}
runs=("CartPole-v0 ddqn 200" "MountainCar-v0 ddqn 100" "Acrobot-v1 ddqn 100" "Pendulum-v0 ddpg 100")
if [ "$COLLECTOR" = authors ]; then
  runs+=("Acrobot-v1 ddqn 100 Acrobot-v1-dqn_acrobot --warmup-episodes 200 --energy-shaping 0")
fi
for seed in $SEEDS; do
  for spec in "${runs[@]}"; do
    set -- $spec
    env=$1 algo=$2 episodes=$3 name=${4:-$1}
    shift $(( $# < 4 ? $# : 4 ))
    mkdir -p "$OUT/$name"
    "$MAD" collect --env "$env" --policy "$algo" --collector "$COLLECTOR" --episodes "$episodes" \
      --seed "$seed" "$@" --out "$OUT/$name/s$seed.npz" --overwrite
  done
done
