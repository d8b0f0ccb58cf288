"""The robustness study's levels, curves and tables (orbital-robustness-study; docs/robustness.md): success
and collision of every planner against each kind of uncertainty, with 95 % Wilson intervals."""

from __future__ import annotations

import math

import numpy as np

from orbital_jax.core.types import PLUS_MECHANISMS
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


COLOURS = {"orbital": "tab:blue", "reactive": "tab:orange", "orbital-plus": "tab:green",
           "reactive-plus": "tab:olive", "apf": "tab:red", "dwa": "tab:purple"}


def curves(summary: dict, key: str, modes: list[str]) -> dict:
    """mode -> (levels, [(success, collision, worlds) per level]) of a survey that swept `key`, levels in
    the order of `LEVELS`."""
    levels = [float(v) for v in LEVELS[key][0].split(",")]
    out = {}
    for mode in modes:
        by_level = {float(c["sweep"][key]): c for c in summary["configs"].values() if c["mode"] == mode}
        missing = [v for v in levels if v not in by_level]
        if missing:
            raise SurveyDataError(f"the {key} survey in --out has no {mode} at {key}={missing[0]:g}")
        out[mode] = (levels, [(by_level[v]["success_rate"], by_level[v]["collision_rate"], by_level[v]["worlds"])
                              for v in levels])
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
    """One Markdown row per level: each mode's success / collision with their 95 % Wilson intervals."""
    modes = list(table)
    lines = [f"| {key} | " + " | ".join(modes) + " |", "|" + " --- |" * (len(modes) + 1)]
    levels = table[modes[0]][0]
    for i, level in enumerate(levels):
        cells = []
        for mode in modes:
            success, collision, n = table[mode][1][i]
            lo, hi = wilson(success, n)
            c_lo, c_hi = wilson(collision, n)
            cells.append(f"{pct(success)} [{100 * lo:.1f}, {100 * hi:.1f}] / {pct(collision)} "
                         f"[{100 * c_lo:.1f}, {100 * c_hi:.1f}]")
        lines.append(f"| {'∞' if not math.isfinite(level) else f'{level:g}'} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def ablation_modes() -> list[str]:
    """orbital, orbital-plus, and orbital-plus with each of its mechanisms off (`orbital-plus-no-…`)."""

    return ["orbital", "orbital-plus"] + [f"orbital-plus-no-{m.replace('_', '-')}" for m in PLUS_MECHANISMS]


def ablation_table(summaries: dict, worlds: int, family: str) -> str:
    """One Markdown row per uncertainty (label -> its survey of `ablation_modes`): each mode's success /
    collision."""
    modes = ablation_modes()
    lines = ["| uncertainty | " + " | ".join(modes) + " |", "|" + " --- |" * (len(modes) + 1)]
    for label, summary in summaries.items():
        by_mode = {c["mode"]: c for c in summary["configs"].values()}
        lines.append(f"| {label} | " + " | ".join(f"{pct(by_mode[m]['success_rate'])} / "
                                                   f"{pct(by_mode[m]['collision_rate'])}" for m in modes) + " |")
    return (f"## Which mechanism of orbital-plus breaks\n\nsuccess / collision, {worlds} `{family}` "
            "worlds per cell; `orbital-plus-no-X` is orbital-plus with the mechanism X off\n\n" + "\n".join(lines))
