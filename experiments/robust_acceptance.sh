#!/usr/bin/env bash
# The robust planner's rows of docs/robustness.md ("The robust planner"): orbital-robust on 10 000 `paper`
# worlds, seed 0, under each uncertainty its issue names (passable worlds only where the oracle applies:
# the `on pass.` column; with moving obstacles, every world). Usage: experiments/robust_acceptance.sh
# [WORLDS] [MODES] [OUT]; about 25 min on a 2-core machine for 10 000 worlds of orbital-robust.
set -euo pipefail
cd "$(dirname "$0")/.."
worlds=${1:-10000}
modes=${2:-orbital-robust}
out=${3:-out/robust-acceptance}
every="--param obstacle_noise=0.05 --param radius_noise=0.02 --param pose_noise=0.05 --param heading_noise=0.05 --param v_noise=0.05 --param w_noise=0.1"
survey=orbital-survey
[ -x .venv/bin/orbital-survey ] && survey=.venv/bin/orbital-survey
run() {
  name=$1; shift
  echo "== $name: orbital-survey --worlds $worlds --modes $modes $*"
  $survey --no-progress --worlds "$worlds" --modes "$modes" --out "$out/$name" "$@" | sed -n 2,40p | grep -v "^params"
}
run exact
run every-noise $every
for single in obstacle_noise=0.05 radius_noise=0.02 pose_noise=0.05 heading_noise=0.05 v_noise=0.05 w_noise=0.1; do
  run "${single%%=*}" --param "$single"
done
run sensing-range-2 --param sensing_range=2
run moving-0.05 --family-param obstacle_speed=0.05 --no-oracle
run moving-0.2 --family-param obstacle_speed=0.2 --no-oracle
# shellcheck disable=SC2086
run moving-0.05-every-noise --family-param obstacle_speed=0.05 $every --no-oracle
