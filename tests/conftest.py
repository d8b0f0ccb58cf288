"""Shared fixtures: compiled batch rollouts are built once per session and reused across tests."""

from __future__ import annotations

import os
import shutil
import tempfile

# Two host devices let the sharding tests run in the main process too; they are harmless elsewhere.
os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")
os.environ.setdefault("MPLBACKEND", "Agg")
# One persistent compilation cache for the session, inherited by the processes the tests start (the
# multi-process survey, the benchmark's pinned processes, the notebook kernels): each compiles the programs
# the main process already has. Removed at the end, so no run reuses another's programs.
_CACHE = tempfile.mkdtemp(prefix="orbital-jax-test-cache-")
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", _CACHE)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")


def pytest_sessionfinish(session, exitstatus):
    shutil.rmtree(_CACHE, ignore_errors=True)
