"""Sharding over host devices and multi-process runs give the same per-world results as one device.

Both run in subprocesses: the device count is fixed when JAX starts, and jax.distributed needs one
process per rank."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import jax
import numpy as np
import pytest

from orbital_jax import Params
from orbital_jax.campaign.checkpoint import FOLDER as CHECKPOINT_FOLDER
from orbital_jax.campaign.parallel import free_port
from orbital_jax.campaign.runner import load_parsed, make_plan, save_parsed
from orbital_jax.worlds import families as worlds
from orbital_jax.worlds.worldfile import dumps, parse, world_to_json

RUN = ["--worlds", "24", "--param", "t_max=80", "--no-progress", "--chunk", "16"]


def _survey(out, *flags, devices=4, run=RUN):
    env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}")
    return subprocess.Popen([sys.executable, "-m", "experiments.survey", "--out", str(out), *run, *flags],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _finish(proc, timeout=240):
    out, _ = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, out[-2000:]
    return out


@pytest.fixture(scope="module")
def single(tmp_path_factory):
    """runs.csv of the one-process, one-device run that every layout must reproduce."""
    out = tmp_path_factory.mktemp("single")
    _finish(_survey(out, devices=1))
    return (out / "runs.csv").read_text()


def _first_world(csv_text):
    """The header and the rows of world 0 of a runs.csv (a one-world survey of the same seed)."""
    lines = csv_text.splitlines(keepends=True)
    return "".join(lines[:1] + [line for line in lines[1:] if line.startswith("0,")])


def test_sharded_over_four_host_devices_matches_one_device(tmp_path, single):
    _finish(_survey(tmp_path / "four", "--devices", "4"))
    assert (tmp_path / "four" / "runs.csv").read_text() == single


def _distributed(out, *flags):
    """Two jax.distributed processes (a cluster's layout) on this machine, one device each."""
    address = f"localhost:{free_port()}"
    ranks = [_survey(out, "--coordinator", address, "--num-processes", "2", "--process-id", str(r), *flags,
                     devices=1) for r in (0, 1)]
    for proc in ranks:
        _finish(proc)


def test_two_processes_merge_into_the_single_process_result(tmp_path, single):
    _distributed(tmp_path / "multi")
    assert (tmp_path / "multi" / "runs.csv").read_text() == single
    assert not (tmp_path / "multi" / ".tmp-runs.csv").exists()


def test_local_processes_pinned_one_per_core_match_one_process(tmp_path, single):
    """`--processes 2` starts two processes on this machine, one per core, each computing its share into
    the checkpoint, which the parent reads back."""
    if len(os.sched_getaffinity(0)) < 2:
        pytest.skip("needs two cores")
    _finish(_survey(tmp_path / "pinned", "--processes", "2", devices=1))
    assert (tmp_path / "pinned" / "runs.csv").read_text() == single
    assert json.loads((tmp_path / "pinned" / "summary.json").read_text())["run"]["processes"] == 2


def test_local_processes_take_a_world_file_as_their_parent_built_it(tmp_path):
    """A world file is read and checked by the parent alone: its --processes children take the batches it
    built (`campaign.save_parsed`, beside the checkpoint), and the runs are one process's, row for row."""
    if len(os.sched_getaffinity(0)) < 2:
        pytest.skip("needs two cores")
    batch = jax.tree.map(np.asarray, worlds.generate(3, np.arange(24)))
    entries = [world_to_json(jax.tree.map(lambda a: a[w], batch), id=w) for w in range(24)]
    path = tmp_path / "worlds.json"
    path.write_text(dumps(Params(), entries))
    flags = ["--worlds-file", str(path), *RUN[2:]]
    _finish(_survey(tmp_path / "one", *flags, "--processes", "1", devices=1, run=()))
    _finish(_survey(tmp_path / "two", *flags, "--processes", "2", devices=1, run=()))
    assert (tmp_path / "two" / "runs.csv").read_text() == (tmp_path / "one" / "runs.csv").read_text()


def test_the_parsed_worlds_a_parent_saves_are_its_plans_bit_for_bit(tmp_path):
    """`save_parsed` then `load_parsed`: the file's params, ids, digest and every group's batch (moving
    obstacles too) as the parent's plan holds them."""
    batch = jax.tree.map(np.asarray, worlds.generate(1, np.arange(5), worlds.make_family("paper", obstacle_speed=0.1)))
    entries = [world_to_json(jax.tree.map(lambda a: a[w], batch), id=10 + w) for w in range(5)]
    text = dumps(Params(margin=0.4), entries)
    (tmp_path / "w.json").write_text(text)
    file_params, raw = parse(text)
    base = Params().replace(**file_params)
    plan = make_plan(base, ["orbital", "reactive"], {"robot_radius": [0.2, 0.3]}, [({}, None, None)], 0,
                     worlds_file=str(tmp_path / "w.json"), raw_worlds=raw, file_params=file_params)
    folder = tmp_path / "out" / CHECKPOINT_FOLDER
    folder.mkdir(parents=True)
    save_parsed(plan, str(folder))
    parsed = load_parsed(str(tmp_path / "out"))
    assert parsed.overrides == file_params and parsed.digest == plan.worlds_file_hash
    np.testing.assert_array_equal(parsed.ids, plan.world_ids)
    assert len(parsed.batches) == len(plan.groups) == 2  # a world group per robot radius
    for g, stored in enumerate(parsed.batches):
        built = plan.world_chunk(np.arange(5), g)
        assert jax.tree.structure(stored) == jax.tree.structure(built)
        for a, b in zip(jax.tree.leaves(stored), jax.tree.leaves(built)):
            assert a.dtype == b.dtype and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("layout", ["distributed", "local"])
def test_a_process_without_worlds_still_ends_the_run(tmp_path, single, layout):
    """One world for two processes: the second has none (a distributed one gathers empty columns, a
    local one computes nothing), and the run ends (it once waited for ever) with world 0's rows."""
    if layout == "local" and len(os.sched_getaffinity(0)) < 2:
        pytest.skip("needs two cores")
    if layout == "distributed":
        _distributed(tmp_path / "run", "--worlds", "1")
    else:
        _finish(_survey(tmp_path / "run", "--worlds", "1", "--processes", "2", devices=1), timeout=120)
    assert (tmp_path / "run" / "runs.csv").read_text() == _first_world(single)


def test_the_default_layout_is_one_process_for_small_surveys_and_one_per_core_for_large(monkeypatch):
    """`parallel.default_processes` (the `--processes 0` choice) on a CPU: one process where the extra
    processes' start-up outweighs their saving, one per core past the crossing, one on a single core."""
    import jax

    from orbital_jax.campaign import parallel

    monkeypatch.setattr(jax, "default_backend", lambda: "cpu")
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    assert parallel.default_processes(2 * 1000, 1000) == 1  # the paper's survey
    assert parallel.default_processes(2 * 8000, 8000) == 2  # past the measured crossing (near 6000)
    assert parallel.default_processes(2 * 20000, 20000) == 2
    crossing = parallel.PROCESS_START_S / (2 * parallel.PROCESS_SAVING_PER_JOB_S
                                           + parallel.PROCESS_SAVING_PER_ORACLE_WORLD_S)
    assert 2000 < crossing < 20000
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0}, raising=False)
    assert parallel.default_processes(2 * 20000, 20000) == 1
