"""orbital-survey --resume: a survey killed with SIGKILL at a chunk boundary (the `checkpoint.KILL_AFTER`
hook, no timing) and resumed ends with the outputs of an uninterrupted run, byte for byte (summary.json
but for its wall and compile times), in one process and in two; a resume of another configuration is refused."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from orbital_jax.campaign.checkpoint import FOLDER, KILL_AFTER

ROOT = os.path.join(os.path.dirname(__file__), "..")
FLAGS = ["--worlds", "24", "--chunk", "6", "--modes", "orbital,reactive", "--no-progress", "--no-oracle"]


def _survey(out, *flags, kill_after=None):
    env = {**os.environ} | ({KILL_AFTER: str(kill_after)} if kill_after else {})
    return subprocess.run([sys.executable, "-m", "experiments.survey", *FLAGS, "--out", str(out), *flags],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    """The uninterrupted run's outputs."""
    out = tmp_path_factory.mktemp("whole")
    assert _survey(out).returncode == 0
    return out


def _same_outputs(a, b, layout=()):
    """The outputs of two runs agree byte for byte, summary.json but for its times and the `layout`
    fields of its `run` (how many processes and devices ran it, and so the share of live slots: they change
    no result)."""
    for name in ("runs.csv", "failures.json"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    first, second = (json.loads((x / "summary.json").read_text()) for x in (a, b))
    for summary in (first, second):  # the times, which two runs of the same command never share
        for key in ("wall_time_s", "compile_s", *layout):
            del summary["run"][key]
    assert first == second


def test_a_killed_survey_resumes_to_the_uninterrupted_outputs(tmp_path, whole):
    killed = _survey(tmp_path / "run", kill_after=2)
    assert killed.returncode == -9  # SIGKILL after the second chunk was saved
    assert len(list((tmp_path / "run" / FOLDER).glob("*.npz"))) == 2
    assert not (tmp_path / "run" / "runs.csv").exists()
    resumed = _survey(tmp_path / "run", "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert "resumed: 2 of 4 chunks read back" in resumed.stderr  # only the missing two were computed
    _same_outputs(whole, tmp_path / "run")
    assert not (tmp_path / "run" / FOLDER).exists()  # removed once the outputs are whole


def test_a_killed_two_process_survey_resumes(tmp_path, whole):
    """Against the one-process run: two processes give the same rows (tests/test_parallel.py)."""
    killed = _survey(tmp_path / "run", "--processes", "2", kill_after=1)
    assert killed.returncode != 0
    assert not (tmp_path / "run" / "runs.csv").exists()
    resumed = _survey(tmp_path / "run", "--processes", "2", "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert "resumed:" in resumed.stderr
    _same_outputs(whole, tmp_path / "run", layout=("processes", "devices", "live_fraction"))
    # local process 0 ran fig. 11's world beside its share (the parent reads no other), and its gain is the
    # one-process run's (above)
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["fig11_gain"] is not None


def test_a_resume_of_another_configuration_is_one_line(tmp_path):
    assert _survey(tmp_path / "run", kill_after=1).returncode == -9
    other = _survey(tmp_path / "run", "--resume", "--seed", "1")
    assert other.returncode == 2
    lines = other.stderr.strip().splitlines()
    assert len(lines) == 1 and "--resume" in lines[0] and "another seed (0, now 1)" in lines[0]


def test_a_done_line_cut_short_by_a_crash_spoils_only_its_own_chunk(tmp_path):
    """A crash in the middle of appending a done line leaves it unterminated; the next chunk's line starts
    on a line of its own, so that chunk (and every earlier one) is read back and only the cut one is redone."""
    import numpy as np

    from orbital_jax.campaign.checkpoint import Checkpoint

    run = {"seed": 0}
    first = Checkpoint(str(tmp_path), run)
    first.start(resume=False)
    column = {"steps": np.arange(3)}
    first.save(0, 0, 3, column, {"live_steps": 3})
    with open(tmp_path / FOLDER / "done-0.jsonl", "a") as handle:
        handle.write('{"group": 0, "first": 3, "cou')  # cut short
    again = Checkpoint(str(tmp_path), run)
    again.start(resume=True)
    again.save(0, 6, 3, column, {"live_steps": 3})
    last = Checkpoint(str(tmp_path), run)
    last.start(resume=True)
    assert sorted(last.done) == [(0, 0, 3), (0, 6, 3)]
    results, stats = last.load(0, 6, 3)
    assert results["steps"].tolist() == [0, 1, 2] and stats == {"live_steps": 3}
