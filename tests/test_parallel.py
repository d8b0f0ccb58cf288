"""Sharding over host devices and multi-process runs give the same per-world results as one device.

Both run in subprocesses: the device count is fixed when JAX starts, and jax.distributed needs one
process per rank."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from orbital_jax.parallel import free_port

RUN = ["--worlds", "24", "--param", "t_max=80", "--no-progress", "--chunk", "16"]


def _survey(out, *flags, devices=4, timeout=240):
    env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}")
    return subprocess.Popen([sys.executable, "-m", "experiments.survey", "--out", str(out), *RUN, *flags],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _finish(proc, timeout=240):
    out, _ = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, out[-2000:]
    return out


def test_sharded_over_four_host_devices_matches_one_device(tmp_path):
    _finish(_survey(tmp_path / "one", "--devices", "1"))
    _finish(_survey(tmp_path / "four", "--devices", "4"))
    assert (tmp_path / "one" / "runs.csv").read_bytes() == (tmp_path / "four" / "runs.csv").read_bytes()


def test_two_processes_merge_into_the_single_process_result(tmp_path):
    address = f"localhost:{free_port()}"
    flags = ["--coordinator", address, "--num-processes", "2"]
    ranks = [_survey(tmp_path / "multi", *flags, "--process-id", str(r), devices=1) for r in (0, 1)]
    for proc in ranks:
        _finish(proc)
    _finish(_survey(tmp_path / "single", devices=1))
    assert (tmp_path / "multi" / "runs.csv").read_bytes() == (tmp_path / "single" / "runs.csv").read_bytes()
    assert not (tmp_path / "multi" / ".tmp-runs.csv").exists()


def test_local_processes_pinned_one_per_core_match_one_process(tmp_path):
    """`--processes 2` starts two jax.distributed processes on this machine, one per core."""
    if len(os.sched_getaffinity(0)) < 2:
        pytest.skip("needs two cores")
    _finish(_survey(tmp_path / "pinned", "--processes", "2", devices=1))
    _finish(_survey(tmp_path / "single", devices=1))
    assert (tmp_path / "pinned" / "runs.csv").read_bytes() == (tmp_path / "single" / "runs.csv").read_bytes()
    assert json.loads((tmp_path / "pinned" / "summary.json").read_text())["run"]["processes"] == 2


def test_a_process_without_worlds_still_joins_the_gather(tmp_path):
    """One world for two processes: the second has none, gathers empty columns, and the run ends (it
    once waited for ever)."""
    if len(os.sched_getaffinity(0)) < 2:
        pytest.skip("needs two cores")
    flags = ["--worlds", "1", "--processes", "2"]
    _finish(_survey(tmp_path / "pinned", *flags, devices=1), timeout=120)
    _finish(_survey(tmp_path / "single", "--worlds", "1", devices=1), timeout=120)
    assert (tmp_path / "pinned" / "runs.csv").read_bytes() == (tmp_path / "single" / "runs.csv").read_bytes()
