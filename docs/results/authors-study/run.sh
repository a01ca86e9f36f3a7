#!/usr/bin/env bash
# Issue 22's study: Plan-Dist on CartPole-v0 and Pendulum-v0 over
#   data    ∈ {authors (data/authors/), ours (mad collect --policy ddqn|ddpg, the suite's
#              collector), authors-collector (mad collect --collector authors)}
#   recipe  ∈ {paper, authors}   (mad embed train / mad dynamics train --preset)
#   planner ∈ {paper (Algorithm 1), authors, authors-code, paper with H = 20, N = 200}
#   and the probe: Algorithm 1 through the true simulator in place of ρ (`--simulator`)
# 40 evaluation episodes per planner and seed (eval seed = training seed).
#
#   run.sh MAD WORK DATA RECIPE SEED...
#
# writes WORK/ENV/DATA-RECIPE/sSEED/{data.npz,phi,rho,eval-PLANNER.json}. A cell whose
# φ and ρ already exist (e.g. the suite's runs, linked in) is only evaluated. Every step
# is a plain `mad` command; nothing here computes a number.
set -euo pipefail
mad=$1; work=$2; data=$3; recipe=$4; shift 4
repo=$(cd "$(dirname "$0")/../../.." && pwd)
for seed in "$@"; do
  for env in CartPole-v0 Pendulum-v0; do
    case $env in
      CartPole-v0) name=CartPole; policy=ddqn; episodes=200 ;;
      Pendulum-v0) name=Pendulum; policy=ddpg; episodes=100 ;;
    esac
    dir=$work/$env/$data-$recipe/s$seed
    mkdir -p "$dir"
    if [ ! -e "$dir/data.npz" ]; then
      case $data in
        authors) cp "$repo/data/authors/$name.npz" "$dir/data.npz" ;;
        ours) "$mad" collect --env "$env" --policy $policy --episodes $episodes --seed "$seed" --out "$dir/data.npz" ;;
        authors-collector) "$mad" collect --env "$env" --policy $policy --collector authors --episodes $episodes --seed "$seed" --out "$dir/data.npz" ;;
      esac
    fi
    [ -e "$dir/phi/config.json" ] && [ -e "$dir/phi/weights.safetensors" ] ||
      "$mad" embed train --data "$dir/data.npz" --preset "$recipe" --seed "$seed" --threads 1 --out "$dir/phi" --overwrite
    [ -e "$dir/rho/weights.safetensors" ] ||
      "$mad" dynamics train --data "$dir/data.npz" --embedding "$dir/phi" --preset "$recipe" --seed "$seed" --out "$dir/rho" --overwrite
    for planner in paper authors authors-code paper-h20 simulator; do
      out=$dir/eval-$planner.json
      [ -s "$out" ] && continue
      case $planner in
        paper-h20) flags=(--planner paper --horizon 20 --n-sequences 200) ;;
        simulator) flags=(--planner paper --simulator) ;;
        *) flags=(--planner "$planner") ;;
      esac
      "$mad" plan eval --env "$env" --embedding "$dir/phi" --dynamics "$dir/rho" \
        "${flags[@]}" --episodes 40 --seed "$seed" --json > "$out.tmp"
      mv "$out.tmp" "$out"
    done
  done
done
