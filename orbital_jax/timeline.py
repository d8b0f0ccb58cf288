"""Where a command's time goes, process by process (docs/benchmarks.md "Start-up"). With
`ORBITAL_JAX_TIMELINE=FILE` set, orbital-survey starts FILE afresh, and it and its local processes
append a line to FILE as they finish each phase (`mark`: imports, the first chunk's worlds, run and
oracle, the fig. 11 world, the outputs); `python -m orbital_jax.timeline FILE` prints them per process,
in seconds from the first process's start. Without the variable `mark` does nothing.

Times are on the machine's boot clock, which every process shares, and each line carries its process's
start (Linux's /proc/self/stat), so the time before the first mark (Python and JAX starting) is
counted too; elsewhere the wall clock, and processes start at their first mark.
"""

from __future__ import annotations

import json
import os
import sys
import time

ENV = "ORBITAL_JAX_TIMELINE"
_CLOCK = getattr(time, "CLOCK_BOOTTIME", None)


def _now() -> float:
    return time.clock_gettime(_CLOCK) if _CLOCK is not None else time.time()


def _started() -> float | None:
    """This process's start on the boot clock (field 22 of /proc/self/stat, in clock ticks), or None."""
    if _CLOCK is None:
        return None
    try:
        with open("/proc/self/stat", encoding="ascii") as handle:
            fields = handle.read().rsplit(")", 1)[1].split()  # after the command name, which may hold spaces
        return int(fields[19]) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


_IMPORTED = _now()


def since_start() -> float:
    """Seconds since this process started (since this module was imported where the start is unknown)."""
    started = _started()
    return _now() - (_IMPORTED if started is None else started)


_failed = []  # a file that could not be written: warned about once, then no more marks


def mark(label: str, fresh: bool = False) -> None:
    """Record that this process has just finished `label`, when ORBITAL_JAX_TIMELINE names a file;
    `fresh`: empty the file first (the command's first mark; its local processes append). A file that
    cannot be written is one warning: a diagnostic never stops a survey."""
    path = os.environ.get(ENV)
    if not path or _failed:
        return
    line = json.dumps({"pid": os.getpid(), "parent": os.getppid(), "t": _now(), "started": _started(),
                       "label": label})
    try:
        with open(path, "w" if fresh else "a", encoding="utf-8") as handle:
            handle.write(line + "\n")
    except OSError as error:
        _failed.append(path)
        print(f"orbital_jax.timeline: warning: {ENV}={path}: {error}; no timeline", file=sys.stderr)


def read(path: str) -> dict[int, dict]:
    """pid -> {"parent", "started", "marks": [(t, label)]} of a timeline file, in the order written."""
    processes = {}
    with open(path, encoding="utf-8") as handle:
        for line in handle:
            entry = json.loads(line)
            process = processes.setdefault(entry["pid"], {"parent": entry["parent"], "marks": [],
                                                          "started": entry["started"]})
            process["marks"].append((entry["t"], entry["label"]))
    for process in processes.values():
        if process["started"] is None:
            process["started"] = process["marks"][0][0]
    return processes


def table(processes: dict[int, dict]) -> str:
    """Each process's marks: seconds from the first process's start, and from the mark before."""
    zero = min(p["started"] for p in processes.values())
    lines = []
    for pid, process in sorted(processes.items(), key=lambda item: item[1]["started"]):
        by = f"started by {process['parent']}" if process["parent"] in processes else "the command"
        lines.append(f"process {pid} ({by}), started at {process['started'] - zero:.2f} s:")
        before = process["started"]
        for t, label in process["marks"]:
            lines.append(f"  {t - zero:7.2f} s  +{t - before:5.2f} s  {label}")
            before = t
    return "\n".join(lines)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print("usage: python -m orbital_jax.timeline FILE (written by a command run with "
              f"{ENV}=FILE)", file=sys.stderr)
        return 2
    try:
        processes = read(argv[0])
    except (OSError, ValueError, KeyError, TypeError) as error:
        print(f"orbital_jax.timeline: error: {argv[0]}: {error}", file=sys.stderr)
        return 2
    if not processes:
        print(f"orbital_jax.timeline: error: {argv[0]}: no marks", file=sys.stderr)
        return 2
    print(table(processes))
    return 0


if __name__ == "__main__":
    sys.exit(main())
