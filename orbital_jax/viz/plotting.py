"""Trajectories to draw and the drawing blocks of every figure, with matplotlib only: the paper's figures
(`paper_figures`), the survey plots (`survey_plots`) and the animations (`animation`) are built of them.

Every figure is a `matplotlib.figure.Figure` built without pyplot (no global state, safe under the Agg
backend and in threads); `save_figure` writes it and releases it. The `plot_*` functions draw onto an Axes
given by the caller, the `save_*` functions build a whole figure and write it.

Every trajectory shown comes from `rollout(..., record=True)`: `simulate` runs a list of (world, params)
pairs as one `vmap` of `rollout` over a batch padded to a fixed size (`BATCH` runs, at least `NUM_SLOTS`
obstacle slots), so all scenario figures, and the failing survey worlds, share one compiled program.
"""

from __future__ import annotations

import dataclasses
import math
import os
from functools import partial
from typing import Sequence

import jax
import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle

from orbital_jax.core import tree
from orbital_jax.core.traces import traced
from orbital_jax.core.types import (
    Outcome,
    Params,
    Trajectory,
    World,
    num_steps_for,
    stack_worlds,
)
from orbital_jax.method import plus_mechanisms as plus
from orbital_jax.method.perception import influence_radius
from orbital_jax.sim.simulate import noise_for, planner_for, rollout

BATCH = 16  # runs per compiled batch (shorter lists are padded by repeating the last run)
NUM_SLOTS = 25  # obstacle slots of every batch (more when a world needs them)
DPI = 130

ATTRACTION_COLOUR = "#1f77b4"
AVOIDANCE_COLOUR = "#d62728"
MODE_COLOURS = {"reactive": "#ff7f0e", "orbital": "#2ca02c"}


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
    traced("batch")
    return jax.vmap(lambda w, p: rollout(w, p, num_steps, record=True, planner=planner, noise=noise))(worlds, params)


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
            params = tree.stack([runs[i][1] for i in padded])
            out, traj = jax.device_get(_batched_rollout(worlds, params, num_steps, planner, noise))
            for row, i in enumerate(part):
                results[i] = Run(runs[i][0], runs[i][1], tree.take_numpy(out, row), tree.take_numpy(traj, row))
    return results


# ---------------------------------------------------------------------------------------------------------
# Drawing blocks (onto a given Axes)


def _np(x) -> np.ndarray:
    return np.asarray(x, dtype=np.float64)


def valid_obstacles(world: World) -> np.ndarray:
    return _np(world.obstacles)[np.asarray(world.valid, bool)]


def influence_radii(world: World, params: Params):
    """R_I of every slot as the run used it: with tangent orbits (orbital-plus) each obstacle's narrowed
    margin (`method.plus_mechanisms.geometry`), else the paper's."""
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
    r_infl = _np(influence_radii(world, params))[valid]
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


def finish_axes(ax, xlim, ylim) -> None:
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


def plural(n: int, word: str) -> str:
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
