"""The orbital-plus study's tables and figures (orbital-plus-study): orbital-plus beside the paper's modes,
the ablation of its mechanisms, what one enclosing shape per obstacle group would do, and the worlds where
orbital fails and orbital-plus does not."""

from __future__ import annotations

import csv
import os

import jax
import numpy as np

from orbital_jax.core.types import PLUS_MECHANISMS, Params
from orbital_jax.method import plus_mechanisms as plus
from orbital_jax.outputs.survey_folder import SurveyDataError
from orbital_jax.studies.cells import ci, pct, seconds, spl
from orbital_jax.survey.modes import MODES
from orbital_jax.worlds import families as worlds
from orbital_jax.worlds import scenarios

TARGET_MODES = "orbital-plus,reactive-plus,orbital,reactive"


ABLATIONS = ("",) + tuple(f"-no-{name.replace('_', '-')}" for name in PLUS_MECHANISMS)


FAMILIES = {"paper": [], "sparse": ["--family", "sparse"]}


def _config(summary: dict, mode: str, study: str) -> dict:
    """The summary's row of `mode`, or a usage error naming the study (a survey of other modes)."""
    try:
        return summary["configs"][mode]
    except KeyError:
        raise SurveyDataError(f"{study}: the survey in --out has no mode {mode!r}") from None


def targets_table(summaries: dict) -> str:
    """Family × mode: success (on passable worlds), collision, time-out, SPL, and the paired gains of each
    activation pair."""
    lines = ["| family | mode | success (passable) | collision | time-out | SPL | mean time [s] |",
             "|" + " --- |" * 7]
    gains = ["| family | pair | mean of gains | gain of mean times | orbital faster |", "|" + " --- |" * 5]
    for family, s in summaries.items():
        for mode in TARGET_MODES.split(","):
            c = _config(s, mode, f"targets-{family}")
            lines.append(f"| {family} | {mode} | {pct(c['success_rate'])} ({pct(c.get('success_rate_passable'))}) | "
                         f"{pct(c['collision_rate'])} | {pct(c['timeout_rate'])} | {spl(c)} | "
                         f"{seconds(c['time_to_target_mean'])} |")
        for label, pair in (("plus", "orbital-plus : reactive-plus"), ("all worlds", "orbital : reactive")):
            p = s["paired"].get(label, {})
            gains.append(f"| {family} | {pair} | {ci(p, 'mean_gain', 'ci95')} | "
                         f"{ci(p, 'gain_of_means', 'gain_of_means_ci95')} | {pct(p.get('orbital_faster'))} |")
    return "\n".join(lines) + "\n\n" + "\n".join(gains)


def ablation_table(summaries: dict) -> str:
    """One row per mechanism switched off (both activations), per family: success, collision and the
    paired gain, beside the full orbital-plus."""
    lines = ["| family | switched off | orbital success | collision | reactive success | mean of gains | "
             "gain of mean times |", "|" + " --- |" * 7]
    for family, s in summaries.items():
        for ablation in ABLATIONS:
            o, r = (_config(s, a + "-plus" + ablation, f"ablation-{family}") for a in ("orbital", "reactive"))
            p = s["paired"].get("plus" + ablation, {})
            lines.append(f"| {family} | {ablation[4:] or '(none: orbital-plus)'} | {pct(o['success_rate'])} | "
                         f"{pct(o['collision_rate'])} | {pct(r['success_rate'])} | "
                         f"{ci(p, 'mean_gain', 'ci95')} | {ci(p, 'gain_of_means', 'gain_of_means_ci95')} |")
    return "\n".join(lines)


def group_shapes(num_worlds: int = 1000) -> str:
    """What one enclosing shape per group (the obstacles joined by gaps narrower than 2 R_R +
    pass_clearance) would do in the paper family: group sizes, and how often the shape, grown by
    R_R + margin like a circle of influence, would hold the start or the target. The circle is centred on
    the members' centroid; the ellipse has the centres' principal axes and semi-axes s·(half extents),
    s the least that keeps every member's disc inside by ρ(c) + R_O / min(a, b) ≤ 1 (a sufficient test)."""
    params = Params().replace(**MODES["orbital-plus"])
    batch = jax.tree.map(np.asarray, worlds.generate(0, np.arange(num_worlds), "paper", 25, params))
    groups = np.asarray(jax.jit(jax.vmap(lambda w: plus.geometry(w, params)))(batch).group)
    grow = float(params.robot_radius + params.margin)
    ends = np.array([batch.start[0], batch.target[0]])
    largest, circle_holds, ellipse_holds, joined = [], 0, 0, 0
    for i in range(num_worlds):
        o, labels = batch.obstacles[i][batch.valid[i]], groups[i][batch.valid[i]]
        sizes = np.bincount(labels)
        largest.append(sizes.max())
        circle = ellipse = False
        for g in np.flatnonzero(sizes > 1):
            m = o[labels == g]
            joined += 1
            centre = m[:, :2].mean(axis=0)
            radius = np.max(np.hypot(*(m[:, :2] - centre).T) + m[:, 2]) + grow
            circle |= bool(np.any(np.hypot(*(ends - centre).T) <= radius))
            axes = np.linalg.eigh(np.cov((m[:, :2] - centre).T))[1]
            local = (m[:, :2] - centre) @ axes
            half = np.max(np.abs(local) + m[:, 2:3], axis=0)
            scale = np.max(np.hypot(*(local / half).T) + m[:, 2] / half.min())
            a, b = scale * half + grow
            q = (ends - centre) @ axes
            ellipse |= bool(np.any((q[:, 0] / a) ** 2 + (q[:, 1] / b) ** 2 <= 1))
        circle_holds += circle
        ellipse_holds += ellipse
    largest = np.array(largest)
    return (f"| paper worlds | groups of ≥ 2 per world | largest group: median (p90) | circle holds start or "
            f"target | ellipse holds start or target |\n| --- | --- | --- | --- | --- |\n"
            f"| {num_worlds} | {joined / num_worlds:.2f} | {np.median(largest):.0f} ({np.percentile(largest, 90):.0f}) "
            f"obstacles | {pct(circle_holds / num_worlds)} of worlds | {pct(ellipse_holds / num_worlds)} of worlds |")


def _failures(folder: str, count: int) -> list[int]:
    """World indices where orbital fails and orbital-plus succeeds: the `count` deepest collisions, then
    the trapped runs that end farthest from the target."""
    try:
        with open(os.path.join(folder, "runs.csv"), encoding="utf-8") as handle:
            rows = list(csv.DictReader(handle))
    except OSError as error:
        raise SurveyDataError(f"{folder}: no runs.csv ({error.strerror})") from None
    by_mode = {}
    for row in rows:
        by_mode.setdefault(row["mode"], {})[int(row["world"])] = row
    plus_ok = {w for w, r in by_mode["orbital-plus"].items() if r["success"] == "1"}
    failing = [r for w, r in by_mode["orbital"].items() if r["success"] == "0" and w in plus_ok]
    collided = sorted((r for r in failing if r["collided"] == "1"), key=lambda r: -float(r["penetration"]))
    trapped = sorted((r for r in failing if r["collided"] == "0"), key=lambda r: -float(r["final_distance"]))
    half = count // 2
    return [int(r["world"]) for r in collided[:half] + trapped[:count - min(half, len(collided))]][:count]


def figures(folder: str, figures_dir: str) -> list[str]:
    """Fig. 11's world and the worst failing paper-family worlds of the orbital mode (`_failures`),
    each in orbital and orbital-plus side by side."""

    from orbital_jax.viz import paper_figures, plotting

    base, plus_params = Params(), Params().replace(**MODES["orbital-plus"])
    picked = _failures(folder, 4)
    batch = jax.tree.map(np.asarray, worlds.generate(0, np.array(picked), "paper", 25))
    scenes = [("fig11", scenarios.fig11())] + [(f"world {w}", jax.tree.map(lambda a, i=i: a[i], batch))
                                              for i, w in enumerate(picked)]
    runs = plotting.simulate([(world, p) for _, world in scenes for p in (base, plus_params)])
    paths = []
    for j, (name, _) in enumerate(scenes):
        file = "plus_fig11.png" if name == "fig11" else f"plus_failure_{j}.png"
        title = "fig. 11's world" if name == "fig11" else f"paper family, seed 0, {name}: orbital fails"
        paths.append(paper_figures.save_trajectory_pair(os.path.join(figures_dir, file), runs[2 * j:2 * j + 2],
                                                   ["orbital (paper)", "orbital-plus"], title, controller=True,
                                                   time_labels=False))
    return paths
