"""The benchmark harness runs end to end at a tiny size and reports every figure it promises (no timing
is asserted: timings belong in docs/benchmarks.md)."""

from __future__ import annotations

import argparse
import json
import os

import pytest

from experiments import bench
from orbital_jax.studies import speed as bench_timings


def test_bench_reports_every_engine_and_the_scaling_table(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert bench.main(["--worlds", "8", "--reference-worlds", "1", "--scaling", "8", "--repeat", "2",
                       "--slot-sweep", "2,4", "--obstacles", "5", "--out", str(out)]) == 0
    report = json.loads(out.read_text())
    assert report["obstacles"] == 5
    engines = [r["engine"] for r in report["rows"]]
    assert engines[:2] == ["reference", "numpy"] and any(e.startswith("jax") for e in engines)
    for row in report["rows"]:
        assert row["live_steps"] > 0 and row["rate"] > 0 and row["peak_rss_mb"] > 0
        assert len(row["wall_runs"]) == 2 and row["wall_s"] == min(row["wall_runs"])
    jax_rows = [r for r in report["rows"] if r["engine"].startswith("jax")]
    assert all(0 < r["live_fraction"] <= 1 and "compile_s" in r for r in jax_rows)
    for r in jax_rows:  # CPU seconds of every thread (and pinned process) of each timed run
        assert len(r["cpu_runs"]) == 2 and all(c > 0 for c in r["cpu_runs"])
        assert r["cpu_rate"] == r["live_steps"] / min(r["cpu_runs"])
    assert report["ratio_jax_numpy"] > 0 and report["ratio_jax_reference"] > 0
    if os.cpu_count() > 1 and len(os.sched_getaffinity(0)) > 1:  # pinned processes, each on its share
        pinned = [r for r in jax_rows if "pinned" in r["engine"]]
        assert [r["processes"] for r in pinned] == [1, len(os.sched_getaffinity(0))]
        assert all(r["live_steps"] == jax_rows[0]["live_steps"] for r in pinned)  # the same worlds, all run
        assert report["ratio_jax_numpy_one_core"] > 0
    assert report["scaling"][0]["worlds"] == 8 and report["scaling"][0]["peak_rss_mb"] > 0
    sweep = report["slot_sweep"]
    assert [r["slots"] for r in sweep] == [2, 4] and all(r["devices"] == 1 for r in sweep)
    for r in sweep:  # every slot-step is computed, live or not: a live step costs at least a slot-step
        assert 0 < r["us_per_slot_step"] <= r["us_per_live_step"] and "compile_s" not in r
    assert "JAX / NumPy" in capsys.readouterr().out


def test_the_command_rate_is_the_marginal_rate_of_whole_commands():
    """Each size is a whole orbital-survey process (the live steps are its runs.csv's); the rate is the
    difference of live steps over the difference of wall times. (5 and 6 worlds run the same program.)"""
    row = bench_timings.bench_command([5, 6], ["--no-oracle", "--processes", "1", "--modes", "orbital", "--chunk", "8"])
    small, large = row["sizes"]
    assert (small["worlds"], large["worlds"]) == (5, 6) and 0 < small["live_steps"] < large["live_steps"]
    assert all(len(r["wall_runs"]) == 1 and r["wall_s"] > 0 for r in row["sizes"])
    spent = max(large["wall_s"] - small["wall_s"], 1e-9)
    assert row["marginal_rate"] == (large["live_steps"] - small["live_steps"]) / spent
    # the CPU seconds of the whole process tree: more than the wall's start-up of one process alone
    assert all(r["cpu_s"] == min(r["cpu_runs"]) and r["cpu_s"] > 0.5 for r in row["sizes"])
    assert row["marginal_cpu_rate"] == (large["live_steps"] - small["live_steps"]) / max(
        large["cpu_s"] - small["cpu_s"], 1e-9)
    assert row["engine"] == "orbital-survey --no-oracle --processes 1 --modes orbital --chunk 8"


def test_bench_rejects_bad_counts(capsys):
    assert bench.main(["--worlds", "0"]) == 2
    assert bench.main(["--scaling", "10,abc"]) == 2
    assert bench.main(["--repeat", "0"]) == 2
    assert bench.main(["--slot-sweep", "64,0"]) == 2
    assert bench.main(["--obstacles", "0"]) == 2
    assert bench.main(["--processes", "999"]) == 2
    assert bench.main(["--command-rate", "2000"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 7


def test_help_is_complete(capsys):
    with pytest.raises(SystemExit) as done:
        bench.main(["--help"])
    assert done.value.code == 0
    text = capsys.readouterr().out
    flat = " ".join(text.split())  # argparse wraps the flags' help: compare without line breaks
    first, _, rest = bench.__doc__.partition("\n\n")
    assert first.endswith(".") and f"\n\n{first}\n\n" in text  # the whole first line, as the description
    assert rest.strip() in text  # the rest as the epilog, with its line breaks and indented examples
    shown = [a for a in bench.build_parser()._actions if a.help != argparse.SUPPRESS and a.dest != "help"]
    for action in shown:
        assert "(default " in action.help, action.option_strings
        assert f"{action.option_strings[0]} {action.metavar or action.dest.upper()}" in text
        assert " ".join(action.help.split()) in flat, action.option_strings


def test_the_obstacle_table_times_both_settings_at_each_count():
    """Each count runs without and with candidate lists in a process of its own, on the same worlds
    (the same live steps); at 100 obstacles (side 32 m) both activations get a list, of at most half the
    slots (a larger one is not used)."""
    rows = bench_timings.obstacle_table([100], 4, 8, 4, 4)
    assert [(r["obstacles"], r["lists"]) for r in rows] == [(100, "off"), (100, "auto")]
    off, auto = rows
    assert off["size_m"] == auto["size_m"] == 32.0 and off["live_steps"] == auto["live_steps"] > 0
    assert off["lists_reactive"] is None and off["lists_orbital"] is None
    for name in ("lists_orbital", "lists_reactive"):  # 'K/P' tiers, K a multiple of 8, the outermost ≤ 50
        tiers = [tuple(map(int, tier.split("/"))) for tier in auto[name].split(" + ")]
        assert all(k % 8 == 0 and p > 0 for k, p in tiers) and 0 < tiers[0][0] <= 50
    assert off["cost_vs_first"] == 1.0 and auto["cost_vs_first"] > 0 and auto["list_overflow"] >= 0
