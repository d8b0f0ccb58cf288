"""The paper's figures (figs. 3, 5–11; `save_all` writes them all): trajectory pairs, the limit cycles, the
obstacle-frame areas, the controller's path and the Lyapunov functions, each a `matplotlib.figure.Figure`
built without pyplot from the blocks of `plotting` (the `plot_*` functions draw onto a given Axes, the
`save_*` ones write a whole figure)."""

from __future__ import annotations

import math
import os
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, FancyArrowPatch, Patch

from orbital_jax.core.types import Params, make_world
from orbital_jax.method import control
from orbital_jax.method import orbit as orbital
from orbital_jax.method.perception import influence_radius
from orbital_jax.viz.plotting import (
    ATTRACTION_COLOUR,
    AVOIDANCE_COLOUR,
    Run,
    describe,
    finish_axes,
    plot_controller_path,
    plot_obstacle_paths,
    plot_path,
    plot_time_labels,
    plot_world,
    plural,
    save_figure,
    simulate,
    world_limits,
)
from orbital_jax.worlds import scenarios


def trajectory_pair_figure(runs: Sequence[Run], titles: Sequence[str], suptitle: str,
                           controller: bool = False, time_labels: bool = True, zoom=None) -> Figure:
    """Side-by-side panels of runs in one world (same limits): path with time labels (figs. 3, 11), or
    coloured by the active controller with the number of switches (figs. 7, 9). `zoom` = (x0, x1, y0, y1)
    adds a second row magnifying that box, with the controller switches marked."""
    xlim, ylim = world_limits(runs[0].world, runs[0].params, [r.path() for r in runs])
    aspect = (ylim[1] - ylim[0]) / (xlim[1] - xlim[0])
    width = 6.2 * len(runs)
    height = min(11.0, 6.2 * aspect + 1.0)
    rows = 1 if zoom is None else 2
    if zoom is not None:
        height += 5.6 * (zoom[3] - zoom[2]) / (zoom[1] - zoom[0]) + 0.4
    fig = Figure(figsize=(width, height), layout="constrained")
    grid = fig.subplots(rows, len(runs), squeeze=False,
                        height_ratios=None if zoom is None else (6.2 * aspect, 5.6))
    for ax, run, title in zip(grid[0], runs, titles):
        plot_world(ax, run.world, run.params)
        plot_obstacle_paths(ax, run)
        if controller:
            plot_controller_path(ax, run)
            ax.set_title(f"{title}\n{describe(run)}, {plural(int(run.outcome.switches), 'controller switch')}",
                         fontsize=10)
        else:
            plot_path(ax, run, color="tab:blue")
            ax.set_title(f"{title}\n{describe(run)}", fontsize=10)
        if time_labels:
            plot_time_labels(ax, run)
        finish_axes(ax, xlim, ylim)
    if zoom is not None:
        for ax, top, run in zip(grid[1], grid[0], runs):
            plot_world(ax, run.world, run.params, robot=False)
            if controller:
                plot_controller_path(ax, run, lw=2.6, legend=False)
            else:
                plot_path(ax, run)
            marks = plot_switches(ax, run)
            finish_axes(ax, zoom[:2], zoom[2:])
            ax.set_title(f"zoom: {marks} switch point{'s' if marks != 1 else ''} (black dots)", fontsize=9)
            top.indicate_inset_zoom(ax, edgecolor="0.3")
    if not controller:
        handles = [Line2D([], [], color="tab:blue", lw=1.6, label="robot trajectory (time labels in s)"),
                   Patch(facecolor="0.45", edgecolor="0.15", label="obstacle"),
                   Line2D([], [], color="0.35", ls=(0, (4, 3)), lw=0.8, label="circle of influence"),
                   Patch(facecolor="#8fd18f", edgecolor="#1a7a1a", label="target (radius $R_T$)"),
                   Line2D([], [], color="k", marker="o", ms=4, lw=1, label="robot at start ($R_R$)")]
        if any(r.trajectory.obstacles is not None for r in runs):
            handles[1] = Patch(facecolor="0.45", edgecolor="0.15", label="obstacle at t = 0")
            handles += [Line2D([], [], color="0.3", ls=":", lw=0.9, label="obstacle centre's path"),
                        Patch(fill=False, edgecolor="0.15", label="obstacle at the run's end")]
        grid[0][-1].legend(handles=handles, loc="best", fontsize=7, framealpha=0.85)
    fig.suptitle(suptitle, fontsize=12)
    return fig


def plot_switches(ax, run: Run) -> int:
    """Black dots where the active controller changes; returns their number."""
    n = run.steps
    avoid = np.asarray(run.trajectory.avoid, bool)[:n]
    k = np.flatnonzero(avoid[1:] != avoid[:-1]) + 1
    pose = np.asarray(run.trajectory.pose)[:, :2]
    ax.plot(pose[k, 0], pose[k, 1], ls="none", marker="o", ms=3.5, color="k", zorder=7)
    return len(k)


def save_trajectory_pair(path: str, runs: Sequence[Run], titles: Sequence[str], suptitle: str,
                         controller: bool = False, time_labels: bool = True, zoom=None) -> str:
    return save_figure(trajectory_pair_figure(runs, titles, suptitle, controller, time_labels, zoom), path)


def plot_limit_cycle(ax, direction: float, rc: float = 1.0, extent: float = 3.0, n: int = 61,
                     density: float = 1.4) -> None:
    """Streamlines of the limit-cycle field of control.limit_cycle (eq. 5 for CLOCKWISE, eq. 6 for
    COUNTER_CLOCKWISE), normalised to unit length, on [−extent, extent]², with the circle R_c."""
    xs = np.linspace(-extent, extent, n)
    gx, gy = np.meshgrid(xs, xs)
    f = np.asarray(control.limit_cycle(jnp.stack([jnp.asarray(gx), jnp.asarray(gy)]), rc, direction))
    norm = np.hypot(f[0], f[1])
    norm[norm == 0] = 1.0
    speed = np.log1p(np.hypot(f[0], f[1]))
    ax.streamplot(gx, gy, f[0] / norm, f[1] / norm, density=density, color=speed, cmap="viridis",
                  linewidth=0.9, arrowsize=1.1)
    ax.add_patch(Circle((0, 0), rc, fill=False, edgecolor="red", lw=2.0, zorder=3))
    ax.plot(0, 0, marker="o", color="k", ms=3)
    ax.set_xlim(-extent, extent)
    ax.set_ylim(-extent, extent)
    ax.set_aspect("equal")
    ax.set_xlabel("$x_s$ [m]")
    ax.set_ylabel("$y_s$ [m]")


def save_limit_cycles(path: str, rc: float = 1.0, n: int = 61, density: float = 1.4) -> str:
    """Fig. 5: (a) clockwise, (b) counter-clockwise limit cycles, R_c = 1, on [−3, 3]²."""
    fig = Figure(figsize=(11, 5.6), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, direction, title in zip(axes, (control.CLOCKWISE, control.COUNTER_CLOCKWISE),
                                    ("(a) Clockwise, eq. 5", "(b) Counter-clockwise, eq. 6")):
        plot_limit_cycle(ax, direction, rc, n=n, density=density)
        ax.set_title(title)
    axes[1].legend(handles=[Line2D([], [], color="red", lw=2, label=f"limit cycle $R_c$ = {rc:g} m")],
                   loc="upper right", fontsize=8, framealpha=0.9)
    fig.suptitle("Fig. 5 — limit-cycle vector fields (directions, colour: log(1 + |field|))", fontsize=12)
    return save_figure(fig, path)


AREA_NAMES = {1: "(1) clockwise\nattraction", 2: "(2) counter-clockwise\nattraction",
              3: "(3) counter-clockwise\nrepulsion", 4: "(4) clockwise\nrepulsion"}
AREA_COLOURS = {1: "#9ecae1", 2: "#fdd0a2", 3: "#fd8d3c", 4: "#3182bd"}


def area_of(x_o, y_o):
    """Fig. 6 area number of obstacle-frame coordinates: x_O ≤ 0 attraction, y_O ≥ 0 clockwise (Alg. 2)."""
    x_o, y_o = np.asarray(x_o), np.asarray(y_o)
    attract, clockwise = x_o <= 0, y_o >= 0
    return np.where(attract, np.where(clockwise, 1, 2), np.where(clockwise, 4, 3))


def plot_areas(ax, centre=(0.0, 0.0), target=(5.5, 3.2), obstacle_radius: float = 0.8,
               params: Params = Params(), n: int = 301) -> None:
    """Fig. 6: the four areas inside the circle of influence of one obstacle, computed point by point with
    orbital.obstacle_frame (eq. 12, X_O toward the target), with the obstacle frame and the limit-cycle
    direction (control.limit_cycle) each area applies."""
    world = make_world([centre[0] - 6, centre[1]], target, [[*centre, obstacle_radius]], params=params)
    r_i = float(np.asarray(influence_radius(world, params))[0])
    c, t = np.asarray(centre, float), np.asarray(target, float)
    span = r_i + 0.3
    xs = np.linspace(c[0] - span, c[0] + span, n)
    ys = np.linspace(c[1] - span, c[1] + span, n)
    gx, gy = np.meshgrid(xs, ys)
    pts = jnp.stack([gx.ravel(), gy.ravel()], axis=1)
    frame = jax.vmap(lambda p: orbital.obstacle_frame(p, jnp.asarray(c), jnp.asarray(t)))
    x_o, y_o = (np.asarray(a).reshape(gx.shape) for a in frame(pts))
    area = area_of(x_o, y_o).astype(float)
    inside = np.hypot(gx - c[0], gy - c[1]) <= r_i
    area[~inside] = np.nan
    cmap = ListedColormap([AREA_COLOURS[k] for k in (1, 2, 3, 4)])
    ax.pcolormesh(gx, gy, area, cmap=cmap, vmin=0.5, vmax=4.5, shading="auto", zorder=0)
    ax.add_patch(Circle(c, r_i, fill=False, edgecolor="0.2", ls=(0, (4, 3)), lw=1.2, zorder=2))
    ax.add_patch(Circle(c, obstacle_radius, facecolor="0.45", edgecolor="0.15", zorder=3))
    label_angles = []
    for k in (1, 2, 3, 4):
        sel = inside & (area == k) & (np.hypot(gx - c[0], gy - c[1]) > obstacle_radius + 0.2)
        if sel.any():
            # label at the middle of the area's ring: angle of the mean direction, radius between R_O and R_I
            ang = math.atan2(np.mean(gy[sel] - c[1]), np.mean(gx[sel] - c[0]))
            label_angles.append(ang)
            pos = c + 0.5 * (obstacle_radius + r_i) * np.array([math.cos(ang), math.sin(ang)])
            ax.text(*pos, AREA_NAMES[k], ha="center", va="center", fontsize=7.5, zorder=6,
                    bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="none", alpha=0.8))
    # obstacle frame: X_O toward the target, Y_O by the trigonometric convention
    alpha = math.atan2(t[1] - c[1], t[0] - c[0])
    ex, ey = np.array([math.cos(alpha), math.sin(alpha)]), np.array([-math.sin(alpha), math.cos(alpha)])
    for axis, name in ((ex, "$X_O$"), (ey, "$Y_O$")):
        tip = c + (r_i + 0.5) * axis
        ax.add_patch(FancyArrowPatch(c - (r_i + 0.3) * axis, tip, arrowstyle="-|>", mutation_scale=14,
                                     lw=1.3, color="k", zorder=5))
        ax.text(*(tip + 0.3 * axis - 0.25 * (ey if axis is ex else -ex)), name, fontsize=11, ha="center",
                va="center")
    ax.add_patch(FancyArrowPatch(c + (r_i + 0.5) * ex, t - 0.35 * ex, arrowstyle="-|>", mutation_scale=14,
                                 lw=1.0, ls="--", color="#1a7a1a", zorder=5))
    ax.add_patch(Circle(t, 0.3, facecolor="#8fd18f", edgecolor="#1a7a1a", lw=1.2, zorder=4))
    ax.text(t[0], t[1] + 0.5, "target", ha="center", fontsize=9, color="#1a7a1a")
    # the angle alpha between X_A and X_O
    ax.plot([c[0], c[0] + r_i + 0.9], [c[1], c[1]], color="0.3", lw=0.8)
    arc = np.linspace(0, alpha, 30)
    ax.plot(c[0] + (r_i + 0.7) * np.cos(arc), c[1] + (r_i + 0.7) * np.sin(arc), color="0.3", lw=0.8)
    ax.text(c[0] + (r_i + 0.95) * math.cos(alpha / 2), c[1] + (r_i + 0.95) * math.sin(alpha / 2), r"$\alpha$",
            fontsize=10)
    # the direction each area applies (eq. 5 or 6, R_c = R_I − ξ), on a ring
    rc = r_i - float(params.xi)
    for ang in np.linspace(0, 2 * math.pi, 20, endpoint=False) + math.pi / 20:
        gap = min(abs((ang - a + math.pi) % (2 * math.pi) - math.pi) for a in label_angles) if label_angles else 9
        if gap < 0.35:  # leave the area labels readable
            continue
        p = c + rc * np.array([math.cos(ang), math.sin(ang)])
        xo, yo = (float(v) for v in orbital.obstacle_frame(jnp.asarray(p), jnp.asarray(c), jnp.asarray(t)))
        direction = control.CLOCKWISE if yo >= 0 else control.COUNTER_CLOCKWISE
        f = np.asarray(control.limit_cycle(jnp.asarray(p - c), rc, direction))
        f = 0.35 * f / np.hypot(*f)
        ax.add_patch(FancyArrowPatch(p - f / 2, p + f / 2, arrowstyle="-|>", mutation_scale=10, lw=1.2,
                                     color="k", zorder=6))
    ax.set_xlim(c[0] - span - 0.3, max(t[0] + 0.8, c[0] + span + 0.3))
    ax.set_ylim(c[1] - span - 0.3, max(t[1] + 0.9, c[1] + span + 0.5))
    ax.set_aspect("equal")
    ax.set_xlabel("$X_A$ [m]")
    ax.set_ylabel("$Y_A$ [m]")
    ax.grid(True, lw=0.3, alpha=0.5)


def save_areas(path: str, n: int = 301) -> str:
    """Fig. 6: the four specific areas surrounding the obstacle to avoid."""
    fig = Figure(figsize=(8.4, 6.6), layout="constrained")
    ax = fig.subplots()
    plot_areas(ax, n=n)
    handles = [Patch(facecolor=AREA_COLOURS[k], label=AREA_NAMES[k].replace("\n", " ")) for k in (1, 2, 3, 4)]
    handles += [Patch(facecolor="0.45", edgecolor="0.15", label="obstacle ($R_O$ = 0.8 m)"),
                Line2D([], [], color="0.2", ls=(0, (4, 3)), label="circle of influence $R_I = R_R + R_O$ + margin")]
    handles.append(Line2D([], [], color="k", marker=r"$\rightarrow$", ls="none", ms=10,
                          label="limit-cycle direction applied"))
    ax.legend(handles=handles, loc="lower right", fontsize=7, framealpha=0.9)
    ax.set_title("Fig. 6 — the four areas around the obstacle (obstacle frame of eq. 12)\n"
                 "$x_O \\leq 0$: attraction, $x_O > 0$: repulsion; $y_O \\geq 0$: clockwise, "
                 "$y_O < 0$: counter-clockwise", fontsize=10)
    return save_figure(fig, path)


def save_controller_single(path: str, run: Run, title: str, suptitle: str, time_labels: bool = True) -> str:
    """Fig. 8: one run coloured by the active controller."""
    return save_trajectory_pair(path, [run], [title], suptitle, controller=True, time_labels=time_labels)


def plot_lyapunov(ax_v1, ax_v2, run: Run) -> None:
    """Fig. 10: V1 (eq. 4) over the periods where the attraction controller is active, V2 (eq. 11) over
    those where obstacle avoidance is active; the avoidance periods are shaded."""
    n = run.steps
    t = np.arange(n) * run.dt
    avoid = np.asarray(run.trajectory.avoid, bool)[:n]
    v1 = np.where(~avoid, np.asarray(run.trajectory.v1, np.float64)[:n], np.nan)
    v2 = np.where(avoid, np.asarray(run.trajectory.v2, np.float64)[:n], np.nan)
    ax_v1.plot(t, v1, color=ATTRACTION_COLOUR, lw=1.6, label="attraction to the target ($V_1$)")
    ax_v2.plot(t, v2, color=AVOIDANCE_COLOUR, lw=1.2, marker=".", ms=3,
               label="obstacle avoidance ($V_2$)")
    edges = np.flatnonzero(np.diff(np.concatenate([[0], avoid.astype(int), [0]])))
    for ax in (ax_v1, ax_v2):
        for a, b in zip(edges[::2], edges[1::2]):
            ax.axvspan(a * run.dt, b * run.dt, color=AVOIDANCE_COLOUR, alpha=0.08, lw=0)
        ax.grid(True, lw=0.3, alpha=0.5)
        ax.legend(loc="upper right", fontsize=8)
    ax_v1.set_ylabel("$V_1 = \\frac{1}{2} d^2$ [m²]")
    ax_v2.set_ylabel("$V_2 = \\frac{1}{2} \\theta_e^2$ [rad²]")
    ax_v2.set_xlabel("Time [s]")
    ax_v2.set_xlim(0, max(t[-1], run.dt) if n else 1.0)


def save_lyapunov(path: str, run: Run, title: str) -> str:
    fig = Figure(figsize=(9, 6.4), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True, height_ratios=(3, 2))
    plot_lyapunov(ax1, ax2, run)
    fig.suptitle(title, fontsize=11)
    return save_figure(fig, path)


FIGURE_FILES = (
    "fig03_reactive_vs_orbital.png",
    "fig05_limit_cycles.png",
    "fig06_areas.png",
    "fig07_rule2.png",
    "fig08_u_shape.png",
    "fig09_rule3.png",
    "fig10_lyapunov.png",
    "fig11_reactive_vs_orbital.png",
)


def save_all(out: str, quick: bool = False) -> list[str]:
    """Figures 3, 5–11 into `out` (the files of FIGURE_FILES); returns the written paths. Every run goes
    through one compiled batch (`plotting.simulate`)."""
    p = Params()
    reactive = p.replace(orbital=False)
    specs = {  # name: (world, params); every run goes through the same compiled batch
        "fig3a": (scenarios.fig3(p), reactive),
        "fig3b": (scenarios.fig3(p), p),
        "fig11a": (scenarios.fig11(p), reactive),
        "fig11b": (scenarios.fig11(p), p),
        "fig7a": (scenarios.fig7(p), p.replace(rule2=False)),
        "fig7b": (scenarios.fig7(p), p),
        "fig8": (scenarios.fig8(p), p),
        "fig9a": (scenarios.fig9(p), p.replace(orbital=False, rule3=False)),
        "fig9b": (scenarios.fig9(p), reactive),
    }
    runs = dict(zip(specs, simulate(list(specs.values()))))
    path = lambda name: os.path.join(out, name)  # noqa: E731
    f = FIGURE_FILES
    written = [
        save_trajectory_pair(
            path(f[0]), [runs["fig3a"], runs["fig3b"]],
            ["(a) Without orbital algorithm (reactive: $D_{RO} \\leq R_I$)",
             "(b) With orbital algorithm (segment test)"],
            "Fig. 3 — robot trajectory while anticipating or not the obstacle collision"),
        save_limit_cycles(path(f[1]), n=25 if quick else 61, density=0.8 if quick else 1.4),
        save_areas(path(f[2]), n=121 if quick else 301),
        save_trajectory_pair(
            path(f[3]), [runs["fig7a"], runs["fig7b"]],
            ["(a) Rule 2 off: direction not imposed", "(b) Rule 2 on: direction kept while avoiding"],
            "Fig. 7 — influence of Rule 2 (orbital mode, two overlapping obstacles)", controller=True),
        save_controller_single(
            path(f[4]), runs["fig8"], "Orbital mode, Rules 1–3 on",
            "Fig. 8 — obstacles in a U shape"),
        save_trajectory_pair(
            path(f[5]), [runs["fig9a"], runs["fig9b"]],
            ["(a) Rule 3 off ($\\xi$ = 0: $R_c = R_I$)",
             f"(b) Rule 3 on ($R_c = R_I - \\xi$, $\\xi$ = {float(p.xi):g} m)"],
            "Fig. 9 — trajectory oscillations (reactive activation, $D_{RO} \\leq R_I$)", controller=True,
            time_labels=False, zoom=_around(runs["fig9a"].world, 0, 2.8)),
        save_lyapunov(
            path(f[6]), runs["fig3a"],
            "Fig. 10 — Lyapunov functions of the two controllers along the fig. 3(a) run (reactive), "
            f"{describe(runs['fig3a'])}"),
        save_trajectory_pair(
            path(f[7]), [runs["fig11a"], runs["fig11b"]],
            ["(a) Without orbital algorithm (reactive)", "(b) With orbital algorithm"],
            "Fig. 11 — 25 obstacles (world 3 of the paper family, seed 0)"),
    ]
    return written


def _around(world, index: int, half: float) -> tuple[float, float, float, float]:
    """A square box of half-width `half` metres around obstacle `index` of `world`."""
    x, y = (float(v) for v in world.obstacles[index][:2])
    return x - half, x + half, y - half, y + half
