#!/usr/bin/env bash
# The default survey's first run as a new user meets it, then the same command again: a fresh HOME (so
# JAX's persistent cache under ~/.cache/orbital_jax is empty) and Numba's cache files beside the package
# deleted. Prints each run's wall time and the command's own last line; the phases of the cold run are in
# the timeline file it names. Usage: experiments/first_run.sh [OUT_DIR]   (run from the repository root,
# after `pip install -e .` into .venv)
set -euo pipefail
out=${1:-$(mktemp -d)}
mkdir -p "$out"
home=$(mktemp -d)
find orbital_jax -name '*.nbi' -delete -o -name '*.nbc' -delete
for run in cold warm; do
  start=$(date +%s.%N)
  HOME=$home ORBITAL_JAX_TIMELINE="$out/timeline_$run" .venv/bin/orbital-survey --out "$out/survey_$run" \
    > "$out/stdout_$run.txt"
  end=$(date +%s.%N)
  printf '%s: %.1f s wall; %s\n' "$run" "$(echo "$end - $start" | bc)" "$(tail -1 "$out/stdout_$run.txt")"
done
echo "phases of the cold run: .venv/bin/python -m orbital_jax.timeline $out/timeline_cold"
