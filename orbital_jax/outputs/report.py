"""Survey outputs: the per-run table (runs.csv), summary.json, failures.json, atomic file writing, the
terminal summary table, the comparison of a run against a baseline table (regression checks), and
reading a survey folder back (`load_survey`)."""

from __future__ import annotations

import csv
import dataclasses
import io
import itertools
import json
import math
import os
import tempfile
from typing import Sequence

import numpy as np

from orbital_jax.survey.engine import Config
from orbital_jax.survey.modes import PLANNER_OF
from orbital_jax.survey.stats import paired_gain, summarise

OUTCOME_COLUMNS = ("reached", "collided", "timed_out", "success")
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
# Paper figures (§VI): every run reaches the target; orbital is 6 % faster on average, 8 % on fig. 11.
PAPER = {"success_rate": 1.0, "mean_gain": 0.06, "fig11_gain": 0.08}


def config_summaries(configs: Sequence[Config], results: dict, groups: Sequence[Sequence[int]],
                     families: Sequence) -> dict:
    """summary.json's `configs`: each configuration's mode, planner, sweep point, params and statistics
    (`stats.summarise`), and the world family (`worlds.Family`, None for a world file) of its group."""
    from orbital_jax.survey.modes import PLUGINS
    from orbital_jax.worlds.worldfile import params_to_json

    out = {config.name: {"mode": config.mode, "planner": config.planner, "sweep": dict(config.sweep),
                         **({"planner_source": PLUGINS[config.planner]} if config.planner in PLUGINS else {}),
                         "params": params_to_json(config.params), **summarise(results, c)}
           for c, config in enumerate(configs)}
    for group, family in zip(groups, families):
        for c in group:
            out[configs[c].name]["family"] = family and dataclasses.asdict(family)
    return out


def default_pairs(modes: dict, pairs) -> list[tuple[str, int, int]]:
    """(label, index of A, index of B) of the paired comparisons at one point (`modes`: mode -> config
    index): the `pairs` (A, B) given, labelled "A:B", or by default each orbital<suffix> mode against
    reactive<suffix>, labelled by the suffix, and each other planner's mode against orbital, labelled
    "mode:orbital"."""
    if pairs:
        return [(f"{a}:{b}", modes[a], modes[b]) for a, b in pairs]
    found = []
    for mode, o in modes.items():
        variant = mode[len("orbital"):]
        if mode.startswith("orbital") and "reactive" + variant in modes:
            found.append((variant.strip("-"), o, modes["reactive" + variant]))
    if "orbital" in modes:
        found += [(f"{mode}:orbital", i, modes["orbital"]) for mode, i in modes.items() if mode in PLANNER_OF]
    return found


def paired_summaries(configs: Sequence[Config], results: dict, pairs, seed: int) -> dict:
    """summary.json's `paired`: the paired time gain (`stats.paired_gain`, bootstrap seeded by `seed`) of
    every pair of `default_pairs` at every sweep point, labelled by the pair and the point."""
    by_point: dict = {}
    for c, config in enumerate(configs):
        by_point.setdefault(config.sweep, {})[config.mode] = c
    out = {}
    for point, modes in by_point.items():
        for name, a, b in default_pairs(modes, pairs):
            both = results["reached"][a] & results["reached"][b]
            label = " ".join([name] * bool(name) + [f"{k}={v:.10g}" for k, v in point]) or "all worlds"
            out[label] = {"modes": [configs[a].mode, configs[b].mode], "sweep": dict(point),
                          **paired_gain(results["time_to_target"][a], results["time_to_target"][b], both, seed=seed)}
    return out


def survey_summary(plan, options, results: dict, pairs, worlds: dict, fig11_gain, wall: float,
                   load: dict) -> dict:
    """summary.json of a survey run (`campaign`): every configuration's statistics, the paired gains
    (`pairs` given, or `default_pairs`), the fig. 11 gain, and the run: `worlds` (family or world file,
    counts, family parameters), seed, precision, layout, base params, platform, wall time, the live
    fraction of the computed slot-steps and the seconds spent compiling (`load`)."""
    import platform

    import jax

    from orbital_jax.worlds.worldfile import params_to_json

    return {"configs": config_summaries(plan.configs, results, plan.groups, plan.families),
            "paired": paired_summaries(plan.configs, results, pairs, plan.seed),
            "fig11_gain": fig11_gain,
            "run": {
                **worlds,
                "seed": plan.seed,
                "dtype": np.dtype(options.dtype).name,
                "chunk": options.chunk,
                "slots": options.slots,
                "min_slots": options.min_slots,
                "devices": options.devices,
                "params": params_to_json(plan.base),
                "horizon_steps": plan.num_steps,
                "jax_version": jax.__version__,
                "device": str(jax.devices()[0].device_kind),
                "backend": jax.default_backend(),
                "python": platform.python_version(),
                "wall_time_s": wall,
                "live_fraction": load["live_steps"] / max(load["slot_steps"], 1),
                "compile_s": load.get("compile_s", 0.0),  # this process's (process 0's)
                "processes": load.get("processes", jax.process_count()),
            }}


def strict_json(value):
    """`value` with its infinite or NaN numbers as the strings "inf", "-inf", "nan" (strict JSON has no
    such numbers, and the default family's overlap bound is infinite)."""
    if isinstance(value, dict):
        return {k: strict_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict_json(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value


def params_line(plan) -> str:
    """The effective base params of a plan for the terminal: every field (those the modes set left out),
    `*` on those that differ from the defaults; swept fields named."""
    from orbital_jax.core.types import Params
    from orbital_jax.survey.modes import MODES
    from orbital_jax.worlds.worldfile import params_to_json

    mode_set = {k for c in plan.configs for k in MODES[c.mode]}
    swept = [k for k, _ in plan.configs[0].sweep]
    default = params_to_json(Params())
    cells = [f"{k}={_shown(v)}{'*' if v != default[k] else ''}"
             for k, v in params_to_json(plan.base).items() if k not in mode_set and k not in swept]
    return ("params (* not the default): " + " ".join(cells)
            + (f"; swept: {', '.join(swept)}" if swept else ""))


def write_survey(out: str, plan, results: dict, summary: dict, plots: bool = False, chunk: int = 1024,
                 parts=None) -> list[str]:
    """Write a survey's runs.csv, summary.json and failures.json (its worlds rebuilt `chunk` at a time, as
    the run built them), each whole or not at all, and its plots when asked; remove the outputs of an
    earlier run in `out` that this one did not write (the plots of a run with plots, rerun without), so
    that the folder describes one run. `parts`: the `campaign.SharedOutputs` of local processes, whose
    text the files are joined from when they wrote it all. Returns the paths."""
    from orbital_jax.campaign.runner import failure_entries
    from orbital_jax.worlds.worldfile import iter_dump_parts, separated

    written = [os.path.join(out, name) for name in SURVEY_OUTPUTS]
    if parts is not None and parts.complete(plan):
        write_atomic(written[0], itertools.chain([runs_header(plan.configs, results)], parts.runs(plan)))
        write_atomic(written[2], iter_dump_parts(plan.base, parts.failures(plan)))
    else:
        write_atomic(written[0], runs_rows(plan.configs, results, plan.world_ids))
        write_atomic(written[2], iter_dump_parts(plan.base, [separated(failure_entries(plan, results, chunk))]))
    write_atomic(written[1], json.dumps(strict_json(summary), indent=1, allow_nan=False))
    if plots:
        from orbital_jax.viz.survey_plots import survey_plots

        written += survey_plots(out)
    kept = {os.path.abspath(p) for p in written}
    for name in SURVEY_OUTPUTS + SURVEY_FILES:
        path = os.path.abspath(os.path.join(out, name))
        if path not in kept and os.path.isfile(path):
            os.unlink(path)
    return written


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
        changes += [(label, name, ref[name], row[name]) for name in OUTCOME_COLUMNS if row[name] != ref[name]]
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


def _pct(x) -> str:
    return "—" if x is None else f"{100 * x:.1f} %"


def _sec(x) -> str:
    return "—" if x is None else f"{x:.1f}"


def _shown(value) -> str:
    """A parameter's value as the terminal prints it."""
    if isinstance(value, (bool, str)):
        return str(value).lower()
    return "inf" if value is None else f"{value:g}"


def worlds_line(summary: dict) -> str:
    """What a survey ran on, as the terminal's first line: the world count and seed, and the family with
    every parameter (`*` on those that differ from the family's defaults, swept ones named), or the
    world file."""
    from orbital_jax.worlds.families import FAMILY_PARAMS, make_family

    run = summary["run"]
    head = f"{run['worlds']} worlds"
    if run.get("worlds_file"):
        return f"{head} from {run['worlds_file']}, noise seed {run['seed']}"
    family = strict_json(next(iter(summary["configs"].values()))["family"])  # as summary.json holds it
    default = strict_json(dataclasses.asdict(make_family(family["name"])))
    swept = run.get("family_sweep") or {}
    cells = [f"{k}={_shown(family[k])}{'*' if family[k] != default[k] else ''}"
             for k in FAMILY_PARAMS if k not in swept]
    line = f"{head} of the {family['name']} family, seed {run['seed']}: " + " ".join(cells)
    return line + "".join(f"; swept: {k}={','.join(_shown(v) for v in values)}" for k, values in swept.items())


def paper_setting(s: dict) -> bool:
    """Whether a configuration's summary (summary.json's `configs` entry) is one the paper's §VI numbers
    speak of: the paper's orbital or reactive mode on the default `paper` family, with exact perception
    and motion (every uncertainty parameter off)."""
    from orbital_jax.sim.noise import NOISE_PARAMS
    from orbital_jax.worlds.families import make_family

    family, params = s.get("family"), s.get("params", {})
    exact = all(params.get(k, 0) in (0, None) for k in NOISE_PARAMS)  # sensing_range: null is unlimited
    return (s.get("mode") in ("orbital", "reactive") and exact
            and family is not None and strict_json(family) == strict_json(dataclasses.asdict(make_family("paper"))))


def summary_table(summary: dict) -> str:
    """The terminal table: what ran on which worlds (`worlds_line`, when the summary says: summary.json's
    `run`), one line per configuration, then the paired comparisons; the paper's numbers beside the
    paper's configurations only (`paper_setting`)."""
    configs = summary["configs"]
    lines = ([worlds_line(summary)] if "run" in summary else []) + [
             f"{'config':<28} {'worlds':>6} {'success':>8} {'reach':>8} {'collide':>8} {'timeout':>8} "
             f"{'T mean':>7} {'T med':>7} {'T p95':>7} {'path':>6} {'min clr':>7} {'pass.':>7} {'on pass.':>8} "
             f"{'SPL':>5}"]
    for name, s in configs.items():
        spl = "—" if s.get("spl") is None else f"{s['spl']:.3f}"
        lines.append(
            f"{name:<28} {s['worlds']:>6} {_pct(s['success_rate']):>8} {_pct(s['reach_rate']):>8} "
            f"{_pct(s['collision_rate']):>8} {_pct(s['timeout_rate']):>8} {_sec(s['time_to_target_mean']):>7} "
            f"{_sec(s['time_to_target_median']):>7} {_sec(s['time_to_target_p95']):>7} "
            f"{s['path_length_mean']:>6.1f} {s['min_clearance']:>7.2f} {_pct(s.get('passable_rate')):>7} "
            f"{_pct(s.get('success_rate_passable')):>8} {spl:>5}"
        )
        f = s["failures"]
        if sum(f.values()):
            lines.append(f"{'':<28} failures: {f['collision']} collision, {f['oscillation']} oscillation, "
                         f"{f['trapped']} trapped")
    paper_configs = [name for name, s in configs.items() if paper_setting(s)]
    if paper_configs:
        lines.append(f"paper (§VI), beside {' and '.join(paper_configs)}: success {_pct(PAPER['success_rate'])} "
                     "in every run")
    by_mode = {(s.get("mode"), tuple(sorted(s.get("sweep", {}).items()))): s for s in configs.values()}
    for name, p in summary.get("paired", {}).items():
        first, second = p.get("modes", ("orbital", "reactive"))
        point = tuple(sorted(p.get("sweep", {}).items()))
        # The paper's 6 % compares its orbital and reactive activations on its worlds: beside that pair only.
        paper_pair = (first, second) == ("orbital", "reactive") and all(
            paper_setting(by_mode.get((m, point), {})) for m in (first, second))
        if first.startswith("orbital") and second == "reactive" + first[len("orbital"):]:
            first, second = "orbital", "reactive"  # the activation rules, as the paper names them
        ci, cm = p["ci95"], p.get("gain_of_means_ci95")
        ours = "—" if p["mean_gain"] is None else (
            f"mean of gains {_pct(p['mean_gain'])} [95 % CI {_pct(ci[0])}, {_pct(ci[1])}], gain of mean times "
            f"{_pct(p.get('gain_of_means'))} [{_pct(cm and cm[0])}, {_pct(cm and cm[1])}] on "
            f"{p['worlds_both_reached']} worlds, {first} faster in {_pct(p['orbital_faster'])}")
        paper = f"; paper {_pct(PAPER['mean_gain'])}" if paper_pair else ""
        lines.append(f"time gain {first} vs {second} ({name}): ours {ours}{paper}")
    if summary.get("fig11_gain") is not None:
        paper = f"; paper {_pct(PAPER['fig11_gain'])}" if "orbital" in paper_configs else ""
        lines.append(f"time gain on the fig. 11 world: ours {_pct(summary['fig11_gain'])}{paper}")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------------------
# Reading a survey folder back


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
    from orbital_jax.worlds.worldfile import loads

    try:
        raw = json.loads(text)
        if isinstance(raw, dict) and raw.get("worlds") == []:
            return raw, None, []
        params, worlds = loads(text, source=source)
    except ValueError as error:  # JSONDecodeError and WorldFileError
        raise SurveyDataError(str(error) if source in str(error) else f"{source}: {error}") from None
    return raw, params, worlds
