"""The plots of a survey folder (summary.json, runs.csv, failures.json; read by `survey_folder.load_survey`):
the time-to-target distribution, the paired gains, the outcome rates, and the failure page (the failing
worlds re-run with their trajectories)."""

from __future__ import annotations

import math
import os

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from orbital_jax.core.types import Params
from orbital_jax.outputs.runs_table import (
    LIST_COLUMNS,
    NUMBER_COLUMNS,
    ORACLE_COLUMNS,
    OUTCOME_COLUMNS,
    SURVEY_FILES,
)
from orbital_jax.outputs.survey_folder import load_survey
from orbital_jax.survey.modes import MODES, planner_of
from orbital_jax.survey.stats import failure_type, world_gains
from orbital_jax.viz.plotting import (
    MODE_COLOURS,
    Run,
    controller_handles,
    describe,
    finish_axes,
    plot_controller_path,
    plot_obstacle_paths,
    plot_world,
    plural,
    save_figure,
    simulate,
    stalled,
    world_limits,
)

_FIXED_COLUMNS = {"world", "mode", *OUTCOME_COLUMNS, *NUMBER_COLUMNS, *ORACLE_COLUMNS, *LIST_COLUMNS}


def _sweep_columns(rows: list[dict]) -> list[str]:
    return [k for k in rows[0] if k not in _FIXED_COLUMNS]


def _config_of(row: dict, sweep: list[str]) -> str:
    """The summary's config name of a runs.csv row (mode, then ' key=value' per sweep column)."""
    return row["mode"] + "".join(f" {k}={float(row[k]):g}" for k in sweep)


def plot_time_ecdf(ax, rows: list[dict]) -> None:
    """Empirical distribution of the time to target per configuration, over all worlds (so each curve ends
    at its reach rate)."""
    sweep = _sweep_columns(rows)
    times: dict[str, list[float]] = {}
    counts: dict[str, int] = {}
    for row in rows:
        name = _config_of(row, sweep)
        counts[name] = counts.get(name, 0) + 1
        times.setdefault(name, [])
        if row["reached"] == "1" and row["time_to_target"] != "":
            times[name].append(float(row["time_to_target"]))
    for i, (name, ts) in enumerate(times.items()):
        ts = np.sort(np.asarray(ts))
        frac = np.arange(1, len(ts) + 1) / counts[name]
        colour = MODE_COLOURS.get(name, f"C{i}")
        med = f", median {np.median(ts):.1f} s" if len(ts) else ""
        ax.step(np.concatenate([[0], ts]), np.concatenate([[0], frac]), where="post", color=colour, lw=1.6,
                label=f"{name}: {100 * len(ts) / counts[name]:.1f} % reached{med}")
    ax.set_xlabel("time to target [s]")
    ax.set_ylabel("fraction of worlds reached by then")
    ax.set_ylim(0, 1.02)
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.legend(loc="upper left", fontsize=8)


def paired_gains(rows: list[dict], summary: dict) -> dict[str, np.ndarray]:
    """Per-world 1 − T_A / T_B of every pair of summary['paired'] (its `modes` A, B at its sweep point) on
    the worlds where both reached, labelled as there."""
    sweep = _sweep_columns(rows)
    times: dict[tuple, dict[str, float]] = {}
    for row in rows:
        if row["reached"] == "1" and row["time_to_target"]:
            times.setdefault((tuple(f"{float(row[k]):.10g}" for k in sweep), row["world"]), {})[row["mode"]] = \
                float(row["time_to_target"])
    gains: dict[str, np.ndarray] = {}
    for label, pair in (summary.get("paired") or {}).items():
        a, b = pair.get("modes") or ("orbital", "reactive")
        point = tuple(f"{float((pair.get('sweep') or {}).get(k, np.nan)):.10g}" for k in sweep)
        t_a, t_b = np.array([[t[a], t[b]] for (at, _), t in times.items()
                             if at == point and a in t and b in t]).reshape(-1, 2).T
        gains[label] = world_gains(t_a, t_b, t_b > 0)
    return {k: v for k, v in gains.items() if len(v)}


def plot_gain(ax, rows: list[dict], summary: dict) -> None:
    """Histogram of the paired gain per world, with the mean and the bootstrap 95 % interval of
    summary['paired'] and the paper's 6 %."""
    gains = paired_gains(rows, summary)
    paired = summary.get("paired", {}) or {}
    if not gains:
        ax.text(0.5, 0.5, "no world where both modes of a pair reached the target",
                ha="center", va="center", transform=ax.transAxes)
        ax.set_axis_off()
        return
    allg = np.concatenate(list(gains.values()))
    bins = np.linspace(min(allg.min(), -0.05), max(allg.max(), 0.1), 31)
    for i, (label, g) in enumerate(gains.items()):
        colour = f"C{i}" if len(gains) > 1 else "tab:green"
        ax.hist(g, bins=bins, color=colour, alpha=0.55 if len(gains) > 1 else 0.75,
                histtype="stepfilled", edgecolor=colour, label=f"{label}: {len(g)} worlds")
        p = paired.get(label) or {}
        if p.get("mean_gain") is not None:
            ax.axvline(p["mean_gain"], color=colour if len(gains) > 1 else "k", lw=1.8,
                       label=f"mean {100 * p['mean_gain']:.1f} %, {(p.get('modes') or ['orbital'])[0]} faster in "
                             f"{100 * p['orbital_faster']:.0f} % of them")
            if p.get("ci95"):
                lo, hi = p["ci95"]
                ax.axvspan(lo, hi, color=colour if len(gains) > 1 else "k", alpha=0.15,
                           label=f"95 % CI [{100 * lo:.1f} %, {100 * hi:.1f} %]")
    ax.axvline(0.0, color="0.4", lw=0.8, ls=":")
    ax.axvline(0.06, color="tab:purple", lw=1.2, ls="--", label="paper: orbital over reactive, mean gain 6 %")
    ax.set_xlabel("gain $1 - T_A / T_B$ of each pair A:B (worlds where both reached)")
    ax.set_ylabel("worlds")
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.legend(loc="upper left", fontsize=7)


def _family(summary: dict) -> str:
    run = summary.get("run") or {}
    if run.get("family"):
        return f"family '{run['family']}'"
    if run.get("worlds_file"):
        return f"worlds of {os.path.basename(str(run['worlds_file']))}"
    return "survey"


def plot_outcome_rates(ax, summary: dict) -> None:
    """Grouped bars: success, collision and timeout rates per configuration."""
    names = list(summary["configs"])
    kinds = (("success_rate", "success", "tab:green"), ("collision_rate", "collision", "tab:red"),
             ("timeout_rate", "timeout", "tab:gray"))
    x = np.arange(len(names))
    width = 0.8 / len(kinds)
    for j, (key, label, colour) in enumerate(kinds):
        values = [100 * float(summary["configs"][n][key]) for n in names]
        bars = ax.bar(x + (j - 1) * width, values, width, color=colour, label=label)
        ax.bar_label(bars, fmt="%.1f", fontsize=7, padding=1)
    ax.set_xticks(x, names, rotation=15 if len(names) > 3 else 0, fontsize=8)
    ax.set_ylabel("worlds [%]")
    ax.set_ylim(0, 110)
    ax.axhline(100, color="tab:purple", lw=1, ls="--", label="paper: 100 % reached")
    ax.grid(True, axis="y", lw=0.3, alpha=0.5)
    ax.legend(loc="upper right", fontsize=8, ncols=2)


def _config_params(name: str, base: Params) -> Params | None:
    """Params of a summary config name ('mode' or 'mode key=value ...') on top of the file's params."""

    mode, *points = name.split()
    if mode not in MODES:
        return None
    overrides = dict(MODES[mode])
    for text in points:
        key, _, value = text.partition("=")
        try:
            overrides[key] = float(value)
        except ValueError:
            return None
    try:
        return base.replace(**overrides)
    except ValueError:
        return None


def failing_runs(failures: tuple, limit: int = 6) -> list[tuple[dict, str, str, Run]]:
    """Up to `limit` failing worlds of a parsed failures.json (`parse_failures`), failure types taken in
    turn (collision, oscillation, trapped) so that each kind is shown, each re-run with rollout(record=True)
    in its first failing configuration with the file's params. Returns (meta, config, failure type, Run)."""
    raw, params, worlds = failures
    if not worlds:
        return []
    queues: dict[str, list] = {}
    for i, (w_raw, world) in enumerate(zip(raw["worlds"], worlds)):
        meta = {**(w_raw.get("meta") or {}), "world": w_raw.get("id", i)}  # the world's id names its panel
        for config, kind in (meta.get("failures") or {}).items():
            p = _config_params(config, params)
            if p is not None:
                queues.setdefault(kind, []).append((meta, config, kind, world, p))
                break
    picked = []
    order = [k for k in ("collision", "oscillation", "trapped") if k in queues] + \
            [k for k in queues if k not in ("collision", "oscillation", "trapped")]
    while len(picked) < limit and any(queues[k] for k in order):
        for k in order:
            if queues[k] and len(picked) < limit:
                picked.append(queues[k].pop(0))

    # each replayed by its configuration's planner (the mode, the name's first word)
    runs = simulate([(world, p, planner_of(config.split()[0])) for _, config, _, world, p in picked])
    return [(meta, config, kind, run) for (meta, config, kind, _, _), run in zip(picked, runs)]


def failures_figure(failures: tuple | None, limit: int = 6) -> Figure:
    """The failure page: up to `limit` failing worlds of a parsed failures.json and their re-run
    trajectories (coloured by controller), or a short page saying there is none. At least 6.5 inches wide,
    the title on two lines and the legend in at most `columns + 1` columns, so that with one panel the
    title and legend still fit."""

    runs = failing_runs(failures, limit) if failures else []
    title = (f"Failing worlds of the survey (up to {limit})\n"
             "re-run with rollout(record=True), params from failures.json")
    if not runs:
        fig = Figure(figsize=(6.5, 2.4), layout="constrained")
        ax = fig.subplots()
        ax.text(0.5, 0.5, "no failing world in this survey", ha="center", va="center", fontsize=12,
                transform=ax.transAxes)
        ax.set_axis_off()
        fig.suptitle(title, fontsize=11)
        return fig
    cols = min(len(runs), 3)
    rows = math.ceil(len(runs) / cols)
    fig = Figure(figsize=(max(5.2 * cols, 6.5), 5.3 * rows + 1.0), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    for ax, (meta, config, kind, run) in zip(axes, runs):
        o = run.outcome
        again = failure_type(bool(o.reached), bool(o.collided), int(o.switches)) or "success"
        plot_world(ax, run.world, run.params, influence=True)
        plot_obstacle_paths(ax, run)
        plot_controller_path(ax, run, lw=1.6, legend=False)
        stall = stalled(run)
        if stall.any():
            where = np.asarray(run.trajectory.pose)[: run.steps, :2][stall]
            ax.plot(where[:, 0], where[:, 1], ls="none", marker="o", ms=7, mfc="none", mec="magenta",
                    mew=1.2, zorder=7)
        xlim, ylim = world_limits(run.world, run.params, [run.path()], pad=0.3)
        finish_axes(ax, xlim, ylim)
        rerun = "" if again == kind else f" (re-run: {again})"
        spin = f"; {stall.sum() * run.dt:.0f} s turning on the spot" if stall.any() else ""
        ax.set_title(f"world {meta.get('world', '?')} · {config}: {kind}{rerun}\n{describe(run)}, "
                     f"{plural(int(o.switches), 'switch')}{spin}", fontsize=9)
    for ax in axes[len(runs):]:
        ax.set_axis_off()
    handles = controller_handles() + [
        Line2D([], [], ls="none", marker="o", ms=7, mfc="none", mec="magenta", mew=1.2,
               label="avoiding with v < 0.1 m/s (saturation: turning on the spot)")]
    fig.legend(handles=handles, loc="outside lower center", ncols=min(cols + 1, 3), fontsize=8)
    fig.suptitle(title, fontsize=11)
    # lay out once more from the drawn state: the first constrained layout of these equal-aspect panels
    # can leave them overlapping the titles and the legend (tick labels change once the panels are shrunk)
    fig.draw_without_rendering()
    return fig


def save_failures_page(path: str, failures: tuple | None, limit: int = 6) -> str:
    """Write `failures_figure(failures, limit)` to `path`; returns `path`."""
    return save_figure(failures_figure(failures, limit), path)


def survey_plots(out_dir: str, dest: str | None = None, failures: int = 6) -> list[str]:
    """The survey plots of a folder holding summary.json and runs.csv (and failures.json), written into
    `dest` (default: the same folder). Returns the written paths. Raises SurveyDataError on bad input."""
    data = load_survey(out_dir)
    dest = out_dir if dest is None else dest
    summary, rows = data.summary, data.rows
    run = summary.get("run") or {}
    where = f"{_family(summary)}, {run.get('worlds', len({r['world'] for r in rows}))} worlds"
    written = []

    fig = Figure(figsize=(8, 5.2), layout="constrained")
    plot_time_ecdf(fig.subplots(), rows)
    fig.suptitle(f"Time to target per configuration ({where})", fontsize=11)
    written.append(save_figure(fig, os.path.join(dest, SURVEY_FILES[0])))

    fig = Figure(figsize=(8, 5.2), layout="constrained")
    plot_gain(fig.subplots(), rows, summary)
    fig.suptitle(f"Paired time gains ({where})", fontsize=11)
    written.append(save_figure(fig, os.path.join(dest, SURVEY_FILES[1])))

    fig = Figure(figsize=(max(6.5, 1.8 * len(summary["configs"]) + 3), 5.2), layout="constrained")
    plot_outcome_rates(fig.subplots(), summary)
    fig.suptitle(f"Outcomes per configuration ({where})", fontsize=11)
    written.append(save_figure(fig, os.path.join(dest, SURVEY_FILES[2])))

    written.append(save_failures_page(os.path.join(dest, SURVEY_FILES[3]), data.failures, failures))
    return written

