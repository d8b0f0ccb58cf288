"""Shared fixtures: compiled batch rollouts are built once per session and reused across tests."""

from __future__ import annotations

import os
import shutil
import tempfile

# Two host devices let the sharding tests run in the main process too; they are harmless elsewhere.
os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")
os.environ.setdefault("MPLBACKEND", "Agg")
# One persistent compilation cache for the suite, inherited by the processes the tests start (the local
# survey processes, the benchmark's pinned processes, the notebook kernels), so each loads the programs
# another already compiled. It is kept between runs, under the user's cache home, so a second run loads
# what the first compiled: JAX keys each program by its text, the JAX and XLA versions, the devices and
# the flags, so a stale entry is never loaded (JAX does not evict: remove the folder to reclaim it).
# ORBITAL_JAX_TEST_CACHE=off: a fresh one, removed at the end (a cold run, as on CI's clean
# machine); ORBITAL_JAX_TEST_CACHE=DIR: that folder.
_SETTING = os.environ.get("ORBITAL_JAX_TEST_CACHE", "")
_TEMPORARY = _SETTING.lower() in ("off", "0", "false", "no", "none")
if _TEMPORARY:
    _CACHE = tempfile.mkdtemp(prefix="orbital-jax-test-cache-")
    os.environ["ORBITAL_JAX_TEST_CACHE"] = _CACHE  # the xdist workers share the controller's folder
else:
    _base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    _CACHE = _SETTING or os.path.join(_base, "orbital_jax", "test-xla")
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", _CACHE)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")


def pytest_sessionfinish(session, exitstatus):
    if _TEMPORARY:  # the process that made it (its xdist workers and subprocesses inherit the folder)
        shutil.rmtree(_CACHE, ignore_errors=True)


# ORBITAL_JAX_TEST_PROFILE=FILE: every test's JAX tracing, lowering and compiling seconds (in this
# process, not its subprocesses), one JSON line per test appended to FILE: where a run spends its time.
if os.environ.get("ORBITAL_JAX_TEST_PROFILE"):
    import collections
    import json

    import jax
    import pytest

    _SPENT, _COMPILED = collections.Counter(), []

    def _listen(event, secs, **kwargs):
        _SPENT.update({event: secs})
        if event == "/jax/core/compile/backend_compile_duration":
            _COMPILED.append((kwargs.get("fun_name", "?"), round(secs, 2)))

    jax.monitoring.register_event_duration_secs_listener(_listen)

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_protocol(item, nextitem):
        _SPENT.clear()
        _COMPILED.clear()
        yield
        with open(os.environ["ORBITAL_JAX_TEST_PROFILE"], "a", encoding="utf-8") as handle:
            handle.write(json.dumps({"test": item.nodeid, **{k: round(v, 3) for k, v in _SPENT.items()},
                                     "compiled": _COMPILED}) + "\n")
