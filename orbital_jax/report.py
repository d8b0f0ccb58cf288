"""Survey outputs: the per-run table (runs.csv), the per-configuration and paired parts of summary.json,
atomic file writing, the terminal summary table, and the comparison of a run against a baseline table
(regression checks)."""

from __future__ import annotations

import csv
import dataclasses
import io
import os
import tempfile
from typing import Sequence

import numpy as np

from .stats import paired_gain, summarise
from .survey import PLANNER_OF, Config

OUTCOME_COLUMNS = ("reached", "collided", "timed_out", "success")
NUMBER_COLUMNS = ("time_to_target", "collision_time", "path_length", "min_clearance", "switches",
                  "time_avoiding", "final_distance", "abs_w", "abs_dw", "penetration", "steps")
# The passability oracle's columns (orbital_jax.oracle), written when a run computed them.
ORACLE_COLUMNS = ("passable", "shortest_path")
# Paper figures (§VI): every run reaches the target; orbital is 6 % faster on average, 8 % on fig. 11.
PAPER = {"success_rate": 1.0, "mean_gain": 0.06, "fig11_gain": 0.08}


def config_summaries(configs: Sequence[Config], results: dict, groups: Sequence[Sequence[int]],
                     families: Sequence) -> dict:
    """summary.json's `configs`: each configuration's mode, planner, sweep point, params and statistics
    (`stats.summarise`), and the world family (`worlds.Family`, None for a world file) of its group."""
    from .worldfile import params_to_json

    out = {config.name: {"mode": config.mode, "planner": config.planner, "sweep": dict(config.sweep),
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


def _cell(name: str, value) -> str:
    if name in OUTCOME_COLUMNS or name == "passable":
        return str(int(value))
    if name == "shortest_path" and not np.isfinite(value):
        return ""  # no collision-free path
    if name in ("switches", "steps"):
        return str(int(value))
    if name in ("time_to_target", "collision_time") and np.isnan(value):
        return ""  # the event did not happen
    return f"{float(value):.6g}"


def runs_rows(configs: Sequence[Config], results: dict, world_ids: np.ndarray):
    """The header, then the rows of runs.csv: one row per world × configuration (a generator, so that a
    million-world table is written without holding its text in memory)."""
    sweep_keys = [k for k, _ in configs[0].sweep]
    names = OUTCOME_COLUMNS + NUMBER_COLUMNS + tuple(n for n in ORACLE_COLUMNS if n in results)
    yield ["world", "mode", *sweep_keys, *names]
    for c, config in enumerate(configs):
        fixed = [config.mode, *(f"{v:.10g}" for _, v in config.sweep)]
        columns = [results[n][c] for n in names]
        for i, world in enumerate(world_ids):
            yield [str(int(world)), *fixed, *(_cell(n, col[i]) for n, col in zip(names, columns))]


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


def differences(new: list[dict], baseline: list[dict], time_tol: float = 0.5,
                rel_tol: float = 0.01) -> list[tuple[str, str, str, str]]:
    """(row label, column, baseline value, new value) for each difference between two runs tables: a
    changed outcome, or a time to target that moved by more than max(time_tol seconds, rel_tol × baseline).
    Rows are matched on every non-metric column; a row in one table only has the column "row" and the
    values "missing" / "present"."""
    metric = set(OUTCOME_COLUMNS) | set(NUMBER_COLUMNS) | set(ORACLE_COLUMNS)

    def key(row):
        return tuple((k, v) for k, v in row.items() if k not in metric)

    def label(k):
        return ", ".join(f"{a}={b}" for a, b in k)

    old = {key(r): r for r in baseline}
    diffs = []
    seen = set()
    for row in new:
        k = key(row)
        if k not in old:
            diffs.append((label(k), "row", "missing", "present"))
            continue
        seen.add(k)
        ref = old[k]
        diffs += [(label(k), name, ref[name], row[name]) for name in OUTCOME_COLUMNS if row[name] != ref[name]]
        a, b = ref["time_to_target"], row["time_to_target"]
        if a and b and abs(float(a) - float(b)) > max(time_tol, rel_tol * float(a)):
            diffs.append((label(k), "time_to_target", a, b))
    return diffs + [(label(k), "row", "present", "missing") for k in old if k not in seen]


def compare(new: list[dict], baseline: list[dict], time_tol: float = 0.5, rel_tol: float = 0.01) -> list[str]:
    """The differences of `differences`, one readable line each."""
    where = {"missing": "not in the baseline", "present": "missing from this run"}
    return [f"{label}: {where[a]}" if name == "row" else f"{label}: {name} {a} -> {b}"
            for label, name, a, b in differences(new, baseline, time_tol, rel_tol)]


def compare_summary(diffs: list[tuple[str, str, str, str]], rows: int) -> str:
    """A few lines on `differences`' output for a table of `rows` rows: how many rows differ, which
    columns changed and how often, and the largest change (of time to target if any moved)."""
    if not diffs:
        return f"no difference in {rows} rows"
    counts = {}
    for _, name, _, _ in diffs:
        counts[name] = counts.get(name, 0) + 1
    changed = ", ".join(f"{name} {n}" for name, n in sorted(counts.items(), key=lambda c: -c[1]))
    lines = [f"{len({d[0] for d in diffs})} of {rows} rows differ: {changed}"]
    times = [d for d in diffs if d[1] == "time_to_target"]
    if times:
        label, name, a, b = max(times, key=lambda d: abs(float(d[3]) - float(d[2])))
        lines.append(f"largest change: {name} at {label}: {a} -> {b} ({float(b) - float(a):+.3g} s)")
    else:
        label, name, a, b = diffs[0]
        lines.append(f"largest change: {name} at {label}: {a} -> {b}")
    return "\n".join(lines)


def _pct(x) -> str:
    return "—" if x is None else f"{100 * x:.1f} %"


def _sec(x) -> str:
    return "—" if x is None else f"{x:.1f}"


def summary_table(summary: dict) -> str:
    """The terminal table: one line per configuration, then the paired comparison beside the paper."""
    lines = [f"{'config':<28} {'worlds':>6} {'success':>8} {'reach':>8} {'collide':>8} {'timeout':>8} "
             f"{'T mean':>7} {'T med':>7} {'T p95':>7} {'path':>6} {'min clr':>7} {'pass.':>7} {'on pass.':>8} "
             f"{'SPL':>5}"]
    for name, s in summary["configs"].items():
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
    if any(s.get("mode", "orbital").startswith(("orbital", "reactive")) for s in summary["configs"].values()):
        lines.append(f"paper (§VI): success {_pct(PAPER['success_rate'])} in every run")  # its two activations
    for name, p in summary.get("paired", {}).items():
        first, second = p.get("modes", ("orbital", "reactive"))
        paper_pair = first.startswith("orbital") and second == "reactive" + first[len("orbital"):]
        if paper_pair:  # the activation rules, as the paper names them
            first, second = "orbital", "reactive"
        ci, cm = p["ci95"], p.get("gain_of_means_ci95")
        ours = "—" if p["mean_gain"] is None else (
            f"mean of gains {_pct(p['mean_gain'])} [95 % CI {_pct(ci[0])}, {_pct(ci[1])}], gain of mean times "
            f"{_pct(p.get('gain_of_means'))} [{_pct(cm and cm[0])}, {_pct(cm and cm[1])}] on "
            f"{p['worlds_both_reached']} worlds, {first} faster in {_pct(p['orbital_faster'])}")
        # The paper's 6 % compares orbital with reactive activation: beside those pairs only.
        paper = f"; paper {_pct(PAPER['mean_gain'])}" if paper_pair else ""
        lines.append(f"time gain {first} vs {second} ({name}): ours {ours}{paper}")
    if summary.get("fig11_gain") is not None:
        lines.append(f"time gain on the fig. 11 world: ours {_pct(summary['fig11_gain'])}; "
                     f"paper {_pct(PAPER['fig11_gain'])}")
    return "\n".join(lines)
