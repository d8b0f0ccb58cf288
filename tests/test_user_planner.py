"""A planner of the user's own (docs/planners.md): the example of the docs, defined outside the package,
runs in `orbital-survey` beside the built-in planners (from a file, from a module on the path, from an
installed package's entry point), agrees period by period with its plain reference, and a planner that
cannot be found or fails is one error line."""

from __future__ import annotations

import json
import os
import sys

import jax
import numpy as np
import pytest
from outputs import one_error_line

import orbital_jax as oj
from experiments import survey as cli
from orbital_jax import planners
from orbital_jax.outputs import runs_table
from orbital_jax.worlds import families as worlds

EXAMPLE = os.path.join(os.path.dirname(__file__), "..", "docs", "example_planner.py")
FLAGS = ["--worlds", "6", "--chunk", "6", "--no-progress", "--no-oracle"]


@pytest.fixture(scope="module")
def example():
    """The docs' example module, loaded from its file as the command loads it."""
    return sys.modules[planners.load(EXAMPLE + ":Steer").__module__]


def test_a_planner_from_a_file_runs_in_the_survey_command(tmp_path):
    out = tmp_path / "run"
    assert cli.main(["--planner", EXAMPLE + ":Steer", "--modes", "orbital,Steer", "--out", str(out), *FLAGS]) == 0
    rows = runs_table.read_csv(str(out / "runs.csv"))
    assert [r["world"] for r in rows if r["mode"] == "Steer"] == [str(i) for i in range(6)]
    summary = json.loads((out / "summary.json").read_text())
    steer = summary["configs"]["Steer"]
    assert steer["planner"] == "Steer" and steer["planner_source"] == EXAMPLE + ":Steer"
    assert "Steer:orbital" in summary["paired"]  # paired against orbital, as the built-in planners are
    # the command's rows are the planner's own rollouts
    params = oj.Params()
    batch = worlds.generate(0, np.arange(6), "paper")
    planner = planners.resolve("Steer", params)
    for i, row in enumerate(r for r in rows if r["mode"] == "Steer"):
        alone = oj.rollout(jax.tree.map(lambda a: a[i], batch), params, oj.num_steps_for(params), planner=planner)
        assert row["reached"] == str(int(alone.reached)) and row["collided"] == str(int(alone.collided))
        assert row["steps"] == str(int(alone.steps))


def test_the_example_planner_agrees_with_its_plain_reference_period_by_period(example):
    """Every recorded period of four paper worlds (float64): the command the compiled planner gave is the
    plain-Python law's at the pose it had."""
    params = oj.Params(t_max=60.0)
    with jax.enable_x64(True):
        batch = worlds.generate(3, np.arange(4), "paper")
        for i in range(4):
            world = jax.tree.map(lambda a: a[i], batch)  # float64: drawn under x64
            outcome, trajectory = oj.rollout(world, params, oj.num_steps_for(params), record=True,
                                             planner=example.Steer())
            obstacles = [tuple(row) for row, ok in zip(np.asarray(world.obstacles), np.asarray(world.valid)) if ok]
            steps = int(outcome.steps)
            assert steps > 100
            for t in range(steps):
                x, y, theta = np.asarray(trajectory.pose[t])
                v, w = example.steer_command(x, y, theta, np.asarray(world.target), obstacles, params.robot_radius,
                                             params.v_max, params.w_max)
                np.testing.assert_allclose([trajectory.v[t], trajectory.w[t]], [v, w], rtol=1e-9, atol=1e-12)


def test_a_planner_from_a_module_on_the_path_and_from_an_entry_point(tmp_path, monkeypatch):
    """`--planner NAME=module:attribute` (a module on PYTHONPATH, here a folder put on sys.path), and a
    mode that only an installed package's entry point names: both the example's planner, both the same rows."""
    (tmp_path / "my_planners.py").write_text(open(EXAMPLE, encoding="utf-8").read())
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(planners, "entry_points", lambda: {"steer-installed": "my_planners:Steer"})
    out = tmp_path / "run"
    assert cli.main(["--planner", "steer-path=my_planners:Steer", "--modes", "steer-path,steer-installed",
                     "--out", str(out), *FLAGS]) == 0
    rows = runs_table.read_csv(str(out / "runs.csv"))
    by_mode = {m: [(r["reached"], r["steps"]) for r in rows if r["mode"] == m] for m in ("steer-path", "steer-installed")}
    assert len(by_mode["steer-path"]) == 6 and by_mode["steer-path"] == by_mode["steer-installed"]


BROKEN = '''
import dataclasses

@dataclasses.dataclass(frozen=True)
class Broken:
    def init(self, world, params):
        return ()
    def remap(self, memory, world, params):
        return memory
    def act(self, memory, sense, state, world, params):
        raise RuntimeError("this planner is not finished")

NOT_A_PLANNER = 3

@dataclasses.dataclass(frozen=True)
class NeedsArguments(Broken):
    gain: float
'''
FAILS_AT_IMPORT = "raise ValueError('boom at import')\n"


@pytest.mark.parametrize("spec, expect", [
    ("no_such_module_anywhere:Planner", "cannot import no_such_module_anywhere (ModuleNotFoundError"),
    ("{example}:Nope", "has no attribute 'Nope'"),
    ("{broken}:Broken", "--planner Broken: one period fails (RuntimeError: this planner is not finished)"),
    ("{broken}:NOT_A_PLANNER", "is not a planner"),
    ("orbital={example}:Steer", "'orbital' is a mode already"),
    ("nothing-here", "expected module:attribute"),
    ("{broken}:NeedsArguments", "NeedsArguments() failed (TypeError"),
    ("{fails}:Anything", "cannot import {fails} (ValueError: boom at import)"),
])
def test_a_planner_that_cannot_be_found_or_fails_is_one_line(tmp_path, capsys, spec, expect):
    broken = tmp_path / "broken.py"
    broken.write_text(BROKEN)
    fails = tmp_path / "fails.py"
    fails.write_text(FAILS_AT_IMPORT)
    spec, expect = (text.format(example=EXAMPLE, broken=broken, fails=fails) for text in (spec, expect))
    name = spec.partition("=")[0] if "=" in spec else spec.rpartition(":")[2]
    out = tmp_path / "out"
    status = cli.main(["--planner", spec, "--modes", f"orbital,{name}", "--out", str(out), *FLAGS])
    one_error_line(status, capsys, expect)
    assert not out.exists()
