"""orbital-robustness-study: success and collision of every planner against each kind of uncertainty.

One `orbital-survey` command per uncertainty (printed before it runs, so that it can be rerun alone), into
--out/<parameter>/: a `--sweep` of the noise parameter (or a `--family-sweep` of the obstacles' speed) over
the levels of `LEVELS`, every mode of --modes at every level, on the same --worlds worlds of --family (world
i and its noise drawn from the seed and i, so every level and mode sees the same worlds: common random
numbers). The curves, with 95 % Wilson bands, go to --figures/robustness_<parameter>.png, and the tables,
in Markdown, to --out/tables.md and the terminal (docs/robustness.md is made of them). Bad input gets one
error line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import math
import os
import sys

import numpy as np

from experiments._cli import Parser, UsageError, add_study_flags, run_study
from experiments.reproduction import _pct, survey, wilson

MODES = "orbital,reactive,orbital-plus,reactive-plus,apf,dwa"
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


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="orbital-robustness-study", description=__doc__.splitlines()[0])
    p.add_argument("--worlds", type=int, default=1000, help="worlds per survey (default 1000)")
    p.add_argument("--family", default="paper", help="world family (default paper)")
    p.add_argument("--modes", default=MODES, help=f"comma-separated modes (default {MODES})")
    p.add_argument("--parameters", default=",".join(LEVELS),
                   help=f"comma-separated uncertainties to sweep, of: {', '.join(LEVELS)} (default all)")
    p.add_argument("--no-ablation", action="store_true",
                   help="skip the ablation of orbital-plus's mechanisms under uncertainty")
    add_study_flags(p, "robustness")
    return p


def curves(summary: dict, key: str, modes: list[str]) -> dict:
    """mode -> (levels, [(success, collision, worlds) per level]) of a survey that swept `key`, levels in
    the order of `LEVELS`."""
    levels = [float(v) for v in LEVELS[key][0].split(",")]
    out = {}
    for mode in modes:
        by_level = {float(c["sweep"][key]): c for c in summary["configs"].values() if c["mode"] == mode}
        missing = [v for v in levels if v not in by_level]
        if missing:
            raise UsageError(f"the {key} survey in --out has no {mode} at {key}={missing[0]:g}; "
                             "run without --plots-only")
        out[mode] = (levels, [(by_level[v]["success_rate"], by_level[v]["collision_rate"], by_level[v]["worlds"])
                              for v in levels])
    return out


def plot(table: dict, key: str, path: str) -> str:
    """Success and collision against the levels of `key` (evenly spaced, labelled), one line per mode
    with its 95 % Wilson band."""
    from matplotlib.figure import Figure

    from orbital_jax.plotting import save_figure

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
            cells.append(f"{_pct(success)} [{100 * lo:.1f}, {100 * hi:.1f}] / {_pct(collision)} "
                         f"[{100 * c_lo:.1f}, {100 * c_hi:.1f}]")
        lines.append(f"| {'∞' if not math.isfinite(level) else f'{level:g}'} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def ablation(args) -> str:
    """orbital-plus and each single-mechanism ablation of it (`orbital-plus-no-…`), beside orbital, at
    each of `ABLATION_LEVELS` and without uncertainty: which mechanism costs the collisions."""
    from orbital_jax.types import PLUS_MECHANISMS

    modes = ["orbital", "orbital-plus"] + [f"orbital-plus-no-{m.replace('_', '-')}" for m in PLUS_MECHANISMS]
    rows = {}
    for key, level in {"none": 0.0, **ABLATION_LEVELS}.items():
        if key == "none":
            flags = []
        else:
            flags = ["--family-param" if key in FAMILY_SWEPT else "--param", f"{key}={level:g}"]
        summary = survey(args, f"ablation-{key}", ["--family", args.family, "--modes", ",".join(modes), *flags,
                                                   "--no-oracle"])
        by_mode = {c["mode"]: c for c in summary["configs"].values()}
        rows[key if key == "none" else f"{key}={level:g}"] = by_mode
    lines = ["| uncertainty | " + " | ".join(modes) + " |", "|" + " --- |" * (len(modes) + 1)]
    for label, by_mode in rows.items():
        lines.append(f"| {label} | " + " | ".join(f"{_pct(by_mode[m]['success_rate'])} / "
                                                   f"{_pct(by_mode[m]['collision_rate'])}" for m in modes) + " |")
    return (f"## Which mechanism of orbital-plus breaks\n\nsuccess / collision, {args.worlds} `{args.family}` "
            "worlds per cell; `orbital-plus-no-X` is orbital-plus with the mechanism X off\n\n" + "\n".join(lines))


def _check(args) -> None:
    from orbital_jax.survey import MODES as ALL_MODES
    from orbital_jax.worlds import FAMILIES

    if args.worlds < 1:
        raise UsageError(f"--worlds must be at least 1, got {args.worlds}")
    if args.family not in FAMILIES:
        raise UsageError(f"--family {args.family!r}: choose one of {', '.join(FAMILIES)}")
    bad = [m for m in args.modes.split(",") if m not in ALL_MODES]
    if bad:
        raise UsageError(f"--modes: unknown mode {bad[0]!r}")
    bad = [k for k in args.parameters.split(",") if k not in LEVELS]
    if bad:
        raise UsageError(f"--parameters: unknown uncertainty {bad[0]!r}; choose from {', '.join(LEVELS)}")


def main(argv=None) -> int:
    return run_study("orbital-robustness-study", build_parser(), argv, _check, _studies)


def _studies(args) -> str:
    from orbital_jax.report import write_atomic

    modes = args.modes.split(",")
    sections = []
    for key in args.parameters.split(","):
        flag = "--family-sweep" if key in FAMILY_SWEPT else "--sweep"
        # every mode is compared with orbital on the same worlds: no paired gains needed for these curves
        summary = survey(args, key, ["--family", args.family, "--modes", args.modes, flag, f"{key}={LEVELS[key][0]}",
                                     "--no-oracle"])
        table = curves(summary, key, modes)
        plot(table, key, os.path.join(args.figures, f"robustness_{key}.png"))
        sections.append(f"## {key}: {LEVELS[key][1]}\n\nsuccess / collision [95 % Wilson interval], "
                        f"{args.worlds} `{args.family}` worlds per cell\n\n" + table_text(table, key)
                        + "\n\n" + clearance_line(summary, key, modes))
    if not args.no_ablation:
        sections.append(ablation(args))
    text = "\n\n".join(sections) + "\n"
    write_atomic(os.path.join(args.out, "tables.md"), text)
    return text


if __name__ == "__main__":
    sys.exit(main())
