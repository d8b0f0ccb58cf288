"""How many times each compiled program of the package has been traced: a trace precedes every
compilation (or load from the persistent cache) of a new program, so the count is what shows that a
change of a traced parameter compiled nothing new (Jumanji's `assert_max_traces`). The tests and the
notebooks read it; `traced(name)` runs inside the function JAX traces, so it counts traces, not calls.

- "rollout": `simulate.rollout`, one program per planner, noise, `num_steps`, `record` and input shape;
- "chunk": the survey's chunk program (`survey.evaluate_chunk`);
- "worlds": the world generator (`worlds.families`), one program per family name, obstacle count,
  bounded overlap and motion, and batch size;
- "batch": the figures' batched recorded rollout (`plotting`).
"""

from __future__ import annotations

import collections

_TRACES: collections.Counter = collections.Counter()


def traced(name: str) -> None:
    """Count one trace of program `name` (called from inside the traced function)."""
    _TRACES[name] += 1


def count(name: str) -> int:
    """How many times program `name` has been traced in this process."""
    return _TRACES[name]
