"""Figures of the paper (figs. 3, 5–11) and of a survey, drawn with matplotlib only.

Every figure is a `matplotlib.figure.Figure` built without pyplot (no global state, safe under the Agg
backend and in threads); `save_figure` writes it and releases it. The `plot_*` functions draw onto an Axes
given by the caller, the `save_*` functions build a whole figure and write it.

Every trajectory shown comes from `rollout(..., record=True)`: `simulate` runs a list of (world, params)
pairs as one `vmap` of `rollout` over a batch padded to a fixed size (`BATCH` runs, at least `NUM_SLOTS`
obstacle slots), so all scenario figures, and the failing survey worlds, share one compiled program.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
from functools import partial
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, FancyArrowPatch, Patch

from . import control, orbital, plus
from .perception import influence_radius
from .report import NUMBER_COLUMNS, ORACLE_COLUMNS, OUTCOME_COLUMNS
from .stats import world_gains
from .simulate import noise_for, planner_for, rollout
from .types import Outcome, Params, Trajectory, World, make_world, num_steps_for, stack_worlds

BATCH = 16  # runs per compiled batch (shorter lists are padded by repeating the last run)
NUM_SLOTS = 25  # obstacle slots of every batch (more when a world needs them)
DPI = 130

ATTRACTION_COLOUR = "#1f77b4"
AVOIDANCE_COLOUR = "#d62728"
MODE_COLOURS = {"reactive": "#ff7f0e", "orbital": "#2ca02c"}
TRACE_COUNT = {"batch": 0}  # incremented each time the batched rollout is traced (tests count compilations)


# ---------------------------------------------------------------------------------------------------------
# Simulation: one compiled program for every trajectory figure


@dataclasses.dataclass(frozen=True)
class Run:
    """One recorded rollout: its world and params (unbatched, numpy), its Outcome and Trajectory (numpy)."""

    world: World
    params: Params
    outcome: Outcome
    trajectory: Trajectory

    @property
    def dt(self) -> float:
        return float(self.params.dt)

    @property
    def steps(self) -> int:
        return int(self.outcome.steps)

    def path(self) -> np.ndarray:
        """(n, 2) positions of the run: the pose at the start of every computed period, then the final pose
        (recorded as the first frozen period when the run ended before `num_steps`)."""
        pose = np.asarray(self.trajectory.pose)[:, :2]
        return pose[: min(self.steps + 1, len(pose))]

    def times(self) -> np.ndarray:
        return np.arange(len(self.path())) * self.dt


@partial(jax.jit, static_argnames=("num_steps", "planner", "noise"))
def _batched_rollout(worlds: World, params: Params, num_steps: int, planner, noise):
    TRACE_COUNT["batch"] += 1
    return jax.vmap(lambda w, p: rollout(w, p, num_steps, record=True, planner=planner, noise=noise))(worlds, params)


def _stack_params(params: Sequence[Params]) -> Params:
    return jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *params)


def simulate(runs: Sequence[tuple], num_steps: int | None = None) -> list[Run]:
    """Roll out every (world, params) or (world, params, planner family) run with `rollout(record=True)`,
    `BATCH` at a time through a jitted `vmap`, one program per planner (`survey.planner_groups`: the
    paper's orbital runs, the orbital-plus ones, each other planner, each with the perturbations its runs
    switch on, `simulate.noise_for`; worlds padded to `NUM_SLOTS` slots,
    the batch padded by repeating its last run), so that a run is the survey's whatever it is drawn beside.
    `num_steps` defaults to the longest `num_steps_for(params)`; each run stops at its own t_max anyway."""
    if not runs:
        return []
    if num_steps is None:
        num_steps = max(num_steps_for(run[1]) for run in runs)
    slots = max([NUM_SLOTS] + [run[0].num_slots for run in runs])
    results: list = [None] * len(runs)
    groups: dict = {}
    for i, run in enumerate(runs):
        planner = planner_for(run[1], run[2] if len(run) > 2 else None)
        groups.setdefault((planner, noise_for(run[1])), []).append(i)
    for (planner, noise), order in groups.items():
        for first in range(0, len(order), BATCH):
            part = order[first:first + BATCH]
            padded = part + [part[-1]] * (BATCH - len(part))
            worlds = stack_worlds([runs[i][0] for i in padded], num_slots=slots)
            params = _stack_params([runs[i][1] for i in padded])
            out, traj = jax.device_get(_batched_rollout(worlds, params, num_steps, planner, noise))
            for row, i in enumerate(part):
                pick = lambda tree, row=row: jax.tree.map(lambda a: np.asarray(a)[row], tree)  # noqa: E731
                results[i] = Run(runs[i][0], runs[i][1], pick(out), pick(traj))
    return results


# ---------------------------------------------------------------------------------------------------------
# Drawing blocks (onto a given Axes)


def _np(x) -> np.ndarray:
    return np.asarray(x, dtype=np.float64)


def valid_obstacles(world: World) -> np.ndarray:
    return _np(world.obstacles)[np.asarray(world.valid, bool)]


def _influence_radius(world: World, params: Params):
    """R_I of every slot as the run used it: with tangent orbits (orbital-plus) each obstacle's narrowed
    margin (`plus.geometry`), else the paper's."""
    margin = plus.geometry(world, params).margin if bool(np.asarray(params.tangent_orbits)) else None
    return influence_radius(world, params, margin)


def plot_world(ax, world: World, params: Params, robot: bool = True, influence: bool = True,
               numbers: bool = False, obstacles: bool = True) -> None:
    """Obstacles (filled; at t = 0 when they move, see `plot_obstacle_paths`), their circles of influence
    (dashed, R_I = R_R + R_O + margin, narrowed with tangent orbits), the target (a circle of radius R_T)
    and the robot at its start (its bounding circle R_R and its heading). `obstacles=False` leaves the
    obstacles and their circles out (an animation of moving obstacles draws its own)."""
    valid = np.asarray(world.valid, bool)
    rows = _np(world.obstacles)[valid] if obstacles else np.zeros((0, 3))
    r_infl = _np(_influence_radius(world, params))[valid]
    for j, ((x, y, r), ri) in enumerate(zip(rows, r_infl)):
        ax.add_patch(Circle((x, y), r, facecolor="0.45", edgecolor="0.15", lw=0.8, zorder=2))
        if influence:
            ax.add_patch(Circle((x, y), ri, fill=False, edgecolor="0.35", ls=(0, (4, 3)), lw=0.8, zorder=1))
        if numbers:
            ax.text(x, y, str(j + 1), ha="center", va="center", fontsize=7, color="white", zorder=3)
    target, rt = _np(world.target), float(world.target_radius)
    ax.add_patch(Circle(target, rt, facecolor="#8fd18f", edgecolor="#1a7a1a", lw=1.2, zorder=4))
    ax.plot(*target, marker="+", color="#1a7a1a", ms=9, mew=1.5, zorder=4)
    start, heading = _np(world.start), float(world.heading)
    if robot:
        ax.add_patch(Circle(start, float(params.robot_radius), fill=False, edgecolor="k", lw=1.0, zorder=4))
        tip = start + float(params.robot_radius) * np.array([math.cos(heading), math.sin(heading)])
        ax.plot(*np.stack([start, tip]).T, color="k", lw=1.0, zorder=4)
    ax.plot(*start, marker="o", color="k", ms=4, zorder=5)


def plot_obstacle_paths(ax, run: "Run") -> None:
    """For a run whose obstacles move (its trajectory records them): each obstacle's centre path (dotted)
    and its disc where it stands at the run's end (outlined); nothing for standing obstacles."""
    rows = run.trajectory.obstacles
    if rows is None:
        return
    valid = np.asarray(run.world.valid, bool)
    moved = _np(rows)[: run.steps + 1][:, valid]  # (periods, valid obstacles, 3)
    for j in range(moved.shape[1]):
        ax.plot(moved[:, j, 0], moved[:, j, 1], color="0.3", ls=":", lw=0.9, zorder=2)
        x, y, r = moved[-1, j]
        ax.add_patch(Circle((x, y), r, fill=False, edgecolor="0.15", lw=0.9, zorder=2))


def world_limits(world: World, params: Params, paths: Sequence[np.ndarray] = (), pad: float = 0.6):
    """(x0, x1), (y0, y1) holding the start, the target, the circles of influence and the paths."""
    valid = np.asarray(world.valid, bool)
    obstacles = _np(world.obstacles)[valid]
    r_infl = _np(influence_radius(world, params))[valid]
    pts = [_np(world.start)[None] + float(params.robot_radius) * np.array([[-1, -1], [1, 1]]),
           _np(world.target)[None]]
    if len(obstacles):
        pts += [obstacles[:, :2] - r_infl[:, None], obstacles[:, :2] + r_infl[:, None]]
    pts += [np.asarray(p) for p in paths if len(p)]
    pts = np.concatenate(pts)
    lo, hi = pts.min(axis=0) - pad, pts.max(axis=0) + pad
    return (lo[0], hi[0]), (lo[1], hi[1])


def _finish_axes(ax, xlim, ylim) -> None:
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal")
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.grid(True, lw=0.3, alpha=0.5)


def _label_step(duration: float, labels: int = 12) -> float:
    """A round time step giving about `labels` labels over `duration` seconds."""
    for step in (0.5, 1, 2, 2.5, 5, 10, 15, 20, 25, 30, 50, 100):
        if duration / step <= labels:
            return float(step)
    return float(math.ceil(duration / labels))


def plot_time_labels(ax, run: Run, every: float | None = None, min_gap: float = 0.9, color="k",
                     fontsize: float = 7) -> None:
    """Time labels along the path, as in the paper: the text 'T' (seconds, one decimal) at the pose of
    time T, every `every` seconds (a round step giving about twelve labels by default) and at the end; a
    label closer than `min_gap` metres to an earlier one is left out (a robot waiting in a trap)."""
    path, times = run.path(), run.times()
    if len(path) < 2:
        return
    every = _label_step(times[-1]) if every is None else every
    stride = max(1, int(round(every / run.dt)))
    indices = list(range(stride, len(path) - 1, stride)) + [len(path) - 1]
    placed = [path[0]]
    for i in indices:
        if min(np.hypot(*(path[i] - q)) for q in placed) < min_gap and i != len(path) - 1:
            continue
        placed.append(path[i])
        ax.plot(*path[i], marker="o", ms=2.5, color=color, zorder=6)
        ax.annotate(f"{times[i]:.1f}", path[i], xytext=(3, 3), textcoords="offset points", fontsize=fontsize,
                    color=color, zorder=7,
                    bbox=dict(boxstyle="round,pad=0.1", fc="white", ec="none", alpha=0.7))


def plot_path(ax, run: Run, color="tab:blue", lw: float = 1.6, label: str | None = None) -> None:
    path = run.path()
    ax.plot(path[:, 0], path[:, 1], color=color, lw=lw, label=label, zorder=5)
    ax.plot(*path[-1], marker="s", ms=4, color=color, zorder=6)
    plot_collision(ax, run)


def plot_collision(ax, run: Run) -> None:
    """At the first collision (if any): the robot's bounding circle (red, dotted) and a cross."""
    if not bool(run.outcome.collided):
        return
    k = int(round(float(run.outcome.collision_time) / run.dt))
    pose = np.asarray(run.trajectory.pose)[min(k, len(run.trajectory.pose) - 1), :2]
    ax.add_patch(Circle(pose, float(run.params.robot_radius), fill=False, edgecolor="red", ls=":", lw=1.4,
                        zorder=6))
    ax.plot(*pose, marker="x", color="red", ms=8, mew=2, zorder=9)


def stalled(run: Run, below: float = 0.1) -> np.ndarray:
    """Mask of the computed periods where the avoidance controller is active and the applied speed is below
    `below` m/s: the saturation, which keeps the ratio v/w, has slowed the robot down to turn on the spot."""
    n = run.steps
    return np.asarray(run.trajectory.avoid, bool)[:n] & (np.abs(_np(run.trajectory.v)[:n]) < below)


def plot_controller_path(ax, run: Run, lw: float = 2.0, legend: bool = True) -> None:
    """The path coloured by the controller active in each period (trajectory.avoid): attraction to the
    target vs obstacle avoidance."""
    path = run.path()
    avoid = np.asarray(run.trajectory.avoid, bool)[: len(path) - 1]
    segments = np.stack([path[:-1], path[1:]], axis=1)
    colours = np.where(avoid[:, None], np.array([[0.839, 0.153, 0.157, 1.0]]),
                       np.array([[0.122, 0.467, 0.706, 1.0]]))
    ax.add_collection(LineCollection(segments, colors=colours, linewidths=lw, zorder=5, capstyle="round"))
    ax.plot(*path[-1], marker="s", ms=4, color="k", zorder=6)
    plot_collision(ax, run)
    if legend:
        ax.legend(handles=controller_handles(run), loc="best", fontsize=7, framealpha=0.85)


def controller_handles(run: Run | None = None) -> list:
    handles = [Line2D([], [], color=ATTRACTION_COLOUR, lw=2.5, label="attraction to the target"),
               Line2D([], [], color=AVOIDANCE_COLOUR, lw=2.5, label="obstacle avoidance"),
               Line2D([], [], color="0.35", ls=(0, (4, 3)), lw=0.8, label="circle of influence"),
               Line2D([], [], color="k", marker="s", ls="none", ms=4, label="final pose")]
    if run is None or bool(run.outcome.collided):
        handles.append(Line2D([], [], color="red", marker="x", ls=":", ms=7, mew=2, label="first collision"))
    return handles


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "es" if word.endswith("h") else "s")


def describe(run: Run) -> str:
    """'reached at 32.4 s', 'collision at 17.3 s, not reached', 'not reached in 200 s'."""
    o = run.outcome
    if bool(o.reached):
        text = f"reached at {float(o.time_to_target):.1f} s"
        return text + (f" (collision at {float(o.collision_time):.1f} s)" if bool(o.collided) else "")
    if bool(o.collided):
        return f"not reached, collision at {float(o.collision_time):.1f} s"
    return f"not reached in {float(run.params.t_max):.0f} s"


# ---------------------------------------------------------------------------------------------------------
# Whole figures


def save_figure(fig: Figure, path: str, dpi: float | None = None) -> str:
    """Write `fig` as PNG (at `dpi`, default the module's DPI) and release its content; returns `path`."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fig.savefig(path, dpi=DPI if dpi is None else dpi)
    fig.clear()
    return path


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
            ax.set_title(f"{title}\n{describe(run)}, {_plural(int(run.outcome.switches), 'controller switch')}",
                         fontsize=10)
        else:
            plot_path(ax, run, color="tab:blue")
            ax.set_title(f"{title}\n{describe(run)}", fontsize=10)
        if time_labels:
            plot_time_labels(ax, run)
        _finish_axes(ax, xlim, ylim)
    if zoom is not None:
        for ax, top, run in zip(grid[1], grid[0], runs):
            plot_world(ax, run.world, run.params, robot=False)
            if controller:
                plot_controller_path(ax, run, lw=2.6, legend=False)
            else:
                plot_path(ax, run)
            marks = plot_switches(ax, run)
            _finish_axes(ax, zoom[:2], zoom[2:])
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
    v1 = np.where(~avoid, _np(run.trajectory.v1)[:n], np.nan)
    v2 = np.where(avoid, _np(run.trajectory.v2)[:n], np.nan)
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


# ---------------------------------------------------------------------------------------------------------
# Survey plots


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
    from .worldfile import loads

    try:
        raw = json.loads(text)
        if isinstance(raw, dict) and raw.get("worlds") == []:
            return raw, None, []
        params, worlds = loads(text, source=source)
    except ValueError as error:  # JSONDecodeError and WorldFileError
        raise SurveyDataError(str(error) if source in str(error) else f"{source}: {error}") from None
    return raw, params, worlds


_FIXED_COLUMNS = {"world", "mode", *OUTCOME_COLUMNS, *NUMBER_COLUMNS, *ORACLE_COLUMNS}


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
    from .survey import MODES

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
    from .survey import planner_of

    # each replayed by its configuration's planner (the mode, the name's first word)
    runs = simulate([(world, p, planner_of(config.split()[0])) for _, config, _, world, p in picked])
    return [(meta, config, kind, run) for (meta, config, kind, _, _), run in zip(picked, runs)]


def failures_figure(failures: tuple | None, limit: int = 6) -> Figure:
    """The failure page: up to `limit` failing worlds of a parsed failures.json and their re-run
    trajectories (coloured by controller), or a short page saying there is none. At least 6.5 inches wide,
    the title on two lines and the legend in at most `columns + 1` columns, so that with one panel the
    title and legend still fit."""
    from .stats import failure_type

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
        _finish_axes(ax, xlim, ylim)
        rerun = "" if again == kind else f" (re-run: {again})"
        spin = f"; {stall.sum() * run.dt:.0f} s turning on the spot" if stall.any() else ""
        ax.set_title(f"world {meta.get('world', '?')} · {config}: {kind}{rerun}\n{describe(run)}, "
                     f"{_plural(int(o.switches), 'switch')}{spin}", fontsize=9)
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


SURVEY_FILES = ("survey_time_to_target.png", "survey_gain.png", "survey_outcomes.png", "survey_failures.png")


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
