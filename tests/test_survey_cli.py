"""orbital-survey never silently wrong: a sweep point equals a run with that value as its base parameter,
conflicting or bad input is one line and exit status 2 before any work, world ids survive a replay,
worlds whose ends lie inside a circle of influence are warned about, stale outputs are removed, and an
interrupt is one line."""

from __future__ import annotations

import json
import os

import pytest

from experiments import survey as cli
from orbital_jax.campaign import runner as campaign
from orbital_jax.core import traces
from orbital_jax.outputs import runs_table
from orbital_jax.outputs.runs_table import SURVEY_FILES, SURVEY_OUTPUTS

WORLDS = ["--worlds", "6", "--chunk", "6", "--modes", "orbital", "--no-progress"]
EXAMPLE = os.path.join(os.path.dirname(__file__), "..", "docs", "example_worlds.json")


def _survey(out, *flags):
    status = cli.main(["--out", str(out), *WORLDS, *flags])
    assert status == 0
    return runs_table.read_csv(str(out / "runs.csv"))


# (worlds, field, sweep values, the value checked against a --param run). dt and t_max set the static
# horizon; robot_radius, margin and target_radius are read when the worlds are built (a world file reads the
# default target radius); k stands for the fields that are only read while a world runs.
SWEEPS = [("family", "dt", "0.05,0.1", "0.05"), ("family", "t_max", "100,400", "400"),
          ("family", "robot_radius", "0.8,1.0", "1.0"), ("family", "margin", "0.5,0.7", "0.7"),
          ("family", "target_radius", "0.2,0.35", "0.35"), ("family", "k", "0.1,0.2", "0.2"),
          ("file", "target_radius", "0.2,0.35", "0.35"), ("file", "t_max", "100,400", "400")]


@pytest.mark.parametrize("source, key, values, value", SWEEPS, ids=[f"{s[0]}-{s[1]}" for s in SWEEPS])
def test_a_sweep_point_equals_a_run_with_that_value_as_param(tmp_path, source, key, values, value):
    flags = WORLDS if source == "family" else ["--worlds-file", EXAMPLE, *WORLDS[2:]]
    swept = cli.main(["--out", str(tmp_path / "sweep"), *flags, "--sweep", f"{key}={values}"])
    alone = cli.main(["--out", str(tmp_path / "param"), *flags, "--param", f"{key}={value}"])
    assert swept == alone == 0
    point = [{k: v for k, v in r.items() if k != key} for r in runs_table.read_csv(str(tmp_path / "sweep" / "runs.csv"))
             if float(r[key]) == float(value)]
    assert point == runs_table.read_csv(str(tmp_path / "param" / "runs.csv"))
    if source == "file":  # the rows are named by the file's ids (its position where a world gives none)
        raw = json.loads(open(EXAMPLE).read())["worlds"]
        assert [r["world"] for r in point] == [str(w.get("id", i)) for i, w in enumerate(raw)] == ["7", "12", "2"]
    summary = json.loads((tmp_path / "sweep" / "summary.json").read_text())
    assert summary["configs"][f"orbital {key}={float(value):g}"]["params"][key] == float(value)


def test_each_configuration_runs_to_its_own_horizon(tmp_path):
    rows = _survey(tmp_path / "out", "--sweep", "t_max=100,400", "--sweep", "dt=0.05,0.1")
    for row in rows:
        n_max = round(float(row["t_max"]) / float(row["dt"]))
        assert int(row["steps"]) <= n_max
        if row["timed_out"] == "1":
            assert int(row["steps"]) == n_max, row


@pytest.mark.parametrize("argv, expect", [
    (["--worlds-file", EXAMPLE, "--worlds", "5"], "leave out --worlds"),
    (["--worlds-file", EXAMPLE, "--family", "dense"], "leave out --family"),
    (["--worlds-file", EXAMPLE, "--obstacles", "3"], "leave out --obstacles"),
    (["--sweep", "orbital=0,1"], "the mode 'orbital' sets it"),
    (["--param", "orbital=false"], "the mode 'orbital' sets it"),
    (["--param", "k=1", "--param", "k=2"], "--param k is given twice"),
    (["--sweep", "k=1,2", "--sweep", "k=3"], "--sweep k is given twice"),
    (["--sweep", "k=1,1"], "needs distinct values"),
    (["--modes", "orbital,orbital"], "given twice"),
    (["--sweep", "t_max=0.05,100"], "orbital t_max=0.05: dt = 0.1 must be <= t_max"),
    (["--sweep", "target_radius=0.05,0.2"], "l1 = 0.1 must be <= target_radius = 0.05"),
    (["--sweep", "w_max=2,1000"], "w_max · t_max"),
    (["--worlds-file", EXAMPLE, "--sweep", "robot_radius=0.8,2.5"], "the start"),
    (["--family-param", "side=30"], "unknown family parameter 'side'"),
    (["--family-param", "size=3"], "size must be finite and at least 4 m"),
    (["--lists", "many"], "--lists many: expected auto, off or a capacity"),
    (["--family-param", "obstacles=inf"], "whole number"),
    (["--family-param", "robot_radius=inf"], "robot_radius must be finite"),
    (["--family-param", "r_min=0.9"], "0 < r_min <= r_max"),
    (["--family-sweep", "max_overlap=-1,0"], "max_overlap must be >= 0"),
    (["--family-sweep", "max_overlap=0,0"], "needs distinct values"),
    (["--family-param", "max_overlap=0", "--family-sweep", "max_overlap=1,2"], "both set max_overlap"),
    (["--family-param", "robot_radius=0.5", "--param", "robot_radius=0.6"], "give it once"),
    (["--obstacles", "5", "--family-param", "obstacles=6"], "give one"),
    (["--worlds-file", EXAMPLE, "--family-sweep", "max_overlap=0,1"], "leave out --family-sweep"),
])
def test_conflicting_or_bad_input_is_one_line_before_any_work(tmp_path, capsys, argv, expect):
    out = tmp_path / "out"
    status = cli.main(["--out", str(out), "--no-progress", *argv])
    err = capsys.readouterr().err.strip()
    assert status == 2
    assert len(err.splitlines()) == 1 and expect in err, err
    assert not out.exists()


def _rejected_out(capsys, out, expect):
    status = cli.main(["--out", str(out), *WORLDS])
    err = capsys.readouterr().err.strip()
    assert status == 2 and len(err.splitlines()) == 1 and expect in err, err


def test_an_out_that_is_a_file_is_rejected_before_any_work(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(campaign, "run_plan", lambda *a: pytest.fail("the survey ran"))
    path = tmp_path / "file"
    path.write_text("keep")
    _rejected_out(capsys, path, "exists and is not a folder")
    _rejected_out(capsys, path / "below", "is not a folder")
    assert path.read_text() == "keep"


def test_an_unwritable_out_is_rejected_before_any_work(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(campaign, "run_plan", lambda *a: pytest.fail("the survey ran"))
    if os.geteuid() == 0:  # root writes into read-only folders: use a filesystem that takes no files
        out = "/proc/orbital-survey-out"
    else:
        folder = tmp_path / "read-only"
        folder.mkdir()
        folder.chmod(0o555)
        out = folder / "out"
    _rejected_out(capsys, out, "cannot write into")
    assert not os.path.exists(out)


def test_interrupt_is_one_line_and_keeps_the_earlier_outputs(tmp_path, capsys, monkeypatch):
    out = tmp_path / "out"
    _survey(out)
    before = {name: (out / name).read_bytes() for name in SURVEY_OUTPUTS}

    def interrupted(*args):
        raise KeyboardInterrupt

    monkeypatch.setattr(campaign, "run_plan", interrupted)
    capsys.readouterr()
    status = cli.main(["--out", str(out), *WORLDS, "--seed", "3"])
    err = capsys.readouterr().err.strip()
    assert status == 130 and len(err.splitlines()) == 1 and "interrupted" in err
    assert {name: (out / name).read_bytes() for name in SURVEY_OUTPUTS} == before


def test_a_disk_error_during_the_run_is_one_line(tmp_path, capsys, monkeypatch):
    """Disk full or a lost permission while the chunks are kept on disk: one line, exit status 1."""
    def full(*args):
        raise OSError(28, "No space left on device", str(tmp_path / "out" / "chunk.npz"))

    monkeypatch.setattr(campaign, "run_plan", full)
    status = cli.main(["--out", str(tmp_path / "out"), *WORLDS])
    err = capsys.readouterr().err.strip()
    assert status == 1 and len(err.splitlines()) == 1 and "No space left on device" in err and "chunk.npz" in err


def test_stale_plots_of_an_earlier_run_are_removed(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    for name in SURVEY_FILES:
        (out / name).write_bytes(b"old plot")
    (out / "notes.txt").write_text("mine")
    _survey(out)
    assert sorted(os.listdir(out)) == sorted(SURVEY_OUTPUTS + ("notes.txt",))


def test_ends_inside_a_circle_of_influence_are_warned_about_by_world_id(tmp_path, capsys):
    good = {"id": 40, "start": [11, 11], "target": [25, 25], "obstacles": [[18, 18, 0.8]]}
    # target 1.6 m from an obstacle of 0.5 m: clear of it (1.6 > 0.8 + 0.5) but inside R_I = 0.8 + 0.5 + 0.5
    held = {"id": 41, "start": [11, 11], "target": [19.6, 18], "obstacles": [[18, 18, 0.5]]}
    path = tmp_path / "w.json"
    path.write_text(json.dumps({"params": {"t_max": 20}, "worlds": [good, held]}))
    status = cli.main(["--out", str(tmp_path / "out"), "--worlds-file", str(path), "--modes", "orbital",
                       "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 0
    assert len(err) == 1 and "warning: world 41: the target is inside obstacle 0's circle of influence" in err[0]


@pytest.mark.parametrize("ids, expect", [([3, 3], "id 3 is also the id of world 0"),
                                         ([1, -2], "field 'id' must be a non-negative integer"),
                                         ([1, "a"], "field 'id' must be a non-negative integer"),
                                         ([2**31], "field 'id' must be below 2**31")])
def test_bad_world_ids_are_rejected(tmp_path, capsys, ids, expect):
    worlds = [{"id": i, "start": [11, 11], "target": [25, 25], "obstacles": []} for i in ids]
    path = tmp_path / "w.json"
    path.write_text(json.dumps({"worlds": worlds}))
    status = cli.main(["--out", str(tmp_path / "out"), "--worlds-file", str(path), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert status == 2 and expect in err and len(err.splitlines()) == 1


def test_a_family_sweep_point_equals_a_run_with_that_family_param(tmp_path):
    """One command, every point on its own worlds: a point gives the rows of a --family-param run."""
    flags = WORLDS[:4] + ["--modes", "orbital,reactive", "--no-progress"]
    traced = traces.count("chunk")
    assert cli.main(["--out", str(tmp_path / "sweep"), *flags, "--family-sweep", "max_overlap=0,0.5,inf",
                     "--family-sweep", "robot_radius=0.6,0.8"]) == 0
    assert traces.count("chunk") - traced <= 1  # the six points share one compiled program
    assert cli.main(["--out", str(tmp_path / "one"), *flags, "--family-param", "max_overlap=0.5",
                     "--family-param", "robot_radius=0.6"]) == 0
    rows = runs_table.read_csv(str(tmp_path / "sweep" / "runs.csv"))
    assert len(rows) == 6 * 2 * 3 * 2 and {r["max_overlap"] for r in rows} == {"0", "0.5", "inf"}
    point = [{k: v for k, v in r.items() if k not in ("max_overlap", "robot_radius")} for r in rows
             if r["max_overlap"] == "0.5" and r["robot_radius"] == "0.6"]
    assert point == runs_table.read_csv(str(tmp_path / "one" / "runs.csv"))
    for name in ("summary.json", "failures.json"):  # the run's robot is recorded where a replay reads it
        recorded = json.loads((tmp_path / "one" / name).read_text())
        assert (recorded["run"] if name == "summary.json" else recorded)["params"]["robot_radius"] == 0.6
    summary = json.loads((tmp_path / "sweep" / "summary.json").read_text())
    config = summary["configs"]["orbital max_overlap=0.5 robot_radius=0.6"]
    assert config["family"]["max_overlap"] == 0.5 and config["params"]["robot_radius"] == 0.6
    assert len(summary["paired"]) == 6 and summary["run"]["family_sweep"]["max_overlap"] == [0.0, 0.5, "inf"]
    # the default family point is the plain family: the same worlds as a run without family flags
    assert cli.main(["--out", str(tmp_path / "plain"), *flags]) == 0
    default = [{k: v for k, v in r.items() if k not in ("max_overlap", "robot_radius")} for r in rows
               if r["max_overlap"] == "inf" and r["robot_radius"] == "0.8"]
    assert default == runs_table.read_csv(str(tmp_path / "plain" / "runs.csv"))


def test_oracle_columns_spl_and_the_variants_paired(tmp_path, capsys):
    flags = WORLDS[:4] + ["--no-progress", "--modes", "orbital,reactive,orbital-rule2-overlap,reactive-rule2-overlap"]
    assert cli.main(["--out", str(tmp_path / "a"), *flags]) == 0
    rows = runs_table.read_csv(str(tmp_path / "a" / "runs.csv"))
    assert all(r["passable"] == "1" and float(r["shortest_path"]) >= 14 * 2 ** 0.5 - 1e-6 for r in rows)
    for r in rows:  # a robot that reached never beat the shortest path by more than the target's radius
        if r["reached"] == "1":
            assert float(r["path_length"]) >= float(r["shortest_path"]) - 0.2 - 1e-6
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert set(summary["paired"]) == {"all worlds", "rule2-overlap"}
    for config in summary["configs"].values():
        assert 0 <= config["spl"] <= config["success_rate_passable"] <= 1 and config["passable_rate"] == 1
    assert "gain of mean times" in capsys.readouterr().out
    assert cli.main(["--out", str(tmp_path / "b"), *flags, "--no-oracle"]) == 0
    assert "passable" not in runs_table.read_csv(str(tmp_path / "b" / "runs.csv"))[0]
    assert "spl" not in json.loads((tmp_path / "b" / "summary.json").read_text())["configs"]["orbital"]


def test_summary_is_strict_json_with_an_unbounded_family(tmp_path):
    """The default family's overlap bound is infinite: summary.json writes it as "inf", not as the
    Infinity that strict JSON readers refuse."""
    _survey(tmp_path / "out", "--family-sweep", "max_overlap=0.5,inf", "--no-oracle")
    text = (tmp_path / "out" / "summary.json").read_text()
    summary = json.loads(text, parse_constant=lambda name: pytest.fail(f"{name} in summary.json"))
    assert summary["configs"]["orbital max_overlap=inf"]["family"]["max_overlap"] == "inf"


def test_pair_computes_the_gain_of_the_first_mode_over_the_second(tmp_path):
    """--pair reactive:orbital replaces the default pair: its mean gain is the mean of 1 − T_reactive /
    T_orbital over the worlds both reach (runs.csv), and the summary names the two modes."""
    out = tmp_path / "out"
    assert cli.main(["--out", str(out), "--worlds", "12", "--modes", "orbital,reactive", "--no-progress",
                     "--no-oracle", "--pair", "reactive:orbital"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert list(summary["paired"]) == ["reactive:orbital"]
    pair = summary["paired"]["reactive:orbital"]
    assert pair["modes"] == ["reactive", "orbital"]
    times = {}
    for row in runs_table.read_csv(str(out / "runs.csv")):
        if row["reached"] == "1":
            times.setdefault(row["world"], {})[row["mode"]] = float(row["time_to_target"])
    gains = [1 - t["reactive"] / t["orbital"] for t in times.values() if len(t) == 2]
    assert pair["worlds_both_reached"] == len(gains) > 0
    assert pair["mean_gain"] == pytest.approx(sum(gains) / len(gains), abs=1e-6)


def test_every_planner_runs_on_the_same_worlds_in_one_command(tmp_path):
    """--modes of every planner family on a world file: a row per world and mode, each planner's mode
    paired against orbital by default (beside orbital:reactive)."""
    worlds = {"worlds": [{"id": 4, "start": [0, 0], "target": [6, 1], "obstacles": [[3, 0.4, 0.5]]},
                         {"id": 9, "start": [0, 0], "target": [5, -2], "obstacles": [[2.5, -1, 0.4], [4, 2, 0.3]]}]}
    path = tmp_path / "worlds.json"
    path.write_text(json.dumps(worlds))
    modes = ["orbital", "reactive", "apf", "dwa", "dwa-pythonrobotics"]
    out = tmp_path / "out"
    assert cli.main(["--worlds-file", str(path), "--modes", ",".join(modes), "--param", "t_max=40",
                     "--out", str(out), "--no-progress"]) == 0
    rows = runs_table.read_csv(str(out / "runs.csv"))
    assert sorted((r["world"], r["mode"]) for r in rows) == sorted((w, m) for w in ("4", "9") for m in modes)
    summary = json.loads((out / "summary.json").read_text())
    assert list(summary["paired"]) == ["all worlds", "apf:orbital", "dwa:orbital", "dwa-pythonrobotics:orbital"]
    assert summary["configs"]["dwa-pythonrobotics"]["params"]["v_max"] == 1.0  # PythonRobotics' max speed
    assert {summary["configs"][m]["planner"] for m in modes} == {"orbital", "apf", "dwa"}
    paths = {m: [r["path_length"] for r in rows if r["mode"] == m] for m in modes}
    assert len({tuple(p) for m, p in paths.items() if m != "reactive"}) == 4  # four planners, four ways


def test_the_compile_cache_folder_follows_flag_and_environment():
    from orbital_jax.campaign.compile_cache import cache_dir

    home = {"HOME": "/h", "XDG_CACHE_HOME": "/c"}
    assert cache_dir(False, home) == "/c/orbital_jax/xla"
    assert cache_dir(False, {**home, "ORBITAL_JAX_COMPILE_CACHE": "/mine"}) == "/mine"
    assert cache_dir(False, {**home, "ORBITAL_JAX_COMPILE_CACHE": "/mine", "JAX_COMPILATION_CACHE_DIR": "/jax"}) == "/jax"
    assert cache_dir(False, {**home, "ORBITAL_JAX_COMPILE_CACHE": "off", "JAX_COMPILATION_CACHE_DIR": "/jax"}) is None
    assert cache_dir(True, {**home, "JAX_COMPILATION_CACHE_DIR": "/jax"}) is None


def test_a_second_identical_survey_loads_its_programs_from_the_cache(tmp_path):
    """Two identical orbital-survey processes with ORBITAL_JAX_COMPILE_CACHE: the first stores its
    programs, the second adds none and writes the same runs.csv; --no-compile-cache stores nothing."""
    import subprocess
    import sys

    cache = tmp_path / "cache"
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}
    env["ORBITAL_JAX_COMPILE_CACHE"] = str(cache)

    def survey(out, *flags):
        subprocess.run([sys.executable, "-m", "experiments.survey", "--worlds", "4", "--no-oracle", "--no-progress",
                        "--out", str(tmp_path / out), *flags], env=env, check=True, capture_output=True)
        return sorted(p.name for p in cache.iterdir()) if cache.exists() else []

    assert survey("none", "--no-compile-cache") == []
    first = survey("first")
    assert first and survey("second") == first
    assert (tmp_path / "first" / "runs.csv").read_bytes() == (tmp_path / "second" / "runs.csv").read_bytes()


def test_help_lists_the_uncertainty_parameters_with_units():
    text = " ".join(cli.build_parser().format_help().split())
    for piece in ("obstacle_noise [m]", "radius_noise [m]", "pose_noise [m]", "heading_noise [rad]",
                  "sensing_range [m]", "v_noise [m/s]", "w_noise [rad/s]", "obstacle_speed [m/s]"):
        assert piece in text


def test_a_noisy_survey_of_moving_obstacles_replays_its_failures(tmp_path, capsys):
    """failures.json of a noisy survey with moving obstacles carries each world's velocities, bounds and
    noise key: run again from it, every failed world fails the same way, to the same numbers. The table's
    first line says what ran (the family and its obstacles' speed), and the paper's numbers, which are of
    standing obstacles perceived exactly, are not printed beside it."""
    flags = ["--modes", "orbital", "--no-progress", "--no-oracle"]
    capsys.readouterr()
    first = _survey(tmp_path / "first", "--param", "obstacle_noise=0.1", "--param", "v_noise=0.05",
                    "--family-param", "obstacle_speed=0.1")
    text = capsys.readouterr().out
    assert text.splitlines()[0] == ("6 worlds of the paper family, seed 0: obstacles=25 r_min=0.3 r_max=0.8 "
                                    "max_overlap=inf obstacle_speed=0.1* size=16")
    assert "paper" not in text.split("\n", 1)[1].replace("paper family", "")
    with open(tmp_path / "first" / "failures.json", encoding="utf-8") as handle:
        failed = json.load(handle)["worlds"]
    assert failed and all("noise_key" in w and "bounds" in w and len(w["obstacles"][0]) == 5 for w in failed)
    assert cli.main(["--out", str(tmp_path / "again"), "--worlds-file", str(tmp_path / "first" / "failures.json"),
                     *flags]) == 0
    again = {r["world"]: r for r in runs_table.read_csv(str(tmp_path / "again" / "runs.csv"))}
    columns = ("reached", "collided", "time_to_target", "collision_time", "path_length", "min_clearance", "steps")
    for row in first:
        if row["world"] in again:
            assert all(again[row["world"]][c] == row[c] for c in columns)
    assert len(again) == len(failed)
