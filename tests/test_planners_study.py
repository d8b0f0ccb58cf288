"""orbital-planners-study: its pieces (the surveys it runs are orbital-survey's, tested there)."""

from __future__ import annotations

import pytest
from outputs import one_error_line

import orbital_jax as oj
from experiments import planners_study as planners_cli
from orbital_jax.studies import planners_study as planners


def _config(success):
    return {"worlds": 50, "success_rate": success, "success_rate_passable": success, "collision_rate": 0.0,
            "timeout_rate": 1 - success, "spl": 0.9, "time_to_target_mean": 70.0 if success else None}


def test_comparison_table_has_a_row_per_family_and_mode_with_the_gain_over_orbital():
    modes = ["orbital", "apf", "dwa"]
    summary = {"configs": {"orbital": _config(0.7), "apf": _config(0.2), "dwa": _config(0.0)},
               "paired": {"apf:orbital": {"mean_gain": -0.1, "ci95": [-0.12, -0.08]}}}
    rows = planners.comparison_table({"paper": [summary], "sparse": [summary]}, modes,
                                     {("paper", "apf"): (80, 75)}).splitlines()[2:]
    assert len(rows) == 6
    assert "| paper | apf | 50 | 20.0 % (20.0 %) | 0.0 % | 80.0 % (75 of 80) |" in rows[1]
    assert "-10.0 % [-12.0 %, -8.0 %]" in rows[1] and rows[0].endswith("| — |")  # orbital has no pair
    assert "| sparse | apf | 50 | 20.0 % (20.0 %) | 0.0 % | 80.0 % |" in rows[4]  # no replay asked there
    assert "| — | 0.900 |" in rows[2]  # dwa reached nothing: no mean time


def test_a_mode_is_read_from_the_survey_that_ran_it():
    """dwa-pythonrobotics runs in its own, smaller survey: its row comes from there."""
    main = {"configs": {"orbital": _config(0.7)}, "paired": {}}
    slow = {"configs": {"orbital": _config(0.7), "dwa-pythonrobotics": {**_config(0.9), "worlds": 7}}, "paired": {}}
    rows = planners.comparison_table({"paper": [main, slow]}, ["orbital", "dwa-pythonrobotics"], {}).splitlines()
    assert "| paper | dwa-pythonrobotics | 7 | 90.0 %" in rows[3]


def test_a_local_minimum_ends_at_rest_and_a_short_run_does_not():
    """The obstacle on the line start-target stops the potential field's robot (at rest); the same robot
    cut off after 20 s in an empty world is still moving."""
    params = oj.Params(t_max=60.0)
    trap = oj.make_world((0.0, 0.0), (12.0, 0.0), [(6.0, 0.0, 1.0)], num_slots=2)
    far = oj.make_world((0.0, 0.0), (40.0, 0.0), [(20.0, 9.0, 0.5)], num_slots=2)
    assert planners.ends_at_rest([trap, far], params, "apf") == [True, False]


@pytest.mark.parametrize("argv, expect", [(["--worlds", "0"], "--worlds must be at least 1"),
                                          (["--families", "paper,maze"], "unknown family 'maze'"),
                                          (["--modes", "apf"], "needs orbital"),
                                          (["--plots-only"], "no survey to plot")])
def test_bad_input_is_one_line(tmp_path, capsys, argv, expect):
    one_error_line(planners_cli.main(["--out", str(tmp_path / "out"), *argv]), capsys, expect)
