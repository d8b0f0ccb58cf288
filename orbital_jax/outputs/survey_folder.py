"""A survey folder: writing runs.csv, summary.json and failures.json together (`write_survey`), and reading
them back and checking them (`load_survey`)."""

from __future__ import annotations

import csv
import dataclasses
import itertools
import json
import os

from orbital_jax.outputs.failures import failure_entries
from orbital_jax.outputs.runs_table import (
    SURVEY_FILES,
    SURVEY_OUTPUTS,
    runs_header,
    runs_rows,
    write_atomic,
)
from orbital_jax.outputs.summaries import strict_json
from orbital_jax.worlds.worldfile import (
    iter_dump_parts,
    loads,
    separated,
)


def write_survey(out: str, plan, results: dict, summary: dict, chunk: int = 1024, parts=None) -> list[str]:
    """Write a survey's runs.csv, summary.json and failures.json (its worlds rebuilt `chunk` at a time, as
    the run built them), each whole or not at all; remove the outputs of an earlier run in `out`
    that this one did not write (the plots of a run with plots, which the command draws afterwards when
    asked, `viz.survey_plots`), so that the folder describes one run.
    `parts`: the `campaign.SharedOutputs` of local processes, whose text the files are joined from when
    they wrote it all. Returns the paths."""

    written = [os.path.join(out, name) for name in SURVEY_OUTPUTS]
    if parts is not None and parts.complete(plan):
        write_atomic(written[0], itertools.chain([runs_header(plan.configs, results)], parts.runs(plan)))
        write_atomic(written[2], iter_dump_parts(plan.base, parts.failures(plan)))
    else:
        write_atomic(written[0], runs_rows(plan.configs, results, plan.world_ids))
        write_atomic(written[2], iter_dump_parts(plan.base, [separated(failure_entries(plan, results, chunk))]))
    write_atomic(written[1], json.dumps(strict_json(summary), indent=1, allow_nan=False))
    kept = {os.path.abspath(p) for p in written}
    for name in SURVEY_OUTPUTS + SURVEY_FILES:
        path = os.path.abspath(os.path.join(out, name))
        if path not in kept and os.path.isfile(path):
            os.unlink(path)
    return written


class SurveyDataError(ValueError):
    """A survey folder that cannot be plotted (missing or malformed summary.json / runs.csv / failures.json)."""


@dataclasses.dataclass
class SurveyData:
    folder: str
    summary: dict
    rows: list[dict]
    failures: tuple | None  # failures.json parsed: (raw object, Params, [World]), None when absent


def load_survey(folder: str) -> SurveyData:
    """Read and check summary.json and runs.csv (and failures.json when present) of a survey folder."""
    if not os.path.isdir(folder):
        raise SurveyDataError(f"{folder}: no such folder")
    summary_path, runs_path = os.path.join(folder, "summary.json"), os.path.join(folder, "runs.csv")
    for p in (summary_path, runs_path):
        if not os.path.isfile(p):
            raise SurveyDataError(f"{p}: missing (a survey folder holds summary.json and runs.csv)")
    try:
        with open(summary_path, encoding="utf-8") as handle:
            summary = json.load(handle)
    except (OSError, json.JSONDecodeError) as error:
        raise SurveyDataError(f"{summary_path}: not readable JSON ({error})") from None
    if not isinstance(summary, dict) or not isinstance(summary.get("configs"), dict) or not summary["configs"]:
        raise SurveyDataError(f"{summary_path}: expected an object with a non-empty 'configs' object")
    for name, s in summary["configs"].items():
        missing = [k for k in ("success_rate", "collision_rate", "timeout_rate") if k not in s]
        if missing:
            raise SurveyDataError(f"{summary_path}: config {name!r} lacks {missing[0]!r}")
    try:
        with open(runs_path, newline="", encoding="utf-8") as handle:
            rows = list(csv.DictReader(handle))
    except (OSError, csv.Error, UnicodeDecodeError) as error:
        raise SurveyDataError(f"{runs_path}: not a readable CSV ({error})") from None
    need = {"world", "mode", "reached", "time_to_target"}
    if not rows or not need <= set(rows[0]):
        raise SurveyDataError(f"{runs_path}: expected rows with columns {', '.join(sorted(need))}")
    failures_path = os.path.join(folder, "failures.json")
    failures = None
    if os.path.isfile(failures_path):
        with open(failures_path, encoding="utf-8") as handle:
            failures = parse_failures(handle.read(), failures_path)
    return SurveyData(folder, summary, rows, failures)


def parse_failures(text: str, source: str = "failures.json") -> tuple:
    """(raw object, Params, [World]) of a failures.json text; an empty 'worlds' list is allowed (a survey
    without failure). Raises SurveyDataError."""

    try:
        raw = json.loads(text)
        if isinstance(raw, dict) and raw.get("worlds") == []:
            return raw, None, []
        params, worlds = loads(text, source=source)
    except ValueError as error:  # JSONDecodeError and WorldFileError
        raise SurveyDataError(str(error) if source in str(error) else f"{source}: {error}") from None
    return raw, params, worlds
