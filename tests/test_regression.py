"""Regression: the fixed world set of tests/regression/ run through the compiled survey must give the
recorded outcomes (rebuild them with `python -m experiments.make_regression` when a change of behaviour
is intended). Times may move by max(0.5 s, 1 %); any change of outcome fails with a readable diff."""

from __future__ import annotations

import os

from experiments import survey as cli
from orbital_jax.outputs import comparison, runs_table

FOLDER = os.path.join(os.path.dirname(__file__), "regression")


def test_regression_worlds_keep_their_outcomes(tmp_path):
    out = tmp_path / "run"
    status = cli.main(["--worlds-file", os.path.join(FOLDER, "worlds.json"), "--out", str(out),
                       "--no-progress", "--chunk", "128"])
    assert status == 0
    diffs = comparison.compare(runs_table.read_csv(str(out / "runs.csv")),
                           runs_table.read_csv(os.path.join(FOLDER, "expected.csv")))
    assert not diffs, f"{len(diffs)} regression difference(s):\n" + "\n".join(diffs)
