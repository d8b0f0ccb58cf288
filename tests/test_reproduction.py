"""orbital-reproduction: its pieces (the surveys it runs are orbital-survey's, tested there)."""

from __future__ import annotations

import math

import pytest
from outputs import one_error_line

from experiments import reproduction as reproduction_cli
from orbital_jax import Params
from orbital_jax.studies import reproduction
from orbital_jax.survey import stats
from orbital_jax.worlds.worldfile import dumps, loads


def test_wilson_interval_holds_the_rate_and_narrows_with_n():
    lo, hi = stats.wilson(0.7, 100)
    assert lo < 0.7 < hi
    lo2, hi2 = stats.wilson(0.7, 10000)
    assert lo < lo2 < 0.7 < hi2 < hi
    assert stats.wilson(1.0, 50)[1] == pytest.approx(1.0) and stats.wilson(1.0, 50)[0] < 1.0


def test_single_obstacle_worlds_put_one_obstacle_on_or_beside_the_segment():
    raw = reproduction.single_obstacle_worlds()
    _, built = loads(dumps(Params(), raw))  # a valid world file
    assert len(built) == 12
    for w, world in zip(raw, built):
        (x, y, r), = world.obstacles
        # distance of the centre from the start-target diagonal y = x is the offset
        assert abs(y - x) / math.sqrt(2) == pytest.approx(w["meta"]["offset"])
        assert r == 0.8


def test_the_fig3_fit_compares_both_attraction_laws_with_the_labels():
    text = reproduction.fig3_fit()
    assert "41.8 s" in text and "48.3 s" in text and "42.5 s" in text  # ln(13.04 / 0.2) / 0.1 = 41.8


def test_curve_table_has_one_row_per_point(tmp_path):
    config = lambda mode, v: {"mode": mode, "sweep": {"max_overlap": v}, "worlds": 10, "success_rate": 0.5,  # noqa: E731
                              "collision_rate": 0.1, "success_rate_passable": 0.5, "spl": 0.4}
    summary = {"configs": {f"{m} max_overlap={v:g}": config(m, v) for v in (0.0, math.inf) for m in ("orbital", "reactive")},
               "paired": {f"max_overlap={v:g}": {"mean_gain": -0.1, "ci95": [-0.2, 0.0], "gain_of_means": 0.05,
                                                 "gain_of_means_ci95": [0.0, 0.1]} for v in (0.0, math.inf)}}
    rows = reproduction.curve_table(summary, "max_overlap").splitlines()
    assert len(rows) == 4 and rows[2].startswith("| 0 |") and rows[3].startswith("| inf |")
    assert "-10.0 % [-20.0 %, 0.0 %]" in rows[2] and "5.0 % [0.0 %, 10.0 %]" in rows[2]
    reproduction.rate_curves(summary, "max_overlap", str(tmp_path / "r.png"), "overlap")
    reproduction.gain_curves(summary, "max_overlap", str(tmp_path / "g.png"), "overlap")
    assert (tmp_path / "r.png").stat().st_size > 10_000 and (tmp_path / "g.png").stat().st_size > 10_000


@pytest.mark.parametrize("argv, expect", [(["--worlds", "0"], "--worlds must be at least 1"),
                                          (["--plots-only"], "no survey to plot")])
def test_bad_input_is_one_line(tmp_path, capsys, argv, expect):
    one_error_line(reproduction_cli.main(["--out", str(tmp_path / "out"), "--figures", str(tmp_path / "fig"), *argv]),
                   capsys, expect)
