"""orbital-plus-study: its pieces (the surveys it runs are orbital-survey's, tested there)."""

from __future__ import annotations

import pytest
from outputs import one_error_line

from experiments import plus_study as plus_cli
from orbital_jax.studies import plus_study as plus


def _config(mode, success):
    return {"mode": mode, "success_rate": success, "success_rate_passable": success, "collision_rate": 0.0,
            "timeout_rate": 1 - success, "spl": 0.9, "time_to_target_mean": 70.0}


def _pair(gain):
    return {"mean_gain": gain, "ci95": [gain - 0.01, gain + 0.01], "gain_of_means": gain,
            "gain_of_means_ci95": [gain - 0.01, gain + 0.01], "orbital_faster": 0.6}


def test_ablation_table_has_a_row_per_mechanism_and_family():
    summary = {"configs": {f"{a}-plus{x}": _config(f"{a}-plus{x}", 0.9 if x else 0.99)
                           for x in plus.ABLATIONS for a in ("orbital", "reactive")},
               "paired": {"plus" + x: _pair(-0.05 if x else 0.02) for x in plus.ABLATIONS}}
    rows = plus.ablation_table({"paper": summary, "sparse": summary}).splitlines()[2:]
    assert len(rows) == 2 * len(plus.ABLATIONS) == 2 * 7
    assert "(none: orbital-plus) | 99.0 %" in rows[0] and "2.0 % [1.0 %, 3.0 %]" in rows[0]
    assert "| safe-tracking | 90.0 %" in rows[6] and "-5.0 % [-6.0 %, -4.0 %]" in rows[6]


def test_targets_table_lists_every_mode_and_both_pairs():
    summary = {"configs": {m: _config(m, 0.5) for m in plus.TARGET_MODES.split(",")},
               "paired": {"plus": _pair(0.02), "all worlds": _pair(-0.05)}}
    modes, gains = plus.targets_table({"paper": summary}).split("\n\n")
    assert len(modes.splitlines()) == 2 + 4 and len(gains.splitlines()) == 2 + 2
    assert "orbital-plus : reactive-plus | 2.0 % [1.0 %, 3.0 %]" in gains


def test_group_shapes_reports_group_sizes_and_how_often_a_shape_holds_an_end():
    row = plus.group_shapes(20).splitlines()[-1].split("|")
    assert row[1].strip() == "20"
    assert float(row[2]) > 1  # paper worlds hold several groups of two or more obstacles
    circle, ellipse = (float(cell.split("%")[0]) for cell in row[4:6])
    # about half of the paper worlds (README): among 20 some must have a shape holding the start or target
    assert circle > 0 and ellipse > 0


@pytest.mark.parametrize("argv, expect", [(["--worlds", "0"], "--worlds and --ablation-worlds must be at least 1"),
                                          (["--plots-only"], "no survey to plot")])
def test_bad_input_is_one_line(tmp_path, capsys, argv, expect):
    one_error_line(plus_cli.main(["--out", str(tmp_path / "out"), "--figures", str(tmp_path / "fig"), *argv]),
                   capsys, expect)


def test_a_survey_of_other_modes_or_without_runs_is_one_line(tmp_path, capsys):
    """--plots-only over outputs that are not the study's: one line, exit status 2, no traceback."""
    import json

    out = tmp_path / "out"
    for study in ("targets-paper", "targets-sparse", "ablation-paper", "ablation-sparse"):
        (out / study).mkdir(parents=True)
        (out / study / "summary.json").write_text(json.dumps({"configs": {}, "paired": {}}))
    argv = ["--out", str(out), "--figures", str(tmp_path / "fig"), "--plots-only"]
    one_error_line(plus_cli.main(argv), capsys, "has no mode 'orbital-plus'")
    (out / "targets-paper" / "summary.json").write_text("{not json")
    one_error_line(plus_cli.main(argv), capsys, "not a survey summary")


def test_a_mode_without_successes_shows_a_dash_for_its_time():
    summary = {"configs": {m: {**_config(m, 0.0), "time_to_target_mean": None} for m in plus.TARGET_MODES.split(",")},
               "paired": {}}
    assert "| — |" in plus.targets_table({"paper": summary})
