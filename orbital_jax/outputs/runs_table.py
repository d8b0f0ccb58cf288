"""runs.csv: its columns, its rows (one per world and configuration), and writing a file whole or not at all
(`write_atomic`); reading a table back (`read_csv`)."""

from __future__ import annotations

import csv
import io
import math
import os
import tempfile
from typing import Sequence

import numpy as np

from orbital_jax.survey.modes import Config

OUTCOME_COLUMNS = ("reached", "collided", "collision_at_fault", "timed_out", "success")


NUMBER_COLUMNS = ("time_to_target", "collision_time", "path_length", "min_clearance", "switches",
                  "time_avoiding", "final_distance", "abs_w", "abs_dw", "penetration", "steps")


# The passability oracle's columns (orbital_jax.oracle), written when a run computed them.
ORACLE_COLUMNS = ("passable", "shortest_path")


# Written when a run used candidate lists (`neighbours`): 1 where the job's list failed it (it overflowed,
# or the run outran its skin) and its world was recomputed with the full pass.
LIST_COLUMNS = ("list_overflow",)


SURVEY_OUTPUTS = ("runs.csv", "summary.json", "failures.json")


# The survey plots (`survey_plots`), written into the folder with --plots.
SURVEY_FILES = ("survey_time_to_target.png", "survey_gain.png", "survey_outcomes.png", "survey_failures.png")


def _cells(name: str, column: np.ndarray) -> list[str]:
    """The runs.csv cells of one result column (one configuration's worlds), formatted column-wise: a
    million-world table is written in seconds."""
    if name in OUTCOME_COLUMNS or name in ("passable", "switches", "steps", "list_overflow"):
        return [str(v) for v in column.astype(np.int64).tolist()]
    values = column.astype(np.float64).tolist()
    if name == "shortest_path":  # inf: no collision-free path
        return [f"{v:.6g}" if math.isfinite(v) else "" for v in values]
    if name in ("time_to_target", "collision_time"):  # NaN: the event did not happen
        return ["" if v != v else f"{v:.6g}" for v in values]
    return [f"{v:.6g}" for v in values]


def runs_header(configs: Sequence[Config], results: dict) -> list[str]:
    """runs.csv's header: world, mode, the swept fields, the result columns."""
    return ["world", "mode", *(k for k, _ in configs[0].sweep), *_columns(results)]


def _columns(results: dict) -> tuple[str, ...]:
    return OUTCOME_COLUMNS + NUMBER_COLUMNS + tuple(n for n in ORACLE_COLUMNS + LIST_COLUMNS if n in results)


def config_rows(config: Config, c: int, results: dict, world_ids: np.ndarray):
    """runs.csv's rows of configuration c (`config`) on the worlds of the results' columns (their ids
    `world_ids`), as text blocks of up to 65 536 rows formatted column-wise: bounded memory, a
    million-world table in seconds. No cell needs CSV quoting (numbers, empty cells, mode names), so a row
    is its cells joined by commas, as csv.writer writes it, at half its cost."""
    names = _columns(results)
    fixed = ",".join([config.mode, *(f"{v:.10g}" for _, v in config.sweep)])
    ids = [str(int(w)) for w in np.asarray(world_ids).tolist()]
    for start in range(0, len(ids), 65536):
        part = slice(start, start + 65536)
        worlds = ids[part]
        columns = [worlds, [fixed] * len(worlds)] + [_cells(n, np.asarray(results[n][c][part])) for n in names]
        yield "".join(",".join(row) + "\n" for row in zip(*columns))


def runs_rows(configs: Sequence[Config], results: dict, world_ids: np.ndarray):
    """The header (a row of cells), then the rows of runs.csv as text blocks (`config_rows`): one row per
    world × configuration (a generator, so that a million-world table is written without holding its text
    in memory)."""
    yield runs_header(configs, results)
    for c, config in enumerate(configs):
        yield from config_rows(config, c, results, world_ids)


def csv_text(rows) -> str:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerows(rows)
    return buffer.getvalue()


def write_atomic(path: str, content) -> None:
    """Write `content` to `path` through a temporary file in the same folder and a rename, so that a
    reader never sees a half-written file. `content` is a text, or an iterable whose items are text pieces
    (written as they come, never joined in memory) or CSV rows (sequences of cells)."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp-", suffix=os.path.basename(path))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file the permissions open() would
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as handle:
            if isinstance(content, str):
                handle.write(content)
            else:
                rows = csv.writer(handle, lineterminator="\n")
                for item in content:
                    if isinstance(item, str):
                        handle.write(item)
                    else:
                        rows.writerow(item)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def read_csv(path: str) -> list[dict]:
    with open(path, newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))
