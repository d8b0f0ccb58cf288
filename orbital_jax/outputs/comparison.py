"""A run's runs.csv against a baseline table (`orbital-survey --compare`, the regression set): rows matched by
world and configuration, baseline-only and new-only rows counted apart."""

from __future__ import annotations

import dataclasses

from orbital_jax.outputs.runs_table import (
    LIST_COLUMNS,
    NUMBER_COLUMNS,
    ORACLE_COLUMNS,
    OUTCOME_COLUMNS,
)


@dataclasses.dataclass(frozen=True)
class Comparison:
    """Two runs tables compared row by row, a row being one world under one configuration (its world,
    mode and swept values): the changes in the rows both hold, as (row label, column, baseline value, new
    value), and the labels of the rows only one of them holds."""

    changes: list
    baseline_only: list
    new_only: list
    common: int  # rows both tables hold

    def __bool__(self) -> bool:
        return bool(self.changes or self.baseline_only or self.new_only)


def _row_label(key: tuple) -> str:
    return ", ".join(f"{a}={b}" for a, b in key)


def differences(new: list[dict], baseline: list[dict], time_tol: float = 0.5, rel_tol: float = 0.01) -> Comparison:
    """The `Comparison` of two runs tables: a changed outcome, or a time to target that moved by more than
    max(time_tol seconds, rel_tol × baseline), in each row both hold (rows matched on every non-metric
    column: world, mode, swept values), and the rows only one holds."""
    metric = set(OUTCOME_COLUMNS) | set(NUMBER_COLUMNS) | set(ORACLE_COLUMNS) | set(LIST_COLUMNS)

    def key(row):
        return tuple((k, v) for k, v in row.items() if k not in metric)

    old = {key(r): r for r in baseline}
    changes, new_only, seen = [], [], set()
    for row in new:
        k = key(row)
        ref = old.get(k)
        if ref is None:
            new_only.append(_row_label(k))
            continue
        seen.add(k)
        label = _row_label(k)
        # Only the columns both hold: a baseline written before a column existed still compares.
        changes += [(label, name, ref[name], row[name]) for name in OUTCOME_COLUMNS
                    if name in ref and name in row and row[name] != ref[name]]
        a, b = ref["time_to_target"], row["time_to_target"]
        if a and b and abs(float(a) - float(b)) > max(time_tol, rel_tol * float(a)):
            changes.append((label, "time_to_target", a, b))
    return Comparison(changes, [_row_label(k) for k in old if k not in seen], new_only, len(seen))


def compare(new: list[dict], baseline: list[dict], time_tol: float = 0.5, rel_tol: float = 0.01) -> list[str]:
    """The differences of `differences`, one readable line each."""
    found = differences(new, baseline, time_tol, rel_tol)
    return ([f"{label}: {name} {a} -> {b}" for label, name, a, b in found.changes]
            + [f"{label}: missing from this run" for label in found.baseline_only]
            + [f"{label}: not in the baseline" for label in found.new_only])


def _some(labels: list[str], shown: int = 3) -> str:
    """The first `shown` row labels, and how many more."""
    more = len(labels) - shown
    return "; ".join(labels[:shown]) + (f"; and {more} more" if more > 0 else "")


def _rows(n: int) -> str:
    return f"{n} row" + "s" * (n != 1)


def compare_summary(found: Comparison) -> str:
    """A few lines on a `Comparison`: how many of the rows both tables hold differ, which columns changed
    and how often, the largest change (of time to target if any moved), and the rows only one holds."""
    rows = {label for label, _, _, _ in found.changes}
    if not found.changes:
        lines = [f"no difference in the {found.common} rows both tables hold"]
    else:
        counts = {}
        for _, name, _, _ in found.changes:
            counts[name] = counts.get(name, 0) + 1
        changed = ", ".join(f"{name} {n}" for name, n in sorted(counts.items(), key=lambda c: -c[1]))
        lines = [f"{len(rows)} of the {found.common} rows both tables hold differ: {changed}"]
        times = [d for d in found.changes if d[1] == "time_to_target"]
        label, name, a, b = max(times, key=lambda d: abs(float(d[3]) - float(d[2]))) if times else found.changes[0]
        shift = f" ({float(b) - float(a):+.3g} s)" if times else ""
        lines.append(f"largest change: {name} at {label}: {a} -> {b}{shift}")
    if found.baseline_only:
        lines.append(f"{_rows(len(found.baseline_only))} only in the baseline: {_some(found.baseline_only)}")
    if found.new_only:
        lines.append(f"{_rows(len(found.new_only))} only in this run: {_some(found.new_only)}")
    return "\n".join(lines)
