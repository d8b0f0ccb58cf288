"""Running a survey on every core of a machine or on a cluster: host devices, pinned processes,
`jax.distributed`, and each process's share of the worlds (docs/speed.md).

The functions that change how JAX starts (`use_all_cpu_cores`, `pin_to_core`) must run before JAX is
initialised. Bad input is a ValueError (the command-line tools turn it into one error line).
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time

import jax
import numpy as np


def use_all_cpu_cores() -> None:
    """On a CPU, one XLA device does not use every core: ask for one host device per core, unless the
    user chose a count. Must run before JAX starts (it has no effect once JAX is initialised)."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_force_host_platform_device_count" not in flags:
        count = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
        os.environ["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count={count}".strip()


def pin_to_core(core: int) -> None:
    """Pin this process to one core with one XLA host device (a `--processes` child), whatever XLA_FLAGS
    it inherited: a second host device on the same core slows the first by 1.8× (docs/benchmarks.md).
    Must run before JAX starts."""
    try:
        os.sched_setaffinity(0, {core})
    except (OSError, ValueError) as error:
        raise ValueError(f"--pin-core {core}: {error}") from None
    flags = re.sub(r"--xla_force_host_platform_device_count=\S*", "", os.environ.get("XLA_FLAGS", ""))
    os.environ["XLA_FLAGS"] = f"{flags.strip()} --xla_force_host_platform_device_count=1".strip()


def start_distributed(coordinator: str | None, num_processes: int, process_id: int) -> None:
    """Join a multi-process run (`jax.distributed`, CPU processes over Gloo) when `coordinator` is given."""
    if coordinator is None:
        return
    if num_processes < 1 or not 0 <= process_id < num_processes:
        raise ValueError(f"--process-id {process_id} must be in [0, --num-processes {num_processes})")

    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(coordinator, num_processes, process_id)


# The default layout (`orbital-survey --processes`, docs/benchmarks.md "The whole command"): on 2 cores,
# one pinned process per core saves about 25 µs per job (world × configuration) of the paper's modes,
# and half the shortest-path oracle's 34 µs per world, against one process with a host device per core;
# it costs about 0.4 s more to start (the parent imports JAX before it starts the processes, each of
# which imports it again). Fitted to `orbital-survey --processes 1` and `2` at 2000 to 20 000 worlds,
# three sittings: the saving 56-84 µs per world, the start 0.28-0.43 s; the crossing near 6000 worlds.
PROCESS_SAVING_PER_JOB_S = 25e-6
PROCESS_SAVING_PER_ORACLE_WORLD_S = 17e-6
PROCESS_START_S = 0.4


def default_processes(jobs: int, oracle_worlds: int) -> int:
    """The local process count that runs a survey of `jobs` jobs (and `oracle_worlds` shortest paths)
    fastest end to end: one per core on a multi-core CPU when the measured saving beats the start-up
    (constants above), else 1."""

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1
    if jax.default_backend() != "cpu" or cores < 2:
        return 1
    saving = jobs * PROCESS_SAVING_PER_JOB_S + oracle_worlds * PROCESS_SAVING_PER_ORACLE_WORLD_S
    return cores if saving > PROCESS_START_S else 1


def world_share(num_worlds: int, count: int, rank: int) -> np.ndarray:
    """Process `rank`'s contiguous block of the global world indices, of `count` processes."""
    share = -(-num_worlds // count)
    return np.arange(min(rank * share, num_worlds), min((rank + 1) * share, num_worlds))


def free_port() -> int:
    """A TCP port of this host that nothing listens on now (for the coordinator)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def local_cores(count: int) -> list[int]:
    """The cores `count` local processes are pinned to, one each."""
    cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    if not cores:
        raise ValueError("--processes needs a Linux host (CPU affinity)")
    if count > len(cores):
        raise ValueError(f"--processes {count}: this machine has {len(cores)} core(s) for this process")
    return cores[:count]


def exit_with_parent() -> None:
    """A local child process ends when its parent does, however the parent ended (a killed parent runs no
    cleanup, and jax.distributed makes the child ignore SIGTERM)."""
    parent = os.getppid()

    def watch():
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def run_local_processes(module: str, argv: list[str], cores: list[int]) -> int:
    """Rerun `python -m module argv` as one process per core, each pinned to its core and using one
    device (`--pin-core`, `--local-share`, `--num-processes`, `--process-id` are added: each computes its
    share, `campaign.run_share`); the exit status. On a CPU this is faster than one host device per core
    in one process, whose devices share XLA's thread pool across the cores (docs/benchmarks.md). The
    first process to fail stops the others; so does a SIGTERM or SIGHUP to this one."""

    def stop(signum, _frame):
        raise SystemExit(128 + signum)

    for signum in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, stop)
    children = [subprocess.Popen([sys.executable, "-m", module, *argv, "--processes", "1",
                                  "--devices", "1", "--pin-core", str(core), "--local-share",
                                  "--num-processes", str(len(cores)), "--process-id", str(rank)])
                for rank, core in enumerate(cores)]
    try:
        while True:
            codes = [c.poll() for c in children]
            failed = [code for code in codes if code]
            if failed or all(code == 0 for code in codes):
                # a child killed by a signal has a negative code: report it as a shell does
                return (failed[0] if failed[0] > 0 else 128 - failed[0]) if failed else 0
            time.sleep(0.05)
    finally:
        for c in children:
            if c.poll() is None:
                c.kill()
            c.wait()
