"""Shared fixtures: compiled batch rollouts are built once per session and reused across tests."""

from __future__ import annotations

import os

# Two host devices let the sharding tests run in the main process too; they are harmless elsewhere.
os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")
os.environ.setdefault("MPLBACKEND", "Agg")
