"""Rebuild the regression set: tests/regression/worlds.json (the paper scenarios and 24 worlds of each
family, seed 2009) and tests/regression/expected.csv (their outcomes, orbital and reactive, float32).

    python -m experiments.make_regression

Run it only when a change of behaviour is intended, and say why in the commit.
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile

import jax
import numpy as np

from experiments import survey
from orbital_jax import Params
from orbital_jax.outputs.runs_table import write_atomic
from orbital_jax.worlds import families as worlds
from orbital_jax.worlds import scenarios
from orbital_jax.worlds.worldfile import dumps, world_to_json

FOLDER = os.path.join("tests", "regression")
PER_FAMILY = 24
SEED = 2009


def regression_worlds() -> list[dict]:
    params = Params()
    out = [world_to_json(make(params), {"scenario": name}) for name, make in scenarios.SCENARIOS.items()]
    for family in worlds.FAMILIES:
        batch = jax.tree.map(np.asarray, worlds.generate(SEED, np.arange(PER_FAMILY), family))
        for i in range(PER_FAMILY):
            world = jax.tree.map(lambda a: a[i], batch)
            out.append(world_to_json(world, {"family": family, "world": i}))
    return out


def main() -> int:
    path = os.path.join(FOLDER, "worlds.json")
    write_atomic(path, dumps(Params(), regression_worlds()))
    with tempfile.TemporaryDirectory() as tmp:
        # the outcomes only (the oracle's columns are not part of the set)
        status = survey.main(["--worlds-file", path, "--out", tmp, "--no-progress", "--no-oracle", "--chunk", "128"])
        shutil.copy(os.path.join(tmp, "runs.csv"), os.path.join(FOLDER, "expected.csv"))
    return status


if __name__ == "__main__":
    sys.exit(main())
