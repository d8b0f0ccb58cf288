"""The robustness study's levels, curves and tables (orbital-robustness-study; docs/robustness.md): success
and collision of every planner against each kind of uncertainty, with 95 % Wilson intervals."""

from __future__ import annotations

import math

import numpy as np

from orbital_jax.core.types import PLUS_MECHANISMS, ROBUST_MECHANISMS
from orbital_jax.outputs.survey_folder import SurveyDataError
from orbital_jax.studies.cells import pct
from orbital_jax.survey.stats import wilson

# Each uncertainty: its levels (the first one is the noiseless run) and the axis label with its unit.
LEVELS: dict[str, tuple[str, str]] = {
    "obstacle_noise": ("0,0.05,0.1,0.2,0.4", "σ of each perceived obstacle centre, per axis [m]"),
    "radius_noise": ("0,0.05,0.1,0.2,0.4", "σ of each perceived obstacle radius [m]"),
    "pose_noise": ("0,0.05,0.1,0.2,0.4", "σ of the robot's position estimate, per axis [m]"),
    "heading_noise": ("0,0.05,0.1,0.2,0.4", "σ of the robot's heading estimate [rad]"),
    "sensing_range": ("inf,8,4,2,1", "sensing range, to the obstacle's surface [m]"),
    "v_noise": ("0,0.05,0.1,0.2,0.4", "σ of the noise on the applied v [m/s]"),
    "w_noise": ("0,0.1,0.2,0.5,1", "σ of the noise on the applied w [rad/s]"),
    "obstacle_speed": ("0,0.05,0.1,0.2,0.4", "speed of every obstacle [m/s]"),
}


# The ablation: orbital-plus with each of its mechanisms off in turn, at one level of each uncertainty
# that breaks it (docs/robustness.md), to say which mechanism makes it fragile.
ABLATION_LEVELS = {"obstacle_speed": 0.1, "v_noise": 0.1, "obstacle_noise": 0.2}


FAMILY_SWEPT = {"obstacle_speed"}  # a family parameter: --family-sweep, each level its own worlds' motion


# The robust planner's ablation: each of its mechanisms off in turn, without uncertainty, with every noise
# of docs/robustness.md at once, and among obstacles moving at a tenth of the robot's speed.
EVERY_NOISE = {"obstacle_noise": 0.05, "radius_noise": 0.02, "pose_noise": 0.05, "heading_noise": 0.05,
               "v_noise": 0.05, "w_noise": 0.1}
ROBUST_ABLATION_LEVELS = {"none": [], "every noise": [f for k, v in EVERY_NOISE.items() for f in ("--param", f"{k}={v:g}")],
                          "obstacle_speed=0.05": ["--family-param", "obstacle_speed=0.05"]}


COLOURS = {"orbital": "tab:blue", "reactive": "tab:orange", "orbital-plus": "tab:green",
           "reactive-plus": "tab:olive", "orbital-robust": "tab:cyan", "reactive-robust": "tab:pink",
           "apf": "tab:red", "dwa": "tab:purple"}


def curves(summary: dict, key: str, modes: list[str]) -> dict:
    """mode -> (levels, [(success, collision, worlds, collision at fault) per level]) of a survey that swept
    `key`, levels in the order of `LEVELS` (at fault None in a summary written before that column)."""
    levels = [float(v) for v in LEVELS[key][0].split(",")]
    out = {}
    for mode in modes:
        by_level = {float(c["sweep"][key]): c for c in summary["configs"].values() if c["mode"] == mode}
        missing = [v for v in levels if v not in by_level]
        if missing:
            raise SurveyDataError(f"the {key} survey in --out has no {mode} at {key}={missing[0]:g}")
        out[mode] = (levels, [(by_level[v]["success_rate"], by_level[v]["collision_rate"], by_level[v]["worlds"],
                               by_level[v].get("collision_at_fault_rate")) for v in levels])
    return out


def plot(table: dict, key: str, path: str) -> str:
    """Success and collision against the levels of `key` (evenly spaced, labelled), one line per mode
    with its 95 % Wilson band."""
    from matplotlib.figure import Figure

    from orbital_jax.viz.plotting import save_figure

    fig = Figure(figsize=(10, 4), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, (field, title) in zip(axes, ((0, "success"), (1, "collision"))):
        for mode, (levels, points) in table.items():
            x = np.arange(len(levels))
            y = np.array([p[field] for p in points])
            lo, hi = np.array([wilson(p[field], p[2]) for p in points]).T
            colour = COLOURS.get(mode)
            ax.fill_between(x, 100 * lo, 100 * hi, color=colour, alpha=0.2, lw=0)
            ax.plot(x, 100 * y, "o-", color=colour, label=mode, ms=4)
        ax.set_xticks(np.arange(len(levels)), ["∞" if not math.isfinite(v) else f"{v:g}" for v in levels])
        ax.set_xlabel(LEVELS[key][1], fontsize=9)
        ax.set_title(title, fontsize=10)
        ax.grid(True, lw=0.3, alpha=0.5)
    axes[0].set_ylabel("worlds [%] (95 % Wilson band)")
    axes[0].legend(fontsize=8)
    return save_figure(fig, path)


def clearance_line(summary: dict, key: str, modes: list[str]) -> str:
    """The mean over worlds of each run's least clearance (surface to surface) [m], per mode, at the first
    and the second level of `key`: how much room a planner leaves, against the noise it meets."""
    levels = [float(v) for v in LEVELS[key][0].split(",")][:2]
    cells = []
    for mode in modes:
        by_level = {float(c["sweep"][key]): c for c in summary["configs"].values() if c["mode"] == mode}
        cells.append(f"{mode} " + " → ".join(f"{by_level[v]['min_clearance_mean']:.3f}" for v in levels))
    shown = " → ".join("∞" if not math.isfinite(v) else f"{v:g}" for v in levels)
    return f"Mean least clearance [m] at {key} = {shown}: " + ", ".join(cells) + "."


def table_text(table: dict, key: str) -> str:
    """One Markdown row per level: each mode's success / collision with their 95 % Wilson intervals, and
    the collisions at fault where some are not (moving obstacles)."""
    modes = list(table)
    lines = [f"| {key} | " + " | ".join(modes) + " |", "|" + " --- |" * (len(modes) + 1)]
    levels = table[modes[0]][0]
    for i, level in enumerate(levels):
        cells = []
        for mode in modes:
            success, collision, n, at_fault = table[mode][1][i]
            lo, hi = wilson(success, n)
            c_lo, c_hi = wilson(collision, n)
            cells.append(f"{pct(success)} [{100 * lo:.1f}, {100 * hi:.1f}] / {pct(collision)} "
                         f"[{100 * c_lo:.1f}, {100 * c_hi:.1f}]{_at_fault(at_fault, collision)}")
        lines.append(f"| {'∞' if not math.isfinite(level) else f'{level:g}'} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _at_fault(at_fault, collision) -> str:
    """" (x % at fault)" where some collisions were not the robot's own doing, else nothing."""
    return f" ({pct(at_fault)} at fault)" if at_fault is not None and at_fault != collision else ""


def ablation_modes(planner: str = "plus") -> list[str]:
    """orbital, orbital-plus, and orbital-plus with each of its mechanisms off (`orbital-plus-no-…`); for
    the robust planner, orbital-plus, orbital-robust and orbital-robust with each of its own off."""
    if planner == "robust":
        return ["orbital-plus", "orbital-robust"] + [f"orbital-robust-no-{m.replace('_', '-')}" for m in ROBUST_MECHANISMS]
    return ["orbital", "orbital-plus"] + [f"orbital-plus-no-{m.replace('_', '-')}" for m in PLUS_MECHANISMS]


def ablation_table(summaries: dict, worlds: int, family: str, planner: str = "plus") -> str:
    """One Markdown row per uncertainty (label -> its survey of `ablation_modes(planner)`): each mode's
    success / collision (and those at fault, where some are not)."""
    modes = ablation_modes(planner)
    lines = ["| uncertainty | " + " | ".join(modes) + " |", "|" + " --- |" * (len(modes) + 1)]
    for label, summary in summaries.items():
        by_mode = {c["mode"]: c for c in summary["configs"].values()}
        lines.append(f"| {label} | " + " | ".join(
            f"{pct(c['success_rate'])} / {pct(c['collision_rate'])}"
            f"{_at_fault(c.get('collision_at_fault_rate'), c['collision_rate'])}"
            for c in (by_mode[m] for m in modes)) + " |")
    name = {"plus": "orbital-plus", "robust": "orbital-robust"}[planner]
    return (f"## Which mechanism of {name} breaks\n\nsuccess / collision, {worlds} `{family}` "
            f"worlds per cell; `{name}-no-X` is {name} with the mechanism X off\n\n" + "\n".join(lines))


def gain_table(summary: dict, key: str, pair: str = "robust") -> str:
    """The paired gain of summary.json's `paired` entry `pair` (orbital-robust over reactive-robust) at each
    level of `key`, both ways of averaging: the mean of the per-world gains and the gain of the mean times,
    each with its 95 % interval, on the worlds both reached."""
    lines = [f"| {key} | worlds both reached | mean of gains [95 % CI] | gain of mean times [95 % CI] |",
             "| --- | --- | --- | --- |"]
    for level in [float(v) for v in LEVELS[key][0].split(",")]:
        entry = next((p for name, p in summary.get("paired", {}).items()
                      if name.split(" ")[0] == pair and float(p.get("sweep", {}).get(key, math.nan)) == level), None)
        if entry is None or entry.get("mean_gain") is None:
            continue
        ci, cm = entry["ci95"], entry.get("gain_of_means_ci95") or (None, None)
        lines.append(f"| {'∞' if not math.isfinite(level) else f'{level:g}'} | {entry['worlds_both_reached']} | "
                     f"{pct(entry['mean_gain'])} [{pct(ci[0])}, {pct(ci[1])}] | "
                     f"{pct(entry.get('gain_of_means'))} [{pct(cm[0])}, {pct(cm[1])}] |")
    return "\n".join(lines)
