"""The reproduction study's design, curves and tables (orbital-reproduction; docs/reproduction.md): the
orbital and reactive modes against the overlap bound of the circles of influence and the robot radius,
the readings of the paper's open points on several families, single-obstacle worlds and the fig. 3 time
labels."""

from __future__ import annotations

import math
import os

import numpy as np

from orbital_jax.core.types import Params
from orbital_jax.outputs import runs_table
from orbital_jax.studies.cells import ci, pct, spl
from orbital_jax.survey.stats import wilson
from orbital_jax.worlds import scenarios

OVERLAPS = "0,0.25,0.5,0.75,1,1.5,2,inf"


ROBOT_RADII = "0.2,0.4,0.6,0.8,1"


VARIANTS = ("", "-rule2-overlap", "-free-attraction", "-constant-avoidance")


READING_FAMILIES = {"paper": [], "sparse": ["--family", "sparse"],
                    "paper, overlap ≤ 0.5 m": ["--family-param", "max_overlap=0.5"]}


# The time labels of the paper's fig. 3 (extracted from its PDF), in seconds.
FIG3_LABELS = {"reactive": [0.71, 1.49, 2.33, 3.28, 6.26, 8.85, 11.19, 13.38, 15.18, 16.63, 18.31, 20.32,
                            22.84, 26.22, 31.36, 42.5],
               "orbital": [0.44, 1.05, 1.89, 3.0, 4.37, 5.94, 7.65, 9.16, 10.54, 12.14, 14.05, 16.41, 19.5,
                           23.99, 32.36]}


def _point(config: dict, key: str) -> float:
    return float(config["sweep"][key])


def rate_curves(summary: dict, key: str, path: str, xlabel: str) -> str:
    """Success, collision and time-out rates (with 95 % bands) and success on passable worlds against
    the family parameter `key`, orbital and reactive."""
    from matplotlib.figure import Figure

    from orbital_jax.viz.plotting import save_figure

    fig = Figure(figsize=(13, 4.2), layout="constrained")
    axes = fig.subplots(1, 4, sharey=True)
    panels = (("success_rate", "success, all worlds"), ("success_rate_passable", "success, passable worlds"),
              ("collision_rate", "collision"), ("timeout_rate", "time-out (trapped or oscillating)"))
    for ax, (field, title) in zip(axes, panels):
        for mode, colour in (("orbital", "tab:blue"), ("reactive", "tab:orange")):
            picked = sorted((_point(c, key), c) for c in summary["configs"].values() if c["mode"] == mode)
            x = np.array([_shown(v) for v, _ in picked])
            y = np.array([np.nan if c.get(field) is None else c[field] for _, c in picked])
            n = [round(c["worlds"] * (c.get("passable_rate", 1.0) if "passable" in field else 1.0)) for _, c in picked]
            lo, hi = np.array([wilson(r, k) for r, k in zip(y, n)]).T
            ax.fill_between(x, 100 * lo, 100 * hi, color=colour, alpha=0.2, lw=0)
            ax.plot(x, 100 * y, "o-", color=colour, label=mode, ms=4)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel(xlabel)
        _infinity_ticks(ax, [v for v, _ in picked])
        ax.grid(True, lw=0.3, alpha=0.5)
    axes[0].set_ylabel("worlds [%] (95 % Wilson band)")
    axes[0].axhline(100, color="tab:purple", ls="--", lw=1, label="paper: every run reaches")
    axes[0].legend(fontsize=8, loc="lower left")
    return save_figure(fig, path)


def gain_curves(summary: dict, key: str, path: str, xlabel: str) -> str:
    """The paired gain of orbital over reactive, both ways, with their bootstrap intervals, against `key`:
    one panel per reading that the survey paired (paper-faithful, and rule2-overlap if it ran)."""
    from matplotlib.figure import Figure

    from orbital_jax.viz.plotting import save_figure

    readings = [("", "paper-faithful Rule 2")] + [("rule2-overlap ", "Rule 2 kept only across overlapping circles")] * \
        any(label.startswith("rule2-overlap ") for label in summary["paired"])
    fig = Figure(figsize=(6.0 * len(readings), 4.2), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(readings), sharey=True))
    for ax, (prefix, title) in zip(axes, readings):
        picked = sorted((float(label.split("=")[1]), p) for label, p in summary["paired"].items()
                        if label.startswith(prefix + key + "="))
        x = np.array([_shown(v) for v, _ in picked])
        for field, band, colour, name in (("mean_gain", "ci95", "tab:green", "mean of per-world gains"),
                                        ("gain_of_means", "gain_of_means_ci95", "tab:red", "gain of the mean times")):
            y = np.array([np.nan if p[field] is None else p[field] for _, p in picked])
            lo, hi = np.array([[np.nan, np.nan] if p[band] is None else p[band] for _, p in picked]).T
            ax.fill_between(x, 100 * lo, 100 * hi, color=colour, alpha=0.2, lw=0)
            ax.plot(x, 100 * y, "o-", color=colour, label=name, ms=4)
        ax.axhline(6, color="tab:purple", ls="--", lw=1, label="paper: +6 %")
        ax.axhline(0, color="k", lw=0.6)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel(xlabel)
        _infinity_ticks(ax, [v for v, _ in picked])
        ax.grid(True, lw=0.3, alpha=0.5)
    axes[0].set_ylabel("time gain of orbital over reactive [%] (95 % bootstrap)")
    axes[0].legend(fontsize=8)
    return save_figure(fig, path)


def _shown(value: float) -> float:
    """Where a value sits on the x axis: inf one step beyond the largest finite point."""
    return value if math.isfinite(value) else _INF_AT


_INF_AT = 3.0


def _infinity_ticks(ax, values) -> None:
    ticks = [_shown(v) for v in values]
    ax.set_xticks(ticks, ["∞" if not math.isfinite(v) else f"{v:g}" for v in values], rotation=60, fontsize=8)


def curve_table(summary: dict, key: str) -> str:
    """One Markdown row per point of `key`: both modes' success (all, passable), collision, SPL, gains,
    and the gains under rule2-overlap where the survey ran it."""
    lines = [f"| {key} | orbital success (passable) | reactive success (passable) | collision o / r | "
             "SPL o / r | mean of gains | gain of mean times | rule2-overlap: mean of gains |", "|" + " --- |" * 8]
    configs = summary["configs"]
    points = sorted({_point(c, key) for c in configs.values()})
    for v in points:
        label = f"{key}={v:g}"
        o, r = configs[f"orbital {label}"], configs[f"reactive {label}"]
        p = summary["paired"].get(label, {})
        lines.append(f"| {v:g} | {pct(o['success_rate'])} ({pct(o.get('success_rate_passable'))}) | "
                     f"{pct(r['success_rate'])} ({pct(r.get('success_rate_passable'))}) | "
                     f"{pct(o['collision_rate'])} / {pct(r['collision_rate'])} | "
                     f"{spl(o)} / {spl(r)} | {ci(p, 'mean_gain', 'ci95')} | "
                     f"{ci(p, 'gain_of_means', 'gain_of_means_ci95')} | "
                     f"{ci(summary['paired'].get('rule2-overlap ' + label, {}), 'mean_gain', 'ci95')} |")
    return "\n".join(lines)


def readings_table(summaries: dict) -> str:
    """Readings × families: success, collision and SPL of each orbital variant, and its paired gains."""
    lines = ["| family | reading | orbital success (passable) | collision | SPL | reactive success | "
             "mean of gains | gain of mean times | fig. 11 |", "|" + " --- |" * 9]
    for family, s in summaries.items():
        for variant in VARIANTS:
            o, r = s["configs"]["orbital" + variant], s["configs"]["reactive" + variant]
            p = s["paired"].get(variant.strip("-") or "all worlds", {})
            fig11 = s["fig11_gain"] if not variant else None
            lines.append(f"| {family} | {variant.strip('-') or 'paper-faithful'} | {pct(o['success_rate'])} "
                         f"({pct(o.get('success_rate_passable'))}) | {pct(o['collision_rate'])} | {spl(o)} | "
                         f"{pct(r['success_rate'])} | {ci(p, 'mean_gain', 'ci95')} | "
                         f"{ci(p, 'gain_of_means', 'gain_of_means_ci95')} | {pct(fig11) if fig11 is not None else ''} |")
    return "\n".join(lines)


def single_obstacle_worlds() -> list[dict]:
    """One obstacle (R_O = 0.8 m) on or beside the 14 m segment from start to target: at 30, 50 and 70 %
    of the way, offset sideways by 0 to 1.5 m (beyond R_I the segment test still fires, the reactive one
    only once the robot is inside)."""
    out, start, target = [], np.array([11.0, 11.0]), np.array([25.0, 25.0])
    along, across = (target - start) / np.linalg.norm(target - start), np.array([-1.0, 1.0]) / math.sqrt(2)
    for i, (s, d) in enumerate((s, d) for s in (0.3, 0.5, 0.7) for d in (0.0, 0.5, 1.0, 1.5)):
        centre = start + s * (target - start) + d * across
        out.append({"id": i, "start": start.tolist(), "target": target.tolist(),
                    "obstacles": [[float(centre[0]), float(centre[1]), 0.8]],
                    "meta": {"along": s, "offset": d, "direction": along.tolist()}})
    return out


def single_obstacle_table(folder: str, worlds: list[dict]) -> str:
    """Orbital against reactive on each single-obstacle world: path length and time."""

    rows = {(r["world"], r["mode"]): r for r in runs_table.read_csv(os.path.join(folder, "runs.csv"))}
    lines = ["| obstacle at | offset [m] | path orbital / reactive [m] | time orbital / reactive [s] | gain |",
             "| --- | --- | --- | --- | --- |"]
    for w in worlds:
        o, r = rows[(str(w["id"]), "orbital")], rows[(str(w["id"]), "reactive")]
        gain = 1 - float(o["time_to_target"]) / float(r["time_to_target"]) if o["time_to_target"] and \
            r["time_to_target"] else None
        lines.append(f"| {100 * w['meta']['along']:.0f} % | {w['meta']['offset']:g} | "
                     f"{float(o['path_length']):.2f} / {float(r['path_length']):.2f} | "
                     f"{o['time_to_target'] or '—'} / {r['time_to_target'] or '—'} | {pct(gain)} |")
    return "\n".join(lines)


def fig3_fit() -> str:
    """The fig. 3 time labels against the two readings of the attraction law on the fig. 3 world: the
    time to target each predicts for a straight approach from the start, and the fitted gain K of
    v = K·d on the labels' last stretch (where only the attraction law acts)."""

    world = scenarios.fig3(Params())
    d0 = float(np.linalg.norm(np.asarray(world.target) - np.asarray(world.start)))
    p = Params()
    r_t, k, v_max = float(p.target_radius), float(p.k), float(p.v_max)
    free = math.log(d0 / r_t) / k  # v = K d: d(t) = d0 exp(−K t)
    slow_from = v_max / k  # saturated: v = v_max until d = v_max / K, then v = K d
    saturated = (d0 - slow_from) / v_max + math.log(slow_from / r_t) / k
    lines = [f"Straight approach over d0 = {d0:.2f} m to R_T = {r_t} m with K = {k} 1/s: "
             f"unsaturated v = K·d takes {free:.1f} s, v saturated at {v_max} m/s takes {saturated:.1f} s; "
             f"the paper's labels end at {FIG3_LABELS['reactive'][-1]} s (reactive) and "
             f"{FIG3_LABELS['orbital'][-1]} s (orbital)."]
    return "\n".join(lines)
