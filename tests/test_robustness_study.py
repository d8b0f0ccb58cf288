"""orbital-robustness-study: a small study end to end (its surveys are orbital-survey's, tested there)."""

from __future__ import annotations

import os

import pytest
from outputs import one_error_line

from experiments import robustness_study as robustness_cli
from orbital_jax.studies import robustness


def test_a_small_study_writes_a_curve_and_a_table_row_per_level(tmp_path, capsys):
    out, figures = tmp_path / "out", tmp_path / "figures"
    argv = ["--worlds", "3", "--parameters", "w_noise,obstacle_speed", "--modes", "orbital", "--no-ablation",
            "--no-progress", "--out", str(out), "--figures", str(figures)]
    assert robustness_cli.main(argv) == 0
    text = (out / "tables.md").read_text()
    for key in ("w_noise", "obstacle_speed"):
        assert os.path.getsize(figures / f"robustness_{key}.png") > 10_000
        section = text.split(f"## {key}")[1].split("##")[0]
        rows = [line for line in section.splitlines() if line.startswith("| ") and "---" not in line][1:]
        assert [r.split(" | ")[0] for r in rows] == ["| " + v for v in robustness.LEVELS[key][0].split(",")]
    assert "$ orbital-survey" in capsys.readouterr().out  # each survey's command, to rerun it alone
    assert robustness_cli.main([*argv, "--plots-only"]) == 0  # the tables again from the surveys in --out


@pytest.mark.parametrize("argv, expect", [(["--worlds", "0"], "--worlds must be at least 1"),
                                          (["--parameters", "wind"], "unknown uncertainty 'wind'"),
                                          (["--family", "maze"], "--family 'maze'"),
                                          (["--plots-only", "--no-ablation"], "no survey to plot")])
def test_bad_input_is_one_line(tmp_path, capsys, argv, expect):
    one_error_line(robustness_cli.main(["--out", str(tmp_path / "out"), "--figures", str(tmp_path / "f"), *argv]),
                   capsys, expect)
