"""The persistent compilation cache of the command-line tools: JAX's on-disk cache of compiled XLA
programs, so that a command run again with the same shapes loads its programs instead of compiling
them (the default `orbital-survey`: 14.4 s → 6.7 s on 2 cores, docs/speed.md).

Where it lives, first match wins: off with `--no-compile-cache` or `ORBITAL_JAX_COMPILE_CACHE=off`;
JAX's own `JAX_COMPILATION_CACHE_DIR` when set; the folder `ORBITAL_JAX_COMPILE_CACHE` names; else
`$XDG_CACHE_HOME/orbital_jax/xla` (`~/.cache/orbital_jax/xla`). JAX keys each entry by the program, the
JAX and XLA versions and the devices, so a stale entry is never loaded; the folder is trusted code (do
not share it with users you do not trust). `orbital-bench` does not use it: its compile times are cold.
"""

from __future__ import annotations

import os
from typing import Mapping

import jax

ENV = "ORBITAL_JAX_COMPILE_CACHE"
OFF = ("off", "0", "false", "no", "none")


def cache_dir(disabled: bool = False, environ: Mapping[str, str] = os.environ) -> str | None:
    """The cache folder the rules above give (None: off)."""
    setting = environ.get(ENV, "")
    if disabled or setting.lower() in OFF:
        return None
    if environ.get("JAX_COMPILATION_CACHE_DIR"):
        return environ["JAX_COMPILATION_CACHE_DIR"]
    if setting:
        return setting
    base = environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "orbital_jax", "xla")


_HITS = [0]  # programs this process loaded from the persistent cache (JAX's monitoring events)
_LISTENING = []


def loaded() -> int:
    """How many programs this process has loaded from the persistent cache so far (0 before `enable`)."""
    return _HITS[0]


def _count(event: str, **_) -> None:
    if event == "/jax/compilation_cache/cache_hits":
        _HITS[0] += 1


def enable(disabled: bool = False) -> str | None:
    """Point JAX at `cache_dir(disabled)` (or turn its cache off) before the first compilation; programs
    that compile in under half a second are not stored. Returns the folder."""

    if not _LISTENING:
        jax.monitoring.register_event_listener(_count)
        _LISTENING.append(True)
    path = cache_dir(disabled)
    if path is None:
        jax.config.update("jax_enable_compilation_cache", False)
        return None
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    return path
