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


def _config(mode, success, collision, at_fault, sweep=None):
    return {"mode": mode, "sweep": sweep or {}, "worlds": 100, "success_rate": success, "collision_rate": collision,
            "collision_at_fault_rate": at_fault}


def test_the_robust_tables_show_collisions_at_fault_and_the_paired_gain_per_level():
    modes = robustness.ablation_modes("robust")
    assert modes[:2] == ["orbital-plus", "orbital-robust"] and len(modes) == 2 + len(robustness.ROBUST_MECHANISMS)
    moving = {"configs": {m: _config(m, 0.5, 0.4, 0.1) for m in modes}}
    still = {"configs": {m: _config(m, 0.9, 0.1, 0.1) for m in modes}}
    text = robustness.ablation_table({"none": still, "obstacle_speed=0.05": moving}, 100, "paper", "robust")
    rows = {line.split(" | ")[0]: line for line in text.splitlines() if line.startswith("| ") and "---" not in line}
    assert "at fault" not in rows["| none"]  # every collision the robot's own: nothing to tell apart
    assert rows["| obstacle_speed=0.05"].count("40.0 % (10.0 % at fault)") == len(modes)
    paired = {f"robust v_noise={v:g}": {"modes": ["orbital-robust", "reactive-robust"], "sweep": {"v_noise": v},
                                        "worlds_both_reached": 90, "mean_gain": 0.01 * i, "ci95": [0.0, 0.02 * i],
                                        "gain_of_means": 0.02, "gain_of_means_ci95": [0.01, 0.03]}
              for i, v in enumerate((0.0, 0.05, 0.1))}
    gains = robustness.gain_table({"paired": paired}, "v_noise").splitlines()[2:]
    assert [g.split(" | ")[0] for g in gains] == ["| 0", "| 0.05", "| 0.1"]  # levels without a pair are left out
    assert gains[2].split(" | ")[2] == "2.0 % [0.0 %, 4.0 %]"
