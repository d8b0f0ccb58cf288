#!/usr/bin/env bash
# A survey of a large world file against the same worlds drawn from the family (docs/benchmarks.md,
# "World files"): writes the family's first N worlds (default 16 000, 25 obstacles each) as a world file,
# warms the compile cache, then times `orbital-survey --worlds-file` and `orbital-survey --worlds N`, each
# with its timeline (`python -m orbital_jax.timeline FILE` prints the phases of every process).
# Usage: experiments/world_file_bench.sh [N] [OUT_DIR]   (from the repository root, after `pip install -e .`)
set -euo pipefail
count=${1:-16000}
out=${2:-$(mktemp -d)}
mkdir -p "$out"
py=.venv/bin/python
$py - "$count" "$out/worlds.json" <<'PY'
import sys

import jax
import numpy as np

from orbital_jax import Params
from orbital_jax.worlds import families, worldfile

count, path = int(sys.argv[1]), sys.argv[2]
batch = jax.tree.map(np.asarray, families.generate(0, np.arange(count)))
texts = worldfile.separated(worldfile.batch_to_text(batch, range(count), [None] * count, list(range(count))))
with open(path, "w", encoding="utf-8") as handle:
    handle.writelines(worldfile.iter_dump_parts(Params(), [texts]))
PY
echo "wrote $out/worlds.json ($(du -h "$out/worlds.json" | cut -f1))"
.venv/bin/orbital-survey --no-progress --worlds 64 --out "$out/warm" > /dev/null  # the programs into the cache
for source in file family; do
  if [ "$source" = file ]; then flags=(--worlds-file "$out/worlds.json"); else flags=(--worlds "$count"); fi
  start=$(date +%s.%N)
  ORBITAL_JAX_TIMELINE="$out/timeline_$source" .venv/bin/orbital-survey --no-progress "${flags[@]}" \
    --out "$out/survey_$source" > "$out/stdout_$source.txt"
  end=$(date +%s.%N)
  printf '%s: %.1f s wall; %s\n' "$source" "$(echo "$end - $start" | bc)" "$(tail -1 "$out/stdout_$source.txt")"
done
echo "phases: $py -m orbital_jax.timeline $out/timeline_file"
