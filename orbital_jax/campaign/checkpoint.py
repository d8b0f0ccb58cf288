"""Durable partial results of a survey, so that a killed run resumes where it stopped (`orbital-survey
--resume`, docs/speed.md).

A run keeps, in `<out>/.orbital-survey-partial/`:
- `manifest.json`: the run's configuration (its `fingerprint`: seed, configurations and their params,
  families or world file, world ids, horizon, precision, chunk size, process count, oracle), written
  once before any work;
- one `.npz` file per finished chunk (a group of configurations on a contiguous piece of a process's
  worlds): every result column of those worlds, exactly as computed, and the chunk's slot statistics;
  each written to a temporary name, flushed to disk (fsync) and renamed, so a file present is whole;
- `done-<rank>.jsonl`: one line per finished chunk, appended and fsync'd after its file: which group and
  world range it holds;
- `compile-<rank>.json`: the seconds a local process (`orbital-survey --processes`) spent compiling;
- `fig11.json`: the fig. 11 gain, which local process 0 computes beside its share.

The local processes of `--processes` hand their results to their parent through these files too.

A resumed run with the same configuration loads the finished chunks and computes only the others; the
results are the same arrays, so the outputs are the uninterrupted run's. A different configuration is
refused (`CheckpointMismatch`). The folder is removed once the outputs are written.
"""

from __future__ import annotations

import json
import os
import shutil
import signal

import numpy as np

FOLDER = ".orbital-survey-partial"
# Test hook (tests/test_resume.py): a process that has saved this many chunks kills itself with SIGKILL,
# at a chunk boundary, as a crash or an out-of-time cluster job would.
KILL_AFTER = "ORBITAL_JAX_KILL_AFTER_CHUNKS"


class CheckpointMismatch(ValueError):
    """A resume whose configuration is not the interrupted run's."""


def _fsync_write(path: str, write) -> None:
    """`write(handle)` into a temporary file beside `path`, flushed to disk, then renamed onto `path`."""
    partial = path + ".tmp"
    with open(partial, "wb") as handle:
        write(handle)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(partial, path)


def _differing(stored: dict, now: dict) -> str:
    """The first field (in `now`'s order) whose value differs, for the refusal line."""
    for key in list(now) + [k for k in stored if k not in now]:
        if stored.get(key) != now.get(key):
            return key
    return "?"


class Checkpoint:
    """The partial results of one run in `out` (see the module docstring), for process `rank`. `check`
    (read only) refuses a resume of another configuration; `start` begins a fresh run."""

    def __init__(self, out: str, fingerprint: dict, rank: int = 0):
        self.out, self.folder, self.rank, self.saved = out, os.path.join(out, FOLDER), rank, 0
        self.manifest = os.path.join(self.folder, "manifest.json")
        self.fingerprint = json.loads(json.dumps(fingerprint))  # as it reads back (lists, not tuples)
        self.done = {}

    def check(self) -> bool:
        """For --resume: whether there is an interrupted run to resume; CheckpointMismatch if it was
        another configuration's. Writes nothing."""
        if not os.path.isfile(self.manifest):
            return False
        with open(self.manifest, encoding="utf-8") as handle:
            stored = json.load(handle)
        if stored != self.fingerprint:
            key = _differing(stored, self.fingerprint)
            raise CheckpointMismatch(
                f"--resume: the interrupted run in {self.out} has another {key} "
                f"({json.dumps(stored.get(key))[:60]}, now {json.dumps(self.fingerprint.get(key))[:60]}); "
                "rerun it as it was, or without --resume to start afresh")
        return True

    def start(self, resume: bool) -> None:
        """Keep (resume, after `check`) or clear (a fresh run: process 0 only) the partial results, then
        read which chunks are done. With several processes, process 0 starts before the others."""
        if not (resume and self.check()) and self.rank == 0:
            shutil.rmtree(self.folder, ignore_errors=True)
            os.makedirs(self.folder)
            _fsync_write(self.manifest, lambda h: h.write(json.dumps(self.fingerprint, indent=1).encode()))
        # A process on another machine, whose --out is not process 0's folder, keeps its own chunks there
        # (a resume then needs the same machines, or a shared --out).
        os.makedirs(self.folder, exist_ok=True)
        self.done = self._read_done()

    def join(self) -> None:
        """Take part in a run that another process has started (`start`): refuse another
        configuration's partial results, then read which chunks are done (by every process)."""
        if not self.check():
            raise CheckpointMismatch(f"{self.folder}: no run was started there")
        self.done = self._read_done()

    def record(self, name: str, value) -> None:
        """Write `value` (JSON) durably as `<name>.json`, for the parent of the local processes."""
        _fsync_write(os.path.join(self.folder, f"{name}.json"), lambda h: h.write(json.dumps(value).encode()))

    def recorded(self, name: str):
        """The value `record` wrote as `name`, or None."""
        path = os.path.join(self.folder, f"{name}.json")
        if not os.path.isfile(path):
            return None
        with open(path, encoding="utf-8") as handle:
            return json.load(handle)

    def record_compile(self, seconds: float) -> None:
        """This process's seconds spent compiling or loading its programs, for `compile_seconds`."""
        self.record(f"compile-{self.rank}", seconds)

    def compile_seconds(self) -> float:
        """The longest compile of the processes that recorded one (they compile side by side)."""
        seconds = [0.0]
        for name in os.listdir(self.folder):
            if name.startswith("compile-") and name.endswith(".json"):
                with open(os.path.join(self.folder, name), encoding="utf-8") as handle:
                    seconds.append(float(json.load(handle)))
        return max(seconds)

    def _read_done(self) -> dict:
        """(group, first world position, count) -> chunk file, for every finished chunk of every process."""
        done = {}
        if not os.path.isdir(self.folder):
            return done
        for name in sorted(os.listdir(self.folder)):
            if name.startswith("done-") and name.endswith(".jsonl"):
                with open(os.path.join(self.folder, name), encoding="utf-8") as handle:
                    for line in handle:
                        try:
                            entry = json.loads(line)
                        except ValueError:  # a line cut short by the crash: its chunk is recomputed
                            continue
                        path = os.path.join(self.folder, entry["file"])
                        if os.path.isfile(path):
                            done[(entry["group"], entry["first"], entry["count"])] = path
        return done

    def load(self, group: int, first: int, count: int):
        """(results, stats) of a finished chunk, or None."""
        path = self.done.get((group, first, count))
        if path is None:
            return None
        with np.load(path) as stored:
            results = {k[2:]: stored[k] for k in stored.files if k.startswith("r:")}
            stats = {k[2:]: int(stored[k]) for k in stored.files if k.startswith("s:")}
        return results, stats

    def save(self, group: int, first: int, count: int, results: dict, stats: dict) -> None:
        """Write a finished chunk durably, then record it in this process's done list."""
        name = f"g{group}-w{first:010d}-n{count}.npz"
        arrays = {f"r:{k}": np.asarray(v) for k, v in results.items()}
        arrays |= {f"s:{k}": np.asarray(v, np.int64) for k, v in stats.items()}
        _fsync_write(os.path.join(self.folder, name), lambda h: np.savez(h, **arrays))
        line = json.dumps({"group": group, "first": first, "count": count, "file": name}) + "\n"
        done = os.path.join(self.folder, f"done-{self.rank}.jsonl")
        with open(done, "a+b") as handle:
            handle.seek(0, os.SEEK_END)
            if handle.tell():  # a line cut short by a crash is ended first, so that it spoils only itself
                handle.seek(-1, os.SEEK_END)
                if handle.read(1) != b"\n":
                    line = "\n" + line
            handle.write(line.encode())
            handle.flush()
            os.fsync(handle.fileno())
        self.saved += 1
        if os.environ.get(KILL_AFTER) and self.saved >= int(os.environ[KILL_AFTER]):
            os.kill(os.getpid(), signal.SIGKILL)

    def finish(self) -> None:
        """The outputs are written: the partial results are no longer needed."""
        shutil.rmtree(self.folder, ignore_errors=True)
