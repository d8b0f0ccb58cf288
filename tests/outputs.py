"""What tests of outputs share: an `Outcome`'s event times are NaN exactly where the event did not happen,
and every other output is finite (`badly_formed`); bad input is one line and exit status 2 (`one_error_line`)."""

from __future__ import annotations

import numpy as np

from orbital_jax.core.types import OUTCOME_NAMES, Outcome

EVENT_TIMES = {"time_to_target": "reached", "collision_time": "collided"}


def badly_formed(out: Outcome, infinite_clearance: bool = False) -> list[str]:
    """The Outcome fields that break that rule (+inf allowed for `min_clearance` of a world with no
    obstacle when `infinite_clearance`)."""
    bad = []
    for name in OUTCOME_NAMES:
        value = np.asarray(getattr(out, name), dtype=np.float64)
        if name in EVENT_TIMES:
            happened = np.asarray(getattr(out, EVENT_TIMES[name]), dtype=bool)
            ok = np.array_equal(np.isfinite(value), happened) and np.all(np.isnan(value[~happened]))
        else:
            ok = np.all(np.isfinite(value) | (infinite_clearance & (name == "min_clearance") & np.isposinf(value)))
        if not ok:
            bad.append(name)
    return bad


def one_error_line(status: int, capsys, expect: str) -> None:
    """A command's bad input: exit status 2 and one line on stderr that holds `expect`."""
    err = capsys.readouterr().err.strip()
    assert status == 2 and len(err.splitlines()) == 1 and expect in err, err
